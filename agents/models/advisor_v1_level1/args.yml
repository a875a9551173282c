algo: ppo_lag
env: railwind/SpeedAdvisory-v1
level: 1
seed: 0
n_timesteps: 40000
n_envs: null
hyperparams: null
hp:
- 'wrapper_kwargs={mode: absolute}'
env_config: []
run_dir: agents/runs/ppo_lag_abs_level1_0
subproc: false
threads: 1
quiet: true

algo: ppo_lag
env: railwind/SpeedAdvisory-v1
level: 1
seed: 2
n_timesteps: 150000
n_envs: null
hyperparams: null
hp:
- 'wrapper_kwargs={mode: residual_staged, residual_rule: staged_rule, residual_scale:
  0.3, hold_bias: 0.25}'
env_config: []
run_dir: agents/runs/ppo_lag_staged_level1_2
subproc: false
vec: auto
validate: 0
threads: 1
quiet: true

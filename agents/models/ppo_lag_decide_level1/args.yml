algo: ppo_lag
env: railwind/SpeedAdvisory-v1
level: 1
seed: 1
n_timesteps: 300000
n_envs: null
hyperparams: null
hp:
- 'wrapper_kwargs={mode: residual_staged, residual_rule: staged_rule, residual_scale:
  0.0, hold_bias: 0.25}'
env_config: []
run_dir: agents/runs/ppo_lag_decide_level1_1
subproc: false
vec: auto
validate: 0
threads: 1
quiet: false

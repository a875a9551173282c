algo: ppo_lag
env: railwind/SpeedAdvisory-v1
level: 0
seed: 0
n_timesteps: 300000
n_envs: null
hyperparams: null
hp:
- 'wrapper_kwargs={mode: residual_hold, residual_rule: tuned_rule, residual_scale:
  0.05, hold_bias: 0.5}'
env_config: []
run_dir: agents/runs/ppo_lag_level0_sel_0
subproc: false
vec: auto
validate: 0
checkpoint_every: 20480
threads: 1
quiet: true

algo: ppo_lag
env: railwind/SpeedAdvisory-v1
level: 2
seed: 1
n_timesteps: 300000
n_envs: null
hyperparams: null
hp:
- 'wrapper_kwargs={mode: residual_hold, residual_rule: tuned_rule, residual_scale:
  0.05, hold_bias: 0.5}'
- cost_limit=0.004
env_config: []
run_dir: agents/runs/ppo_lag_level2_sel_1
subproc: false
vec: auto
validate: 0
checkpoint_every: 20480
threads: 1
quiet: true

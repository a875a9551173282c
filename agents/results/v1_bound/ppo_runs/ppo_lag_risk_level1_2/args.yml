algo: ppo_lag
env: railwind/SpeedAdvisory-v1
level: 1
seed: 2
n_timesteps: 300000
n_envs: null
hyperparams: null
hp:
- 'wrapper_kwargs={mode: residual_hold, residual_rule: risk_advisor, residual_scale:
  0.0, hold_bias: 0.5}'
- 'lagrangian={method: pid, lambda_init: 5.0, kp: 100.0, ki: 50.0, kd: 0.0, lambda_max:
  200.0, window: 2000}'
env_config: []
run_dir: agents/runs/ppo_lag_risk_level1_2
subproc: false
vec: auto
validate: 0
threads: 1
quiet: false

env_id: railwind/SpeedAdvisory-v1
level: 1
hyperparams:
  level: 1
  env_config: {}
  train_env_config:
    wind_climate: uniform
  wrapper_kwargs:
    mode: residual_staged
    residual_rule: staged_rule
    residual_scale: 0.0
    hold_bias: 0.25
  n_envs: 16
  n_timesteps: 300000
  policy: MlpPolicy
  normalize:
    norm_obs: true
    norm_reward: true
    gamma: 0.99
  n_steps: 128
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.0003
  ent_coef: 0.0
  clip_range: 0.2
  policy_kwargs:
    net_arch:
    - 64
    - 64
    log_std_init: -1.5
  cost_limit: 0.01
  cost_gamma: 1.0
  cost_gae_lambda: 0.95
  cost_net_arch:
  - 64
  - 64
  cost_learning_rate: 0.001
  lagrangian:
    method: pid
    lambda_init: 5.0
    kp: 100.0
    ki: 50.0
    kd: 0.0
    lambda_max: 200.0
    window: 400
env_config:
  wind_climate: uniform
  level: 1

# SAC-Lagrangian (agents/sac_lag.py): SAC with a cost critic and a Lagrange multiplier on the
# chance cost (see ppo_lag.yml); small nets so the gradient step stays well below the env step.

railwind/SpeedAdvisory-v0:
  scenario: envs/agents_speed_advisory.toml
  env_config:
    reward_cost_weight: 0.0
  chance_cost: true
  wrapper_kwargs:
    min_speed_kmh: 20.0
    mode: residual
    residual_rule: cwc_m0.3
    residual_scale: 0.3
  n_envs: 2
  n_timesteps: 50000
  policy: MlpPolicy
  normalize:
    norm_obs: true
    norm_reward: false
  learning_rate: 1.0e-3
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 128
  gamma: 0.98
  tau: 0.02
  train_freq: 2
  gradient_steps: 1
  ent_coef: auto
  use_sde: true                    # state-dependent exploration: smooth targets, not white noise
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -2.0
  cost_limit: 0.01
  cost_gamma: 0.99
  lambda_update_interval: 100
  lagrangian:
    method: adam
    lambda_init: 5.0
    lambda_lr: 0.05
    lambda_max: 200.0
    window: 200

railwind/SpeedAdvisory-v1:
  level: 1
  env_config: {}
  train_env_config:
    wind_climate: uniform
  wrapper_kwargs:
    mode: residual
    residual_rule: cwc_m0.3
    residual_scale: 0.3
  n_envs: 2
  n_timesteps: 50000
  policy: MlpPolicy
  normalize:
    norm_obs: true
    norm_reward: false
  learning_rate: 1.0e-3
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 128
  gamma: 0.99
  tau: 0.02
  train_freq: 2
  gradient_steps: 1
  ent_coef: auto
  use_sde: true
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -2.0
  cost_limit: 0.01
  cost_gamma: 0.99
  lambda_update_interval: 100
  lagrangian:
    method: adam
    lambda_init: 5.0
    lambda_lr: 0.05
    lambda_max: 200.0
    window: 200

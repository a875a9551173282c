# PPO-Lagrangian with a separate cost critic (agents/ppo_lag.py), rl-baselines3-zoo layout: one
# entry per env id; harness keys (n_envs, n_timesteps, normalize, scenario, env_config,
# train_env_config, wrapper_kwargs, chance_cost, level, lagrangian) configure agents/train.py,
# every other key goes to the constructor. `env_config` is what training and evaluation share;
# `train_env_config` is for training only (evaluate.py never applies it).
#
# The cost is a chance constraint: 1 at the first step with an index >= 0.8, so the mean
# episode cost is the violation probability and cost_limit 0.01 means 1 % of episodes.

railwind/SpeedAdvisory-v0:
  scenario: envs/agents_speed_advisory.toml
  env_config:
    reward_cost_weight: 0.0
  chance_cost: true                # v0 counts criterion-steps; ChanceCostWrapper makes it 0/1
  wrapper_kwargs:
    min_speed_kmh: 20.0
    mode: residual                 # V = V_rule (1 + 0.3 a): a = 0 is the rule
    residual_rule: cwc_m0.3
    residual_scale: 0.3
  n_envs: 4
  n_timesteps: 100000
  policy: MlpPolicy
  normalize:
    norm_obs: true
    norm_reward: true
    gamma: 0.98
  n_steps: 256                     # x 4 envs = 1024 steps (~20 episodes) per update
  batch_size: 256
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: 3.0e-4
  ent_coef: 0.0
  clip_range: 0.2
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -1.5             # sigma 0.22: +-7 % of the rule's speed
  cost_limit: 0.01
  cost_gamma: 1.0                  # V_c(s) = P(violation from s on)
  cost_gae_lambda: 0.95
  cost_net_arch: [64, 64]
  cost_learning_rate: 1.0e-3
  lagrangian:
    method: pid
    lambda_init: 5.0
    kp: 20.0
    ki: 5.0
    kd: 0.0
    lambda_max: 200.0
    window: 200                    # finished episodes in J_c (~10 rollouts)

# SpeedAdvisory-v1 (issues 10, 13): the cost is the env's chance cost. Training oversamples strong
# winds (wind_climate uniform on [0, 14] m/s) and J_c weights each episode by its importance
# weight, so lambda answers to the Weibull climate's violation probability; evaluation runs on
# the Weibull climate (env_config only). Trains on the native vector env (train.py --vec auto).
# The advice: a residual with a hold option on the anemometer CWC rule with a 65 % margin
# (mode residual_hold, chosen by the pilots of docs/agents.md): action [a_v, a_h], V = V_rule
# (1 + 0.3 a_v), hold iff a_h +- 0.5 > 0 (+ where the rule holds), so a = 0 is the rule.
railwind/SpeedAdvisory-v1:
  level: 1
  env_config: {}
  train_env_config:
    wind_climate: uniform
  wrapper_kwargs:
    mode: residual_hold
    residual_rule: cwc_m0.65
    residual_scale: 0.3
    hold_bias: 0.5
  n_envs: 16                       # one batched physics call for 16 trains
  n_timesteps: 61440               # 30 rollouts: what fitted (docs/agents.md), not 3e5
  policy: MlpPolicy
  normalize:
    norm_obs: true
    norm_reward: true
    gamma: 0.99
  n_steps: 128                     # x 16 envs = 2048 steps (~40 episodes) per update
  batch_size: 256
  n_epochs: 10
  gamma: 0.99                      # the return is -(trip time) / 1 min: little discounting
  gae_lambda: 0.95
  learning_rate: 3.0e-4
  ent_coef: 0.0
  clip_range: 0.2
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -1.5             # sigma 0.22: +-7 % of the rule's speed; hold flips ~1 %
  cost_limit: 0.01
  cost_gamma: 1.0
  cost_gae_lambda: 0.95
  cost_net_arch: [64, 64]
  cost_learning_rate: 1.0e-3
  lagrangian:
    method: pid
    lambda_init: 5.0
    kp: 100.0                      # errors are ~0.01: gains on that scale (0.01 -> 1 in lambda)
    ki: 50.0
    kd: 0.0
    lambda_max: 200.0
    window: 400                    # finished episodes in J_c (~10 rollouts)

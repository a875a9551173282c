# PPO adversary on railwind/AdversarialWind-v1 (one gust plan per episode: a contextual bandit),
# rl-baselines3-zoo layout keyed by env id; harness keys (n_envs, n_timesteps, env_config) go to
# agents/stress_adversary.py, the rest to stable_baselines3.PPO. One step = one whole episode
# (~0.2 s of CPU on a free core, 0.5-1 s on the shared machine), so the budget is a few
# thousand steps, not tens of thousands.

railwind/AdversarialWind-v1:
  env_config: {}                   # the env's defaults: docs/stress.md "AdversarialWind-v1"
  n_envs: 1
  seed_pool: 64                    # training seeds, cycled (baselines cached): not the eval seeds
  n_timesteps: 2048
  policy: MlpPolicy
  n_steps: 128                     # 128 episodes per update
  batch_size: 64
  n_epochs: 10
  gamma: 0.0                       # one step per episode: no bootstrapping
  gae_lambda: 0.0
  learning_rate: 1.0e-3
  ent_coef: 0.0
  clip_range: 0.2
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -0.7

"""The rollout examples of docs/envs.md (one per level); prints the table quoted there."""

import gymnasium as gym

import railwind  # noqa: F401  (registers the ids)
from railwind.envs.rules import CWCRule, CWCRulePolicy


def run(env, policy, seed):
    obs, info = env.reset(seed=seed)
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs, env))
        if terminated or truncated:
            return info


# level 0, steady wind: the CWC rule with a 10 % wind margin (latched at the reset)
env0 = gym.make("railwind/SpeedAdvisory-v1", level=0)
rule = CWCRulePolicy(CWCRule(margin=0.1))

# level 1, forecast: 120 km/h, 70 km/h while the warning says > 15 m/s of cross-wind within 20 s
env1 = gym.make("railwind/SpeedAdvisory-v1", level=1)
k = env1.unwrapped.observation_names.index("forecast_crosswind")


def forecast_policy(obs, env):
    return env.unwrapped.action_for_speed(70.0 if obs[k] * 30.0 > 15.0 else 120.0)


# level 2, blind: a constant 100 km/h
env2 = gym.make("railwind/SpeedAdvisory-v1", level=2)


def constant_100(obs, env):
    return env.unwrapped.action_for_speed(100.0)


print("| level | policy | seed | load | U [m/s] | outcome | trip time [s] | worst index | episode cost |")
print("|---|---|---|---|---|---|---|---|---|")
for level, env, name, policy in (
    (0, env0, "CWC rule, margin 0.1", rule),
    (1, env1, "forecast: 70 km/h above 15 m/s", forecast_policy),
    (2, env2, "constant 100 km/h", constant_100),
):
    for seed in (100014, 100015):
        rule.reset()
        info = run(env, policy, seed)
        print(
            f"| {level} | {name} | {seed} | {info['load']} | {info['wind_mean_ms']:.1f} | "
            f"{info['outcome']} | {info['trip_time_s']:.0f} | {info['worst_index']:.2f} | "
            f"{info['episode_cost']:.0f} |"
        )

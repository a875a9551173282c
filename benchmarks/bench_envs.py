"""Benchmark of the Gymnasium environments (issue 4). A script, not a test: prints figures.

Figures (medians of repeats, default settings: wind climate with turbulence and gusts, ORE low
irregularities, nonlinear creep, 0.1 s control step = 200 RK4 steps of 5e-4 s):

1. one ``railwind/SpeedAdvisory-v0`` on one core: env steps per second and simulated seconds per
   wall-clock second (goal: >= 100x real time), with the bare RK4 kernel's figure beside it
   (the same 200 steps through ``Simulator.advance``) so the env's own overhead is visible;
2. a vector of envs: SB3 ``SubprocVecEnv`` (forkserver workers) and gymnasium ``AsyncVectorEnv``
   (spawned workers), total env steps per second and simulated seconds per wall second;
3. a short PPO run (SB3 defaults, one env in a ``DummyVecEnv``): the share of the wall time spent
   inside ``env.step``/``env.reset`` (goal: < 50 %);
4. ``railwind/SpeedAdvisory-v1`` at its default 1 s control step (2000 RK4 steps): the time of
   ``env.step`` against the bare RK4 work of the very same steps (the step's own
   ``Simulator.advance`` call, timed inside it), repeats, medians (goal: <= 1.15x);
5. the native vector env of ``railwind/SpeedAdvisory-v1`` (``make_vec(...,
   vectorization_mode="vector_entry_point")``, all vehicles in one batched-kernel call per
   step, 2 kernel threads) against ``make_vec(..., vectorization_mode="async")`` with 2 spawned
   workers, both at the default 1 s control step, env steps per second, repeats interleaved in
   one run, medians (goal: >= 3x, issue 11).

Run: ``python benchmarks/bench_envs.py`` (about 5 minutes; ``--quick`` for a smoke run;
``--only v1`` or ``--only native`` for part 4 or 5 alone).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

import numpy as np


def _make(**config):
    from railwind.envs.speed_advisory import SpeedAdvisoryEnv

    return SpeedAdvisoryEnv(config)


def single_env(steps: int, repeats: int) -> dict:
    """Steps/s of one env under a random policy (episodes reset inside the timing)."""
    env = _make()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(20):  # warm-up: numba cache load, first allocations
        env.step(rng.uniform(-1, 1, 1))
    rates, resets = [], 0
    for r in range(repeats):
        env.reset(seed=r)
        t0 = time.perf_counter()
        for _ in range(steps):
            *_, te, tr, _info = env.step(rng.uniform(-1, 1, 1).astype(np.float32))
            if te or tr:
                env.reset()
                resets += 1
        rates.append(steps / (time.perf_counter() - t0))
    # the bare kernel: the same control steps through Simulator.advance, nothing else
    sim = env.sim
    n = env.n_substeps
    kernel = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(steps):
            sim.advance(n, 25.0, 1.0 / 6250.0, 0.0873)
        kernel.append(steps / (time.perf_counter() - t0))
    t0 = time.perf_counter()
    for k in range(10):
        env.reset(seed=100 + k)
    reset_ms = (time.perf_counter() - t0) / 10 * 1e3
    sps = statistics.median(rates)
    ksps = statistics.median(kernel)
    return {
        "env_steps_per_s": sps,
        "sim_s_per_wall_s": sps * env.dt,
        "kernel_steps_per_s": ksps,
        "kernel_sim_s_per_wall_s": ksps * env.dt,
        "env_overhead_us_per_step": (1.0 / sps - 1.0 / ksps) * 1e6,
        "reset_ms": reset_ms,
        "resets_in_timing": resets,
        "repeats": repeats,
        "steps": steps,
    }


def vector_envs(n_envs: int, steps: int, repeats: int) -> dict:
    """Total steps/s of SB3 SubprocVecEnv and gymnasium AsyncVectorEnv with n_envs workers."""
    import gymnasium as gym
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    import railwind.envs  # noqa: F401

    out = {}
    sb3 = make_vec_env("railwind.envs:SpeedAdvisory-v0", n_envs=n_envs, seed=0, vec_env_cls=SubprocVecEnv)
    sb3.reset()
    rng = np.random.default_rng(0)
    for _ in range(20):
        sb3.step(rng.uniform(-1, 1, (n_envs, 1)).astype(np.float32))
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(steps):
            sb3.step(rng.uniform(-1, 1, (n_envs, 1)).astype(np.float32))
        rates.append(n_envs * steps / (time.perf_counter() - t0))
    sb3.close()
    out["sb3_subproc"] = statistics.median(rates)
    envs = gym.make_vec(
        "railwind/SpeedAdvisory-v0",
        num_envs=n_envs,
        vectorization_mode="async",
        vector_kwargs={"context": "spawn"},
    )
    envs.reset(seed=0)
    for _ in range(20):
        envs.step(rng.uniform(-1, 1, (n_envs, 1)).astype(np.float32))
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(steps):
            envs.step(rng.uniform(-1, 1, (n_envs, 1)).astype(np.float32))
        rates.append(n_envs * steps / (time.perf_counter() - t0))
    envs.close()
    out["gym_async"] = statistics.median(rates)
    dt = 0.1
    return {
        "n_envs": n_envs,
        "sb3_subproc_steps_per_s": out["sb3_subproc"],
        "sb3_subproc_sim_s_per_wall_s": out["sb3_subproc"] * dt,
        "gym_async_steps_per_s": out["gym_async"],
        "gym_async_sim_s_per_wall_s": out["gym_async"] * dt,
    }


def ppo_share(total_timesteps: int, repeats: int, torch_threads: int | None) -> dict:
    """Share of a PPO run's wall time spent in env.step/env.reset (SB3 defaults, one env)."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    class Timed(gym.Wrapper):
        def __init__(self, env):
            super().__init__(env)
            self.seconds = 0.0

        def step(self, action):
            t0 = time.perf_counter()
            try:
                return self.env.step(action)
            finally:
                self.seconds += time.perf_counter() - t0

        def reset(self, **kw):
            t0 = time.perf_counter()
            try:
                return self.env.reset(**kw)
            finally:
                self.seconds += time.perf_counter() - t0

    if torch_threads:
        torch.set_num_threads(torch_threads)
    shares, walls, sps = [], [], []
    for r in range(repeats):
        timed = Timed(_make())
        vec = DummyVecEnv([lambda t=timed: t])
        model = PPO("MlpPolicy", vec, seed=r, device="cpu", verbose=0)
        t0 = time.perf_counter()
        model.learn(total_timesteps=total_timesteps)
        wall = time.perf_counter() - t0
        shares.append(timed.seconds / wall)
        walls.append(wall)
        sps.append(total_timesteps / wall)
    return {
        "total_timesteps": total_timesteps,
        "env_share": statistics.median(shares),
        "wall_s": statistics.median(walls),
        "ppo_steps_per_s": statistics.median(sps),
        "repeats": repeats,
        "torch_threads": torch.get_num_threads(),
    }


def v1_overhead(repeats: int, levels: tuple[int, ...] = (0, 1, 2)) -> dict:
    """Per level: (time of env.step) / (time of its ``Simulator.advance`` call, the bare RK4
    work of that step: 2000 RK4 steps, the wheel forces and the output arrays), summed over an
    episode at a constant 80 km/h advice (approach and exposed section); median over repeats.
    Both times come from the same call, so the machine's load affects them alike."""
    import gymnasium as gym

    import railwind.envs  # noqa: F401

    out = {}
    for level in levels:
        env = gym.make("railwind/SpeedAdvisory-v1", level=level).unwrapped
        action = env.action_for_speed(80.0)
        ratios, env_ms, kernel_ms = [], [], []
        for r in range(repeats + 1):  # repeat 0 warms up (numba cache load, first allocations)
            env.reset(seed=r)
            sim = env.sim
            inside = [0.0]

            def timed(n, v, kappa, cant, _adv=sim.advance, inside=inside, **kw):
                t0 = time.perf_counter()
                try:
                    return _adv(n, v, kappa, cant, **kw)
                finally:
                    inside[0] += time.perf_counter() - t0

            sim.advance = timed
            t_env, steps, done = 0.0, 0, False
            while not done:
                t0 = time.perf_counter()
                *_, te, tr, _ = env.step(action)
                t_env += time.perf_counter() - t0
                steps += 1
                done = te or tr
            del sim.advance
            if r == 0:
                continue
            ratios.append(t_env / inside[0])
            env_ms.append(t_env / steps * 1e3)
            kernel_ms.append(inside[0] / steps * 1e3)
        out[f"level{level}"] = {
            "ratio": statistics.median(ratios),
            "ratios": ratios,
            "env_ms_per_step": statistics.median(env_ms),
            "kernel_ms_per_step": statistics.median(kernel_ms),
            "steps_per_episode": steps,
            "repeats": repeats,
        }
    return out


def native_vector(steps: int, repeats: int, sizes: tuple[int, ...] | None = None) -> dict:
    """Env steps/s of the native v1 vector env at each of ``sizes`` envs (default: two and four
    blocks of the batched kernel, :data:`railwind.physics.batched.W` lanes each; 2 kernel threads) and
    of gymnasium's AsyncVectorEnv with 2 spawned workers (one env each), the same random
    policy and seeds, repeats interleaved; medians and the ratio native / async."""
    import gymnasium as gym

    import railwind.envs  # noqa: F401
    from railwind.physics.batched import W

    sizes = sizes or (2 * W, 4 * W)
    env_id = "railwind/SpeedAdvisory-v1"
    vecs = {
        "async": gym.make_vec(
            env_id, num_envs=2, vectorization_mode="async", vector_kwargs={"context": "spawn"}
        )
    }
    for n in sizes:
        vecs[f"native{n}"] = gym.make_vec(
            env_id, num_envs=n, vectorization_mode="vector_entry_point", threads=2
        )
    rng = np.random.default_rng(0)

    def run(vec, n_steps: int) -> float:
        t0 = time.perf_counter()
        for _ in range(n_steps):
            vec.step(rng.uniform(-0.85, 1.0, vec.action_space.shape).astype(np.float32))
        return vec.num_envs * n_steps / (time.perf_counter() - t0)

    for vec in vecs.values():  # warm-up: workers start, numba cache load, first allocations
        vec.reset(seed=0)
        run(vec, 3)
    rates: dict[str, list[float]] = {k: [] for k in vecs}
    for r in range(repeats):
        for k, vec in vecs.items():
            vec.reset(seed=100 * r)
            rates[k].append(run(vec, steps))
    for vec in vecs.values():
        vec.close()
    med = {k: statistics.median(v) for k, v in rates.items()}
    best = max((k for k in med if k != "async"), key=med.get)
    return {
        "env_steps_per_s": med,
        "rates": rates,
        "best": best,
        "ratio": med[best] / med["async"],
        # the repeats interleave, so each repeat's own ratio is measured under one load
        "ratio_per_repeat_median": statistics.median(
            b / a for b, a in zip(rates[best], rates["async"], strict=True)
        ),
        "steps": steps,
        "repeats": repeats,
        "loadavg_1min": os.getloadavg()[0],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="tiny budget (smoke run)")
    ap.add_argument("--json", help="also write the figures to this file")
    ap.add_argument(
        "--torch-threads",
        type=int,
        default=None,
        help="torch threads of the PPO learner (default: torch's own choice)",
    )
    ap.add_argument("--only", choices=("v1", "native"), help="run one part only")
    args = ap.parse_args()
    steps, repeats, ppo_steps, ppo_rep = (50, 2, 256, 1) if args.quick else (600, 5, 4096, 3)
    res = {}
    if args.only is None:
        _v0_parts(res, steps, repeats, ppo_steps, ppo_rep, args)
    if args.only in (None, "v1"):
        res["v1"] = v1_overhead(2 if args.quick else 5)
        for level, f in res["v1"].items():
            print(
                f"SpeedAdvisory-v1 {level}: env.step {f['env_ms_per_step']:.2f} ms, bare RK4 "
                f"{f['kernel_ms_per_step']:.2f} ms per 1 s step ({f['steps_per_episode']} steps/episode): "
                f"ratio {f['ratio']:.4f} (goal <= 1.15)"
            )
    if args.only in (None, "native"):
        res["native"] = nv = native_vector(*((4, 2) if args.quick else (40, 5)))
        rates = ", ".join(f"{k} {v:.0f}" for k, v in nv["env_steps_per_s"].items())
        print(
            f"SpeedAdvisory-v1 vector envs, env steps/s (medians of {nv['repeats']}): {rates}; "
            f"{nv['best']} / async(2 workers) = {nv['ratio']:.2f} (median of the per-repeat ratios "
            f"{nv['ratio_per_repeat_median']:.2f}; goal >= 3); "
            f"load average {nv['loadavg_1min']:.1f} on {os.cpu_count()} cores"
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=2)


def _v0_parts(res: dict, steps: int, repeats: int, ppo_steps: int, ppo_rep: int, args) -> None:
    n_envs = max(2, os.cpu_count() or 2)
    res["single"] = single_env(steps, repeats)
    s = res["single"]
    print(
        f"one env      : {s['env_steps_per_s']:7.0f} steps/s = "
        f"{s['sim_s_per_wall_s']:6.1f} x real time (goal >= 100 x); reset {s['reset_ms']:.1f} ms"
    )
    print(
        f"  bare kernel: {s['kernel_steps_per_s']:7.0f} control steps/s = "
        f"{s['kernel_sim_s_per_wall_s']:6.1f} x real time; env overhead "
        f"{s['env_overhead_us_per_step']:.0f} us/step"
    )
    res["vector"] = vector_envs(n_envs, steps, repeats)
    v = res["vector"]
    print(
        f"{n_envs} envs (SB3 SubprocVecEnv): {v['sb3_subproc_steps_per_s']:7.0f} steps/s = "
        f"{v['sb3_subproc_sim_s_per_wall_s']:6.1f} x real time"
    )
    print(
        f"{n_envs} envs (gym AsyncVectorEnv): {v['gym_async_steps_per_s']:7.0f} steps/s = "
        f"{v['gym_async_sim_s_per_wall_s']:6.1f} x real time"
    )
    res["ppo"] = ppo_share(ppo_steps, ppo_rep, args.torch_threads)
    p = res["ppo"]
    print(
        f"PPO ({p['total_timesteps']} steps, SB3 defaults, 1 env, {p['torch_threads']} torch "
        f"threads): {p['wall_s']:.1f} s, "
        f"{p['ppo_steps_per_s']:.0f} steps/s; simulator share {100 * p['env_share']:.1f} % "
        "(goal < 50 %)"
    )


if __name__ == "__main__":
    main()

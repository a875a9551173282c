"""Episodes per second of ``agents/evaluate.py``'s engines on SpeedAdvisory-v1, in one run.

    python benchmarks/bench_evaluate.py --episodes 16 --repeats 3 --json

For the committed level-1 model and for a constant advice (``fixed_80``, what an outcome-table
replay runs), the same seeds are run (a) episode by episode on one env (the scalar kernel,
``evaluate.run_episodes``, what ``--engine episode --workers 1`` does) and (b) on
``--lanes`` lanes with one batched-kernel call per control step (``agents/rollouts.py``), with
1 and 2 kernel threads. The repeats are interleaved and the medians reported, with the ratio
to (a) measured in the same run: on a shared machine only the ratio means something. CPU time
of this process is reported beside the wall time (the kernel threads' time counts in it).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

ENV = "railwind/SpeedAdvisory-v1"
MODEL = REPO / "agents" / "models" / "ppo_lag_decide_level1"  # a policy network (the batched lanes)


def main(argv: list[str] | None = None) -> int:
    import numpy as np

    from agents import evaluate as ev
    from agents.rollouts import Job, LaneRunner, run_model

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--episodes", type=int, default=16)
    p.add_argument("--lanes", type=int, default=16)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--base-seed", type=int, default=100_000)
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    cfg, wk = ev.eval_config(ev.build_parser().parse_args(["--env", ENV, "--level", "1"]))
    seeds = [a.base_seed + i for i in range(a.episodes)]
    model = ev.build_policy(str(MODEL), ENV, 1)
    runners = {t: LaneRunner(ENV, cfg, lanes=a.lanes, threads=t) for t in (1, 2)}
    action = runners[1].envs[0].action_for_speed(80.0)

    def episode(spec: str) -> None:
        ev.run_episodes(spec, ENV, 1, cfg, wk, seeds)

    def lanes(kind: str, threads: int) -> None:
        r = runners[threads]
        if kind == "model":
            run_model(model, r, seeds, ev.wrapper_kwargs_for(str(MODEL), wk))
        else:
            r.run([Job(s, action) for s in seeds], lambda j, s: None)

    cases = {
        "model, episode by episode": lambda: episode(str(MODEL)),
        "model, lanes, 1 thread": lambda: lanes("model", 1),
        "model, lanes, 2 threads": lambda: lanes("model", 2),
        "fixed_80, episode by episode": lambda: episode("fixed_80"),
        "fixed_80, lanes, 1 thread": lambda: lanes("fixed", 1),
        "fixed_80, lanes, 2 threads": lambda: lanes("fixed", 2),
    }
    lanes("fixed", 1)  # warm the kernels (numba's cache) and the envs
    wall: dict[str, list[float]] = {k: [] for k in cases}
    cpu: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(a.repeats):
        for name, fn in cases.items():
            t0, c0 = time.perf_counter(), time.process_time()
            fn()
            wall[name].append(time.perf_counter() - t0)
            cpu[name].append(time.process_time() - c0)
    out = {}
    for name in cases:
        base = name.split(",")[0] + ", episode by episode"
        w, b = statistics.median(wall[name]), statistics.median(wall[base])
        out[name] = {
            "episodes_per_s": a.episodes / w,
            "wall_s": w,
            "cpu_s": statistics.median(cpu[name]),
            "speedup_vs_episode": b / w,
        }
        print(f"{name:32s} {a.episodes / w:6.2f} episodes/s  {b / w:5.2f}x  (cpu {out[name]['cpu_s']:.1f} s)")
    try:
        import os

        load = os.getloadavg()[0]
    except OSError:
        load = float(np.nan)
    print(f"load average {load:.1f}; {a.episodes} episodes, {a.lanes} lanes, {a.repeats} repeats")
    if a.json:
        print(json.dumps({"episodes": a.episodes, "lanes": a.lanes, "load": load, "cases": out}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

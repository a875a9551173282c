"""Benchmark of the core simulator (issue 2). A script, not a test: prints figures and ratios.

Figures (medians of repeats, one core):
1. time of one RK4 step of the full nonlinear model (irregularities + turbulent wind + nonlinear
   creep, recording every step) and the real-time factor at the default dt;
2. the same equations integrated by ``scipy.integrate.solve_ivp`` with a plain numpy/Python
   right-hand side (the kernel's source run with ``NUMBA_DISABLE_JIT=1``) at matched accuracy,
   and the speed ratio;
3. the floating-point operation count of one right-hand side (counted dynamically on the
   kernel's source) and the floor it implies at this machine's measured scalar flop rate.

4. the scalar kernel, a C++ -O3 port of the same right-hand side and RK4 step
   (``benchmarks/cpp/rk4_full.cpp``, built with g++ here) and the batched kernel
   (:mod:`railwind.physics.batched`) at several batch sizes, interleaved in one run, with the
   vector-instruction counts of the batched hot loops.

Run: ``python benchmarks/bench_core.py`` (about 3 minutes); ``--json`` prints a JSON summary
last; ``--kernels-only`` runs only part 4.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

import numpy as np

SPEED_MS = 120 / 3.6
KAPPA, CANT = 1 / 6250.0, 0.0873


def build(dt_s: float = 5e-4):
    """A simulator of the full model on fully developed irregularities in turbulent 90° wind."""
    from railwind.physics.irregularities import generate_irregularities
    from railwind.physics.params import preset, switch_preset
    from railwind.physics.simulator import Simulator, WindInput
    from railwind.physics.wind import generate_turbulence

    profile = generate_irregularities("low", np.random.default_rng(1), 3000.0)
    sim = Simulator(preset(), switch_preset("physical"), dt_s, profile)
    sim.x = sim.equilibrium(SPEED_MS, KAPPA, CANT)
    sim.s_m = 60.0
    u, w = generate_turbulence(10.0, 80.0, 0.05, np.random.default_rng(2))
    sim.wind = WindInput(0.0, 0.05, 10.0 + u, w, 90.0)
    return sim


def time_rk4(repeats: int, steps: int) -> dict:
    sim = build()
    sim.advance(10, SPEED_MS, KAPPA, CANT)  # compile / load cache
    per_step = {}
    for rec, label in ((1, "recording every step"), (10**9, "no recording")):
        ts, cpu = [], []
        for _ in range(repeats):
            s = build()
            t0, c0 = time.perf_counter(), time.process_time()
            chunk = s.advance(steps, SPEED_MS, KAPPA, CANT, record_every=rec)
            ts.append((time.perf_counter() - t0) / steps)
            cpu.append((time.process_time() - c0) / steps)
            assert chunk.status == 0, chunk.status
        # CPU time as well as wall time: on a shared machine the wall clock includes waiting
        per_step[label] = statistics.median(ts)
        per_step[label + ", CPU time"] = statistics.median(cpu)
    return per_step


def matched_tolerance(T: float) -> tuple[float, float, float, int]:
    """(RK4 error, scipy rtol with error <= RK4's, that error, its nfev) over T seconds,
    errors relative to a DOP853 rtol 1e-11 reference (state 2-norm)."""
    from scipy.integrate import solve_ivp

    sim = build()
    x0 = sim.x.copy()

    def f(t, x):
        return sim.derivative(t, x, SPEED_MS, KAPPA, CANT)

    ref = solve_ivp(f, (0, T), x0, method="DOP853", rtol=1e-11, atol=1e-14).y[:, -1]
    s2 = build()
    s2.advance(int(round(T / s2.dt_s)), SPEED_MS, KAPPA, CANT, record_every=10**9)
    e_rk4 = np.linalg.norm(s2.x - ref) / np.linalg.norm(ref)
    for rtol in (1e-3, 3e-4, 1e-4, 3e-5, 1e-5, 3e-6, 1e-6, 3e-7, 1e-7, 3e-8, 1e-8):
        sol = solve_ivp(f, (0, T), x0, method="RK45", rtol=rtol, atol=rtol * 1e-3)
        e = np.linalg.norm(sol.y[:, -1] - ref) / np.linalg.norm(ref)
        if e <= e_rk4:
            return e_rk4, rtol, e, sol.nfev
    return e_rk4, 1e-8, e, sol.nfev


SCIPY_CHILD = r"""
import json, sys, time
sys.path.insert(0, {bench_dir!r})
from bench_core import build, SPEED_MS, KAPPA, CANT
from scipy.integrate import solve_ivp
sim = build()
f = lambda t, x: sim.derivative(t, x, SPEED_MS, KAPPA, CANT)
t0 = time.perf_counter()
sol = solve_ivp(f, (0, {T}), sim.x.copy(), method="RK45", rtol={rtol}, atol={rtol} * 1e-3)
print(json.dumps(dict(wall=time.perf_counter() - t0, nfev=sol.nfev)))
"""


def time_scipy_python(T: float, rtol: float) -> dict:
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    code = SCIPY_CHILD.format(bench_dir=os.path.dirname(os.path.abspath(__file__)), T=T, rtol=rtol)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


FLOP_CHILD = r"""
import json, math, sys
sys.path.insert(0, {bench_dir!r})
import numpy as np
from bench_core import build, SPEED_MS, KAPPA, CANT
import railwind.physics.equations as eq
import railwind.physics.irregularities as irr

COUNT = dict(add=0, mul=0, div=0, sqrt=0, trig=0)


class CF(float):
    # a float that counts the arithmetic done on it (the kernel's source runs as plain Python)
    def _op(kind):
        def f(self, other, _k=kind, _name=None):
            COUNT[_k] += 1
            return CF(getattr(float, f.__name__)(self, other))
        return f
    __add__ = _op("add"); __add__.__name__ = "__add__"
    __radd__ = _op("add"); __radd__.__name__ = "__radd__"
    __sub__ = _op("add"); __sub__.__name__ = "__sub__"
    __rsub__ = _op("add"); __rsub__.__name__ = "__rsub__"
    __mul__ = _op("mul"); __mul__.__name__ = "__mul__"
    __rmul__ = _op("mul"); __rmul__.__name__ = "__rmul__"
    __truediv__ = _op("div"); __truediv__.__name__ = "__truediv__"
    __rtruediv__ = _op("div"); __rtruediv__.__name__ = "__rtruediv__"

    def __neg__(self):
        return CF(-float(self))  # a sign flip, not counted


class CountingMath:
    def __getattr__(self, name):
        fn = getattr(math, name)
        def wrapped(*a):
            COUNT["sqrt" if name == "sqrt" else "trig"] += 1
            return CF(fn(*[float(v) for v in a]))
        return wrapped if name in ("sqrt", "cos", "sin", "atan2") else fn


eq.math = CountingMath()
sim = build()
x = sim.equilibrium(SPEED_MS, KAPPA, CANT) + 1e-4
obj = lambda a: np.array([CF(v) for v in np.ravel(a)], dtype=object).reshape(np.shape(a))
w = sim.wind
args = [0.3, obj(x), obj(np.zeros(62)), obj(sim.packed_params), obj(sim._minv), CF(SPEED_MS),
        CF(KAPPA), CF(CANT), CF(0.0), CF(0.0), CF(sim._irr[0]), CF(sim._irr[1]), obj(sim._irr[2]),
        obj(sim._irr[3]), CF(w.t0_s), CF(w.dt_s), obj(w.along_ms), obj(w.vertical_ms),
        CF(math.radians(w.angle_deg)), obj(sim._aero_tab), obj(np.zeros((5, 8))),
        obj(np.zeros(sim._work.shape)), obj(np.zeros(5))]
for k in COUNT:
    COUNT[k] = 0  # the equilibrium solve above also went through the counting math
eq.rhs(*args)
print(json.dumps(COUNT))
"""


def count_flops() -> dict:
    """Dynamic count of the floating-point operations of one right-hand side evaluation.

    The kernel's own source runs as plain Python (``NUMBA_DISABLE_JIT=1``) on arrays of a float
    subclass that counts every +, -, *, / (and sqrt, sin/cos/atan2 through a counting ``math``);
    negations and comparisons are not counted. A compiled kernel can fuse a*b+c into one FMA
    instruction, but it is still 2 flops.
    """
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    code = FLOP_CHILD.format(bench_dir=os.path.dirname(os.path.abspath(__file__)))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    counts = json.loads(out.stdout.strip().splitlines()[-1])
    counts["flops_per_rhs"] = sum(counts.values())
    return counts


def scalar_flop_rate() -> float:
    """Measured scalar double-precision flop rate [flop/s] of one core (8 independent FMA
    chains, numba, no SIMD across chains forced)."""
    from numba import njit

    @njit(fastmath=True)
    def kernel(n, a, b):
        x0 = x1 = x2 = x3 = x4 = x5 = x6 = x7 = 1.0
        for _ in range(n):
            x0 = x0 * a + b
            x1 = x1 * a + b
            x2 = x2 * a + b
            x3 = x3 * a + b
            x4 = x4 * a + b
            x5 = x5 * a + b
            x6 = x6 * a + b
            x7 = x7 * a + b
        return x0 + x1 + x2 + x3 + x4 + x5 + x6 + x7

    n = 20_000_000
    kernel(10, 0.999999, 1e-7)
    ts = []
    for _ in range(5):
        t0 = time.perf_counter()
        kernel(n, 0.999999, 1e-7)
        ts.append(time.perf_counter() - t0)
    return 16 * n / statistics.median(ts)


# ---------------------------------------------------------------------------------------------
# C++ -O3 port of the same right-hand side and RK4 step (benchmarks/cpp/rk4_full.cpp)
# ---------------------------------------------------------------------------------------------
CPP_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "cpp")
CPP_FLAGS = ["-O3", "-march=native", "-ffp-contract=off", "-std=c++17"]


def build_cpp(workdir: str) -> str | None:
    """Compile the C++ port into ``workdir``; None (with a note) if g++ is missing or fails.

    ``params_index.h`` is generated from :mod:`railwind.physics.params`, so the port reads the
    packed parameter array with the package's own indices. ``-ffp-contract=off``: no fused
    multiply-add, like numba without fast-math, so both compute the same IEEE operations.
    """
    import shutil

    from railwind.physics import params as P

    if shutil.which("g++") is None:
        print("  g++ not found: C++ comparison skipped")
        return None
    names = [n for n in dir(P) if n[:2] in ("P_", "S_") and isinstance(getattr(P, n), int)]
    with open(os.path.join(workdir, "params_index.h"), "w") as f:
        f.write("#pragma once\n// generated by benchmarks/bench_core.py from railwind.physics.params\n")
        f.writelines(f"constexpr int {n} = {getattr(P, n)};\n" for n in sorted(names))
    exe = os.path.join(workdir, "rk4_full")
    cmd = ["g++", *CPP_FLAGS, "-I", workdir, os.path.join(CPP_DIR, "rk4_full.cpp"), "-o", exe]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        print("  C++ build failed: " + res.stderr[-500:])
        return None
    return exe


def write_cpp_input(sim, path: str) -> None:
    """The simulator's inputs as the blocks ``rk4_full.cpp`` reads ([int64 count, float64 ...])."""
    w = sim.wind
    s0, ds, val, slope = sim._irr
    scalars = [SPEED_MS, KAPPA, CANT, sim.s_m, s0, ds, w.t0_s, w.dt_s, np.radians(w.angle_deg), sim.dt_s]
    blocks = [
        scalars,
        sim.packed_params,
        sim._minv,
        sim.x,
        val,
        slope,
        w.along_ms,
        w.vertical_ms,
        sim._aero_tab,
    ]
    with open(path, "wb") as f:
        for b in blocks:
            a = np.ascontiguousarray(b, dtype=np.float64).ravel()
            f.write(np.int64(a.size).tobytes())
            f.write(a.tobytes())


def run_cpp(exe: str, workdir: str, steps: int, repeats: int = 1) -> tuple[list[float], np.ndarray]:
    """(µs per step of each repeat, final state) of the C++ port from :func:`build`'s start."""
    inp, out = os.path.join(workdir, "in.bin"), os.path.join(workdir, "out.bin")
    write_cpp_input(build(), inp)
    res = subprocess.run([exe, inp, str(steps), str(repeats), out], capture_output=True, text=True)
    times = [float(v) for v in res.stdout.split()]
    return times, np.fromfile(out, dtype=np.float64)[:62]


# ---------------------------------------------------------------------------------------------
# Scalar, C++ and batched kernels side by side (issue 11)
# ---------------------------------------------------------------------------------------------
def _scalar_step(steps: int) -> float:
    """CPU µs per RK4 step of the scalar kernel, recording state, wheels and loads every step."""
    sim = build()
    sim.advance(1, SPEED_MS, KAPPA, CANT)
    c0 = time.process_time()
    sim.advance(steps, SPEED_MS, KAPPA, CANT, record_every=1)
    return (time.process_time() - c0) / steps * 1e6


def _batch(n: int, threads: int):
    """A batch of ``n`` vehicles of :func:`build`, each its own irregularity and wind record
    (the same realisation, so the lanes do the same work as the scalar run), inputs packed."""
    from railwind.physics.batched import BatchSimulator

    b = BatchSimulator([build() for _ in range(n)], threads=threads)
    b.advance(1, SPEED_MS, KAPPA, CANT)  # packs the inputs (a one-off per batch)
    return b


def _batched_step(b, steps: int, wall: bool = False) -> float:
    """µs per vehicle-RK4-step of a batch (CPU time, or wall time when threads run)."""
    clock = time.perf_counter if wall else time.process_time
    c0 = clock()
    b.advance(steps, SPEED_MS, KAPPA, CANT, record_every=1)
    return (clock() - c0) / steps / len(b) * 1e6


def kernels_side_by_side(repeats: int, steps: int, sizes=(8, 16, 32, 64)) -> dict:
    """Interleaved repeats of the scalar kernel, the C++ port and the batched kernel at several
    batch sizes (one thread, then all cores); medians. The batched lanes are checked bit for
    bit against the scalar kernel once."""
    import tempfile

    from railwind.physics import batched

    n_cpu = os.cpu_count() or 1
    work = tempfile.mkdtemp(prefix="railwind-cpp-")
    exe = build_cpp(work)
    check = _batch(8, 1)
    ref = build()
    check.advance(500, SPEED_MS, KAPPA, CANT)
    for n in (1, 500):  # the same calls as the batch (time is t_start + step dt within a call)
        ref.advance(n, SPEED_MS, KAPPA, CANT)
    identical = all(np.array_equal(s.x, ref.x) for s in check.sims)
    batches = {n: _batch(n, 1) for n in sizes}
    rows: dict[str, list[float]] = {"scalar": [], "cpp": []}
    for _ in range(repeats):
        rows["scalar"].append(_scalar_step(steps))
        if exe:
            rows["cpp"].append(run_cpp(exe, work, steps, 1)[0][0])
        for n, b in batches.items():
            rows.setdefault(f"batch{n}", []).append(_batched_step(b, max(steps // n, 500)))
    med = {k: statistics.median(v) for k, v in rows.items() if v}
    best = min(sizes, key=lambda n: med[f"batch{n}"])
    all_cores = _batch(best * n_cpu, n_cpu)
    par = [_batched_step(all_cores, max(steps // (best * n_cpu), 500), wall=True) for _ in range(repeats)]
    counts = {
        f.__name__: batched.packed_instruction_counts(f)
        for f in (batched.batch_contact, batched.batch_suspension)
    }
    return dict(
        med=med,
        best=best,
        all_cores=statistics.median(par),
        threads=n_cpu,
        identical=identical,
        counts=counts,
        cpp=bool(exe),
    )


def report_kernels(k: dict, repeats: int) -> dict:
    med = k["med"]
    scalar, best = med["scalar"], med[f"batch{k['best']}"]
    print(
        f"kernels side by side (CPU time, medians of {repeats} interleaved repeats, recording "
        "state, wheels and loads every step):"
    )
    print(f"  scalar numba kernel      : {scalar:6.3f} µs per RK4 step")
    if "cpp" in med:
        print(
            f"  C++ -O3 port             : {med['cpp']:6.3f} µs per RK4 step "
            f"(g++ {' '.join(CPP_FLAGS)}); scalar/C++ = {scalar / med['cpp']:.2f}"
        )
    for key, v in med.items():
        if key.startswith("batch"):
            print(
                f"  batched, {key[5:]:>3s} vehicles   : {v:6.3f} µs per vehicle-step, "
                f"{scalar / v:4.2f}x the scalar kernel"
            )
    print(
        f"  batched, {k['best'] * k['threads']} vehicles on {k['threads']} threads: "
        f"{k['all_cores']:6.3f} µs per vehicle-step (wall time)"
    )
    print(f"  lanes bit-identical to the scalar kernel: {k['identical']}")
    for name, c in k["counts"].items():
        print(f"  {name}: {c['packed']} packed ymm/zmm double ops ({c['zmm']} zmm), {c['scalar']} scalar")
    out = dict(
        scalar_us_per_step=scalar,
        batched_us_per_vehicle_step=best,
        batch_size=k["best"],
        threads=k["threads"],
        batched_us_per_vehicle_step_all_cores=k["all_cores"],
        batched_speedup_vs_scalar=scalar / best,
        batched_lanes_bit_identical=k["identical"],
        load_average_1min=os.getloadavg()[0],
    )
    if "cpp" in med:
        out.update(cpp_us_per_step=med["cpp"], scalar_over_cpp=scalar / med["cpp"])
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--scipy-span-s", type=float, default=0.05, help="simulated span for scipy")
    ap.add_argument("--json", action="store_true", help="print a JSON summary last")
    ap.add_argument("--kernels-only", action="store_true", help="only the scalar/C++/batched comparison")
    args = ap.parse_args(argv)
    load0 = os.getloadavg()[0]
    kernels = report_kernels(kernels_side_by_side(args.repeats, args.steps), args.repeats)
    if args.kernels_only:
        print(f"load average at start: {load0:.2f} on {os.cpu_count()} cores")
        if args.json:
            print(json.dumps(kernels))
        return

    dt = 5e-4
    rk = time_rk4(args.repeats, args.steps)
    step = rk["recording every step"]
    print(f"load average at start: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    print("RK4 step, full nonlinear model (irregularities, turbulent wind, nonlinear creep):")
    for label, v in rk.items():
        print(f"  {label:22s}: {v * 1e6:6.2f} µs per step (median of {args.repeats})")
    print(f"  real-time factor at dt = {dt:g} s: {dt / step:7.1f}x")

    e_rk4, rtol, e_sp, nfev = matched_tolerance(0.2)
    py = time_scipy_python(args.scipy_span_s, rtol)
    py_per_sim_s = py["wall"] / args.scipy_span_s
    rk_per_sim_s = step / dt
    print("scipy.integrate.solve_ivp (RK45), plain Python/numpy right-hand side (NUMBA_DISABLE_JIT):")
    print(
        f"  matched accuracy over 0.2 s: RK4 rel. error {e_rk4:.2e}; RK45 rtol {rtol:g} gives "
        f"{e_sp:.2e} with {nfev} evaluations"
    )
    print(
        f"  wall time per simulated second: scipy {py_per_sim_s:9.2f} s, railwind "
        f"{rk_per_sim_s:.4f} s -> railwind is {py_per_sim_s / rk_per_sim_s:,.0f}x faster"
    )

    fl = count_flops()
    rate = scalar_flop_rate()
    per_step = 4 * fl["flops_per_rhs"]
    print("floating-point operations of one right-hand side (counted dynamically):")
    kinds = ", ".join(f"{k} {v}" for k, v in fl.items() if k != "flops_per_rhs")
    print(f"  per right-hand side: {fl['flops_per_rhs']} ({kinds})")
    print(f"  per RK4 step: {per_step} + {4 * 62 * 2 + 62 * 4} state updates")
    print(
        f"  measured scalar flop rate of this core: {rate / 1e9:.2f} Gflop/s -> floor "
        f"{per_step / rate * 1e6:.2f} µs per step; measured/floor = {step / (per_step / rate):.1f}"
    )
    if args.json:
        kernels.update(flops_per_rhs=fl["flops_per_rhs"], load_average_at_start=load0)
        print(json.dumps(kernels))


if __name__ == "__main__":
    main()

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
   (``benchmarks/cpp/rk4_full.cpp``, built with g++ here as a shared library and called
   in-process through ctypes) and the batched kernel (:mod:`railwind.physics.batched`),
   interleaved in ~60 ms chunks over 31 rounds in a rotating order, so that a slow stretch of a
   few seconds (another process, a frequency change) touches all of them alike; the figures are
   CPU times of the calling thread, and the ratios are medians of the per-round ratios. Also
   the best batch size, the all-cores figure, the vector-instruction counts of the batched hot
   loops and, with ``--avx512``, the batched kernel with 512-bit vectors in a child process.
   ``--compare-src OLD/src`` adds the scalar and the batched kernel of another checkout (child
   processes); ``--batched-child`` this tree's batched kernel in a child process as well (the
   in-process figure has varied by up to 1.5x with the process's allocation history, a child's
   of the same code much less).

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
# C++ -O3 port of the same right-hand side and RK4 step (benchmarks/cpp/rk4_full.cpp), in-process
# ---------------------------------------------------------------------------------------------
CPP_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "cpp")
CPP_FLAGS = ["-O3", "-march=native", "-ffp-contract=off", "-std=c++17"]


def build_cpp(workdir: str):
    """Compile the C++ port as a shared library in ``workdir`` and load it (ctypes); None (with a
    note) if g++ is missing or fails.

    ``params_index.h`` is generated from :mod:`railwind.physics.params`, so the port reads the
    packed parameter array with the package's own indices. ``-ffp-contract=off``: no fused
    multiply-add, like numba without fast-math, so both compute the same IEEE operations.
    """
    import ctypes
    import shutil

    from railwind.physics import params as P

    if shutil.which("g++") is None:
        print("  g++ not found: C++ comparison skipped")
        return None
    names = [n for n in dir(P) if n[:2] in ("P_", "S_") and isinstance(getattr(P, n), int)]
    with open(os.path.join(workdir, "params_index.h"), "w") as f:
        f.write("#pragma once\n// generated by benchmarks/bench_core.py from railwind.physics.params\n")
        f.writelines(f"constexpr int {n} = {getattr(P, n)};\n" for n in sorted(names))
    so = os.path.join(workdir, "librk4_full.so")
    src = os.path.join(CPP_DIR, "rk4_full.cpp")
    cmd = ["g++", *CPP_FLAGS, "-shared", "-fPIC", "-DRK4_NO_MAIN", "-I", workdir, src, "-o", so]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        print("  C++ build failed: " + res.stderr[-500:])
        return None
    lib = ctypes.CDLL(so)
    ptr, lng = ctypes.c_void_p, ctypes.c_long
    lib.rk4_create.restype = ptr
    lib.rk4_create.argtypes = [ptr, ptr, lng, ptr, ptr, ptr, lng, ptr, ptr, lng, ptr, lng]
    lib.rk4_run.restype = ctypes.c_int
    lib.rk4_run.argtypes = [ptr, ptr, lng, ptr, ptr, ptr, ptr]
    lib.rk4_free.argtypes = [ptr]
    return lib


class ScalarRun:
    """The scalar kernel (``Simulator.advance``) from :func:`build`'s start, recording state,
    wheels and loads every step; each call starts again from the same state."""

    def __init__(self) -> None:
        self.sim = build()
        self.start = (self.sim.x.copy(), self.sim.s_m, self.sim.events.copy())

    def __call__(self, steps: int) -> np.ndarray:
        sim, (x0, s0, ev0) = self.sim, self.start
        sim.x[:], sim.t_s, sim.s_m, sim.events[:] = x0, 0.0, s0, ev0
        chunk = sim.advance(steps, SPEED_MS, KAPPA, CANT, record_every=1)
        assert chunk.status == 0, chunk.status
        return sim.x


class CppRun:
    """The C++ port on :func:`build`'s inputs, called in-process through ctypes (which releases
    the GIL, nothing else), into fresh output arrays of the shapes ``Simulator.advance``
    allocates, so both pay the same memory traffic."""

    def __init__(self, lib) -> None:
        sim = build()
        w = sim.wind
        s0, ds, val, slope = sim._irr
        scalars = [SPEED_MS, KAPPA, CANT, sim.s_m, s0, ds, w.t0_s, w.dt_s, np.radians(w.angle_deg), sim.dt_s]
        keep = [
            np.ascontiguousarray(a, dtype=np.float64)
            for a in (
                scalars,
                sim.packed_params,
                sim._minv,
                val,
                slope,
                w.along_ms,
                w.vertical_ms,
                sim._aero_tab,
            )
        ]
        self._keep, self.lib = keep, lib  # the arrays outlive the handle (it copies them anyway)
        sc, p, minv, val, slope, along, vert, tab = (a.ctypes.data for a in keep)
        self.handle = lib.rk4_create(
            sc,
            p,
            keep[1].size,
            minv,
            val,
            slope,
            keep[3].shape[1],
            along,
            vert,
            keep[5].size,
            tab,
            keep[7].shape[1],
        )
        self.start = (sim.x.copy(), sim.events.copy())

    def __call__(self, steps: int) -> np.ndarray:
        x, ev = self.start[0].copy(), self.start[1].copy()
        out_x = np.empty((steps + 1, 62))
        out_wheel = np.empty((steps + 1, 5, 8))
        out_aero = np.empty((steps + 1, 5))
        st = self.lib.rk4_run(
            self.handle,
            x.ctypes.data,
            steps,
            out_x.ctypes.data,
            out_wheel.ctypes.data,
            out_aero.ctypes.data,
            ev.ctypes.data,
        )
        assert st == 0, st
        return x


class BatchRun:
    """A batch of ``n`` vehicles of :func:`build`, each its own irregularity and wind record (the
    same realisation, so the lanes do the scalar run's work), restarted from the same state on
    each call; the inputs are packed once, before timing."""

    def __init__(self, n: int, threads: int) -> None:
        from railwind.physics.batched import BatchSimulator

        self.b = BatchSimulator([build() for _ in range(n)], threads=threads)
        self.start = [(s.x.copy(), s.s_m, s.events.copy()) for s in self.b.sims]
        self(1)  # packs the inputs (a one-off per batch)

    def __call__(self, steps: int) -> np.ndarray:
        for s, (x0, s0, ev0) in zip(self.b.sims, self.start, strict=True):
            s.x[:], s.t_s, s.s_m, s.events[:] = x0, 0.0, s0, ev0
        self.b.advance(steps, SPEED_MS, KAPPA, CANT, record_every=1)
        return self.b.sims[0].x


OTHER_CHILD = r"""
import sys, time
sys.path.insert(0, {bench_dir!r})
from bench_core import BatchRun, ScalarRun, keep_freed_memory
keep_freed_memory()
lanes = int(sys.stdin.readline())
run = ScalarRun() if lanes == 0 else BatchRun(lanes, 1)
run(10)
print("ready", flush=True)
for line in sys.stdin:
    steps = int(line)
    c0, t0 = time.thread_time(), time.perf_counter()
    run(steps)
    print(time.thread_time() - c0, time.perf_counter() - t0, flush=True)
"""


class OtherRun:
    """The scalar or the batched kernel of another source tree (``src`` of an older commit, or of
    a variant; :meth:`build` says which, and how many lanes) in a child process (with extra
    environment variables ``env``, such as ``NUMBA_CPU_FEATURES``) that runs a chunk when told,
    so it interleaves with this process's figures. Its clocks are read in the child.

    The process starts here and builds its run when :meth:`build` gives it the lane count, so
    that all children can be started before this process allocates any batch: a fork after the
    allocation cost this process's batch its transparent huge pages (the written arrays are
    copy-on-write after a fork; the kernel splits their 2 MB pages on the next write) and
    0.66-0.70 against 0.58-0.62 µs per vehicle-step (in-process against a child, same code,
    interleaved, pinned), which made the JSON's in-process figure the slow one in every run."""

    def __init__(self, src: str, env: dict | None = None) -> None:
        env = dict(os.environ, PYTHONPATH=src, **(env or {}))
        code = OTHER_CHILD.format(bench_dir=os.path.dirname(os.path.abspath(__file__)))
        self.proc = subprocess.Popen(
            [sys.executable, "-c", code], env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
        )

    def build(self, lanes: int = 0) -> OtherRun:
        """Build the scalar run (0) or a batch of ``lanes`` vehicles in the child; wait for it."""
        self.proc.stdin.write(f"{lanes}\n")
        self.proc.stdin.flush()
        if self.proc.stdout.readline().strip() != "ready":
            raise RuntimeError(f"benchmark child ({lanes} lanes) did not start")
        return self

    def timed(self, steps: int) -> tuple[float, float]:
        self.proc.stdin.write(f"{steps}\n")
        self.proc.stdin.flush()
        cpu, wall = self.proc.stdout.readline().split()
        return float(cpu), float(wall)

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait()


def keep_freed_memory() -> bool:
    """Keep freed memory in this process's heap (glibc ``mallopt``: no ``mmap`` for large blocks,
    no trimming), so that after a warm-up round no kernel's output arrays cost page faults. On
    this VM a first touch costs about 30 µs per 4 KB page (measured with ``ru_minflt``): a fresh
    50 MB record would double a 60 ms chunk, and which chunk meets fresh memory depends on the
    allocation history, not on the kernel. False where glibc is not there."""
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c"))
        m_trim_threshold, m_mmap_max = -1, -4
        return bool(libc.mallopt(m_mmap_max, 0)) and bool(libc.mallopt(m_trim_threshold, 2**31 - 1))
    except (OSError, AttributeError):
        return False


def _timed(run, steps: int) -> tuple[float, float]:
    """(CPU time of this thread, wall time) [s] of one chunk. The kernels run on the calling
    thread (numba, ctypes); a threaded batch is timed by wall time only."""
    if isinstance(run, OtherRun):
        return run.timed(steps)
    c0, t0 = time.thread_time(), time.perf_counter()
    run(steps)
    return time.thread_time() - c0, time.perf_counter() - t0


def _chunk_steps(run, per_call: int, chunk_s: float) -> int:
    """Steps per call that take about ``chunk_s`` seconds (from a short trial call)."""
    trial = max(50, per_call // 20)
    _timed(run, trial)
    dt = _timed(run, trial)[1]
    return max(20, int(trial * chunk_s / max(dt, 1e-6)))


def interleaved(runs: dict, per_step: dict, rounds: int, chunk_s: float) -> dict[str, np.ndarray]:
    """``rounds`` rounds, each one chunk of every run in a rotating order (so a slow stretch of a
    few seconds touches all of them alike); returns per run an array (rounds, 2) of CPU and
    wall µs per step (per vehicle-step for a batch: ``per_step`` is the lane count)."""
    names = list(runs)
    steps = {k: _chunk_steps(runs[k], 20000 // per_step[k], chunk_s) for k in names}
    out = {k: np.empty((rounds, 2)) for k in names}
    for r in range(rounds):
        order = names[r % len(names) :] + names[: r % len(names)]
        if r % 2:
            order.reverse()
        for k in order:
            cpu, wall = _timed(runs[k], steps[k])
            out[k][r] = cpu * 1e6 / steps[k] / per_step[k], wall * 1e6 / steps[k] / per_step[k]
    return out


def _median_ratio(num: np.ndarray, den: np.ndarray) -> tuple[float, float, float]:
    """Median and quartiles of the per-round ratios num/den."""
    q = np.quantile(num / den, [0.5, 0.25, 0.75])
    return float(q[0]), float(q[1]), float(q[2])


def features_512() -> str:
    """``NUMBA_CPU_FEATURES`` for 512-bit vectors: this CPU's features without LLVM's
    preference for 256-bit vectors (process-wide, so only a child process gets it)."""
    import llvmlite.binding as ll

    ll.initialize_native_target()
    return ll.get_host_cpu_features().flatten() + ",-prefer-256-bit"


def kernels_side_by_side(
    rounds: int, chunk_ms: float, sizes=(32, 64, 128), other_src=None, avx512=False, batched_child=False
) -> dict:
    """The scalar kernel, the C++ port (in-process) and the batched kernel at its best batch size,
    interleaved in short chunks over many rounds; per-round ratios and medians. The best batch
    size comes from a first interleaved pass over ``sizes``; the all-cores figure from a third
    pass (one thread against all cores, wall time). The C++ port's final state and the batched
    lanes are checked bit for bit against the scalar kernel."""
    import tempfile

    import railwind
    from railwind.physics import batched

    n_cpu = os.cpu_count() or 1
    chunk_s = chunk_ms * 1e-3
    kept = keep_freed_memory()
    lib = build_cpp(tempfile.mkdtemp(prefix="railwind-cpp-"))
    # every child process first, before this process allocates a batch (OtherRun's docstring)
    src = os.path.dirname(os.path.dirname(os.path.abspath(railwind.__file__)))
    children = {}
    if other_src:
        children["other"], children["other_batched"] = OtherRun(other_src), OtherRun(other_src)
    if avx512:
        children["batched512"] = OtherRun(src, env={"NUMBA_CPU_FEATURES": features_512()})
    if batched_child:
        children["batched_child"] = OtherRun(src)
    scalar = ScalarRun()
    cpp = CppRun(lib) if lib is not None else None
    ref = build()
    check = BatchRun(8, 1)
    check(500)
    ref_x = ScalarRun()(500)
    identical = all(np.array_equal(s.x, ref_x) for s in check.b.sims)
    cpp_identical = cpp is not None and np.array_equal(cpp(2000), ScalarRun()(2000))
    del ref
    size_rounds = max(5, rounds // 4)
    by_size = interleaved({n: BatchRun(n, 1) for n in sizes}, {n: n for n in sizes}, size_rounds, chunk_s)
    best = min(sizes, key=lambda n: float(np.median(by_size[n][:, 0])))
    runs = {"scalar": scalar, "batched": BatchRun(best, 1)}
    if cpp is not None:
        runs["cpp"] = cpp
    for name, child in children.items():
        runs[name] = child.build(0 if name == "other" else best)
    per = {k: (best if "batched" in k else 1) for k in runs}
    rows = interleaved(runs, per, rounds, chunk_s)
    for run in runs.values():
        if isinstance(run, OtherRun):
            run.close()
    par = interleaved(
        {"one": runs["batched"], "all": BatchRun(best * n_cpu, n_cpu)},
        {"one": best, "all": best * n_cpu},
        size_rounds,
        chunk_s,
    )
    counts = {
        f.__name__: batched.packed_instruction_counts(f)
        for f in (batched.batch_contact, batched.batch_suspension)
    }
    return dict(
        rows=rows,
        by_size=by_size,
        best=best,
        par=par,
        threads=n_cpu,
        identical=identical,
        cpp_identical=cpp_identical,
        counts=counts,
        rounds=rounds,
        size_rounds=size_rounds,
        chunk_ms=chunk_ms,
        kept=kept,
    )


def report_kernels(k: dict) -> dict:
    rows, best = k["rows"], k["best"]
    med = {name: float(np.median(v[:, 0])) for name, v in rows.items()}
    s, b = rows["scalar"][:, 0], rows["batched"][:, 0]
    print(
        f"kernels side by side: {k['rounds']} rounds of interleaved ~{k['chunk_ms']:g} ms chunks "
        "(rotating order), recording state, wheels and loads every step; CPU time of the calling "
        "thread, medians over rounds and median [quartiles] of the per-round ratios; freed memory "
        f"kept in the heap: {k['kept']}:"
    )
    print(f"  scalar numba kernel      : {med['scalar']:6.3f} µs per RK4 step")
    out = {}
    if "cpp" in rows:
        r = _median_ratio(s, rows["cpp"][:, 0])
        rw = _median_ratio(rows["scalar"][:, 1], rows["cpp"][:, 1])[0]
        print(
            f"  C++ -O3 port (ctypes)    : {med['cpp']:6.3f} µs per RK4 step (g++ {' '.join(CPP_FLAGS)}); "
            f"scalar/C++ = {r[0]:.3f} [{r[1]:.3f}, {r[2]:.3f}] (wall time: {rw:.3f}); same final state: "
            f"{k['cpp_identical']}"
        )
        out.update(cpp_us_per_step=med["cpp"], scalar_over_cpp=r[0], scalar_over_cpp_wall=rw)
    if "other" in rows:
        r = _median_ratio(s, rows["other"][:, 0])
        print(
            f"  scalar kernel of the other tree: {med['other']:6.3f} µs; "
            f"this/other = {r[0]:.3f} [{r[1]:.3f}, {r[2]:.3f}]"
        )
        out.update(other_scalar_us_per_step=med["other"], scalar_over_other=r[0])
    r = _median_ratio(s, b)
    rw = _median_ratio(rows["scalar"][:, 1], rows["batched"][:, 1])[0]
    print(
        f"  batched, {best:3d} vehicles   : {med['batched']:6.3f} µs per vehicle-step, "
        f"{r[0]:.3f}x [{r[1]:.3f}, {r[2]:.3f}] the scalar kernel (wall time: {rw:.3f}x)"
    )
    for key, what in (
        ("other_batched", "batched kernel of the other tree (a child process)"),
        ("batched_child", "batched kernel of this tree in a child process"),
    ):
        if key in rows:
            r = _median_ratio(s, rows[key][:, 0])
            m = float(np.median(rows[key][:, 0]))
            ratio = f"{r[0]:.3f}x [{r[1]:.3f}, {r[2]:.3f}]"
            print(f"  {what}: {m:6.3f} µs per vehicle-step, {ratio} the scalar kernel")
            out.update({f"{key}_us_per_vehicle_step": m, f"{key}_speedup_vs_scalar": r[0]})
    if "batched512" in rows:
        r = _median_ratio(s, rows["batched512"][:, 0])
        m512 = float(np.median(rows["batched512"][:, 0]))
        print(
            f"  batched, 512-bit vectors : {m512:6.3f} µs per vehicle-step, {r[0]:.3f}x "
            f"[{r[1]:.3f}, {r[2]:.3f}] the scalar kernel (a child process with NUMBA_CPU_FEATURES=...,"
            "-prefer-256-bit)"
        )
        out.update(batched512_us_per_vehicle_step=m512, batched512_speedup_vs_scalar=r[0])
    sizes = ", ".join(f"{n}: {np.median(v[:, 0]):.3f}" for n, v in k["by_size"].items())
    print(f"  batch sizes ({k['size_rounds']} interleaved rounds, µs per vehicle-step): {sizes}")
    par = k["par"]
    all_cores = float(np.median(par["all"][:, 1]))
    r = _median_ratio(par["one"][:, 1], par["all"][:, 1])
    print(
        f"  batched, {best * k['threads']} vehicles on {k['threads']} threads: {all_cores:6.3f} µs per "
        f"vehicle-step (wall time), {r[0]:.2f}x [{r[1]:.2f}, {r[2]:.2f}] one thread's wall time"
    )
    print(f"  lanes bit-identical to the scalar kernel: {k['identical']}")
    for name, c in k["counts"].items():
        print(f"  {name}: {c['packed']} packed ymm/zmm double ops ({c['zmm']} zmm), {c['scalar']} scalar")
    out = dict(
        scalar_us_per_step=med["scalar"],
        batched_us_per_vehicle_step=med["batched"],
        batch_size=best,
        threads=k["threads"],
        batched_us_per_vehicle_step_all_cores=all_cores,
        batched_speedup_vs_scalar=_median_ratio(s, b)[0],
        **out,
        batched_lanes_bit_identical=k["identical"],
        cpp_same_final_state=k["cpp_identical"],
        rounds=k["rounds"],
        chunk_ms=k["chunk_ms"],
        load_average_1min=os.getloadavg()[0],
    )
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--scipy-span-s", type=float, default=0.05, help="simulated span for scipy")
    ap.add_argument("--json", action="store_true", help="print a JSON summary last")
    ap.add_argument("--kernels-only", action="store_true", help="only the scalar/C++/batched comparison")
    ap.add_argument("--rounds", type=int, default=31, help="interleaved rounds of the kernel comparison")
    ap.add_argument("--chunk-ms", type=float, default=60.0, help="length of one timed chunk [ms]")
    ap.add_argument(
        "--compare-src",
        help="the src/ directory of another checkout: its scalar and batched kernels join the rounds "
        "(child processes)",
    )
    ap.add_argument(
        "--batched-child",
        action="store_true",
        help="add this tree's batched kernel (256-bit) in a child process",
    )
    ap.add_argument(
        "--avx512", action="store_true", help="add the batched kernel with 512-bit vectors (a child process)"
    )
    args = ap.parse_args(argv)
    load0 = os.getloadavg()[0]
    kernels = report_kernels(
        kernels_side_by_side(
            args.rounds,
            args.chunk_ms,
            other_src=args.compare_src,
            avx512=args.avx512,
            batched_child=args.batched_child,
        )
    )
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

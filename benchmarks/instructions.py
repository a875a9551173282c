"""Instruction counts per RK4 step of the scalar kernel and the C++ port under callgrind.

Timing on this shared machine moves by tens of percent from one minute to the next; valgrind's
instruction counts do not, so they show what a change of the kernels' code did. Each kernel runs
in a child process under ``valgrind --tool=callgrind --instr-atstart=no``; a tiny C library
(built here, it needs valgrind's headers) switches the counting on around one call of ``steps``
RK4 steps from :func:`bench_core.build`'s start (the Python allocation of the records included).
Numba and g++ compile for ``haswell`` (valgrind does not run AVX-512), numba into its own cache
directory, so the counts are of that code, not of this CPU's.

Run: ``python benchmarks/instructions.py [--steps 1000] [--src OTHER/src ...]`` (a few minutes
per kernel: the child's imports run under valgrind too). Needs ``valgrind`` (Debian package).
"""

from __future__ import annotations

import argparse
import glob
import hashlib
import os
import re
import shutil
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))

CGCTL = r"""
#include <valgrind/callgrind.h>
void cg_start(void) { CALLGRIND_ZERO_STATS; CALLGRIND_START_INSTRUMENTATION; }
void cg_stop(void) { CALLGRIND_STOP_INSTRUMENTATION; CALLGRIND_DUMP_STATS_AT("kernel"); }
"""

CHILD = r"""
import ctypes, sys, tempfile
sys.path.insert(0, {here!r})
import bench_core as bc
cg = ctypes.CDLL({lib!r})
what, steps = sys.argv[1], int(sys.argv[2])
if what == "cpp":
    bc.CPP_FLAGS[1] = "-march=haswell"
    run = bc.CppRun(bc.build_cpp(tempfile.mkdtemp()))
else:
    run = bc.ScalarRun()
run(5)
cg.cg_start()
run(steps)
cg.cg_stop()
"""


def count(kind: str, steps: int, src: str, lib: str, work: str) -> int:
    """Instructions of one call of ``steps`` steps of ``kind`` ('scalar' or 'cpp')."""
    tag = hashlib.md5(src.encode()).hexdigest()[:8]
    env = dict(os.environ, PYTHONPATH=src, NUMBA_CPU_NAME="haswell")
    env["NUMBA_CACHE_DIR"] = os.path.join(tempfile.gettempdir(), f"railwind-callgrind-{tag}")
    out = tempfile.mkdtemp(dir=work)
    code = CHILD.format(here=HERE, lib=lib)
    cmd = ["valgrind", "--tool=callgrind", "--instr-atstart=no", f"--callgrind-out-file={out}/cg.%p"]
    subprocess.run([*cmd, sys.executable, "-c", code, kind, str(steps)], env=env, capture_output=True)
    for path in glob.glob(os.path.join(out, "cg.*")):
        text = open(path).read()
        if "Client Request: kernel" in text:
            return int(re.search(r"^totals: (\d+)", text, re.M).group(1))
    raise RuntimeError(f"no counts from the {kind} child of {src} (see {out})")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--src", action="append", default=[], help="another checkout's src/ (repeatable)")
    ap.add_argument("--no-cpp", action="store_true", help="skip the C++ port")
    args = ap.parse_args(argv)
    if shutil.which("valgrind") is None:
        raise SystemExit("valgrind not found (apt-get install valgrind)")
    import railwind

    here_src = os.path.dirname(os.path.dirname(os.path.abspath(railwind.__file__)))
    work = tempfile.mkdtemp(prefix="railwind-callgrind-")
    lib = os.path.join(work, "libcgctl.so")
    with open(os.path.join(work, "cgctl.c"), "w") as f:
        f.write(CGCTL)
    subprocess.run(["gcc", "-O2", "-shared", "-fPIC", os.path.join(work, "cgctl.c"), "-o", lib], check=True)
    rows = [("scalar", s) for s in [here_src, *args.src]] + ([] if args.no_cpp else [("cpp", here_src)])
    for kind, src in rows:
        n = count(kind, args.steps, src, lib, work)
        label = "C++ port" if kind == "cpp" else f"scalar kernel of {src}"
        print(f"{label:60s}: {n / args.steps:9.0f} instructions per RK4 step")


if __name__ == "__main__":
    main()

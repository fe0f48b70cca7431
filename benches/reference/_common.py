"""Shared by the scripts of benches/reference/: the binaries under test, thread settings,
timing, and the one-line JSON row that run_all.sh turns into the table."""
import json
import os
import statistics
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
CORES = str(os.cpu_count() or 2)


def ra6d_bin():
    return os.environ.get("RA6D", os.path.join(ROOT, "target/release/ra6d"))


def kernels_bin():
    return os.environ.get("RA6D_KERNELS", os.path.join(ROOT, "target/release/examples/bench_kernels"))


def single_thread_reference():
    """numpy/scipy/Open3D on one thread (must run before they are imported)."""
    for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[v] = "1"


def env_threads(n):
    """The environment for a ra6d run on n threads (rayon) / an Open3D run (OpenMP)."""
    e = dict(os.environ)
    e["RAYON_NUM_THREADS"] = str(n)
    e["OMP_NUM_THREADS"] = str(n)
    return e


def run(cmd, threads=None, quiet=True, **kw):
    """Runs cmd (exit on failure), returns (seconds, stdout)."""
    env = env_threads(threads) if threads else None
    t0 = time.perf_counter()
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, **kw)
    dt = time.perf_counter() - t0
    if r.returncode != 0:
        sys.exit(f"failed ({r.returncode}): {' '.join(map(str, cmd))}\n{r.stderr[-4000:]}")
    return dt, r.stdout


def med(xs):
    return statistics.median(xs)


def fmt_s(s):
    return f"{s:.2f} s" if s >= 1 else f"{1000 * s:.1f} ms"


def runs(xs, f=fmt_s):
    return ", ".join(f(x) for x in xs)


def emit(row):
    """Prints the row for run_all.sh (one line, prefixed) and, readably, on stderr."""
    print("ROW " + json.dumps(row), flush=True)
    for k, v in row.items():
        print(f"  {k}: {v}", file=sys.stderr)


def log(msg):
    print(msg, file=sys.stderr, flush=True)

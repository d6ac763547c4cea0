"""Start-up cost of granfric's largest programs, with granfric's diffrax loop and with
diffrax's own (run: python benchmarks/bench_compile.py [--repeats N]).

granfric traces its solves with diffrax's integration loop whose t1 − 100 ULP floor is
computed in closed form instead of 100 chained ``nextafter``s (granfric/_diffeqsolve.py;
the results are bit-identical, tests/test_diffeqsolve.py). This script measures what that
saves: each program is built in a fresh process without the compilation cache
(``GRANFRIC_NO_CACHE=1``), once with granfric's loop and once with diffrax's own
(``GRANFRIC_DIFFRAX_OWN_LOOP=1``), alternating, ``--repeats`` times each; it prints the
median seconds of tracing + compilation + the first call, the ratio, and the median time
of later calls (which the change should leave alone).

Programs:
- ``fit model``: the residual-and-Jacobian program of ``granfric fit data/synthetic``
  (``fitting.FitProblem``, exact method; 9 curves, forward-mode Jacobian).
- ``critical velocity``: ``granfric.critical_velocity`` for the paper's parameters.
- ``cycle gradient``: ``jax.grad`` of the period of ``stick_slip_cycle`` in α (reverse mode).
- ``event model``: residuals and Jacobian blocks of an event fit on 4 slips of the
  recording k168_V1100 of data/colas2019 (``fitting.EventProblem``, a level per slip).

``--gradient-cache`` measures instead what the persistent cache gives an eager
``jax.grad`` of the period (as a notebook calls it): the first call in a process with an
empty cache, then in a second process with the cache the first one filled, ``--repeats``
pairs, each in a fresh cache directory.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

_PROGRAMS = {
    "fit model": """
import fitting
ds = fitting.load_dataset(ROOT / "data" / "synthetic")
t = time.perf_counter()
problem = fitting.FitProblem(ds)
problem.value_and_jacobian(problem.theta0)
first = time.perf_counter() - t
def again(i):
    problem.value_and_jacobian(problem.theta0 + 1e-3 * (i + 1))
""",
    "critical velocity": """
import granfric as gf
p = gf.FrictionParams.paper()
t = time.perf_counter()
jax.block_until_ready(gf.critical_velocity(p, 134.7, 0.0109))
first = time.perf_counter() - t
def again(i):
    q = gf.FrictionParams(alpha=p.alpha * (1 + 1e-3 * (i + 1)), b=p.b, F0=p.F0, F1=p.F1, n=p.n)
    jax.block_until_ready(gf.critical_velocity(q, 134.7, 0.0109))
""",
    "cycle gradient": """
import granfric as gf
p = gf.FrictionParams.paper()
a = gf.Apparatus.paper_fig2()
def period(alpha):
    q = gf.FrictionParams(alpha=alpha, b=p.b, F0=p.F0, F1=p.F1, n=p.n)
    return gf.stick_slip_cycle(q, a).period
grad = jax.jit(jax.grad(period))
t = time.perf_counter()
jax.block_until_ready(grad(p.alpha))
first = time.perf_counter() - t
def again(i):
    jax.block_until_ready(grad(p.alpha * (1 + 1e-3 * (i + 1))))
""",
    "event model": """
import fitting
ds = fitting.load_dataset(ROOT / "data" / "colas2019")
recs, evs, _ = fitting.dataset_recordings(ds, curves=["k168_V1100.csv.gz"], max_events=4)
problem = fitting.EventProblem(recs, evs, random_F0=True)
t = time.perf_counter()
problem.blocks(problem.theta0)
first = time.perf_counter() - t
def again(i):
    problem.blocks(problem.theta0 + 1e-4 * (i + 1))
""",
}

_RUNNER = """
import json, sys, time
from pathlib import Path
import jax
jax.config.update("jax_enable_x64", True)
ROOT = Path(sys.argv[1])
{body}
later = []
for i in range(5):
    t = time.perf_counter()
    again(i)
    later.append(time.perf_counter() - t)
print(json.dumps({{"first": first, "later": sorted(later)[2]}}))
"""


def run(program: str, own_loop: bool) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("GRANFRIC_")}
    env["GRANFRIC_NO_CACHE"] = "1"
    if own_loop:
        env["GRANFRIC_DIFFRAX_OWN_LOOP"] = "1"
    code = _RUNNER.format(body=_PROGRAMS[program])
    proc = subprocess.run(
        [sys.executable, "-c", code, str(ROOT)],
        capture_output=True,
        text=True,
        env=env,
        check=True,
        cwd=ROOT,
    )
    return json.loads(proc.stdout.strip().splitlines()[-1])


_EAGER_GRAD = """
import sys, time
import jax
jax.config.update("jax_enable_x64", True)
import granfric as gf
gf.enable_compilation_cache()
p = gf.FrictionParams.paper()
a = gf.Apparatus.paper_fig2()
def period(alpha):
    q = gf.FrictionParams(alpha=alpha, b=p.b, F0=p.F0, F1=p.F1, n=p.n)
    return gf.stick_slip_cycle(q, a).period
t = time.perf_counter()
jax.block_until_ready(jax.grad(period)(p.alpha))
print(time.perf_counter() - t)
"""


def gradient_cache(repeats: int) -> None:
    import tempfile

    cold, warm = [], []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as cache:
            env = {k: v for k, v in os.environ.items() if not k.startswith("GRANFRIC_")}
            env["GRANFRIC_CACHE_DIR"] = cache
            for times in (cold, warm):
                proc = subprocess.run(
                    [sys.executable, "-c", _EAGER_GRAD],
                    capture_output=True,
                    text=True,
                    env=env,
                    check=True,
                    cwd=ROOT,
                )
                times.append(float(proc.stdout.strip().splitlines()[-1]))
    print(
        f"first eager jax.grad of the period: {np.median(cold):.2f} s with an empty cache, "
        f"{np.median(warm):.2f} s in a second process ({np.median(warm) / np.median(cold):.2f}x;"
        f" medians of {repeats})"
    )


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="processes per configuration")
    parser.add_argument("--only", choices=sorted(_PROGRAMS), help="one program")
    parser.add_argument(
        "--gradient-cache",
        action="store_true",
        help="time an eager jax.grad with an empty and with a filled cache instead",
    )
    args = parser.parse_args(argv)
    print(f"load average at start: {os.getloadavg()[0]:.2f}", flush=True)
    if args.gradient_cache:
        gradient_cache(args.repeats)
        return
    rows = []
    for program in [args.only] if args.only else list(_PROGRAMS):
        runs = {False: [], True: []}
        for _ in range(args.repeats):
            for own in (False, True):
                runs[own].append(run(program, own))
        ours = np.median([r["first"] for r in runs[False]])
        theirs = np.median([r["first"] for r in runs[True]])
        later_ours = np.median([r["later"] for r in runs[False]])
        later_theirs = np.median([r["later"] for r in runs[True]])
        rows.append((program, ours, theirs, later_ours, later_theirs))
        print(
            f"{program:18s} first call {ours:6.2f} s vs diffrax's loop {theirs:6.2f} s "
            f"({ours / theirs:.2f}x); later calls {1e3 * later_ours:7.2f} ms vs "
            f"{1e3 * later_theirs:7.2f} ms",
            flush=True,
        )
    print(f"load average at end: {os.getloadavg()[0]:.2f}")
    print()
    print(
        "| program | first call (trace + compile + run) | with diffrax's own loop | ratio "
        "| later call | with diffrax's own loop |"
    )
    print("| --- | --- | --- | --- | --- | --- |")
    for program, ours, theirs, lo, lt in rows:
        print(
            f"| {program} | {ours:.2f} s | {theirs:.2f} s | {ours / theirs:.2f} "
            f"| {1e3 * lo:.2f} ms | {1e3 * lt:.2f} ms |"
        )


if __name__ == "__main__":
    main()

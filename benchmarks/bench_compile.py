"""Start-up cost of granfric's largest programs, with granfric's diffrax loop and with
diffrax's own (run: python benchmarks/bench_compile.py [--repeats N] [--only PROGRAM]
[--emitters | --xla-flag | --batch | --gc | --gradient-cache | --opt-level]).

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

``--emitters`` compares instead granfric's XLA:CPU compile options (``granfric/_compile.py``:
XLA's classic fusion emitters) with XLA's defaults (``GRANFRIC_XLA_DEFAULTS=1``), on the
same programs in the same way. Both modes print the largest difference between the
later-call results of all the runs, over the largest value (0: bit for bit).

``--xla-flag`` compares instead XLA's defaults (its 1 KiB threshold for compiling a loop
into one kernel, as the command line and the test suite run) with the opt-in flag of
``granfric.configure_xla_cpu`` (16 MiB), on the same programs in the same way.

``--batch`` compares instead the fit model's layout: the points of each batch (cycles,
trajectories) solved one after another in a ``lax.map``, as ``fitting.FitProblem`` does on
CPU, against one vmapped batch (``GRANFRIC_FIT_VMAP=1``), on the ``fit model`` program.

``--gc`` compares instead, on every program, Python's garbage-collector thresholds of the
command line and the test suite (``granfric._compile.TRACING_GC_THRESHOLDS``) with
Python's defaults.

``--opt-level`` measures instead what LLVM's optimisation level does to XLA's compilation
of the fit model, the event model, the critical velocity and a cycle (the last two in a
``jax.jit`` of the call): in one fresh process each, each program is lowered anew and
compiled at level 1 and at XLA's default 3 (granfric's other options as they are),
alternating, ``--repeats`` times each; it prints the median compilation (not tracing) and
later-call times, their ratios and the largest difference of the results.

``--gradient-cache`` measures instead what the persistent cache gives an eager
``jax.grad`` of the period (as a notebook calls it): the first call in a process with an
empty cache, then in a second process with the cache the first one filled, ``--repeats``
pairs, each in a fresh cache directory.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from granfric._compile import XLA_CPU_FLAG  # noqa: E402

_PROGRAMS = {
    "fit model": """
import fitting
ds = fitting.load_dataset(ROOT / "data" / "synthetic")
t = time.perf_counter()
problem = fitting.FitProblem(ds)
problem.value_and_jacobian(problem.theta0)
first = time.perf_counter() - t
def again(i):
    return problem.value_and_jacobian(problem.theta0 + 1e-3 * (i + 1))
""",
    "critical velocity": """
import granfric as gf
p = gf.FrictionParams.paper()
t = time.perf_counter()
jax.block_until_ready(gf.critical_velocity(p, 134.7, 0.0109))
first = time.perf_counter() - t
def again(i):
    q = gf.FrictionParams(alpha=p.alpha * (1 + 1e-3 * (i + 1)), b=p.b, F0=p.F0, F1=p.F1, n=p.n)
    return jax.block_until_ready(gf.critical_velocity(q, 134.7, 0.0109))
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
    return jax.block_until_ready(grad(p.alpha * (1 + 1e-3 * (i + 1))))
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
    return problem.blocks(problem.theta0 + 1e-4 * (i + 1))
""",
}

_RUNNER = """
import gc, json, os, sys, time
from pathlib import Path
import jax
if os.environ.get("BENCH_XLA_CPU_FLAG") == "1":
    import granfric
    assert granfric.configure_xla_cpu()
jax.config.update("jax_enable_x64", True)
if os.environ.get("BENCH_TRACING_GC") == "1":
    from granfric._compile import TRACING_GC_THRESHOLDS
    gc.set_threshold(*TRACING_GC_THRESHOLDS)
ROOT = Path(sys.argv[1])
{body}
later, outputs = [], []
for i in range(5):
    t = time.perf_counter()
    outputs.append(again(i))
    later.append(time.perf_counter() - t)
import numpy as np
leaves = [np.asarray(leaf, float).ravel() for leaf in jax.tree.leaves(outputs)]
np.save(sys.argv[2], np.concatenate(leaves))
print(json.dumps({{"first": first, "later": sorted(later)[2]}}))
"""


_OTHER = {
    "loop": ("GRANFRIC_DIFFRAX_OWN_LOOP", "diffrax's loop", "with diffrax's own loop"),
    "emitters": ("GRANFRIC_XLA_DEFAULTS", "XLA's defaults", "with XLA's defaults"),
    "xla-flag": ("BENCH_XLA_CPU_FLAG", "with the flag", "with the XLA:CPU flag"),
    "batch": ("GRANFRIC_FIT_VMAP", "one vmapped batch", "vmapped"),
    "gc": (None, "Python's GC defaults", "with Python's GC defaults"),
}


def _last_json(code: str, argv: list[str], env: dict) -> dict:
    """Run ``code`` in a fresh Python (in the repository, with ``env``) with ``argv``; the
    JSON object of its last line of output."""
    proc = subprocess.run(
        [sys.executable, "-c", code, *argv],
        capture_output=True,
        text=True,
        env=env,
        check=True,
        cwd=ROOT,
    )
    return json.loads(proc.stdout.strip().splitlines()[-1])


def run(program: str, other: bool, mode: str = "loop") -> dict:
    """One fresh process: ``other`` selects the comparison of ``mode`` (``_OTHER``:
    diffrax's own loop, XLA's default compile options, the XLA:CPU flag, the fit model
    vmapped, or Python's garbage-collector defaults where granfric's run gets
    ``TRACING_GC_THRESHOLDS``)."""
    env = {
        k: v
        for k, v in os.environ.items()
        if not k.startswith("GRANFRIC_") and k not in ("BENCH_TRACING_GC", "BENCH_XLA_CPU_FLAG")
    }
    flags = [f for f in env.get("XLA_FLAGS", "").split() if f != XLA_CPU_FLAG]
    env["XLA_FLAGS"] = " ".join(flags)  # the runner adds the flag, or not
    env["GRANFRIC_NO_CACHE"] = "1"
    if mode == "gc" and not other:
        env["BENCH_TRACING_GC"] = "1"
    elif other and _OTHER[mode][0]:
        env[_OTHER[mode][0]] = "1"
    code = _RUNNER.format(body=_PROGRAMS[program])
    with tempfile.TemporaryDirectory() as tmp:
        values = Path(tmp) / "values.npy"
        out = _last_json(code, [str(ROOT), str(values)], env)
        out["values"] = np.load(values)
    return out


def _largest_difference(runs) -> float:
    """Largest |difference| between any run's later-call results and the first run's, over
    the largest |value| (0: the same bit for bit)."""
    ref = runs[0]["values"]
    scale = np.nanmax(np.abs(ref))
    worst = 0.0
    for r in runs[1:]:
        same_nan = np.isnan(ref) == np.isnan(r["values"])
        if not same_nan.all():
            return math.inf
        worst = max(worst, float(np.nanmax(np.abs(r["values"] - ref))) / scale)
    return worst


#: Per program: code that defines ``lower()`` (the program lowered anew, a ``jax.stages.
#: Lowered``) and ``args`` (its arguments), for ``--opt-level``.
_LOWERED = {
    "fit model": """
import math
import jax.numpy as jnp
import fitting
problem = fitting.FitProblem(fitting.load_dataset(ROOT / "data" / "synthetic"))
args = (jnp.asarray(problem.theta0), problem._xs, problem._nuis_start, problem._nuis_unit,
        jnp.asarray(math.inf))
def lower():
    return jax.jit(problem._model_traceable).lower(*args)
""",
    "event model": """
import jax.numpy as jnp
import fitting
from fitting import _event_fit
from granfric._checks import status_reported_checks
ds = fitting.load_dataset(ROOT / "data" / "colas2019")
recs, evs, _ = fitting.dataset_recordings(ds, curves=["k168_V1100.csv.gz"], max_events=4)
problem = fitting.EventProblem(recs, evs, random_F0=True)
args = (jnp.asarray(problem.theta0), jnp.asarray(float("inf")), *problem._data())
statics = dict(free=problem.free, random_F0=problem.random_F0,
               vmap_events=problem._fit_vmapped, groups=None)
def lower():
    with status_reported_checks():
        return _event_fit._evaluate.lower(*args, **statics)
""",
    "critical velocity": """
import granfric as gf
args = (gf.FrictionParams.paper(),)
def lower():
    return jax.jit(lambda p: gf.critical_velocity(p, 134.7, 0.0109)).lower(*args)
""",
    "cycle": """
import granfric as gf
args = (gf.FrictionParams.paper(), gf.Apparatus.paper_fig2())
def lower():
    return jax.jit(gf.stick_slip_cycle).lower(*args)
""",
}

_OPT_LEVEL_RUNNER = """
import json, sys, time
from pathlib import Path
import jax
import numpy as np
jax.config.update("jax_enable_x64", True)
from granfric._compile import CPU_OPTIONS
ROOT = Path(sys.argv[1])
{body}
got = {{1: [], 3: []}}
values = {{}}
for _ in range(int(sys.argv[2])):
    for level in (1, 3):
        jax.clear_caches()  # else the second compilation of a program is JAX's cached one
        lowered = lower()
        t = time.perf_counter()
        compiled = lowered.compile(
            compiler_options=CPU_OPTIONS | {{"xla_backend_optimization_level": level}}
        )
        compile_s = time.perf_counter() - t
        out = jax.block_until_ready(compiled(*args))
        later = []
        for _ in range(5):
            t = time.perf_counter()
            jax.block_until_ready(compiled(*args))
            later.append(time.perf_counter() - t)
        got[level].append((compile_s, sorted(later)[2]))
        values[level] = np.concatenate(
            [np.asarray(x, float).ravel() for x in jax.tree.leaves(out)]
        )
scale = np.nanmax(np.abs(values[3]))
print(json.dumps(dict(got=got, diff=float(np.nanmax(np.abs(values[1] - values[3]))) / scale)))
"""


def opt_level(programs, repeats: int) -> None:
    """``--opt-level`` (module docstring)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("GRANFRIC_")}
    env["GRANFRIC_NO_CACHE"] = "1"
    print(
        "| program | compile at level 1 | at level 3 | ratio | later call at 1 | at 3 "
        "| ratio | largest difference |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for program in programs:
        code = _OPT_LEVEL_RUNNER.format(body=_LOWERED[program])
        out = _last_json(code, [str(ROOT), str(repeats)], env)
        (c1, r1), (c3, r3) = (np.median(out["got"][str(lv)], axis=0) for lv in (1, 3))
        print(
            f"| {program} | {c1:.2f} s | {c3:.2f} s | {c1 / c3:.2f} | {1e3 * r1:.2f} ms "
            f"| {1e3 * r3:.2f} ms | {r1 / r3:.2f} | {out['diff']:.1e} |",
            flush=True,
        )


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
    parser.add_argument(
        "--only", choices=sorted(set(_PROGRAMS) | set(_LOWERED)), help="one program"
    )
    # One comparison per run: the modes exclude each other (argparse says so and exits 2).
    modes = parser.add_mutually_exclusive_group()
    modes.add_argument(
        "--emitters",
        action="store_true",
        help="compare granfric's XLA:CPU compile options with XLA's defaults instead",
    )
    modes.add_argument(
        "--xla-flag",
        action="store_true",
        help="compare XLA's defaults with the flag of granfric.configure_xla_cpu instead",
    )
    modes.add_argument(
        "--batch",
        action="store_true",
        help="compare the fit model solved one point after another with one vmapped batch "
        "(the fit model only)",
    )
    modes.add_argument(
        "--gc",
        action="store_true",
        help="compare the command line's garbage-collector thresholds with Python's defaults",
    )
    modes.add_argument(
        "--gradient-cache",
        action="store_true",
        help="time an eager jax.grad with an empty and with a filled cache instead",
    )
    modes.add_argument(
        "--opt-level",
        action="store_true",
        help="compile each program at LLVM level 1 and 3 in one process instead",
    )
    args = parser.parse_args(argv)
    if args.batch and args.only not in (None, "fit model"):
        parser.error(f"--batch compares the fit model only, got --only {args.only!r}")
    if args.gradient_cache and args.only is not None:
        parser.error(f"--gradient-cache times the period's gradient only, got --only {args.only!r}")
    if args.only is not None and args.only not in (_LOWERED if args.opt_level else _PROGRAMS):
        parser.error(f"--only {args.only!r} is not a program of this mode")
    print(f"load average at start: {os.getloadavg()[0]:.2f}", flush=True)
    if args.gradient_cache:
        gradient_cache(args.repeats)
        return
    if args.opt_level:
        opt_level([args.only] if args.only else list(_LOWERED), args.repeats)
        return
    chosen = [
        m for m in ("emitters", "xla-flag", "batch", "gc") if getattr(args, m.replace("-", "_"))
    ]
    mode = chosen[0] if chosen else "loop"
    _, other_name, other_col = _OTHER[mode]
    programs = ["fit model"] if args.batch else [args.only] if args.only else list(_PROGRAMS)
    rows = []
    for program in programs:
        runs = {False: [], True: []}
        for _ in range(args.repeats):
            for other in (False, True):
                runs[other].append(run(program, other, mode))
        diff = _largest_difference(runs[False] + runs[True])
        ours = np.median([r["first"] for r in runs[False]])
        theirs = np.median([r["first"] for r in runs[True]])
        later_ours = np.median([r["later"] for r in runs[False]])
        later_theirs = np.median([r["later"] for r in runs[True]])
        rows.append((program, ours, theirs, later_ours, later_theirs, diff))
        print(
            f"{program:18s} first call {ours:6.2f} s vs {other_name} {theirs:6.2f} s "
            f"({ours / theirs:.2f}x); later calls {1e3 * later_ours:7.2f} ms vs "
            f"{1e3 * later_theirs:7.2f} ms; largest difference of the later results "
            f"{diff:.1e} of the largest value",
            flush=True,
        )
    print(f"load average at end: {os.getloadavg()[0]:.2f}")
    print()
    print(
        f"| program | first call (trace + compile + run) | {other_col} | ratio "
        f"| later call | {other_col} | largest difference |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for program, ours, theirs, lo, lt, diff in rows:
        print(
            f"| {program} | {ours:.2f} s | {theirs:.2f} s | {ours / theirs:.2f} "
            f"| {1e3 * lo:.2f} ms | {1e3 * lt:.2f} ms | {diff:.1e} |"
        )


if __name__ == "__main__":
    main()

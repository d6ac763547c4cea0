"""Fit benchmarks (run: python benchmarks/bench_fit.py [--quick] [--dataset DIR]).

1. Whole process: ``granfric fit data/synthetic --json`` in a subprocess, all four
   parameters free (import, load, compile, fit, uncertainty), three times: without the
   compilation cache (``GRANFRIC_NO_CACHE=1``), with an empty cache (cold: compiles and
   stores the executables and the serialized model) and again with that cache (warm: loads
   both, neither tracing nor compiling). Requirements: cold <= 25 s, warm <= 8 s and
   <= 0.35x cold, on 2 cores, each printed with PASS/FAIL and the load average (timings on
   a loaded machine are not the requirement's). The cache's size is printed.
2. Value and gradient of the loss against the loss alone, after compilation,
   requirement <= 5x. The gradient is Jᵀr from the forward-mode Jacobian (the solvers run
   with diffrax.ForwardMode); reverse mode through the exact solver was measured ~24x the
   value on one trajectory (see docs/fitting.md). The loss alone is timed from the
   residual function compiled on its own (``FitProblem.residual_function``, what an
   optimiser that compiles its own loop evaluates); ``FitProblem.residuals`` is also
   printed: it runs the fit's one program, which computes the Jacobian too.

``--quick`` skips the run without cache and item 2 (a smoke test of the script).

``--optimistix`` measures instead ``fitting.fit(..., optimizer="optimistix-lm")`` on the
dataset (all four parameters free, whole call: trace, compile, solve), in fresh processes
without the compilation cache, alternating ``--repeats`` times: as the package runs it
(optimistix linearizes the residuals through the model's own forward Jacobian,
``FitProblem.residual_function_with_jacobian``) and with JAX's linearization of the plain
residual function (``FitProblem.residual_function``), printing the median times, the
iterations and the largest parameter difference between the two, in standard errors.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def bench_process(dataset, cache_dir=None):
    """Wall time of one ``granfric fit DATASET --json`` process and its report.

    ``cache_dir`` None: the compilation cache off; else the cache at that directory."""
    exe = Path(sys.executable).with_name("granfric")
    env = {k: v for k, v in os.environ.items() if not k.startswith("GRANFRIC_")}
    if cache_dir is None:
        env["GRANFRIC_NO_CACHE"] = "1"
    else:
        env["GRANFRIC_CACHE_DIR"] = str(cache_dir)
    t = time.perf_counter()
    proc = subprocess.run(
        [str(exe), "fit", str(dataset), "--json", "--quiet"],
        capture_output=True,
        text=True,
        check=True,
        env=env,
    )
    elapsed = time.perf_counter() - t
    report = json.loads(proc.stdout)
    return elapsed, report


def _size_mb(directory: Path) -> float:
    return sum(f.stat().st_size for f in directory.rglob("*") if f.is_file()) / 1e6


def load():
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f} on {os.cpu_count()} cores"


def bench_gradient(dataset, repeats=20):
    import fitting
    from fitting import FitProblem

    ds = fitting.load_dataset(dataset)
    problem = FitProblem(ds)
    theta = problem.init_nuisances(problem.theta0)
    problem.residuals(theta)
    problem.value_and_jacobian(theta)

    # Each repeat at a new θ (a 1e-9 step in log α): FitProblem remembers its last few
    # model calls, and a repeated θ would time the memo, not the model.
    step = np.zeros_like(theta)
    step[0] = 1e-9

    def timed(fn):
        best = np.inf
        for i in range(repeats):
            t = time.perf_counter()
            fn(theta + (i + 1) * step)
            best = min(best, time.perf_counter() - t)
        return best

    import jax

    residual = jax.jit(problem.residual_function())
    residual(theta).block_until_ready()

    def loss(th):
        r = np.asarray(residual(th))
        return 0.5 * r @ r

    def loss_of_the_fit_program(th):
        r = problem.residuals(th)
        return 0.5 * r @ r

    def loss_and_grad(th):
        r, J = problem.value_and_jacobian(th)
        return 0.5 * r @ r, J.T @ r

    t_fit_program = timed(loss_of_the_fit_program)
    return timed(loss), timed(loss_and_grad), problem.theta0.size, t_fit_program


_OPTIMISTIX_RUN = """
import json, sys, time
import jax
jax.config.update("jax_enable_x64", True)
import fitting
from fitting import FitProblem
if sys.argv[2] == "plain":
    FitProblem.residual_function_with_jacobian = FitProblem.residual_function
ds = fitting.load_dataset(sys.argv[1])
t = time.perf_counter()
res = fitting.fit(ds, optimizer="optimistix-lm")
elapsed = time.perf_counter() - t
print(json.dumps(dict(elapsed=elapsed, iterations=res.iterations, converged=res.converged,
                      params=res.params, stderr=res.stderr, loss=res.loss)))
"""


def bench_optimistix(dataset, repeats):
    """Fresh-process ``fitting.fit(optimizer="optimistix-lm")``, both linearizations."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("GRANFRIC_")}
    env["GRANFRIC_NO_CACHE"] = "1"
    runs = {"model's Jacobian": [], "JAX's linearization": []}
    for _ in range(repeats):
        for name, mode in (("model's Jacobian", "jacobian"), ("JAX's linearization", "plain")):
            out = subprocess.run(
                [sys.executable, "-c", _OPTIMISTIX_RUN, str(dataset), mode],
                capture_output=True,
                text=True,
                check=True,
                env=env,
            )
            runs[name].append(json.loads(out.stdout.strip().splitlines()[-1]))
    print(f"fitting.fit({dataset}, optimizer='optimistix-lm'), fresh processes, no cache:")
    for name, results in runs.items():
        times = [r["elapsed"] for r in results]
        its = sorted({r["iterations"] for r in results})
        conv = all(r["converged"] for r in results)
        print(
            f"  {name:<20} {np.median(times):6.1f} s "
            f"(runs {', '.join(f'{t:.1f}' for t in times)}); "
            f"iterations {its}; converged {conv}; loss {results[0]['loss']:.10g}"
        )
    a, b = runs["model's Jacobian"][0], runs["JAX's linearization"][0]
    diff = max(
        abs(a["params"][n] - b["params"][n]) / a["stderr"][n] for n in a["stderr"] if a["stderr"][n]
    )
    ratio = np.median([r["elapsed"] for r in runs["model's Jacobian"]]) / np.median(
        [r["elapsed"] for r in runs["JAX's linearization"]]
    )
    print(f"  ratio {ratio:.2f}; largest parameter difference {diff:.2g} standard errors")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dataset", default=str(ROOT / "data/synthetic"))
    parser.add_argument("--quick", action="store_true", help="cold and warm runs only")
    parser.add_argument(
        "--optimistix", action="store_true", help="optimistix-lm's two linearizations instead"
    )
    parser.add_argument("--repeats", type=int, default=2, help="with --optimistix")
    args = parser.parse_args()
    print(f"start: {load()}")
    if args.optimistix:
        bench_optimistix(args.dataset, args.repeats)
        print(f"end: {load()}")
        return
    runs = {}
    if not args.quick:
        runs["no cache"] = bench_process(args.dataset)
    with tempfile.TemporaryDirectory() as tmp:
        cache = Path(tmp) / "cache"
        runs["cold cache"] = bench_process(args.dataset, cache)
        runs["warm cache"] = bench_process(args.dataset, cache)
        size = _size_mb(cache)
        n_files = len(list(cache.glob("*-granfric")))
        n_exported = len(list((cache / "exported").glob("*-granfric")))
    cold, warm = runs["cold cache"][0], runs["warm cache"][0]
    requirement = {
        "no cache": ("", None),
        "cold cache": ("<= 25 s", cold <= 25),
        "warm cache": (
            f"<= 8 s and <= 0.35x cold ({0.35 * cold:.1f} s)",
            warm <= 8 and warm <= 0.35 * cold,
        ),
    }
    print(f"whole process: granfric fit {args.dataset} --json  ({load()})")
    for name, (elapsed, _) in runs.items():
        req, ok = requirement[name]
        verdict = "" if ok is None else ("PASS" if ok else "FAIL")
        print(f"  {name:<10} {elapsed:6.1f} s  {req} {verdict}")
    ratio = warm / cold
    print(
        f"  warm / cold {ratio:.2f} (target <= 0.35) {'PASS' if ratio <= 0.35 else 'FAIL'}; "
        f"cache {size:.1f} MB: {n_files} executables, {n_exported} serialized functions"
    )
    report = runs["warm cache"][1]
    assert report["params"] == runs["cold cache"][1]["params"], "cached run fitted differently"
    paper = dict(alpha=146.99, b=0.392, F0=0.44, F1=0.22)
    for name, value in report["params"].items():
        if name not in paper:
            continue
        err = report["stderr"].get(name)
        err_text = "(not identifiable)" if err is None else f"± {err:.2g}"
        print(
            f"  {name:<6} {value:.6g} {err_text}  (true {paper[name]}, "
            f"{100 * (value / paper[name] - 1):+.2f} %)"
        )
    print(
        f"  converged {report['converged']}, {report['iterations']} iterations, "
        f"{report['n_points']} points"
    )
    if args.quick:
        return
    t_loss, t_grad, n_theta, t_fit_program = bench_gradient(args.dataset)
    ratio = t_grad / t_loss
    print(
        f"loss alone: {1e3 * t_loss:.1f} ms; loss and gradient ({n_theta} columns, forward "
        f"mode): {1e3 * t_grad:.1f} ms; ratio {ratio:.2f} (requirement <= 5) "
        f"{'PASS' if ratio <= 5 else 'FAIL'}; FitProblem.residuals (the fit's program, "
        f"with its Jacobian): {1e3 * t_fit_program:.1f} ms"
    )
    print(f"end: {load()}")


if __name__ == "__main__":
    main()

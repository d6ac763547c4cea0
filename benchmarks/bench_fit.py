"""Fit benchmarks (run: python benchmarks/bench_fit.py).

1. Whole process: ``granfric fit data/synthetic --json`` in a subprocess, all four
   parameters free, requirement < 60 s on 2 cores (import, load, compile, fit, uncertainty).
2. Value and gradient of the loss against the loss alone, after compilation,
   requirement <= 5x. The gradient is Jᵀr from the forward-mode Jacobian (the solvers run
   with diffrax.ForwardMode); reverse mode through the exact solver was measured ~24x the
   value on one trajectory (see docs/fitting.md).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def bench_process():
    exe = Path(sys.executable).with_name("granfric")
    t = time.perf_counter()
    proc = subprocess.run(
        [str(exe), "fit", str(ROOT / "data/synthetic"), "--json", "--quiet"],
        capture_output=True,
        text=True,
        check=True,
    )
    elapsed = time.perf_counter() - t
    report = json.loads(proc.stdout)
    return elapsed, report


def bench_gradient(repeats=20):
    import fitting
    from fitting import FitProblem

    ds = fitting.load_dataset(ROOT / "data/synthetic")
    problem = FitProblem(ds)
    theta = problem.init_nuisances(problem.theta0)
    problem.residuals(theta)
    problem.value_and_jacobian(theta)

    def timed(fn):
        best = np.inf
        for _ in range(repeats):
            t = time.perf_counter()
            fn()
            best = min(best, time.perf_counter() - t)
        return best

    def loss():
        r = problem.residuals(theta)
        return 0.5 * r @ r

    def loss_and_grad():
        r, J = problem.value_and_jacobian(theta)
        return 0.5 * r @ r, J.T @ r

    return timed(loss), timed(loss_and_grad), problem.theta0.size


def main():
    elapsed, report = bench_process()
    paper = dict(alpha=146.99, b=0.392, F0=0.44, F1=0.22)
    print(
        f"whole process: granfric fit data/synthetic --json: {elapsed:.1f} s "
        f"(requirement < 60 s) {'PASS' if elapsed < 60 else 'FAIL'}"
    )
    for name, value in report["params"].items():
        err = report["stderr"][name]
        print(
            f"  {name:<6} {value:.6g} ± {err:.2g}  (true {paper[name]}, "
            f"{100 * (value / paper[name] - 1):+.2f} %)"
        )
    print(
        f"  converged {report['converged']}, {report['iterations']} iterations, "
        f"{report['n_points']} points"
    )
    t_loss, t_grad, n_theta = bench_gradient()
    ratio = t_grad / t_loss
    print(
        f"loss alone: {1e3 * t_loss:.1f} ms; loss and gradient ({n_theta} columns, forward "
        f"mode): {1e3 * t_grad:.1f} ms; ratio {ratio:.2f} (requirement <= 5) "
        f"{'PASS' if ratio <= 5 else 'FAIL'}"
    )


if __name__ == "__main__":
    main()

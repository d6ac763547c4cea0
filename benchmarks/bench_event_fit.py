"""Event-fit benchmark (run: python benchmarks/bench_event_fit.py [--events N]).

Whole process, as a user runs it: ``granfric fit DATASET --events --json`` in a subprocess
(import, load, catalogue, compile, fit, uncertainty) on a dataset of two synthetic
recordings of N/2 random-threshold slips each (tests/recordings.py, the independent scipy
generator; noise 1e-3 M g, spikes), at two drive speeds of the k = 168 N/m Colas rig.
Requirement: <= 120 s for about 400 events. Also prints the recovered parameters against
the true ones.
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
sys.path.insert(0, str(ROOT / "tests"))

RIG = dict(k=168.0, M=0.0307)
TRUE = dict(alpha=98.0, b=0.73, F0=0.30, F1=0.12, F1_sd=0.02)
SPEEDS = (1e-4, 3e-4)


def make_dataset(directory: Path, n_events: int) -> np.ndarray:
    from recordings import synthetic_recording

    lines = ['title = "benchmark"', 'reference = "tests/recordings.py"', ""]
    drawn = []
    for i, V in enumerate(SPEEDS):
        rec = synthetic_recording(
            **RIG,
            V=V,
            **TRUE,
            n_events=n_events // len(SPEEDS),
            noise=1e-3,
            spike_rate=0.002,
            spike_size=0.02,
            seed=10 + i,
        )
        name = f"rec_V{V * 1e6:.0f}um.csv"
        table = np.column_stack([rec["t"], rec["F"]])
        np.savetxt(
            directory / name, table, delimiter=",", header="t_s,F_over_Mg", comments="", fmt="%.8e"
        )
        lines += [
            "[[curves]]",
            f'file = "{name}"',
            'kind = "force_series"',
            'x_unit = "s"',
            'y_unit = "1"',
            f"k = {RIG['k']}",
            f"M = {RIG['M']}",
            f"V = {V}",
            "",
        ]
        drawn.append(rec["F1"])
    (directory / "dataset.toml").write_text("\n".join(lines))
    return np.concatenate(drawn)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--events", type=int, default=400)
    args = parser.parse_args()
    print(f"load average at start: {os.getloadavg()}")
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp)
        drawn = make_dataset(data, args.events)
        exe = Path(sys.executable).with_name("granfric")
        cmd = [str(exe), "fit", str(data), "--events", "--json", "--quiet"]
        if not exe.exists():
            cmd = [sys.executable, "-m", "fitting.cli", *cmd[1:]]
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        t = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)
        elapsed = time.perf_counter() - t
    out = json.loads(proc.stdout)
    print(
        f"whole process: {elapsed:.1f} s for {out['n_events']} events "
        f"({out['n_points']} samples), requirement <= 120 s: {'PASS' if elapsed <= 120 else 'FAIL'}"
    )
    print(f"converged {out['converged']} ({out['message']}), {out['iterations']} iterations")
    for name in ("alpha", "b", "F0"):
        err = out["stderr"][name]
        print(
            f"  {name:<5} {out['params'][name]:.6g} ± {err:.3g}  (true {TRUE[name]:g}; "
            f"{(out['params'][name] - TRUE[name]) / err:+.2f} stderr)"
        )
    th = out["threshold"]
    print(
        f"  F1_i mean {th['F1_mean']:.5f} ± {th['F1_mean_stderr']:.5f} (drawn {drawn.mean():.5f}), "
        f"sd {th['F1_sd']:.5f} ± {th['F1_sd_stderr']:.5f} (drawn {drawn.std(ddof=1):.5f})"
    )
    print(f"load average at end: {os.getloadavg()}")


if __name__ == "__main__":
    main()

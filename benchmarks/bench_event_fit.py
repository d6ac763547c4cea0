"""Event-fit benchmark (run: python benchmarks/bench_event_fit.py [--events N]
[--xla-flag | --warm] [--repeats N] [--dataset DIR]).

Whole process, as a user runs it: ``granfric fit DATASET --events --json`` in a subprocess
(import, load, catalogue, compile, fit, uncertainty) on a dataset of two synthetic
recordings of N/2 random-threshold slips each (tests/recordings.py, the independent scipy
generator; noise 1e-3 M g, spikes), at two drive speeds of the k = 168 N/m Colas rig.
Requirement: <= 120 s for about 400 events. Also prints the recovered parameters against
the true ones.

``--xla-flag``: ``granfric fit DATASET --events --json`` (default: the real recordings of
data/colas2019) in fresh processes without the compilation cache, ``--repeats`` times each
way, alternating: as the command line runs an event fit (with the loop kernels of
``granfric.configure_xla_cpu``, ``fitting.cli.use_loop_kernels``) and with XLA's default
loop threshold (1 KiB) pinned in ``XLA_FLAGS``. It prints each run's whole-process time,
the medians, their ratio and the largest relative difference of the fitted α, b, F0
between the two.

``--warm``: ``granfric fit DATASET --events --curve k168_V1100.csv.gz --max-events 4 --json``
(default DATASET: data/colas2019; 4 real slips, where start-up is most of the run) in fresh
processes: without the compilation cache, then with an empty one (cold), then ``--repeats``
times each way, alternating, warm with the whole cache (the executables and the event
model's serialized trace, ``fitting._event_fit._model_program``: neither traced nor
compiled) and warm with the executables only (the serialized traces deleted before the
run: traced again, as before the model's trace was kept). It prints each run's time, the
medians, their ratio and whether every run fitted the same parameters bit for bit.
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
    parser.add_argument("--xla-flag", action="store_true", help="loop kernels vs XLA's default")
    parser.add_argument("--warm", action="store_true", help="warm start with/without traces")
    parser.add_argument("--repeats", type=int, default=2, help="runs each way (--xla-flag, --warm)")
    parser.add_argument(
        "--dataset", default=str(ROOT / "data/colas2019"), help="(--xla-flag, --warm)"
    )
    args = parser.parse_args()
    if args.xla_flag:
        return compare_loop_kernels(Path(args.dataset), args.repeats)
    if args.warm:
        return compare_warm_starts(Path(args.dataset), args.repeats)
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


def compare_loop_kernels(dataset: Path, repeats: int):
    """``--xla-flag`` (module docstring)."""
    sys.path.insert(0, str(ROOT))
    from granfric._compile import XLA_DEFAULT_LOOP_FLAG as default

    modes = {"loop kernels": {}, "XLA default": {"XLA_FLAGS": default}}
    exe = Path(sys.executable).with_name("granfric")
    cmd = [str(exe), "fit", str(dataset), "--events", "--json", "--quiet"]
    print(f"{' '.join(cmd[1:])}; XLA default: XLA_FLAGS={default}")
    times = {m: [] for m in modes}
    params = {m: [] for m in modes}
    for i in range(repeats):
        for mode, extra in modes.items():
            env = dict(os.environ, GRANFRIC_NO_CACHE="1", PYTHONPATH=str(ROOT))
            env.pop("XLA_FLAGS", None)
            env.update(extra)
            t = time.perf_counter()
            proc = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)
            times[mode].append(time.perf_counter() - t)
            out = json.loads(proc.stdout)
            params[mode].append([out["params"][n] for n in ("alpha", "b", "F0")])
            print(
                f"  run {i + 1} {mode:<12}: whole process {times[mode][-1]:6.1f} s "
                f"({out['n_events']} events, {out['iterations']} iterations); "
                f"load {os.getloadavg()[0]:.1f}"
            )
    a, b = (float(np.median(times[m])) for m in modes)
    p = {m: np.asarray(v) for m, v in params.items()}
    rel = np.max(np.abs(p["loop kernels"] - p["XLA default"]) / np.abs(p["XLA default"]))
    print(f"  median whole process: loop kernels {a:.1f} s, XLA default {b:.1f} s", end="")
    print(f", ratio {a / b:.2f}")
    print(f"  largest relative difference of alpha, b, F0 between the two: {rel:.1e}")


def compare_warm_starts(dataset: Path, repeats: int):
    """``--warm`` (module docstring)."""
    import shutil

    exe = Path(sys.executable).with_name("granfric")
    cmd = [str(exe), "fit", str(dataset), "--events", "--curve", "k168_V1100.csv.gz"]
    cmd += ["--max-events", "4", "--json", "--quiet"]
    print(" ".join(cmd[1:]))
    print(f"load average at start: {os.getloadavg()}")
    with tempfile.TemporaryDirectory() as tmp:
        cache = Path(tmp) / "cache"

        def run(label, **env_extra):
            env = {k: v for k, v in os.environ.items() if not k.startswith("GRANFRIC_")}
            env.update(PYTHONPATH=str(ROOT), **env_extra)
            t = time.perf_counter()
            proc = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)
            elapsed = time.perf_counter() - t
            out = json.loads(proc.stdout)
            print(f"  {label:<32}: {elapsed:6.2f} s; load {os.getloadavg()[0]:.1f}")
            return elapsed, [out["params"][n] for n in ("alpha", "b", "F0")]

        fitted = [run("no cache", GRANFRIC_NO_CACHE="1")[1]]
        fitted.append(run("cold (empty cache)", GRANFRIC_CACHE_DIR=str(cache))[1])
        times = {"whole cache": [], "executables only": []}
        for i in range(repeats):
            for mode in times:
                if mode == "executables only":
                    shutil.rmtree(cache / "exported", ignore_errors=True)
                elapsed, params = run(f"run {i + 1} warm, {mode}", GRANFRIC_CACHE_DIR=str(cache))
                times[mode].append(elapsed)
                fitted.append(params)
    a, b = (float(np.median(v)) for v in times.values())
    print(f"  median warm: whole cache {a:.2f} s, executables only {b:.2f} s, ratio {a / b:.2f}")
    same = all(p == fitted[0] for p in fitted)
    print(f"  every run fitted the same alpha, b, F0 bit for bit: {same}")
    print(f"load average at end: {os.getloadavg()}")


if __name__ == "__main__":
    main()

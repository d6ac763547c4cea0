"""Posterior benchmark (run: python benchmarks/bench_posterior.py [--chains 4 --samples 500]
[--recording] [--xla-flag [--repeats N]]).

Whole process: ``granfric fit DATASET --posterior --chains 4 --samples 500 --warmup 500
--json`` in a subprocess (import, load, compile, least-squares fit, warmup, sampling,
diagnostics) on a 7-curve dataset of about 150 points cut from data/synthetic (written to a
temporary directory: period_vs_V and amplitude_vs_V at k = 134.7 N/m, period_vs_V at
k = 1077 N/m, the three slip_velocity curves every 10th point, the first 80 samples of the
force series).
Requirement: <= 10 minutes on 2 cores. Also printed: what one gradient of the log
posterior costs (compiled, forward mode, one position), how many leapfrog steps a draw
takes (mean over all draws) and where the time goes (fit, compiling the one sampler
program, warmup, sampling), from the report's ``posterior.timings``. The chains run in two
groups, one per CPU core (docs/fitting.md, "Posterior sampling").

``--xla-flag``: the same command in fresh processes without the compilation cache
(``GRANFRIC_NO_CACHE=1``), ``--repeats`` times each way, alternating: as the command line
runs a posterior (with the loop kernels of ``granfric.configure_xla_cpu``,
``fitting.cli.use_loop_kernels``), and with XLA's default loop threshold (1 KiB) pinned in
``XLA_FLAGS``; it prints each run's time split, the medians and their ratios.

``--recording``: the event posterior on a real recording instead, ``granfric fit
data/colas2019 --events --random-F0 --curve k168_V1100.csv.gz --max-events 4 --posterior
... --json`` (4 catalogued slips, a level per slip; docs/event-fit.md, "Posterior"), with
the same figures (no requirement is stated for it).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
#: File -> the points of it in the benchmark dataset (7 curves, 146 points). The force
#: series is a window at full resolution (its first 80 samples, one slip), not every n-th
#: sample: a series sampled more coarsely than the slip duration has no point inside a slip,
#: which leaves F0 and the series' time origin tied (docs/fitting.md, "Posterior sampling").
PICK = {
    "period_vs_V_k134.7.csv": slice(None),
    "amplitude_vs_V_k134.7.csv": slice(None),
    "period_vs_V_k1077.csv": slice(None),
    "slip_velocity_V40um.csv": slice(None, None, 10),
    "slip_velocity_V113um.csv": slice(None, None, 10),
    "slip_velocity_V400um.csv": slice(None, None, 10),
    "force_series_fig2.csv": slice(0, 80),
}


def write_dataset(path: Path) -> int:
    """Write the benchmark dataset (CSV in SI + manifest) to ``path``; return its points."""
    sys.path.insert(0, str(ROOT))
    import fitting

    ds = fitting.load_dataset(ROOT / "data/synthetic")
    lines = ['title = "posterior benchmark (cut from data/synthetic)"', 'reference = "synthetic"']
    n = 0
    units = dict(period_vs_V="s", amplitude_vs_V="m", slip_velocity="m/s", force_series="1")
    for c in ds.curves:
        if c.file not in PICK:
            continue
        c = dataclasses.replace(c, x=c.x[PICK[c.file]], y=c.y[PICK[c.file]])
        n += c.x.size
        np.savetxt(path / c.file, np.column_stack([c.x, c.y]), delimiter=",", fmt="%.12g")
        lines += ["", "[[curves]]", f'file = "{c.file}"', f'kind = "{c.kind}"']
        lines += [f'x_unit = "{"m/s" if c.kind.endswith("_vs_V") else "s"}"']
        lines += [f'y_unit = "{units[c.kind]}"', f"k = {c.k!r}", f"M = {c.M!r}"]
        if c.V is not None:
            lines.append(f"V = {c.V!r}")
        if c.sigma is not None:
            lines.append(f"sigma = {c.sigma!r}")
    (path / "dataset.toml").write_text("\n".join(lines) + "\n")
    return n


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--chains", type=int, default=4)
    ap.add_argument("--samples", type=int, default=500)
    ap.add_argument("--warmup", type=int, default=500)
    ap.add_argument("--recording", action="store_true", help="the event posterior on k168_V1100")
    ap.add_argument(
        "--xla-flag",
        action="store_true",
        help="compare the command line's loop kernels with XLA's default, alternating",
    )
    ap.add_argument("--repeats", type=int, default=2, help="runs each way (--xla-flag)")
    args = ap.parse_args()
    exe = Path(sys.executable).with_name("granfric")
    print(f"load average at start: {os.getloadavg()[0]:.1f} ({os.cpu_count()} cores)")
    with tempfile.TemporaryDirectory() as tmp:
        if args.recording:
            cmd = [str(exe), "fit", str(ROOT / "data/colas2019"), "--events", "--random-F0"]
            cmd += ["--curve", "k168_V1100.csv.gz", "--max-events", "4"]
            cmd += ["--posterior", "--json", "--quiet"]
            what = "granfric fit --events --random-F0 --posterior (k168_V1100, 4 slips)"
        else:
            n = write_dataset(Path(tmp))
            print(f"dataset: {len(PICK)} curves, {n} points")
            cmd = [str(exe), "fit", tmp, "--posterior", "--json", "--quiet"]
            what = "granfric fit --posterior"
        cmd += ["--chains", str(args.chains), "--samples", str(args.samples)]
        cmd += ["--warmup", str(args.warmup)]
        if args.xla_flag:
            return compare_loop_kernels(cmd, what, args)
        t = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, check=True)
        elapsed = time.perf_counter() - t
    report = json.loads(proc.stdout)
    post = report["posterior"]
    tm = post["timings"]
    child = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = child.ru_utime + child.ru_stime
    print(f"load average at end: {os.getloadavg()[0]:.1f}")
    print(
        f"CPU time of the run: {cpu:.0f} s (on a shared machine the wall time above includes "
        "waiting for the cores; CPU time / 2 bounds the wall time on 2 idle cores from below)"
    )
    verdict = (
        ""
        if args.recording
        else " (requirement <= 600 s) " + ("PASS" if elapsed <= 600 else "FAIL")
    )
    print(
        f"whole process: {what}, {args.chains} chains x {args.samples} draws "
        f"(warmup {args.warmup}): {elapsed:.0f} s{verdict}"
    )
    print(
        f"  least-squares fit {report['elapsed_s']:.1f} s, compiling the sampler "
        f"{tm['compile_s']:.1f} s (one program, for {tm['devices']} devices in parallel), "
        f"warmup {tm['warmup_s']:.1f} s, sampling {tm['sampling_s']:.1f} s"
    )
    print(
        f"  sampling wall time per leapfrog step (one gradient of the log posterior, NUTS "
        f"included): {1e3 * tm['leapfrog_step_s']:.1f} ms ({report['n_points']} points, "
        "forward mode)"
    )
    print(
        f"  leapfrog steps per draw: {tm['leapfrog_per_draw']:.1f} (mean over all draws), "
        f"per warmup step {tm['leapfrog_per_warmup_step']:.1f}"
    )
    print(f"  divergences {post['divergences']}, draws {post['draws']}")

    def num(x, spec):  # diagnostics of a chain that never moved are null in the JSON
        return "n/a" if x is None else format(x, spec)

    for name in post["mean"]:
        print(
            f"  {name:<11} mean {num(post['mean'][name], '.5g')}  "
            f"sd {num(post['sd'][name], '.3g')}  R-hat {num(post['rhat'][name], '.3f')}  "
            f"ess_bulk {num(post['ess_bulk'][name], '.0f')}"
        )
    if proc.stderr.strip():
        print("stderr of the run:\n" + proc.stderr.strip())


def compare_loop_kernels(cmd, what, args):
    """``--xla-flag``: the command as the command line runs it (loop kernels) and with XLA's
    default loop threshold pinned, alternating, each in a fresh process with no cache."""
    sys.path.insert(0, str(ROOT))
    from granfric._compile import XLA_DEFAULT_LOOP_FLAG as default

    modes = {"loop kernels": {}, "XLA default": {"XLA_FLAGS": default}}
    rows = {m: [] for m in modes}
    print(f"{what}, {args.chains} chains x {args.samples} draws (warmup {args.warmup})")
    print(f"  XLA default: XLA_FLAGS={default}")
    for i in range(args.repeats):
        for mode, extra in modes.items():
            env = dict(os.environ, GRANFRIC_NO_CACHE="1")
            env.pop("XLA_FLAGS", None)
            env.update(extra)
            t = time.perf_counter()
            proc = subprocess.run(cmd, capture_output=True, text=True, check=True, env=env)
            elapsed = time.perf_counter() - t
            tm = json.loads(proc.stdout)["posterior"]["timings"]
            assert tm["xla_loop_kernels"] == (not extra), (mode, tm["xla_loop_kernels"])
            row = dict(
                whole=elapsed,
                compile=tm["compile_s"],
                warmup=tm["warmup_s"],
                sampling=tm["sampling_s"],
                leapfrog_ms=1e3 * tm["leapfrog_step_s"],
                per_draw=tm["leapfrog_per_draw"],
            )
            rows[mode].append(row)
            print(
                f"  run {i + 1} {mode:<12}: whole process {elapsed:6.1f} s, compiling the "
                f"sampler {row['compile']:5.1f} s, warmup {row['warmup']:6.1f} s, sampling "
                f"{row['sampling']:6.1f} s, leapfrog step {row['leapfrog_ms']:5.1f} ms "
                f"({row['per_draw']:.1f} per draw); load {os.getloadavg()[0]:.1f}"
            )
    med = {m: {k: float(np.median([r[k] for r in rs])) for k in rs[0]} for m, rs in rows.items()}
    a, b = med["loop kernels"], med["XLA default"]
    for key, label in (
        ("whole", "whole process (s)"),
        ("compile", "compiling the sampler (s)"),
        ("warmup", "warmup (s)"),
        ("sampling", "sampling (s)"),
        ("leapfrog_ms", "leapfrog step (ms)"),
    ):
        print(
            f"  median {label:<26} loop kernels {a[key]:7.1f}   XLA default {b[key]:7.1f}"
            f"   ratio {a[key] / b[key]:.2f}"
        )


if __name__ == "__main__":
    main()

"""Slip-event catalogue timing (run: python benchmarks/bench_events.py).

Requirement: a 751k-sample recording catalogued in <= 5 s. Measured on
data/colas2019/k168_V42.csv.gz (751 281 samples at 2 kHz): ``fitting.catalogue_events`` on
the loaded curve, wall-clock median of ``--repeats`` calls (the load itself is timed apart,
and so is the whole ``granfric events --json`` process on that one recording).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FILE = "k168_V42.csv.gz"
REQUIREMENT_S = 5.0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    import fitting

    print(f"load average at start: {os.getloadavg()[0]:.2f}")
    t = time.perf_counter()
    ds = fitting.load_dataset(ROOT / "data/colas2019")
    curve = ds.curve(FILE)
    print(f"load_dataset (six recordings): {time.perf_counter() - t:.2f} s")
    times = []
    for _ in range(args.repeats):
        t = time.perf_counter()
        cat = fitting.catalogue_events(curve, g=ds.g)
        times.append(time.perf_counter() - t)
    times.sort()
    median = times[len(times) // 2]
    print(
        f"catalogue_events({FILE}, {curve.x.size} samples): median {median:.2f} s "
        f"(min {times[0]:.2f}, max {times[-1]:.2f}; {len(cat)} events)"
    )
    exe = [sys.executable, "-m", "fitting.cli"]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    t = time.perf_counter()
    subprocess.run(
        [*exe, "events", str(ROOT / "data/colas2019"), "--curve", FILE, "--json", "--quiet"],
        check=True,
        capture_output=True,
        env=env,
    )
    whole = time.perf_counter() - t
    print(f"granfric events --curve {FILE} --json, whole process: {whole:.2f} s")
    print(f"load average at end: {os.getloadavg()[0]:.2f}")
    verdict = "PASS" if median <= REQUIREMENT_S else "FAIL"
    print(f"requirement: catalogue <= {REQUIREMENT_S:g} s: {verdict}")
    return 0 if verdict == "PASS" else 1


if __name__ == "__main__":
    sys.exit(main())

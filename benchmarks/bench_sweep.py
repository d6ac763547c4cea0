"""Sweep benchmarks against the issue's requirements (see benchmarks/README.md).

(a) a 200,000-point ``granfric sweep`` as a whole process vs a scipy loop over the same
    points (scipy per-point cost measured on 100 random points of the batch, extrapolated);
(b) steady-state throughput of ``gf.sweep`` after compilation, sharded and unsharded;
(c) a 10^6-point sweep in a subprocess: wall time and peak RSS;
(d) ``critical_velocity`` for one (k, M) after compilation.

Run from the repository root: ``python benchmarks/bench_sweep.py`` (~4 min on 2 cores).
XLA_FLAGS=--xla_force_host_platform_device_count=2 is set for everything (one XLA device
per core; without it XLA:CPU has one device and a sweep runs on one core).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import numpy as np  # noqa: E402

M = 0.0109
K = (134.7, 1077.0)
V_MIN, V_MAX = 1e-6, 2e-2
RTOL, ATOL = 1e-7, 1e-9  # gf.sweep's defaults; the scipy loop uses the same
rows: list[tuple[str, str, str, str]] = []


def report(name, value, requirement="", passed=None):
    verdict = "" if passed is None else ("PASS" if passed else "FAIL")
    rows.append((name, value, requirement, verdict))
    print(f"{name}: {value}  {requirement} {verdict}", flush=True)


def load():
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f}"


def bench_cli(tmp: Path):
    n_V = 100_000
    out = tmp / "sweep.csv"
    cmd = [
        sys.executable,
        "-m",
        "fitting.cli",
        "sweep",
        "--k",
        ",".join(map(str, K)),
        "--M",
        str(M),
        "--V-min",
        str(V_MIN),
        "--V-max",
        str(V_MAX),
        "--n-V",
        str(n_V),
        "--out",
        str(out),
        "--no-progress",
    ]
    t = time.perf_counter()
    run = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    wall = time.perf_counter() - t
    if run.returncode:
        raise RuntimeError(run.stderr)
    print(run.stdout.strip())
    n = len(K) * n_V

    from reference import reference_cycle

    rng = np.random.default_rng(0)
    V = np.geomspace(V_MIN, V_MAX, n_V)
    pick = rng.choice(n, size=100, replace=False)
    times = []
    for i in pick:
        k, v = K[i // n_V], V[i % n_V]
        t = time.perf_counter()
        reference_cycle(146.99, 0.392, 0.44, 0.22, 2.0, k, M, v, rtol=RTOL, atol=ATOL)
        times.append(time.perf_counter() - t)
    per_point = float(np.mean(times))
    scipy_total = per_point * n
    report("(a) granfric sweep, 200k points, whole process", f"{wall:.1f} s ({n / wall:,.0f}/s)")
    report(
        "(a) scipy reference per point (100 random points)",
        f"{per_point * 1e3:.2f} ms mean, "
        f"{np.median(times) * 1e3:.2f} ms median -> {scipy_total:.0f} s for 200k",
    )
    ratio = scipy_total / wall
    report("(a) speed-up, whole CLI process vs scipy loop", f"{ratio:.0f}x", ">= 50x", ratio >= 50)


def bench_throughput():
    import jax

    import granfric as gf

    n_dev = len(jax.devices())
    V = np.geomspace(V_MIN, V_MAX, 2**15)
    app = gf.Apparatus(k=np.array(K)[:, None], M=M, V=V[None, :])
    params = gf.FrictionParams.paper()
    n = 2 * V.size
    for shard in (True, False):
        gf.sweep(params, app, shard=shard, progress=False)  # compile
        t = time.perf_counter()
        c = gf.sweep(params, app, shard=shard, progress=False)
        dt = time.perf_counter() - t
        rate = n / dt
        counts = np.bincount(np.asarray(c.regime_code).ravel(), minlength=3)
        report(
            f"(b) gf.sweep throughput, shard={shard} ({n_dev if shard else 1} device(s))",
            f"{rate:,.0f} cycles/s ({n} points, regimes {counts.tolist()}, {dt:.1f} s)",
            ">= 50,000/s (goal)",
            rate >= 50_000,
        )


_MILLION = textwrap.dedent(
    """
    import json, resource, time
    t0 = time.perf_counter()
    import numpy as np
    import granfric as gf
    V = np.geomspace(1e-6, 2e-2, 500_000)
    c = gf.sweep(gf.FrictionParams.paper(),
                 gf.Apparatus(k=np.array([134.7, 1077.0])[:, None], M=0.0109, V=V[None, :]),
                 progress=False)
    hwm_kb = next(int(line.split()[1]) for line in open("/proc/self/status")
                  if line.startswith("VmHWM:"))  # peak RSS of this process image
    print(json.dumps(dict(wall=time.perf_counter() - t0, ok=int((c.status == 0).sum()),
                          rss_mb=hwm_kb / 1024)))
    """
)


def bench_million():
    t = time.perf_counter()
    run = subprocess.run(
        [sys.executable, "-c", _MILLION], cwd=ROOT, capture_output=True, text=True, timeout=900
    )
    wall = time.perf_counter() - t
    if run.returncode:
        raise RuntimeError(run.stderr)
    out = json.loads(run.stdout.strip().splitlines()[-1])
    report(
        "(c) 10^6-point sweep, wall (process incl. import + compile)",
        f"{wall:.1f} s ({out['ok']} ok)",
        "< 300 s",
        wall < 300,
    )
    report(
        "(c) 10^6-point sweep, peak RSS",
        f"{out['rss_mb']:.0f} MB",
        "< 2048 MB",
        out["rss_mb"] < 2048,
    )


def bench_vc():
    import granfric as gf

    params = gf.FrictionParams.paper()
    t = time.perf_counter()
    float(gf.critical_velocity(params, 1077.0, M))
    compile_s = time.perf_counter() - t
    times = []
    for k in np.linspace(1000.0, 1100.0, 10):
        t = time.perf_counter()
        float(gf.critical_velocity(params, float(k), M))
        times.append(time.perf_counter() - t)
    med = float(np.median(times))
    report("(d) critical_velocity compile + first call", f"{compile_s:.1f} s")
    report(
        "(d) critical_velocity after compile",
        f"{med * 1e3:.1f} ms median of 10",
        "< 1 s",
        med < 1.0,
    )


def main():
    import jax

    print(f"start: {load()}; XLA_FLAGS={os.environ['XLA_FLAGS']}; devices {jax.devices()}")
    with tempfile.TemporaryDirectory() as tmp:
        bench_cli(Path(tmp))
    print(load())
    bench_throughput()
    print(load())
    bench_million()
    print(load())
    bench_vc()
    print(f"end: {load()}")
    width = max(len(r[0]) for r in rows)
    print("\n" + "measurement".ljust(width) + " | value | requirement | result")
    for name, value, req, verdict in rows:
        print(f"{name.ljust(width)} | {value} | {req} | {verdict}")


if __name__ == "__main__":
    main()

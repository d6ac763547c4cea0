"""Sweep benchmarks against the issue's requirements (see benchmarks/README.md).

(a) a 200,000-point ``granfric sweep`` as a whole process, with an empty compilation cache
    (cold) and again with the cache it filled (warm), each vs a scipy loop over the same
    points (scipy per-point cost measured in the same run on 100 random points of the
    batch, extrapolated); requirements >= 50x cold and >= 100x warm;
(b) steady-state throughput of ``gf.sweep`` after compilation, sharded and unsharded;
(c) a 10^6-point sweep in a subprocess: wall time and peak RSS;
(d) ``critical_velocity`` for one (k, M) after compilation.

Run from the repository root: ``python benchmarks/bench_sweep.py`` (~4 min on 2 cores);
``--quick``: (a) and (b) on small batches only, to check the script itself.
``--xla-flag [--repeats N]``: instead, (b)'s sharded throughput in fresh processes without
the compilation cache, N times each way, alternating, with the loop kernels of
``granfric.configure_xla_cpu`` and with XLA's default loop threshold (1 KiB, pinned in
``XLA_FLAGS``): the first call (compiling) and the steady state of each, the medians, their
ratio, and whether the two gave the same periods bit for bit.
XLA_FLAGS=--xla_force_host_platform_device_count=2 is set for everything (one XLA device
per core; without it XLA:CPU has one device and a sweep runs on one core).
"""

from __future__ import annotations

import argparse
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


def _cli_run(out: Path, n_V: int, cache: Path):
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
        "--force",
        "--no-progress",
    ]
    env = {k: v for k, v in os.environ.items() if not k.startswith("GRANFRIC_")}
    env["GRANFRIC_CACHE_DIR"] = str(cache)
    t = time.perf_counter()
    run = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600, env=env)
    wall = time.perf_counter() - t
    if run.returncode:
        raise RuntimeError(run.stderr)
    print(run.stdout.strip())
    return wall


def bench_cli(tmp: Path, n_V: int = 100_000, n_scipy: int = 100, n_warm: int = 3):
    out = tmp / "sweep.csv"
    n = len(K) * n_V
    cold = _cli_run(out, n_V, tmp / "cache")  # the first run fills the empty cache
    warm = [_cli_run(out, n_V, tmp / "cache") for _ in range(n_warm)]
    print(f"warm runs: {', '.join(f'{w:.2f} s' for w in warm)}")
    walls = {"cold": cold, "warm": float(np.median(warm))}

    from reference import reference_cycle

    rng = np.random.default_rng(0)
    V = np.geomspace(V_MIN, V_MAX, n_V)
    pick = rng.choice(n, size=n_scipy, replace=False)
    times = []
    for i in pick:
        k, v = K[i // n_V], V[i % n_V]
        t = time.perf_counter()
        reference_cycle(146.99, 0.392, 0.44, 0.22, 2.0, k, M, v, rtol=RTOL, atol=ATOL)
        times.append(time.perf_counter() - t)
    per_point = float(np.mean(times))
    scipy_total = per_point * n
    report(
        f"(a) scipy reference per point ({n_scipy} random points)",
        f"{per_point * 1e3:.2f} ms mean, "
        f"{np.median(times) * 1e3:.2f} ms median -> {scipy_total:.0f} s for {n:,}",
    )
    for name, goal in (("cold", 50), ("warm", 100)):
        wall = walls[name]
        what = "empty cache" if name == "cold" else f"warm cache, median of {n_warm}"
        report(
            f"(a) granfric sweep, {n:,} points, whole process, {what}",
            f"{wall:.2f} s ({n / wall:,.0f}/s)",
        )
        ratio = scipy_total / wall
        report(
            f"(a) speed-up, whole CLI process ({name} cache) vs scipy loop",
            f"{ratio:.0f}x",
            f">= {goal}x",
            ratio >= goal,
        )


def bench_throughput(n_V: int = 2**15):
    import jax

    import granfric as gf

    n_dev = len(jax.devices())
    V = np.geomspace(V_MIN, V_MAX, n_V)
    app = gf.Apparatus(k=np.array(K)[:, None], M=M, V=V[None, :])
    params = gf.FrictionParams.paper()
    n = 2 * V.size
    for shard in (True, False):
        gf.sweep(params, app, shard=shard, progress=False)  # compile
        walls = []
        for _ in range(3):
            t = time.perf_counter()
            c = gf.sweep(params, app, shard=shard, progress=False)
            walls.append(time.perf_counter() - t)
        dt = float(np.median(walls))
        rate = n / dt
        counts = np.bincount(np.asarray(c.regime_code).ravel(), minlength=3)
        devices = f"{n_dev if shard else 1} device(s)"
        report(
            f"(b) gf.sweep throughput, shard={shard} ({devices})",
            f"{rate:,.0f} cycles/s ({n} points, regimes {counts.tolist()}, "
            f"median of 3: {dt:.2f} s)",
            # The requirement is for the 2 cores; one device is shown for comparison.
            ">= 100,000/s on 2 cores" if shard else "",
            rate >= 100_000 if shard else None,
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


_THROUGHPUT = textwrap.dedent(
    """
    import hashlib, json, time
    import numpy as np
    import granfric as gf
    V = np.geomspace(1e-6, 2e-2, N_V)
    app = gf.Apparatus(k=np.array([134.7, 1077.0])[:, None], M=0.0109, V=V[None, :])
    params = gf.FrictionParams.paper()
    t = time.perf_counter()
    gf.sweep(params, app, progress=False)
    first = time.perf_counter() - t
    walls = []
    for _ in range(3):
        t = time.perf_counter()
        c = gf.sweep(params, app, progress=False)
        walls.append(time.perf_counter() - t)
    digest = hashlib.sha256(np.asarray(c.period).tobytes()).hexdigest()
    print(json.dumps(dict(first=first, steady=float(np.median(walls)), digest=digest,
                          flag=gf._compile.xla_cpu_configured())))
    """
)


def compare_loop_kernels(repeats: int, n_V: int = 2**15):
    """``--xla-flag`` (module docstring)."""
    sys.path.insert(0, str(ROOT))
    from granfric._compile import XLA_CPU_FLAG, XLA_DEFAULT_LOOP_FLAG

    base = os.environ["XLA_FLAGS"]
    modes = {"loop kernels": XLA_CPU_FLAG, "XLA default": XLA_DEFAULT_LOOP_FLAG}
    print(f"gf.sweep of {2 * n_V} points; XLA_FLAGS={base} plus each mode's entry; {load()}")
    got = {m: [] for m in modes}
    code = _THROUGHPUT.replace("N_V", str(n_V))
    for i in range(repeats):
        for mode, flag in modes.items():
            env = dict(os.environ, GRANFRIC_NO_CACHE="1", XLA_FLAGS=f"{base} {flag}")
            env["PYTHONPATH"] = str(ROOT)
            run = subprocess.run(
                [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
            )
            out = json.loads(run.stdout.strip().splitlines()[-1])
            assert out["flag"] == (mode == "loop kernels"), out
            got[mode].append(out)
            print(
                f"  run {i + 1} {mode:<12}: first call {out['first']:5.2f} s, steady "
                f"{2 * n_V / out['steady']:,.0f} cycles/s ({out['steady']:.3f} s); "
                f"{load()}"
            )
    med = {
        m: {k: float(np.median([o[k] for o in v])) for k in ("first", "steady")}
        for m, v in got.items()
    }
    a, b = med["loop kernels"], med["XLA default"]
    print(
        f"  medians: first call {a['first']:.2f} s against {b['first']:.2f} s (ratio "
        f"{a['first'] / b['first']:.2f}); steady {2 * n_V / a['steady']:,.0f} against "
        f"{2 * n_V / b['steady']:,.0f} cycles/s (time ratio {a['steady'] / b['steady']:.2f})"
    )
    digests = {o["digest"] for v in got.values() for o in v}
    print(f"  the same periods bit for bit in every run: {len(digests) == 1}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="small (a) and (b) only")
    parser.add_argument("--xla-flag", action="store_true", help="loop kernels vs XLA's default")
    parser.add_argument("--repeats", type=int, default=3, help="runs each way (--xla-flag)")
    args = parser.parse_args()
    if args.xla_flag:
        return compare_loop_kernels(args.repeats)
    quick = args.quick
    import jax

    print(f"start: {load()}; XLA_FLAGS={os.environ['XLA_FLAGS']}; devices {jax.devices()}")
    with tempfile.TemporaryDirectory() as tmp:
        if quick:
            bench_cli(Path(tmp), n_V=2000, n_scipy=20)
        else:
            bench_cli(Path(tmp))
    print(load())
    bench_throughput(2**11 if quick else 2**15)
    print(load())
    if not quick:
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

"""Core performance benchmarks of granfric (CPU), with the project's requirements.

Run from the repository root:

    python benchmarks/bench_core.py            # full run, a few minutes on 2 cores
    python benchmarks/bench_core.py --quick    # smaller batch and fewer repeats (smoke test)

Sections (see benchmarks/README.md):

  A1  exact solver, one (k, M, V) per call, after compile           requirement <= 1 ms
  A2  exact solver, vmapped batch, sharded over the host's cores    requirement >= 50,000 cycles/s
  A3  the same points with the independent scipy reference solver (tests/reference.py),
      same tolerances; speed ratios and an accuracy check (like with like)
  A4  smoothed model, Fig-2 case over 5 cycles, Tsit5 vs Kvaerno5   requirement <= 50 ms

Every time is the median of repeated measurements (the machine is shared).
"""

from __future__ import annotations

import os

# Must come before jax is imported: expose each CPU core as its own XLA device.
_N_HOST_DEVICES = max(1, min(os.cpu_count() or 1, 2))
_flag = f"--xla_force_host_platform_device_count={_N_HOST_DEVICES}"
if "xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + _flag).strip()

import argparse  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import diffrax  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from jax.sharding import Mesh, NamedSharding  # noqa: E402
from jax.sharding import PartitionSpec as P  # noqa: E402

import granfric as gf  # noqa: E402
from granfric import _smooth  # noqa: E402
from granfric._exact import _sanitise  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from reference import reference_cycle  # noqa: E402

M_PLATE = 0.0109  # kg
K_VALUES = (134.7, 1077.0)  # N/m: the paper's Fig 2 and Fig 5 springs
V_RANGE = (1e-6, 5e-3)  # m/s
# Exact solver, dimensionless: A1 at stick_slip_cycle's default, A2/A3 at gf.sweep's default
# (scipy is run at the same tolerance as the granfric numbers it is compared with).
RTOL, ATOL = 1e-8, 1e-10
SWEEP_RTOL, SWEEP_ATOL = 1e-7, 1e-9

SHARDED_MAX_CHUNK = 16384  # larger sharded chunks hung here (see README)

REQ_SINGLE_S = 1e-3
REQ_THROUGHPUT = 50_000.0
REQ_SMOOTH_S = 50e-3

PARAMS = gf.FrictionParams.paper()

ROWS: list[tuple[str, str, str, str]] = []  # (label, value, requirement, verdict)


def row(label, value, requirement="", verdict=""):
    ROWS.append((label, value, requirement, verdict))
    print(f"  {label}: {value}  {requirement} {verdict}", flush=True)


def section(title):
    ROWS.append((title, None, None, None))
    print(f"\n== {title}", flush=True)


def verdict(ok):
    return "PASS" if ok else "FAIL"


def timed(fn, repeats):
    """Median and all wall times of ``fn()`` (which must block until done)."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times


def first_call(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def fmt_ms(s):
    return f"{s * 1e3:.3f} ms"


def fmt_rate(r):
    return f"{r:,.0f} cycles/s"


def cycle_exact(k, V, rtol=RTOL, atol=ATOL):
    return gf.stick_slip_cycle(PARAMS, gf.Apparatus(k=k, M=M_PLATE, V=V), rtol=rtol, atol=atol)


# ---------------------------------------------------------------------------------------
# A1: one call


def bench_single(repeats):
    section("A1  exact solver, single call (rtol 1e-8, atol 1e-10), after compile")
    f = jax.jit(cycle_exact)
    cases = [
        ("Fig 2: k=134.7 N/m, V=113.33 um/s", 134.7, 113.33e-6),
        ("Fig 5: k=1077 N/m, V=5.67 mm/s", 1077.0, 5.67e-3),
    ]
    compile_s, _ = first_call(lambda: jax.block_until_ready(f(134.7, 113.33e-6)))
    row("compile + first call (jax.jit wrapper)", f"{compile_s:.2f} s")
    results = {}
    for name, k, V in cases:
        args = (jnp.asarray(k), jnp.asarray(V))
        jax.block_until_ready(f(*args))
        med, _ = timed(lambda: jax.block_until_ready(f(*args)), repeats)
        row(
            f"{name}, jax.jit(...) per call (median of {repeats})",
            fmt_ms(med),
            "req <= 1 ms",
            verdict(med <= REQ_SINGLE_S),
        )
        results[name] = med
    # Direct call of the public function (eqx.filter_jit, Python-side dispatch included).
    app = gf.Apparatus(k=134.7, M=M_PLATE, V=113.33e-6)
    compile_direct, _ = first_call(
        lambda: jax.block_until_ready(gf.stick_slip_cycle(PARAMS, app, rtol=RTOL, atol=ATOL))
    )
    med, _ = timed(
        lambda: jax.block_until_ready(gf.stick_slip_cycle(PARAMS, app, rtol=RTOL, atol=ATOL)),
        repeats,
    )
    row("compile + first call (gf.stick_slip_cycle direct)", f"{compile_direct:.2f} s")
    row(
        f"Fig 2, gf.stick_slip_cycle direct per call (median of {repeats})",
        fmt_ms(med),
        "req <= 1 ms",
        verdict(med <= REQ_SINGLE_S),
    )
    return results[cases[0][0]]


# ---------------------------------------------------------------------------------------
# A2: vmapped throughput


def make_batch(n):
    """n points: n/2 log-spaced V in V_RANGE for each k (a (k, V) sweep, k-major)."""
    half = n // 2
    V = np.logspace(np.log10(V_RANGE[0]), np.log10(V_RANGE[1]), half)
    ks = np.repeat(np.asarray(K_VALUES), half)
    Vs = np.tile(V, 2)
    return ks, Vs


def run_batch(fn, chunks, sync_each=False):
    """Run every chunk; returns the list of outputs.

    By default all chunks are dispatched asynchronously, then waited for. ``sync_each``
    waits for each chunk before dispatching the next: needed for the sharded program, whose
    per-step cross-device all-reduce (the vmapped while loop's "any lane still running")
    can deadlock XLA:CPU's collective rendezvous when many sharded executions are queued on
    a 2-thread pool (seen here: "Termination timeout for all reduce ... Expected 2 threads").
    """
    if sync_each:
        return [jax.block_until_ready(fn(k, V)) for k, V in chunks]
    outs = [fn(k, V) for k, V in chunks]
    return jax.block_until_ready(outs)


def bench_throughput(n, chunk_sizes, repeats):
    devices = jax.devices()
    section(
        f"A2  exact solver, vmapped throughput, {n} points "
        f"(k in {K_VALUES} N/m x {n // 2} log-spaced V in [1e-6, 5e-3] m/s), "
        f"{len(devices)} CPU devices"
    )
    ks, Vs = make_batch(n)
    vmapped = jax.vmap(lambda k, V: cycle_exact(k, V, SWEEP_RTOL, SWEEP_ATOL))

    mesh = Mesh(np.asarray(devices), ("batch",))
    sharding = NamedSharding(mesh, P("batch"))
    f_sharded = jax.jit(vmapped, in_shardings=(sharding, sharding), out_shardings=sharding)
    f_single = jax.jit(vmapped)

    def chunks_for(size, place):
        return [(place(ks[i : i + size]), place(Vs[i : i + size])) for i in range(0, n, size)]

    def per_device_chunks(size):
        # Each chunk split in contiguous halves, one half committed to each device; the
        # halves run as independent programs (no cross-device synchronisation).
        out = []
        for i in range(0, n, size):
            for j, d in enumerate(devices):
                lo = i + j * size // len(devices)
                hi = i + (j + 1) * size // len(devices)
                out.append((jax.device_put(ks[lo:hi], d), jax.device_put(Vs[lo:hi], d)))
        return out

    modes = {
        "sharded jit (NamedSharding, P('batch'))": (
            f_sharded,
            lambda size: chunks_for(size, lambda x: jax.device_put(x, sharding)),
        ),
        "single device (unsharded)": (
            f_single,
            lambda size: chunks_for(size, lambda x: jax.device_put(x, devices[0])),
        ),
    }
    if len(devices) > 1:
        modes["per-device async (one half per device)"] = (f_single, per_device_chunks)

    best = {}  # mode -> (rate, chunk)
    result_full = None
    for mode, (fn, make_chunks) in modes.items():
        for size in chunk_sizes:
            size = min(size, n)
            if mode.startswith("sharded") and size > SHARDED_MAX_CHUNK:
                # Observed: the sharded program on a 65536-point chunk hung (0% CPU, no
                # rendezvous timeout) on this 2-core machine; see benchmarks/README.md.
                row(f"{mode}, chunk {size}", "skipped (hangs in XLA:CPU all-reduce)")
                continue
            chunks = make_chunks(size)
            sync = mode.startswith("sharded")
            compile_s, outs = first_call(lambda: run_batch(fn, chunks[:1], sync))
            med, _ = timed(lambda: run_batch(fn, chunks, sync), repeats)
            rate = n / med
            row(
                f"{mode}, chunk {size}: batch time (median of {repeats})",
                f"{med:.3f} s = {fmt_rate(rate)}  [compile+first {compile_s:.1f} s]",
                "req >= 50,000/s",
                verdict(rate >= REQ_THROUGHPUT),
            )
            if mode not in best or rate > best[mode][0]:
                best[mode] = (rate, size)
            if result_full is None and mode.startswith("sharded"):
                outs = run_batch(fn, chunks, sync)
                result_full = jax.tree.map(
                    lambda *xs: np.concatenate([np.asarray(x) for x in xs]), *outs
                )
    for mode, (rate, size) in best.items():
        row(
            f"best {mode}",
            f"{fmt_rate(rate)} at chunk {size}",
            "req >= 50,000/s",
            verdict(rate >= REQ_THROUGHPUT),
        )

    # Sanity of the batch: every point solved, regimes as expected.
    status = result_full.status
    regimes = {
        gf.REGIMES[c]: int(np.sum((result_full.regime_code == c) & (status == 0))) for c in range(3)
    }
    row("batch: status ok / total", f"{int(np.sum(status == 0))} / {n}")
    row("batch: regimes", ", ".join(f"{k} {v}" for k, v in regimes.items()))

    # Order sensitivity: the same points shuffled (vmapped while loops run in lockstep, so a
    # chunk costs as much as its slowest lane; a sorted sweep has homogeneous chunks).
    perm = np.random.default_rng(1).permutation(n)
    ks_s, Vs_s = ks[perm], Vs[perm]
    shuffled = {}
    for mode in modes:
        if mode.startswith("single"):
            continue
        fn, _ = modes[mode]
        size = best[mode][1]
        if mode.startswith("sharded"):
            chunks = [
                (
                    jax.device_put(ks_s[i : i + size], sharding),
                    jax.device_put(Vs_s[i : i + size], sharding),
                )
                for i in range(0, n, size)
            ]
        else:
            chunks = []
            for i in range(0, n, size):
                for j, d in enumerate(devices):
                    lo = i + j * size // len(devices)
                    hi = i + (j + 1) * size // len(devices)
                    chunks.append((jax.device_put(ks_s[lo:hi], d), jax.device_put(Vs_s[lo:hi], d)))
        sync = mode.startswith("sharded")
        run_batch(fn, chunks[: len(devices)], sync)
        med, _ = timed(lambda: run_batch(fn, chunks, sync), repeats)
        shuffled[mode] = n / med
        row(
            f"{mode}, chunk {size}, points shuffled",
            fmt_rate(n / med),
            "req >= 50,000/s",
            verdict(n / med >= REQ_THROUGHPUT),
        )
    best_rate = max(r for r, _ in best.values())
    return best_rate, (ks, Vs, result_full)


# ---------------------------------------------------------------------------------------
# A3: scipy reference


def bench_scipy(batch, n_points, granfric_rate, granfric_single):
    ks, Vs, res = batch
    section(
        f"A3  scipy reference (tests/reference.py, DOP853), {n_points} random points"
        " of the A2 batch"
    )
    idx = np.random.default_rng(0).choice(len(ks), size=n_points, replace=False)
    p = PARAMS
    args = [
        (
            float(p.alpha),
            float(p.b),
            float(p.F0),
            float(p.F1),
            float(p.n),
            float(ks[i]),
            M_PLATE,
            float(Vs[i]),
        )
        for i in idx
    ]

    def run(rtol, atol):
        times, outs = [], []
        for a in args:
            t0 = time.perf_counter()
            outs.append(reference_cycle(*a, rtol=rtol, atol=atol))
            times.append(time.perf_counter() - t0)
        return np.asarray(times), outs

    times, same_tol = run(SWEEP_RTOL, SWEEP_ATOL)
    per_point_med = float(np.median(times))
    rate = len(times) / float(np.sum(times))
    row(
        f"scipy reference_cycle(rtol={SWEEP_RTOL:g}, atol={SWEEP_ATOL:g}), per point (median)",
        fmt_ms(per_point_med),
    )
    row("scipy throughput (1 core, sum over the subset)", fmt_rate(rate))
    row("speed-up, granfric best vmapped / scipy throughput", f"{granfric_rate / rate:.1f} x")
    row(
        "speed-up, scipy per point / granfric single call (Fig 2, granfric at rtol 1e-8)",
        f"{per_point_med / granfric_single:.1f} x",
    )

    # Accuracy: both at the sweep tolerance against the reference at rtol 1e-12, atol 1e-15.
    _, truth = run(1e-12, 1e-15)
    out = {}
    for name in ("period", "amplitude", "v_max", "slip_duration"):
        want = np.asarray([t[name] for t in truth])
        g = np.asarray(getattr(res, name))[idx]
        s = np.asarray([o[name] for o in same_tol])
        out[name] = (np.max(np.abs(g / want - 1)), np.max(np.abs(s / want - 1)))
    for name, (eg, es) in out.items():
        row(
            f"max rel. error of {name} vs reference@1e-12: granfric | scipy @{SWEEP_RTOL:g}",
            f"{eg:.2e} | {es:.2e}",
        )
    return rate


# ---------------------------------------------------------------------------------------
# A4: smoothed model


def bench_smooth(repeats):
    section(
        "A4  smoothed model, Fig-2 case, smooth_cycle(n_cycles=5, eps=1e-4, rtol 1e-8, atol 1e-10)"
    )
    app = gf.Apparatus.paper_fig2()
    exact = gf.stick_slip_cycle(PARAMS, app, rtol=1e-12, atol=1e-14)
    out = {}
    for name, solver, reps in (
        ("Tsit5 (explicit, default)", diffrax.Tsit5(), repeats),
        ("Kvaerno5 (implicit)", diffrax.Kvaerno5(), max(3, repeats // 4)),
    ):
        f = jax.jit(lambda p, a, solver=solver: gf.smooth_cycle(p, a, n_cycles=5, solver=solver))
        compile_s, c = first_call(lambda: jax.block_until_ready(f(PARAMS, app)))
        med, _ = timed(lambda: jax.block_until_ready(f(PARAMS, app)), reps)

        opts = _smooth.SmoothOptions(
            gf.DEFAULT_SMOOTHING,
            gf.DEFAULT_RELAXATION,
            solver,
            1e-8,
            1e-10,
            16384,
            diffrax.RecursiveCheckpointAdjoint(),
        )

        @jax.jit
        def stats(p, a):
            _, d = _sanitise(p, a)
            sc = _smooth._scales(d, opts.smoothing, opts.relaxation)
            sol = _smooth._solve(d, sc, _smooth._default_t_end(d, 5), opts, diffrax.SaveAt(t1=True))
            return sol.stats

        st = {k: int(v) for k, v in stats(PARAMS, app).items()}
        row(f"{name}: compile + first call", f"{compile_s:.2f} s")
        if name.startswith("Tsit5"):
            row(
                f"{name}: time per run (median of {reps})",
                fmt_ms(med),
                "req <= 50 ms",
                verdict(med <= REQ_SMOOTH_S),
            )
        else:  # the requirement is on the default solver; this is the comparison
            row(f"{name}: time per run (median of {reps})", fmt_ms(med), "(comparison)")
        row(
            f"{name}: solver steps",
            f"{st['num_steps']} ({st['num_accepted_steps']} accepted, "
            f"{st['num_rejected_steps']} rejected)",
        )
        row(
            f"{name}: period rel. error vs exact",
            f"{abs(float(c.period) / float(exact.period) - 1):.2e}",
        )
        out[name] = (med, st)
    (t_e, s_e), (t_i, s_i) = out.values()
    row(
        "Kvaerno5 / Tsit5",
        f"time {t_i / t_e:.1f} x, steps {s_i['num_steps'] / s_e['num_steps']:.1f} x",
    )
    return out


def print_table():
    print("\n" + "=" * 100)
    print("granfric core benchmark summary")
    print(
        f"jax {jax.__version__}, diffrax {diffrax.__version__}, "
        f"{len(jax.devices())} XLA CPU devices, "
        f"{os.cpu_count()} cores, load avg at end {os.getloadavg()[0]:.2f}"
    )
    w1 = max(len(r[0]) for r in ROWS if r[1] is not None)
    w2 = max(len(r[1]) for r in ROWS if r[1] is not None)
    for label, value, req, ver in ROWS:
        if value is None:
            print(f"\n{label}")
            continue
        print(f"  {label:<{w1}}  {value:<{w2}}  {req:<16} {ver}")


def main():
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--quick", action="store_true", help="small batch, few repeats")
    ap.add_argument("--n", type=int, default=None, help="batch size for A2 (default 2^16)")
    ap.add_argument(
        "--scipy-points", type=int, default=None, help="subset size for A3 (default 100)"
    )
    args = ap.parse_args()
    n = args.n or (2**13 if args.quick else 2**16)
    chunk_sizes = (1024, 4096) if args.quick else (1024, 4096, 16384, 65536)
    reps_single = 50 if args.quick else 100
    reps_batch = 2 if args.quick else 3
    scipy_points = args.scipy_points or (20 if args.quick else 100)
    print(f"load average at start: {os.getloadavg()}")

    single = bench_single(reps_single)
    rate, batch = bench_throughput(n, chunk_sizes, reps_batch)
    bench_scipy(batch, scipy_points, rate, single)
    bench_smooth(8 if args.quick else 20)
    print_table()


if __name__ == "__main__":
    main()

"""How the event model lays out its slips, and how it reads their forces (run: python
benchmarks/bench_event_map.py [--quick]).

The event model (``fitting._event_fit._evaluate``: residuals and Jacobian blocks of every
catalogued slip, the event fit's and the event posterior's likelihood) lays its slips out
in one of three ways: every slip one after another ("one by one", ``jax.lax.map``; on CPU
the least-squares fit's layout for slips of several recordings), each recording's slips
as one vmapped run, its windows cut to the recording's longest, the runs one after another
("by recording", ``EventProblem._groups``; on CPU the posterior's layout), and every slip
vmapped at once ("vmapped"; the fit's layout for one recording, both layouts on other
backends). This script measures them side by side in one process, on the bundled
recordings:

0. The slip force read from the solve's dense output against saved at each time
   (``granfric._random_threshold.DENSE_FROM``): one evaluation of the event posterior's
   likelihood (2 chains vmapped, sampler tolerances) on the 4 slips of k168_V1100 with
   their windows padded to K = 256 ... 1024 samples, and on the 4 slips of k2254_V42
   (windows of 1038-2240 samples): median of 9 later calls of each, the two programs'
   calls alternating, and the largest difference.
1. One evaluation of the event model (r and its Jacobian blocks, forward mode) on the 16
   slips of data/colas2019 (4 recordings, 4 slips each, as ``--max-events 4`` draws them), at
   the fit's start, in the three layouts: first call (trace, compile, run) and the median of
   later calls, and the largest difference from "by recording" relative to the largest value.
2. The whole ``fitting.fit_events`` on the same 16 slips (three layouts), on the 4 slips of
   one recording (k168_V1100, ``random_F0``, as notebooks/05_posterior.ipynb) and on 40
   catalogued slips of one synthetic recording (tests/recordings.py, with creep, as
   tests/test_event_fit.py's command-line test), where "by recording" is one vmapped run,
   against one by one (the program compiled anew for each), with the iterations and the
   parameter differences.
3. (not with ``--quick``) The event posterior of the 4 slips of k168_V1100 (2 chains, 40
   warmup + 40 draws, seed 0), by recording (= vmapped) and one by one, each from its own
   fit of item 2: wall time (mode search, compilation, sampling) and the sampler's own
   ``leapfrog_step_s``.
4. (not with ``--quick``) The event posterior of the 16 slips of 4 recordings (random F0,
   2 chains, 5 warmup + 5 draws, trees of depth 4 at most), by recording and one by one,
   from one fit.

Timings move with the machine's load; compare the columns of one run, not runs.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import fitting  # noqa: E402
from fitting import _event_fit, _event_posterior  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
from recordings import synthetic_recording  # noqa: E402  (tests/: the independent generator)

ORIGINAL = _event_fit._evaluate
LAYOUTS = ("by recording", "one by one", "vmapped")


def use(layout: str, problem=None):
    """Make the event fit and posterior lay the slips of ``problem`` out as ``layout``
    (LAYOUTS; "by recording" takes the problem's runs)."""

    def fn(*args, **kwargs):
        if layout == "by recording":
            kwargs.update(groups=problem._groups, vmap_events=True)
        else:  # one run of every slip at full width
            kwargs.update(groups=None, vmap_events=layout == "vmapped")
        return ORIGINAL(*args, **kwargs)

    _event_fit._evaluate = fn
    _event_posterior._evaluate = fn


def dense_or_saved(recs, evs, pad_to=None):
    """Item 0: (ms per call saved at each time, ms dense, largest difference, K)."""
    import jax.numpy as jnp

    from granfric import _random_threshold

    problem = fitting.EventProblem(recs, evs, random_F0=True, pad_to=pad_to)
    data = problem._data()

    def blocks(theta):
        return ORIGINAL(
            theta, jnp.inf, *data, _event_posterior.SAMPLER_RTOL, _event_posterior.SAMPLER_ATOL,
            free=problem.free, slide_on=True, random_F0=True,
        )[:4]  # fmt: skip

    theta = jnp.stack([jnp.asarray(problem.theta0), jnp.asarray(problem.theta0) + 1e-3])
    got, compiled = [], []
    default = _random_threshold.DENSE_FROM
    for dense_from in (10**9, 0):  # never dense, always dense
        _random_threshold.DENSE_FROM = dense_from
        jax.clear_caches()  # the event model traced anew with the setting
        # Compiled ahead of time: the executable outlives the next clear_caches.
        f = jax.jit(jax.vmap(blocks)).lower(theta).compile()
        got.append([np.asarray(x, float) for x in f(theta)])
        compiled.append(f)
    _random_threshold.DENSE_FROM = default
    # The two programs' calls alternate, so a change of the machine's speed during the
    # measurement moves both medians alike.
    runs = ([], [])
    for i in range(9):
        for f, calls in zip(compiled, runs, strict=True):
            t = time.perf_counter()
            jax.block_until_ready(f(theta + 1e-4 * (i + 1)))
            calls.append(time.perf_counter() - t)
    times = [1e3 * float(np.median(r)) for r in runs]
    diff = max(
        float(np.nanmax(np.abs(x - y)) / max(np.nanmax(np.abs(y)), 1e-300))
        for x, y in zip(*got, strict=True)
    )
    return times[0], times[1], diff, problem.K


def evaluation(problem, theta):
    t = time.perf_counter()
    first = problem.evaluate(theta)
    first_s = time.perf_counter() - t
    times = []
    for i in range(5):
        t = time.perf_counter()
        problem.evaluate(theta + 1e-9 * (i + 1))
        times.append(time.perf_counter() - t)
    return first, first_s, float(np.median(times))


def posterior_both_ways(recs, evs, starts, **settings):
    """The event posterior by recording and one by one (seed 0); ``starts``: layout ->
    (fit, problem) the chains start from."""
    posts = {}
    for layout in LAYOUTS[:2]:
        fit, problem = starts[layout]
        use(layout, problem)
        jax.clear_caches()
        t = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", fitting.PosteriorWarning)
            post = fitting.sample_event_posterior(
                recs, evs, problem=problem, fit_result=fit, chains=2, seed=0, progress=False,
                **settings,
            )  # fmt: skip
        wall = time.perf_counter() - t
        tm = post.summary["timings"]
        posts[layout] = (wall, tm["leapfrog_step_s"])
        print(
            f"   {layout:12s} {wall:6.1f} s (sampler)   "
            f"{1e3 * tm['leapfrog_step_s']:.2f} ms per leapfrog step   "
            f"compiling the sampler {tm['compile_s']:.1f} s"
        )
    a, b = posts["one by one"], posts["by recording"]
    print(
        f"   one by one / by recording: {a[1] / b[1]:.2f}x per leapfrog step, "
        f"{a[0] / b[0]:.2f}x wall"
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="skip the posteriors (items 3, 4)")
    args = parser.parse_args(argv)
    print(f"backend {jax.default_backend()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}")

    ds = fitting.load_dataset(ROOT / "data" / "colas2019")
    recs, evs, _ = fitting.dataset_recordings(ds, max_events=4)

    recs4, evs4, _ = fitting.dataset_recordings(ds, curves=["k168_V1100.csv.gz"], max_events=4)
    print("\n0. slip force saved at each time vs read from the dense output: the posterior's")
    print("   likelihood, 2 chains (ms per call)")
    long_recs, long_evs, _ = fitting.dataset_recordings(
        ds, curves=["k2254_V42.csv.gz"], max_events=4
    )
    for title, r, e, pad in [
        *((f"k168_V1100, 4 slips padded to K = {k}", recs4, evs4, k) for k in (256, 512, 768)),
        ("k168_V1100, 4 slips padded to K = 1024", recs4, evs4, 1024),
        ("k2254_V42, 4 slips", long_recs, long_evs, None),
    ]:
        saved, dense, diff, K = dense_or_saved(r, e, pad)
        print(f"   {title:38s} K {K:5d}: saved {saved:6.1f}  dense {dense:6.1f}  "
              f"(saved / dense {saved / dense:.2f}x; largest difference {diff:.1e})")  # fmt: skip

    print("\n1. one evaluation of the event model, 16 slips of 4 recordings (r, J blocks)")
    out = {}
    for layout in LAYOUTS:
        problem = fitting.EventProblem(recs, evs)
        use(layout, problem)
        jax.clear_caches()
        res, first_s, per_call = evaluation(problem, problem.theta0)
        out[layout] = (res, per_call)
        diff = max(
            float(np.nanmax(np.abs(a - b)) / max(np.nanmax(np.abs(b)), 1e-300))
            for a, b in zip(res[:3], out["by recording"][0][:3], strict=True)
        )
        ratio = per_call / out["by recording"][1]
        print(f"   {layout:12s} first call {first_s:6.1f} s   per call {1e3 * per_call:7.1f} ms"
              f"   ({ratio:.2f}x; difference {diff:.1e} relative)")  # fmt: skip

    syn = synthetic_recording(
        k=168.0, M=0.0307, V=1e-4, alpha=98.0, b=0.73, F0=0.30, F1=0.12, F1_sd=0.02,
        n_events=40, noise=1e-3, spike_rate=0.002, spike_size=0.02, creep=0.05, seed=7,
    )  # fmt: skip
    syn_dir = Path(tempfile.mkdtemp())  # a dataset on disk, catalogued as the command line does
    np.savetxt(syn_dir / "rec.csv", np.column_stack([syn["t"], syn["F"]]), delimiter=",",
               header="t_s,F_over_Mg", comments="")  # fmt: skip
    (syn_dir / "dataset.toml").write_text(
        'title = "synthetic"\nreference = "tests/recordings.py"\n\n[[curves]]\n'
        'file = "rec.csv"\nkind = "force_series"\nx_unit = "s"\ny_unit = "1"\n'
        "k = 168.0\nM = 0.0307\nV = 1e-4\n"
    )
    syn_recs, syn_evs, _ = fitting.dataset_recordings(fitting.load_dataset(syn_dir))
    starts_of = {}  # case -> {layout: (fit, problem)}: the posteriors start from them
    for case, title, r, e, random_F0, layouts in (
        ("16", "the same 16 slips", recs, evs, False, LAYOUTS),
        ("4", "the 4 slips of k168_V1100 (one recording, random F0)", recs4, evs4, True,
         LAYOUTS[:2]),
        ("40", "40 catalogued slips of one synthetic recording (creep)", syn_recs, syn_evs, False,
         LAYOUTS[:2]),
    ):  # fmt: skip
        print(f"\n2. fitting.fit_events on {title}, compiled anew each way")
        fits = {}
        for layout in layouts:
            t = time.perf_counter()
            problem = fitting.EventProblem(r, e, random_F0=random_F0)
            use(layout, problem)
            jax.clear_caches()
            fit = fitting.fit_events(r, e, problem=problem, progress=False)
            wall = time.perf_counter() - t
            fits[layout] = (fit, wall, problem)
            b = fits["by recording"]
            rel = {k: abs(fit.params[k] - b[0].params[k]) / abs(b[0].params[k]) for k in fit.params}
            print(
                f"   {layout:12s} {wall:6.1f} s ({wall / b[1]:.2f}x)   {fit.iterations} "
                f"iterations   {fit.converged=}   parameters apart (relative) "
                + ", ".join(f"{k} {v:.1e}" for k, v in rel.items())
            )
        print("   (where the slips bound α and b from one side only, they move with rounding)")
        starts_of[case] = {v: (f[0], f[2]) for v, f in fits.items()}

    if not args.quick:
        print("\n3. event posterior, 4 slips of k168_V1100 (random F0), 2 chains x (40 + 40)")
        posterior_both_ways(recs4, evs4, starts_of["4"], warmup=40, samples=40)
        print("\n4. event posterior, the 16 slips of 4 recordings (random F0), 2 chains x (5 + 5),")
        print("   trees of depth 4 at most (one recording's slips: 0.4-0.9 s, 1000-2240 samples)")
        problem = fitting.EventProblem(recs, evs, random_F0=True)
        _event_fit._evaluate = _event_posterior._evaluate = ORIGINAL  # the fit's own layout
        fit = fitting.fit_events(recs, evs, problem=problem, progress=False)
        posterior_both_ways(recs, evs, dict.fromkeys(LAYOUTS, (fit, problem)), warmup=5,
                            samples=5, max_doublings=4)  # fmt: skip
    _event_fit._evaluate = _event_posterior._evaluate = ORIGINAL
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

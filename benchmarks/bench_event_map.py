"""Events one after another against vmapped events in the event model (run: python
benchmarks/bench_event_map.py [--quick]).

The event model (``fitting._event_fit._evaluate``: residuals and Jacobian blocks of every
catalogued slip, the event fit's and the event posterior's likelihood) solves the events
one after another on CPU (``jax.lax.map``), vmapped elsewhere. This script measures both on
CPU, side by side in one process, on the bundled recordings:

1. One evaluation of the event model (r and its Jacobian blocks, forward mode) on the 16
   slips of data/colas2019 (4 recordings, 4 slips each, as ``--max-events 4`` draws them), at
   the fit's start: first call (trace, compile, run) and the median of later calls, and the
   largest difference between the two results relative to the largest value.
2. The whole ``fitting.fit_events`` on the same 16 slips, on the 4 slips of one
   recording (k168_V1100, ``random_F0``, as notebooks/05_posterior.ipynb) and on 40
   catalogued slips of one synthetic recording (tests/recordings.py, with creep, as
   tests/test_event_fit.py's command-line test), both ways (the program compiled anew for
   each), with the iterations and the parameter differences. Several recordings' slips
   are fitted one after another by default, one recording's vmapped.
3. (not with ``--quick``) The event posterior of the 4 slips of k168_V1100 (2 chains, 40
   warmup + 40 draws, seed 0), both ways, each from its own fit of item 2: wall time (mode
   search, compilation, sampling) and the sampler's own ``leapfrog_step_s``. The
   sampler's chains are vmapped as well; for one recording's slips one batch of every
   chain's events is the faster.
4. (not with ``--quick``) The event posterior of the 16 slips of 4 recordings (random F0,
   2 chains, 5 warmup + 5 draws, trees of depth 4 at most), both ways from one fit. The
   posterior follows the fit's rule: one recording's slips vmapped, several recordings'
   one after another.

Timings move with the machine's load; compare the two columns of one run, not runs.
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


def use(vmapped: bool):
    """Make the event fit and posterior evaluate the events vmapped or one by one."""

    def fn(*args, **kwargs):
        kwargs["vmap_events"] = vmapped  # the callers pass their default, None
        return ORIGINAL(*args, **kwargs)

    _event_fit._evaluate = fn
    _event_posterior._evaluate = fn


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
    """The event posterior one by one and vmapped (seed 0); ``starts``: vmapped -> (fit,
    problem) the chains start from."""
    posts = {}
    for vmapped in (False, True):
        use(vmapped)
        jax.clear_caches()
        t = time.perf_counter()
        fit, problem = starts[vmapped]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", fitting.PosteriorWarning)
            post = fitting.sample_event_posterior(
                recs, evs, problem=problem, fit_result=fit, chains=2, seed=0, progress=False,
                **settings,
            )  # fmt: skip
        wall = time.perf_counter() - t
        tm = post.summary["timings"]
        posts[vmapped] = (wall, tm["leapfrog_step_s"])
        name = "vmapped" if vmapped else "one by one"
        print(
            f"   {name:11s} {wall:6.1f} s (sampler)   "
            f"{1e3 * tm['leapfrog_step_s']:.2f} ms per leapfrog step   "
            f"compiling the sampler {tm['compile_s']:.1f} s"
        )
    print(
        f"   vmapped / one by one: {posts[True][1] / posts[False][1]:.2f}x per leapfrog "
        f"step, {posts[True][0] / posts[False][0]:.2f}x wall"
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="skip the posteriors (items 3, 4)")
    args = parser.parse_args(argv)
    print(f"backend {jax.default_backend()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}")

    ds = fitting.load_dataset(ROOT / "data" / "colas2019")
    recs, evs, _ = fitting.dataset_recordings(ds, max_events=4)

    print("\n1. one evaluation of the event model, 16 slips of 4 recordings (r, J blocks)")
    out = {}
    for vmapped in (False, True):
        use(vmapped)
        problem = fitting.EventProblem(recs, evs)
        res, first_s, per_call = evaluation(problem, problem.theta0)
        out[vmapped] = res
        name = "vmapped" if vmapped else "one by one"
        print(f"   {name:11s} first call {first_s:6.1f} s   per call {1e3 * per_call:7.1f} ms")
        out[(vmapped, "t")] = per_call
    diff = max(
        float(np.nanmax(np.abs(a - b)) / max(np.nanmax(np.abs(a)), 1e-300))
        for a, b in zip(out[False][:3], out[True][:3], strict=True)
    )
    ratio = out[(True, "t")] / out[(False, "t")]
    print(f"   vmapped / one by one: {ratio:.2f}x per call; largest difference {diff:.1e} relative")

    recs4, evs4, _ = fitting.dataset_recordings(ds, curves=["k168_V1100.csv.gz"], max_events=4)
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
    starts_of = {}  # case -> {vmapped: (fit, problem)}: the posteriors start from them
    for case, title, r, e, random_F0 in (
        ("16", "the same 16 slips", recs, evs, False),
        ("4", "the 4 slips of k168_V1100 (one recording, random F0)", recs4, evs4, True),
        ("40", "40 catalogued slips of one synthetic recording (creep)", syn_recs, syn_evs, False),
    ):
        print(f"\n2. fitting.fit_events on {title}, compiled anew each way")
        fits = {}
        for vmapped in (False, True):
            use(vmapped)
            jax.clear_caches()
            t = time.perf_counter()
            problem = fitting.EventProblem(r, e, random_F0=random_F0)
            fit = fitting.fit_events(r, e, problem=problem, progress=False)
            wall = time.perf_counter() - t
            fits[vmapped] = (fit, wall, problem)
            name = "vmapped" if vmapped else "one by one"
            print(f"   {name:11s} {wall:6.1f} s   {fit.iterations} iterations   {fit.converged=}")
        a, b = fits[False][0], fits[True][0]
        rel = {k: abs(a.params[k] - b.params[k]) / abs(b.params[k]) for k in a.params}
        print(
            f"   vmapped / one by one: {fits[True][1] / fits[False][1]:.2f}x; loss "
            f"{abs(a.loss - b.loss) / b.loss:.1e} apart relative; parameters (relative) "
            + ", ".join(f"{k} {v:.1e}" for k, v in rel.items())
        )
        print("   (where the slips bound α and b from one side only, they move with rounding)")
        starts_of[case] = {v: (f[0], f[2]) for v, f in fits.items()}

    if not args.quick:
        print("\n3. event posterior, 4 slips of k168_V1100 (random F0), 2 chains x (40 + 40)")
        posterior_both_ways(recs4, evs4, starts_of["4"], warmup=40, samples=40)
        print("\n4. event posterior, the 16 slips of 4 recordings (random F0), 2 chains x (5 + 5),")
        print("   trees of depth 4 at most (one recording's slips: 0.4-0.9 s, 1000-2240 samples)")
        use(False)  # one fit (one by one, the default here) for both posteriors
        problem = fitting.EventProblem(recs, evs, random_F0=True)
        fit = fitting.fit_events(recs, evs, problem=problem, progress=False)
        posterior_both_ways(recs, evs, dict.fromkeys((False, True), (fit, problem)), warmup=5,
                            samples=5, max_doublings=4)  # fmt: skip
    _event_fit._evaluate = _event_posterior._evaluate = ORIGINAL
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

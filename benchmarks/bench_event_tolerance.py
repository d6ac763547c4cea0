"""The event posterior's solver tolerance (run: python benchmarks/bench_event_tolerance.py
[--seeds N]).

On the 4 catalogued slips of k168_V1100 that notebooks/05_posterior.ipynb samples (a level
per slip, Huber likelihood), side by side in one process, the likelihood's slip solves at
the sampler's tolerances (``SAMPLER_RTOL``, ``SAMPLER_ATOL``: 1e-8, 1e-10) and at the
least-squares fit's (1e-10, 1e-12):

- one gradient of the log posterior (compiled, forward mode, one point a call): median
  over 30 of the draws below;
- how far the log density and its gradient move between the two, at the draws of a short
  chain run (2 chains x 150 draws after 150 warmup, at 1e-10) and at points 0.3 and 1
  whitened sd from them; and whether any value is non-finite;
- with ``--seeds N``: divergent draws of that short run for seeds 1..N at each tolerance
  (about 1.5 and 2.5 minutes per seed on 2 cores).

About 4 minutes on 2 cores without ``--seeds``. docs/event-fit.md, "Solver tolerance in the
likelihood", quotes its output.
"""

from __future__ import annotations

import argparse
import os
import time
import warnings

import numpy as np

FIT = (1e-10, 1e-12)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=0, help="divergence study over seeds 1..N")
    args = ap.parse_args()

    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    import fitting
    from fitting import _event_posterior as ep

    print(f"load average at start: {os.getloadavg()[0]:.1f} ({os.cpu_count()} cores)")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    ds = fitting.load_dataset(os.path.join(root, "data", "colas2019"))
    recs, evs, _ = fitting.dataset_recordings(ds, curves=["k168_V1100.csv.gz"], max_events=4)
    problem = fitting.EventProblem(recs, evs, random_F0=True)
    fit = fitting.fit_events(recs, evs, problem=problem)
    prior = ep.default_event_priors(problem)
    sampler = (ep.SAMPLER_RTOL, ep.SAMPLER_ATOL)

    def short_run(seed, tol):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", fitting.PosteriorWarning)
            return fitting.sample_event_posterior(
                recs, evs, problem=problem, fit_result=fit, chains=2, warmup=150,
                samples=150, seed=seed, rtol=tol[0], atol=tol[1],
            )  # fmt: skip

    targets, grads = {}, {}
    for tol in (sampler, FIT):
        targets[tol] = ep._EventTarget(problem, fit.theta, "huber", prior, *tol)
        grads[tol] = jax.jit(jax.vmap(jax.value_and_grad(targets[tol].logdensity)))
    target = targets[FIT]

    # The draws of one short run, in the whitened coordinates both targets share.
    post = short_run(0, FIT)
    po = post.idata.posterior
    nf, P = problem.n_free, problem.n_per_event
    shared = np.log(np.stack([po[n].values for n in problem.free], -1))
    u = np.arctanh((po["t_onset"].values - problem.t_onset0) / problem.shift_max)
    per_event = np.stack([np.log(po["F1_i"].values), u, np.log(po["F0_i"].values)], -1)
    hyper = np.log(np.stack([po[n].values for n in ep.hyper_names(True)], -1))
    noise = np.log(po["noise_scale"].values)[..., None]
    x = np.concatenate([shared, per_event.reshape(*u.shape[:2], -1), hyper, noise], -1)
    z = np.linalg.solve(target.L, (x.reshape(-1, target.D) - target.center).T).T
    assert nf + P * problem.n_events + 5 == target.D

    print("\nlog density at the sampler's tolerances against the fit's, 4 real slips:")
    rng = np.random.default_rng(0)
    for scale in (0.0, 0.3, 1.0):
        pts = jnp.asarray(z + scale * rng.standard_normal(z.shape))
        (v0, g0), (v1, g1) = ([np.asarray(a) for a in grads[tol](pts)] for tol in (sampler, FIT))
        bad = int(np.sum(~np.isfinite(v0)) + np.sum(~np.isfinite(v1)))
        dv = np.abs(v0 - v1)
        dg = np.max(np.abs(g0 - g1), axis=1) / np.max(np.abs(g1), axis=1)
        print(
            f"  {len(pts)} draws + {scale} sd: |d log p| max {dv.max():.2g}, median "
            f"{np.median(dv):.2g}; |d grad| / |grad| max {dg.max():.2g}; non-finite: {bad}"
        )

    print("\none gradient of the log posterior (compiled, forward mode, one point a call):")
    per_point = {}
    for tol in (sampler, FIT):
        one = jax.jit(jax.value_and_grad(targets[tol].logdensity))
        jax.block_until_ready(one(jnp.asarray(z[0])))
        times = []
        for zi in z[:: max(1, len(z) // 30)]:
            zi = jnp.asarray(zi)
            t = time.perf_counter()
            jax.block_until_ready(one(zi))
            times.append(time.perf_counter() - t)
        per_point[tol] = float(np.median(times))
        print(
            f"  rtol {tol[0]:.0e}, atol {tol[1]:.0e}: median {1e3 * per_point[tol]:.2f} ms "
            f"over {len(times)} draws"
        )
    print(f"  ratio: {per_point[sampler] / per_point[FIT]:.2f}")

    if args.seeds:
        print("\ndivergent draws, 2 chains x 150 draws after 150 warmup:")
        for tol in (sampler, FIT):
            counts = [short_run(seed, tol).summary["divergences"] for seed in
                      range(1, args.seeds + 1)]  # fmt: skip
            print(f"  rtol {tol[0]:.0e}: seeds 1-{args.seeds}: {counts}, {sum(counts)} in all")
    print(f"\nload average at end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()

"""Event fit of the bundled Colas recordings and its leave-one-recording-out check.

What it does (docs/event-fit.md, data/colas2019/README.md hold the tables it printed):

1. Catalogues the six recordings of data/colas2019 (``fitting.catalogue_events``) and
   keeps the events of quality "ok" (onset and re-stick on real stick ramps). A recording
   with fewer than ``--min-events`` of them is not usable for an event fit.
2. Caps the events per recording at ``--max-events``: a seeded selection
   (``numpy.random.default_rng(seed + recording index)``, without replacement, kept in
   time order), so a fit costs minutes, not tens of minutes, on a 2-core machine. Every
   window is padded to the longest window of the selection, so all fits of one event
   count share one compilation.
3. Fits (``fitting.fit_events``; α, b, F0 shared, per-event thresholds and onset shifts):
   per stiffness, jointly over every usable recording, and leave-one-recording-out (each
   usable recording left out in turn, the others fitted).
4. Predicts each left-out recording's mean drop and mean recurrence with
   ``granfric.random_threshold_slips`` at its rig (k, M, V), the fitted law and the fitted
   threshold mean and spread (F1 = F1_mean, F1_sd), against the catalogue's values.

Run (about 10-15 minutes on a loaded 2-core machine)::

    python benchmarks/colas_event_fit.py --out colas_event_fit

It prints Markdown tables and writes ``results.json``, ``loo.png`` (predicted against
measured) and ``event_fit_<name>.png`` (recorded against model slips) into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import jax
import numpy as np

import fitting
import granfric as gf
from fitting._event_fit import (
    WINDOW_MARGIN,
    EventProblem,
    Recording,
    fit_events,
    plot_event_fit,
    select_events,
)

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "data" / "colas2019"


def log(text):
    sys.stderr.write(f"[colas_event_fit {time.strftime('%H:%M:%S')}] {text}\n")
    sys.stderr.flush()


def short(file):
    return file.replace(".csv.gz", "")


def window_samples(rec, ev):
    """Samples in each event's fit window (as EventProblem cuts them)."""
    t_on, t_rs = np.asarray(ev["t_onset"]), np.asarray(ev["t_restick"])
    margin = WINDOW_MARGIN * (t_rs - t_on)
    lo = np.searchsorted(rec.t, t_on - margin)
    hi = np.searchsorted(rec.t, t_rs + margin)
    return hi - lo


def catalogue(ds):
    """Per recording: the Recording, its catalogue and its ok events (dict of arrays)."""
    out = []
    for curve in ds.curves:
        t0 = time.monotonic()
        cat = fitting.catalogue_events(curve, g=ds.g)
        ev = cat.events
        ok = np.asarray(ev["quality"]) == "ok"
        rec = Recording(
            t=curve.x, F=curve.y, k=curve.k, M=curve.M, V=curve.V, g=ds.g, name=curve.file
        )
        sel = {key: np.asarray(ev[key])[ok] for key in ev if key != "quality"}
        out.append(dict(name=short(curve.file), rec=rec, cat=cat, ok=sel, n_all=len(cat)))
        log(f"{curve.file}: {len(cat)} events, {int(ok.sum())} ok ({time.monotonic() - t0:.1f} s)")
    return out


def select(entry, index, cap, seed):
    """At most ``cap`` of the recording's ok events, as ``granfric fit --events
    --max-events cap --seed seed`` chooses them (``fitting._event_fit.select_events``)."""
    keep = select_events(entry["ok"]["t_onset"].size, cap, seed, index)
    return {key: v[keep] for key, v in entry["ok"].items()}


def run_fit(label, entries, chosen, pad_to, max_steps):
    """Event fit of the chosen events of ``entries``; a plain summary."""
    t_begin = time.monotonic()
    recs = [e["rec"] for e in entries]
    evs = [chosen[e["name"]] for e in entries]
    problem = EventProblem(recs, evs, pad_to=pad_to)
    res = fit_events(recs, evs, problem=problem, max_steps=max_steps)
    # Onset shifts near their bound (|δt| > 90 % of the window margin): the model's onset
    # could not be placed where the data's is.
    u = np.asarray(res.theta[problem.n_free :]).reshape(-1, 2)[:, 1]
    at_bound = int(np.sum(np.abs(np.tanh(u)) > 0.9))
    per_event = np.array([e["rms"] if e["rms"] is not None else np.inf for e in res.events])
    sigma = problem.sigma[problem.event_recording]
    out = dict(
        label=label,
        recordings=[e["name"] for e in entries],
        n_events=res.n_events,
        K=problem.K,
        params=res.params,
        stderr=res.stderr,
        threshold=res.threshold,
        converged=res.converged,
        message=res.message,
        iterations=res.iterations,
        curves=[
            dict(
                file=short(c["file"]),
                n_events=c["n_events"],
                rms=c["rms"],
                noise=c["noise_sigma"],
                rms_over_noise=(c["rms"] or math.inf) / c["noise_sigma"],
            )
            for c in res.curves
        ],
        shifts_at_bound=at_bound,
        events_rms_over_noise_median=float(np.median(per_event / sigma)),
        events_rms_over_noise_max=float(np.max(per_event / sigma)),
        elapsed_s=time.monotonic() - t_begin,
    )
    log(
        f"{label}: {res.n_events} events, α = {res.params['alpha']:.4g}, "
        f"b = {res.params['b']:.4g}, "
        f"F0 = {res.params['F0']:.4g}, F1 {res.threshold['F1_mean']}, sd {res.threshold['F1_sd']}; "
        f"converged {res.converged} ({res.message}), {res.iterations} it, "
        f"{out['elapsed_s']:.0f} s"
    )
    return out, problem, res


def predict(fit, entry, n_sim, seed):
    """Random-threshold simulation at the fitted law and threshold spread, on the rig of
    ``entry``: mean drop and recurrence (with the sd of the measured mean)."""
    p = fit["params"]
    th = fit["threshold"]
    params = gf.FrictionParams(alpha=p["alpha"], b=p["b"], F0=p["F0"], F1=th["F1_mean"], n=p["n"])
    rec = entry["rec"]
    app = gf.Apparatus(k=rec.k, M=rec.M, V=rec.V, g=rec.g)
    ev = gf.random_threshold_slips(
        params, app, jax.random.key(seed), F1_sd=th["F1_sd"] or 0.0, n_events=n_sim
    )
    s = ev.summary()
    # A threshold drawn above the steady-sliding bound gives a slip that never re-sticks;
    # every later onset is then undefined, so ev.recurrence stops there. The recurrence
    # after each slip that re-sticks is its slip plus the next stick (from its re-stick
    # force up to the next threshold): averaged over those slips.
    slip, stick = np.asarray(ev.slip_duration), np.asarray(ev.stick_duration)
    rec_after = slip[:-1] + stick[1:]
    rec_after = rec_after[np.isfinite(rec_after)]
    meas = entry["ok"]
    drop, rec_t = meas["drop"], meas["recurrence"]
    rec_t = rec_t[np.isfinite(rec_t)]
    return dict(
        recording=entry["name"],
        fit=fit["label"],
        n_sim=s["n"],
        steady_sliding=int(n_sim - s["n"]),
        drop_pred=s["drop_mean"],
        drop_meas=float(np.mean(drop)),
        drop_meas_se=float(np.std(drop, ddof=1) / math.sqrt(drop.size)),
        drop_sd_pred=s["drop_sd"],
        drop_sd_meas=float(np.std(drop, ddof=1)),
        rec_pred=float(np.mean(rec_after)) if rec_after.size else None,
        rec_meas=float(np.mean(rec_t)),
        rec_meas_se=float(np.std(rec_t, ddof=1) / math.sqrt(rec_t.size)),
        n_meas=int(drop.size),
        drops_pred=np.asarray(ev.drop)[np.asarray(ev.status) == 0].tolist(),
    )


def fmt(x, digits=3):
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.{digits}g}"


def fit_table(fits):
    lines = [
        "| fit | recordings | events | α (1/s) | b (kg/s) | F0 (M g) | F1_i mean / sd (M g) "
        "| converged | rms / noise per recording | onset shifts at bound |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for f in fits:
        p, e, th = f["params"], f["stderr"], f["threshold"]
        rms = ", ".join(f"{c['file']} {c['rms_over_noise']:.0f}" for c in f["curves"])
        lines.append(
            f"| {f['label']} | {len(f['recordings'])} | {f['n_events']} | "
            f"{fmt(p['alpha'])} ± {fmt(e['alpha'], 2)} | {fmt(p['b'])} ± {fmt(e['b'], 2)} | "
            f"{fmt(p['F0'], 4)} ± {fmt(e['F0'], 2)} | {fmt(th['F1_mean'])} / {fmt(th['F1_sd'])} | "
            f"{'yes' if f['converged'] else 'no'} ({f['iterations']} it) | {rms} | "
            f"{f['shifts_at_bound']} |"
        )
    return "\n".join(lines)


def loo_table(preds, first="left out"):
    lines = [
        f"| {first} | fitted on | mean drop predicted (M g) | measured ± se | ratio "
        "| mean recurrence predicted (s) | measured ± se | ratio |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for q in preds:
        rd = (q["drop_pred"] or math.nan) / q["drop_meas"]
        rr = (q["rec_pred"] or math.nan) / q["rec_meas"]
        lines.append(
            f"| {q['recording']} | {q['fit']} | {fmt(q['drop_pred'])} | "
            f"{fmt(q['drop_meas'])} ± {fmt(q['drop_meas_se'], 2)} | {fmt(rd, 2)} | "
            f"{fmt(q['rec_pred'])} | {fmt(q['rec_meas'])} ± {fmt(q['rec_meas_se'], 2)} | "
            f"{fmt(rr, 2)} |"
        )
    return "\n".join(lines)


def plot_loo(preds, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    for ax, key, unit in ((axes[0], "drop", "M g"), (axes[1], "rec", "s")):
        meas = np.array([q[f"{key}_meas"] for q in preds])
        se = np.array([q[f"{key}_meas_se"] for q in preds])
        pred = np.array(
            [q[f"{key}_pred"] if q[f"{key}_pred"] is not None else np.nan for q in preds]
        )
        for i, q in enumerate(preds):
            ax.errorbar(meas[i], pred[i], xerr=se[i], fmt="o", ms=6, label=q["recording"])
        lo = np.nanmin(np.concatenate([meas, pred])) / 2
        hi = np.nanmax(np.concatenate([meas, pred])) * 2
        ax.plot([lo, hi], [lo, hi], "k--", lw=0.8, label="predicted = measured")
        ax.set_xscale("log")
        ax.set_yscale("log")
        for axis in (ax.xaxis, ax.yaxis):
            axis.set_major_locator(matplotlib.ticker.LogLocator(subs=(1.0, 2.0, 5.0)))
            axis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
            axis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlabel(f"measured mean {'drop' if key == 'drop' else 'recurrence'} ({unit})")
        ax.set_ylabel(f"predicted mean {'drop' if key == 'drop' else 'recurrence'} ({unit})")
        ax.legend(fontsize=7)
    fig.suptitle(
        "leave-one-recording-out: random-threshold simulation at the law fitted "
        "to the other recordings",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-events", type=int, default=30, help="events per recording (cap)")
    ap.add_argument("--min-events", type=int, default=10, help="ok events to be usable")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--n-sim", type=int, default=400, help="simulated events per prediction")
    ap.add_argument("--max-steps", type=int, default=60, help="LM iterations per pass")
    ap.add_argument(
        "--only-joint",
        action="store_true",
        help="only the joint k168 fit (with --max-events 1000: every ok event)",
    )
    ap.add_argument(
        "--skip-k2254",
        action="store_true",
        help="leave out the (slow) fit of the k2254 recordings alone",
    )
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)

    ds = fitting.load_dataset(DATA)
    entries = catalogue(ds)
    usable = [e for e in entries if e["ok"]["t_onset"].size >= args.min_events]
    log("usable: " + ", ".join(e["name"] for e in usable))

    # Why the uncapped joint k168 fit was slow: its size.
    diag = []
    for e in entries:
        w = window_samples(e["rec"], e["ok"]) if e["ok"]["t_onset"].size else np.array([0])
        diag.append(
            dict(
                recording=e["name"],
                events=e["n_all"],
                ok=int(e["ok"]["t_onset"].size),
                window_median=int(np.median(w)),
                window_max=int(np.max(w)),
            )
        )
    k168 = [e for e in usable if e["rec"].k == 168]
    E_all = sum(e["ok"]["t_onset"].size for e in k168)
    K_all = max(d["window_max"] for d in diag if d["recording"].startswith("k168"))

    chosen = {e["name"]: select(e, i, args.max_events, args.seed) for i, e in enumerate(entries)}
    pad_to = max(int(np.max(window_samples(e["rec"], chosen[e["name"]]))) for e in k168)
    log(
        f"uncapped joint k168: {E_all} events x {K_all} samples padded; capped: "
        f"{sum(chosen[e['name']]['t_onset'].size for e in k168)} events x {pad_to}"
    )

    # Cost of one residual + Jacobian evaluation at the start, compiled (capped k168).
    prob = EventProblem([e["rec"] for e in k168], [chosen[e["name"]] for e in k168], pad_to=pad_to)
    t0 = time.monotonic()
    prob.evaluate(prob.theta0)
    t_compile = time.monotonic() - t0
    t0 = time.monotonic()
    prob.evaluate(prob.theta0)
    t_eval = time.monotonic() - t0
    log(
        f"compile + first evaluation {t_compile:.1f} s, one evaluation {t_eval:.2f} s "
        f"({prob.n_events} events x {prob.K})"
    )

    # The k2254 "slips" last 0.4-2 s (windows of up to thousands of samples) against
    # 40-120 ms at k168: they are fitted alone (their own padding), not jointly with k168,
    # whose every window would otherwise be padded to theirs.
    fits, problems = [], {}
    groups = [("k168 joint", k168, pad_to)]
    groups += [(f"{e['name']} alone", [e], pad_to) for e in k168]
    for label, group, pad in groups:
        f, problem, res = run_fit(label, group, chosen, pad, args.max_steps)
        fits.append(f)
        problems[label] = (problem, res)
    if args.only_joint:
        print(fit_table(fits))
        return 0
    preds, loo_fits = [], []
    for i, e in enumerate(usable):
        if e["rec"].k == 168:
            label = "k168 but " + e["name"]
            f, problem, res = run_fit(
                label, [o for o in k168 if o is not e], chosen, pad_to, args.max_steps
            )
            loo_fits.append(f)
        else:  # the other usable recordings are the k168 ones: their joint fit
            f = fits[0]
        preds.append(predict(f, e, args.n_sim, args.seed + 100 + i))
        log(
            f"  -> {e['name']}: drop {preds[-1]['drop_pred']} vs {preds[-1]['drop_meas']:.4g}, "
            f"recurrence {preds[-1]['rec_pred']} vs {preds[-1]['rec_meas']:.4g}"
        )
    # Last (slowest: windows of thousands of samples): the k2254 recordings alone.
    for e in usable:
        if e["rec"].k != 168 and not args.skip_k2254:
            label = f"{e['name']} alone"
            f, problem, res = run_fit(label, [e], chosen, None, args.max_steps)
            fits.append(f)
            problems[label] = (problem, res)
    # In-sample check: the joint fit's prediction of each recording it was fitted to.
    by_label = {f["label"]: f for f in fits}
    in_sample = [predict(fits[0], e, args.n_sim, args.seed + 200 + i) for i, e in enumerate(k168)]
    in_sample += [
        predict(by_label[f"{e['name']} alone"], e, args.n_sim, args.seed + 300 + i)
        for i, e in enumerate(usable)
        if f"{e['name']} alone" in by_label
    ]

    for label, (problem, res) in problems.items():
        png = plot_event_fit(problem, res)
        (args.out / f"event_fit_{label.replace(' ', '_')}.png").write_bytes(png)
    plot_loo(preds, args.out / "loo.png")

    text = [
        "## Size of the event fits (why the uncapped joint k168 fit was slow)",
        "",
        "| recording | complete events | ok | window samples median / max |",
        "| --- | --- | --- | --- |",
        *[
            f"| {d['recording']} | {d['events']} | {d['ok']} | {d['window_median']} / "
            f"{d['window_max']} |"
            for d in diag
        ],
        "",
        f"Uncapped joint k168: {E_all} events, every window padded to {K_all} samples. Capped "
        f"at {args.max_events} per recording (seed {args.seed}): windows padded to {pad_to}; "
        f"one residual + Jacobian evaluation of the capped k168 problem ({prob.n_events} "
        f"events) {t_eval:.2f} s, its compilation {t_compile:.0f} s.",
        "",
        "## Fits",
        "",
        fit_table(fits + loo_fits),
        "",
        "## Leave-one-recording-out predictions",
        "",
        loo_table(preds),
        "",
        "## In-sample (each recording predicted from the fit it was part of)",
        "",
        loo_table(in_sample, first="recording"),
    ]
    print("\n".join(text))
    results = dict(
        settings=vars(args) | {"out": str(args.out)},
        diagnosis=dict(
            recordings=diag,
            uncapped_k168_events=E_all,
            uncapped_K=K_all,
            pad_to=pad_to,
            compile_s=t_compile,
            evaluation_s=t_eval,
            evaluation_events=prob.n_events,
        ),
        fits=fits,
        loo_fits=loo_fits,
        loo=[{k: v for k, v in q.items() if k != "drops_pred"} for q in preds],
        in_sample=[{k: v for k, v in q.items() if k != "drops_pred"} for q in in_sample],
    )
    (args.out / "results.json").write_text(json.dumps(results, indent=2, default=float) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

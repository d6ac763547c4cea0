"""Convergence of the smoothed model to the exact stick-slip dynamics as the smoothing scale
ε → 0, for the paper's cases; writes docs/smoothing.md (tables between markers),
docs/smoothing_convergence.png and benchmarks/smoothing_convergence.json.

Run from the repository root:

    python benchmarks/smoothing_convergence.py            # full (about 10 minutes on 2 cores)
    python benchmarks/smoothing_convergence.py --quick    # 3 ε values, no gradients
    python benchmarks/smoothing_convergence.py --plot-only  # redraw from the JSON

Measured, each against the exact event-driven solver at rtol 1e-12, atol 1e-14:

- relative error of period, amplitude, v_max and slip duration of ``smooth_cycle``
  (n_cycles=5, rtol 1e-10, atol 1e-12, so solver error does not mask smoothing error);
- spurious creep: plate displacement during the last full stick of a ``simulate_smooth`` run
  (from the re-stick, v falling through η, to the next onset, v rising through η), as a
  fraction of the plate displacement during the slip before it;
- (Fig 2 only) relative error of d(period)/dθ and d(amplitude)/dθ, θ = α, b, F1, k, M, V,
  ``jax.jacrev`` of ``smooth_cycle`` against ``jax.jacrev`` of ``stick_slip_cycle``.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import granfric as gf

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "smoothing.md"
PNG = ROOT / "docs" / "smoothing_convergence.png"
JSON = ROOT / "benchmarks" / "smoothing_convergence.json"
BEGIN, END = "<!-- BEGIN GENERATED: smoothing_convergence.py -->", "<!-- END GENERATED -->"

M_PLATE = 0.0109
CASES = {
    "fig2": ("Fig 2: k=134.7 N/m, V=113.33 µm/s", 134.7, 113.33e-6),
    "k1077_slow": ("k=1077 N/m, V=5.67 µm/s", 1077.0, 5.67e-6),
    "k1077_fast": ("k=1077 N/m, V=5.67 mm/s", 1077.0, 5.67e-3),
}
EPS_FULL = [1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 3e-5, 1e-5, 3e-6, 1e-6]
EPS_QUICK = [1e-3, 1e-4, 1e-5]
EPS_GRAD = [1e-3, 1e-4, 1e-5]
OBS = ("period", "amplitude", "v_max", "slip_duration")
GRAD_NAMES = ("alpha", "b", "F1", "k", "M", "V")
SMOOTH_RTOL, SMOOTH_ATOL = 1e-10, 1e-12
EXACT_RTOL, EXACT_ATOL = 1e-12, 1e-14
N_CYCLES = 5
MAX_STEPS = 131072
CREEP_SAMPLES = 200_001
REQ_CREEP = 1e-3

PARAMS = gf.FrictionParams.paper()


def log(msg):
    print(msg, flush=True)


def apparatus(k, V):
    return gf.Apparatus(k=k, M=M_PLATE, V=V)


# --- observables -------------------------------------------------------------------------

_smooth = jax.jit(
    lambda k, V, eps: gf.smooth_cycle(
        PARAMS,
        apparatus(k, V),
        n_cycles=N_CYCLES,
        smoothing=eps,
        rtol=SMOOTH_RTOL,
        atol=SMOOTH_ATOL,
        max_steps=MAX_STEPS,
    )
)
_exact = jax.jit(
    lambda k, V: gf.stick_slip_cycle(PARAMS, apparatus(k, V), rtol=EXACT_RTOL, atol=EXACT_ATOL)
)


def observables(eps_list):
    out = {}
    for key, (label, k, V) in CASES.items():
        ex = _exact(k, V)
        exact = {o: float(getattr(ex, o)) for o in OBS}
        exact["regime"] = ex.regime
        rows = []
        for eps in eps_list:
            t0 = time.perf_counter()
            c = jax.block_until_ready(_smooth(k, V, jnp.asarray(eps)))
            dt = time.perf_counter() - t0
            r = {"eps": eps, "status": c.status_name, "seconds": dt}
            for o in OBS:
                r[o] = float(getattr(c, o))
                r["err_" + o] = abs(r[o] / exact[o] - 1.0)
            rows.append(r)
            log(
                f"  {key} eps={eps:.0e} status={r['status']} "
                + " ".join(f"{o}={r['err_' + o]:.2e}" for o in OBS)
                + f" ({dt:.1f} s)"
            )
        out[key] = {"label": label, "k": k, "V": V, "exact": exact, "rows": rows}
    return out


# --- spurious creep -------------------------------------------------------------------------


def _crossing_times(t, v, level, upward):
    a, b = v[:-1] - level, v[1:] - level
    idx = np.flatnonzero((a <= 0) & (b > 0) if upward else (a > 0) & (b <= 0))
    # linear interpolation inside the sample interval
    frac = a[idx] / (a[idx] - b[idx])
    return idx, t[idx] + frac * (t[idx + 1] - t[idx])


def _interp(t, x, tq):
    return np.interp(tq, t, x)


_simulate = jax.jit(
    lambda k, V, eps, ts: gf.simulate_smooth(
        PARAMS,
        apparatus(k, V),
        ts,
        smoothing=eps,
        rtol=SMOOTH_RTOL,
        atol=SMOOTH_ATOL,
        max_steps=MAX_STEPS,
    )
)


def creep(key, eps, period):
    """Plate displacement during the last full stick, and during the slip before it (m)."""
    _, k, V = CASES[key]
    app = apparatus(k, V)
    t_load = float(PARAMS.F_max * app.M * app.g / (k * V))  # first loading, s
    t_end = t_load + (N_CYCLES + 0.5) * period
    ts = np.linspace(0.0, t_end, CREEP_SAMPLES)
    tr = _simulate(k, V, jnp.asarray(eps), jnp.asarray(ts))
    t, x, v = ts, np.asarray(tr.x), np.asarray(tr.v)
    eta = 30.0 * eps * V  # re-stick threshold η = 30 w_v, w_v = ε V (SI)
    _, t_stick = _crossing_times(t, v, eta, upward=False)
    _, t_onset = _crossing_times(t, v, eta, upward=True)
    # last stick that is followed by an onset, and the slip (onset -> that re-stick) before it
    t_rs = t_stick[t_stick < t_onset[-1]][-1]
    t_on_next = t_onset[t_onset > t_rs][0]
    t_on_prev = t_onset[t_onset < t_rs][-1]
    x_rs, x_next, x_prev = _interp(t, x, [t_rs, t_on_next, t_on_prev])
    d_stick = x_next - x_rs
    d_slip = x_rs - x_prev
    # the fine-sampling resolution of the stick, for the record
    in_stick = (t > t_rs) & (t < t_on_next)
    return dict(
        eps=eps,
        stick_creep=float(d_stick),
        slip_distance=float(d_slip),
        fraction=float(d_stick / d_slip),
        stick_time=float(t_on_next - t_rs),
        samples_in_stick=int(np.sum(in_stick)),
        v_min_in_stick=float(np.min(v[in_stick])),
        estimate_eta_tc=float(
            eta * gf.DEFAULT_RELAXATION * PARAMS.F_max * app.M * app.g / (k * V)
        ),  # η t_c, m
    )


def creep_all(obs, eps_list):
    out = {}
    for key in CASES:
        period = obs[key]["exact"]["period"]
        rows = []
        for eps in eps_list:
            r = creep(key, eps, period)
            rows.append(r)
            log(
                f"  creep {key} eps={eps:.0e}: {r['stick_creep']:.3e} m over a stick, slip "
                f"{r['slip_distance']:.3e} m, fraction {r['fraction']:.2e} "
                f"(eta*t_c estimate {r['estimate_eta_tc']:.2e} m)"
            )
        out[key] = rows
    return out


# --- gradients ---------------------------------------------------------------------------


def _theta_fn(cycle_fn):
    def f(theta):
        alpha, b, F1, k, M, V = theta
        p = gf.FrictionParams(alpha=alpha, b=b, F0=PARAMS.F0, F1=F1, n=PARAMS.n)
        c = cycle_fn(p, gf.Apparatus(k=k, M=M, V=V))
        return jnp.stack([c.period, c.amplitude])

    return f


def gradients(eps_list):
    _, k, V = CASES["fig2"]
    theta = jnp.asarray([float(PARAMS.alpha), float(PARAMS.b), float(PARAMS.F1), k, M_PLATE, V])
    t0 = time.perf_counter()
    J_exact = np.asarray(
        jax.jit(
            jax.jacrev(
                _theta_fn(lambda p, a: gf.stick_slip_cycle(p, a, rtol=EXACT_RTOL, atol=EXACT_ATOL))
            )
        )(theta)
    )
    log(f"  exact jacobian ({time.perf_counter() - t0:.1f} s)")

    @jax.jit
    def J_smooth(theta, eps):
        return jax.jacrev(
            _theta_fn(
                lambda p, a: gf.smooth_cycle(
                    p,
                    a,
                    n_cycles=N_CYCLES,
                    smoothing=eps,
                    rtol=SMOOTH_RTOL,
                    atol=SMOOTH_ATOL,
                    max_steps=MAX_STEPS,
                )
            )
        )(theta)

    rows = []
    for eps in eps_list:
        t0 = time.perf_counter()
        J = np.asarray(J_smooth(theta, jnp.asarray(eps)))
        err = np.abs(J / J_exact - 1.0)
        rows.append(
            {
                "eps": eps,
                "seconds": time.perf_counter() - t0,
                "period": dict(zip(GRAD_NAMES, map(float, err[0]), strict=True)),
                "amplitude": dict(zip(GRAD_NAMES, map(float, err[1]), strict=True)),
            }
        )
        log(
            f"  grad eps={eps:.0e}: period {np.array2string(err[0], precision=2)} amplitude "
            f"{np.array2string(err[1], precision=2)} ({rows[-1]['seconds']:.1f} s)"
        )
    exact = {
        "period": dict(zip(GRAD_NAMES, map(float, J_exact[0]), strict=True)),
        "amplitude": dict(zip(GRAD_NAMES, map(float, J_exact[1]), strict=True)),
    }
    return {"exact": exact, "rows": rows}


# --- output ------------------------------------------------------------------------------


def _e(x):
    return "—" if x is None or not np.isfinite(x) else f"{x:.1e}"


def markdown(res):
    lines = [
        BEGIN,
        "",
        "_Generated by `python benchmarks/smoothing_convergence.py` "
        f"({res['meta']['date']}, jax {res['meta']['jax']}); do not edit by hand._",
        "",
    ]
    lines += [
        "Smoothed: `smooth_cycle(n_cycles=5, rtol=1e-10, atol=1e-12)`; exact: "
        "`stick_slip_cycle(rtol=1e-12, atol=1e-14)`. Relative errors |smooth/exact − 1|. "
        "Creep: plate displacement over the last full stick / displacement over the slip "
        "before it (`simulate_smooth`, 200,001 samples, stick from v↓η to v↑η).",
        "",
    ]
    for key, case in res["observables"].items():
        ex = case["exact"]
        lines += [
            f"#### {case['label']} (exact: {ex['regime']}, T = {ex['period']:.6g} s, "
            f"amplitude = {ex['amplitude']:.6g} m)",
            "",
            "| ε | period | amplitude | v_max | slip duration | creep / slip | status |",
            "|---|---|---|---|---|---|---|",
        ]
        creep_by_eps = {r["eps"]: r for r in res["creep"].get(key, [])}
        for r in case["rows"]:
            cr = creep_by_eps.get(r["eps"])
            default = " (default)" if r["eps"] == gf.DEFAULT_SMOOTHING else ""
            lines.append(
                f"| {r['eps']:.0e}{default} | {_e(r['err_period'])} | "
                f"{_e(r['err_amplitude'])} | {_e(r['err_v_max'])} | "
                f"{_e(r['err_slip_duration'])} | {_e(cr['fraction']) if cr else '—'} | "
                f"{r['status']} |"
            )
        lines.append("")
    lines += [
        "#### Spurious creep at the default scale ε = 1e-4"
        " (requirement ≤ 1e-3 of the slip distance)",
        "",
        "| case | creep per stick (m) | slip distance (m) | fraction | estimate η t_c (m)"
        " | verdict |",
        "|---|---|---|---|---|---|",
    ]
    for key, rows in res["creep"].items():
        for r in rows:
            if r["eps"] == gf.DEFAULT_SMOOTHING:
                ok = "PASS" if abs(r["fraction"]) <= REQ_CREEP else "FAIL"
                lines.append(
                    f"| {CASES[key][0]} | {r['stick_creep']:.3e} | {r['slip_distance']:.3e} "
                    f"| {r['fraction']:.2e} | {r['estimate_eta_tc']:.2e} | {ok} |"
                )
    lines.append("")
    if res.get("gradients"):
        g = res["gradients"]
        for obs in ("period", "amplitude"):
            lines += [
                f"#### Gradient of the {obs}, Fig 2: relative error of d({obs})/dθ "
                "(`jax.jacrev` of smooth_cycle vs of stick_slip_cycle)",
                "",
                "| ε | " + " | ".join(GRAD_NAMES) + " |",
                "|---|" + "---|" * len(GRAD_NAMES),
                "| exact value | "
                + " | ".join(f"{g['exact'][obs][n]:.4g}" for n in GRAD_NAMES)
                + " |",
            ]
            for r in g["rows"]:
                lines.append(
                    f"| {r['eps']:.0e} | " + " | ".join(_e(r[obs][n]) for n in GRAD_NAMES) + " |"
                )
            lines.append("")
        lines.append(
            "Units of the exact values: SI (s or m per unit of α [1/s], b [kg/s], F1 [Mg], "
            "k [N/m], M [kg], V [m/s])."
        )
        lines.append("")
    lines.append(END)
    return "\n".join(lines)


def atomic_write(path: Path, text: str | bytes):
    mode = "wb" if isinstance(text, bytes) else "w"
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    try:
        with os.fdopen(fd, mode) as f:
            f.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def write_doc(res):
    block = markdown(res)
    if DOC.exists():
        text = DOC.read_text()
        if BEGIN in text and END in text:
            head, rest = text.split(BEGIN, 1)
            _, tail = rest.split(END, 1)
            text = head + block + tail
        else:
            text = text.rstrip() + "\n\n" + block + "\n"
    else:
        text = "# The smoothed model\n\n" + block + "\n"
    atomic_write(DOC, text)


def plot(res):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n_panels = len(res["observables"]) + (1 if res.get("gradients") else 0)
    fig, axes = plt.subplots(1, n_panels, figsize=(4.6 * n_panels, 4.4), sharey=True)
    markers = dict(period="o", amplitude="s", v_max="^", slip_duration="v")
    # strict=False: a last panel, when there is one, holds the gradients
    for ax, (key, case) in zip(axes, res["observables"].items(), strict=False):
        eps = np.asarray([r["eps"] for r in case["rows"]])
        for o in OBS:
            ax.loglog(
                eps,
                [max(r["err_" + o], 1e-17) for r in case["rows"]],
                marker=markers[o],
                label=o.replace("_", " "),
            )
        cr = res["creep"].get(key, [])
        if cr:
            ax.loglog(
                [r["eps"] for r in cr],
                [abs(r["fraction"]) for r in cr],
                "k--",
                marker="x",
                label="creep / slip distance",
            )
        ax.loglog(eps, eps, ":", color="grey", label="∝ ε (reference slope)")
        ax.axvline(gf.DEFAULT_SMOOTHING, color="grey", lw=0.8, alpha=0.6)
        ax.set_title(case["label"], fontsize=10)
        ax.set_xlabel("smoothing scale ε")
        ax.grid(True, which="major", alpha=0.3)
    axes[0].set_ylabel("relative error vs exact solver")
    if res.get("gradients"):
        ax = axes[-1]
        g = res["gradients"]["rows"]
        eps = [r["eps"] for r in g]
        for obs, ls in (("period", "-"), ("amplitude", "--")):
            for i, n in enumerate(GRAD_NAMES):
                ax.loglog(
                    eps,
                    [max(r[obs][n], 1e-17) for r in g],
                    ls,
                    marker=".",
                    color=f"C{i}",
                    label=f"d{obs[0].upper()}/d{n}" if obs == "period" else None,
                )
        ax.loglog(eps, eps, ":", color="grey")
        ax.set_title("Fig 2 gradients (solid: period, dashed: amplitude)", fontsize=10)
        ax.set_xlabel("smoothing scale ε")
        ax.grid(True, which="major", alpha=0.3)
        ax.legend(fontsize=7, loc="lower right", ncol=2)
    axes[0].legend(fontsize=8, loc="lower right")
    fig.suptitle(
        "granfric smoothed model: convergence to the exact stick-slip cycle "
        "(vertical line: default ε = 1e-4)",
        fontsize=11,
    )
    fig.tight_layout()
    fd, tmp = tempfile.mkstemp(dir=PNG.parent, prefix=PNG.name + ".", suffix=".png")
    os.close(fd)
    fig.savefig(tmp, dpi=110)
    os.chmod(tmp, 0o644)
    os.replace(tmp, PNG)


def main():
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--plot-only", action="store_true", help="redraw PNG and tables from the JSON")
    ap.add_argument("--no-grad", action="store_true")
    args = ap.parse_args()
    if args.plot_only:
        res = json.loads(JSON.read_text())
    else:
        eps_list = EPS_QUICK if args.quick else EPS_FULL
        t0 = time.perf_counter()
        log("observables:")
        obs = observables(eps_list)
        log("creep:")
        cr = creep_all(obs, eps_list)
        grads = None
        if not (args.quick or args.no_grad):
            log("gradients (Fig 2):")
            grads = gradients(EPS_GRAD)
        res = {
            "meta": {
                "date": time.strftime("%Y-%m-%d"),
                "jax": jax.__version__,
                "seconds": time.perf_counter() - t0,
            },
            "observables": obs,
            "creep": cr,
            "gradients": grads,
        }
        atomic_write(JSON, json.dumps(res, indent=1))
    write_doc(res)
    plot(res)
    log(markdown(res))


if __name__ == "__main__":
    main()

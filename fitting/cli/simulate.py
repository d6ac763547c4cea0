"""``granfric simulate``: one apparatus, cycle observables, optional trajectory CSV."""

from __future__ import annotations

import io
import math

import numpy as np

from ._common import (
    UsageError,
    add_model_flags,
    check_output_path,
    finite_float,
    model_from_args,
    print_json,
)

OBSERVABLE_KEYS = ("regime", "period", "amplitude", "dx_max", "dx_min", "v_max", "slip_duration")


def add_parser(sub) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate one apparatus and print the cycle observables",
        description="Simulate the Furukawa-Hayakawa model for one apparatus (SI units) and "
        "print the stick-slip observables.",
    )
    add_model_flags(p)
    p.add_argument("--method", choices=("exact", "smooth"), default="exact")
    p.add_argument(
        "--t-end",
        type=finite_float,
        default=None,
        help="run length, s (default: the first loading plus several cycles)",
    )
    p.add_argument("--samples", type=int, default=4000, help="trajectory samples for --out")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--out", default=None, help="write the trajectory as CSV (t,x,v,dx,F)")
    p.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    from ._simulate_events import add_event_flags

    add_event_flags(p)
    p.set_defaults(run=run)


def _default_t_end(cycle, params, apparatus, n_cycles=5):
    import granfric as gf

    onset = float(gf.first_slip_onset(params, apparatus))
    period = float(cycle.period)
    if math.isfinite(period):
        return onset + n_cycles * period
    # Steady sliding: let the start-up oscillation decay (several damping times M/b).
    damping = float(apparatus.M / max(float(params.b), 1e-12))
    return onset + min(10.0 * damping, 50.0 * float(2 * np.pi / apparatus.natural_frequency))


def run(args) -> int:
    import granfric as gf

    params, apparatus = model_from_args(args)
    if args.out:
        check_output_path(args.out, force=args.force, prog="granfric simulate")
    if args.t_end is not None and args.t_end <= 0:
        raise UsageError(f"granfric simulate: error: --t-end = {args.t_end} s must be > 0")
    if args.samples < 2:
        raise UsageError(f"granfric simulate: error: --samples = {args.samples} must be >= 2")

    exact = gf.stick_slip_cycle(params, apparatus)
    t_end = args.t_end if args.t_end is not None else _default_t_end(exact, params, apparatus)
    if args.method == "exact":
        cycle = exact
    else:
        cycle = gf.smooth_cycle(params, apparatus, t_end=t_end)
    obs = cycle.as_dict()
    if obs["status"] != "ok":
        print(f"granfric simulate: warning: status {obs['status']}", flush=True)

    events = None
    if args.n_events is not None:  # random thresholds: --out is the force recording
        from ._simulate_events import run_events

        events = run_events(args, params, apparatus)
    elif args.out:
        from granfric._io import OutputExistsError, atomic_write_text

        ts = np.linspace(0.0, t_end, args.samples)
        sim = gf.simulate_exact if args.method == "exact" else gf.simulate_smooth
        traj = sim(params, apparatus, ts)
        table = np.column_stack([np.asarray(getattr(traj, c)) for c in ("t", "x", "v", "dx", "F")])
        buf = io.StringIO()
        np.savetxt(buf, table, delimiter=",", header="t,x,v,dx,F", comments="", fmt="%.10e")
        try:
            atomic_write_text(args.out, buf.getvalue(), force=args.force)
        except OutputExistsError as exc:
            raise UsageError(f"granfric simulate: error: {exc}") from None

    inputs = {
        "k": args.k,
        "M": args.M,
        "V": args.V,
        "g": args.g,
        "alpha": args.alpha,
        "b": args.b,
        "F0": args.F0,
        "F1": args.F1,
        "n": args.n,
        "method": args.method,
        "t_end": t_end,
    }
    if events is not None:
        inputs.update(F1_sd=args.F1_sd, n_events=args.n_events, seed=args.seed, fs=args.fs)
        inputs.update(noise=args.noise)
        written = {key: events.pop(key) for key in ("out", "samples") if key in events}
    if args.json:
        out = {key: obs[key] for key in OBSERVABLE_KEYS}
        out.update(stick_duration=obs["stick_duration"], status=obs["status"], inputs=inputs)
        if args.out:
            out["out"] = str(args.out)
        if events is not None:
            out["events"] = events
            out.update(written)
        print_json(out)
        return 0

    def fmt(key, scale, unit):
        value = obs[key]
        return "n/a" if value is None else f"{value * scale:.6g} {unit}"

    print(
        f"granfric simulate ({args.method}): k = {args.k:g} N/m, M = {args.M * 1e3:g} g, "
        f"V = {args.V * 1e6:g} um/s"
    )
    print(
        f"  friction: alpha = {args.alpha:g} 1/s, b = {args.b:g} kg/s, F0 = {args.F0:g} Mg, "
        f"F1 = {args.F1:g} Mg, n = {args.n:g}"
    )
    print(f"  regime          {obs['regime']}")
    print(f"  period          {fmt('period', 1, 's')}")
    print(f"  amplitude       {fmt('amplitude', 1e6, 'um')}  (peak-to-peak spring deflection)")
    print(f"  deflection max  {fmt('dx_max', 1e6, 'um')}")
    print(f"  deflection min  {fmt('dx_min', 1e6, 'um')}")
    print(f"  peak velocity   {fmt('v_max', 1e3, 'mm/s')}")
    print(f"  slip duration   {fmt('slip_duration', 1e3, 'ms')}")
    print(f"  stick duration  {fmt('stick_duration', 1e3, 'ms')}")
    if events is not None:
        from ._simulate_events import print_events

        print_events({**events, **written})
    elif args.out:
        print(f"  trajectory      {args.out} ({args.samples} rows, t in [0, {t_end:.4g}] s)")
    return 0

"""Independent event-driven reference solver for the Furukawa-Hayakawa friction model.

This module is the test suite's "truth". It shares no code with ``granfric`` (it must not
import it) and uses only scipy's ODE solvers (``scipy.integrate.DOP853`` et al.) and
``scipy.optimize.brentq``.

Model (SI units; A. Furukawa and H. Hayakawa, "A Simple Model for Sheared Granular Layers"):

    M x'' = k dx - F,        dx = V t - x                       (spring deflection)
    sliding (x' > 0):  F = F0 M g + F1 M g exp(-(alpha tau)^n) + b x'
    stuck   (x' = 0):  F = k dx, while k dx < Fmax = (F0 + F1) M g

``tau`` is the time since the current slip began. A slip starts when k dx reaches Fmax
(then x' = 0, tau = 0 and x'' = 0) and ends when x' returns to zero from above. Every slip
therefore starts from the same state and the motion is exactly periodic from the first slip
on: one slip integration gives the whole cycle.

Numerics. The slip is integrated in the paper's dimensionless variables

    s = tau / t0,  t0 = sqrt(M/k);   u = (dx - Fmax/k) / L,  L = M g / k;   w = x' t0 / L

    u' = a - w
    w' = u + f1 (1 - exp(-(alpha t0 s)^n)) - beta w,      a = V t0 / L,  beta = b / sqrt(M k)

(u is the deflection measured from its value at slip onset, so u(0) = w(0) = w'(0) = 0 hold
exactly and the fluidization term is evaluated with ``expm1``, free of cancellation.)

Events (sign changes at step ends, each located by ``brentq`` on the step interpolant):

* ``w = 0`` falling: re-stick;
* ``w = a`` both ways: v = V, the extrema of the deflection;
* ``w' = 0`` both ways: extrema of the velocity.

The solver (DOP853 by default) is the one ``solve_ivp`` uses, stepped by hand: solve_ivp's
event API cannot stop at "a velocity minimum, but only one at or below zero", which the
grazing test below needs (a tangential touch would otherwise run on to the horizon).

Grazing. Close to the critical drive speed the velocity dips below zero for a time shorter
than one solver step and a sign test at step ends misses the re-stick. Every velocity
minimum is therefore inspected: a minimum with ``w <= graze_tol * max(a, f1)`` is a
re-stick; its root is found with ``brentq`` on the dense output between the preceding
velocity maximum and the minimum (or is the minimum itself for a tangential touch).

Steady sliding. After fluidization saturates (f1 exp(-(alpha tau)^n) < e^-40 f1) the slip
obeys the damped linear oscillator z'' + beta z' + z = 0 for z = w - a, whose energy
E = z^2 + z'^2 never increases. Once E < a^2 the velocity can never reach zero again and
the plate slides steadily (checked at step ends).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.integrate
from scipy.optimize import brentq

G = 9.81

# Fluidization counts as saturated once (alpha tau)^n exceeds this (exp(-40) ~ 4e-18).
_SATURATION_EXPONENT = 40.0
_RTOL_ROOT = 4 * np.finfo(float).eps  # the tightest relative tolerance brentq accepts


@dataclass(frozen=True)
class Scaled:
    """Dimensionless form of one parameter set (see the module docstring)."""

    alpha: float
    b: float
    F0: float
    F1: float
    n: float
    k: float
    M: float
    V: float
    g: float = G

    @property
    def t0(self) -> float:  # time unit, s
        return math.sqrt(self.M / self.k)

    @property
    def L(self) -> float:  # length unit, m
        return self.M * self.g / self.k

    @property
    def vel(self) -> float:  # velocity unit, m/s
        return self.L / self.t0

    @property
    def a(self) -> float:  # drive speed
        return self.V / self.vel

    @property
    def alpha_s(self) -> float:  # alpha * t0
        return self.alpha * self.t0

    @property
    def beta(self) -> float:  # b / sqrt(M k)
        return self.b / math.sqrt(self.M * self.k)

    @property
    def Fmax(self) -> float:  # N
        return (self.F0 + self.F1) * self.M * self.g

    @property
    def s_saturated(self) -> float:
        if self.F1 == 0.0:
            return 0.0
        return _SATURATION_EXPONENT ** (1.0 / self.n) / self.alpha_s

    def fluidized(self, s):
        """theta = 1 - exp(-(alpha tau)^n) at scaled time s."""
        return -np.expm1(-((self.alpha_s * np.asarray(s, dtype=float)) ** self.n))

    def rhs(self, s, y):
        u, w = y
        return [self.a - w, u + self.F1 * self.fluidized(s) - self.beta * w]

    def friction(self, s, w):
        """Dynamic friction F_d in N at scaled time s and scaled velocity w."""
        Mg = self.M * self.g
        theta = self.fluidized(s)
        return Mg * (self.F0 + self.F1 * (1.0 - theta)) + self.b * (np.asarray(w) * self.vel)


class _Dense:
    """Piecewise dense output: the step interpolants of the solver, in order."""

    def __init__(self):
        self.breaks = [0.0]
        self.steps = []

    def append(self, s_new, interpolant):
        self.breaks.append(s_new)
        self.steps.append(interpolant)

    def __call__(self, s):
        s = np.asarray(s, dtype=float)
        flat = s.reshape(-1)
        idx = np.clip(np.searchsorted(self.breaks, flat, side="left") - 1, 0, len(self.steps) - 1)
        out = np.empty((2, flat.size))
        for i in np.unique(idx):
            m = idx == i
            out[:, m] = self.steps[i](flat[m])
        return out.reshape((2,) + s.shape)


@dataclass
class Slip:
    """Result of integrating one slip (scaled units)."""

    sc: Scaled
    dense: _Dense  # (u, w) on [0, s_end]
    s_end: float
    ending: str  # "restick", "steady" or "horizon"
    grazed: bool  # the re-stick was found at a velocity minimum, not by the sign test
    w_max: list = field(default_factory=list)  # (s, w) at velocity maxima
    w_min: list = field(default_factory=list)  # (s, w) at interior velocity minima
    up: list = field(default_factory=list)  # (s, u) where w rises through a  (dx maxima)
    down: list = field(default_factory=list)  # (s, u) where w falls through a (dx minima)

    def __call__(self, s):
        """State (u, w) on the dense output, s scalar or array within [0, s_end]."""
        return self.dense(s)


def _crossing(g_old, g_new):
    """+1 for a rise through zero, -1 for a fall, 0 for none. A start exactly at zero is
    not a crossing (it was reported by the previous step, or it is the slip onset)."""
    if g_old < 0.0 <= g_new:
        return 1
    if g_old > 0.0 >= g_new:
        return -1
    return 0


def integrate_slip(
    sc: Scaled,
    *,
    rtol: float = 1e-12,
    atol: float = 1e-15,
    max_step: float = np.inf,
    method: str = "DOP853",
    stop_when_steady: bool = True,
    s_horizon: float = 1e4,
    graze_tol: float = 1e-10,
    detect_grazing: bool = True,
) -> Slip:
    """Integrate one slip from onset (u = w = 0 at s = 0) to re-stick or steady sliding.

    The solver (a scipy ``OdeSolver`` class named by ``method``) is stepped by hand; after
    each step the event functions are compared at the step's ends and every sign change is
    located with ``brentq`` on the step's interpolant:

    * w' = 0: a velocity maximum (falling) or minimum (rising). A minimum with
      w <= graze_tol max(a, f1) is a re-stick; if w < 0 there, the re-stick is the root of
      w between the preceding maximum and the minimum (the sign test at step ends missed it).
    * w = 0 falling: re-stick.
    * w = a: deflection extremum (rising: maximum of dx; falling: minimum).

    Steady sliding is declared at a step end after saturation where the oscillator energy
    (w - a)^2 + w'^2 < a^2. With ``stop_when_steady=False`` the integration runs on to
    ``s_horizon`` (used for trajectories of steady sliding) unless the plate re-sticks.
    ``detect_grazing=False`` drops the velocity-minimum test (only to show it matters).
    """
    a = sc.a
    s_sat = sc.s_saturated
    w_graze = graze_tol * max(a, sc.F1)

    def accel(s, y):
        return sc.rhs(s, y)[1]

    solver = getattr(scipy.integrate, method)(
        sc.rhs, 0.0, np.array([0.0, 0.0]), s_horizon, rtol=rtol, atol=atol, max_step=max_step
    )
    dense = _Dense()
    w_max, w_min, up, down = [], [], [], []
    ending, grazed, s_end = "horizon", False, s_horizon

    def root(g, interp, s_old, s_new):
        f = lambda s: g(s, interp(s))  # noqa: E731
        f_old, f_new = f(s_old), f(s_new)
        if f_old * f_new > 0:  # the interpolant disagrees in the last bit at an end
            return s_old if abs(f_old) < abs(f_new) else s_new
        return brentq(f, s_old, s_new, xtol=1e-15, rtol=_RTOL_ROOT)

    while ending == "horizon" and solver.status == "running":
        s_old, y_old = solver.t, solver.y.copy()
        msg = solver.step()
        if solver.status == "failed":
            raise RuntimeError(f"slip integration failed: {msg}")
        s_new, y_new = solver.t, solver.y.copy()
        interp = solver.dense_output()
        dense.append(s_new, interp)

        # events inside this step, in time order
        found = []
        c = _crossing(accel(s_old, y_old), accel(s_new, y_new))
        if c:
            found.append((root(accel, interp, s_old, s_new), "max" if c < 0 else "min"))
        if _crossing(y_old[1], y_new[1]) < 0:
            found.append((root(lambda s, y: y[1], interp, s_old, s_new), "zero"))
        c = _crossing(y_old[1] - a, y_new[1] - a)
        if c:
            found.append(
                (root(lambda s, y: y[1] - a, interp, s_old, s_new), "up" if c > 0 else "down")
            )

        for s, kind in sorted(found):
            u, w = interp(s)
            if kind == "zero":
                ending, s_end = "restick", s
                break
            if kind == "max":
                w_max.append((s, float(w)))
            elif kind == "min":
                if detect_grazing and w <= w_graze:
                    if w >= 0.0:
                        s_end = s  # tangential touch
                    else:
                        s_lo = w_max[-1][0] if w_max else 0.0
                        s_end = brentq(lambda q: dense(q)[1], s_lo, s, xtol=1e-15, rtol=_RTOL_ROOT)
                    ending, grazed = "restick", True
                    break
                w_min.append((s, float(w)))
            else:
                (up if kind == "up" else down).append((s, float(u)))

        if ending == "horizon" and stop_when_steady and s_new >= s_sat:
            z, dz = y_new[1] - a, accel(s_new, y_new)
            if z * z + dz * dz < a * a * (1.0 - 1e-9):
                ending, s_end = "steady", s_new

    return Slip(
        sc=sc,
        dense=dense,
        s_end=float(s_end),
        ending=ending,
        grazed=grazed,
        w_max=[(s, w) for s, w in w_max if s <= s_end],
        w_min=[(s, w) for s, w in w_min if s < s_end],
        up=[(s, u) for s, u in up if s <= s_end],
        down=[(s, u) for s, u in down if s <= s_end],
    )


def reference_cycle(
    alpha,
    b,
    F0,
    F1,
    n,
    k,
    M,
    V,
    g=G,
    *,
    rtol=1e-12,
    atol=1e-15,
    max_step=np.inf,
    method="DOP853",
    graze_tol=1e-10,
    detect_grazing=True,
):
    """Observables of the periodic stick-slip cycle (SI units).

    Returns a dict with ``regime`` ("stick-slip" or "steady-sliding") and, for stick-slip,
    ``period``, ``amplitude`` (= dx_max - dx_min), ``dx_max``, ``dx_min``, ``v_max``,
    ``slip_duration``, ``stick_duration``, ``dx_restick``, ``n_v_maxima`` (velocity maxima
    within one slip) and ``v_min_interior`` (smallest interior velocity minimum in the slip,
    NaN if none). Fields without meaning for steady sliding are NaN. ``slip`` holds the
    :class:`Slip` (dense output in scaled variables), ``scaled`` the :class:`Scaled` set.

    Atol applies to the scaled variables (deflection in units of M g / k, velocity in units
    of g sqrt(M / k)), which are of order one.
    """
    sc = Scaled(alpha, b, F0, F1, n, k, M, V, g)
    slip = integrate_slip(
        sc,
        rtol=rtol,
        atol=atol,
        max_step=max_step,
        method=method,
        graze_tol=graze_tol,
        detect_grazing=detect_grazing,
    )
    out = dict(
        regime="steady-sliding",
        period=math.nan,
        amplitude=math.nan,
        dx_max=math.nan,
        dx_min=math.nan,
        v_max=math.nan,
        slip_duration=math.nan,
        stick_duration=math.nan,
        dx_restick=math.nan,
        n_v_maxima=len(slip.w_max),
        v_min_interior=math.nan,
        slip=slip,
        scaled=sc,
    )
    if slip.ending == "horizon":
        raise RuntimeError("slip neither re-stuck nor reached steady sliding within the horizon")
    if slip.ending == "steady":
        return out

    dx_onset = sc.Fmax / k
    u_end = float(slip(slip.s_end)[0])
    # A tangential re-stick (F1 = b = 0: ẋ = V (1 - cos t) touches zero at t = 2π with the
    # spring back at Fmax) ends at k dx = Fmax up to the integration error: a zero stick.
    if u_end > 1e-9:
        raise RuntimeError("re-stick with k dx >= Fmax: the plate could not stick")
    dx_restick = min(dx_onset + sc.L * u_end, dx_onset)
    u_candidates_max = [0.0] + [u for _, u in slip.up]
    u_candidates_min = [u_end] + [u for _, u in slip.down]
    dx_max = dx_onset + sc.L * max(u_candidates_max)
    dx_min = dx_onset + sc.L * min(u_candidates_min)
    slip_duration = slip.s_end * sc.t0
    stick_duration = (dx_onset - dx_restick) / V
    out.update(
        regime="stick-slip",
        period=slip_duration + stick_duration,
        amplitude=dx_max - dx_min,
        dx_max=dx_max,
        dx_min=dx_min,
        v_max=max(w for _, w in slip.w_max) * sc.vel,
        slip_duration=slip_duration,
        stick_duration=stick_duration,
        dx_restick=dx_restick,
        v_min_interior=min((w for _, w in slip.w_min), default=math.nan) * sc.vel,
    )
    return out


def slip_profile(cycle, tau):
    """Deflection dx (m), velocity v (m/s) and friction F (N) at times tau (s) since onset.

    ``cycle`` is a :func:`reference_cycle` result; tau must lie within the slip.
    """
    sc, slip = cycle["scaled"], cycle["slip"]
    s = np.asarray(tau, dtype=float) / sc.t0
    if np.any(s < 0) or np.any(s > slip.s_end * (1 + 1e-14)):
        raise ValueError("tau outside the slip")
    u, w = slip(np.minimum(s, slip.s_end))
    return sc.Fmax / sc.k + sc.L * u, w * sc.vel, sc.friction(s, w)


def reference_trajectory(alpha, b, F0, F1, n, k, M, V, t, g=G, **kw):
    """x, v, dx and F at times t (s), starting relaxed and at rest at t = 0.

    The first stick lasts Fmax / (k V); from the first slip on the motion repeats with the
    period of :func:`reference_cycle` (or slides steadily). Returns a dict of arrays
    ``t, x, v, dx, F`` (m, m/s, m, N) and the ``cycle`` dict.
    """
    t = np.asarray(t, dtype=float)
    cyc = reference_cycle(alpha, b, F0, F1, n, k, M, V, g, **kw)
    sc = cyc["scaled"]
    t_onset = sc.Fmax / (k * V)
    dx = np.empty_like(t)
    v = np.zeros_like(t)
    F = np.empty_like(t)

    stuck0 = t < t_onset
    dx[stuck0] = V * t[stuck0]
    F[stuck0] = k * dx[stuck0]
    rest = ~stuck0
    if cyc["regime"] == "steady-sliding":
        opts = {key: kw[key] for key in ("rtol", "atol", "max_step", "method") if key in kw}
        s_last = (float(t.max()) - t_onset) / sc.t0
        slip = integrate_slip(sc, stop_when_steady=False, s_horizon=max(s_last, 1e-9), **opts)
        if slip.ending == "restick":
            raise RuntimeError("inconsistent: steady sliding re-stuck when integrated further")
        s = (t[rest] - t_onset) / sc.t0
        u, w = slip(s)
        dx[rest] = sc.Fmax / k + sc.L * u
        v[rest] = w * sc.vel
        F[rest] = sc.friction(s, w)
    else:
        T, Ts = cyc["period"], cyc["slip_duration"]
        phase = np.mod(t[rest] - t_onset, T)
        sliding = phase < Ts
        idx = np.flatnonzero(rest)
        i_sl, i_st = idx[sliding], idx[~sliding]
        d, vv, ff = slip_profile(cyc, phase[sliding])
        dx[i_sl], v[i_sl], F[i_sl] = d, vv, ff
        dx[i_st] = cyc["dx_restick"] + V * (phase[~sliding] - Ts)
        F[i_st] = k * dx[i_st]
    x = V * t - dx
    return dict(t=t, x=x, v=v, dx=dx, F=F, cycle=cyc)


# --- analytic limit: instantaneous fluidization (alpha -> infinity) ---------------------


def instant_fluidization_slip(b, F0, F1, k, M, V, g=G):
    """Closed-form slip for F = F0 M g + b v from dx = Fmax / k, v = 0 (alpha -> infinity).

    With z = w - a (scaled), z'' + beta z' + z = 0 with z(0) = -a and z'(0) = f1 (the full
    weakening F1 M g acts at once: w'(0) = u(0) + f1 - beta w(0) = f1).
    Underdamped (beta < 2): z = exp(-beta s / 2) (A cos(omega s) + B sin(omega s)).
    Returns dict with ``slip_duration`` (s), ``dx_restick`` (m), ``dx_min`` (m) and
    ``v_max`` (m/s). Root finding is on the closed form.
    """
    sc = Scaled(math.inf, b, F0, F1, 2.0, k, M, V, g)
    a, beta = sc.a, sc.beta
    if beta >= 2.0:
        raise ValueError("closed form implemented for the underdamped case only")
    om = math.sqrt(1.0 - beta * beta / 4.0)
    A = -a
    B = (F1 + beta * A / 2.0) / om

    def z(s):
        return math.exp(-beta * s / 2) * (A * math.cos(om * s) + B * math.sin(om * s))

    def dz(s):
        e = math.exp(-beta * s / 2)
        c, si = math.cos(om * s), math.sin(om * s)
        return e * ((-A * om + B * (-beta / 2)) * si + (B * om - A * beta / 2) * c)

    # zeros of z' are pi/om apart; z'(0) = f1 > 0 and z'(pi/om) < 0
    s_vmax = brentq(dz, 0.0, math.pi / om)
    s_vmin = brentq(dz, s_vmax + 0.5 * math.pi / om, s_vmax + 1.5 * math.pi / om)
    if z(s_vmin) + a > 0:
        raise ValueError("no re-stick in the instant-fluidization limit (steady sliding)")
    s_r = brentq(lambda s: z(s) + a, s_vmax, s_vmin, xtol=1e-15, rtol=_RTOL_ROOT)
    # u = y - ymax;  w' = u + f1 - beta w  =>  u = z' - f1 + beta w
    u_r = dz(s_r) - F1
    s_d = brentq(z, s_vmax, s_r, xtol=1e-15, rtol=_RTOL_ROOT)  # w = a on the way down: dx_min
    u_d = dz(s_d) - F1 + beta * a
    return dict(
        slip_duration=s_r * sc.t0,
        dx_restick=sc.Fmax / k + sc.L * u_r,
        dx_min=sc.Fmax / k + sc.L * u_d,
        v_max=(z(s_vmax) + a) * sc.vel,
    )

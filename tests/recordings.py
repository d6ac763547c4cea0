"""Independent generator of synthetic stick-slip recordings with random slip thresholds.

Test-suite truth for the slip-event catalogue and the event-conditioned fit: it shares no
code with ``granfric`` or ``fitting`` (it must not import them) and uses only numpy and
scipy (``scipy.integrate.solve_ivp`` with DOP853 and its event location, and
``scipy.optimize.brentq``).

Model (SI units; the Furukawa-Hayakawa slip with a random threshold per event):

    M x'' = k dx - F_d,   dx = V t - x   (spring deflection),   F = k dx / (M g)

* Slip i starts when k dx reaches (F0 + F1_i) M g, with F1_i ~ Normal(F1, F1_sd)
  truncated to F1_i > 0, drawn once per event (F1_sd = 0: every F1_i = F1 and the motion is
  the deterministic limit cycle of ``tests/reference.py``). With ``F0_sd`` > 0 the dynamic
  level varies too: F0_i ~ Normal(F0, F0_sd) truncated to F0_i > 0, and slip i uses F0_i
  in place of F0 in its threshold and its friction.
* During the slip F_d = M g [F0 + F1_i (1 - theta(tau))] + b x',
  theta = 1 - exp(-(alpha tau)^n), tau the time since the onset.
* The slip ends at re-stick, where x' returns to zero from above; the stick holds while
  k dx stays below the next threshold. The spring then loads at rate k V until the next
  threshold; if the next threshold is already below the force at re-stick, the next slip
  starts at once from that force (no stick).

Creep (``creep = c``, 0 <= c < 1). Before each onset the slider creeps forward, rounding
the top of the stick ramp. Over a stick of duration S ending at the onset t_on the creep
velocity is

    v_c(t) = c V [exp(-(t_on - t) / tau_c) - exp(-S / tau_c)] / (1 - exp(-S / tau_c)),

which is zero at the re-stick and c V at the onset, with tau_c = 0.1 F1 M g / (k V) (a
tenth of the time the spring needs to load by F1). The spring then loads at k (V - v_c),
so the force falls below the straight ramp by k X_c(t) (X_c = the creep displacement,
c V tau_c at most). So that the velocity is continuous and the slip starts in force balance,
a creeping slip starts at x' = c V when k dx reaches (F0 + F1_i) M g + b c V. With
c = 0 every formula reduces to the creep-free model above.

Recording. The spring starts relaxed-to-F0 (F = F0 at t = 0, at rest) and the recording
ends half a mean stick after the n_events-th re-stick, so every event is complete. Samples
at t = j / fs. Noise: Gaussian with sd ``noise`` (in units of M g) on every sample; spikes:
each sample is, with probability ``spike_rate`` (a Poisson process per sample), displaced
by ``spike_size`` with a random sign (isolated samples: a spike is never next to another).

The slip is integrated in the scaled variables of ``tests/reference.py``: s = tau / t0,
t0 = sqrt(M / k), u = (k dx / (M g) - F_onset) (force above the onset force, units of M g),
w = x' t0 / L with L = M g / k:

    u' = a - w,    w' = (F_onset - F0 - F1_i) + u + F1_i theta - beta w,

a = V t0 / L, beta = b / sqrt(M k).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

G = 9.81


def _slip(*, u0_offset, w0, F1_i, alpha_s, n, a, beta, s_max=1e4):
    """Integrate one slip; returns (dense, s_end, s_peak, w_peak) in scaled variables.

    ``u0_offset`` = F_onset - F0 - F1_i (>= 0): how far the onset force exceeds the
    threshold's sliding-friction value at tau = 0 (b w0 / ... for creep, the excess of the
    re-stick force for an immediate start).
    """

    def theta(s):
        return -math.expm1(-((alpha_s * s) ** n))

    def rhs(s, y):
        u, w = y
        return [a - w, u0_offset + u + F1_i * theta(s) - beta * w]

    def restick(s, y):
        return y[1]

    restick.terminal = True
    restick.direction = -1

    def peak(s, y):  # dF/dt = 0 and F at a maximum where w rises through a (x' = V)
        return y[1] - a

    peak.direction = 1

    sol = solve_ivp(
        rhs,
        (0.0, s_max),
        [0.0, w0],
        method="DOP853",
        rtol=1e-11,
        atol=1e-13,
        events=[restick, peak],
        dense_output=True,
    )
    if sol.status != 1 or len(sol.t_events[0]) == 0:
        raise RuntimeError("the slip did not re-stick (steady sliding?): not stick-slip")
    s_end = float(sol.t_events[0][0])
    peaks = [s for s in sol.t_events[1] if s <= s_end]
    # the force maximum: the highest of the dF/dt = 0 maxima (0: the onset itself)
    s_peak = max(peaks, key=lambda s: float(sol.sol(s)[0]), default=0.0)
    if peaks and float(sol.sol(s_peak)[0]) < 0.0:
        s_peak = 0.0
    grid = np.linspace(0.0, s_end, 4001)
    w = sol.sol(grid)[1]
    return sol.sol, s_end, s_peak, float(w.max())


def _creep_displacement(t, S, tau_c, cV):
    """X_c at time t after the re-stick for a stick of duration S (see the module docstring)."""
    if cV == 0.0 or S <= 0.0:
        return np.zeros_like(np.asarray(t, dtype=float))
    t = np.asarray(t, dtype=float)
    e_S = math.exp(-S / tau_c)
    integral = tau_c * (np.exp(-(S - t) / tau_c) - e_S) - t * e_S
    return cV * integral / (1.0 - e_S)


def synthetic_recording(
    *,
    k,
    M,
    V,
    alpha,
    b,
    F0,
    F1,
    F1_sd=0.0,
    F0_sd=0.0,
    n=2.0,
    g=G,
    n_events=20,
    fs=2000.0,
    noise=0.0,
    spike_rate=0.0,
    spike_size=0.0,
    creep=0.0,
    seed=0,
) -> dict:
    """A sampled recording of ``n_events`` random-threshold slips (model: module docstring).

    Args:
        k, M, V, g: spring constant (N/m), plate mass (kg), drive speed (m/s), gravity.
        alpha, b, F0, F1, n: friction law (1/s, kg/s, units of M g, units of M g, -).
        F1_sd: standard deviation of the per-event F1_i (units of M g), before truncation.
        F0_sd: standard deviation of a per-event dynamic level F0_i ~ Normal(F0, F0_sd)
            truncated to F0_i > 0 (units of M g; 0: every F0_i = F0): slip i starts at
            F0_i + F1_i and slides against F0_i + F1_i (1 - theta) + b x'. Drawn after the
            F1_i, so F0_sd = 0 leaves every other draw unchanged.
        n_events: number of complete slips in the recording.
        fs: sampling rate, Hz.
        noise: Gaussian noise sd, units of M g.
        spike_rate, spike_size: probability per sample of an isolated spike, and its size
            (units of M g, random sign).
        creep: c in [0, 1), the creep velocity at onset in units of V.
        seed: seed of numpy's default generator (thresholds, noise and spikes).

    Returns:
        dict with ``t`` (s), ``F`` (noisy F/(M g)), ``F_clean``, ``F1`` and ``F0`` (the F1_i
        and F0_i drawn) and
        ``events``: one dict per slip with ``t_onset``, ``t_peak``, ``t_restick`` (s),
        ``F_onset``, ``F_peak``, ``F_restick`` (units of M g), ``v_peak`` (m/s), ``F1``.
    """
    for name, value in dict(k=k, M=M, V=V, alpha=alpha, F1=F1, fs=fs, g=g, n=n).items():
        if not value > 0:
            raise ValueError(f"{name} must be > 0, got {value!r}")
    if not 0.0 <= creep < 1.0:
        raise ValueError(f"creep must be in [0, 1), got {creep!r}")
    if not (0.0 <= spike_rate < 0.5):
        raise ValueError(f"spike_rate must be in [0, 0.5), got {spike_rate!r}")
    rng = np.random.default_rng(seed)

    F1s = np.empty(n_events)
    for i in range(n_events):  # truncated normal by rejection
        while True:
            x = F1 + F1_sd * rng.standard_normal() if F1_sd > 0 else F1
            if x > 0:
                F1s[i] = x
                break
    F0s = np.full(n_events, float(F0))
    for i in range(n_events if F0_sd > 0 else 0):
        while True:
            x = F0 + F0_sd * rng.standard_normal()
            if x > 0:
                F0s[i] = x
                break

    t0 = math.sqrt(M / k)
    Mg = M * g
    a = V * t0 / (Mg / k)
    beta = b / math.sqrt(M * k)
    alpha_s = alpha * t0
    load_rate = k * V / Mg  # dF/dt of the straight stick ramp, 1/s
    tau_c = 0.1 * F1 / load_rate
    cV = creep * V
    w_creep = cV * t0 / (Mg / k)

    # Piecewise description: ("stick", t_start, t_end, F_start, S, creeping) and
    # ("slip", t_start, t_end, F_onset, dense).
    pieces = []
    events = []
    t_now, F_now = 0.0, F0
    for i in range(n_events):
        thr = F0s[i] + F1s[i]
        if F_now >= thr:  # next threshold already passed at re-stick: slip at once
            S, F_on, w0 = 0.0, F_now, 0.0
        else:
            F_on = thr + beta * w_creep  # b c V / (M g) = beta w0 in scaled units
            w0 = w_creep
            need = F_on - F_now
            if cV == 0.0:
                S = need / load_rate
            else:

                def excess(S):
                    X = float(_creep_displacement(S, S, tau_c, cV))
                    return load_rate * S - k * X / Mg - need

                hi = need / (load_rate * (1.0 - creep))
                S = brentq(excess, need / load_rate, hi * 1.01 + 1e-12, xtol=1e-15, rtol=1e-14)
            pieces.append(("stick", t_now, t_now + S, F_now, S))
        t_on = t_now + S
        dense, s_end, s_peak, w_peak = _slip(
            u0_offset=F_on - F0s[i] - F1s[i],
            w0=w0,
            F1_i=F1s[i],
            alpha_s=alpha_s,
            n=n,
            a=a,
            beta=beta,
        )
        t_r = t_on + s_end * t0
        u_end = float(dense(s_end)[0])
        u_peak = float(dense(s_peak)[0]) if s_peak > 0 else 0.0
        pieces.append(("slip", t_on, t_r, F_on, dense))
        events.append(
            dict(
                t_onset=t_on,
                t_peak=t_on + s_peak * t0,
                t_restick=t_r,
                F_onset=F_on,
                F_peak=F_on + u_peak,
                F_restick=F_on + u_end,
                v_peak=w_peak * (Mg / k) / t0,
                F1=float(F1s[i]),
                F0=float(F0s[i]),
            )
        )
        t_now, F_now = t_r, F_on + u_end

    mean_stick = F1 / load_rate
    t_end = t_now + 0.5 * mean_stick
    pieces.append(("stick", t_now, t_end + 1.0 / fs, F_now, math.inf))

    t = np.arange(int(math.floor(t_end * fs)) + 1) / fs
    F_clean = np.empty_like(t)
    for piece in pieces:
        kind, ta, tb = piece[0], piece[1], piece[2]
        lo, hi = np.searchsorted(t, [ta, tb], side="left")
        if hi <= lo:
            continue
        tt = t[lo:hi] - ta
        if kind == "stick":
            F_start, S = piece[3], piece[4]
            X = _creep_displacement(tt, S, tau_c, cV) if math.isfinite(S) else 0.0
            F_clean[lo:hi] = F_start + load_rate * tt - k * X / Mg
        else:
            F_on, dense = piece[3], piece[4]
            F_clean[lo:hi] = F_on + dense(tt / t0)[0]

    F = F_clean.copy()
    if noise > 0:
        F += noise * rng.standard_normal(t.size)
    if spike_rate > 0 and spike_size != 0:
        hit = rng.random(t.size) < spike_rate
        hit[1:] &= ~hit[:-1]  # isolated: drop a spike next to the previous one
        F[hit] += spike_size * rng.choice([-1.0, 1.0], size=int(hit.sum()))
    return dict(t=t, F=F, F_clean=F_clean, F1=F1s, F0=F0s, events=events)

"""The stick-slip → steady-sliding transition: stability, the jump at V_c, hysteresis.

What the model predicts (see docs/transition.md):

- Steady sliding (ẋ = V, k δx = F0 M g + b V, fluidization saturated) is a fixed point whose
  small perturbations u = ẋ − V obey M ü + b u̇ + k u = 0: eigenvalues
  λ = −b/(2M) ± √((b/2M)² − k/M). It is linearly stable for every V > 0 when b > 0.
- Stick-slip is a periodic orbit that exists for V < V_c (every slip starts from the same
  state, so the orbit is unique and independent of history). At V_c the slip's first
  velocity minimum just touches zero; the amplitude there is finite, so the transition is
  discontinuous: the orbit disappears with a finite amplitude.
- Hence the two states coexist for all V < V_c: bistability. Which one is seen depends on
  history. Turning the drive speed up, the plate stick-slips until V_c, then slides. Turning
  it down from steady sliding, a step V1 → V2 makes the velocity undershoot to
  V2 − (V1 − V2) exp(−γ π/ω_d) (γ = b/2M, ω_d the damped frequency); the plate re-sticks only
  if that reaches zero. Small steps never re-stick, so on a slow down-sweep the model keeps
  sliding far below V_c — a hysteresis window reaching down to the speed where the steps
  become large enough to kick it back into stick-slip.
"""

from __future__ import annotations

import equinox as eqx
import numpy as np

from ._critical import critical_velocity
from ._exact import stick_slip_cycle
from ._params import Apparatus, FrictionParams


class SteadySlidingStability(eqx.Module):
    """Linear stability of steady sliding.

    Attributes:
        eigenvalues: the two eigenvalues λ of M ü + b u̇ + k u = 0, 1/s (complex).
        stable: every Re λ < 0 (true for b > 0).
        overshoot: exp(−γ π/ω_d), the fraction of a velocity step by which the plate
            undershoots (0 if overdamped).
    """

    eigenvalues: np.ndarray
    stable: bool
    overshoot: float


def steady_sliding_stability(
    params: FrictionParams, apparatus: Apparatus
) -> SteadySlidingStability:
    """Eigenvalues of steady sliding (saturated fluidization) for one apparatus.

    Args:
        params: friction law (only b enters: with θ = 1 the friction is F0 M g + b ẋ).
        apparatus: k and M.
    """
    gamma = float(params.b) / (2 * float(apparatus.M))
    omega0_sq = float(apparatus.k) / float(apparatus.M)
    disc = complex(gamma**2 - omega0_sq)
    root = np.sqrt(disc)
    eig = np.array([-gamma + root, -gamma - root])
    if gamma**2 < omega0_sq:
        omega_d = np.sqrt(omega0_sq - gamma**2)
        overshoot = float(np.exp(-gamma * np.pi / omega_d))
    else:
        overshoot = 0.0
    return SteadySlidingStability(
        eigenvalues=eig, stable=bool(np.all(eig.real < 0)), overshoot=overshoot
    )


class TransitionSummary(eqx.Module):
    """The transition at one (k, M).

    Attributes:
        Vc: critical drive speed, m/s.
        amplitude_at_Vc, period_at_Vc: the stick-slip cycle just below V_c (V = V_c(1 − 1e-6)).
        amplitude_slow: the amplitude at slow driving (V = 1e-3 V_c), for scale.
        jump: amplitude_at_Vc / amplitude_slow — the size of the discontinuity (0 would be a
            continuous transition).
        stability: :class:`SteadySlidingStability` of steady sliding.
    """

    Vc: float
    amplitude_at_Vc: float
    period_at_Vc: float
    amplitude_slow: float
    jump: float
    stability: SteadySlidingStability


def transition_summary(
    params: FrictionParams, k: float, M: float, g: float = 9.81
) -> TransitionSummary:
    """V_c and the size of the jump in amplitude there, for one spring and plate."""
    Vc = float(critical_velocity(params, k, M, g))
    near = stick_slip_cycle(params, Apparatus(k=k, M=M, V=Vc * (1 - 1e-6), g=g))
    slow = stick_slip_cycle(params, Apparatus(k=k, M=M, V=Vc * 1e-3, g=g))
    stability = steady_sliding_stability(params, Apparatus(k=k, M=M, V=Vc, g=g))
    amp = float(near.amplitude)
    return TransitionSummary(
        Vc=Vc,
        amplitude_at_Vc=amp,
        period_at_Vc=float(near.period),
        amplitude_slow=float(slow.amplitude),
        jump=amp / float(slow.amplitude),
        stability=stability,
    )


class DriveSweep(eqx.Module):
    """States followed along a drive-speed sweep.

    Attributes:
        V: drive speeds in sweep order, m/s.
        sliding: True where the plate slides steadily at that V, False where it stick-slips.
        amplitude, period: of the stick-slip cycle where the plate stick-slips (NaN where it
            slides).
    """

    V: np.ndarray
    sliding: np.ndarray
    amplitude: np.ndarray
    period: np.ndarray


def drive_speed_sweep(
    params: FrictionParams,
    k: float,
    M: float,
    V,
    *,
    start: str = "stick-slip",
    g: float = 9.81,
) -> DriveSweep:
    """Follow the state as an experimenter steps the drive speed through ``V``.

    Each step is held until the motion settles (quasi-static). From stick-slip, every slip
    starts from the same state, so the plate stick-slips at the new speed iff V < V_c.
    From steady sliding at V1, a step to V2 makes the velocity undershoot to
    V2 − (V1 − V2) · overshoot (exact for the saturated, linear friction of steady sliding);
    if that is ≤ 0 the plate re-sticks and then stick-slips (if V2 < V_c), otherwise it keeps
    sliding.

    Args:
        params: friction law.
        k, M, g: apparatus.
        V: drive speeds in the order they are visited (e.g. increasing, then decreasing).
        start: state at the first speed: "stick-slip" or "steady-sliding".

    Returns:
        A :class:`DriveSweep`.
    """
    if start not in ("stick-slip", "steady-sliding"):
        raise ValueError(f"start = {start!r}: expected 'stick-slip' or 'steady-sliding'")
    V = np.asarray(V, dtype=float)
    Vc = float(critical_velocity(params, k, M, g))
    overshoot = steady_sliding_stability(params, Apparatus(k=k, M=M, V=float(V[0]), g=g)).overshoot
    sliding = np.zeros(V.shape, bool)
    state_sliding = start == "steady-sliding" or V[0] >= Vc
    previous = V[0]
    for i, v in enumerate(V):
        if state_sliding and i > 0:
            undershoot = v - max(previous - v, 0.0) * overshoot
            if undershoot <= 0:
                state_sliding = False
        if not state_sliding and v >= Vc:
            state_sliding = True
        sliding[i] = state_sliding
        previous = v
    cycles = [
        stick_slip_cycle(params, Apparatus(k=k, M=M, V=float(v), g=g)) if not s else None
        for v, s in zip(V, sliding, strict=True)
    ]
    amplitude = np.array([np.nan if c is None else float(c.amplitude) for c in cycles])
    period = np.array([np.nan if c is None else float(c.period) for c in cycles])
    return DriveSweep(V=V, sliding=sliding, amplitude=amplitude, period=period)


def hysteresis_window(up: DriveSweep, down: DriveSweep) -> tuple[float, float] | None:
    """The drive-speed range where an up-sweep and a down-sweep end in different states.

    Returns:
        (V_low, V_high) in m/s — the lowest and highest speeds of the sweeps at which the
        states differ — or None if the two sweeps agree everywhere.
    """
    speeds = np.union1d(up.V, down.V)
    state_up = np.interp(speeds, np.sort(up.V), up.sliding[np.argsort(up.V)].astype(float)) > 0.5
    state_down = (
        np.interp(speeds, np.sort(down.V), down.sliding[np.argsort(down.V)].astype(float)) > 0.5
    )
    differ = speeds[state_up != state_down]
    if differ.size == 0:
        return None
    return float(differ.min()), float(differ.max())

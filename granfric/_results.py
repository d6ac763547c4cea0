"""Result types shared by the solvers: cycle observables and trajectories."""

from __future__ import annotations

import equinox as eqx
import jax
import numpy as np

#: Regime names, indexed by ``Cycle.regime_code``.
REGIMES = ("stick-slip", "oscillatory", "steady-sliding")
STICK_SLIP, OSCILLATORY, STEADY_SLIDING = 0, 1, 2

#: Status names, indexed by ``Cycle.status``.
STATUSES = ("ok", "invalid-input", "solver-failed", "undetermined")
OK, INVALID_INPUT, SOLVER_FAILED, UNDETERMINED = 0, 1, 2, 3

#: The floating-point observables of a :class:`Cycle`, in SI units.
OBSERVABLES = (
    "period",
    "amplitude",
    "dx_max",
    "dx_min",
    "v_max",
    "slip_duration",
    "stick_duration",
    "dx_steady",
)

#: The documented criterion separating oscillatory from ordinary stick-slip: the stick
#: lasts less than this fraction of the slip. Plate inertia then dominates: the motion is
#: an inertial oscillation interrupted by brief stops, rather than long loading phases
#: released by short slips.
OSCILLATORY_STICK_FRACTION = 1.0


class Cycle(eqx.Module):
    """Observables of the stick-slip limit cycle (SI units).

    Attributes:
        period: stick-slip period T, s.
        amplitude: peak-to-peak spring deflection over a cycle, δx_max − δx_min, m.
        dx_max, dx_min: largest and smallest spring deflection δx = V t − x over a cycle, m.
        v_max: peak slip velocity, m/s.
        slip_duration: time from slip onset to re-stick, s.
        stick_duration: time from re-stick to the next slip onset, s.
        dx_steady: deflection of steady sliding (F0 M g + b V)/k, m; defined in every regime.
        regime_code: index into ``REGIMES`` (0 stick-slip, 1 oscillatory, 2 steady sliding).
        status: index into ``STATUSES`` (0 ok). Fields that do not apply to the regime, or
            that could not be computed (status != 0), are NaN.

    Every field is a JAX array, so a ``Cycle`` passes through ``jax.vmap`` (each field then
    has the batch shape) and ``jax.grad`` (differentiate a field).
    """

    period: jax.Array
    amplitude: jax.Array
    dx_max: jax.Array
    dx_min: jax.Array
    v_max: jax.Array
    slip_duration: jax.Array
    stick_duration: jax.Array
    dx_steady: jax.Array
    regime_code: jax.Array
    status: jax.Array

    @property
    def regime(self):
        """Regime name(s): 'stick-slip', 'oscillatory' or 'steady-sliding' ('undetermined'
        or 'invalid-input' where the status says so). Needs concrete values (outside jit)."""
        codes = np.asarray(self.regime_code)
        status = np.asarray(self.status)
        names = np.where(
            status == OK,
            np.asarray(REGIMES, dtype=object)[np.clip(codes, 0, 2)],
            np.asarray(STATUSES, dtype=object)[np.clip(status, 0, 3)],
        )
        return str(names) if status.ndim == 0 else names

    @property
    def status_name(self):
        """Status name(s), see ``STATUSES``. Needs concrete values."""
        status = np.asarray(self.status)
        names = np.asarray(STATUSES, dtype=object)[np.clip(status, 0, 3)]
        return str(names) if status.ndim == 0 else names

    def as_dict(self) -> dict:
        """Plain-Python summary (one cycle, concrete values): NaN fields become ``None``."""
        out = {"regime": self.regime, "status": self.status_name}
        for name in OBSERVABLES:
            value = float(np.asarray(getattr(self, name)))
            out[name] = None if not np.isfinite(value) else value
        return out


class Trajectory(eqx.Module):
    """A simulated run sampled at requested times (SI units).

    Attributes:
        t: time, s (t = 0: spring relaxed, plate at rest).
        x: plate position, m.
        v: plate velocity ẋ, m/s.
        dx: spring deflection δx = V t − x, m.
        F: friction force on the plate, N (static friction k δx while stuck).
    """

    t: jax.Array
    x: jax.Array
    v: jax.Array
    dx: jax.Array
    F: jax.Array

"""Friction–velocity loop: the friction force F/(M g) against the plate velocity v.

Each data point's residual is the vector to the nearest point of the model loop, the closed
polyline of the slip branch (``length`` points from onset to re-stick) and the stick branch
(v = 0, from the re-stick force up to F_max = F0 + F1), in units (σ_v, σ_F) with
σ_v = σ_F · (v range / F range) of the data: two residual components per point.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from granfric._profiles import slip_branch_end

from ._base import PENALTY, TimeResolvedResidual


def loop_residuals(v_data, F_data, v_model, F_model, F_restick, F_max, sv, sF):
    """(Δv/σ_v, ΔF/σ_F) from each data point to the nearest point of the model loop."""
    vx = jnp.concatenate([v_model, jnp.zeros(2)]) / sv
    Fy = jnp.concatenate([F_model, jnp.stack([F_restick, F_max])]) / sF
    ax, ay, bx, by = vx[:-1], Fy[:-1], vx[1:], Fy[1:]
    px, py = v_data / sv, F_data / sF
    dx_, dy_ = bx - ax, by - ay
    seg2 = jnp.maximum(dx_ * dx_ + dy_ * dy_, 1e-300)
    t = jnp.clip(((px[:, None] - ax) * dx_ + (py[:, None] - ay) * dy_) / seg2, 0.0, 1.0)
    qx, qy = ax + t * dx_, ay + t * dy_
    ex, ey = px[:, None] - qx, py[:, None] - qy
    nearest = jnp.argmin(ex * ex + ey * ey, axis=1)
    rx = jnp.take_along_axis(ex, nearest[:, None], axis=1)[:, 0]
    ry = jnp.take_along_axis(ey, nearest[:, None], axis=1)[:, 0]
    return rx, ry


class FrictionLoop(TimeResolvedResidual):
    """``friction_velocity`` curves: the slip branch of the second slip, ``length`` points."""

    kinds = ("friction_velocity",)
    name = "friction_loop"
    #: Points of the model loop (slip branch) a residual is measured to, at least.
    min_length = 256

    def __init__(self, curves, indices, length):
        super().__init__(curves, indices, length)
        # v is measured in units that make the data's v range as wide, in σ units, as its
        # F range: σ_v = σ_F · (v range / F range).
        self.v_scale = np.ones(len(self.curves))
        for j, c in enumerate(self.curves):
            f_span = float(np.ptp(c.y)) or 1.0
            self.v_scale[j] = self.sigma[j, 0] * (float(np.ptp(c.x)) or 1.0) / f_span

    def model_times(self, params, cycles, nuisances, xs, g):
        onset, period, slip, _ = self._onset_and_cycle(params, cycles, g)
        frac = jnp.linspace(0.0, 1.0, self.length)
        return jnp.maximum((onset + period)[:, None] + slip[:, None] * frac[None, :], 0.0)

    def evaluate(self, params, cycles, nuisances, xs, trajectories, g):
        _, _, slip, finite = self._onset_and_cycle(params, cycles, g)
        a = jnp.asarray(self.trajectory_apparatus)
        k, M = a[:, 0], a[:, 1]
        # The last sample, at the re-stick itself, as its slip-side limit: evaluated there the
        # force is either side of its jump depending on rounding (granfric.slip_branch_end).
        v_model, F_model = slip_branch_end(
            params, slip, trajectories.v, trajectories.F / (M[:, None] * g)
        )
        restick = k * trajectories.dx[:, -1] / (M * g)
        ok = finite[:, None] & jnp.isfinite(v_model)
        x, y, mask = jnp.asarray(self.x), jnp.asarray(self.y), jnp.asarray(self.mask)
        F_max = params.F0 + params.F1
        rows_x, rows_y = [], []
        for j in range(len(self.curves)):
            okr = jnp.all(ok[j])
            rx, ry = loop_residuals(
                x[j],
                y[j],
                jnp.where(okr, v_model[j], 0.0),
                jnp.where(okr, F_model[j], 0.0),
                jnp.where(okr, restick[j], 0.0),
                F_max,
                self.v_scale[j],
                self.sigma[j, 0],
            )
            rows_x.append(jnp.where(okr & mask[j], rx, jnp.where(mask[j], PENALTY, 0.0)))
            rows_y.append(jnp.where(okr & mask[j], ry, 0.0))
        r = jnp.stack([jnp.stack(rows_x), jnp.stack(rows_y)], axis=1)  # (curves, 2, length)
        return dict(
            r=r,
            y_model=v_model,
            loop_F=F_model,
            restick=restick,
            period=cycles.period,
            slip_duration=cycles.slip_duration,
        )

    def curve_residuals(self, out, j):
        m = self.mask[j]
        r = np.hypot(out["r"][j, 0][m], out["r"][j, 1][m])
        return r, r * self.sigma[j][m]  # distance in F/(M g) units

    def model_curve(self, out, j, params):
        y_model, loop_F, restick = out["y_model"][j], out["loop_F"][j], out["restick"][j]
        return np.r_[y_model, 0.0, 0.0], np.r_[loop_F, restick, float(params.F0 + params.F1)]

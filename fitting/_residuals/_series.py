"""Time series: deflection, spring force, plate position and plate velocity against time.

The model is on its limit cycle: data time t maps to model time
t_m = t_onset + T + ((t − c) mod T), with c the data time of a model slip onset (nuisance
``t_offset``, in units of the start's period T). A position series also has an x offset x0
(nuisance ``x_offset``: the origin of x is arbitrary):
x_model = V(t − c + t_onset + T) − δx + x0.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ._base import Nuisance, TimeResolvedResidual

SERIES_KINDS = ("deflection_series", "force_series", "position_series", "velocity_series")


class TimeSeries(TimeResolvedResidual):
    """``*_series`` curves: model values at the data times, one trajectory per curve."""

    kinds = SERIES_KINDS
    name = "series"

    def __init__(self, curves, indices, length):
        super().__init__(curves, indices, length)
        self.kind_code = np.array([SERIES_KINDS.index(c.kind) for c in self.curves], int)
        self.nuisance_index = np.full((len(self.curves), 2), -1, int)
        for j, (c, i) in enumerate(zip(self.curves, self.indices, strict=True)):
            self.nuisance_index[j, 0] = len(self.nuisances)
            self.nuisances.append(Nuisance(i, "t_offset", float(c.x[0]), 1.0))
            if c.kind == "position_series":
                self.nuisance_index[j, 1] = len(self.nuisances)
                self.nuisances.append(
                    Nuisance(
                        i,
                        "x_offset",
                        0.0,
                        float(np.ptp(c.y)) or 1.0,
                        search="mean",
                        unit_from=None,
                        si_unit="m",
                    )
                )

    def model_times(self, params, cycles, nuisances, xs, g):
        onset, period, _, _ = self._onset_and_cycle(params, cycles, g)
        base = onset + period
        rel = xs - nuisances[:, 0:1]
        wrapped = rel - jnp.floor(rel / period[:, None]) * period[:, None]
        return jnp.maximum(base[:, None] + wrapped, 0.0)

    def evaluate(self, params, cycles, nuisances, xs, trajectories, g):
        onset, period, _, finite = self._onset_and_cycle(params, cycles, g)
        a = jnp.asarray(self.trajectory_apparatus)
        k, M, V = a[:, 0:1], a[:, 1:2], a[:, 2:3]
        rel = xs - nuisances[:, 0:1]
        position = V * (rel + (onset + period)[:, None]) - trajectories.dx + nuisances[:, 1:2]
        by_kind = jnp.stack(
            [trajectories.dx, k * trajectories.dx / (M * g), position, trajectories.v]
        )  # (kinds, curves, length), in SERIES_KINDS order
        code = jnp.asarray(self.kind_code)
        y_model = jnp.take_along_axis(by_kind, code[None, :, None], axis=0)[0]
        ok = finite[:, None] & jnp.isfinite(y_model)
        return dict(
            r=self._pointwise(y_model, ok),
            y_model=y_model,
            period=cycles.period,
            slip_duration=cycles.slip_duration,
        )

"""Slip velocity profile: the plate velocity ẋ(τ + τ0) of a slip against time τ since its
onset, τ0 a nuisance ``tau_offset`` (the digitised onset), in units of the start's slip
duration. The model slip is the second one (one period after the first onset the smoothed
model is on its limit cycle too); ẋ is zero before the onset.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ._base import Nuisance, TimeResolvedResidual


class SlipProfile(TimeResolvedResidual):
    """``slip_velocity`` curves: one trajectory per curve, from its second slip onset."""

    kinds = ("slip_velocity",)
    name = "slip_profile"

    def __init__(self, curves, indices, length):
        super().__init__(curves, indices, length)
        self.nuisance_index = np.full((len(self.curves), 1), -1, int)
        for j, i in enumerate(self.indices):
            self.nuisance_index[j, 0] = len(self.nuisances)
            self.nuisances.append(
                Nuisance(i, "tau_offset", 0.0, 1.0, search="window", unit_from="slip_duration")
            )

    def model_times(self, params, cycles, nuisances, xs, g):
        onset, period, _, _ = self._onset_and_cycle(params, cycles, g)
        return jnp.maximum((onset + period)[:, None] + xs + nuisances[:, 0:1], 0.0)

    def evaluate(self, params, cycles, nuisances, xs, trajectories, g):
        _, _, _, finite = self._onset_and_cycle(params, cycles, g)
        y_model = trajectories.v
        ok = finite[:, None] & jnp.isfinite(y_model)
        return dict(
            r=self._pointwise(y_model, ok),
            y_model=y_model,
            period=cycles.period,
            slip_duration=cycles.slip_duration,
        )

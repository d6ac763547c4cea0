"""Cycle observables against drive speed: the period T(V) and the amplitude
δx_max − δx_min of the stick-slip cycle, from the cycle solver at each point's V.
Default σ: 1 % of each |y| (these curves span decades)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ._base import PENALTY, AbstractResidual, default_sigma


class CycleCurves(AbstractResidual):
    """``period_vs_V`` and ``amplitude_vs_V`` curves: one cycle per data point."""

    kinds = ("period_vs_V", "amplitude_vs_V")
    name = "cycle_curves"

    def __init__(self, curves, indices, length):
        super().__init__(curves, indices, length)
        rows, curve_of, y, sigma, amp = [], [], [], [], []
        for j, c in enumerate(self.curves):
            sig = default_sigma(c, relative=True)
            for p in range(c.x.size):
                rows.append((c.k, c.M, c.x[p]))
                curve_of.append(j)
                y.append(c.y[p])
                sigma.append(sig[p])
                amp.append(c.kind == "amplitude_vs_V")
        self.cycle_apparatus = np.array(rows, float).reshape(len(rows), 3)
        self.curve_of = np.array(curve_of, int)
        self.y = np.array(y, float)
        self.sigma = np.array(sigma, float)
        self.is_amplitude = np.array(amp, bool)

    def evaluate(self, params, cycles, nuisances, xs, trajectories, g):
        model = jnp.where(jnp.asarray(self.is_amplitude), cycles.amplitude, cycles.period)
        y, sigma = jnp.asarray(self.y), jnp.asarray(self.sigma)
        ok = jnp.isfinite(model)
        safe = jnp.where(ok, model, y)
        nan = jnp.full(len(self.curves), jnp.nan)
        return dict(r=jnp.where(ok, (safe - y) / sigma, PENALTY), period=nan, slip_duration=nan)

    def curve_residuals(self, out, j):
        sel = self.curve_of == j
        r = out["r"][sel]
        return r, r * self.sigma[sel]

    def model_curve(self, out, j, params):
        sel = self.curve_of == j
        r = out["r"][sel]
        model = self.y[sel] + r * self.sigma[sel]
        model[np.abs(r) == PENALTY] = np.nan
        return self.curves[j].x, model

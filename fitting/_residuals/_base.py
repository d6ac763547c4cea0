"""The interface every residual family implements, and what the families share.

A family owns the curves of its kinds: it says which apparatus it needs the stick-slip
cycle of, which trajectories it needs (one per curve, at model times it computes from the
cycles and its nuisance parameters), and turns the model values into weighted residuals
r = (model − data)/σ. :class:`fitting.FitProblem` batches every family's requests into one
``jax.vmap`` of the cycle solver and one of the trajectory solver, so adding a family adds
no solver call. Definitions: docs/fitting.md.
"""

from __future__ import annotations

import abc
import dataclasses
from collections.abc import Sequence
from typing import Any, ClassVar

import jax.numpy as jnp
import numpy as np

#: Weighted residual given to a point the model cannot produce (steady sliding where the
#: data has a period; a failed solve): 10⁴ σ, finite, with zero gradient, and far above any
#: real misfit (a poor fit of a real recording is tens of σ off).
PENALTY = 1e4
#: Default σ when a curve states none: this fraction of the curve's y range, or, for
#: curves whose y spans decades (``relative`` σ), of each point's |y|.
DEFAULT_SIGMA_FRACTION = 0.01


def default_sigma(curve, relative: bool = False) -> np.ndarray:
    """Per-point σ of a curve (SI, y's unit): its stated sigma, else the documented default.

    The default is ``DEFAULT_SIGMA_FRACTION`` (1 %) of the y range (max − min) of the curve,
    or, with ``relative``, 1 % of each |y|. A default σ is a guess: the uncertainties are
    then scaled by the reduced χ² (see ``fitting._uncertainty``).
    """
    n = curve.x.size
    if curve.sigma is not None:
        return np.full(n, float(curve.sigma))
    if relative:
        return np.maximum(DEFAULT_SIGMA_FRACTION * np.abs(curve.y), 1e-300)
    span = float(np.ptp(curve.y)) or float(np.max(np.abs(curve.y))) or 1.0
    return np.full(n, DEFAULT_SIGMA_FRACTION * span)


def huber_residual(r, scale):
    """Square-root Huber residual: ½ r̃² equals the Huber loss ρ_c(r) of r, c = ``scale``.

    ρ_c(r) = r²/2 for |r| <= c and c(|r| − c/2) beyond, so r̃ = r inside and
    sign(r) √(c (2|r| − c)) outside: continuous with a continuous derivative, so a
    least-squares solver on r̃ minimises the Huber loss (the fixed point of iteratively
    reweighted least squares, with the weights folded into the residual).
    """
    a = jnp.abs(r)
    outer = jnp.sign(r) * jnp.sqrt(scale * jnp.maximum(2.0 * a - scale, scale))
    return jnp.where(a <= scale, r, outer)


@dataclasses.dataclass(frozen=True)
class Nuisance:
    """One nuisance parameter: value = ``start + unit * θ``.

    ``search`` says how :meth:`FitProblem.init_nuisances` starts it: ``"period"`` (a grid
    over one model period of its curve), ``"window"`` (a grid over ±30 % of ``unit``,
    centred on ``start``) or ``"mean"`` (an additive offset of y, set from the mean misfit;
    its curve is then scored by the variance of its residuals). ``unit_from`` names the
    cycle observable of its curve, at the start's parameters, that becomes ``unit``
    (``"period"``, ``"slip_duration"``), or is None for a fixed unit.

    The search scores candidates by interpolation, and so relies on what a period or window
    nuisance does to its curve's model values ``y_model`` (a time-resolved family's): a
    period nuisance c makes them a function of x − c, periodic in one model period up to a
    constant increment per period; a window nuisance τ0 makes them a function of x + τ0.
    A curve has at most one of the two.
    """

    curve: int  # index into the problem's curves
    name: str  # "t_offset" (s), "x_offset" (m) or "tau_offset" (s)
    start: float
    unit: float
    search: str = "period"
    unit_from: str | None = "period"
    si_unit: str = "s"


class AbstractResidual(abc.ABC):
    """One family of curve kinds: its layout (numpy) and its residuals (JAX).

    Args:
        curves: the problem's curves of this family's kinds, in dataset order.
        indices: their indices in the problem's curves.
        length: the common padded length of every trajectory (all families' trajectories
            are solved in one ``jax.vmap``).

    Subclasses set ``kinds`` and fill, in ``__init__``:

    - ``cycle_apparatus``: (n, 3) array of (k, M, V) whose cycle the family needs;
    - ``trajectory_apparatus``: (m, 3) array, one row per trajectory (m may be 0);
    - ``xs``: (m, length) model-time inputs at the data (padded), or (0, length);
    - ``nuisance_index``: (number of curves, slots) local nuisance numbers, −1 for none;
      ``nuisances``: the family's :class:`Nuisance` list (local numbering).
    """

    #: Curve kinds this family fits.
    kinds: ClassVar[tuple[str, ...]] = ()
    #: Key of the family's block in :meth:`FitProblem.evaluate`.
    name: ClassVar[str] = ""
    #: Whether the family needs trajectories (then its curves set the common length).
    has_trajectories: ClassVar[bool] = False
    #: The fewest trajectory points the family needs (the common length is at least this).
    min_length: ClassVar[int] = 0

    def __init__(self, curves: Sequence[Any], indices: Sequence[int], length: int):
        self.curves = tuple(curves)
        self.indices = tuple(indices)
        self.length = length
        self.cycle_apparatus = np.zeros((0, 3))
        self.trajectory_apparatus = np.zeros((0, 3))
        self.xs = np.zeros((0, length))
        self.nuisances: list[Nuisance] = []
        self.nuisance_index = np.full((len(self.curves), 1), -1, int)

    # ------------------------------------------------------------------ JAX side
    def model_times(self, params, cycles, nuisances, xs, g):
        """Model times (m, length) of the family's trajectories; none by default.

        Args:
            params: the friction parameters at θ.
            cycles: the cycles of ``cycle_apparatus``, in order (a batched ``Cycle``).
            nuisances: (number of curves, slots) nuisance values, 0 in empty slots.
            xs: (m, length) the x at which model values are wanted.
            g: gravity, m/s².
        """
        return jnp.zeros((0, self.length))

    @abc.abstractmethod
    def evaluate(self, params, cycles, nuisances, xs, trajectories, g) -> dict:
        """Weighted residuals and model values (JAX arrays).

        Returns a dict with at least ``"r"``: the residual block (any shape; flattened into
        the problem's residual vector; 0 at padding; ``PENALTY`` where the model fails),
        and ``"period"``, ``"slip_duration"``: one value per curve (the cycle at the curve's
        own apparatus, NaN where it has none). ``trajectories`` holds the family's rows of
        the trajectory batch solved at :meth:`model_times`.
        """

    # ------------------------------------------------------------------ numpy side
    @abc.abstractmethod
    def curve_residuals(self, out: dict, j: int) -> tuple[np.ndarray, np.ndarray]:
        """(weighted residual, residual in y's SI unit) per data point of curve ``j``,
        from the numpy ``out`` of :meth:`evaluate`."""

    def plot_xs(self, j: int) -> np.ndarray:
        """``xs`` with curve ``j``'s row on an even grid over its data x (for plotting)."""
        return self.xs

    @abc.abstractmethod
    def model_curve(self, out: dict, j: int, params) -> tuple[np.ndarray, np.ndarray]:
        """(x, y) of the model for curve ``j``, SI, from ``out`` evaluated at ``plot_xs(j)``;
        ``params`` are the friction parameters as floats."""


class TimeResolvedResidual(AbstractResidual):
    """A family with one trajectory per curve at the curve's own apparatus, its data padded
    to ``length``: time series, slip profiles and friction loops."""

    has_trajectories = True

    def __init__(self, curves, indices, length):
        super().__init__(curves, indices, length)
        n, L = len(self.curves), length
        app = np.array([(c.k, c.M, c.V) for c in self.curves], float).reshape(n, 3)
        self.cycle_apparatus = app
        self.trajectory_apparatus = app
        self.x = np.zeros((n, L))
        self.y = np.zeros((n, L))
        self.sigma = np.ones((n, L))
        self.mask = np.zeros((n, L), bool)
        for j, c in enumerate(self.curves):
            m = c.x.size
            self.x[j, :m] = c.x
            self.x[j, m:] = c.x[-1]
            self.y[j, :m] = c.y
            self.sigma[j, :m] = default_sigma(c)
            self.mask[j, :m] = True
        self.xs = self.x.copy()

    def _onset_and_cycle(self, params, cycles, g):
        """(first slip onset, period, slip duration, finite) at each curve's apparatus;
        period and slip duration are 1 where the model does not stick-slip."""
        import granfric as gf

        a = jnp.asarray(self.trajectory_apparatus)
        apps = gf.Apparatus(k=a[:, 0], M=a[:, 1], V=a[:, 2], g=jnp.full(a.shape[0], g))
        onset = gf.first_slip_onset(params, apps)
        finite = jnp.isfinite(cycles.period)
        period = jnp.where(finite, cycles.period, 1.0)
        slip = jnp.where(finite, cycles.slip_duration, 1.0)
        return onset, period, slip, finite

    def plot_xs(self, j):
        xs = self.xs.copy()
        c = self.curves[j]
        xs[j] = np.linspace(c.x.min(), c.x.max(), self.length)
        return xs

    def _pointwise(self, y_model, ok):
        """(model − data)/σ at the data, ``PENALTY`` where the model fails, 0 at padding."""
        y, sigma, mask = jnp.asarray(self.y), jnp.asarray(self.sigma), jnp.asarray(self.mask)
        safe = jnp.where(ok, y_model, y)
        r = jnp.where(ok, (safe - y) / sigma, PENALTY)
        return jnp.where(mask, r, 0.0)

    def curve_residuals(self, out, j):
        m = self.mask[j]
        r = out["r"][j][m]
        return r, r * self.sigma[j][m]

    def model_curve(self, out, j, params):
        return self.plot_xs(j)[j], out["y_model"][j]

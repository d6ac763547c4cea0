"""Friction parameters and apparatus: immutable pytrees checked at construction."""

from __future__ import annotations

from typing import ClassVar, Final

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

# The paper's fitted values (Furukawa & Hayakawa, text after Eq. (6)).
PAPER_ALPHA: Final = 146.99  # 1/s
PAPER_B: Final = 0.392  # kg/s
PAPER_F0: Final = 0.44  # units of M g
PAPER_F1: Final = 0.22  # units of M g
PAPER_N: Final = 2.0

STANDARD_GRAVITY: Final = 9.81  # m/s^2, the value the paper's numbers assume


def _as_float_array(x):
    return jnp.asarray(x, dtype=jnp.result_type(float))


def _as_option_array(x):
    """A numerical setting (tolerance, smoothing scale) as an array, so that
    ``eqx.filter_jit`` traces it instead of compiling once per value. A Python number
    becomes a numpy scalar, not a device array: options are made on every solver call,
    and a device transfer there and back (for the check) costs tens of microseconds; JAX
    arrays and tracers are kept as they are."""
    return x if isinstance(x, jax.Array) else np.asarray(x, dtype=float)


def _check_field(cls_name: str, name: str, value, unit: str, rule: str) -> None:
    """Raise ValueError naming the field, its value and unit if a concrete value is invalid
    (``cls_name`` empty: the value is a function's keyword argument, named alone).

    Tracers (inside jit/vmap/grad) are not checked here: those paths check in-graph and
    report through a status code instead (see ``Cycle.status``).
    """
    if isinstance(value, jax.core.Tracer):
        return
    arr = np.asarray(value, dtype=float)
    finite = np.isfinite(arr)
    if rule == ">0":
        ok = finite & (arr > 0)
        expected = "a finite value > 0"
    elif rule == ">=0":
        ok = finite & (arr >= 0)
        expected = "a finite value >= 0"
    else:  # pragma: no cover - programming error
        raise AssertionError(rule)
    if not np.all(ok):
        bad_index = np.argwhere(~ok)[0]
        bad = arr[tuple(bad_index)] if arr.ndim else arr.item()
        where = f"[{', '.join(map(str, bad_index))}]" if arr.ndim else ""
        unit_txt = f" {unit}" if unit else ""
        label = f"{cls_name}.{name}" if cls_name else name  # no class: a keyword argument
        raise ValueError(
            f"{label}{where} = {float(bad)!r}{unit_txt} is invalid: "
            f"expected {expected} ({unit or 'dimensionless'})"
        )


class FrictionParams(eqx.Module):
    """Parameters of the Furukawa–Hayakawa friction law.

    While the plate slides (``ẋ > 0``) the friction force is

        F_d = M g [F0 + F1 (1 - θ(τ))] + b ẋ,    θ(τ) = 1 - exp(-(α τ)^n),

    with τ the time since the current slip began; while it is stuck the static friction
    balances the spring up to ``F_max = (F0 + F1) M g``.

    Args:
        alpha: fluidization rate α, 1/s (> 0).
        b: viscous coefficient b, kg/s (>= 0).
        F0: saturated (fully fluidized) friction, in units of the plate weight M g (>= 0).
        F1: friction lost by fluidization, in units of M g (>= 0).
        n: Avrami exponent (> 0); the paper's 2-D growth from latent nuclei gives n = 2.

    Any field may be an array (a batch of parameter sets) or a JAX tracer (inside
    ``jax.vmap``/``jax.grad``). Concrete values are checked here; change a field with
    ``eqx.tree_at`` or ``dataclasses.replace``.

    References:
        A. Furukawa and H. Hayakawa, "A Simple Model for Sheared Granular Layers", Eqs. (1)–(3).
    """

    alpha: jax.Array = eqx.field(converter=_as_float_array)
    b: jax.Array = eqx.field(converter=_as_float_array)
    F0: jax.Array = eqx.field(converter=_as_float_array)
    F1: jax.Array = eqx.field(converter=_as_float_array)
    n: jax.Array = eqx.field(converter=_as_float_array, default=PAPER_N)

    UNITS: ClassVar[dict[str, str]] = {"alpha": "1/s", "b": "kg/s", "F0": "Mg", "F1": "Mg", "n": ""}
    _RULES: ClassVar[dict[str, str]] = {
        "alpha": ">0",
        "b": ">=0",
        "F0": ">=0",
        "F1": ">=0",
        "n": ">0",
    }

    def __check_init__(self):
        for name, rule in self._RULES.items():
            _check_field("FrictionParams", name, getattr(self, name), self.UNITS[name], rule)
        total = self.F0 + self.F1
        if not isinstance(total, jax.core.Tracer) and np.any(np.asarray(total) <= 0):
            raise ValueError(
                f"FrictionParams.F0 + F1 = {float(np.min(np.asarray(total)))!r} Mg is invalid: "
                "expected a maximum static friction F0 + F1 > 0 (Mg)"
            )

    @classmethod
    def paper(cls) -> FrictionParams:
        """The paper's values: α = 146.99 1/s, b = 0.392 kg/s, F0 = 0.44, F1 = 0.22 (M g), n = 2."""
        return cls(alpha=PAPER_ALPHA, b=PAPER_B, F0=PAPER_F0, F1=PAPER_F1, n=PAPER_N)

    @property
    def F_max(self) -> jax.Array:
        """Maximum static friction F0 + F1, in units of M g."""
        return self.F0 + self.F1


class Apparatus(eqx.Module):
    """The spring-slider apparatus: a plate of mass M pulled through a spring k at speed V.

    Args:
        k: spring constant, N/m (> 0).
        M: plate mass, kg (> 0).
        V: drive speed of the spring's far end, m/s (> 0).
        g: gravitational acceleration, m/s² (> 0); F0 and F1 are in units of M g.
    """

    k: jax.Array = eqx.field(converter=_as_float_array)
    M: jax.Array = eqx.field(converter=_as_float_array)
    V: jax.Array = eqx.field(converter=_as_float_array)
    g: jax.Array = eqx.field(converter=_as_float_array, default=STANDARD_GRAVITY)

    UNITS: ClassVar[dict[str, str]] = {"k": "N/m", "M": "kg", "V": "m/s", "g": "m/s^2"}

    def __check_init__(self):
        for name in ("k", "M", "V", "g"):
            _check_field("Apparatus", name, getattr(self, name), self.UNITS[name], ">0")

    @classmethod
    def paper_fig2(cls) -> Apparatus:
        """The paper's Figs 2 and 4 (Nasuno et al. Fig 3).

        k = 134.7 N/m, M = 10.9 g, V = 113.33 µm/s.
        """
        return cls(k=134.7, M=0.0109, V=113.33e-6)

    @classmethod
    def paper_fig5(cls, V: float) -> Apparatus:
        """The paper's Fig 5 (Nasuno et al. Fig 7): k = 1077 N/m, M = 10.9 g, at drive speed V."""
        return cls(k=1077.0, M=0.0109, V=V)

    @property
    def natural_frequency(self) -> jax.Array:
        """ω0 = √(k/M), rad/s: the inverse of the paper's time unit."""
        return jnp.sqrt(self.k / self.M)


def in_graph_valid(params: FrictionParams, apparatus: Apparatus) -> jax.Array:
    """Elementwise validity of (possibly traced) inputs, for the status code under vmap."""
    pos = [params.alpha, params.n, apparatus.k, apparatus.M, apparatus.V, apparatus.g]
    nonneg = [params.b, params.F0, params.F1]
    ok = jnp.asarray(True)
    for x in pos:
        ok = ok & jnp.isfinite(x) & (x > 0)
    for x in nonneg:
        ok = ok & jnp.isfinite(x) & (x >= 0)
    # A slip needs something to overcome: F_max > 0.
    ok = ok & (params.F0 + params.F1 > 0)
    return ok


def paper_params_dict() -> dict[str, float]:
    """The paper's friction parameters as plain floats (for CLIs and reports)."""
    return {"alpha": PAPER_ALPHA, "b": PAPER_B, "F0": PAPER_F0, "F1": PAPER_F1, "n": PAPER_N}

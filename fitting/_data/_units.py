"""Units and curve kinds of the dataset format (docs/dataset-format.md).

Only the handful of units that published stick-slip figures use are known; a unit is a
name, the physical dimension it measures and the factor that takes it to SI. Keeping the
table closed (no prefixes parsed on the fly) means a typo such as ``"mms"`` is an error
instead of a silent factor of a thousand.
"""

from __future__ import annotations

from types import MappingProxyType
from typing import NamedTuple

TIME = "time"
LENGTH = "length"
VELOCITY = "velocity"
DIMENSIONLESS = "dimensionless"

#: SI unit in which the loader returns each dimension.
SI_UNIT = MappingProxyType({TIME: "s", LENGTH: "m", VELOCITY: "m/s", DIMENSIONLESS: "1"})


class Unit(NamedTuple):
    """A unit the dataset format accepts: its dimension and the factor to SI."""

    dimension: str
    to_si: float


UNITS = MappingProxyType(
    {
        "s": Unit(TIME, 1.0),
        "ms": Unit(TIME, 1e-3),
        "us": Unit(TIME, 1e-6),
        "m": Unit(LENGTH, 1.0),
        "mm": Unit(LENGTH, 1e-3),
        "um": Unit(LENGTH, 1e-6),
        "m/s": Unit(VELOCITY, 1.0),
        "mm/s": Unit(VELOCITY, 1e-3),
        "um/s": Unit(VELOCITY, 1e-6),
        "1": Unit(DIMENSIONLESS, 1.0),
    }
)


class CurveKind(NamedTuple):
    """What a curve of one kind holds: dimensions of its x and y columns, and a sentence."""

    x_dimension: str
    y_dimension: str
    description: str


CURVE_KINDS = MappingProxyType(
    {
        "deflection_series": CurveKind(TIME, LENGTH, "spring deflection dx = V t - x against time"),
        "force_series": CurveKind(
            TIME, DIMENSIONLESS, "spring force over plate weight, k dx / (M g), against time"
        ),
        "position_series": CurveKind(TIME, LENGTH, "plate position x against time"),
        "velocity_series": CurveKind(TIME, VELOCITY, "plate velocity dx/dt against time"),
        "slip_velocity": CurveKind(
            TIME, VELOCITY, "plate velocity during one slip event against time since slip onset"
        ),
        "friction_velocity": CurveKind(
            VELOCITY, DIMENSIONLESS, "friction force over plate weight, F / (M g), against velocity"
        ),
        "period_vs_V": CurveKind(VELOCITY, TIME, "stick-slip period against drive speed V"),
        "amplitude_vs_V": CurveKind(
            VELOCITY, LENGTH, "peak-to-peak amplitude of the deflection dx against drive speed V"
        ),
    }
)

#: Kinds whose x column is the drive speed itself, so a curve has no single V.
KINDS_WITHOUT_V = frozenset({"period_vs_V", "amplitude_vs_V"})

#: Kinds whose x need not increase: the friction-velocity loop is multivalued.
KINDS_WITH_UNORDERED_X = frozenset({"friction_velocity"})


def units_of(dimension: str) -> tuple[str, ...]:
    """Names of the known units that measure ``dimension``."""
    return tuple(name for name, unit in UNITS.items() if unit.dimension == dimension)

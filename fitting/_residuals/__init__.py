"""Residual families, one module per curve family behind one interface (``_base``).

``FAMILIES`` is the registry :class:`fitting.FitProblem` composes: a new curve kind is a new
module with an :class:`AbstractResidual` subclass and one line here.
"""

from ._base import DEFAULT_SIGMA_FRACTION as DEFAULT_SIGMA_FRACTION
from ._base import PENALTY as PENALTY
from ._base import AbstractResidual as AbstractResidual
from ._base import Nuisance as Nuisance
from ._base import default_sigma as default_sigma
from ._base import huber_residual as huber_residual
from ._cycle_curves import CycleCurves
from ._friction_loop import FrictionLoop
from ._series import TimeSeries
from ._slip_profile import SlipProfile

#: The residual families, in the order their blocks appear in the residual vector.
FAMILIES: tuple[type[AbstractResidual], ...] = (
    CycleCurves,
    TimeSeries,
    SlipProfile,
    FrictionLoop,
)

#: Curve kind -> the family that fits it.
FAMILY_OF_KIND: dict[str, type[AbstractResidual]] = {
    kind: family for family in FAMILIES for kind in family.kinds
}

"""The residual registry: every curve kind the dataset format accepts has one family."""

from fitting import CURVE_KINDS
from fitting._residuals import FAMILIES, FAMILY_OF_KIND, AbstractResidual


def test_every_curve_kind_has_exactly_one_residual_family():
    claimed = [kind for family in FAMILIES for kind in family.kinds]
    assert sorted(claimed) == sorted(set(claimed)), "a kind is claimed by two families"
    assert set(FAMILY_OF_KIND) == set(CURVE_KINDS)
    assert all(issubclass(family, AbstractResidual) for family in FAMILIES)
    assert len({family.name for family in FAMILIES}) == len(FAMILIES)

"""Fitting layer of granfric: measured curves in, model parameters out.

The data half lives here: the dataset format (``docs/dataset-format.md``), its loader and
the WebPlotDigitizer importer; they do not import the model, so data can be checked and
imported without JAX. The fit half (``fit``, ``FitProblem``, ``FitResult``;
docs/fitting.md) imports granfric and JAX, lazily, on first use of those names; so does posterior
sampling (``sample_posterior``, NUTS by blackjax, diagnostics by ArviZ).
"""

from ._dataset import Curve as Curve
from ._dataset import Dataset as Dataset
from ._dataset import DatasetError as DatasetError
from ._dataset import dataset_hash as dataset_hash
from ._dataset import load_dataset as load_dataset
from ._dataset import read_xy as read_xy
from ._units import CURVE_KINDS as CURVE_KINDS
from ._units import UNITS as UNITS
from ._units import CurveKind as CurveKind
from ._units import Unit as Unit
from ._wpd import import_wpd as import_wpd

_FIT_NAMES = {
    "fit": "._fit",
    "FitResult": "._fit",
    "FitProblem": "._model",
    "gauss_newton": "._uncertainty",
    "make_synthetic": "._synthetic",
    "sample_posterior": "._posterior",
    "PosteriorResult": "._posterior",
    "PosteriorWarning": "._posterior",
    "Prior": "._posterior",
    "write_posterior": "._posterior",
}


def __getattr__(name):
    if name in _FIT_NAMES:
        import importlib

        return getattr(importlib.import_module(_FIT_NAMES[name], __name__), name)
    raise AttributeError(f"module 'fitting' has no attribute {name!r}")

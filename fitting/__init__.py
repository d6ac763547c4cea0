"""Fitting layer of granfric: measured curves in, model parameters out.

The data half lives here: the dataset format (``docs/dataset-format.md``), its loader and
the WebPlotDigitizer importer, and the slip-event catalogue of recordings
(``catalogue_events``, docs/events.md); they do not import the model, so data can be
checked, imported and catalogued without JAX. The fit half (``fit``, ``FitProblem``,
``FitResult``; docs/fitting.md) imports granfric and JAX, lazily, on first use of those
names.
"""

from ._dataset import Curve as Curve
from ._dataset import Dataset as Dataset
from ._dataset import DatasetError as DatasetError
from ._dataset import dataset_hash as dataset_hash
from ._dataset import load_dataset as load_dataset
from ._dataset import read_xy as read_xy
from ._recordings._catalogue import EventCatalogue as EventCatalogue
from ._recordings._catalogue import RecordingError as RecordingError
from ._recordings._catalogue import catalogue_events as catalogue_events
from ._units import CURVE_KINDS as CURVE_KINDS
from ._units import UNITS as UNITS
from ._units import CurveKind as CurveKind
from ._units import Unit as Unit
from ._wpd import import_wpd as import_wpd

_FIT_NAMES = {
    "fit": "._fit",
    "fit_events": "._event_fit",
    "EventFitResult": "._event_fit",
    "EventProblem": "._event_fit",
    "FitResult": "._fit",
    "FitProblem": "._model",
    "gauss_newton": "._uncertainty",
    "make_synthetic": "._synthetic",
}


def __getattr__(name):
    if name in _FIT_NAMES:
        import importlib

        return getattr(importlib.import_module(_FIT_NAMES[name], __name__), name)
    raise AttributeError(f"module 'fitting' has no attribute {name!r}")

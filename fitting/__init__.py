"""Fitting layer of granfric: measured curves in, model parameters out (docs/architecture.md).

The data half (``fitting._data``): the dataset format (``docs/dataset-format.md``), its
loader and the WebPlotDigitizer importer. Reading a dataset does not import the model, so
data can be checked without JAX; writing one (the importer) loads the model package's
atomic writer, and with it JAX. The fit half (``fit``, ``FitProblem``, ``FitResult``;
docs/fitting.md) imports granfric and JAX, lazily, on first use of those names. The
slip-event catalogue of recordings (``catalogue_events``, docs/events.md) is numpy only too.
Posterior sampling (``sample_posterior``: NUTS by blackjax, diagnostics by ArviZ) and the
event-conditioned fit (``fit_events``) load lazily like the fit.
"""

from ._data import CURVE_KINDS as CURVE_KINDS
from ._data import UNITS as UNITS
from ._data import Curve as Curve
from ._data import CurveKind as CurveKind
from ._data import Dataset as Dataset
from ._data import DatasetError as DatasetError
from ._data import Unit as Unit
from ._data import dataset_hash as dataset_hash
from ._data import import_wpd as import_wpd
from ._data import load_dataset as load_dataset
from ._data import make_synthetic as make_synthetic
from ._data import read_xy as read_xy
from ._recordings._catalogue import EventCatalogue as EventCatalogue
from ._recordings._catalogue import RecordingError as RecordingError
from ._recordings._catalogue import catalogue_events as catalogue_events

_FIT_NAMES = {
    "fit": "._optimise",
    "FitResult": "._optimise",
    "FitProblem": "._problem",
    "fit_events": "._event_fit",
    "EventFitResult": "._event_fit",
    "EventProblem": "._event_fit",
    "dataset_recordings": "._event_fit",
    "plot_event_fit": "._event_fit",
    "gauss_newton": "._uncertainty",
    "sample_posterior": "._posterior",
    "PosteriorResult": "._posterior",
    "PosteriorWarning": "._posterior",
    "Prior": "._posterior",
    "write_posterior": "._posterior",
    "sample_event_posterior": "._event_posterior",
}


def __getattr__(name):
    if name in _FIT_NAMES:
        import importlib

        return getattr(importlib.import_module(_FIT_NAMES[name], __name__), name)
    raise AttributeError(f"module 'fitting' has no attribute {name!r}")

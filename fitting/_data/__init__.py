"""Dataset input: the dataset format and its loader, physical units, the WebPlotDigitizer
importer and the synthetic dataset maker.

Reading a dataset needs only numpy (no JAX, no model): ``load_dataset`` can check data on
a machine without the model's stack. Writing one (``import_wpd``, ``make_synthetic``) goes
through the project's one atomic writer, ``granfric._io``, imported when a file is written.
"""

from ._dataset import Curve as Curve
from ._dataset import Dataset as Dataset
from ._dataset import DatasetError as DatasetError
from ._dataset import dataset_hash as dataset_hash
from ._dataset import load_dataset as load_dataset
from ._dataset import read_xy as read_xy
from ._synthetic import SEED as SEED
from ._synthetic import make_synthetic as make_synthetic
from ._units import CURVE_KINDS as CURVE_KINDS
from ._units import KINDS_WITHOUT_V as KINDS_WITHOUT_V
from ._units import SI_UNIT as SI_UNIT
from ._units import UNITS as UNITS
from ._units import CurveKind as CurveKind
from ._units import Unit as Unit
from ._wpd import import_wpd as import_wpd

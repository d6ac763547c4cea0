"""granfric: differentiable stick-slip friction of sheared granular layers.

The Furukawa–Hayakawa model: a plate of mass M on a granular layer, pulled through a spring
k driven at speed V, with a friction that weakens as the layer fluidizes,
θ(τ) = 1 − exp(−(α τ)^n). Two solvers: an exact event-driven one and a smoothed diffrax
ODE; both are JAX-differentiable and vmappable.

Importing granfric enables JAX's float64 mode (``jax_enable_x64``): every result a user sees
is double precision. Set the environment variable ``GRANFRIC_NO_X64=1`` before import to
leave JAX's setting alone. Importing granfric changes no other JAX setting; in particular
the on-disk compilation cache is on only after :func:`enable_compilation_cache` (which the
``granfric`` command line calls at start-up).
"""

import importlib.metadata as _metadata
import os as _os

import jax as _jax

if _os.environ.get("GRANFRIC_NO_X64", "") not in ("1", "true", "yes"):
    _jax.config.update("jax_enable_x64", True)

from ._cache import enable_compilation_cache as enable_compilation_cache
from ._compile import configure_xla_cpu as configure_xla_cpu
from ._critical import critical_velocity as critical_velocity
from ._dimensionless import Dimensionless as Dimensionless
from ._dimensionless import force_scale as force_scale
from ._dimensionless import from_dimensionless as from_dimensionless
from ._dimensionless import length_scale as length_scale
from ._dimensionless import time_scale as time_scale
from ._dimensionless import to_dimensionless as to_dimensionless
from ._dimensionless import velocity_scale as velocity_scale
from ._exact import simulate_exact as simulate_exact
from ._exact import stick_slip_cycle as stick_slip_cycle
from ._friction import dynamic_friction as dynamic_friction
from ._friction import fluidization as fluidization
from ._paper_figures import early_slip_asymptote as early_slip_asymptote
from ._paper_figures import figure_2 as figure_2
from ._paper_figures import figure_3 as figure_3
from ._paper_figures import figure_4 as figure_4
from ._paper_figures import figure_5 as figure_5
from ._params import Apparatus as Apparatus
from ._params import FrictionParams as FrictionParams
from ._plotting import critical_velocities as critical_velocities
from ._plotting import plot_phase_diagram as plot_phase_diagram
from ._plotting import plot_transition_curves as plot_transition_curves
from ._plotting import save_figure as save_figure
from ._profiles import FrictionLoop as FrictionLoop
from ._profiles import first_slip_onset as first_slip_onset
from ._profiles import friction_velocity_loop as friction_velocity_loop
from ._profiles import slip_velocity_profile as slip_velocity_profile
from ._random_threshold import EVENT_STATUSES as EVENT_STATUSES
from ._random_threshold import SlipEvents as SlipEvents
from ._random_threshold import draw_thresholds as draw_thresholds
from ._random_threshold import random_threshold_slips as random_threshold_slips
from ._random_threshold import sample_recording as sample_recording
from ._random_threshold import slips_from_thresholds as slips_from_thresholds
from ._random_threshold import threshold_slip_force as threshold_slip_force
from ._results import REGIMES as REGIMES
from ._results import STATUSES as STATUSES
from ._results import Cycle as Cycle
from ._results import Trajectory as Trajectory
from ._smooth import DEFAULT_RELAXATION as DEFAULT_RELAXATION
from ._smooth import DEFAULT_SMOOTHING as DEFAULT_SMOOTHING
from ._smooth import simulate_smooth as simulate_smooth
from ._smooth import smooth_cycle as smooth_cycle
from ._sweep import sweep as sweep
from ._transition import DriveSweep as DriveSweep
from ._transition import SteadySlidingStability as SteadySlidingStability
from ._transition import TransitionSummary as TransitionSummary
from ._transition import drive_speed_sweep as drive_speed_sweep
from ._transition import hysteresis_window as hysteresis_window
from ._transition import steady_sliding_stability as steady_sliding_stability
from ._transition import transition_summary as transition_summary

try:
    __version__ = _metadata.version("granfric")
except _metadata.PackageNotFoundError:  # running from a source tree without installing
    __version__ = "0+unknown"

"""The three optimisers and multi-start reach the same minimum on the same problem."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import fitting
from fitting import FitProblem

# Its module-scoped fixtures are costly: every test of the module runs on one xdist worker
# (--dist loadgroup), so they are computed once, not once per worker.
pytestmark = pytest.mark.xdist_group("test_fit_optimizers")

DATA = Path(__file__).resolve().parent.parent / "data" / "synthetic"


@pytest.fixture(scope="module")
def setup():
    ds = fitting.load_dataset(DATA)
    keep = [c for c in ds.curves if c.kind in ("slip_velocity", "friction_velocity")]
    ds = dataclasses.replace(ds, curves=tuple(keep))
    free = ("alpha", "b", "F0", "F1")
    problem = FitProblem(ds, free, None, method="exact")
    reference = fitting.fit(ds, free, problem=problem)
    return ds, free, problem, reference


@pytest.mark.parametrize("optimizer", ["optimistix-lm", "adam-lbfgs"])
def test_optimizer_reaches_the_lm_minimum(setup, optimizer):
    ds, free, problem, reference = setup
    result = fitting.fit(ds, free, optimizer=optimizer, problem=problem, max_steps=300)
    assert result.settings["optimizer"] == optimizer
    for name in free:
        # Well inside one standard error of the Levenberg-Marquardt result.
        diff = abs(result.params[name] - reference.params[name])
        assert diff < 0.2 * reference.stderr[name], name
    assert result.loss <= reference.loss * (1 + 1e-3)


def test_multistart_keeps_the_best_start(setup):
    ds, free, problem, reference = setup
    # start 0 is the reference's own start, so one perturbed start more is the check
    result = fitting.fit(ds, free, starts=2, seed=1, problem=problem)
    assert result.settings["starts"] == 2
    assert result.loss <= reference.loss * (1 + 1e-9)
    np.testing.assert_allclose(
        [result.params[n] for n in free], [reference.params[n] for n in free], rtol=1e-4
    )

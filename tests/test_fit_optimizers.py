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


# How close each optimiser's minimum comes to Levenberg-Marquardt's, in its standard errors:
# at most 5.6e-6 (optimistix-lm) and 1.1e-5 (adam-lbfgs, whose gradient criterion stops
# earlier) measured here, 100x less without the compilation cache (LM's own last steps move
# with the rounding); the loss within 2e-13 relative of LM's for both.
AGREEMENT = {"optimistix-lm": 5e-5, "adam-lbfgs": 1e-4}


@pytest.mark.parametrize("optimizer", ["optimistix-lm", "adam-lbfgs"])
def test_optimizer_reaches_the_lm_minimum(setup, optimizer):
    ds, free, problem, reference = setup
    result = fitting.fit(ds, free, optimizer=optimizer, problem=problem, max_steps=300)
    assert result.settings["optimizer"] == optimizer
    assert result.converged
    for name in free:
        diff = abs(result.params[name] - reference.params[name])
        assert diff < AGREEMENT[optimizer] * reference.stderr[name], (name, diff)
    assert result.loss <= reference.loss * (1 + 1e-12)
    # No bound on optimistix's step count: near the minimum its trust region rejects steps
    # until one lowers the loss by more than the model's rounding (about 2e-13 of it), so
    # the count follows the rounding, not the method. Measured from this start and 7
    # nearby ones: 6-32 steps, of which 6-7 accepted, whether optimistix linearizes through
    # the model's own Jacobian (FitProblem.residual_function_with_jacobian) or the plain
    # residual function (4 of those starts: 6-30 steps, 6 accepted), and whether the
    # model's points are vmapped or solved one after another.


def test_the_model_jacobian_equals_central_differences_of_its_residuals(setup):
    """The fit model's forward-mode Jacobian (``FitProblem.value_and_jacobian``: the J of
    Levenberg-Marquardt, and of ``residual_function_with_jacobian``'s JVP rule, which the
    optimistix-lm case above uses) equals central differences of the residuals at the fitted
    θ, column by column. The step is small because the friction loop's two residual
    components are the vector to the nearest point of the model loop, which jumps where the
    nearest segment changes: at this θ some change within 1e-4 in log F0 and in log α (a
    difference across one is off by several times the column's size), none within 1e-5.
    Measured at h = 1e-5: within 3.8e-7 of each column's largest entry."""
    _, _, problem, reference = setup
    theta = np.asarray(reference.theta)
    _, J = problem.value_and_jacobian(theta)
    h = 1e-5
    for i in range(theta.size):
        step = np.zeros_like(theta)
        step[i] = h
        up, down = (problem.residuals(theta + s) for s in (step, -step))
        fd = (up - down) / (2 * h)
        scale = np.abs(J[:, i]).max()
        assert scale > 0 and np.abs(fd - J[:, i]).max() <= 3e-6 * scale, (i, scale)


def test_multistart_keeps_the_best_start(setup):
    ds, free, problem, reference = setup
    # start 0 is the reference's own start, so one perturbed start more is the check
    result = fitting.fit(ds, free, starts=2, seed=1, problem=problem)
    assert result.settings["starts"] == 2
    assert result.loss <= reference.loss * (1 + 1e-9)
    np.testing.assert_allclose(
        [result.params[n] for n in free], [reference.params[n] for n in free], rtol=1e-4
    )

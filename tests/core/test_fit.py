"""The least-squares fitters (_core/fit.py) on problems with known minima."""

import numpy as np
import pytest

from tiresoil_jax._core.fit import lbfgs, levenberg_marquardt


def rosenbrock(u):
    """Rosenbrock as least squares: r = (10 (y - x^2), 1 - x), minimum 0 at (1, 1)."""
    x, y = u
    return np.array([10.0 * (y - x * x), 1.0 - x]), np.array([[-20.0 * x, 10.0], [-1.0, 0.0]])


def exponential_fit(u):
    """Noisy-free exponential decay a e^(-b t): a zero-residual fit at (a, b) = (2, 0.7)."""
    t = np.linspace(0.0, 3.0, 12)
    a, b = u
    model = a * np.exp(-b * t)
    r = model - 2.0 * np.exp(-0.7 * t)
    return r, np.stack([np.exp(-b * t), -a * t * np.exp(-b * t)], axis=1)


@pytest.mark.parametrize(
    "problem, start, solution",
    [(rosenbrock, [-1.2, 1.0], [1.0, 1.0]), (exponential_fit, [1.0, 0.2], [2.0, 0.7])],
)
def test_both_methods_find_the_minimum(problem, start, solution):
    lm = levenberg_marquardt(problem, np.array(start), max_iterations=200)
    assert lm.converged, lm.message
    np.testing.assert_allclose(lm.u, solution, rtol=1e-8)
    bfgs = lbfgs(
        problem, np.array(start), max_iterations=500, tolerance=1e-14, memory_size=10, first_step=0.5
    )
    assert bfgs.converged, bfgs.message
    np.testing.assert_allclose(bfgs.u, solution, rtol=1e-5)
    # the losses only go down, and the last residuals belong to the returned parameters
    for fit in (lm, bfgs):
        assert np.all(np.diff(fit.history) <= 0)
        np.testing.assert_array_equal(fit.residuals, problem(fit.u)[0])


def test_not_converged_and_non_finite_starts_are_said():
    fit = levenberg_marquardt(rosenbrock, np.array([-1.2, 1.0]), max_iterations=2)
    assert not fit.converged and fit.message == "stopped after max_iterations = 2" and len(fit.history) <= 3
    nan = lambda u: (np.full(2, np.nan), np.eye(2))
    for run in (
        levenberg_marquardt(nan, np.zeros(2), max_iterations=5),
        lbfgs(nan, np.zeros(2), max_iterations=5, tolerance=1e-9, memory_size=3, first_step=0.5),
    ):
        assert not run.converged and run.message == "loss is not finite at the start"


def test_a_separate_jacobian_is_computed_only_at_accepted_points():
    calls = []

    def jacobian(u):
        calls.append(u)
        return rosenbrock(u)[1]

    joint = levenberg_marquardt(rosenbrock, np.array([-1.2, 1.0]), max_iterations=200)
    split = levenberg_marquardt(
        lambda u: rosenbrock(u)[0], np.array([-1.2, 1.0]), max_iterations=200, jacobian=jacobian
    )
    np.testing.assert_array_equal(split.u, joint.u)
    assert split.history == joint.history and split.converged
    assert len(calls) == len(split.history)  # the start and each accepted step, no rejected trial


def test_max_step_bounds_every_step_and_still_finds_the_minimum():
    """The trust bound of the calibration's Levenberg-Marquardt: no trial moves a component further
    than max_step, and the fit still converges (from a start where plain Gauss-Newton jumps far)."""
    trials = []

    def recorded(u):
        trials.append(np.array(u))
        return exponential_fit(u)

    start = np.array([1.0, 0.2])
    free = levenberg_marquardt(recorded, start, max_iterations=200)
    free_jumps = np.abs(np.diff(np.array(trials), axis=0)).max()
    trials.clear()
    bounded = levenberg_marquardt(recorded, start, max_iterations=200, max_step=0.1)
    assert free.converged and bounded.converged, bounded.message
    np.testing.assert_allclose(bounded.u, [2.0, 0.7], rtol=1e-8)
    # every trial is within max_step of the point it was taken from (the accepted one before it)
    accepted = [start]
    for trial in trials[1:]:
        assert np.abs(trial - accepted[-1]).max() <= 0.1 * (1 + 1e-12)
        value = float(exponential_fit(trial)[0] @ exponential_fit(trial)[0])
        if value in bounded.history:
            accepted.append(trial)
    assert free_jumps > 0.5  # without the bound the first steps are much longer

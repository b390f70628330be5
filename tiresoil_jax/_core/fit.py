"""Least-squares fitters on the host (numpy), around compiled residual-and-Jacobian functions.

Both soil calibrations and the aircraft's no-soil calibration minimise a sum of squared
(relative) residuals of a few parameters; a fit has 1-8 parameters and each evaluation is a
batch of ground rolls, so the loop itself runs on the host and every evaluation is one
compiled call. Two methods:

* ``levenberg_marquardt``: damped Gauss-Newton (Marquardt's diagonal scaling). The damping is
  cut 0.3x after an accepted step and raised 10x after a rejected one; with ``max_step`` a
  trial step is shortened so that no component moves further (a trust bound, so that a
  Gauss-Newton step from far away cannot jump onto a plateau of the loss).
* ``lbfgs``: optax's L-BFGS preconditioner with an Armijo backtracking line search on the
  exact loss, the first step capped (``first_step``) while its memory is empty.

``evaluate(u) -> (r, J)``: the residual vector and its Jacobian (numpy arrays) at u. The loss
is r @ r; weights go into r and J (sqrt(w) r). Both return a ``Fit``. Where the Jacobian costs
much more than the residuals, ``levenberg_marquardt`` also takes ``evaluate(u) -> r`` with a
separate ``jacobian(u)``, called only at accepted points.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Fit(NamedTuple):
    u: np.ndarray  #: parameters at the end
    residuals: np.ndarray  #: r(u)
    jacobian: np.ndarray  #: J(u)
    history: list  #: loss at the start and after each accepted step
    converged: bool
    message: str


def _loss(r) -> float:
    with np.errstate(invalid="ignore", over="ignore"):
        return float(r @ r)


def levenberg_marquardt(
    evaluate,
    u,
    *,
    max_iterations: int,
    step_tol: float = 1e-10,
    damping: float = 1e-3,
    max_damping: float = 1e12,
    jacobian=None,
    max_step: float | None = None,
) -> Fit:
    """Levenberg-Marquardt: converged when an accepted step is below ``step_tol`` (every component).

    With ``jacobian``, ``evaluate(u)`` returns r alone and J is computed only where a step is accepted.
    With ``max_step``, a step whose largest component exceeds it is scaled down to it (the damped
    Gauss-Newton direction is kept, so it is still a descent direction).
    """

    def at(v, accepted):
        if jacobian is None:
            return evaluate(v)
        return evaluate(v), (jacobian(v) if accepted else None)

    u = np.asarray(u, dtype=float)
    r, jac = at(u, True)
    history = [_loss(r)]
    if not np.isfinite(history[0]):
        return Fit(u, r, jac, history, False, "loss is not finite at the start")
    for _ in range(max_iterations):
        a = jac.T @ jac
        step = np.linalg.solve(a + damping * np.diag(np.diag(a) + 1e-12), -jac.T @ r)
        biggest = float(np.max(np.abs(step)))
        if max_step is not None and biggest > max_step:
            step = step * (max_step / biggest)
        r_try, jac_try = at(u + step, False)
        value = _loss(r_try)
        if np.isfinite(value) and value < history[-1]:
            u, r, damping = u + step, r_try, damping * 0.3
            jac = jac_try if jacobian is None else jacobian(u)
            history.append(value)
            if float(np.max(np.abs(step))) < step_tol:
                return Fit(u, r, jac, history, True, "step below tolerance")
        else:
            damping *= 10.0
            if damping > max_damping:
                return Fit(u, r, jac, history, True, "no decrease at any damping (at the round-off floor)")
    return Fit(u, r, jac, history, False, f"stopped after max_iterations = {max_iterations}")


def lbfgs(evaluate, u, *, max_iterations: int, tolerance: float, memory_size: int, first_step: float) -> Fit:
    """L-BFGS with Armijo backtracking: converged when |grad| <= tolerance (1 + loss)."""
    import jax
    import jax.numpy as jnp
    import optax

    u = np.asarray(u, dtype=float)
    r, jac = evaluate(u)
    value, grad = _loss(r), 2.0 * r @ jac
    history = [value]
    if not np.isfinite(value):
        return Fit(u, r, jac, history, False, "loss is not finite at the start")
    solver = optax.scale_by_lbfgs(memory_size=memory_size)
    update = jax.jit(solver.update)

    def precondition(*args):
        # optax's L-BFGS state mixes int32 and int64 counters under x64: standard promotion for it,
        # whatever the caller's setting (the tests run strict).
        with jax.numpy_dtype_promotion("standard"):
            return update(*args)

    with jax.numpy_dtype_promotion("standard"):
        state = solver.init(jnp.asarray(u))
    for _ in range(max_iterations):
        gnorm = float(np.linalg.norm(grad))
        if gnorm <= tolerance * (1.0 + value):
            return Fit(u, r, jac, history, True, "gradient below tolerance")
        direction, state = precondition(jnp.asarray(grad), state, jnp.asarray(u))
        direction = -np.asarray(direction)
        if float(direction @ grad) >= 0:  # not a descent direction: fall back to the gradient
            direction = -grad
        # The first step changes a parameter by at most first_step: the L-BFGS memory is empty, so
        # its length is the raw gradient's.
        biggest = float(np.max(np.abs(direction)))
        t = min(1.0, first_step / biggest) if len(history) == 1 else 1.0
        slope = float(direction @ grad)
        while True:
            u_try = u + t * direction
            r_try, jac_try = evaluate(u_try)
            value_try = _loss(r_try)
            if np.isfinite(value_try) and value_try <= value + 1e-4 * t * slope:
                break
            t *= 0.5
            if t * biggest < 1e-9 * first_step:  # 30 halvings: a trial costs a whole batch of ground rolls
                break
        if not (np.isfinite(value_try) and value_try <= value):
            converged = gnorm < 1e-6
            message = (
                "line search found no decrease (at the round-off floor)"
                if converged
                else "line search failed: the loss is not finite or does not decrease along the L-BFGS direction"
            )
            return Fit(u, r, jac, history, converged, message)
        u, r, jac, value = u_try, r_try, jac_try, value_try
        grad = 2.0 * r @ jac
        history.append(value)
    return Fit(u, r, jac, history, False, f"stopped after max_iterations = {max_iterations}")

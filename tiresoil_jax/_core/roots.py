"""The solver layer: small root-finders that vmap, jit and differentiate well.

Every solve in the package is built from these pieces:

* ``newton_step``: one safeguarded Newton step inside a sign-change bracket
  (bisection when the step leaves it); the building block of the next three.
* ``bracketed_newton``: a fixed number of those steps. No gradient: callers either
  need none (the breakpoints of a continuous integrand) or attach it by the IFT.
* ``newton_converged``: the stopping rule of ``monotone_root`` (the Model A solves check the
  same round-off floor inline).
* ``monotone_root``: the root of a monotone residual on a bracket, iterated to
  ``newton_converged`` with a bounded ``while_loop``, differentiated by the IFT.
* ``bisect``: a fixed number of bisection steps (for residuals without a cheap
  derivative, or as a certified start for Newton).
* ``implicit_root``: gradients of a root found without them, by the implicit
  function theorem through ``jax.lax.custom_root`` (scalar or N-dimensional). The
  Model B contact solve and the field answers' outer solves attach their gradients
  with it; none is differentiated through its iterations.
* ``solved_state``: the same for a root whose residual reads an expensive separable
  function (the Model A forces) that the solve already evaluated there: the root and
  those values, with tangents from two evaluations of the function in a derivative
  and none in a program that is not differentiated (the Model A equilibrium and
  gear solve).

The N-dimensional Newton iterations themselves stay with their problems (the
gear's capacity bounds and per-tire brackets, the contact's line search over
strip pressures): what they share is the IFT and the dense tangent solve here.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp


def newton_step(f_and_df, carry):
    """One bracketed Newton step: carry (x, lo, hi, sign of f(lo)) -> (carry, |step|, f(x))."""
    x, lo, hi, sign_lo = carry
    fx, dfx = f_and_df(x)
    same = jnp.sign(fx) == sign_lo
    lo = jnp.where(same, x, lo)
    hi = jnp.where(same, hi, x)
    step = fx / dfx
    x_newton = x - step
    inside = jnp.isfinite(x_newton) & (x_newton >= jnp.minimum(lo, hi)) & (x_newton <= jnp.maximum(lo, hi))
    x_new = jnp.where(inside, x_newton, 0.5 * (lo + hi))
    x_new = jnp.where(fx == 0, x, x_new)
    return (x_new, lo, hi, sign_lo), jnp.abs(x_new - x), fx


def bracketed_newton(f_and_df: Callable, lo, hi, num_steps: int, x0=None):
    """Root of f in [lo, hi], where f(lo) and f(hi) differ in sign (or are zero).

    ``f_and_df(x) -> (f(x), f'(x))``. Returns x after ``num_steps`` safeguarded
    Newton steps (quadratic convergence from inside the bracket, bisection as a
    fallback). The bracket may be given in either order.
    """
    x = 0.5 * (lo + hi) if x0 is None else x0
    f_lo, _ = f_and_df(lo)
    sign_lo = jnp.sign(f_lo)
    carry = (x, lo, hi, sign_lo)

    def body(_, c):
        return newton_step(f_and_df, c)[0]

    # Unrolled: a handful of steps; XLA then sees (and its cost analysis counts) every one.
    x, *_ = jax.lax.fori_loop(0, num_steps, body, carry, unroll=True)
    return x


def newton_converged(fx, fx_prev, step, *, ftol, xtol):
    """The stopping rule of a scalar Newton iteration, from the residual ``fx`` where the last step
    started, the one before (``fx_prev``) and the last step's size: |fx| <= ftol, or a step below
    xtol, or |fx| < sqrt(ftol) that stopped halving (the round-off floor: quadratic convergence
    would have gone far below)."""
    stalled = (jnp.abs(fx) <= jnp.sqrt(ftol)) & (jnp.abs(fx) > 0.5 * jnp.abs(fx_prev))
    return (jnp.abs(fx) <= ftol) | (step <= xtol) | stalled


@functools.partial(jax.custom_jvp, nondiff_argnums=(0, 1, 2))
def solved_state(values: Callable, residual: Callable, points: int | None, args, u, value):
    """``(u, value)``: a root u of ``residual(args, u, values(args, x))`` and the values there, both
    found by the caller without gradient, with implicit-function-theorem tangents attached.

    ``values(args, x) -> pytree`` of float arrays shaped like x: the expensive function (soil
    forces), separable in x (entry i of each leaf depends on x[i] only); x is ``u[:points]``
    (``points=None``: x = u, scalar or vector). ``residual(args, u, value) -> array`` of u's shape: the
    equations with those values given (cheap: logs, moments). Neither function may close over
    traced values: every parameter goes in ``args``.

    Why not ``implicit_root`` plus a re-evaluation of the values: that derivative holds three
    copies of ``values`` (its change with the parameters, with u for the Jacobian, and the
    re-evaluation with both). Here there are two: the slopes along x (a primal jvp) and the
    change with the parameters at fixed x; the Jacobian and the values' tangent are assembled
    from them, dvalue = (d values / d args) dargs + slope * dx. The program's compile time grows
    with the copies (2.5 s each for the Model A equilibrium's on the 2-core CPU: 17.9 -> 12.9 s).
    """
    del values, residual, points, args
    return u, value


def _x_of(points, u):
    return u if points is None else u[:points]


@solved_state.defjvp
def _solved_state_jvp(values, residual, points, primals, tangents):
    args, u, value = primals
    d_args = tangents[0]
    x = _x_of(points, u)
    # From primals only (a known quantity when reverse mode linearises this rule).
    slopes = jax.jvp(lambda y: values(args, y), (x,), (jnp.ones_like(x),))[1]
    _, d_value_args = jax.jvp(lambda a: values(a, x), (args,), (d_args,))

    def moved(y):  # the values at x + (y - x), to first order: exact for the Jacobian
        return jax.tree_util.tree_map(lambda v, s: v + s * (y - x), value, slopes)

    def along(w):
        return residual(args, w, moved(_x_of(points, w)))

    _, r_args = jax.jvp(lambda a, v: residual(a, u, v), (args, value), (d_args, d_value_args))
    if jnp.ndim(u) == 0:
        du = -r_args / jax.jvp(along, (u,), (jnp.ones_like(u),))[1]
    else:
        du = -jnp.linalg.solve(jax.jacfwd(along)(u), r_args)
    dx = _x_of(points, du)
    d_value = jax.tree_util.tree_map(lambda dv, s: dv + s * dx, d_value_args, slopes)
    return (u, value), (du, d_value)


def implicit_root(residual: Callable, x_star, solve: Callable | None = None):
    """``x_star``, a root of ``residual`` found without gradients, with IFT gradients attached.

    ``residual`` may close over traced parameters p; then dx/dp = -(dr/dx)^-1 dr/dp,
    with dr/dx a division for a scalar x and a dense Jacobian solve for a vector x
    (the systems here have 3 to 40 unknowns). With ``solve``, ``x_star`` is only the
    start and the root is ``solve(x_star)``; either way the solve is never
    differentiated (``solve`` may iterate with ``while_loop`` on traced parameters).
    """

    def tangent_solve(g, y):
        if jnp.ndim(y) == 0:
            return y / g(jnp.ones_like(y))
        jac = jax.vmap(g, out_axes=1)(jnp.eye(y.shape[0], dtype=y.dtype))
        return jnp.linalg.solve(jac, y)

    run = (lambda f, x0: x0) if solve is None else (lambda f, x0: solve(x0))
    return jax.lax.custom_root(residual, jax.lax.stop_gradient(x_star), run, tangent_solve)


def bisect(is_low: Callable, lo, hi, num_steps: int):
    """The bracket (lo, hi) after ``num_steps`` bisections; ``is_low(x)`` says the root is above x.

    The bracket shrinks by 2^-num_steps; a monotone residual r gives ``is_low = r(x) < 0``.
    """

    def body(_, bracket):
        a, b = bracket
        m = 0.5 * (a + b)
        low = is_low(m)
        return jnp.where(low, m, a), jnp.where(low, b, m)

    return jax.lax.fori_loop(0, num_steps, body, (lo, hi))


def monotone_root(residual: Callable, lo, hi, x0, *, xtol, ftol, max_steps: int = 60, sign_lo=None):
    """Differentiable root of a monotone scalar ``residual(x)`` bracketed by [lo, hi].

    ``residual`` may close over traced parameters; gradients of the root with
    respect to them come from the implicit function theorem,
    dx/dp = -(dr/dp) / (dr/dx). Iteration stops by ``newton_converged`` or after
    max_steps. ``sign_lo``, the sign of residual(lo), saves an evaluation when the
    caller knows it. Returns the root x; the caller checks residual(x) to report
    non-convergence.
    """

    def f_and_df(x):
        return jax.jvp(residual, (x,), (jnp.ones_like(x),))

    def solve(x_init):
        s_lo = jnp.sign(residual(lo)) if sign_lo is None else jnp.asarray(sign_lo, x_init.dtype)

        def cond(state):
            _, step, fx, fx_prev, i = state
            return (i < max_steps) & ~newton_converged(fx, fx_prev, step, ftol=ftol, xtol=xtol)

        def body(state):
            carry, _, fx_prev, _, i = state
            # fx is the residual at the point the step started from, so the loop
            # stops one (cheap, improving) Newton step after |fx| <= ftol.
            carry, step, fx = newton_step(f_and_df, carry)
            return carry, step, fx, fx_prev, i + 1

        big = jnp.asarray(jnp.inf, x_init.dtype)
        init = ((x_init, lo, hi, s_lo), big, big, big, 0)
        (x, *_), *_ = jax.lax.while_loop(cond, body, init)
        return x

    return implicit_root(residual, x0, solve)

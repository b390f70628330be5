"""Small scalar root-finders that vmap, jit and differentiate well.

* ``bracketed_newton``: a fixed number of Newton steps kept inside a sign-change
  bracket (bisection when a step leaves it). No gradient: callers either need
  none (the breakpoints of a continuous integrand) or wrap it in
  ``monotone_root``.
* ``monotone_root``: the root of a monotone residual on a bracket, iterated to
  convergence with a bounded ``while_loop`` and differentiated by the implicit
  function theorem through ``jax.lax.custom_root`` (never through the steps).
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp


def _newton_step(f_and_df, carry):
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
        return _newton_step(f_and_df, c)[0]

    # Unrolled: a handful of steps; XLA then sees (and its cost analysis counts) every one.
    x, *_ = jax.lax.fori_loop(0, num_steps, body, carry, unroll=True)
    return x


def monotone_root(residual: Callable, lo, hi, x0, *, xtol, ftol, max_steps: int = 60, sign_lo=None):
    """Differentiable root of a monotone scalar ``residual(x)`` bracketed by [lo, hi].

    ``residual`` may close over traced parameters; gradients of the root with
    respect to them come from the implicit function theorem,
    dx/dp = -(dr/dp) / (dr/dx). Iteration stops when |residual| <= ftol, the
    Newton step is below xtol, when |residual| < sqrt(ftol) stops halving (the
    round-off floor: quadratic convergence would have gone far below), or after
    max_steps. ``sign_lo``, the sign of residual(lo), saves an evaluation when the
    caller knows it. Returns the root x; the caller checks residual(x) to report
    non-convergence.
    """

    def f_and_df(x):
        return jax.jvp(residual, (x,), (jnp.ones_like(x),))

    def solve(res, x_init):
        del res
        s_lo = jnp.sign(residual(lo)) if sign_lo is None else jnp.asarray(sign_lo, x_init.dtype)

        def cond(state):
            _, step, fx, fx_prev, i = state
            stalled = (jnp.abs(fx) <= jnp.sqrt(ftol)) & (jnp.abs(fx) > 0.5 * jnp.abs(fx_prev))
            return (i < max_steps) & (jnp.abs(fx) > ftol) & (step > xtol) & ~stalled

        def body(state):
            carry, _, fx_prev, _, i = state
            # fx is the residual at the point the step started from, so the loop
            # stops one (cheap, improving) Newton step after |fx| <= ftol.
            carry, step, fx = _newton_step(f_and_df, carry)
            return carry, step, fx, fx_prev, i + 1

        big = jnp.asarray(jnp.inf, x_init.dtype)
        init = ((x_init, lo, hi, s_lo), big, big, big, 0)
        (x, *_), *_ = jax.lax.while_loop(cond, body, init)
        return x

    def tangent_solve(g, y):
        return y / g(jnp.ones_like(y))

    x = jax.lax.custom_root(residual, x0, solve, tangent_solve)
    return x

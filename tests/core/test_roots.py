"""The solver layer (_core/roots.py): roots, stopping rule and IFT gradients against closed forms."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tiresoil_jax._core.roots import (
    bisect,
    bracketed_newton,
    implicit_root,
    monotone_root,
    newton_converged,
)


def test_monotone_root_and_its_gradient_are_the_closed_form():
    # x^3 + p x - c = 0 (monotone for p > 0); dx/dc = 1 / (3 x^2 + p), dx/dp = -x / (3 x^2 + p)
    def root(p, c):
        return monotone_root(
            lambda x: x**3 + p * x - c,
            jnp.asarray(0.0),
            jnp.asarray(10.0),
            jnp.asarray(1.0),
            xtol=1e-15,
            ftol=1e-14,
        )

    p, c = 2.0, 5.0
    x = float(root(p, c))
    assert abs(x**3 + p * x - c) < 1e-13
    gp, gc = jax.grad(root, argnums=(0, 1))(p, c)
    np.testing.assert_allclose([gp, gc], [-x / (3 * x * x + p), 1 / (3 * x * x + p)], rtol=1e-12)
    # vmapped over parameters, one lane per case, same answers
    xs = jax.vmap(root)(jnp.array([1.0, 2.0, 3.0]), jnp.array([5.0, 5.0, 0.5]))
    np.testing.assert_allclose(np.asarray(xs)[1], x, rtol=1e-14)


def test_implicit_root_vector_gradient_is_the_inverse_jacobian():
    # A x = b(p): x = A^-1 b, dx/dp = A^-1 db/dp, whatever the (gradient-free) solve was
    a = jnp.array([[4.0, 1.0, 0.0], [1.0, 3.0, 1.0], [0.0, 1.0, 2.0]])

    def x_of(p):
        b = jnp.array([p, p * p, 1.0])
        x_plain = jnp.linalg.solve(a, jax.lax.stop_gradient(b))
        return implicit_root(lambda x: a @ x - b, x_plain)

    jac = jax.jacfwd(x_of)(1.5)
    np.testing.assert_allclose(np.asarray(jac), np.linalg.solve(np.asarray(a), [1.0, 3.0, 0.0]), rtol=1e-13)
    jac_rev = jax.jacrev(x_of)(1.5)
    np.testing.assert_allclose(np.asarray(jac_rev), np.asarray(jac), rtol=1e-13)


def test_implicit_root_with_a_solve_is_never_differentiated_through_the_iterations():
    # The solve is a while_loop (no reverse-mode rule): grad must still work, by the IFT.
    def sqrt_of(c):
        def solve(x0):
            return jax.lax.while_loop(lambda x: jnp.abs(x * x - c) > 1e-14, lambda x: 0.5 * (x + c / x), x0)

        return implicit_root(lambda x: x * x - c, jnp.asarray(1.0), solve)

    assert float(sqrt_of(2.0)) == pytest.approx(np.sqrt(2.0), rel=1e-15)
    assert float(jax.grad(sqrt_of)(2.0)) == pytest.approx(0.5 / np.sqrt(2.0), rel=1e-13)


def test_bisect_halves_the_bracket_each_step_and_keeps_the_root():
    lo, hi = bisect(lambda x: x * x < 2.0, jnp.asarray(0.0), jnp.asarray(4.0), 30)
    assert float(lo) <= np.sqrt(2.0) <= float(hi)
    assert float(hi - lo) == pytest.approx(4.0 * 2.0**-30, rel=1e-12)


def test_bracketed_newton_falls_back_to_bisection_where_newton_leaves_the_bracket():
    # atan has Newton steps that overshoot far from the root; the bracket keeps them in
    f = lambda x: (jnp.arctan(x - 0.3), 1.0 / (1.0 + (x - 0.3) ** 2))
    x = bracketed_newton(f, jnp.asarray(-20.0), jnp.asarray(30.0), 40, x0=jnp.asarray(25.0))
    assert float(x) == pytest.approx(0.3, abs=1e-13)


def test_newton_converged_stops_on_residual_step_or_a_stalled_floor():
    ftol, xtol = 1e-12, 1e-14
    assert bool(newton_converged(1e-13, 1.0, 1.0, ftol=ftol, xtol=xtol))
    assert bool(newton_converged(1.0, 2.0, 1e-15, ftol=ftol, xtol=xtol))
    # below sqrt(ftol) and no longer halving: the round-off floor
    assert bool(newton_converged(5e-7, 6e-7, 1e-3, ftol=ftol, xtol=xtol))
    # still converging (halving) or still large: go on
    assert not bool(newton_converged(5e-7, 1e-3, 1e-3, ftol=ftol, xtol=xtol))
    assert not bool(newton_converged(1e-2, 1e-2, 1e-3, ftol=ftol, xtol=xtol))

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
    solved_state,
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


def _separable_values(args, x):
    # per entry: v_i = a_i x_i^3 + sin(b x_i), entry i depends on x_i only (two leaves)
    a, b, _ = args
    return a * x**3 + jnp.sin(b * x), jnp.exp(b * x)


def _given_residual(args, u, v):
    # two "tire" equations on the first values, one balance mixing u[2] and the second values
    _, _, c = args
    first, second = v
    return jnp.stack([first[0] - c * u[2], first[1] - (1.0 - u[2]), u[2] - 0.1 * (second[0] - second[1])])


def _state_of(p, how):
    """(u, values) of the separable problem at parameters p = (a (2,), b, c), u solved by Newton without
    gradient; its tangents by ``solved_state`` or by implicit_root and a re-evaluation."""
    a, b, c = p[:2], p[2], p[3]
    args = (a, b, c)

    def full(u):
        return _given_residual(args, u, _separable_values(args, u[:2]))

    plain = jax.lax.stop_gradient((a, b, c))
    u = jnp.array([0.5, 0.5, 0.5])
    for _ in range(40):
        r = _given_residual(plain, u, _separable_values(plain, u[:2]))
        jac = jax.jacfwd(lambda w: _given_residual(plain, w, _separable_values(plain, w[:2])))(u)
        u = u - jnp.linalg.solve(jac, r)
    u = jax.lax.stop_gradient(u)
    if how == "solved_state":
        values = jax.lax.stop_gradient(_separable_values(plain, u[:2]))
        return solved_state(_separable_values, _given_residual, 2, args, u, values)
    u = implicit_root(full, u)
    return u, _separable_values(args, u[:2])


def test_solved_state_tangents_are_those_of_implicit_root_and_a_re_evaluation():
    p = jnp.array([1.3, 0.7, 0.9, 0.4])
    u, v = _state_of(p, "solved_state")
    np.testing.assert_allclose(np.asarray(_given_residual((p[:2], p[2], p[3]), u, v)), 0.0, atol=1e-14)

    def flat(p, how):
        u, (first, second) = _state_of(p, how)
        return jnp.concatenate([u, first, second])

    want = np.asarray(jax.jacfwd(lambda p: flat(p, "implicit_root"))(p))
    got_fwd = np.asarray(jax.jacfwd(lambda p: flat(p, "solved_state"))(p))
    got_rev = np.asarray(jax.jacrev(lambda p: flat(p, "solved_state"))(p))
    np.testing.assert_allclose(got_fwd, want, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(got_rev, want, rtol=1e-12, atol=1e-14)
    # and against central differences of the solved problem
    h = 1e-6
    fd = np.stack(
        [(flat(p + h * e, "solved_state") - flat(p - h * e, "solved_state")) / (2 * h) for e in np.eye(4)], 1
    )
    np.testing.assert_allclose(got_fwd, fd, rtol=1e-7, atol=1e-8)


def test_solved_state_scalar_and_its_derivative_evaluates_the_values_twice():
    # x^3 + p x = c with the value v = x^3 + p x given: dx/dp = -x / (3 x^2 + p), dx/dc = 1 / (3 x^2 + p)
    calls = []

    def values(args, x):
        calls.append(1)
        return args[0] * x + x**3

    def residual(args, x, v):
        return v - args[1]

    def root(p, c):
        x = jnp.asarray(1.4422495703074083)  # the root at p = 0, c = 3, moved by a few Newton steps
        for _ in range(30):
            x = x - (x**3 + 0.0 + jax.lax.stop_gradient(p) * x - jax.lax.stop_gradient(c)) / (
                3 * x * x + jax.lax.stop_gradient(p)
            )
        x = jax.lax.stop_gradient(x)
        return solved_state(values, residual, None, (p, c), x, jax.lax.stop_gradient(c))[0]

    p, c = 2.0, 5.0
    x = float(root(p, c))
    assert abs(x**3 + p * x - c) < 1e-13
    calls.clear()
    gp, gc = jax.grad(root, argnums=(0, 1))(p, c)
    np.testing.assert_allclose([gp, gc], [-x / (3 * x * x + p), 1 / (3 * x * x + p)], rtol=1e-12)
    # the slope along x and the change with the parameters: two evaluations, no re-evaluation
    assert len(calls) == 2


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

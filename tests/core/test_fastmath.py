"""The polynomial sin/cos/arcsin used by the Model A kernels, against numpy."""

import jax
import jax.numpy as jnp
import numpy as np

from tiresoil_jax._core import fastmath as fm


def _ulp(got, want):
    got, want = np.asarray(got), np.asarray(want)
    return np.max(np.abs(got - want) / np.spacing(np.maximum(np.abs(want), 1e-300)))


def test_sincos_within_two_ulp():
    rng = np.random.default_rng(0)
    x = np.concatenate(
        [
            np.linspace(-10, 10, 20001),
            rng.uniform(-1e4, 1e4, 20000),
            np.geomspace(1e-300, 1, 300),
            np.pi / 2 * np.arange(-40, 41),
        ]
    )
    s, c = jax.jit(fm.sincos)(x)
    assert np.max(np.abs(np.asarray(s) - np.sin(x))) <= 2.3e-16
    assert np.max(np.abs(np.asarray(c) - np.cos(x))) <= 2.3e-16
    small = np.geomspace(1e-300, 0.5, 300)
    assert _ulp(fm.sin(small), np.sin(small)) <= 2  # relative accuracy near 0
    r = np.concatenate([np.linspace(-np.pi / 2, np.pi / 2, 20001), small])
    for fn in (fm.sincos_reduced, fm.sincos_reduced_inline):  # the two forms are the same values
        s, c = jax.jit(fn)(r)
        assert np.max(np.abs(np.asarray(s) - np.sin(r))) <= 2.3e-16
        assert np.max(np.abs(np.asarray(c) - np.cos(r))) <= 2.3e-16
        assert _ulp(s[20001:], np.sin(small)) <= 2


def test_arcsin_arccos_within_four_ulp_and_nan_outside():
    y = np.concatenate(
        [np.linspace(-1, 1, 20001), 1 - np.geomspace(1e-16, 0.5, 300), np.geomspace(1e-300, 1, 300)]
    )
    assert _ulp(jax.jit(fm.arcsin)(y), np.arcsin(y)) <= 4
    assert _ulp(jax.jit(fm.arccos)(y), np.arccos(y)) <= 4
    assert bool(jnp.all(jnp.isnan(fm.arcsin(jnp.array([1.5, -1.0001])))))


def test_derivatives_are_the_true_ones():
    x = jnp.linspace(-3.0, 3.0, 101)
    np.testing.assert_allclose(jax.vmap(jax.grad(fm.sin))(x), np.cos(x), atol=1e-15)
    np.testing.assert_allclose(jax.vmap(jax.grad(fm.cos))(x), -np.sin(x), atol=1e-15)
    r = jnp.linspace(-1.5, 1.5, 101)
    d_inline = jax.vmap(jax.jacfwd(fm.sincos_reduced_inline))(r)
    np.testing.assert_allclose(d_inline[0], np.cos(r), atol=1e-15)
    np.testing.assert_allclose(d_inline[1], -np.sin(r), atol=1e-15)
    y = jnp.linspace(-0.99, 0.99, 101)
    np.testing.assert_allclose(jax.vmap(jax.grad(fm.arcsin))(y), 1 / np.sqrt(1 - y**2), rtol=1e-13)


def test_series_compiled_once_per_call():
    """Each series is computed once in a compiled program, however many fused consumers read it:
    XLA copied cheap producers into each consumer (22 copies of a force evaluation's 3 sincos
    series), which cost compile time and run time. Counts the series' highest coefficient."""

    def consumers(x, y):
        s, c = fm.sincos_reduced(x)
        a = fm.arcsin(0.5 * x)
        # Consumers of different shapes and reductions: XLA fuses each one apart.
        return (s[:, None] * y[None, :], jnp.sum(c), s * c, jnp.cumsum(s), a[:, None] + y, jnp.max(a))

    compiled = jax.jit(consumers).lower(jnp.linspace(-1.5, 1.5, 64), jnp.ones(7)).compile().as_text()
    sin_top = repr(fm._SIN[-1])[:10]  # the coefficient of r^23, as HLO prints it (leading digits)
    asin_top = repr(fm._ASIN[-1])[:10]
    assert compiled.count(sin_top) == 1
    assert compiled.count(asin_top) == 1

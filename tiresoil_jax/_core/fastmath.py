"""sin, cos and arcsin as vectorisable polynomials, for the Model A kernels.

Why: XLA:CPU lowers ``exp`` and ``log`` to vectorised polynomials (about 1.8e9
per second on the 2-core CI machine, float64) but ``sin``, ``cos``, ``arcsin``
and ``arccos`` to scalar calls (1.2-1.7e8 per second). Model A's forces are
mostly trigonometry, so those calls were most of its time. The functions here
are plain arithmetic (``jnp.round``, multiply-adds, ``sqrt``), which XLA
fuses and vectorises on every backend. Their derivatives are the exact ones
(d sin = cos dx, ...) by ``custom_jvp``: differentiating the series instead made
the reverse-mode programs of the calibration several times larger (compile 30 ->
105 s).

Accuracy (float64, checked against ``numpy`` in ``tests/core/test_fastmath.py``):
``sincos`` within 2 ulp for |x| <= 1e4 (Cody-Waite reduction by pi/2 in three
parts, then Taylor series of degree 23 / 24, whose truncation error is below
1e-20 on [-pi/2, pi/2], so that ``sincos_reduced`` serves that whole range
without the reduction); ``arcsin`` within 4 ulp on [-1, 1] (Taylor series of degree 49
on [0, 1/2], and arcsin x = pi/2 - 2 arcsin sqrt((1 - x)/2) above). In float32
the same code is correct to float32 round-off.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

# pi/2 in three parts, the first two with trailing zero bits so that k * part is
# exact for |k| < 2^20 (fdlibm's rem_pio2 constants).
_PIO2_1 = 1.57079632673412561417e00
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_3 = 2.02226624879595063154e-21
_TWO_OVER_PI = 2.0 / math.pi

# Taylor coefficients: sin r = r (1 + sum_k S_k r^(2k)), cos r = 1 + sum_k C_k r^(2k).
_SIN = tuple((-1.0) ** k / math.factorial(2 * k + 1) for k in range(1, 12))  # through r^23
_COS = tuple((-1.0) ** k / math.factorial(2 * k) for k in range(1, 13))  # through r^24
# arcsin y = y (1 + sum_k A_k y^(2k)) on |y| <= 1/2: A_k = (2k)! / (4^k (k!)^2 (2k + 1)).
_ASIN = tuple(math.comb(2 * k, k) / (4.0**k * (2 * k + 1)) for k in range(1, 25))  # through y^49


def _poly(coefficients, z):
    """1 + sum_k c_k z^k (Horner)."""
    acc = coefficients[-1]
    for c in coefficients[-2::-1]:
        acc = acc * z + c
    return acc * z + 1.0


def _computed_once(value, x):
    """``value`` divided by 1 + 0 x (exactly 1 for finite x): a series' result, made to be computed once.

    Why: XLA copies cheap elementwise producers into every fused consumer, and a series is
    all multiply-adds, so one force evaluation held 22 copies of the 3 sincos series its source
    has (and 7 of its 1 arcsin): 3x its multiplies. A division counts as expensive, so XLA fuses the
    series into one kernel and its consumers read the result. Forward force kernel: 1,286 -> 410
    multiplies; 1e5 tire equilibria 2.4-2.6 -> 1.85 s, compile 8.1 -> 6.7-7.0 s (benchmarks/README.md).
    (``optimization_barrier`` does not do it: XLA:CPU removes barriers before fusion.)
    """
    return value / (1.0 + 0.0 * x)


def _sincos_series(r):
    z = r * r
    return r * _poly(_SIN, z), _poly(_COS, z)


@jax.custom_jvp
def sincos_reduced(r):
    """(sin r, cos r) for |r| <= pi/2, without range reduction (the reduction's selects cost more than the series).

    Computed once however many fused consumers read it (``_computed_once``)."""
    s, c = _sincos_series(r)
    return _computed_once(s, r), _computed_once(c, r)


@jax.custom_jvp
def sincos_reduced_inline(r):
    """``sincos_reduced`` without ``_computed_once``, for values that one fused consumer reads (a
    quadrature's nodes): there the division only adds work (the Bekker integral: 4.9e6 -> 3.0e6/s)."""
    return _sincos_series(r)


def _sincos_jvp(fn, primals, tangents):
    # d sin = cos dx, d cos = -sin dx: the derivative reuses the values instead of differentiating
    # the series (which made reverse-mode programs several times larger and slower to compile).
    (x,), (dx,) = primals, tangents
    s, c = fn(x)
    return (s, c), (c * dx, -s * dx)


sincos_reduced.defjvp(lambda primals, tangents: _sincos_jvp(sincos_reduced.fun, primals, tangents))
sincos_reduced_inline.defjvp(
    lambda primals, tangents: _sincos_jvp(sincos_reduced_inline.fun, primals, tangents)
)


@jax.custom_jvp
def sincos(x):
    """(sin x, cos x) of an array, elementwise, for |x| up to about 1e4 (radians)."""
    x = jnp.asarray(x, dtype=float)
    k = jnp.round(x * _TWO_OVER_PI)
    r = ((x - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_3
    s, c = sincos_reduced(r)
    quadrant = jnp.mod(k, 4.0)
    swap = (quadrant == 1.0) | (quadrant == 3.0)
    sin_x = jnp.where(swap, c, s)
    cos_x = jnp.where(swap, s, c)
    sin_x = jnp.where(quadrant >= 2.0, -sin_x, sin_x)
    cos_x = jnp.where((quadrant == 1.0) | (quadrant == 2.0), -cos_x, cos_x)
    return sin_x, cos_x


sincos.defjvp(lambda primals, tangents: _sincos_jvp(sincos.fun, primals, tangents))


def sin(x):
    """sin x (see ``sincos``)."""
    return sincos(x)[0]


def cos(x):
    """cos x (see ``sincos``)."""
    return sincos(x)[1]


def _arcsin_pieces(x):
    """(|x| > 1/2, s): s = arcsin sqrt((1 - |x|)/2) when |x| > 1/2 (argument <= 1/2), else arcsin |x|."""
    ax = jnp.abs(x)
    big = ax > 0.5
    y = jnp.where(big, jnp.sqrt(jnp.maximum(0.5 * (1.0 - ax), 0.0)), ax)
    return big, _computed_once(y * _poly(_ASIN, y * y), y)


@jax.custom_jvp
def arcsin(x):
    """arcsin x for x in [-1, 1] (NaN outside, as ``jnp.arcsin``)."""
    x = jnp.asarray(x, dtype=float)
    big, small = _arcsin_pieces(x)
    # arcsin |x| = pi/2 - 2 arcsin sqrt((1 - |x|)/2) above 1/2.
    value = jnp.where(big, 0.5 * math.pi - 2.0 * small, small)
    value = jnp.where(jnp.abs(x) > 1.0, jnp.nan, value)
    return jnp.where(x < 0, -value, value)


@arcsin.defjvp
def _arcsin_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    return arcsin(x), dx / jnp.sqrt((1.0 - x) * (1.0 + x))


@jax.custom_jvp
def arccos(x):
    """arccos x for x in [-1, 1] (NaN outside), without cancellation near x = +-1."""
    x = jnp.asarray(x, dtype=float)
    big, small = _arcsin_pieces(x)
    # x > 1/2: 2 arcsin sqrt((1 - x)/2); x < -1/2: pi - that; else pi/2 - arcsin x.
    signed = jnp.where(x < 0, -small, small)
    value = jnp.where(big, jnp.where(x > 0, 2.0 * small, math.pi - 2.0 * small), 0.5 * math.pi - signed)
    return jnp.where(jnp.abs(x) > 1.0, jnp.nan, value)


@arccos.defjvp
def _arccos_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    return arccos(x), -dx / jnp.sqrt((1.0 - x) * (1.0 + x))

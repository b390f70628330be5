"""Quadrature and interpolation rules, built once in numpy at trace time (no JAX here).

* ``gauss_legendre(order, lo, hi)``: the order-point Gauss-Legendre rule on [lo, hi].
* ``composite_gauss_legendre(edges, order)``: that rule on every panel between ``edges``.
* ``chebyshev_lobatto(count)``: the extrema of T_(count-1), mapped to [0, 1] (ascending).
* ``chebyshev_gauss(count)``: the zeros of T_count, mapped to (0, 1) (descending, as cos is).
* ``barycentric_matrix(nodes, weights, x)``: rows that apply the polynomial interpolant
  through ``nodes`` at the points ``x`` (the barycentric formula of the second kind);
  ``lobatto_weights`` and ``gauss_weights`` are the barycentric weights of the two node sets.
"""

from __future__ import annotations

import numpy as np


def gauss_legendre(order: int, lo: float = -1.0, hi: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and weights of the ``order``-point Gauss-Legendre rule on [lo, hi] (exact to degree 2 order - 1)."""
    x, w = np.polynomial.legendre.leggauss(order)
    half = 0.5 * (hi - lo)
    return half * x + (lo + half), half * w


def composite_gauss_legendre(edges, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and weights (flat, panel by panel) of ``order``-point Gauss-Legendre on each panel of ``edges``."""
    edges = np.asarray(edges, dtype=float)
    x, w = np.polynomial.legendre.leggauss(order)
    lo, half = edges[:-1, None], 0.5 * np.diff(edges)[:, None]
    return (lo + half * (x[None, :] + 1.0)).ravel(), (half * w[None, :]).ravel()


def chebyshev_lobatto(count: int) -> np.ndarray:
    """``count`` >= 2 Chebyshev-Lobatto points 0.5 (1 - cos(pi j / (count - 1))) on [0, 1], ascending."""
    j = np.arange(count)
    return 0.5 * (1.0 - np.cos(np.pi * j / (count - 1)))


def lobatto_weights(count: int) -> np.ndarray:
    """Barycentric weights of ``chebyshev_lobatto(count)``: (-1)^j, halved at both ends."""
    w = (-1.0) ** np.arange(count)
    w[[0, -1]] *= 0.5
    return w


def chebyshev_gauss(count: int) -> np.ndarray:
    """``count`` first-kind Chebyshev points 0.5 (1 + cos((2 j + 1) pi / (2 count))) in (0, 1), descending."""
    theta = (2 * np.arange(count) + 1) * np.pi / (2 * count)
    return 0.5 * (1.0 + np.cos(theta))


def gauss_weights(count: int) -> np.ndarray:
    """Barycentric weights of ``chebyshev_gauss(count)``: (-1)^j sin((2 j + 1) pi / (2 count))."""
    theta = (2 * np.arange(count) + 1) * np.pi / (2 * count)
    return (-1.0) ** np.arange(count) * np.sin(theta)


def barycentric_matrix(nodes, weights, x) -> np.ndarray:
    """M (len(x), len(nodes)) with M @ f(nodes) the interpolant through ``nodes`` at ``x``.

    A point that coincides with a node (to 1e-15) gets that node's unit row, where the
    formula would divide by zero.
    """
    nodes, weights, x = (np.asarray(a, dtype=float) for a in (nodes, weights, x))
    diff = x[:, None] - nodes[None, :]
    exact = np.isclose(diff, 0.0, atol=1e-15)
    c = weights[None, :] / np.where(exact, 1.0, diff)
    rows = c / c.sum(axis=1, keepdims=True)
    return np.where(exact.any(axis=1, keepdims=True), exact.astype(float), rows)

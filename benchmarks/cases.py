"""Random cases shared by the benchmarks."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

import tiresoil_jax as ts


def random_tire_cases(count: int, seed: int = 0) -> np.ndarray:
    """Columns: load, speed, r, b, p_i, p_c, k_c, k_phi, n, rho; all valid and within capacity."""
    rng = np.random.default_rng(seed)
    r = rng.uniform(15, 30, count)
    b = rng.uniform(8, 22, count)
    p_i = rng.uniform(30, 120, count)
    p_c = rng.uniform(0, 12, count)
    k_c = rng.uniform(0, 5, count)
    n = rng.uniform(0.3, 1.9, count)
    P = p_i + p_c
    # k such that Z0 stays in 0.5..5 in (a soft-to-firm soil for every tire).
    z0 = rng.uniform(0.5, 5.0, count)
    k_phi = np.maximum(P / z0**n - k_c / b, 1.0)
    rho = rng.uniform(1.5, 4.0, count)
    load = rng.uniform(0.02, 0.5, count) * 2 * P * r * b * 0.6
    speed = rng.uniform(0, 150, count)
    return np.stack([load, speed, r, b, p_i, p_c, k_c, k_phi, n, rho], axis=1)


def run_jax(cases: np.ndarray):
    x = jnp.asarray(cases)
    tire = ts.Tire(x[:, 2], x[:, 3], x[:, 4], x[:, 5])
    soil = ts.BekkerSoil(x[:, 6], x[:, 7], x[:, 8], x[:, 9])
    return ts.tire_equilibrium(tire, soil, x[:, 0], x[:, 1], on_error="status")

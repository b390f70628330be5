"""Plain NumPy/SciPy Model B contact solve: the baseline of the ``model_b_contact`` benchmark.

What a user would write without JAX: the layer compliance vectorised over the
beta nodes with numpy (batched 4x4 solves in the same modal basis), the Toeplitz
kernels by numpy sums with scipy's sici, and the N+1 contact equations solved by
``scipy.optimize.root`` (MINPACK hybrid) per (soil, speed) case.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import root
from scipy.special import sici

from tiresoil_jax.model_b._layer import BETA_CUTOFF_PER_IN, IN_S_PER_KNOT, beta_rule


def _compliance(soil, v, beta):
    e, nu = soil["E_psi"], soil["nu"]
    m = soil["E_over_eta2_per_s"]
    n = m * (1 + soil["E2_psi"] / e)
    rbar = m / (n - 1j * beta * v)
    k0 = (1 - nu) / ((1 + nu) * (1 - 2 * nu))
    a = k0 * (1 - rbar)
    b = k0 * (nu / (1 - nu) + rbar / 2)
    cs = soil["G_psi"] / e * (1 - 1.5 * (1 - nu) / (1 - 2 * nu) * rbar)
    nn = soil["density_lb_s2_in4"] * v * v * (1 + 1j * soil["damping"]) / e * np.ones_like(beta)
    a2, a1, a0 = a * cs, -(cs * (cs - nn) + a * (a - nn) - (b + cs) ** 2), (a - nn) * (cs - nn)
    d = np.sqrt(a1 * a1 - 4 * a2 * a0)
    q = -0.5 * (a1 + np.where(np.real(np.conj(a1) * d) >= 0, 1, -1) * d)
    l1, l2 = np.sqrt(q / a2), np.sqrt(a0 / q)
    big_h = beta * soil["thickness_in"]
    k, r = b + cs, a - nn

    def w(lam):
        return np.stack(
            [
                1j * k * lam,
                r - cs * lam**2,
                1j * cs * (r + b * lam**2),
                lam * (a * r - b * k - a * cs * lam**2),
            ]
        )

    ls, l3 = l1 + l2, l1 * l1 + l1 * l2 + l2 * l2
    dwp = np.stack([1j * k, -cs * ls, 1j * cs * b * ls, (a * r - b * k) - a * cs * l3])
    dwm = np.stack([-1j * k, -cs * ls, 1j * cs * b * ls, -((a * r - b * k) - a * cs * l3)])
    w1p, w1m = w(l1), w(-l1)
    e1, e2 = np.exp(-l1 * big_h), np.exp(-l2 * big_h)
    first = np.real(l1) <= np.real(l2)
    la, lb = np.where(first, l1, l2), np.where(first, l2, l1)
    z = -(lb - la) * big_h
    with np.errstate(invalid="ignore", divide="ignore"):
        phi = np.where(np.abs(z) < 1e-8, 1 + z / 2, np.expm1(z) / np.where(z == 0, 1, z))
    dh = np.exp(-la * big_h) * (-big_h) * phi
    base = np.stack([w1p * e1, w1p * dh + dwp * e2, w1m, dwm], axis=1)
    top = np.stack([w1p, dwp, w1m * e1, w1m * dh + dwm * e2], axis=1)
    mat = np.concatenate([base[0:2], top[2:4]], axis=0).transpose(2, 0, 1)
    rhs = np.array([[0, 0], [0, 0], [0, 1], [-1, 0]], dtype=complex)
    coef = np.linalg.solve(mat, np.broadcast_to(rhs, (beta.size, 4, 2)))
    out = np.einsum("kq,qkj->qj", top[1], coef)  # surface W for both loads
    return out / (e * beta[:, None])


def _tail_e(d):
    ad = np.abs(d) * BETA_CUTOFF_PER_IN
    si, ci = sici(np.where(ad > 0, ad, 1.0))
    return np.where(ad > 0, -ci + 1j * np.sign(d) * (np.pi / 2 - si), 0)


def _tail_j(d):
    return np.exp(1j * BETA_CUTOFF_PER_IN * d) / BETA_CUTOFF_PER_IN + 1j * d * _tail_e(d)


def kernels(soil, speed_kt, x):
    nodes, weights, _ = beta_rule()
    v = speed_kt * IN_S_PER_KNOT
    vb = _compliance(soil, v, nodes)
    tail = _compliance(soil, v, np.array([BETA_CUTOFF_PER_IN]))[0] * BETA_CUTOFF_PER_IN
    n, dx = x.size, x[1] - x[0]
    m = np.arange(-(n - 1), n) * dx
    ph = (
        np.exp(1j * nodes[:, None] * m[None, :])
        * (2 * np.sin(nodes * dx / 2) / nodes)[:, None]
        * weights[:, None]
    )
    tails = (_tail_j(m + dx / 2) - _tail_j(m - dx / 2)) / 1j
    el = [-np.real(vb[:, i] @ ph + tail[i] * tails) / np.pi for i in range(2)]
    half = np.concatenate([m - dx / 2, [m[-1] + dx / 2]])
    pp = np.exp(1j * nodes[:, None] * half[None, :]) * weights[:, None]
    pt = [-np.real(vb[:, i] @ pp + tail[i] * _tail_e(half)) / np.pi for i in range(2)]
    idx = np.arange(n)[:, None] - np.arange(n)[None, :] + n - 1
    return el[0][idx], el[1][idx], pt[0][idx + 1] - pt[0][idx], pt[1][idx + 1] - pt[1][idx]


def contact(tire, soil, load, speed_kt):
    """Drag [lb] and axle height [in] of one case (dicts of floats; x is a numpy array)."""
    x = np.asarray(tire["spring_x_in"], dtype=float)
    rr, b0, q1, q2, mu0 = (
        tire["radius_in"],
        tire["width_in"],
        tire["q1_lb_in"],
        tire["q2_lb_in2"],
        tire["friction"],
    )
    dx = x[1] - x[0]
    sin_t = np.sqrt(1 - (x / rr) ** 2)
    geo = x / (rr * sin_t)
    g1, g2, s1, s2 = kernels(soil, speed_kt, x)

    def parts(u):
        w, h = u[:-1], u[-1]
        wp = np.maximum(w, 0)
        e = wp * wp
        f = q1 * e + q2 * e * e / sin_t
        root_ = np.sqrt(np.maximum(b0 - e, 0.25 * b0))
        p = np.where(e <= b0 / 2, wp * (q1 + q2 * e / sin_t) / (2 * root_ * dx), f / (b0 * dx))
        p, f = np.where(w > 0, p, 0), np.where(w > 0, f, 0)
        c = np.linalg.solve(np.eye(x.size) + s2 * p[None, :], mu0 + geo - s1 @ p)
        z = g1 @ p + g2 @ (c * p)
        return w, h, p, f, c, z

    def res(u):
        w, h, _p, f, _c, z = parts(u)
        return np.append(np.where(w >= 0, w * w, w) + z - (rr * sin_t - h), (f.sum() - load) / load)

    lo, hi = 0.0, b0 / 2
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        e = np.maximum(mid - rr * (1 - sin_t), 0)
        lo, hi = (mid, hi) if (q1 * e + q2 * e * e / sin_t).sum() < load else (lo, mid)
    e0 = mid - rr * (1 - sin_t)
    u0 = np.append(np.where(e0 > 0, np.sqrt(np.maximum(e0, 0)), e0), rr - mid - 1.0)
    sol = root(res, u0, method="hybr", tol=1e-12)
    _w, h, _p, f, c, _z = parts(sol.x)
    return float((c * f).sum()), float(h)

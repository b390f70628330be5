"""Plain NumPy/SciPy implementation of Model A, written independently of the JAX code.

It integrates min(p(t), P) directly with QUADPACK (scipy.integrate.quad), finds
the cap crossings by dense sampling + brentq, and solves the one-tire
equilibrium with brentq along the same monotone path (dtheta, then theta).
Scalar Python, one case at a time: the oracle for the tests and the baseline of
the benchmarks. Units as in the spec: in, lb, psi, kt, slug/ft^3.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from scipy.integrate import quad
from scipy.optimize import brentq, minimize_scalar

KT = 1852.0 / 3600.0 / 0.3048  # ft/s per knot


def dynamic_q(rho, v_kt):
    return rho * (KT * v_kt) ** 2 / 288.0


def bekker_integral(theta, dtheta, n):
    a = theta + dtheta
    if dtheta <= 0:
        return 0.0

    # Substitute s = a - t: (cos t - cos a)^n = s^n * smooth; QUADPACK's algebraic weight handles it.
    def smooth(s):
        if s == 0.0:
            g = math.sin(a)
        else:
            g = 2.0 * math.sin(a - 0.5 * s) * math.sin(0.5 * s) / s
        return g**n * math.cos(a - s)

    val, _ = quad(smooth, 0.0, dtheta, weight="alg", wvar=(n, 0.0), epsabs=0.0, epsrel=1e-13, limit=200)
    return val


def forces(r, b, p_i, p_c, k_c, k_phi, n, rho, v_kt, theta, dtheta):
    """(F_x, F_z, all_capped) from the general equations 20, 21 by direct quadrature."""
    P = p_i + p_c
    k = k_phi + k_c / b
    q = dynamic_q(rho, v_kt)
    a = theta + dtheta
    if dtheta <= 0:
        return 0.0, 2 * P * r * b * math.sin(theta), q > 0

    def p(t):
        z = r * (math.cos(t) - math.cos(a))
        return k * max(z, 0.0) ** n + q * math.sin(t) ** 2

    def excess(t):
        return p(t) - P

    ts = np.linspace(theta, a, 4001)
    zs = np.maximum(r * (np.cos(ts) - np.cos(a)), 0.0)
    ex = k * zs**n + q * np.sin(ts) ** 2 - P
    cuts = [theta]
    for i in range(len(ts) - 1):
        if (ex[i] > 0) != (ex[i + 1] > 0):
            cuts.append(brentq(excess, ts[i], ts[i + 1], xtol=1e-15, rtol=1e-15))
    cuts.append(a)
    fx = 0.0
    fz = 2 * P * r * b * math.sin(theta)
    all_capped = True
    for lo, hi in itertools.pairwise(cuts):
        if hi <= lo:
            continue
        if excess(0.5 * (lo + hi)) > 0:
            fx += P * r * b * (math.cos(lo) - math.cos(hi))
            fz += P * r * b * (math.sin(hi) - math.sin(lo))
        else:
            all_capped = False
            opts = {"epsabs": 1e-16 * P * r * b, "epsrel": 1e-13, "limit": 200}
            fx += r * b * quad(lambda t: p(t) * math.sin(t), lo, hi, **opts)[0]
            fz += r * b * quad(lambda t: p(t) * math.cos(t), lo, hi, **opts)[0]
    return fx, fz, all_capped


def critical_q(r, P, k, n, theta, dtheta):
    """q_cr [psi] = max over t in [theta, a] of (P - k Z(t)^n) / sin^2 t (inf where theta = 0).

    Dense sampling in t (linear, and geometric towards both ends of the arc), then scipy's bounded
    Brent around the best sample.
    """
    if theta <= 0:
        return math.inf
    a = theta + dtheta

    def h(t):
        z = 2.0 * r * np.sin(0.5 * (a + t)) * np.sin(0.5 * (a - t))  # r (cos t - cos a)
        static = np.where(z > 0, k * np.maximum(z, 1e-300) ** n, 0.0 if n > 0 else k)
        return (P - static) / np.sin(t) ** 2

    if dtheta <= 0:
        return float(h(np.asarray(theta)))
    frac = np.concatenate(
        [np.linspace(0, 1, 4001), np.geomspace(1e-16, 0.5, 3000), 1 - np.geomspace(1e-16, 0.5, 3000)]
    )
    t = np.unique(theta + dtheta * frac)
    values = h(t)
    j = int(np.argmax(values))
    best = float(values[j])
    lo, hi = t[max(j - 1, 0)], t[min(j + 1, len(t) - 1)]
    if hi > lo:
        res = minimize_scalar(
            lambda x: -float(h(np.asarray(x))),
            bounds=(lo, hi),
            method="bounded",
            options={"xatol": 1e-16 * max(abs(hi), 1e-300)},
        )
        best = max(best, -res.fun)
    return best


def equilibrium(r, b, p_i, p_c, k_c, k_phi, n, rho, load, v_kt, max_deflection=None):
    """Solve F_z = load; returns dict(drag, sinkage, theta, dtheta) or None if overloaded."""
    P = p_i + p_c
    k = k_phi + k_c / b
    dmax = 0.9 * b if max_deflection is None else max_deflection
    z0 = (P / k) ** (1.0 / n)
    if z0 >= r:
        s_flat, theta_lim = math.pi / 2, 0.0
    else:
        s_flat = math.acos(1.0 - z0 / r)
        theta_lim = min(math.acos(1.0 - min(dmax / r, 1.0)), math.acos(z0 / r))

    def state(s):
        if s <= s_flat:
            return 0.0, s
        th = s - s_flat
        return th, math.acos(math.cos(th) - z0 / r) - th

    def fz_minus_load(s):
        th, dth = state(s)
        return forces(r, b, p_i, p_c, k_c, k_phi, n, rho, v_kt, th, dth)[1] - load

    s_max = s_flat + theta_lim
    if fz_minus_load(s_max) < 0:
        return None
    if load == 0:
        s = 0.0
    else:
        s = brentq(fz_minus_load, 0.0, s_max, xtol=1e-15, rtol=1e-15, maxiter=200)
    th, dth = state(s)
    fx, fz, capped = forces(r, b, p_i, p_c, k_c, k_phi, n, rho, v_kt, th, dth)
    return {
        "drag_lb": fx,
        "vertical_lb": fz,
        "sinkage_in": r * (math.cos(th) - math.cos(th + dth)),
        "theta_rad": th,
        "dtheta_rad": dth,
        "above_critical": capped and th > 0,
    }

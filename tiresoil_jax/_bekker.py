"""Model A: Bekker sinkage and dynamic soil pressure on a flattening tire.

Pure functions of scalars (vmap them, or use the batched public entry points).
Angles in radians, lengths in inches, pressures in psi, forces in lb, speed in
knots. Spec: ``01-bekker-tire-forces.md``.

Geometry: the flat spans -theta..theta; the front arc theta..a, a = theta + dtheta,
touches the soil; depth below the undisturbed surface Z(t) = r (cos t - cos a).
The pressure on the arc is p(t) = k Z^n + q sin^2 t, capped at P = p_i + p_c.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._roots import bracketed_newton
from ._units import FT_S_PER_KNOT, dynamic_pressure_psi

# Quadrature for J(t) = int_t^a (cos u - cos a)^n cos u du. Near u = a the
# integrand behaves like (a - u)^n, not smooth for non-integer n, so we map
# s = a - u = S w^5 and use Gauss-Legendre in w: the integrand becomes
# w^(5n + 4) x smooth, and 20 nodes give < 2e-13 relative error for every
# n in [0, 2] (checked against scipy's algebraic-weight QUADPACK rule).
_GRADE = 5
_GL_X, _GL_W = np.polynomial.legendre.leggauss(20)
_W01 = 0.5 * (_GL_X + 1.0)
_NODE_FRACTION = _W01**_GRADE
_NODE_WEIGHT = 0.5 * _GL_W * _GRADE * _W01 ** (_GRADE - 1)

# Cells of the grid that locates where p(t) crosses P.
_CAP_CELLS = 16
_ROOT_STEPS = 4
_EXTREMUM_STEPS = 3


def _safe_pow(x, e):
    """x^e for x >= 0 with 0^e = 0 (e > 0), 0^0 = 1, and finite gradients at x = 0."""
    positive = x > 0
    x_safe = jnp.where(positive, x, 1.0)
    at_zero = jnp.where(e == 0, 1.0, 0.0)
    return jnp.where(positive, jnp.exp(e * jnp.log(x_safe)), at_zero)


def _tire_soil_scalars(tire, soil):
    """(r, b, P = p_i + p_c, k = k_phi + k_c / b, n) of a tire on a soil."""
    r, b = tire.radius_in, tire.width_in
    P = tire.inflation_psi + tire.carcass_psi
    k = soil.k_phi + soil.k_c / b
    return r, b, P, k, soil.n


def cos_difference(t, a):
    """cos t - cos a without cancellation: 2 sin((a+t)/2) sin((a-t)/2)."""
    return 2.0 * jnp.sin(0.5 * (a + t)) * jnp.sin(0.5 * (a - t))


def sin_difference(u, v):
    """sin v - sin u without cancellation."""
    return 2.0 * jnp.cos(0.5 * (u + v)) * jnp.sin(0.5 * (v - u))


def sin_cubed_integral(u, v):
    """int_u^v sin^3 t dt = (cos u - cos v) [sin^2 u + sin^2 v + 1 - cos u cos v] / 3, cancellation-free."""
    one_minus_cc = jnp.sin(0.5 * (v - u)) ** 2 + jnp.sin(0.5 * (u + v)) ** 2
    return cos_difference(u, v) * (jnp.sin(u) ** 2 + jnp.sin(v) ** 2 + one_minus_cc) / 3.0


def flat_depth_in(tire, soil):
    """Z0 = (P / k)^(1/n): the depth at which static soil pressure reaches P [in].

    This is the rut depth of a flattened tire. For n = 0 it is +inf when k < P
    (the soil never pushes back hard enough to flatten the tire) and 0 when k > P.
    """
    _, _, P, k, n = _tire_soil_scalars(tire, soil)
    return jnp.exp(jnp.log(P / k) / n)


def arc_from_flat(theta, z0_over_r):
    """Front-arc angle dtheta of a flattened tire (Eq. 19), without cancellation.

    cos a = cos theta - Z0/r, written as a = 2 asin(sqrt(sin^2(theta/2) + Z0/(2r))).
    """
    half = jnp.sin(0.5 * theta)
    a = 2.0 * jnp.arcsin(jnp.sqrt(jnp.clip(half * half + 0.5 * z0_over_r, 0.0, 1.0)))
    return a - theta


def _arc_integral(t, a, n):
    """J(t) = int_t^a (cos u - cos a)^n cos u du, for t <= a (broadcasting)."""
    t, a, n = jnp.broadcast_arrays(*(jnp.asarray(x, dtype=float) for x in (t, a, n)))
    span = a - t
    nonempty = span > 0
    span_safe = jnp.where(nonempty, span, 1.0)
    s = span_safe[..., None] * _NODE_FRACTION
    base = 2.0 * jnp.sin(a[..., None] - 0.5 * s) * jnp.sin(0.5 * s)
    integrand = _safe_pow(base, n[..., None]) * jnp.cos(a[..., None] - s)
    value = span_safe * jnp.sum(_NODE_WEIGHT * integrand, axis=-1)
    return jnp.where(nonempty, value, 0.0)


def bekker_integral(theta, dtheta, n):
    """I(theta, dtheta; n) = int_theta^(theta+dtheta) [cos t - cos(theta+dtheta)]^n cos t dt.

    Any real n in [0, 2]; broadcasts over theta, dtheta, n (radians). Smooth in
    all three arguments, with exact gradients (the paper's Fig. 2 carpet).
    """
    theta = jnp.asarray(theta, dtype=float)
    return _arc_integral(theta, theta + jnp.asarray(dtheta, dtype=float), n)


def static_forces(tire, soil, theta, dtheta):
    """Static soil forces (F_sx, F_sz) [lb] on a tire in state (theta, dtheta), Eqs. 8, 9.

    F_sx = b k Z(theta)^(n+1) / (n+1) (= b k Z0^(n+1)/(n+1) once flattened),
    F_sz = 2 P r b sin(theta) + k r^(n+1) b I(theta, dtheta; n).
    """
    r, b, P, k, n = _tire_soil_scalars(tire, soil)
    a = theta + dtheta
    z_max = r * cos_difference(theta, a)
    fx = b * k * _safe_pow(z_max, n + 1.0) / (n + 1.0)
    fz = 2.0 * P * r * b * jnp.sin(theta) + k * _safe_pow(r, n + 1.0) * b * _arc_integral(theta, a, n)
    return fx, fz


def dynamic_forces(tire, soil, speed_kt, theta, dtheta):
    """Unlimited dynamic soil forces (F_dx, F_dz) [lb], Eqs. 12, 13.

    Valid to add to the static forces only while no pressure exceeds P; the
    general, capped forces are ``soil_forces``.
    """
    r, b = tire.radius_in, tire.width_in
    q = dynamic_pressure_psi(soil.density_slug_ft3, speed_kt)
    a = theta + dtheta
    # Eq. 12 {[cos^3 a - cos^3 theta]/3 - cos a + cos theta} is int_theta^a sin^3 t dt.
    fx = q * r * b * sin_cubed_integral(theta, a)
    fz = q * r * b * (jnp.sin(a) ** 3 - jnp.sin(theta) ** 3) / 3.0
    return fx, fz


class SoilForces(NamedTuple):
    """Capped soil forces on one tire state (all leaves share the input's shape)."""

    drag_lb: jax.Array  #: F_x, soil retarding force [lb]
    vertical_lb: jax.Array  #: F_z, soil vertical reaction [lb]
    dtheta2_rad: jax.Array  #: capped zone next to the flat, theta..theta+dtheta2
    dtheta1_rad: jax.Array  #: capped zone at the soil surface, a-dtheta1..a
    above_critical: jax.Array  #: the whole arc is capped (V_g >= V_cr)
    capped_mid_zone: jax.Array  #: an interior capped zone that touches neither end (bool)


def _excess(t, a, k, n, q, P, r):
    """f(t) = k Z(t)^n + q sin^2 t - P: positive where the pressure cap is active."""
    z = r * jnp.maximum(cos_difference(t, a), 0.0)
    return k * _safe_pow(z, n) + q * jnp.sin(t) ** 2 - P


def _excess_slope(t, a, k, n, q, P, r):
    z = r * jnp.maximum(cos_difference(t, a), 0.0)
    z_safe = jnp.maximum(z, jnp.finfo(z.dtype).tiny ** 0.25)
    static = jnp.where(n == 0, 0.0, k * n * jnp.exp((n - 1.0) * jnp.log(z_safe)))
    return jnp.sin(t) * (2.0 * q * jnp.cos(t) - r * static)


def _soil_forces_scalar(r, b, P, k, n, q, theta, dtheta):
    """Capped forces for scalar inputs; see ``soil_forces``."""
    dtype = jnp.result_type(float)
    a = theta + dtheta
    sg = jax.lax.stop_gradient
    args = tuple(sg(x) for x in (a, k, n, q, P, r))

    def f(t):
        return _excess(t, *args)

    def f_and_df(t):
        return f(t), _excess_slope(t, *args)

    def df_and_ddf(t):
        return jax.jvp(lambda x: _excess_slope(x, *args), (t,), (jnp.ones_like(t),))

    # Where does the capped set {f > 0} start and stop? Sample f on a grid, then
    # refine each sign change. The breakpoints need no gradient: min(p, P) is
    # continuous there, so d(force)/d(breakpoint) = 0 (Leibniz rule).
    t0, step = sg(theta), sg(dtheta) / _CAP_CELLS

    def node(i):  # grid node i by arithmetic: a batched gather would cost more than f itself
        return t0 + step * i.astype(dtype)

    grid = t0 + step * jnp.arange(_CAP_CELLS + 1, dtype=dtype)
    g = f(grid)
    capped = g > 0
    start_capped, end_capped = capped[0], capped[-1]
    change = capped[:-1] != capped[1:]
    any_change = jnp.any(change)
    i_first = jnp.argmax(change)
    i_last = _CAP_CELLS - 1 - jnp.argmax(change[::-1])

    # No sign change on the grid: a narrow zone of the other sign can still hide
    # around the grid extremum (just below V_cr, say). Refine that extremum.
    j = jnp.where(start_capped, jnp.argmin(g), jnp.argmax(g))
    j_lo = jnp.clip(j - 1, 0, _CAP_CELLS)
    j_hi = jnp.clip(j + 1, 0, _CAP_CELLS)
    interior = (j > 0) & (j < _CAP_CELLS)
    t_ext = bracketed_newton(df_and_ddf, node(j_lo), node(j_hi), _EXTREMUM_STEPS)
    t_ext = jnp.where(interior, t_ext, node(j))
    hidden = (~any_change) & interior & ((f(t_ext) > 0) != start_capped)

    lo1 = jnp.where(hidden, node(j_lo), node(i_first))
    hi1 = jnp.where(hidden, t_ext, node(i_first + 1))
    lo2 = jnp.where(hidden, t_ext, node(i_last))
    hi2 = jnp.where(hidden, node(j_hi), node(i_last + 1))
    lo = jnp.stack([lo1, lo2])
    hi = jnp.stack([hi1, hi2])
    # Start Newton from the secant point of the bracket (error O(h^2) already).
    f_lo, f_hi = f(lo), f(hi)
    denom = jnp.where(f_hi != f_lo, f_hi - f_lo, 1.0)
    x0 = jnp.clip(lo - f_lo * (hi - lo) / denom, jnp.minimum(lo, hi), jnp.maximum(lo, hi))
    roots = jax.vmap(lambda l, h, x: bracketed_newton(f_and_df, l, h, _ROOT_STEPS, x0=x))(lo, hi, x0)
    has_roots = any_change | hidden
    c1 = jnp.where(has_roots, sg(roots[0]), a)
    c2 = jnp.where(has_roots, sg(roots[1]), a)
    two_roots = has_roots & (hidden | (i_first != i_last))

    # Segments [theta, c1], [c1, c2], [c2, a] and whether each is capped.
    lower = jnp.stack([theta, c1, c2])
    upper = jnp.stack([c1, c2, a])
    seg_capped = jnp.stack([start_capped, ~start_capped, jnp.where(two_roots, start_capped, end_capped)])

    z_lower = r * cos_difference(lower, a)
    z_upper = r * cos_difference(upper, a)
    j_lower = _arc_integral(lower, a, n)
    j_upper = jnp.concatenate([j_lower[1:], jnp.zeros((1,), dtype)])

    d_cos = cos_difference(lower, upper)  # cos u - cos v
    d_sin = sin_difference(lower, upper)  # sin v - sin u
    open_x = b * k * (_safe_pow(z_lower, n + 1.0) - _safe_pow(z_upper, n + 1.0)) / (n + 1.0) + q * r * b * (
        sin_cubed_integral(lower, upper)
    )
    open_z = k * _safe_pow(r, n + 1.0) * b * (j_lower - j_upper) + q * r * b * d_sin * (
        jnp.sin(upper) ** 2 + jnp.sin(upper) * jnp.sin(lower) + jnp.sin(lower) ** 2
    ) / 3.0
    cap_x = P * r * b * d_cos
    cap_z = P * r * b * d_sin

    fx = jnp.sum(jnp.where(seg_capped, cap_x, open_x))
    fz = 2.0 * P * r * b * jnp.sin(theta) + jnp.sum(jnp.where(seg_capped, cap_z, open_z))

    above = start_capped & ~has_roots
    dtheta2 = jnp.where(start_capped, jnp.where(above, dtheta, c1 - theta), 0.0)
    dtheta1 = jnp.where(end_capped & ~above, a - c2, 0.0)
    mid = two_roots & ~start_capped
    return SoilForces(fx, fz, dtheta2, dtheta1, above, mid)


def soil_forces(tire, soil, speed_kt, theta, dtheta) -> SoilForces:
    """General (capped) soil forces, Eqs. 20-23, on a tire in state (theta, dtheta).

    F_x = r b int_theta^a min(p, P) sin t dt,
    F_z = 2 P r b sin(theta) + r b int_theta^a min(p, P) cos t dt,
    with p(t) = k Z^n + q sin^2 t. The capped zones are located by root-finds;
    the integrals are exact piecewise closed forms plus the Bekker integral.
    All arguments broadcast; the result's leaves have the broadcast shape.
    """
    r, b, P, k, n = _tire_soil_scalars(tire, soil)
    q = dynamic_pressure_psi(soil.density_slug_ft3, speed_kt)
    args = jnp.broadcast_arrays(*(jnp.asarray(x, dtype=float) for x in (r, b, P, k, n, q, theta, dtheta)))
    shape = args[0].shape
    flat = [x.reshape(-1) for x in args]
    out = jax.vmap(_soil_forces_scalar)(*flat)
    return SoilForces(*(x.reshape(shape) for x in out))


def _critical_q_scalar(P, k, n, r, theta, dtheta):
    """q_cr = max over the arc of (P - k Z^n) / sin^2 t (inf if the tire is not flattened)."""
    sg = jax.lax.stop_gradient
    a = theta + dtheta

    def h(t, a, k, n, P, r):
        z = r * jnp.maximum(cos_difference(t, a), 0.0)
        s = jnp.sin(t)
        return (P - k * _safe_pow(z, n)) / (s * s)

    cells = 2 * _CAP_CELLS
    t0, step = sg(theta), sg(dtheta) / cells
    grid = t0 + step * jnp.arange(1, cells + 1, dtype=t0.dtype)
    args = tuple(sg(x) for x in (a, k, n, P, r))
    values = h(grid, *args)
    j = jnp.argmax(values) + 1  # node index (node 0 = theta is left out: sin(theta) may be 0)

    def node(i):  # arithmetic, not a batched gather
        return t0 + step * i.astype(t0.dtype)

    lo = node(jnp.maximum(j - 1, 1))
    hi = node(jnp.minimum(j + 1, cells))

    def dh(t):
        return jax.jvp(lambda x: h(x, *args), (t,), (jnp.ones_like(t),))[1]

    def dh_ddh(t):
        return jax.jvp(dh, (t,), (jnp.ones_like(t),))

    interior = (j > 1) & (j < cells)
    t_star = jnp.where(interior, bracketed_newton(dh_ddh, lo, hi, _EXTREMUM_STEPS), node(j))
    t_star = sg(jnp.where(jnp.isfinite(t_star), t_star, node(j)))
    q_cr = h(t_star, a, k, n, P, r)
    return jnp.where(theta > 0, q_cr, jnp.inf)


def critical_speed_kt(tire, soil, theta, dtheta):
    """V_cr [kt]: the ground speed at which the whole front arc of state (theta, dtheta) is capped.

    Above it the forces are Eqs. 14, 15 (F_x = P b Z0). A tire that is not
    flattened (theta = 0) has V_cr = inf: near the bottom point the dynamic
    pressure q sin^2 t vanishes while the static pressure stays below P.
    """
    r, _b, P, k, n = _tire_soil_scalars(tire, soil)
    args = jnp.broadcast_arrays(*(jnp.asarray(x, dtype=float) for x in (P, k, n, r, theta, dtheta)))
    shape = args[0].shape
    q_cr = jax.vmap(_critical_q_scalar)(*(x.reshape(-1) for x in args)).reshape(shape)
    rho = jnp.asarray(soil.density_slug_ft3, dtype=float)
    return jnp.sqrt(288.0 * q_cr / rho) / FT_S_PER_KNOT

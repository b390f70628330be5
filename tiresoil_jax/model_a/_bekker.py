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

from .._core import fastmath as fm
from .._core.numerics import gauss_legendre
from .._core.pytree import broadcast_batch
from .._core.roots import newton_step
from .._core.shapes import BatchFloat, BatchInput
from .._core.units import dynamic_pressure_psi, speed_from_dynamic_pressure_kt
from ._params import BekkerSoil, Tire

# Quadrature for J(t) = int_t^a (cos u - cos a)^n cos u du. Near u = a the
# integrand behaves like (a - u)^n, not smooth for non-integer n, so we map
# s = a - u = S w^5 and use Gauss-Legendre in w: the integrand becomes
# w^(5n + 4) x smooth, and 20 nodes give < 2e-13 relative error for every
# n in [0, 2] (checked against scipy's algebraic-weight QUADPACK rule).
_GRADE = 5
# Open blocks narrower than this many ulps of their angle take the thin form (_graded_integral):
# 2^16 in float64 (value dropped <= 3e-11 P r b), 8 in float32 (near its round-off).
_THIN_ULPS = 2.0**16
_THIN_ULPS_FLOAT32 = 8.0
_W01, _GL_W01 = gauss_legendre(20, 0.0, 1.0)
_NODE_FRACTION = _W01**_GRADE
_NODE_WEIGHT = _GL_W01 * _GRADE * _W01 ** (_GRADE - 1)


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
    return 2.0 * fm.sin(0.5 * (a + t)) * fm.sin(0.5 * (a - t))


def sin_difference(u, v):
    """sin v - sin u without cancellation."""
    return 2.0 * fm.cos(0.5 * (u + v)) * fm.sin(0.5 * (v - u))


def sin_cubed_integral(u, v):
    """int_u^v sin^3 t dt = (cos u - cos v) [sin^2 u + sin^2 v + 1 - cos u cos v] / 3, cancellation-free."""
    one_minus_cc = fm.sin(0.5 * (v - u)) ** 2 + fm.sin(0.5 * (u + v)) ** 2
    return cos_difference(u, v) * (fm.sin(u) ** 2 + fm.sin(v) ** 2 + one_minus_cc) / 3.0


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
    half = fm.sin(0.5 * theta)
    a = 2.0 * fm.arcsin(jnp.sqrt(jnp.clip(half * half + 0.5 * z0_over_r, 0.0, 1.0)))
    return a - theta


def _arc_integral(t, a, n):
    """J(t) = int_t^a (cos u - cos a)^n cos u du, for t <= a <= t + pi (broadcasting): the graded rule
    from the surface, where the depth w_up = cos a - cos a is 0."""
    t, a, n = jnp.broadcast_arrays(*(jnp.asarray(x, dtype=float) for x in (t, a, n)))
    s_a, c_a = fm.sincos(a)
    return _graded_integral(a, a - t, jnp.zeros_like(a), s_a, c_a, n)


def _graded_integral(t_up, span, w_up, s_up, c_up, n, w_lo=None):
    """int_(t_up - span)^t_up (cos u - cos a)^n cos u du, with w_up = cos t_up - cos a >= 0.

    The graded rule in s = t_up - u (see the node table above). At a node the depth is
    w_up + (cos(t_up - s) - cos t_up) = w_up + 2 sin(t_up - s/2) sin(s/2): two non-negative terms
    (t_up <= pi/2), so no cancellation when w_up is tiny or zero (t_up = a). span >= 0, <= t_up.

    ``w_lo``: the depth of the root that ends the block below, for its tangent when the span is
    thinner than the angles resolve (``_THIN_ULPS``; without ``w_lo``, only an empty span is
    thin). As n -> 0 the static pressure k Z^n rises from 0 to nearly P within a depth
    ~ (P/k)^(1/n) of the surface, far below what the angles resolve: that open run is empty
    (J = 0), yet it moves with a, dJ = W(lo)^n cos(lo) d(span) (Leibniz at its lower end).
    Dropping that share made the forces' tangent about half the true one (Newton then converged
    only linearly: NOT_CONVERGED) and gradients up to 100 % off for n < 0.1.
    """
    c_block = c_up
    if w_lo is None:
        nonempty = span > 0
    else:
        # A block thinner than _THIN_ULPS ulps of its angle is taken as empty. Its depths come from
        # angles that are a few ulps off, so the nodes' depths w' missed the true ones (1e-21 on a
        # measured case, 1e-16 from the angles): the value is negligible either way, but for
        # n -> 0 the tangent, which scales as w'^n, was 10-20 % off. The thin form below takes
        # w_lo, the root's own depth. Dropping the value moves the forces by at most
        # _THIN_ULPS eps t_up P r b (3e-11 of P r b in float64).
        eps = float(jnp.finfo(span.dtype).eps)
        nonempty = span > (_THIN_ULPS if eps < 1e-10 else _THIN_ULPS_FLOAT32) * eps * t_up
    span_safe = jnp.where(nonempty, span, 1.0)
    s = span_safe[..., None] * _NODE_FRACTION
    s_h, c_h = fm.sincos_reduced_inline(0.5 * s)  # the nodes: one consumer
    s_up, c_up, w_up = s_up[..., None], c_up[..., None], w_up[..., None]
    base = w_up + 2.0 * s_h * (s_up * c_h - c_up * s_h)
    cos_u = c_up * (1.0 - 2.0 * s_h * s_h) + 2.0 * s_up * s_h * c_h
    integrand = _safe_pow(base, jnp.asarray(n)[..., None]) * cos_u
    # The weighted sum written out in a fixed order, not a dot: XLA:CPU's matrix-vector product
    # picks its summation order by the batch's shape, so a case's forces changed in the last ulp
    # with the batch it was in (a two-process sweep differed from the one-process one). Nor a
    # batched reduction: XLA:CPU sends those to its YNN fusions, which ran this 20x slower.
    total = integrand[..., 0] * _NODE_WEIGHT[0]
    for i in range(1, _NODE_WEIGHT.shape[0]):
        total = total + integrand[..., i] * _NODE_WEIGHT[i]
    thin = 0.0 if w_lo is None else span * _safe_pow(w_lo, n) * c_block  # 0, with that tangent
    return jnp.where(nonempty, span_safe * total, thin)


def bekker_integral(theta: BatchInput, dtheta: BatchInput, n: BatchInput) -> BatchFloat:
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
    fz = 2.0 * P * r * b * fm.sin(theta) + k * _safe_pow(r, n + 1.0) * b * _arc_integral(theta, a, n)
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
    fz = q * r * b * (fm.sin(a) ** 3 - fm.sin(theta) ** 3) / 3.0
    return fx, fz


class SoilForces(NamedTuple):
    """Capped soil forces on one tire state (all leaves share the input's shape)."""

    drag_lb: jax.Array  #: F_x, soil retarding force [lb]
    vertical_lb: jax.Array  #: F_z, soil vertical reaction [lb]
    dtheta2_rad: jax.Array  #: capped zone next to the flat, theta..theta+dtheta2
    dtheta1_rad: jax.Array  #: capped zone at the soil surface, a-dtheta1..a
    above_critical: jax.Array  #: the whole arc is capped (V_g >= V_cr)
    capped_mid_zone: jax.Array  #: an interior capped zone that touches neither end (bool)


#: The float fields of ``SoilForces``: what a solve moves along a tangent, and what has tangents.
FORCE_FLOATS = ("drag_lb", "vertical_lb", "dtheta2_rad", "dtheta1_rad")


# --- where the pressure cap is active -------------------------------------------------------
#
# In the depth coordinate w = cos t - cos a (0 at the soil surface t = a, w_m = cos theta - cos a
# at the flat) the excess pressure has no trigonometry:
#     f(w) = p - P = A w^n + q sin^2 t - P,   A = k r^n,   sin^2 t = sin^2 a - w (w + 2 cos a),
#     df/dw = n A w^(n-1) - 2 q (w + cos a),   d2f/dw2 = n (n-1) A w^(n-2) - 2 q.
# d2f/dw2 is non-increasing in w for every n in [0, 2] (its w-term has the sign of n (n-1)(n-2)
# times w^(n-3)), so f is convex on [0, w_i] and concave on [w_i, w_m], with w_i in closed form.
# df/dw is then increasing, then decreasing, with at most one root on each side of w_i: f has at
# most three monotone pieces (decreasing, increasing, decreasing) and one cap crossing on each.
# (The 16-cell sign grid used before missed narrow capped zones and mislocated crossings near the
# surface, where df/dw = inf for n < 1: forces off by up to 2e-4 relative, marked OK.)

_CRIT_STEPS = 8  # Newton steps of the critical points, in log w (no straggler loop)
_FIXED_STEPS = 4  # bracketed Newton steps every lane takes; stragglers continue in a while loop
_MAX_STEPS = 80
_FLOOR_POWER = 0.9  # roots below tiny^0.9 x a bracket's depth (1e-277 in float64) are the surface itself
_ROUND_SLACK = 1e-13  # relative, at least 8 eps: targets this close outside the bracket are clipped in
# The log-depth Newton candidate is taken where d phi / ds > (1 - _LOG_SLOPE) n, i.e. phi is nearly the
# power law's straight line; elsewhere the quadratic model in w (random equilibrium states: at most
# 5 steps for every crossing; with the log candidate wherever d phi / ds > 0 and a linear model
# in w, 11-16, on a near-flat phi, the log step overshot by orders of magnitude).
_LOG_SLOPE = 0.1
_LOG_XTOL = 1e-11  # relative step (at least 64 eps); the forces depend on a crossing only to second order


def _excess_w(w, A, n, q, P, ca, sa2):
    """f(w) = A w^n + q sin^2 t - P (see above); w >= 0."""
    return A * _safe_pow(w, n) + q * (sa2 - w * (w + 2.0 * ca)) - P


def _excess_w_slopes(w, A, n, q, ca):
    """(df/dw, d2f/dw2), with the w -> 0 limits of the static terms for every n."""
    positive = w > 0
    w_safe = jnp.where(positive, w, 1.0)
    wn1 = jnp.exp((n - 1.0) * jnp.log(w_safe))  # w^(n-1)
    inf = jnp.inf
    d1_at_0 = jnp.where(n == 0, 0.0, jnp.where(n < 1, inf, jnp.where(n == 1, A, 0.0)))
    d2_at_0 = jnp.where((n == 0) | (n == 1), 0.0, jnp.where(n == 2, 2.0 * A, jnp.where(n < 1, -inf, inf)))
    d1_static = jnp.where(positive, n * A * wn1, d1_at_0)
    d2_static = jnp.where(positive, n * (n - 1.0) * A * wn1 / w_safe, d2_at_0)
    return d1_static - 2.0 * q * (w + ca), d2_static - 2.0 * q


def _secant(lo, hi, f_lo, f_hi):
    """The secant point of a bracket (unclipped; not finite when f_lo = f_hi is infinite)."""
    return lo - f_lo * (hi - lo) / jnp.where(f_hi != f_lo, f_hi - f_lo, 1.0)


def _slope_roots(A, n, q, ca, w_h, wm):
    """Log-depths (s1, s2) of the roots of f' = n A w^(n-1) - 2 q (w + cos a): s1 on [0, w_h] (where
    f' rises through 0: 1 < n <= 2), s2 on [w_h, w_m] (where it falls through 0). Only meaningful
    where the caller found that sign change; no gradient (callers stop it).

    For w > 0, f' has the sign of g(s) = C + (n-1) s - log(e^s + cos a), s = log w, C = log(nA/2q),
    which is concave in s. Newton on a concave function from a point where it is negative moves
    towards the root and never passes it, so no bracket is needed, only such a start:
    s1 from (log cos a - C)/(n-1), where g <= 0 as -log(w + cos a) <= -log cos a; s2 from log w_m,
    or the closer of C/(2-n) (-log(w + cos a) <= -s) and, for n < 1, (C - log cos a)/(1-n), which
    bracket the root on the side of its asymptotes. (Newton in w on f' itself crawled for n < 1,
    where f' ~ w^(n-1): a factor 2.4 in w per step, so the maximum of f could be left far from the
    fixed steps' reach and a capped run taken for open: forces off by 6 %.) n = 1: s2 in closed
    form. 8 steps leave a relative error below 1e-12 on 200,000 random states (tests).
    """
    dtype = wm.dtype
    tiny = jnp.finfo(dtype).tiny
    C = jnp.log(jnp.maximum(n * A, tiny)) - jnp.log(jnp.maximum(2.0 * q, tiny))
    log_ca = jnp.log(jnp.maximum(ca, tiny))
    log_wm = jnp.log(jnp.maximum(wm, tiny))
    log_wh = jnp.log(jnp.maximum(w_h, tiny))
    s1 = jnp.minimum((log_ca - C) / jnp.where(n > 1, n - 1.0, 1.0), log_wh)
    to_asymptote = C / jnp.where(n < 2, 2.0 - n, 1.0)
    s2 = jnp.where((n < 2) & (to_asymptote < log_wm) & (to_asymptote > log_wh), to_asymptote, log_wm)
    to_surface = (C - log_ca) / jnp.where(n < 1, 1.0 - n, 1.0)
    s2 = jnp.where((n < 1) & (to_surface < s2), to_surface, s2)
    s2 = jnp.where(n == 1, jnp.log(jnp.maximum(jnp.exp(C) - ca, tiny)), s2)
    s = jnp.stack([s1, s2])

    def step(_, s):
        w = jnp.exp(s)
        g = C + (n - 1.0) * s - jnp.log(w + ca)
        d_g = (n - 1.0) - w / (w + ca)
        s_new = s - g / jnp.where(d_g != 0, d_g, 1.0)
        return jnp.where(jnp.isfinite(s_new) & (d_g != 0), s_new, s)

    return jax.lax.fori_loop(0, _CRIT_STEPS, step, s)


def _crossing_xtol(dtype):
    """Relative step below which a crossing is converged: exp(log w) rounds, so a converged lane's
    steps are a few ulp, and the tolerance is at least 64 eps."""
    return max(_LOG_XTOL, 64 * float(jnp.finfo(dtype).eps))


def _crossing_step(parts, carry):
    """One bracketed step towards a crossing f(w) = A w^n - R(w) = 0 (R = P - q sin^2 t).

    Two candidates from the same powers: Newton in s = log w on phi = log(A w^n) - log R, which is
    nearly straight where the power law dominates (near the surface, small n: Newton in w on f
    crawls there, w^n being nearly a step), and the root of f's quadratic model in w (f, f', f''
    from the one power: f'' = n (n-1) A w^(n-2) - 2q), which is better where R varies fast (high
    speed, R near 0, where phi has a log singularity) and next to an extremum of f, where f' is
    small at the root (Newton from the secant start, on the far side of such a root, landed orders
    of magnitude short). The first is taken where w |R'| < _LOG_SLOPE n R, the second elsewhere
    (plain Newton where the model has no real root); a candidate outside the bracket gives
    bisection in w.

    Newton targets below tiny^0.9 x (the first hi) stop at that floor (a root that underflows,
    n -> 0): a run that thin carries nothing, and the next step, aimed lower again, has size 0.
    """
    w, lo, hi, sign_lo, top, last = carry  # depths; the bracket [lo, hi] holds the root
    xtol = _crossing_xtol(w.dtype)
    s = jnp.log(w)
    log_power = parts.log_A + parts.n * s  # log(A w^n): one exp, no pow, per step
    power = jnp.exp(log_power)
    R = parts.P - parts.q * (parts.sa2 - w * (w + 2.0 * parts.ca))
    d_R = 2.0 * parts.q * (w + parts.ca)
    fx = power - R
    same = jnp.where(fx > 0, 1.0, -1.0) == sign_lo
    lo = jnp.where(same, w, lo)
    hi = jnp.where(same, hi, w)
    R_safe = jnp.where(R > 0, R, 1.0)
    use_log = (R > 0) & (w * jnp.abs(d_R) < _LOG_SLOPE * parts.n * R)
    phi = log_power - jnp.log(R_safe)
    d_phi = parts.n - w * d_R / R_safe  # d phi / d s (the power's log-slope is n exactly)
    w_log = jnp.exp(s - phi / d_phi)
    d_f = parts.n * power / w - d_R
    d2_f = parts.n * (parts.n - 1.0) * (power / w) / w - 2.0 * parts.q
    # The model's root nearest w, in the form without cancellation; where w^(n-2) overflows (tiny w,
    # float32) or the model has no real root, Newton.
    disc = d_f * d_f - 2.0 * fx * d2_f
    root_disc = jnp.sqrt(jnp.where(disc > 0, disc, 0.0))
    denom = d_f + jnp.where(d_f < 0, -root_disc, root_disc)
    quadratic = (disc >= 0) & jnp.isfinite(disc) & (denom != 0)
    w_model = jnp.where(quadratic, w - 2.0 * fx / jnp.where(quadratic, denom, 1.0), w - fx / d_f)
    tiny = jnp.finfo(w.dtype).tiny  # (the floor stays a normal number in float32 too)
    floor = jnp.maximum(top * tiny**_FLOOR_POWER, tiny)
    w_newton = jnp.maximum(jnp.where(use_log, w_log, w_model), floor)
    # A target just outside is the root itself with round-off (exp(log w) need not be w): clipped,
    # not bisected, or a converged lane would be sent back half the bracket.
    slack = 1.0 + max(_ROUND_SLACK, 8 * float(jnp.finfo(w.dtype).eps))
    inside = jnp.isfinite(w_newton) & (w_newton >= lo / slack) & (w_newton <= hi * slack)
    w_new = jnp.where(inside, jnp.clip(w_newton, lo, hi), 0.5 * (lo + hi))
    # A step above the tolerance that spans half the bracket and is no shorter than half the last one
    # is round-off next to an extremum of f (f' ~ the noise of f): the candidates bounce between two
    # points (float32: 6 of 20,000 random equilibrium states, each holding its block's loop for all
    # 80 steps). Bisected instead; they then converge within 9 steps.
    size = jnp.abs(w_new - w)
    bounce = (hi - lo <= 2.0 * size) & (size > xtol * jnp.maximum(w_new, w)) & (size >= 0.5 * last)
    w_new = jnp.where(bounce, 0.5 * (lo + hi), w_new)
    w_new = jnp.where(fx == 0, w, w_new)
    moved = jnp.abs(w_new - w)
    return (w_new, lo, hi, sign_lo, top, moved), moved / jnp.maximum(w_new, w)


def _crossing_roots(parts, lo, hi, w0, sign_lo, active):
    """Crossings on brackets [lo, hi] of depths (arrays) where ``active`` (else hi).

    ``_FIXED_STEPS`` steps of ``_crossing_step`` from w0 in every lane, then a while loop for
    the lanes whose last step was above ``_LOG_XTOL`` (relative); it makes no pass when none is.
    No gradient (callers stop it).
    """
    xtol = _crossing_xtol(w0.dtype)
    carry = (w0, lo, hi, sign_lo, hi, jnp.full_like(w0, jnp.inf))
    carry = jax.lax.fori_loop(0, _FIXED_STEPS, lambda _, c: _crossing_step(parts, c)[0], carry)
    # One more step measures convergence (its size); it also improves the answer.
    carry, step = _crossing_step(parts, carry)

    def cond(state):
        _, step, i = state
        return jnp.any(active & (step > xtol)) & (i < _MAX_STEPS)

    def body(state):
        c, _, i = state
        c, step = _crossing_step(parts, c)
        return c, step, i + 1

    carry, _, _ = jax.lax.while_loop(cond, body, (carry, step, _FIXED_STEPS + 1))
    return jnp.where(active, carry[0], hi)


class _ExcessParts(NamedTuple):
    """f(w) = A w^n - R(w), R = P - q (sin^2 a - w (w + 2 cos a)): the crossings' constants."""

    log_A: jax.Array
    n: jax.Array
    q: jax.Array
    P: jax.Array
    ca: jax.Array
    sa2: jax.Array


def _cap_crossings(A, n, q, P, ca, sa2, wm):
    """Depths w1 <= w2 <= w3 in [0, w_m] that split the arc into four runs of one cap sign each.

    Each w_j is the crossing (f = 0) on the j-th monotone piece of f, or that piece's upper end
    when f keeps one sign there. All inputs are scalars without gradient. Returns (w, f).

    The root-finds run in s = log w on residuals whose sign is that of f (or f'), written so that
    the power law is linear in s: near the surface f ~ A w^n - R, and Newton in w on that converges
    slowly (bisection steps) for small n, where w^n is nearly a step; log(A w^n / R) = log A + n s
    - log R is nearly straight in s.
    """
    dtype = wm.dtype
    zero = jnp.zeros((), dtype)

    def slopes(w):
        return _excess_w_slopes(w, A, n, q, ca)

    # f' = n A w^(n-1) - 2 q (w + ca) has the sign of log(n A / 2q) + (n-1) log w - log(w + ca),
    # concave in log w with its maximum at w_h = ca (n-1)/(2-n): f' has at most one root on each
    # side of w_h (a closed form, where the inflection point of f needed a power).
    between = (n > 1) & (n < 2)
    w_h = jnp.where(between, ca * (n - 1.0) / jnp.where(between, 2.0 - n, 1.0), jnp.where(n >= 2, wm, 0.0))
    w_h = jnp.clip(w_h, 0.0, wm)

    # Critical points only split f into monotone pieces: an error d there can move a crossing only
    # where |f| = O(d^2), next to an extremum, so they take fixed steps without a straggler loop.
    d_0, d_i, d_m = slopes(jnp.stack([zero, w_h, wm]))[0]  # stacked: one copy in the program
    s_crit = _slope_roots(A, n, q, ca, w_h, wm)
    crit = jnp.clip(jnp.exp(s_crit), jnp.stack([zero, w_h]), jnp.stack([w_h, wm]))
    cp1 = jnp.where(d_0 >= 0, 0.0, jnp.where(d_i <= 0, w_h, crit[0]))
    cp2 = jnp.where(d_i <= 0, w_h, jnp.where(d_m >= 0, wm, crit[1]))
    cp1 = jnp.minimum(cp1, cp2)

    def f(w):
        return _excess_w(w, A, n, q, P, ca, sa2)

    # Crossings, one per monotone piece [0, cp1], [cp1, cp2], [cp2, w_m], from the secant point in w.
    knots = jnp.stack([zero, cp1, cp2, wm])
    f_knots = f(knots)
    lo, hi, f_lo, f_hi = knots[:-1], knots[1:], f_knots[:-1], f_knots[1:]
    active = ((f_lo > 0) != (f_hi > 0)) & (hi > lo)
    w0 = _secant(lo, hi, f_lo, f_hi)
    w0 = jnp.where(jnp.isfinite(w0) & (w0 > 0), jnp.clip(w0, lo, hi), 0.5 * (lo + hi))
    w0 = jnp.where(active, w0, hi)
    w0 = jnp.where(w0 > 0, w0, 1.0)  # inactive lanes at w = 0: any positive point, never used
    sign_lo = jnp.where(f_lo > 0, 1.0, -1.0)
    w_root = _crossing_roots(_ExcessParts(jnp.log(A), n, q, P, ca, sa2), lo, hi, w0, sign_lo, active)
    return w_root, f, active  # (hi where a piece has no crossing: _crossing_roots returns it there)


def _pick(values, index):
    """values[index] along the leading axis (index: an integer array of the trailing shape), as
    selects written out: XLA:CPU runs a batched gather far slower than these few selects."""
    out = values[-1]
    for i in range(values.shape[0] - 2, -1, -1):
        out = jnp.where(index == i, values[i], out)
    return out


def _open_static(is_open, t_knots, w_knots, s_knots, c_knots, n, w_roots):
    """Sum over the open runs of int (cos t - cos a)^n cos t dt, as at most two quadratures.

    The four runs (surface first) lie between the descending knots ``t_knots`` (a, t1, t2, t3,
    theta), whose depths w = cos t - cos a, sines and cosines are given. Consecutive open runs are
    merged (four runs hold at most two blocks); each block is integrated with the graded rule
    towards its upper (shallower) end, where the integrand may vanish like (a - t)^n. ``w_roots``:
    the knots' depths as the root-finds gave them (no gradient), for blocks thinner than the angles
    resolve (``_graded_integral``).
    """
    o = [is_open[i] for i in range(4)] + [jnp.zeros((), bool)]

    def first(flags):  # index of the first True of four flags (3 if none; callers mask that case)
        return jnp.where(flags[0], 0, jnp.where(flags[1], 1, jnp.where(flags[2], 2, 3)))

    start1 = first(o)
    end1 = first([o[j] & ~o[j + 1] & (j >= start1) for j in range(4)])
    second = [o[j] & (j > end1) for j in range(4)]
    start2 = first(second)
    end2 = jnp.where(o[3], 3, jnp.where(o[2], 2, jnp.where(o[1], 1, 0)))  # the last open run

    any1 = o[0] | o[1] | o[2] | o[3]
    any2 = second[0] | second[1] | second[2] | second[3]
    # Both blocks in one call of the rule (stacked): one copy of its 20 nodes in the program.
    start, end = jnp.stack([start1, start2]), jnp.stack([end1, end2])
    up = _pick(t_knots, start)
    span = jnp.where(jnp.stack([any1, any2]), up - _pick(t_knots, end + 1), 0.0)
    w_up, s_up, c_up = (_pick(v, start) for v in (w_knots, s_knots, c_knots))
    blocks = _graded_integral(up, span, w_up, s_up, c_up, n, w_lo=_pick(w_roots, end + 1))
    return blocks[0] + blocks[1]


def _zone_knots(t_knots, t_cross, w_cross, is_root, wm, A, n, q, P, c_a, s_a, sin_cross):
    """The run knots (a, t1, t2, t3, theta) with the tangents of the crossings that are roots.

    Values are ``t_knots``'s. A root w of f(w; A, n, q, P, a) = 0 moves by dw = -(df / f'), and its
    angle t = arccos(cos a + w) by dt = -(d cos a + dw) / sin t (knots at an end are that end).
    """
    sg = jax.lax.stop_gradient
    w_safe = jnp.where(is_root, w_cross, 1.0)
    f_traced = _excess_w(w_safe, A, n, q, P, c_a, s_a * s_a)
    d_f = _excess_w_slopes(w_safe, sg(A), sg(n), sg(q), sg(c_a))[0]
    dw = jnp.where(
        is_root & (d_f != 0) & jnp.isfinite(d_f),
        -(f_traced - sg(f_traced)) / jnp.where(d_f != 0, d_f, 1.0),
        0.0,
    )
    sin_t = jnp.where(sin_cross > 0, sin_cross, 1.0)
    dt = -((c_a - sg(c_a)) + dw) / sg(sin_t)
    inner = (w_cross > 0) & (w_cross < wm)
    t_moving = jnp.where(inner & is_root, t_cross + dt, t_knots[1:4])
    return jnp.concatenate([t_knots[:1], t_moving, t_knots[4:]])


def _sum4(x):
    return (x[0] + x[1]) + (x[2] + x[3])


def _soil_forces_scalar(r, b, P, k, n, q, theta, dtheta):
    """Capped forces for scalar inputs; see ``soil_forces``."""
    dtype = jnp.result_type(float)
    sg = jax.lax.stop_gradient
    a = theta + dtheta
    # The trigonometry in two stacked calls (one copy of the series each in the program: compile
    # time grows with the program). All angles lie in [0, pi/2] on the path, within sincos_reduced.
    s1, c1 = fm.sincos_reduced(jnp.stack([theta, a, 0.5 * (a + theta), 0.5 * (a - theta)]))
    s_th, s_a, c_a = s1[0], s1[1], c1[1]
    wm_exact = 2.0 * s1[2] * s1[3]  # cos theta - cos a
    A = k * _safe_pow(r, n)

    # The crossings need no gradient: min(p, P) is continuous there, so d(force)/d(crossing) = 0.
    th_, a_ = sg(theta), sg(a)
    wm = sg(wm_exact)
    w_cross, f, is_root = _cap_crossings(sg(A), sg(n), sg(q), sg(P), sg(c_a), sg(s_a) ** 2, wm)
    # Runs in w order (surface first): [0, w1], [w1, w2], [w2, w3], [w3, w_m]; capped if f > 0 inside.
    w_knots = jnp.concatenate([jnp.zeros((1,), dtype), w_cross, wm[None]])
    nonempty = w_knots[1:] > w_knots[:-1]
    run_capped = f(0.5 * (w_knots[1:] + w_knots[:-1])) > 0
    # Angles of the crossings (cos t = cos a + w). A knot at an end of the arc is that end itself,
    # with its gradient: an empty run next to theta must move with theta.
    t_cross = jnp.clip(sg(fm.arccos(jnp.clip(sg(c_a) + w_cross, -1.0, 1.0))), th_, a_)
    t_cross = jnp.where(w_cross >= wm, theta, jnp.where(w_cross <= 0, a, t_cross))
    t_knots = jnp.concatenate([a[None], t_cross, theta[None]])  # descending
    upper, lower = t_knots[:-1], t_knots[1:]
    s2, c2 = fm.sincos_reduced(
        jnp.concatenate(
            [0.5 * (a + t_cross), 0.5 * (a - t_cross), t_cross, 0.5 * (lower + upper), 0.5 * (upper - lower)]
        )
    )
    w_knots_exact = jnp.concatenate([jnp.zeros((1,), dtype), 2.0 * s2[0:3] * s2[3:6], wm_exact[None]])
    z_knots = r * w_knots_exact
    s_knots = jnp.concatenate([s_a[None], s2[6:9], s_th[None]])
    c_knots = jnp.concatenate([c_a[None], c2[6:9], c1[0:1]])
    s_up, s_lo = s_knots[:-1], s_knots[1:]
    s_sum, c_sum, s_half = s2[9:13], c2[9:13], s2[13:17]
    d_cos = 2.0 * s_sum * s_half  # cos(lower) - cos(upper)
    d_sin = 2.0 * c_sum * s_half  # sin(upper) - sin(lower)
    one_minus_cc = s_half * s_half + s_sum * s_sum  # 1 - cos(lower) cos(upper)
    # b k Z^(n+1) / (n+1) at the knots, its slope in Z from the roots' depths: a knot's depth from
    # its angle is 0 where the surface layer is thinner than the angles resolve (_graded_integral),
    # and Z^n there is nearly P / k, not 0.
    z_still = sg(z_knots)
    z_roots = r * w_knots
    zp = b * k * (_safe_pow(z_still, n + 1.0) / (n + 1.0) + _safe_pow(z_roots, n) * (z_knots - z_still))
    kr = k * _safe_pow(r, n + 1.0) * b
    qrb = q * r * b

    # The static pressure's open part, int k Z^n cos t over the runs below the cap, as at most two
    # quadratures (f < 0 on at most two intervals: f falls, rises, falls), not J at four knots.
    capped = run_capped & nonempty
    is_open = nonempty & ~run_capped
    static_open = _open_static(is_open, t_knots, w_knots_exact, s_knots, c_knots, n, w_knots)
    open_x = (zp[1:] - zp[:-1]) + qrb * d_cos * (s_lo * s_lo + s_up * s_up + one_minus_cc) / 3.0
    open_z_dyn = qrb * d_sin * (s_up * s_up + s_up * s_lo + s_lo * s_lo) / 3.0
    fx = _sum4(jnp.where(run_capped, P * r * b * d_cos, open_x))
    fz = (
        2.0 * P * r * b * s_th
        + _sum4(jnp.where(run_capped, P * r * b * d_sin, open_z_dyn))
        + kr * static_open
    )

    # Regime flags: the capped run at the surface (dtheta1), next to the flat (dtheta2), between.
    # (Written out over the four runs: batched reductions are slow on XLA:CPU, see _graded_integral.)
    o = [is_open[i] for i in range(4)]
    above = ~(o[0] | o[1] | o[2] | o[3]) & (dtheta > 0)
    # Upper end of the first open run from the surface; lower end of the last one, nearest the flat.
    # The zone angles move with the crossings: their knots get the implicit-function-theorem tangent
    # of each root, dw = -df/f' (the forces do not need it: min(p, P) is continuous there).
    t_zone = _zone_knots(t_knots, t_cross, w_cross, is_root, wm, A, n, q, P, c_a, s_a, s2[6:9])
    up_z, lo_z = t_zone[:-1], t_zone[1:]
    first_upper = jnp.where(o[0], up_z[0], jnp.where(o[1], up_z[1], jnp.where(o[2], up_z[2], up_z[3])))
    last_lower = jnp.where(o[3], lo_z[3], jnp.where(o[2], lo_z[2], jnp.where(o[1], lo_z[1], lo_z[0])))
    dtheta1 = jnp.where(above, 0.0, a - first_upper)
    dtheta2 = jnp.where(above, dtheta, last_lower - theta)
    # A capped run with open runs on both sides (only runs 1 and 2 can be one).
    mid = ((capped[1] & o[0] & (o[2] | o[3])) | (capped[2] & (o[0] | o[1]) & o[3])) & ~above
    return SoilForces(fx, fz, jnp.maximum(dtheta2, 0.0), jnp.maximum(dtheta1, 0.0), above, mid)


def soil_forces(
    tire: Tire, soil: BekkerSoil, speed_kt: BatchInput, theta: BatchInput, dtheta: BatchInput
) -> SoilForces:
    """General (capped) soil forces, Eqs. 20-23, on a tire in state (theta, dtheta).

    F_x = r b int_theta^a min(p, P) sin t dt,
    F_z = 2 P r b sin(theta) + r b int_theta^a min(p, P) cos t dt,
    with p(t) = k Z^n + q sin^2 t. The capped zones are located by root-finds;
    the integrals are exact piecewise closed forms plus the Bekker integral.
    All arguments broadcast; the result's leaves have the broadcast shape.
    """
    r, b, P, k, n = _tire_soil_scalars(tire, soil)
    q = dynamic_pressure_psi(soil.density_slug_ft3, speed_kt)
    args = (jnp.asarray(x, dtype=float) for x in (r, b, P, k, n, q, theta, dtheta))
    return SoilForces(*broadcast_batch(_soil_forces_flat, *args))


_soil_forces_flat = jax.jit(jax.vmap(_soil_forces_scalar))


_VCR_NODES = 17  # nodes of each of the three grids
_VCR_STEPS = 8  # Newton steps towards the maximum from each grid's best node


def _critical_q_scalar(P, k, n, r, theta, dtheta):
    """q_cr = max over the arc of h = (P - k Z^n) / sin^2 t (inf if the tire is not flattened).

    With w = cos t - cos a (0 at the surface), d = w_m - w (0 at the flat), A = k r^n:
    h = N / D, N = P - A w^n = N_m - A w_m^n expm1(n u), u = log(w / w_m), N_m = P - A w_m^n
    (0 on the equilibrium path, where the flat is at the cap); D = sin^2 t, written as
    sin^2 theta + d (w + w_m + 2 cos a) near the flat and sin^2 a - w (w + 2 cos a) near the surface
    (each form cancels at the other end). The maximum is where psi = N' D - N D' changes sign
    (' = d/dd), and psi' = N'' D + 2 N (D'' = -2), both from one power of w / w_m.

    Three grids, stacked so the program holds one copy of the code: linear in d; geometric in d
    from the flat (a just-flattened tire peaks at d ~ theta sqrt(w_m / (n - 1)), inside a linear
    grid's first cell, h rising over d ~ sin^2 theta); geometric in w from the surface (for n just
    above 1, h'' ~ w^(n-2) there). Each is refined by bracketed Newton on psi in its own coordinate
    from its best node; those six points, the flat and the surface are the candidates. The
    maximiser needs no gradient (envelope theorem). (One 32-cell grid in w, its end cells never
    refined and the flat left out, put V_cr of random equilibrium states up to 1.3 % low, 7 % of them
    by more than 1e-8, and of states whose flat is below the cap by orders of magnitude.)
    """
    sg = jax.lax.stop_gradient
    dtype = jnp.result_type(float)
    tiny = jnp.finfo(dtype).tiny
    a = theta + dtheta
    s_a, c_a = fm.sincos(a)
    s_th = fm.sin(theta)
    A = k * _safe_pow(r, n)
    wm = cos_difference(theta, a)
    wm_pos = wm > 0
    wm_safe = jnp.where(wm_pos, wm, 1.0)
    awn = A * _safe_pow(wm, n)

    # Grid kinds (stacked on the last axis): 0 linear in d, 1 log d, 2 log w.
    kind = jnp.arange(3)

    def depths(x, wm):
        """(d, w, u = log(w / w_m)) of coordinate x of each kind."""
        e = jnp.exp(jnp.where(kind == 0, 0.0, x))
        d = jnp.clip(jnp.where(kind == 0, x, e), 0.0, wm)
        w = jnp.where(kind == 2, jnp.minimum(e, wm), wm - d)
        u = jnp.where(kind == 2, jnp.log(w / wm), jnp.log1p(-jnp.minimum(d / wm, 1.0)))
        return d, w, u

    def terms(x, A, n, P, c_a, s_a, s_th, wm, awn):
        """(h, psi, d psi / dx) at coordinate x."""
        d, w, u = depths(x, wm)
        power = jnp.exp((n - 2.0) * u)  # (w / w_m)^(n - 2)
        ratio = jnp.exp(u)
        num = (P - awn) - awn * jnp.expm1(n * u)
        den = jnp.where(kind == 2, s_a * s_a - w * (w + 2.0 * c_a), s_th * s_th + d * (w + wm + 2.0 * c_a))
        d_num = awn * n * power * ratio / wm  # dN/dd = n A w^(n-1)
        dd_num = -awn * n * (n - 1.0) * power / (wm * wm)
        psi = d_num * den - num * 2.0 * (w + c_a)
        d_psi = dd_num * den + 2.0 * num
        scale = jnp.where(kind == 0, 1.0, jnp.where(kind == 1, d, -w))  # dd / dx
        h = jnp.where(den > 0, num / jnp.where(den > 0, den, 1.0), -jnp.inf)
        return h, psi, d_psi * scale

    args = (A, n, P, c_a, s_a, s_th, wm_safe, awn)
    stopped = tuple(sg(x) for x in args)
    wm_s = sg(wm_safe)
    unit = jnp.linspace(0.0, 1.0, _VCR_NODES, dtype=dtype)[:, None]
    log_wm = jnp.log(wm_s)
    # From the flat: d from sin^2 theta / 16 to w_m / 2; from the surface: w from 2^-40 w_m to w_m / 2.
    log_d0 = jnp.log(jnp.clip(sg(s_th * s_th) / 16.0, tiny, 0.25 * wm_s))
    log_w0 = log_wm - 40.0 * jnp.log(2.0)
    lo_x = jnp.stack([0.0 * wm_s, log_d0, log_w0])
    hi_x = jnp.stack([wm_s, log_wm - jnp.log(2.0), log_wm - jnp.log(2.0)])
    nodes = lo_x + (hi_x - lo_x) * unit  # (nodes, 3)
    values = jax.vmap(lambda x: terms(x, *stopped)[0])(nodes)
    # The best node of each grid, written out (batched reductions are slow on XLA:CPU).
    best, top = jnp.zeros((3,), jnp.int32), values[0]
    for j in range(1, _VCR_NODES):
        better = values[j] > top
        best, top = jnp.where(better, j, best), jnp.where(better, values[j], top)

    x0, lo, hi = (
        _pick(nodes, j) for j in (best, jnp.maximum(best - 1, 0), jnp.minimum(best + 1, _VCR_NODES - 1))
    )
    sign_lo = jnp.sign(terms(lo, *stopped)[1])

    def newton(_, carry):  # a rolled loop: the unrolled steps cost seconds of compile
        return newton_step(lambda x: terms(x, *stopped)[1:], carry)[0]

    x = jax.lax.fori_loop(0, _VCR_STEPS, newton, (x0, lo, hi, sign_lo))[0]
    x = jnp.where(jnp.isfinite(x), jnp.clip(x, lo, hi), x0)
    # Candidates with their parameters traced: the flat (d = 0) moves with theta, the surface (w = 0)
    # with a.
    cand = sg(jnp.stack([x0, x]))
    # Grid points at an end of the arc are left to the two end candidates: their tangent moves
    # the wrong end (and is 0 x inf at the surface).
    d_cand, w_cand, _ = jax.vmap(lambda x: depths(x, wm_s))(cand)
    h_cand = jnp.where((d_cand > 0) & (w_cand > 0), jax.vmap(lambda x: terms(x, *args)[0])(cand), -jnp.inf)
    h_cand = jnp.maximum(h_cand[0], h_cand[1])
    q_cr = jnp.maximum(jnp.maximum(h_cand[0], h_cand[1]), h_cand[2])
    flat = jnp.where(s_th > 0, (P - awn) / jnp.where(s_th > 0, s_th * s_th, 1.0), -jnp.inf)
    surface = (P - A * _safe_pow(jnp.zeros_like(A), n)) / (s_a * s_a)
    q_cr = jnp.where(wm_pos, jnp.maximum(jnp.maximum(q_cr, flat), surface), flat)
    # Below 0 the static pressure alone caps the whole arc (n = 0 with k > P: a flat and no arc):
    # capped from rest, V_cr = 0 (it was the square root of a negative number, NaN, marked OK).
    return jnp.where(theta > 0, jnp.maximum(q_cr, 0.0), jnp.inf)


def critical_speed_kt(tire: Tire, soil: BekkerSoil, theta: BatchInput, dtheta: BatchInput) -> BatchFloat:
    """V_cr [kt]: the ground speed at which the whole front arc of state (theta, dtheta) is capped.

    Above it the forces are Eqs. 14, 15 (F_x = P b Z0). A tire that is not
    flattened (theta = 0) has V_cr = inf: near the bottom point the dynamic
    pressure q sin^2 t vanishes while the static pressure stays below P.
    A state whose whole arc is capped at rest (n = 0 on a soil with k > P) has V_cr = 0.
    """
    r, _b, P, k, n = _tire_soil_scalars(tire, soil)
    q_cr = broadcast_batch(
        _critical_q_flat, *(jnp.asarray(x, dtype=float) for x in (P, k, n, r, theta, dtheta))
    )
    rho = jnp.asarray(soil.density_slug_ft3, dtype=float)
    return speed_from_dynamic_pressure_kt(q_cr, rho)


_critical_q_flat = jax.jit(jax.vmap(_critical_q_scalar))

"""Model B soil: a viscoelastic layer on a rigid base under a moving line load.

The soil is a standard three-element solid (Maxwell spring E in series with a
Kelvin element E2 || eta2) in plane strain, of thickness h, bonded to a rigid
base, loaded on its surface by a line load moving at constant speed V in +x.
In the frame moving with the load each Fourier mode exp(i beta x) of the surface
deflection follows from a 4x4 boundary-value problem in depth (spec 03).

Derivation (checked term by term against the spec's C1, C2, C3). With
s = beta y (y up, soil in -h <= y <= 0), U, W the Fourier amplitudes of the
horizontal and vertical displacement, t = tau_xy / (E beta) and
sigma = sigma_y / (E beta), the equations of motion become the first-order
system X' = M X, X = (U, W, t, sigma):

    U'     = -i W + t / Cs
    W'     = -i (B/A) U + sigma / A
    t'     = (A - N - B^2/A) U - i (B/A) sigma
    sigma' = -N W - i t

with Cs = C/2 (tau = E C eps_xy with the tensor shear strain) and A, B, C, N as
printed in the spec. Its characteristic equation in L = lambda^2,

    A Cs L^2 - [Cs (Cs - N) + A (A - N) - (B + Cs)^2] L + (A - N)(Cs - N) = 0,

is the spec's C1 L^2 + C2 L + C3 = 0 divided by 2. Boundary conditions: at the
base U = W = 0; at the surface sigma = -1/(E beta) (unit normal load) or
t = 1/(E beta) (unit tangential load in +x). The surface W is vbar(beta, 0).

Numerics:
* beta h |lambda| >= 1 ("modal"): modes exp(lambda s) and exp(-lambda (s + H)),
  Re lambda >= 0, so no exponential exceeds 1 (no cosh/sinh overflow); within each
  family the second mode is the divided difference over (lambda1, lambda2),
  evaluated with phi(z) = (e^z - 1)/z, so a repeated root (the isotropic elastic
  layer at rest) is exact rather than singular.
* beta h |lambda| < 1 ("transfer"): X(0) = expm(H M) X(-H), well conditioned
  there, and exact in the limit beta -> 0 (vbar -> -h/(E A)).
* lambda^2 from the quadratic with the cancellation-free formula.
* Spatial kernels: each footprint element is integrated analytically in the
  Fourier domain (the integrand then decays like 1/beta^2); a fixed composite
  Gauss-Legendre rule on [0, beta_c] (geometric panels near 0, 0.25/in panels
  above) plus the exact tail of the 1/beta asymptote beyond beta_c with Si/Ci.
  The log singularity (G1) and the jump (G2) at x = 0 are then integrated exactly.

Units: in, lb, s; ``speed_in_s`` inside, knots at the public interface.
"""

from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import sici

from .._core.numerics import barycentric_matrix, chebyshev_gauss, composite_gauss_legendre, gauss_weights
from .._core.pytree import params_pytree
from .._core.units import FT_S_PER_KNOT

ArrayLike = Any

IN_S_PER_KNOT = 12.0 * FT_S_PER_KNOT


@params_pytree
class ViscoelasticSoil:
    """A viscoelastic soil layer (Model B, standard three-element solid).

    Attributes:
        E_psi: Maxwell (instantaneous) modulus E [psi].
        E2_psi: Kelvin spring E2 [psi]; the relaxed modulus is E E2/(E + E2).
        E_over_eta2_per_s: m = E / eta2 [1/s] (eta2: Kelvin dashpot [psi s]).
        G_psi: shear modulus G [psi] (independent of E and nu: soils are soft in shear).
        nu: Poisson's ratio, in (0, 0.5).
        density_lb_s2_in4: mass density rho [lb s^2/in^4].
        damping: viscous damping constant g [-] (c = rho g V beta).
        thickness_in: effective layer thickness h [in] over a rigid, bonded base.
        recovery_per_s: rut recovery rate gamma [1/s]; default E2/eta2.
    """

    E_psi: ArrayLike
    E2_psi: ArrayLike
    E_over_eta2_per_s: ArrayLike
    G_psi: ArrayLike
    nu: ArrayLike
    density_lb_s2_in4: ArrayLike
    damping: ArrayLike
    thickness_in: ArrayLike
    recovery_per_s: ArrayLike = None

    def __post_init__(self):
        if self.recovery_per_s is None:
            object.__setattr__(self, "recovery_per_s", self.E_over_eta2_per_s * self.E2_psi / self.E_psi)

    @property
    def shear_wave_speed_kt(self):
        """V_s = sqrt(G / rho) [kt]."""
        return jnp.sqrt(self.G_psi / self.density_lb_s2_in4) / IN_S_PER_KNOT


# Table 1 of Pi (1988): (CI, CBR, E, nu, G, E2/E, E/eta2, rho, g, h).
_PI_TABLE = {
    "ci80": (80, 2, 1600.0, 0.1885, 300.0, 1.0, 0.7, 0.000114, 0.30, 200.0),
    "ci120": (120, 3, 2500.0, 0.186, 300.0, 1.0, 0.7, 0.000127, 0.30, 200.0),
    "ci160": (160, 4, 4800.0, 0.187, 300.0, 1.0, 0.8, 0.000138, 0.34, 150.0),
    "ci240": (240, 6, 12000.0, 0.188, 300.0, 1.0, 0.8, 0.000173, 0.42, 100.0),
}

#: The paper's (CI, CBR) of each preset.
PI_SOIL_STRENGTH = {name: (row[0], row[1]) for name, row in _PI_TABLE.items()}
#: The paper's V_s [kt] (Table 1), for the check of ``shear_wave_speed_kt``.
PI_SHEAR_WAVE_SPEED_KT = {"ci80": 80.1, "ci120": 75.9, "ci160": 72.8, "ci240": 65.0}


def _pi_soils():
    out = {}
    for name, (_ci, _cbr, e, nu, g_mod, e2_ratio, m, rho, damp, h) in _PI_TABLE.items():
        out[name] = ViscoelasticSoil(e, e2_ratio * e, m, g_mod, nu, rho, damp, h)
    return out


#: The four soils of Pi's numerical examples, by name (``ci80`` is CI 80 / CBR 2, ...).
VISCOELASTIC_SOILS = _pi_soils()


def viscoelastic_soil(name: str) -> ViscoelasticSoil:
    """The named Model B soil (``ci80``, ``ci120``, ``ci160``, ``ci240``)."""
    try:
        return VISCOELASTIC_SOILS[name]
    except KeyError:
        raise ValueError(
            f"unknown viscoelastic soil {name!r}; known soils: {', '.join(VISCOELASTIC_SOILS)}"
        ) from None


def elastic_soil(
    E_psi, nu, *, thickness_in, density_lb_s2_in4=1e-4, G_psi=None, damping=0.0
) -> ViscoelasticSoil:
    """A purely elastic layer (no dashpot): G defaults to the isotropic E/(2(1+nu))."""
    g_mod = E_psi / (2.0 * (1.0 + nu)) if G_psi is None else G_psi
    # E/eta2 = 0 switches the hereditary term off (Rbar = 0); E2 only enters through n.
    return ViscoelasticSoil(E_psi, E_psi, 0.0, g_mod, nu, density_lb_s2_in4, damping, thickness_in, 0.0)


def _complex_arithmetic(fn):
    """Run ``fn`` (a kernel of the Fourier-domain compliance) under standard dtype promotion.

    The layer's algebra mixes real soil parameters and speeds with complex coefficients on
    purpose (real -> complex promotion at every term); strict promotion, which the tests use
    for everything else, would need a cast at each of them.
    """

    @functools.wraps(fn)
    def wrapped(*args, **kwargs):
        with jax.numpy_dtype_promotion("standard"):
            return fn(*args, **kwargs)

    return wrapped


# ---------------------------------------------------------------------------
# Fourier-domain surface compliance


def _coefficients(soil: ViscoelasticSoil, speed_in_s, beta):
    """A, B, Cs = C/2, N of the spec for one beta > 0 (complex scalars)."""
    e, nu = soil.E_psi, soil.nu
    m = soil.E_over_eta2_per_s
    n = m * (1.0 + soil.E2_psi / e)
    den = n - 1j * beta * speed_in_s
    # m = 0 (no dashpot): no hereditary term, also at rest where den = 0
    rbar = jnp.where(m == 0, 0.0, m / jnp.where(m == 0, 1.0, den))
    k0 = (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu))
    a = k0 * (1.0 - rbar)
    b = k0 * (nu / (1.0 - nu) + 0.5 * rbar)
    cs = (soil.G_psi / e) * (1.0 - 1.5 * (1.0 - nu) / (1.0 - 2.0 * nu) * rbar)
    nn = soil.density_lb_s2_in4 * speed_in_s**2 * (1.0 + 1j * soil.damping) / e
    return a, b, cs, nn


def _csqrt(z):
    """Principal square root of complex ``z`` in a few real operations (what numpy's gives, to a few ulp).

    XLA expands a complex ``sqrt`` into some 500 operations guarding overflow and special values;
    at 3 roots x 4 node groups that was 6,200 of the 21,000 instructions of a force-table program.
    The layer's roots are finite and moderate. With t = sqrt((|z| + |x|) / 2), the root is
    t + i y / (2t) for x >= 0 and |y| / (2t) + i sign(y) t for x < 0: no cancellation either way.
    (Measured: the strip kernels 1.18x faster, their compile 8.5 -> 7.2 s.)
    """
    x, y = jnp.real(z), jnp.imag(z)
    t = jnp.sqrt(0.5 * (jnp.abs(z) + jnp.abs(x)))
    other = 0.5 * jnp.abs(y) / jnp.where(t > 0, t, 1.0)
    right = x >= 0
    re = jnp.where(right, t, other)
    im = jnp.copysign(jnp.where(right, other, t), y)
    return jax.lax.complex(re, im)


def _lambdas(a, b, cs, nn):
    """The two roots lambda with Re >= 0 of A Cs L^2 + a1 L + a0 = 0, L = lambda^2."""
    a2 = a * cs
    a1 = -(cs * (cs - nn) + a * (a - nn) - (b + cs) ** 2)
    a0 = (a - nn) * (cs - nn)
    d = _csqrt(a1 * a1 - 4.0 * a2 * a0)
    sgn = jnp.where(jnp.real(jnp.conj(a1) * d) >= 0, 1.0, -1.0)
    q = -0.5 * (a1 + sgn * d)
    l1, l2 = q / a2, a0 / q
    return _csqrt(l1), _csqrt(l2)


def _phi(z):
    """(e^z - 1)/z for complex z, accurate at z -> 0."""
    small = jnp.abs(z) < 0.1
    zs = jnp.where(small, z, 0.0)
    series = 1.0 + zs / 2 * (
        1
        + zs
        / 3
        * (
            1
            + zs
            / 4
            * (1 + zs / 5 * (1 + zs / 6 * (1 + zs / 7 * (1 + zs / 8 * (1 + zs / 9 * (1 + zs / 10))))))
        )
    )
    zb = jnp.where(small, 1.0, z)
    return jnp.where(small, series, (jnp.exp(zb) - 1.0) / zb)


def _divided_exp(l1, l2, s):
    """(e^{l1 s} - e^{l2 s}) / (l1 - l2) for s <= 0, never overflowing."""
    first = jnp.real(l1) <= jnp.real(l2)
    la = jnp.where(first, l1, l2)
    lb = jnp.where(first, l2, l1)
    return jnp.exp(la * s) * s * _phi((lb - la) * s)


def _surface_modal(a, b, cs, nn, l1, l2, big_h):
    """Surface W for the normal and the tangential unit load, modal basis (times E beta)."""
    k = b + cs
    r = a - nn

    def w(lam):
        return jnp.stack(
            [
                1j * k * lam,
                r - cs * lam**2,
                1j * cs * (r + b * lam**2),
                lam * (a * r - b * k - a * cs * lam**2),
            ]
        )

    lsum = l1 + l2
    l3 = l1 * l1 + l1 * l2 + l2 * l2
    dw_p = jnp.stack([1j * k, -cs * lsum, 1j * cs * b * lsum, (a * r - b * k) - a * cs * l3])
    dw_m = jnp.stack([-1j * k, -cs * lsum, 1j * cs * b * lsum, -((a * r - b * k) - a * cs * l3)])
    w1p, w1m = w(l1), w(-l1)
    e1, e2 = jnp.exp(-l1 * big_h), jnp.exp(-l2 * big_h)
    dh = _divided_exp(l1, l2, -big_h)
    # columns: f1 = w(l1) e^{l1 s}, f2 = divided difference; g1, g2 the same for e^{-l (s + H)}
    # Rows: U, W at the base and t, sigma at the surface; columns f1, f2 (decaying downward) and
    # g1, g2 (decaying upward). The f columns are O(1) at the surface and e^{-lambda H} at the base,
    # the g columns the reverse, so block elimination by explicit 2x2 inverses (no pivoting needed)
    # is as stable as LU and far cheaper under vmap than a batched LAPACK call.
    f_base, f_top = (w1p * e1, w1p * dh + dw_p * e2), (w1p, dw_p)
    g_base, g_top = (w1m, dw_m), (w1m * e1, w1m * dh + dw_m * e2)

    def block(cols, r0, r1):
        return ((cols[0][r0], cols[1][r0]), (cols[0][r1], cols[1][r1]))

    def inv2(m):
        (a, b), (c, d) = m
        det = a * d - b * c
        return ((d / det, -b / det), (-c / det, a / det))

    def mul(x, y):
        return tuple(tuple(x[i][0] * y[0][j] + x[i][1] * y[1][j] for j in range(2)) for i in range(2))

    bg_inv = inv2(block(g_base, 0, 1))
    bf, tg, tf = block(f_base, 0, 1), block(g_top, 2, 3), block(f_top, 2, 3)
    k = mul(bg_inv, bf)  # x_g = -K x_f
    tgk = mul(tg, k)
    schur = tuple(tuple(tf[i][j] - tgk[i][j] for j in range(2)) for i in range(2))
    s_inv = inv2(schur)
    # right-hand sides (t, sigma) = (0, -1) normal, (1, 0) tangential: x_f = S^-1 rhs
    xf_n = (-s_inv[0][1], -s_inv[1][1])
    xf_t = (s_inv[0][0], s_inv[1][0])

    def surface_w(xf):
        xg = (-(k[0][0] * xf[0] + k[0][1] * xf[1]), -(k[1][0] * xf[0] + k[1][1] * xf[1]))
        return f_top[0][1] * xf[0] + f_top[1][1] * xf[1] + g_top[0][1] * xg[0] + g_top[1][1] * xg[1]

    return jnp.stack([surface_w(xf_n), surface_w(xf_t)])  # (normal, tangential)


def _expm4(x):
    """exp(x) of a small complex matrix: Taylor degree 14 after 10 fixed squarings.

    Exact to ~1e-13 relative for ||x|| <= 1000 (the scaled norm is below 1 and the
    degree-14 remainder below 1/15!). Fixed work, unlike ``jax.scipy.linalg.expm``,
    whose Pade-degree selection evaluates every branch under vmap (10x the cost here).
    """
    y = x / 1024.0
    eye = jnp.eye(x.shape[-1], dtype=x.dtype)
    term, total = eye, eye
    for k in range(1, 15):
        term = term @ y / k
        total = total + term
    for _ in range(10):
        total = total @ total
    return total


def _surface_transfer(a, b, cs, nn, big_h):
    """Surface W for both unit loads from the transfer matrix expm(H M) (times E beta)."""
    zero = jnp.zeros_like(a)
    mm = jnp.array(
        [
            [zero, -1j + zero, 1.0 / cs, zero],
            [-1j * b / a, zero, zero, 1.0 / a],
            [a - nn - b * b / a, zero, zero, -1j * b / a],
            [zero, -nn, -1j + zero, zero],
        ]
    )
    phi = _expm4(big_h * mm)
    tb = jnp.linalg.solve(phi[2:, 2:], jnp.array([[0.0, 1.0], [-1.0, 0.0]], dtype=phi.dtype))
    return (phi[:2, 2:] @ tb)[1]


@_complex_arithmetic
def _vbar_one(soil: ViscoelasticSoil, speed_in_s, beta, use_transfer: bool):
    a, b, cs, nn = _coefficients(soil, speed_in_s, beta)
    l1, l2 = _lambdas(a, b, cs, nn)
    big_h = beta * soil.thickness_in
    modal = _surface_modal(a, b, cs, nn, l1, l2, big_h)
    if use_transfer:
        lmax = jnp.maximum(jnp.abs(l1), jnp.abs(l2))
        # the transfer branch only where it is well conditioned; a tiny H keeps it finite elsewhere
        near = big_h * lmax < 1.0
        h_safe = jnp.where(near, big_h, 1e-3 / jnp.maximum(lmax, 1e-300))
        w = jnp.where(near, _surface_transfer(a, b, cs, nn, h_safe), modal)
    else:
        w = modal
    return w / (soil.E_psi * beta)


@_complex_arithmetic
def surface_compliance(soil: ViscoelasticSoil, speed_kt, beta_per_in):
    """vbar(beta, 0): Fourier surface deflection under a unit moving line load.

    Args:
        soil: ``ViscoelasticSoil`` (scalar fields).
        speed_kt: load speed V [kt], >= 0.
        beta_per_in: wavenumbers beta > 0 [1/in], any shape.

    Returns:
        (normal, tangential): complex arrays of ``beta``'s shape [in^3/lb]: the
        vertical surface displacement (up positive) per unit downward normal load
        and per unit tangential load in the direction of travel. The spatial
        deflection is v(x) = (1/pi) Re int_0^inf vbar e^{i beta x} d beta.
    """
    beta = jnp.asarray(beta_per_in, dtype=float)
    v = jnp.asarray(speed_kt, dtype=float) * IN_S_PER_KNOT
    flat = beta.reshape(-1)
    out = jax.vmap(lambda bb: _vbar_one(soil, v, bb, True))(flat)
    return out[:, 0].reshape(beta.shape), out[:, 1].reshape(beta.shape)


# ---------------------------------------------------------------------------
# Quadrature in beta


BETA_CUTOFF_PER_IN = 40.0
_BETA_FLOOR = 1e-7
_GEOMETRIC_RATIO = 10.0**0.25
_PANEL_WIDTH = 0.25
_FINE_WIDTH = 0.02
_FINE_STOP = 1.0


def beta_rule(order: int = 12):
    """Composite Gauss-Legendre nodes and weights on [0, BETA_CUTOFF_PER_IN] (numpy).

    Panels: [0, 1e-7]; geometric panels (ratio 10^(1/4)) until a panel would be
    wider than 0.02/in; 0.02/in panels up to 1/in; 0.25/in panels up to beta_c.
    The geometric part resolves the layer (beta ~ 1/h) and relaxation
    (beta ~ n/V) scales, the 0.02/in part the layer's guided-wave ripple above
    the shear wave speed (period pi / (h Im lambda), about 0.024/in at h = 200 in),
    the 0.25/in part the oscillation e^{i beta d} for offsets |d| up to about 40 in.
    The ratio 10^(1/4) (not sqrt 10) resolves the layer's guided-wave poles
    near beta ~ 1/h above V_s, which sit about g beta from the real axis: with
    sqrt 10 the contact outputs of the softest soils at 1.3-1.6 V_s moved by up
    to 6e-5 between 12 and 20 points per panel; with 10^(1/4) they agree with a
    24-point, 10^(1/8) rule to 3e-8.
    Returns (nodes, weights, transfer_mask): the mask marks the nodes where the
    transfer-matrix branch may be needed (beta < 1e-5/in). Above, the modal
    branch is used even where beta h |lambda| < 1: measured against the transfer
    matrix it loses at most 1e-12 relative at beta = 1e-5 (1e-9 at 1e-9) on the
    four soils and an elastic 10-in layer, and those nodes carry weights below
    1e-5 of the integral; the expm costs as much as ten modal solves.
    """
    edges = [0.0, _BETA_FLOOR]
    while edges[-1] * (_GEOMETRIC_RATIO - 1.0) < _FINE_WIDTH:
        edges.append(edges[-1] * _GEOMETRIC_RATIO)
    for stop, width in ((_FINE_STOP, _FINE_WIDTH), (BETA_CUTOFF_PER_IN, _PANEL_WIDTH)):
        count = int(np.ceil((stop - edges[-1]) / width))
        edges.extend(np.linspace(edges[-1], stop, count + 1)[1:].tolist())
    nodes, weights = composite_gauss_legendre(edges, order)
    return nodes, weights, nodes < 1e-5


_CHEB_NODES = 48


def _chebyshev_map(order: int):
    """First-kind Chebyshev nodes t_j in (0, 1) and the barycentric matrix onto t = 1/beta at the
    rule's nodes with beta >= 1/in (numpy)."""
    nodes, _w, _m = beta_rule(order)
    t_nodes = chebyshev_gauss(_CHEB_NODES)
    mat = barycentric_matrix(t_nodes, gauss_weights(_CHEB_NODES), 1.0 / nodes[nodes >= _FINE_STOP])
    return t_nodes, mat


@_complex_arithmetic
def _compliance_on_rule(soil, speed_in_s, order: int):
    """vbar at the rule's nodes, sorted (transfer-branch nodes first), and the tail constant.

    Below beta = 1/in every node is solved. Above, beta vbar is a smooth function
    of t = 1/beta (the layer is deep there: beta h >= h), so it is solved at 48
    Chebyshev nodes in t and interpolated (barycentric) onto the 1,872 quadrature
    nodes: 48 instead of 1,872 4x4 solves, at an interpolation error below
    1e-10 relative on the four soils (tests/model_b/test_layer.py).
    """
    nodes, _w, mask = beta_rule(order)
    high = nodes >= _FINE_STOP
    mid = ~mask & ~high
    t_nodes, mat = _chebyshev_map(order)
    solve = jax.vmap(lambda bb: _vbar_one(soil, speed_in_s, bb, False))
    # Below beta = 1e-5/in the modal branch loses up to 1e-8 relative (1e-12 at 1e-5), but those nodes
    # carry under 1e-5 of the integral: their error stays below 1e-13, so the (costlier) transfer
    # branch is kept for ``surface_compliance`` only.
    low = solve(jnp.asarray(nodes[mask]))
    middle = solve(jnp.asarray(nodes[mid]))
    f_cheb = (
        solve(jnp.asarray(1.0 / t_nodes)) / jnp.asarray(t_nodes)[:, None]
    )  # beta vbar at the Chebyshev nodes
    upper = (jnp.asarray(mat) @ f_cheb) / jnp.asarray(nodes[high])[:, None]
    tail = _vbar_one(soil, speed_in_s, jnp.asarray(BETA_CUTOFF_PER_IN), False) * BETA_CUTOFF_PER_IN
    return jnp.concatenate([low, middle, upper], axis=0), tail


def _sorted_rule(order: int):
    """The rule's nodes and weights in the order of ``_compliance_on_rule``."""
    nodes, weights, mask = beta_rule(order)
    high = nodes >= _FINE_STOP
    keys = [mask, ~mask & ~high, high]
    return np.concatenate([nodes[k] for k in keys]), np.concatenate([weights[k] for k in keys])


def _tail_e(d):
    """int_{beta_c}^inf e^{i beta d} / beta d beta (complex), with d * E(d) = 0 at d = 0."""
    ad = jnp.abs(d) * BETA_CUTOFF_PER_IN
    safe = jnp.where(ad > 0, ad, 1.0)
    si, ci = sici(safe)
    return jnp.where(ad > 0, -ci + 1j * jnp.sign(d) * (0.5 * jnp.pi - si), 0.0)


def _tail_j(d):
    """int_{beta_c}^inf e^{i beta d} / beta^2 d beta."""
    bc = BETA_CUTOFF_PER_IN
    return jnp.exp(1j * bc * d) / bc + 1j * d * _tail_e(d)


@_complex_arithmetic
def element_kernels(soil: ViscoelasticSoil, speed_kt, points_in, left_in, right_in, *, order: int = 12):
    """Element influence coefficients of the two kernels (Eq. 42 integrands).

    G(x) = -v(x) is the downward surface deflection per unit line load; this
    returns the integrals over each element [left_j, right_j] seen from each point
    x_k:

        G1[k, j] = int_{left_j}^{right_j} G1(x_k - zeta) d zeta   (normal load)
        G2[k, j] = int_{left_j}^{right_j} G2(x_k - zeta) d zeta   (tangential load, +x)

    [in^2/lb per in of element = in per psi]. ``points_in`` (K,), ``left_in`` and
    ``right_in`` (J,). Exact at the singular element (the log singularity of G1 and
    the jump of G2 are integrated in the Fourier domain).
    """
    v = jnp.asarray(speed_kt, dtype=float) * IN_S_PER_KNOT
    return _element_from(_compliance_on_rule(soil, v, order), order, points_in, left_in, right_in)


@_complex_arithmetic
def _element_from(compliance, order, points_in, left_in, right_in):
    vb, tail = compliance
    nodes_sorted, weights_sorted = _sorted_rule(order)
    x = jnp.asarray(points_in, dtype=float)[:, None]
    lo = jnp.asarray(left_in, dtype=float)[None, :]
    hi = jnp.asarray(right_in, dtype=float)[None, :]
    mid, half = x - 0.5 * (lo + hi), 0.5 * (hi - lo)
    bq = jnp.asarray(nodes_sorted)[:, None, None]
    # [e^{i b (x - lo)} - e^{i b (x - hi)}] / (i b), in a form without cancellation at small b
    phase = jnp.exp(1j * bq * mid) * (2.0 * jnp.sin(bq * half) / bq)
    wq = jnp.asarray(weights_sorted)[:, None, None]
    body = (
        jnp.einsum("q,qkj->kj", vb[:, 0], wq[:, :, :] * phase),
        jnp.einsum("q,qkj->kj", vb[:, 1], wq * phase),
    )
    tails = (_tail_j(x - lo) - _tail_j(x - hi)) / 1j
    g1 = -jnp.real(body[0] + tail[0] * tails) / jnp.pi
    g2 = -jnp.real(body[1] + tail[1] * tails) / jnp.pi
    return g1, g2


@_complex_arithmetic
def point_kernels(soil: ViscoelasticSoil, speed_kt, offsets_in, *, order: int = 12):
    """Point values G1(d), G2(d) [in^2/lb] of the kernels at offsets d != 0 (any shape)."""
    v = jnp.asarray(speed_kt, dtype=float) * IN_S_PER_KNOT
    return _point_from(_compliance_on_rule(soil, v, order), order, offsets_in)


@_complex_arithmetic
def _point_from(compliance, order, offsets_in):
    vb, tail = compliance
    nodes_sorted, weights_sorted = _sorted_rule(order)
    d = jnp.asarray(offsets_in, dtype=float)
    phase = (
        jnp.exp(1j * jnp.asarray(nodes_sorted)[:, None] * d.reshape(1, -1))
        * jnp.asarray(weights_sorted)[:, None]
    )
    e = _tail_e(d.reshape(-1))
    g1 = -jnp.real(vb[:, 0] @ phase + tail[0] * e) / jnp.pi
    g2 = -jnp.real(vb[:, 1] @ phase + tail[1] * e) / jnp.pi
    return g1.reshape(d.shape), g2.reshape(d.shape)


__all__ = [
    "VISCOELASTIC_SOILS",
    "ViscoelasticSoil",
    "element_kernels",
    "point_kernels",
    "surface_compliance",
    "viscoelastic_soil",
]

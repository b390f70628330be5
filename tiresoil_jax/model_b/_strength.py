"""Soil strength of the Model B layer: the WES cone index, its inverse in h, and CBR interpolation.

Method (the paper does not give one; this is ours, stated so it can be judged):

* The WES cone (30 deg apex, 0.5 in^2 base, radius a_b = 0.399 in) is pushed
  quasi-statically (V = 0: the relaxed three-element soil) into the layer.
* The layer's response to an axisymmetric surface pressure uses the same
  Fourier-domain surface compliance vbar(beta) with beta read as the Hankel
  wavenumber. For an isotropic elastic layer this is exact (P-SV motion in
  cylindrical coordinates obeys the same depth equations); for the plane-strain
  three-element law of spec 03 it is an assumption.
* Uniform pressure p on the contact disc of radius a: the mean deflection over
  the disc is C(a) p with C(a) = 2 int_0^inf |vbar(beta)| J1(beta a)^2 / beta d beta
  (Boussinesq check: C = 16 (1 - nu^2) a / (3 pi E) on an elastic half-space).
* At tip depth d the cone touches a disc of radius a = min(d tan 15 deg, a_b);
  its mean indentation over the disc is d - (2/3) a / tan 15 deg, so the force
  is F(d) = pi a^2 (d - (2/3) a cot 15 deg) / C(a).
* The cone index C_WES(d) = F(d) / 0.5 in^2 (= "twice the force"), and
  CI = its average over 0 <= d <= 6 in (Gauss-Legendre in d).

Large-deformation effects (soil flowing around the cone, failure) are outside a
linear layer model; this is the small-strain index the layer implies. Because
the cone is small (a < 0.4 in) next to h (100-200 in), CI depends on h only
through the layer's compression, which for such soils is weak: see
``tiresoil reproduce pi-cone-index`` and the issue note for the numbers.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._core.numerics import composite_gauss_legendre, gauss_legendre
from .._core.pytree import replace
from .._core.roots import bisect
from .._core.validate import POSITIVE, Range, as_float, check_eager, is_concrete
from ._contact import check_viscoelastic_soil
from ._layer import PI_SOIL_STRENGTH, VISCOELASTIC_SOILS, ViscoelasticSoil, _vbar_one

CONE_BASE_AREA_IN2 = 0.5
CONE_HALF_ANGLE_RAD = np.deg2rad(15.0)
CONE_BASE_RADIUS_IN = float(np.sqrt(CONE_BASE_AREA_IN2 / np.pi))
CI_DEPTH_IN = 6.0


def _j1(x):
    """Bessel J1 for x >= 0 (series below 12, Hankel asymptotics above; ~1e-7 relative)."""
    xs = jnp.minimum(x, 12.0)
    term = xs / 2
    total = term
    for k in range(1, 40):
        term = term * (-(xs * xs) / 4) / (k * (k + 1))
        total = total + term
    xl = jnp.maximum(x, 12.0)
    chi = xl - 0.75 * jnp.pi
    mu = 4.0
    p = (
        1.0
        - (mu - 1) * (mu - 9) / (2 * (8 * xl) ** 2)
        + (mu - 1) * (mu - 9) * (mu - 25) * (mu - 49) / (24 * (8 * xl) ** 4)
    )
    q = (mu - 1) / (8 * xl) - (mu - 1) * (mu - 9) * (mu - 25) / (6 * (8 * xl) ** 3)
    asym = jnp.sqrt(2.0 / (jnp.pi * xl)) * (p * jnp.cos(chi) - q * jnp.sin(chi))
    return jnp.where(x <= 12.0, total, asym)


def _disc_rule(order=12):
    """Nodes/weights in u = beta a on [0, 100] and the upper end (numpy)."""
    edges = [0.0, 1e-6]
    while edges[-1] < 0.5:
        edges.append(edges[-1] * 10**0.5)
    edges.extend(np.arange(0.75, 100.0 + 1e-9, 0.25).tolist())
    return (*composite_gauss_legendre(edges, order), edges[-1])


def disc_compliance_in_per_psi(soil: ViscoelasticSoil, radius_in):
    """Mean surface deflection [in] under 1 psi on a disc of ``radius_in`` (static, relaxed soil)."""
    u, w, u_max = _disc_rule()
    beta = jnp.asarray(u) / radius_in
    vb = jax.vmap(lambda b: _vbar_one(soil, jnp.asarray(0.0), b, True)[0])(beta)
    j1 = _j1(jnp.asarray(u))
    body = jnp.sum(jnp.asarray(w) * jnp.abs(vb.real) * j1 * j1 / jnp.asarray(u))
    # beyond u_max: |vbar| = c/beta (half-space), J1^2 ~ (1 - sin 2u)/(pi u): the mean part integrates exactly
    c_inf = jnp.abs(vb.real[-1]) * beta[-1]
    tail = c_inf * radius_in / (jnp.pi * 2.0 * u_max**2) / radius_in
    return 2.0 * (body + tail)


def _check_soil(soil):
    """Eager field checks of a concrete Model B soil (traced soils are the caller's to validate)."""
    if is_concrete(soil):
        check_viscoelastic_soil(soil)


def cone_index_curve(soil: ViscoelasticSoil, depth_in):
    """WES cone index C_WES(d) [psi] = cone force / 0.5 in^2 at tip depths ``depth_in`` (1-D)."""
    _check_soil(soil)
    d = jnp.asarray(depth_in, dtype=float)
    a = jnp.minimum(d * jnp.tan(CONE_HALF_ANGLE_RAD), CONE_BASE_RADIUS_IN)
    a_safe = jnp.maximum(a, 1e-6)
    comp = jax.vmap(lambda r: disc_compliance_in_per_psi(soil, r))(a_safe)
    indentation = d - (2.0 / 3.0) * a / jnp.tan(CONE_HALF_ANGLE_RAD)
    force = jnp.pi * a * a * indentation / comp
    return force / CONE_BASE_AREA_IN2


@jax.jit
def cone_index_curve_jit(soil, depth_in):
    return cone_index_curve(soil, depth_in)


def cone_index(soil: ViscoelasticSoil, *, points: int = 16):
    """CI [psi]: C_WES averaged over 0 <= d <= 6 in (Gauss-Legendre, ``points`` nodes)."""
    _check_soil(soil)
    d, w = gauss_legendre(points, 0.0, CI_DEPTH_IN)
    return jnp.sum(jnp.asarray(w / CI_DEPTH_IN) * cone_index_curve_jit(soil, jnp.asarray(d)))


def thickness_from_cone_index(soil: ViscoelasticSoil, ci_psi, lo_in=1.0, hi_in=1e4):
    """Layer thickness h [in] at which ``cone_index`` equals ``ci_psi`` (see ``_thickness_from_cone_index``)."""
    _check_soil(soil)
    if is_concrete(ci_psi):
        check_eager("ci_psi", as_float("ci_psi", ci_psi), POSITIVE)
    return _thickness_from_cone_index(soil, ci_psi, lo_in, hi_in)


@jax.jit
def _thickness_from_cone_index(soil: ViscoelasticSoil, ci_psi, lo_in=1.0, hi_in=1e4):
    """Layer thickness h [in] at which ``cone_index`` equals ``ci_psi`` (bisection in log h).

    Returns (h, bracketed): ``bracketed`` is False when CI(h) does not cross
    ``ci_psi`` on [lo_in, hi_in] (then h is the nearer end).
    """

    def ci_of(log_h):
        return cone_index(replace(soil, thickness_in=jnp.exp(log_h)))

    lo, hi = jnp.log(lo_in), jnp.log(hi_in)
    f_lo, f_hi = ci_of(lo) - ci_psi, ci_of(hi) - ci_psi
    bracketed = jnp.sign(f_lo) != jnp.sign(f_hi)

    # the root is above log h where CI(h) - ci_psi has the sign it has at lo
    a, b = bisect(
        lambda m: jnp.sign(ci_of(m) - ci_psi) == jnp.sign(f_lo), lo, hi, 26
    )  # log-h bracket 9.2 -> 1.4e-7
    h = jnp.where(bracketed, jnp.exp(0.5 * (a + b)), jnp.where(jnp.abs(f_lo) < jnp.abs(f_hi), lo_in, hi_in))
    return h, bracketed


_CBR_ORDER = ("ci80", "ci120", "ci160", "ci240")
#: CBR range of ``soil_from_cbr``: the paper's four soils, CBR 2 to 6.
CBR_RANGE = Range(2.0, 6.0)


def soil_from_cbr(cbr) -> ViscoelasticSoil:
    """Model B soil at a CBR between 2 and 6, interpolated across the paper's four soils.

    Piecewise linear in CBR for nu, E2/E, E/eta2, rho, g and h, and in log(E)
    (E spans a factor 7.5); G is 300 psi in all four. Differentiable in ``cbr``;
    values outside [2, 6] are clamped to the end soils (validate at the edge).
    This interpolation is an ASSUMPTION for intermediate soils: the paper gives
    only the four points. A CBR outside [2, 6] (or NaN) is a ValueError when
    called eagerly; under jit it gives a soil of NaN fields, which every Model B
    entry point reports as INVALID_INPUT.
    """
    cbr = as_float("cbr", cbr)
    if is_concrete(cbr):
        check_eager("cbr", cbr, CBR_RANGE)
    inside = CBR_RANGE.ok(cbr, xp=jnp)
    table = [VISCOELASTIC_SOILS[n] for n in _CBR_ORDER]
    xs = jnp.array([PI_SOIL_STRENGTH[n][1] for n in _CBR_ORDER], dtype=float)

    def lin(values):
        return jnp.interp(cbr, xs, jnp.array(values, dtype=float))

    e = jnp.exp(lin([np.log(s.E_psi) for s in table]))
    ratio = lin([s.E2_psi / s.E_psi for s in table])

    def field(v):
        return jnp.where(inside, v, jnp.nan)

    return ViscoelasticSoil(
        E_psi=field(e),
        E2_psi=field(ratio * e),
        E_over_eta2_per_s=field(lin([s.E_over_eta2_per_s for s in table])),
        G_psi=field(lin([s.G_psi for s in table])),
        nu=field(lin([s.nu for s in table])),
        density_lb_s2_in4=field(lin([s.density_lb_s2_in4 for s in table])),
        damping=field(lin([s.damping for s in table])),
        thickness_in=field(lin([s.thickness_in for s in table])),
    )


def cbr_from_cone_index(ci_psi, ratio: float = 40.0):
    """CBR = CI / 40, the Harper Lake soil's ratio (soil-specific, not universal)."""
    return jnp.asarray(ci_psi) / ratio

"""Model B soil layer: the Fourier compliance and the spatial kernels (spec 03)."""

import jax
import jax.numpy as jnp
import mpmath
import numpy as np
import pytest

from tiresoil_jax.model_b import _layer as L
from tiresoil_jax.model_b._layer import VISCOELASTIC_SOILS, elastic_soil, surface_compliance


def test_presets_shear_wave_speed_matches_table():
    for name, soil in VISCOELASTIC_SOILS.items():
        assert abs(float(soil.shear_wave_speed_kt) - L.PI_SHEAR_WAVE_SPEED_KT[name]) < 0.05, name


@pytest.mark.parametrize("name", list(VISCOELASTIC_SOILS))
@pytest.mark.parametrize("speed_ratio", [0.0, 0.5, 1.0, 1.4])
def test_small_beta_is_one_dimensional_compression(name, speed_ratio):
    soil = VISCOELASTIC_SOILS[name]
    speed = speed_ratio * float(soil.shear_wave_speed_kt)
    # the limit is approached at the rate beta V / n (Rbar) and beta h: beta = 1e-13 puts both below 1e-8
    normal, _ = surface_compliance(soil, speed, jnp.array([1e-13]))
    a, *_ = L._coefficients(soil, speed * L.IN_S_PER_KNOT, 0.0)
    expected = -soil.thickness_in / (soil.E_psi * a)
    np.testing.assert_allclose(complex(normal[0]), complex(expected), rtol=1e-8)


@pytest.mark.parametrize("speed_ratio", [0.3, 1.0, 1.5])
def test_large_beta_decays_like_one_over_beta(speed_ratio):
    soil = VISCOELASTIC_SOILS["ci120"]
    speed = speed_ratio * float(soil.shear_wave_speed_kt)
    beta = jnp.array([50.0, 500.0, 5000.0])
    normal, tangential = surface_compliance(soil, speed, beta)
    # complex kernel x real beta: numpy (the tests run with strict promotion)
    scaled_n, scaled_t = np.asarray(normal) * np.asarray(beta), np.asarray(tangential) * np.asarray(beta)
    assert np.all(np.isfinite(scaled_n)) and np.all(np.isfinite(scaled_t))
    # beta vbar converges to the instantaneous half-space constant with an O(1/beta) correction (Rbar ~ 1/beta)
    d1, d2 = abs(scaled_n[1] - scaled_n[0]), abs(scaled_n[2] - scaled_n[1])
    assert d2 < 0.2 * d1 + 1e-15 * abs(scaled_n[2])
    assert abs(scaled_n[2] - scaled_n[1]) < 1e-3 * abs(scaled_n[2])


def test_elastic_half_space_limits():
    e, nu = 1000.0, 0.3
    soil = elastic_soil(e, nu, thickness_in=1e5)
    beta = jnp.array([0.01, 1.0, 30.0])
    normal, tangential = surface_compliance(soil, 0.0, beta)
    np.testing.assert_allclose(np.asarray(normal) * np.asarray(beta), -2 * (1 - nu**2) / e, rtol=1e-12)
    np.testing.assert_allclose(
        (np.asarray(tangential) * np.asarray(beta)).imag, (1 - 2 * nu) * (1 + nu) / e, rtol=1e-12
    )
    # log slope 2(1 - nu^2)/(pi E) of the normal kernel, step (1 - 2 nu)(1 + nu)/(2E) of the tangential one
    d = jnp.array([-4.0, -2.0, 2.0, 4.0])
    g1, g2 = L.point_kernels(soil, 0.0, d)
    np.testing.assert_allclose(float(g1[2] - g1[3]) / np.log(2.0), 2 * (1 - nu**2) / (np.pi * e), rtol=1e-6)
    # the layer is 1e5 in deep, not infinite: the step is reached to O(d / h)
    np.testing.assert_allclose(np.asarray(g2), (1 - 2 * nu) * (1 + nu) / (2 * e) * np.sign(d), rtol=1e-4)


@pytest.mark.parametrize("nu", [0.2, 0.3, 0.45])
def test_bonded_isotropic_elastic_layer_closed_form(nu):
    # Classical plane-strain compliance of an elastic layer bonded to a rigid base, with kappa = 3 - 4 nu;
    # it tends to -h/(E A) for beta h -> 0 and to -2(1 - nu^2)/(E beta) for beta h -> inf.
    e, h = 1000.0, 10.0
    soil = elastic_soil(e, nu, thickness_in=h)
    beta = np.array([1e-4, 1e-2, 0.05, 0.1, 0.3, 1.0, 3.0, 30.0])
    normal, _ = surface_compliance(soil, 0.0, beta)
    k, hh = 3 - 4 * nu, beta * h
    closed = (
        -(2 * (1 - nu**2) / (e * beta))
        * (k * np.sinh(2 * hh) - 2 * hh)
        / (k * np.cosh(2 * hh) + 2 * hh**2 + (1 + k**2) / 2)
    )
    np.testing.assert_allclose(np.asarray(normal).real, closed, rtol=1e-11)
    np.testing.assert_allclose(np.asarray(normal).imag, 0.0, atol=1e-15)


def _bvp_reference(soil, speed_in_s, beta):
    """Independent solution: the two second-order equations of motion in y, integrated with a
    high-precision matrix exponential from the bonded base to the surface (mpmath)."""
    # the fundamental matrix grows like e^{|lambda| beta h} (|lambda| < 3 here): carry enough digits for it
    mpmath.mp.dps = 30 + int(3 * beta * float(soil.thickness_in))
    e, nu = mpmath.mpf(float(soil.E_psi)), mpmath.mpf(float(soil.nu))
    m = mpmath.mpf(float(soil.E_over_eta2_per_s))
    n = m * (1 + mpmath.mpf(float(soil.E2_psi)) / e)
    v, b = mpmath.mpf(speed_in_s), mpmath.mpf(beta)
    rbar = m / (n - 1j * b * v) if m != 0 else mpmath.mpf(0)
    k0 = (1 - nu) / ((1 + nu) * (1 - 2 * nu))
    a_ = k0 * (1 - rbar)
    b_ = k0 * (nu / (1 - nu) + rbar / 2)
    c_ = 2 * mpmath.mpf(float(soil.G_psi)) / e * (1 - 3 * (1 - nu) / (2 * (1 - 2 * nu)) * rbar)
    n_ = mpmath.mpf(float(soil.density_lb_s2_in4)) * v**2 * (1 + 1j * mpmath.mpf(float(soil.damping))) / e
    cs = c_ / 2
    # state (U, W, U', W') in y; C/2 U'' - (A - N) b^2 U + i b (B + C/2) W' = 0, A W'' - (C/2 - N) b^2 W + i b (B + C/2) U' = 0
    kk = mpmath.matrix(4, 4)
    kk[0, 2] = 1
    kk[1, 3] = 1
    kk[2, 0] = (a_ - n_) * b**2 / cs
    kk[2, 3] = -1j * b * (b_ + cs) / cs
    kk[3, 1] = (cs - n_) * b**2 / a_
    kk[3, 2] = -1j * b * (b_ + cs) / a_
    phi = mpmath.expm(kk * mpmath.mpf(float(soil.thickness_in)))

    # base: U = W = 0, (U', W') = (p, q) free; surface rows: tau/E = C/2 (U' + i b W), sigma_y/E = i b B U + A W'
    def surface(p, q):
        x = phi * mpmath.matrix([0, 0, p, q])
        return x, cs * (x[2] + 1j * b * x[1]), 1j * b * b_ * x[0] + a_ * x[3]

    cols = [surface(1, 0), surface(0, 1)]
    mat = mpmath.matrix([[cols[0][1], cols[1][1]], [cols[0][2], cols[1][2]]])
    out = []
    for rhs in ([0, -1 / e], [1 / e, 0]):
        pq = mpmath.lu_solve(mat, mpmath.matrix(rhs))
        out.append(complex(cols[0][0][1] * pq[0] + cols[1][0][1] * pq[1]))
    return out


@pytest.mark.parametrize("name", ["ci80", "ci240"])
@pytest.mark.parametrize("speed_ratio", [0.0, 0.02, 0.6, 1.05])
def test_compliance_matches_independent_bvp_solution(name, speed_ratio):
    soil = VISCOELASTIC_SOILS[name]
    speed_kt = speed_ratio * float(soil.shear_wave_speed_kt)
    betas = [1e-4, 3e-3, 0.02, 0.08, 0.3]
    normal, tangential = surface_compliance(soil, speed_kt, jnp.array(betas))
    for i, beta in enumerate(betas):
        ref_n, ref_t = _bvp_reference(soil, speed_kt * L.IN_S_PER_KNOT, beta)
        assert abs(complex(normal[i]) - ref_n) <= 1e-9 * abs(ref_n), (beta, complex(normal[i]), ref_n)
        assert abs(complex(tangential[i]) - ref_t) <= 1e-9 * abs(ref_t) + 1e-9 * abs(ref_n), (beta,)


def test_normal_kernel_symmetric_at_rest_and_not_at_speed():
    soil = VISCOELASTIC_SOILS["ci120"]
    d = jnp.array([1.0, 3.0, 8.0])
    g_rest_plus, _ = L.point_kernels(soil, 0.0, d)
    g_rest_minus, _ = L.point_kernels(soil, 0.0, -d)
    np.testing.assert_allclose(np.asarray(g_rest_plus), np.asarray(g_rest_minus), rtol=1e-12)
    speed = 0.9 * float(soil.shear_wave_speed_kt)
    g_plus, _ = L.point_kernels(soil, speed, d)
    g_minus, _ = L.point_kernels(soil, speed, -d)
    assert np.max(np.abs(np.asarray(g_plus - g_minus)) / np.abs(np.asarray(g_minus))) > 0.05


@pytest.mark.parametrize("speed_ratio", [0.02, 0.9, 1.2])
def test_element_kernels_converge_with_quadrature_order(speed_ratio):
    soil = VISCOELASTIC_SOILS["ci80"]
    speed = speed_ratio * float(soil.shear_wave_speed_kt)
    x = jnp.linspace(-12.0, 12.0, 15)
    dx = x[1] - x[0]
    g12, g22 = L.element_kernels(soil, speed, x, x - dx / 2, x + dx / 2, order=12)
    g20, g2_20 = L.element_kernels(soil, speed, x, x - dx / 2, x + dx / 2, order=20)
    scale = float(jnp.max(jnp.abs(g20)))
    # worst above V_s, where the layer's guided-wave poles come closest to the real beta axis
    assert float(jnp.max(jnp.abs(g12 - g20))) < 1e-8 * scale
    assert float(jnp.max(jnp.abs(g22 - g2_20))) < 1e-8 * scale


def test_element_kernel_is_the_integral_of_the_point_kernel():
    # away from the singular element the element coefficient is the integral of G over the element
    soil = VISCOELASTIC_SOILS["ci160"]
    speed = 0.7 * float(soil.shear_wave_speed_kt)
    x, lo, hi = jnp.array([10.0]), jnp.array([0.0]), jnp.array([2.0])
    g1, g2 = L.element_kernels(soil, speed, x, lo, hi)
    nodes, weights = np.polynomial.legendre.leggauss(24)
    zeta = 1.0 + nodes
    p1, p2 = L.point_kernels(soil, speed, 10.0 - zeta)
    np.testing.assert_allclose(float(g1[0, 0]), float(jnp.sum(p1 * weights)), rtol=1e-8)
    np.testing.assert_allclose(float(g2[0, 0]), float(jnp.sum(p2 * weights)), rtol=1e-7)


def test_kernels_batch_over_speed_equals_scalar():
    soil = VISCOELASTIC_SOILS["ci80"]
    speeds = jnp.array([2.0, 40.0, 90.0])
    x = jnp.array([-1.0, 0.0, 1.0])
    batched = jax.vmap(lambda v: L.element_kernels(soil, v, x, x - 0.5, x + 0.5))(speeds)
    for i, v in enumerate(speeds):
        single = L.element_kernels(soil, v, x, x - 0.5, x + 0.5)
        np.testing.assert_allclose(np.asarray(batched[0][i]), np.asarray(single[0]), rtol=1e-12)


@pytest.mark.parametrize("name", list(VISCOELASTIC_SOILS))
def test_chebyshev_interpolation_above_one_per_inch_matches_direct_solves(name):
    soil = VISCOELASTIC_SOILS[name]
    nodes_sorted, _ = L._sorted_rule(12)
    high = jnp.asarray(nodes_sorted[nodes_sorted >= 1.0])
    for ratio in (0.0, 0.001, 0.3, 1.0, 1.6):
        v = ratio * float(soil.shear_wave_speed_kt) * L.IN_S_PER_KNOT
        vb, _tail = L._compliance_on_rule(soil, v, 12)
        direct = jax.vmap(lambda b, v=v: L._vbar_one(soil, v, b, False))(high)
        err = jnp.max(jnp.abs(vb[-high.shape[0] :] - direct) / jnp.abs(direct))
        assert float(err) < 1e-8, (ratio, float(err))


def test_complex_sqrt_is_numpys_principal_root_with_its_derivative():
    # the layer's roots lambda = sqrt(L) in real arithmetic: the principal branch (Re >= 0, the
    # sign of Im following Im z on the negative real axis, signed zeros included) to a few ulp,
    # over 16 decades, and the holomorphic derivative 1 / (2 sqrt z)
    rng = np.random.default_rng(11)
    mag = 10.0 ** rng.uniform(-8, 8, (2, 4000))
    z = rng.standard_normal(4000) * mag[0] + 1j * rng.standard_normal(4000) * mag[1]
    edges = np.array([-4.0, 4.0, 0.0, 1j, -1j, -1e-300 + 1e-300j, 3.0 - 1e-12j], dtype=complex)
    edges = np.concatenate([edges, [complex(-4.0, -0.0), complex(-4.0, 0.0), complex(0.0, -0.0)]])
    z = np.concatenate([z, edges])
    got = np.asarray(jax.jit(L._csqrt)(jnp.asarray(z)))
    want = np.sqrt(z)
    np.testing.assert_allclose(got, want, rtol=4e-16, atol=0)
    assert np.array_equal(np.signbit(got.imag[-3:]), np.signbit(want.imag[-3:]))

    def parts(x, y):
        r = L._csqrt(jax.lax.complex(x, y))
        return jnp.real(r), jnp.imag(r)

    for x, y in [(1.0, 2.0), (-3.0, 0.5), (-3.0, -0.5), (2.0, -1e-6), (-1e-3, 7.0)]:
        (dre_dx, dre_dy), (dim_dx, dim_dy) = jax.jacfwd(parts, argnums=(0, 1))(x, y)
        d = 0.5 / np.sqrt(complex(x, y))  # d sqrt/dz; Cauchy-Riemann: d/dx = d, d/dy = i d
        np.testing.assert_allclose(
            [dre_dx, dim_dx, dre_dy, dim_dy], [d.real, d.imag, -d.imag, d.real], rtol=1e-14
        )

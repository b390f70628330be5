"""Model B soil strength: cone index method, its inverse in h, CBR interpolation."""

import jax
import jax.numpy as jnp
import numpy as np
import scipy.special

from tiresoil_jax import (
    VISCOELASTIC_SOILS,
    cone_index,
    elastic_soil,
    replace,
    soil_from_cbr,
    thickness_from_cone_index,
)
from tiresoil_jax.model_b._strength import _j1, disc_compliance_in_per_psi


def test_bessel_j1():
    x = np.array([1e-6, 0.3, 2.0, 7.0, 11.9, 12.1, 40.0, 95.0])
    np.testing.assert_allclose(np.asarray(_j1(jnp.asarray(x))), scipy.special.j1(x), rtol=5e-7, atol=1e-12)


def test_disc_compliance_is_boussinesq_on_a_half_space():
    e, nu, a = 1000.0, 0.3, 0.4
    soil = elastic_soil(e, nu, thickness_in=1e5)
    np.testing.assert_allclose(
        float(disc_compliance_in_per_psi(soil, a)), 16 * (1 - nu**2) * a / (3 * np.pi * e), rtol=1e-4
    )


def test_cone_index_scales_with_an_elastic_modulus_and_inverse_recovers_h():
    soil = elastic_soil(2000.0, 0.3, thickness_in=5.0)
    ci = float(cone_index(soil))
    stiffer = float(cone_index(replace(soil, E_psi=4000.0, E2_psi=4000.0, G_psi=2 * soil.G_psi)))
    np.testing.assert_allclose(stiffer, 2 * ci, rtol=1e-10)  # linear elastic: CI proportional to E
    thicker = float(cone_index(replace(soil, thickness_in=20.0)))
    assert thicker < ci  # a thinner layer over a rigid base is stiffer
    h, ok = thickness_from_cone_index(replace(soil, thickness_in=1.0), ci)
    assert bool(ok) and abs(float(h) / 5.0 - 1) < 1e-5


def test_cbr_interpolation_hits_the_table_and_is_monotone():
    for cbr, name in ((2.0, "ci80"), (3.0, "ci120"), (4.0, "ci160"), (6.0, "ci240")):
        s, ref = soil_from_cbr(cbr), VISCOELASTIC_SOILS[name]
        for f in ref._field_names:
            np.testing.assert_allclose(float(getattr(s, f)), float(getattr(ref, f)), rtol=1e-12)
    cbr = jnp.linspace(2.0, 6.0, 41)
    e = np.asarray(soil_from_cbr(cbr).E_psi)
    assert np.all(np.diff(e) > 0)
    grad = jax.grad(lambda c: soil_from_cbr(c).E_psi)(2.5)
    assert np.isfinite(float(grad)) and float(grad) > 0

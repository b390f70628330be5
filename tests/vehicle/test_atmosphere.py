import jax
import numpy as np
import pytest

import tiresoil_jax as ts


def test_isa_reference_values():
    assert float(ts.isa(0.0).density_slug_ft3) == pytest.approx(0.0023769, rel=1e-12)
    atm = ts.isa(4000.0)
    assert float(atm.density_ratio) == pytest.approx(0.8881, abs=5e-5)  # spec: 0.8881
    assert float(atm.density_slug_ft3) == pytest.approx(0.0021109, rel=2e-5)
    assert float(atm.temperature_k) == pytest.approx(288.15 - 0.0065 * 4000 * 0.3048, rel=1e-12)


def test_isa_monotone_and_differentiable():
    h = np.linspace(0.0, 30000.0, 61)
    atm = ts.isa(h)
    assert np.all(np.diff(np.asarray(atm.density_ratio)) < 0)
    assert np.all(np.diff(np.asarray(atm.pressure_ratio)) < 0)
    g = jax.grad(lambda x: ts.isa(x).density_ratio)(4000.0)
    fd = (ts.isa(4000.5).density_ratio - ts.isa(3999.5).density_ratio) / 1.0
    np.testing.assert_allclose(g, fd, rtol=1e-7)

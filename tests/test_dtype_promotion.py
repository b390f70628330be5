"""The tests run under strict dtype promotion (tests/conftest.py); the models trace under it too."""

import jax
import jax.numpy as jnp
import numpy as np

import tiresoil_jax as ts


def test_the_suite_runs_with_strict_promotion():
    assert jax.config.jax_numpy_dtype_promotion == "strict"


def test_both_models_and_the_ground_rolls_trace_without_implicit_promotion():
    tire = ts.Tire(20.0, 13.0, 60.0, 5.0, 7.0)
    sand = ts.bekker_soil("paper_sand")
    ac = ts.load_aircraft("c130e_reference")
    loads = jnp.array([5e3, 1e4])
    with jax.numpy_dtype_promotion("strict"):
        eq = ts.tire_equilibrium(tire, sand, loads, 60.0)
        grad = jax.grad(lambda load: ts.tire_equilibrium(tire, sand, load, 60.0).drag_lb)(8e3)
        take = ts.takeoff_ground_roll(ac, sand, jnp.array([110e3, 130e3]), 0.0, 100.0, 60.0)
        # Model B: the layer's complex algebra runs under standard promotion inside (_complex_arithmetic)
        contact = ts.rolling_contact(ts.pi_tire(21), ts.VISCOELASTIC_SOILS["ci120"], 9300.0, 30.0)
    assert np.all(np.asarray(eq.status) == 0) and np.isfinite(float(grad))
    assert np.all(np.asarray(take.status) == 0) and int(contact.status) == 0
    with jax.numpy_dtype_promotion("standard"):
        standard = ts.rolling_contact(ts.pi_tire(21), ts.VISCOELASTIC_SOILS["ci120"], 9300.0, 30.0)
    np.testing.assert_allclose(float(contact.drag_lb), float(standard.drag_lb), rtol=1e-14)

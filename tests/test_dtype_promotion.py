"""Model A, the gear and the ground rolls trace under strict dtype promotion: no implicit casts.

Model B is not covered: its layer kernels mix real and complex arithmetic on purpose (the
Fourier-domain compliance), which strict promotion forbids without explicit casts at every term.
"""

import jax
import jax.numpy as jnp
import numpy as np

import tiresoil_jax as ts


def test_model_a_and_ground_rolls_need_no_implicit_promotion():
    tire = ts.Tire(20.0, 13.0, 60.0, 5.0, 7.0)
    sand = ts.bekker_soil("paper_sand")
    ac = ts.load_aircraft("c130e_reference")
    loads = jnp.array([5e3, 1e4])
    with jax.numpy_dtype_promotion("strict"):
        eq = jax.jit(lambda load: ts.tire_equilibrium(tire, sand, load, 60.0))(loads)
        forces = jax.jit(lambda v: ts.soil_forces(tire, sand, v, 0.1, 0.2))(jnp.array([10.0, 90.0]))
        grad = jax.jit(jax.grad(lambda load: ts.tire_equilibrium(tire, sand, load, 60.0).drag_lb))(8e3)
        take = ts.takeoff_ground_roll(ac, sand, jnp.array([110e3, 130e3]), 0.0, 100.0, 60.0)
        land = ts.landing_ground_roll(ac, None, 120e3, 0.0, 100.0, 60.0)
    assert np.all(np.asarray(eq.status) == 0) and np.all(np.isfinite(np.asarray(forces.drag_lb)))
    assert np.isfinite(float(grad)) and np.all(np.asarray(take.status) == 0) and int(land.status) == 0
    # the strict run computes what the default run computes
    np.testing.assert_allclose(eq.drag_lb, ts.tire_equilibrium(tire, sand, loads, 60.0).drag_lb, rtol=1e-14)

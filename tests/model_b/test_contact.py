"""Model B: the multi-spring tire and the rolling contact solve (spec 03)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import tiresoil_jax as ts
from tests.helpers import assert_case_matches_batch, central_difference
from tiresoil_jax import Status, replace
from tiresoil_jax.model_b._contact import (
    _contact_kernels_dense,
    contact_kernels,
    rolling_contact,
    rut_depth_in,
)
from tiresoil_jax.model_b._layer import VISCOELASTIC_SOILS
from tiresoil_jax.model_b._springtire import (
    PI_TIRE_Q,
    PI_TIRE_TABLE,
    fit_spring_constants,
    pi_tire,
    rigid_load_lb,
)

LOAD = 9300.0


@pytest.fixture(scope="module")
def sweep():
    """The paper's case on the four soils, 0.02 <= V/V_s <= 1.6, one batch."""
    soils = jax.tree_util.tree_map(lambda *x: jnp.array(x)[:, None], *VISCOELASTIC_SOILS.values())
    ratios = jnp.linspace(0.02, 1.6, 80)
    result = rolling_contact(pi_tire(21), soils, LOAD, ratios[None, :] * soils.shear_wave_speed_kt)
    return np.asarray(ratios), result


def test_spring_fit_reproduces_the_papers_constants_and_column():
    tire = pi_tire(15)
    q1, q2 = fit_spring_constants(23.0, tire.spring_x_in, PI_TIRE_TABLE[:, 0], PI_TIRE_TABLE[:, 1])
    assert abs(q1 / PI_TIRE_Q[0] - 1) < 0.01 and abs(q2 / PI_TIRE_Q[1] - 1) < 0.01
    loads = np.asarray(rigid_load_lb(tire, PI_TIRE_TABLE[1:, 0]))
    np.testing.assert_allclose(loads, PI_TIRE_TABLE[1:, 2], rtol=0.02)
    # extra springs at the same spacing do not touch a rigid surface below 3 in: same fit
    assert abs(pi_tire(21).q1_lb_in - q1) < 1e-9 and abs(pi_tire(21).q2_lb_in2 - q2) < 1e-9


def test_inflation_scaling_is_smiley_horne():
    tire = pi_tire()
    softer = tire.at_inflation(50.0)
    ratio = (50.0 + 8.0) / (100.0 + 8.0)
    np.testing.assert_allclose(
        float(rigid_load_lb(softer, 2.0)), ratio * float(rigid_load_lb(tire, 2.0)), rtol=1e-12
    )


def test_toeplitz_kernels_equal_dense_kernels():
    tire, soil = pi_tire(15), VISCOELASTIC_SOILS["ci120"]
    for fast, dense in zip(contact_kernels(tire, soil, 55.0), _contact_kernels_dense(tire, soil, 55.0)):
        np.testing.assert_allclose(
            np.asarray(fast), np.asarray(dense), rtol=1e-10, atol=1e-12 * float(jnp.max(jnp.abs(dense)))
        )


def test_equilibrium_carries_the_load_and_satisfies_compatibility(sweep):
    _ratios, r = sweep
    assert np.all(np.asarray(r.status) == Status.OK)
    np.testing.assert_allclose(np.asarray(r.vertical_lb), LOAD, rtol=1e-9)
    # compatibility on the strips in contact: eps_v + z = R sin(theta) - h_axle
    x = np.asarray(r.strip_x_in)
    delta = np.sqrt(23.0**2 - x**2)[None, None, :] - np.asarray(r.axle_height_in)[..., None]
    gap = np.asarray(r.tire_deflection_in) + np.asarray(r.soil_deflection_in) - delta
    assert np.max(np.abs(gap)) < 1e-9
    # no tension: pressure >= 0, zero where the tire does not touch
    p = np.asarray(r.pressure_psi)
    assert np.all(p >= 0) and np.all(p[np.asarray(r.tire_deflection_in) <= 0] == 0)
    assert not np.any(np.asarray(r.footprint_truncated))


def test_drag_and_sinkage_trends_of_the_paper(sweep):
    ratios, r = sweep
    drag = np.asarray(r.drag_lb) / LOAD
    sink = np.asarray(r.sinkage_in) / 46.0
    low = (ratios >= 0.1) & (ratios <= 0.7)
    for i, name in enumerate(VISCOELASTIC_SOILS):
        # high near zero speed, then a low level slightly above mu0 = 0.03
        assert drag[i, 0] > 1.3 * drag[i, low].min(), name
        assert 0.03 < drag[i, low].min() < 0.045, name
        # then a rise to a peak above the shear wave speed, then a fall
        peak = ratios[np.argmax(drag[i])]
        assert 1.0 <= peak <= 1.35, (name, peak)
        assert np.argmax(drag[i]) < len(ratios) - 5, name
        if name != "ci240":  # on the stiffest soil the peak is broad: 0.052 at 1.32 V_s, 0.050 at 1.6 V_s
            assert drag[i, -1] < 0.8 * drag[i].max(), name
        # sinkage peaks near the shear wave speed and then falls fast
        speak = ratios[np.argmax(sink[i])]
        assert 0.9 <= speak <= 1.35, (name, speak)
        assert np.argmax(sink[i]) < len(ratios) - 5, name
        if name != "ci240":
            assert sink[i, -1] < 0.75 * sink[i].max(), name
    # the softest soils: both peaks inside the paper's ranges
    for i in (0, 1):
        assert 1.0 <= ratios[np.argmax(drag[i])] <= 1.2
        assert 0.9 <= ratios[np.argmax(sink[i])] <= 1.02
        assert sink[i, -1] < 0.6 * sink[i].max()
    # softer soil, more drag and sinkage at every speed
    assert np.all(np.diff(drag[:, low], axis=0) < 0) and np.all(np.diff(sink, axis=0) < 0)


def test_symmetric_at_rest_without_friction():
    tire = replace(pi_tire(21), friction=0.0)
    soil = replace(VISCOELASTIC_SOILS["ci240"], E_over_eta2_per_s=0.0)  # elastic: a well-posed static case
    r = rolling_contact(tire, soil, LOAD, 0.0)
    p, z = np.asarray(r.pressure_psi), np.asarray(r.soil_deflection_in)
    np.testing.assert_allclose(p, p[::-1], atol=1e-9 * p.max())
    np.testing.assert_allclose(z, z[::-1], atol=1e-9 * z.max())
    assert abs(float(r.drag_lb)) < 1e-8 * LOAD
    # and asymmetric at speed: the soil ahead is less deformed
    moving = rolling_contact(tire, VISCOELASTIC_SOILS["ci240"], LOAD, 40.0)
    zm = np.asarray(moving.soil_deflection_in)
    assert zm[2] > zm[-3]


def test_batched_equals_scalar():
    tire, soil = pi_tire(21), VISCOELASTIC_SOILS["ci120"]
    speeds = jnp.array([5.0, 60.0, 80.0])
    loads = jnp.array([6000.0, 9300.0, 11000.0])
    batch = rolling_contact(tire, soil, loads, speeds)
    for i in range(3):
        one = rolling_contact(tire, soil, loads[i], speeds[i])
        assert_case_matches_batch(
            one,
            batch,
            i,
            rtol=1e-10,
            atol=1e-12,
            fields=("drag_lb", "sinkage_in", "moment_in_lb", "footprint_length_in", "status"),
        )


def test_gradients_match_finite_differences():
    tire, soil = pi_tire(21), VISCOELASTIC_SOILS["ci120"]

    def outputs(log_e, log_g, log_m, load, speed):
        s = replace(
            soil,
            E_psi=jnp.exp(log_e),
            E2_psi=jnp.exp(log_e),
            G_psi=jnp.exp(log_g),
            E_over_eta2_per_s=jnp.exp(log_m),
        )
        r = rolling_contact(tire, s, load, speed, on_error="status")
        return jnp.stack([r.drag_lb, r.axle_height_in, r.moment_in_lb])

    x0 = (jnp.log(2500.0), jnp.log(300.0), jnp.log(0.7), 9300.0, 50.0)
    jac = jax.jacfwd(outputs, argnums=(0, 1, 2, 3, 4))(*x0)
    steps = (1e-4, 1e-4, 1e-4, 1.0, 1e-3)
    for k, h in enumerate(steps):
        fd = central_difference(lambda x: outputs(*x), np.asarray(x0, dtype=float), k, h)
        np.testing.assert_allclose(
            np.asarray(jac[k]), np.asarray(fd), rtol=2e-5, atol=1e-7 * float(jnp.max(jnp.abs(fd)))
        )
    assert all(bool(jnp.all(jnp.isfinite(j))) for j in jac)


def test_bad_input_named_eagerly_and_status_under_jit():
    tire, soil = pi_tire(), VISCOELASTIC_SOILS["ci80"]
    with pytest.raises(ValueError, match=r"soil\.nu = 0\.6"):
        rolling_contact(tire, replace(soil, nu=0.6), LOAD, 30.0)
    with pytest.raises(ValueError, match=r"soil\.thickness_in = -5"):
        rolling_contact(tire, replace(soil, thickness_in=-5.0), LOAD, 30.0)
    with pytest.raises(ValueError, match=r"soil\.E_psi"):
        rolling_contact(tire, replace(soil, E_psi=0.0), LOAD, 30.0)
    nus = jnp.array([0.1885, 0.7])
    r = jax.jit(lambda nu: rolling_contact(tire, replace(soil, nu=nu), LOAD, 30.0))(nus)
    assert list(np.asarray(r.status)) == [Status.OK, Status.INVALID_INPUT]
    assert np.isfinite(float(r.drag_lb[0])) and np.isnan(float(r.drag_lb[1]))
    # the invalid case does not change the valid one
    alone = rolling_contact(tire, soil, LOAD, 30.0)
    np.testing.assert_allclose(float(r.drag_lb[0]), float(alone.drag_lb), rtol=1e-12)
    # a load the tire cannot carry: a named error eagerly, a status code otherwise
    with pytest.raises(ts.StatusError, match="rolling_contact: no equilibrium for load_lb = 1e") as err:
        rolling_contact(tire, soil, 1e6, 30.0)
    bad = rolling_contact(tire, soil, 1e6, 30.0, on_error="status")
    assert int(bad.status) in (Status.OVERLOAD, Status.NOT_CONVERGED)
    # the exception class is the status's own (OVERLOAD: a ValueError, as in tire_equilibrium)
    assert err.value.status == int(bad.status)
    assert isinstance(err.value, ValueError if err.value.status == Status.OVERLOAD else RuntimeError)


def test_rut_recovery():
    z = rut_depth_in(2.0, 0.7, jnp.array([0.0, 1.0, 10.0]))
    np.testing.assert_allclose(np.asarray(z), 2.0 * np.exp(-0.7 * np.array([0.0, 1.0, 10.0])), rtol=1e-14)
    assert float(rut_depth_in(2.0, 0.0, 100.0)) == 2.0


def test_soil_profile_matches_the_strip_deflections_and_decays_away():
    from tiresoil_jax import soil_profile_in

    tire, soil = pi_tire(21), VISCOELASTIC_SOILS["ci120"]
    r = rolling_contact(tire, soil, LOAD, 60.0)
    z = soil_profile_in(tire, soil, 60.0, r, r.strip_x_in)
    np.testing.assert_allclose(np.asarray(z), np.asarray(r.soil_deflection_in), rtol=1e-10)
    far = soil_profile_in(tire, soil, 60.0, r, jnp.array([-38.0, 38.0]))
    assert float(jnp.max(jnp.abs(far))) < float(jnp.max(r.soil_deflection_in))


def test_quasi_static_ci80_reports_no_equilibrium_instead_of_crashing():
    # spec 03: with E2/E = 1 the relaxed CI 80 soil is nearly fluid in shear; below V/V_s ~ 0.001 the
    # tire finds no equilibrium. That must come back as a status code, with the sinkage growing as V -> 0.
    tire, soil = pi_tire(21), VISCOELASTIC_SOILS["ci80"]
    ratios = jnp.array([0.0, 1e-4, 2e-3, 5e-3, 0.02])
    r = rolling_contact(tire, soil, LOAD, ratios * soil.shear_wave_speed_kt, on_error="status")
    status = np.asarray(r.status)
    assert status[0] != Status.OK and status[1] != Status.OK
    assert np.all(status[2:] == Status.OK)
    sink = np.asarray(r.sinkage_in)[2:]
    assert np.all(np.diff(sink) < 0) and sink[0] > 3 * sink[-1]
    with pytest.raises(ts.StatusError, match="no equilibrium"):
        rolling_contact(tire, soil, LOAD, 0.0)


def test_strips_entering_contact_keep_outputs_continuous_and_gradients_finite():
    # sweeping the load moves the footprint edges across strips: the drag must not jump, its
    # load derivative must stay finite, and the contact count must change across the sweep
    tire, soil = pi_tire(21), VISCOELASTIC_SOILS["ci120"]
    loads = jnp.linspace(3000.0, 12000.0, 46)

    def drag(load):
        return rolling_contact(tire, soil, load, 45.0, on_error="status").drag_lb

    r = rolling_contact(tire, soil, loads, 45.0)
    counts = np.sum(np.asarray(r.tire_deflection_in) > 0, axis=-1)
    assert counts.max() - counts.min() >= 4
    grads = np.asarray(jax.vmap(jax.jacfwd(drag))(loads))  # forward mode: the IFT tangent, cheaper to compile
    assert np.all(np.isfinite(grads)) and np.all(grads > 0)
    d = np.asarray(r.drag_lb)
    step = float(loads[1] - loads[0])
    # no jumps: every increment within 50 % of the local slope estimate
    np.testing.assert_allclose(np.diff(d), 0.5 * (grads[1:] + grads[:-1]) * step, rtol=0.5)


def test_contact_outputs_converge_with_kernel_quadrature_order():
    # the softest soils above V_s are the hardest case for the beta rule (guided-wave poles near the axis)
    tire, soil = pi_tire(21), VISCOELASTIC_SOILS["ci80"]
    speeds = jnp.array([0.3, 1.0, 1.3, 1.6]) * soil.shear_wave_speed_kt
    a = rolling_contact(tire, soil, LOAD, speeds, order=12)
    b = rolling_contact(tire, soil, LOAD, speeds, order=20)
    np.testing.assert_allclose(np.asarray(a.drag_lb), np.asarray(b.drag_lb), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(a.sinkage_in), np.asarray(b.sinkage_in), rtol=1e-6)


def test_solve_at_given_axle_height_is_the_inverse_of_the_load_search():
    from tiresoil_jax import rolling_contact_at_height

    tire, soil = pi_tire(21), VISCOELASTIC_SOILS["ci160"]
    speeds = jnp.array([10.0, 60.0, 90.0])
    by_load = rolling_contact(tire, soil, LOAD, speeds)
    by_height = rolling_contact_at_height(tire, soil, by_load.axle_height_in, speeds)
    assert np.all(np.asarray(by_height.status) == Status.OK)
    np.testing.assert_allclose(np.asarray(by_height.vertical_lb), LOAD, rtol=1e-8)
    np.testing.assert_allclose(np.asarray(by_height.drag_lb), np.asarray(by_load.drag_lb), rtol=1e-8)
    # lower axle, more load; gradient of the load w.r.t. the height is finite and negative
    dload = jax.jacfwd(lambda h: rolling_contact_at_height(tire, soil, h, 60.0).vertical_lb)(
        by_load.axle_height_in[1]
    )
    assert np.isfinite(float(dload)) and float(dload) < 0
    above = rolling_contact_at_height(tire, soil, 30.0, 60.0)  # axle above the tire's radius: no contact
    assert int(above.status) == Status.INVALID_INPUT


def test_an_empty_batch_comes_back_empty():
    # the batched solve gathers unfinished lanes; with no lanes there is nothing to gather from
    tire, soil = ts.pi_tire(7), ts.viscoelastic_soil("ci120")
    r = ts.rolling_contact(tire, soil, jnp.zeros((0,)) + 9300.0, 30.0)
    assert r.drag_lb.shape == (0,) and r.status.shape == (0,) and r.pressure_psi.shape == (0, 7)

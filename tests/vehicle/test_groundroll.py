"""Ground equilibrium and ground rolls: closed forms, moment balance, soil effects, gradients."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import tiresoil_jax as ts
from tests.helpers import central_difference
from tiresoil_jax._core.units import FT_S_PER_KNOT, G_FT_S2

WEIGHTS = jnp.array([105e3, 120e3, 135e3])


def test_hard_runway_takeoff_closed_form(ac):
    # Constant thrust, no aerodynamics, no friction: a = g T / W, s = V^2 / (2 a), t = V / a.
    bare = ts.replace(ac, thrust_per_kt_lbf=0.0, cl_ground=0.0, cd_ground=0.0, mu_rolling=0.0, cm_ground=0.0)
    out = ts.takeoff_ground_roll(bare, None, WEIGHTS, 0.0, 90.0, 60.0)
    a = G_FT_S2 * 4 * ac.thrust_static_lbf / WEIGHTS
    v = 90.0 * FT_S_PER_KNOT
    np.testing.assert_allclose(out.distance_ft, v**2 / (2 * a), rtol=1e-12)
    np.testing.assert_allclose(out.time_s, v / a, rtol=1e-12)
    # Thrust scales with density ratio (exponent 1): s grows by 1/sigma at altitude.
    high = ts.takeoff_ground_roll(bare, None, WEIGHTS, 4000.0, 90.0, 60.0)
    np.testing.assert_allclose(
        high.distance_ft / out.distance_ft, 1 / ts.isa(4000.0).density_ratio, rtol=1e-12
    )


def test_hard_runway_landing_closed_form(ac):
    # Eq. 28 braking, no lags, no reverse, no aerodynamics: a = -g K mu_b, s = V^2 / (2 g K mu_b),
    # K and mu_b those of the hard-runway surface.
    bare = ts.replace(
        ac,
        torque_braking=0.0,
        cl_ground=0.0,
        cd_ground=0.0,
        cm_ground=0.0,
        reverse_thrust_lbf=0.0,
        brake_delay_s=0.0,
        reverse_delay_s=0.0,
    )
    out = ts.landing_ground_roll(bare, None, WEIGHTS, 0.0, 100.0, 60.0)
    hard = ts.named_surface("hard_runway")
    decel = G_FT_S2 * hard.brake_effectiveness * hard.mu_braking
    v = 100.0 * FT_S_PER_KNOT
    np.testing.assert_allclose(out.distance_ft, v**2 / (2 * decel), rtol=1e-12)
    # A free-rolling lag first: distance grows by about V * lag.
    lagged = ts.landing_ground_roll(
        ts.replace(bare, brake_delay_s=2.0, reverse_delay_s=2.0), None, WEIGHTS, 0.0, 100.0, 60.0
    )
    v1 = v - G_FT_S2 * ac.mu_rolling * 2.0
    want = (v + v1) / 2 * 2.0 + v1**2 / (2 * decel)
    np.testing.assert_allclose(lagged.distance_ft, want, rtol=1e-10)


def test_reverse_thrust_only_landing_closed_form_and_limits(ac, sand):
    """Issue 21 item 5 (three of the paper's landings used reverse thrust only): brakes=False.

    Hard runway, no aerodynamics, constant reverse thrust R from t_r on: coasting at mu_r for t_r,
    then a = -g (mu_r + R / W): s = V t_r - g mu_r t_r^2 / 2 + V1^2 / (2 a)."""
    bare = ts.replace(ac, cl_ground=0.0, cd_ground=0.0, cm_ground=0.0, thrust_density_exponent=0.0)
    bare = ts.replace(bare, reverse_delay_s=1.5, brake_delay_s=0.5)
    # the reverse thrust of this aircraft does not depend on speed (checked, not assumed)
    rev = [float(ts.thrust_lbf(bare, v, 1.0, reverse=True)) for v in (0.0, 100.0)]
    assert rev[0] == rev[1] < 0
    out = ts.landing_ground_roll(bare, None, WEIGHTS, 0.0, 100.0, 60.0, brakes=False)
    v, t_r, mu = 100.0 * FT_S_PER_KNOT, 1.5, float(ac.mu_rolling)
    v1 = v - G_FT_S2 * mu * t_r
    decel = G_FT_S2 * (mu + -rev[0] / WEIGHTS)
    want = (v + v1) / 2 * t_r + v1**2 / (2 * decel)
    np.testing.assert_allclose(out.distance_ft, want, rtol=1e-10)
    # Without brakes the roll is longer, on the hard runway and on sand, and the brake lag is moot.
    for soil in (None, sand):
        braked = ts.landing_ground_roll(ac, soil, WEIGHTS, 0.0, 100.0, 60.0)
        free = ts.landing_ground_roll(ac, soil, WEIGHTS, 0.0, 100.0, 60.0, brakes=False)
        assert bool(jnp.all(free.distance_ft > 1.2 * braked.distance_ft))
        late = ts.landing_ground_roll(
            ts.replace(ac, brake_delay_s=9.0), soil, WEIGHTS, 0.0, 100.0, 60.0, brakes=False
        )
        np.testing.assert_allclose(late.distance_ft, free.distance_ft, rtol=1e-12)
    # It reaches the landing distance and the max landing weight; a non-bool is refused.
    d = ts.landing_distance(ac, sand, 120e3, 0.0, 60.0, brakes=False)
    free = ts.landing_ground_roll(ac, sand, 120e3, 0.0, d.touchdown_speed_kt, 60.0, brakes=False)
    assert float(d.ground_roll_ft) == pytest.approx(float(free.distance_ft), rel=1e-12)
    m = ts.max_landing_weight(ac, None, field_length_ft=3000.0, altitude_ft=0.0, inflation_psi=60.0)
    m_free = ts.max_landing_weight(
        ac, None, field_length_ft=3000.0, altitude_ft=0.0, inflation_psi=60.0, brakes=False
    )
    assert float(m_free.gross_weight_lb) < float(m.gross_weight_lb)
    with pytest.raises(TypeError, match="brakes = 1 must be True or False"):
        ts.landing_ground_roll(ac, None, 120e3, 0.0, 100.0, 60.0, brakes=1)


def test_gear_moment_and_vertical_balance(ac, sand):
    speeds = jnp.linspace(0.0, 100.0, 11)
    sigma = 1.0

    def state(v, aircraft=ac, soil=sand):
        return ts.gear_equilibrium(
            aircraft,
            soil,
            120e3,
            v,
            sigma,
            60.0,
            ground_friction=aircraft.mu_rolling,
            thrust=ts.thrust_lbf(aircraft, v, sigma),
        )

    st = jax.jit(jax.vmap(state))(speeds)
    # Eq. 25: gear loads carry W - L.
    np.testing.assert_allclose(st.nose_load_lb + st.main_load_lb, 120e3 - st.lift_lb, rtol=1e-12)
    # Eq. 26 about the main-gear contact, with m a recomputed from Eq. 24.
    m_a = st.accel_ft_s2 * 120e3 / G_FT_S2
    moment = (
        ac.wheelbase_ft * st.nose_load_lb
        - ac.cg_ahead_of_main_ft * (120e3 - st.lift_lb)
        - ac.thrust_line_height_ft * st.thrust_lb
        + ac.cg_height_ft * (st.aero_drag_lb + m_a)
    )
    np.testing.assert_allclose(moment, 0.0, atol=1e-6 * 120e3 * ac.wheelbase_ft)
    # The nose unloads as lift grows with speed, and with a nose-up aerodynamic moment.
    assert np.all(np.diff(np.asarray(st.nose_load_lb)) < 0)
    nose_up = jax.jit(jax.vmap(lambda v: state(v, ts.replace(ac, cm_ground=0.05))))(speeds)
    assert np.all(np.asarray(nose_up.nose_load_lb)[1:] < np.asarray(st.nose_load_lb)[1:])
    # Soil drag acts below the c.g.: it pitches the nose down (more nose load than on a hard runway).
    hard = jax.jit(jax.vmap(lambda v: state(v, soil=None)))(speeds)
    assert np.all(np.asarray(st.nose_load_lb) > np.asarray(hard.nose_load_lb))


def test_soil_lengthens_takeoff_and_soft_soil_stops_it(ac, sand):
    hard = ts.takeoff_ground_roll(ac, None, WEIGHTS, 0.0, 90.0, 60.0)
    soft = ts.takeoff_ground_roll(ac, sand, WEIGHTS, 0.0, 90.0, 60.0)
    assert bool(jnp.all(soft.can_take_off)) and bool(jnp.all(soft.status == 0))
    assert bool(jnp.all(soft.distance_ft > hard.distance_ft))
    # Relatively more at heavy weight (smaller excess thrust), as in the paper.
    ratio = np.asarray(soft.distance_ft / hard.distance_ft)
    assert np.all(np.diff(ratio) > 0)
    np.testing.assert_allclose(soft.max_main_sinkage_in, 2.0, rtol=1e-9)  # flattened mains: Z0
    # Much softer sand: the soil drag exceeds the excess thrust before lift-off.
    mud = ts.takeoff_ground_roll(ac, ts.replace(sand, k_phi=8.0), WEIGHTS, 0.0, 90.0, 60.0)
    stuck = ~np.asarray(mud.can_take_off)
    assert stuck.any()
    assert np.all(np.isinf(np.asarray(mud.distance_ft)[stuck]))
    assert np.all((np.asarray(mud.stall_speed_kt)[stuck] > 0) & (np.asarray(mud.stall_speed_kt)[stuck] < 90))
    assert not np.isnan(np.asarray(mud.distance_ft)).any()


def test_quadrature_converges(ac, sand):
    # Refining the speed nodes (gear solves) and the landing's lag steps changes
    # the distance by far less than the 0.1 % the issue asks for.
    w = jnp.array([105e3, 135e3, 155e3])
    kw = {"on_error": "status"}
    coarse = ts.takeoff_ground_roll(ac, sand, w, 0.0, 90.0, 60.0, **kw)
    fine = ts.takeoff_ground_roll(ac, sand, w, 0.0, 90.0, 60.0, speed_nodes=65, **kw)
    assert np.abs(np.asarray(coarse.distance_ft / fine.distance_ft) - 1).max() < 1e-4
    coarse = ts.landing_ground_roll(ac, sand, w, 4000.0, 105.0, 60.0, **kw)
    fine = ts.landing_ground_roll(ac, sand, w, 4000.0, 105.0, 60.0, speed_nodes=65, lag_steps=32, **kw)
    assert np.abs(np.asarray(coarse.distance_ft / fine.distance_ft) - 1).max() < 1e-4
    # A coarse rule is visibly worse: the test can fail.
    rough = ts.takeoff_ground_roll(ac, ts.replace(sand, k_phi=20.0), w, 0.0, 90.0, 60.0, speed_nodes=4, **kw)
    finer = ts.takeoff_ground_roll(ac, ts.replace(sand, k_phi=20.0), w, 0.0, 90.0, 60.0, speed_nodes=65, **kw)
    assert np.abs(np.asarray(rough.distance_ft / finer.distance_ft) - 1).max() > 1e-4


def test_gear_split_matches_single_tire_equilibria(ac, sand):
    # The joint gear solve must put each tire exactly where the one-tire solver puts it.
    speeds = jnp.array([0.0, 40.0, 80.0, 100.0])
    st = jax.jit(
        jax.vmap(
            lambda v: ts.gear_equilibrium(
                ac, sand, 140e3, v, 0.9, 75.0, ground_friction=ac.mu_rolling, thrust=ts.thrust_lbf(ac, v, 0.9)
            )
        )
    )(speeds)
    assert bool(jnp.all(st.status == 0))
    p_c = ac.carcass_fraction_of_rated * ac.main_rated_psi
    main = ts.Tire(ac.main_radius_in, ac.main_width_in, 75.0, p_c, 0.9 * ac.main_width_in)
    nose = ts.Tire(ac.nose_radius_in, ac.nose_width_in, 75.0, p_c, 0.9 * ac.nose_width_in)
    eq_m = ts.tire_equilibrium(main, sand, st.main_load_lb / ac.main_tires, speeds)
    eq_n = ts.tire_equilibrium(nose, sand, st.nose_load_lb / ac.nose_tires, speeds)
    np.testing.assert_allclose(st.main_soil_drag_lb, ac.main_tires * eq_m.drag_lb, rtol=1e-9)
    np.testing.assert_allclose(st.nose_soil_drag_lb, ac.nose_tires * eq_n.drag_lb, rtol=1e-9)
    np.testing.assert_allclose(st.main_sinkage_in, eq_m.sinkage_in, rtol=1e-9)


def test_batched_equals_scalar_and_gradients(ac, sand):
    batched = ts.takeoff_ground_roll(ac, sand, WEIGHTS, 0.0, 90.0, 60.0)

    def distance(x):
        w, k_phi, n, p, h = x
        soil = ts.replace(sand, k_phi=k_phi, n=n)
        return ts.takeoff_ground_roll(ac, soil, w, h, 90.0, p).distance_ft

    x0 = np.array([120e3, 33.0, 1.0, 60.0, 2000.0])
    x_b = x0.copy()
    x_b[4] = 0.0
    np.testing.assert_allclose(distance(jnp.asarray(x_b)), batched.distance_ft[1], rtol=1e-12)
    grad = np.asarray(jax.jacfwd(distance)(jnp.asarray(x0)))
    for j, name in enumerate(["gross_weight_lb", "k_phi", "n", "inflation_psi", "altitude_ft"]):
        fd = float(central_difference(lambda x: distance(jnp.asarray(x)), x0, j, 1e-5 * abs(x0[j])))
        assert abs(grad[j] - fd) <= 1e-5 * abs(fd) + 1e-9, (name, grad[j], fd)


def test_landing_on_sand(ac, sand):
    # the same braking surface (the paper's sand, K = 0.55) with and without its soil forces
    hard = ts.landing_ground_roll(ac, None, WEIGHTS, 0.0, 100.0, 60.0, surface="sand")
    soft = ts.landing_ground_roll(ac, sand, WEIGHTS, 0.0, 100.0, 60.0)
    assert bool(jnp.all(soft.status == 0)) and bool(jnp.all(jnp.isfinite(soft.distance_ft)))
    # Soil drag adds to braking and reverse thrust: a shorter roll on this soil.
    assert bool(jnp.all(soft.distance_ft < hard.distance_ft))
    assert bool(jnp.all(soft.max_soil_drag_lb > 0))


def test_bad_operation_inputs_name_the_field(ac, sand, tmp_path):
    with pytest.raises(ValueError, match=r"gross_weight_lb = -1\.0"):
        ts.takeoff_ground_roll(ac, None, -1.0, 0.0, 90.0, 60.0)
    with pytest.raises(ValueError, match=r"liftoff_speed_kt = 0\.0"):
        ts.takeoff_ground_roll(ac, None, 1e5, 0.0, 0.0, 60.0)
    with pytest.raises(ValueError, match=r"touchdown_speed_kt = -5\.0"):
        ts.landing_ground_roll(ac, None, 1e5, 0.0, -5.0, 60.0)
    with pytest.raises(ValueError, match=r"unknown aircraft 'c17'"):
        ts.load_aircraft("c17")
    text = (ts.vehicle._aircraft._data_dir() / "c130e_reference.toml").read_text()
    missing = tmp_path / "missing.toml"
    missing.write_text(text.replace("wheelbase_ft = 32.0", ""))
    with pytest.raises(ValueError, match=r"\[geometry\] wheelbase_ft is missing"):
        ts.load_aircraft(missing)
    negative = tmp_path / "negative.toml"
    negative.write_text(text.replace("wing_area_ft2 = 1745.0", "wing_area_ft2 = -3.0"))
    with pytest.raises(ValueError, match=r"\[aero\] wing_area_ft2 = -3\.0 is outside"):
        ts.load_aircraft(negative)


def test_takeoff_on_sand_matches_the_independent_scipy_roll(ac, sand):
    # benchmarks/reference_groundroll.py: brentq on the moment balance, QUADPACK Model A per tire,
    # Gauss-Legendre in speed; shares no code with the package.
    import dataclasses

    from benchmarks import reference_groundroll as ref

    ac_dict = {f.name: float(getattr(ac, f.name)) for f in dataclasses.fields(ac)}
    soil = {f: float(getattr(sand, f)) for f in ("k_c", "k_phi", "n", "density_slug_ft3")}
    want = ref.takeoff_distance_ft(ac_dict, soil, 120e3, 2000.0, 90.0, 60.0)
    got = float(ts.takeoff_ground_roll(ac, sand, 120e3, 2000.0, 90.0, 60.0).distance_ft)
    assert got == pytest.approx(want, rel=1e-3)
    hard = float(ts.takeoff_ground_roll(ac, None, 120e3, 2000.0, 90.0, 60.0).distance_ft)
    assert got > 1.05 * hard  # the comparison is about soil, not only the airframe


def test_nested_fallback_agrees_with_joint_newton(ac):
    """The straggler path (nested solve in N) lands where joint Newton does, from a poor start."""
    from tiresoil_jax._core.units import dynamic_pressure_psi
    from tiresoil_jax.vehicle import _gear as g

    rng = np.random.default_rng(7)
    m = 24
    soils = ts.BekkerSoil(
        rng.uniform(0, 50, m), 10 ** rng.uniform(0, 4, m), rng.uniform(0.2, 1.8, m), rng.uniform(2.5, 4.0, m)
    )
    weight, speed = rng.uniform(60e3, 155e3, m), rng.uniform(0.0, 90.0, m)
    braking = rng.uniform(size=m) < 0.5
    # Half the braked lanes brake by Eq. 28 (K mu_b on W - L), half by Eq. 27 (brake torque over
    # the main tire's loaded radius, capped at K mu_b x the main load): the moment balance then
    # depends on theta_m and, at the cap, on N.
    torque = braking & (rng.uniform(size=m) < 0.5)
    k_mu = 0.55 * 0.8
    friction = jnp.where(braking & ~torque, k_mu, ac.mu_rolling)
    tau = jnp.where(torque, ts.landing_braking(ac, 0.55, 0.8)[1][0] * rng.uniform(0.5, 3.0, m), 0.0)
    grip = jnp.where(torque, k_mu, 0.0)
    thrust = jnp.where(braking, 0.0, ts.thrust_lbf(ac, speed, 1.0))

    def both(soil, w, v, mu, t, tau, grip):
        gears = g._gears(ac, soil, 70.0, True)
        frame = g._airframe(ac, w, v, 1.0, mu, t, 0.0, (tau, grip))
        q = dynamic_pressure_psi(gears.path.rho[0], v)
        u0 = g._cold_start(ac, w, v, 1.0, mu, t, 0.0)
        joint = g._gear_loop(gears, frame, q, ac.wheelbase_ft, ac.cg_height_ft, u0)
        # A poor start: both tires at the start of their paths, the nose unloaded.
        bad = jnp.stack([gears.path.x_min[0], gears.path.x_min[1], 0.0])
        nested = g._gear_loop(gears, frame, q, ac.wheelbase_ft, ac.cg_height_ft, bad, nested_only=True)
        # The forces it hands back are those at its answer.
        f_check = g._gear_forces(gears, q, nested.u[:2])
        conv_n = nested.converged & jnp.allclose(nested.forces.drag_lb, f_check.drag_lb, rtol=1e-12)
        u_j, u_n = joint.u, nested.u
        return (
            u_j,
            joint.converged & ~jnp.any(joint.overloaded) & ~joint.nested,
            u_n,
            conv_n & nested.nested & ~jnp.any(nested.overloaded) & (nested.unloaded == joint.unloaded),
            frame.on_wheels,
        )

    u_j, ok_j, u_n, ok_n, w_on = jax.jit(jax.vmap(both))(soils, weight, speed, friction, thrust, tau, grip)
    ok_j, ok_n = np.asarray(ok_j), np.asarray(ok_n)
    assert ok_j.sum() >= m // 2  # most cases are ordinary splits
    np.testing.assert_array_equal(ok_n[ok_j], True)
    np.testing.assert_allclose(
        np.asarray(u_n[:, 2])[ok_j], np.asarray(u_j[:, 2])[ok_j], rtol=1e-7, atol=1e-7 * float(np.max(w_on))
    )
    np.testing.assert_allclose(np.asarray(u_n[:, :2])[ok_j], np.asarray(u_j[:, :2])[ok_j], atol=1e-6)


def test_landing_that_needs_the_fallback_is_ok_and_differentiable(ac):
    """dry_sand, 120,000 lb, 100 psi: joint Newton ran out of steps at touchdown (NOT_CONVERGED before)."""
    dry = ts.bekker_soil("dry_sand")

    def dist(k_phi):
        soil = ts.replace(dry, k_phi=k_phi)
        return ts.landing_ground_roll(ac, soil, 120e3, 0.0, 90.0, 100.0, on_error="status")

    out = dist(dry.k_phi)
    assert int(out.status) == 0 and np.isfinite(float(out.distance_ft))
    grad = jax.grad(lambda k: dist(k).distance_ft)(dry.k_phi)
    h = 1e-4 * dry.k_phi
    fd = (float(dist(dry.k_phi + h).distance_ft) - float(dist(dry.k_phi - h).distance_ft)) / (2 * h)
    assert np.isfinite(float(grad))
    np.testing.assert_allclose(float(grad), fd, rtol=1e-4)


def test_gear_equilibrium_validates_its_inputs(ac, sand):
    kw = {"ground_friction": 0.02, "thrust": 1e4}
    with pytest.raises(ValueError, match=r"density_ratio = 0.0 is outside the allowed range \(0, inf\)"):
        ts.gear_equilibrium(ac, sand, 120e3, 50.0, 0.0, 60.0, **kw)
    with pytest.raises(ValueError, match=r"soil\.n = 2.5 is outside"):
        ts.gear_equilibrium(ac, ts.replace(sand, n=2.5), 120e3, 50.0, 1.0, 60.0, **kw)
    batch = jax.jit(
        jax.vmap(
            lambda f: ts.gear_equilibrium(ac, sand, 120e3, 50.0, 1.0, 60.0, ground_friction=f, thrust=1e4)
        )
    )(jnp.array([0.02, 1.5]))
    assert batch.status.tolist() == [ts.Status.OK, ts.Status.INVALID_INPUT]
    assert np.isfinite(float(batch.accel_ft_s2[0])) and np.isnan(float(batch.accel_ft_s2[1]))
    alone = ts.gear_equilibrium(ac, sand, 120e3, 50.0, 1.0, 60.0, **kw)
    np.testing.assert_allclose(float(batch.nose_load_lb[0]), float(alone.nose_load_lb), rtol=1e-12)


def _random_gear_solves(ac, seed, m):
    """m random Bekker soils, weights, speeds, braking or not, inflations, and a gear solve of one
    case (warm-started a little off its answer, as from the previous speed of a roll)."""
    from tiresoil_jax._core.units import dynamic_pressure_psi
    from tiresoil_jax.vehicle import _gear as g

    rng = np.random.default_rng(seed)
    soils = ts.BekkerSoil(
        rng.uniform(0, 50, m), 10 ** rng.uniform(0, 4, m), rng.uniform(0.0, 2.0, m), rng.uniform(2.5, 4.0, m)
    )
    weight, speed = rng.uniform(60e3, 155e3, m), rng.uniform(0.0, 120.0, m)
    braking = rng.uniform(size=m) < 0.5
    friction = jnp.where(braking, 0.55 * 0.8, ac.mu_rolling)
    thrust = jnp.where(braking, 0.0, ts.thrust_lbf(ac, speed, 1.0))
    inflation = rng.uniform(40.0, 100.0, m)

    def solve(soil, w, v, mu, t, p):
        gears = g._gears(ac, soil, p, True)
        frame = g._airframe(ac, w, v, 1.0, mu, t, 0.0)
        q = dynamic_pressure_psi(gears.path.rho[0], v)
        # warm start: the split a little off the answer, as from the previous speed of a roll
        cold = g._gear_loop(
            gears, frame, q, ac.wheelbase_ft, ac.cg_height_ft, g._cold_start(ac, w, v, 1.0, mu, t, 0.0)
        )
        u0 = cold.u * jnp.array([1.0, 1.0, 0.97]) + jnp.array([0.01, -0.01, 0.0])
        out = g._gear_loop(gears, frame, q, ac.wheelbase_ft, ac.cg_height_ft, u0)
        return out, g._gear_forces(gears, q, out.u[:2]), frame.on_wheels

    return m, (soils, weight, speed, friction, thrust, inflation), solve


def test_unevaluated_last_joint_step_agrees_with_evaluating_it(ac, monkeypatch):
    """Joint Newton's last step, once it converges at a quadratic rate, is taken without evaluating
    there (the forces moved along their slopes). With that off, every lane gets the evaluated check:
    the same splits and statuses, and the forces handed back are those at the answer either way."""
    from tiresoil_jax.vehicle import _gear as g

    m, inputs, solve = _random_gear_solves(ac, 11, 64)
    got, f_got, w_on = jax.jit(jax.vmap(solve))(*inputs)
    monkeypatch.setattr(g, "_UNEVALUATED_FINISH", False)
    want, f_want, _ = jax.jit(jax.vmap(lambda *a: solve(*a)))(*inputs)
    ok = np.asarray(want.converged & ~jnp.any(want.overloaded, axis=1))
    assert ok.sum() >= m // 2
    for name in ("converged", "unloaded", "overloaded", "nested"):
        np.testing.assert_array_equal(np.asarray(getattr(got, name)), np.asarray(getattr(want, name)))
    np.testing.assert_allclose(
        np.asarray(got.u[:, :2])[ok], np.asarray(want.u[:, :2])[ok], rtol=1e-9, atol=1e-12
    )
    np.testing.assert_allclose(
        np.asarray(got.u[:, 2])[ok], np.asarray(want.u[:, 2])[ok], rtol=1e-9, atol=1e-9 * float(np.max(w_on))
    )
    # The handed-back forces are those at the handed-back split (moved by O(du^2), or evaluated), to
    # 1e-10 of each tire's load: a drag of 1e-7 lb (a tire on a stiff soil) is off by up to 2e-6 of
    # itself, 1e-16 of its load.
    for out, f in ((got, f_got), (want, f_want)):
        scale = np.asarray(f.vertical_lb)[ok]
        for name in ("drag_lb", "vertical_lb"):
            a, b = np.asarray(getattr(out.forces, name))[ok], np.asarray(getattr(f, name))[ok]
            assert np.all(np.abs(a - b) <= 1e-10 * (np.abs(b) + scale))
    # Most lanes did finish unevaluated: their forces are not bit for bit an evaluation at the split
    # (with the evaluated check, 24 of these 120 differ in the last bit, by the program's fusion).
    moved = np.abs(np.asarray(got.forces.drag_lb) - np.asarray(f_got.drag_lb))[ok]
    assert np.count_nonzero(moved) > 0.6 * moved.size


def test_gear_solves_batched_as_lanes_are_each_lanes_own(ac, monkeypatch):
    """Vmapped, the gear solve runs its lanes by iterate_lanes (a first pass in blocks, stragglers
    gathered apart): each lane's answer is the one it gets solved alone (to round-off: the batched
    and the one-lane programs fuse differently). Small blocks and one first step here, so that most
    lanes pass through the straggler buffer several times."""
    from tiresoil_jax.vehicle import _gear as g

    monkeypatch.setattr(g, "_FIRST_STEPS", 1)
    monkeypatch.setattr(g, "_BUFFER", 8)
    m, inputs, solve = _random_gear_solves(ac, 12, 48)
    got, _, w_on = jax.jit(jax.vmap(solve))(*inputs)
    one = jax.jit(solve)
    alone = [one(*jax.tree_util.tree_map(lambda a, i=i: a[i], inputs)) for i in range(m)]
    want = jax.tree_util.tree_map(lambda *a: np.stack(a), *[a[0] for a in alone])
    for name in ("converged", "unloaded", "overloaded", "nested"):
        np.testing.assert_array_equal(np.asarray(getattr(got, name)), getattr(want, name))
    assert np.asarray(got.converged).sum() >= m // 2
    np.testing.assert_allclose(np.asarray(got.u[:, :2]), want.u[:, :2], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(
        np.asarray(got.u[:, 2]), want.u[:, 2], rtol=1e-12, atol=1e-12 * float(np.max(w_on))
    )
    for name in ("drag_lb", "vertical_lb"):
        a, b = np.asarray(getattr(got.forces, name)), getattr(want.forces, name)
        assert np.all(np.abs(a - b) <= 1e-12 * (np.abs(b) + np.asarray(want.forces.vertical_lb)))


def _either_cases(sand, n_cases, seed):
    """Random valid Bekker soils and conditions, and a random operation per case (1: a landing)."""
    rng = np.random.default_rng(seed)
    soil = ts.replace(
        sand,
        k_c=jnp.asarray(rng.uniform(0.0, 20.0, n_cases)),
        k_phi=jnp.asarray(rng.uniform(10.0, 80.0, n_cases)),
        n=jnp.asarray(rng.uniform(0.3, 1.6, n_cases)),
    )
    inputs = (
        rng.uniform(105e3, 150e3, n_cases),
        rng.uniform(0.0, 4000.0, n_cases),
        rng.uniform(90.0, 115.0, n_cases),
        rng.uniform(40.0, 90.0, n_cases),
    )
    return soil, inputs, (rng.uniform(size=n_cases) < 0.5).astype(float)


def test_either_roll_is_each_cases_own_operation(ac, sand):
    """One program for both operations (the calibration's): each case's answer is that of its own
    operation's entry point, to round-off (the solves converge on the same iterates), with its
    status; the forward-mode tangents too."""
    from tiresoil_jax.vehicle._groundroll import either_ground_roll

    soil, inputs, landing = _either_cases(sand, 24, 7)
    both = either_ground_roll(ac, soil, *inputs, landing, on_error="status")
    takeoff = ts.takeoff_ground_roll(ac, soil, *inputs, on_error="status")
    landed = ts.landing_ground_roll(ac, soil, *inputs, on_error="status")
    assert 0 < landing.sum() < len(landing)
    for field in (
        "distance_ft",
        "time_s",
        "max_main_sinkage_in",
        "max_soil_drag_lb",
        "status",
        "can_take_off",
    ):
        want = np.where(landing > 0, np.asarray(getattr(landed, field)), np.asarray(getattr(takeoff, field)))
        got = np.asarray(getattr(both, field))
        np.testing.assert_allclose(got, want, rtol=1e-12, err_msg=field)
    assert bool(jnp.all(both.status == 0))

    def distances(k_phi_n, roll, *extra):
        s = ts.replace(soil, k_phi=soil.k_phi * k_phi_n[0], n=soil.n * k_phi_n[1])
        return roll(ac, s, *inputs, *extra, on_error="status").distance_ft

    x0 = jnp.array([1.0, 1.0])
    jac = jax.jacfwd(lambda x: distances(x, either_ground_roll, landing))(x0)
    jac_t = jax.jacfwd(lambda x: distances(x, ts.takeoff_ground_roll))(x0)
    jac_l = jax.jacfwd(lambda x: distances(x, ts.landing_ground_roll))(x0)
    np.testing.assert_allclose(jac, np.where(landing[:, None] > 0, jac_l, jac_t), rtol=1e-9)


def test_either_roll_validates_the_operation_and_isolates_a_bad_case(ac, sand):
    from tiresoil_jax.vehicle._groundroll import either_ground_roll

    with pytest.raises(ValueError, match=r"landing = 0\.5 is outside"):
        either_ground_roll(ac, sand, 1.2e5, 0.0, 100.0, 60.0, 0.5)
    flags = jnp.array([0.0, 2.0, 1.0, jnp.nan])
    out = either_ground_roll(ac, sand, 1.2e5, 0.0, 100.0, 60.0, flags, on_error="status")
    assert out.status.tolist() == [0, int(ts.Status.INVALID_INPUT), 0, int(ts.Status.INVALID_INPUT)]
    good = either_ground_roll(ac, sand, 1.2e5, 0.0, 100.0, 60.0, jnp.array([0.0, 1.0]))
    np.testing.assert_array_equal(out.distance_ft[jnp.array([0, 2])], good.distance_ft)


def test_either_roll_reverse_mode_is_each_operations_own(ac, sand):
    """Reverse mode too: a takeoff lane's unused (landing) stages stay finite, so the zero
    cotangents of the operation a case does not run stay zero (NaN warm starts there made every
    gradient of the batch NaN)."""
    from tiresoil_jax.vehicle._groundroll import either_ground_roll

    weights, speeds = np.array([110e3, 120e3, 130e3, 125e3]), np.array([95.0, 100.0, 90.0, 105.0])
    flags = np.array([0.0, 1.0, 0.0, 1.0])

    def distances(k_phi, roll, *extra):
        soil = ts.replace(sand, k_phi=k_phi)
        return roll(ac, soil, weights, 0.0, speeds, 60.0, *extra, on_error="status").distance_ft

    rev = jax.jacrev(lambda k: distances(k, either_ground_roll, flags))(33.0)
    fwd_t = jax.jacfwd(lambda k: distances(k, ts.takeoff_ground_roll))(33.0)
    fwd_l = jax.jacfwd(lambda k: distances(k, ts.landing_ground_roll))(33.0)
    np.testing.assert_allclose(rev, np.where(flags > 0, fwd_l, fwd_t), rtol=1e-9)

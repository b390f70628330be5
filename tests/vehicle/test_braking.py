"""Landing braking (issue 21 items 1-3): Eq. 27 brake torque and Eq. 28 friction, surface-dependent K
and mu_b, the paper's sod/clay observation, and bad input."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import brentq

import tiresoil_jax as ts
from tests.helpers import central_difference
from tiresoil_jax._core.status import Status
from tiresoil_jax._core.units import FT_S_PER_KNOT, G_FT_S2
from tiresoil_jax.vehicle import _gear as g

V_KT = 100.0


def _bare(ac, **changes):
    """Torque braking, no aerodynamics, no reverse thrust and no lags: constant deceleration."""
    base = {
        "torque_braking": 1.0,
        "cl_ground": 0.0,
        "cd_ground": 0.0,
        "cm_ground": 0.0,
        "reverse_thrust_lbf": 0.0,
        "brake_delay_s": 0.0,
        "reverse_delay_s": 0.0,
    }
    return ts.replace(ac, **{**base, **changes})


def _brake_closed_form(ac, surface, weight, inflation_psi):
    """Brake force [lb] and nose load [lb] of Eq. 27 at rest on a hard runway, solved here with brentq:
    wheelbase N - c W - h_cg mu_r W - h_cg B(N) = 0, B = min(K n_b 12 BQ / (r cos theta), K mu_b n_b/n W_m),
    sin theta = W_m / (n 2 P r b), W_m = W - N."""
    k, mu_b = float(surface.brake_effectiveness), float(surface.mu_braking)
    r, b, n = float(ac.main_radius_in), float(ac.main_width_in), float(ac.main_tires)
    n_b, p = (
        float(ac.main_braked_tires),
        inflation_psi + float(ac.carcass_fraction_of_rated * ac.main_rated_psi),
    )

    def brake(nose):
        main = weight - nose
        cos = math.sqrt(1.0 - (main / (n * 2.0 * p * r * b)) ** 2)
        torque = k * n_b * 12.0 * float(ac.brake_torque_ft_lb) / (r * cos)
        return min(torque, k * mu_b * n_b / n * main), torque

    def moment(nose):
        h, c, wb = float(ac.cg_height_ft), float(ac.cg_ahead_of_main_ft), float(ac.wheelbase_ft)
        return wb * nose - c * weight - h * float(ac.mu_rolling) * weight - h * brake(nose)[0]

    nose = brentq(moment, 0.0, weight, xtol=1e-10, rtol=1e-15)
    return brake(nose)[0], brake(nose)[1], nose


@pytest.mark.parametrize("cg_height_ft", [0.0, 9.0])
@pytest.mark.parametrize("torque_ft_lb", [20000.0, 90000.0])
def test_torque_braking_on_a_hard_runway_against_its_closed_form(ac, cg_height_ft, torque_ft_lb):
    """Constant deceleration a = g (mu_r W + B) / W, s = V^2 / (2 a). With h_cg = 0 the split is the
    static one; with h_cg = 9 ft the brake force moves load to the nose, which changes theta_m and
    the friction cap (solved independently here). BQ = 90,000 ft lb is above the friction cap."""
    bare = _bare(ac, cg_height_ft=cg_height_ft, brake_torque_ft_lb=torque_ft_lb)
    hard = ts.named_surface("hard_runway")
    weights = np.array([105e3, 120e3, 135e3])
    out = ts.landing_ground_roll(bare, None, weights, 0.0, V_KT, 60.0)
    v = V_KT * FT_S_PER_KNOT
    for w, got in zip(weights, np.asarray(out.distance_ft)):
        brake, torque, _nose = _brake_closed_form(bare, hard, w, 60.0)
        assert (brake < torque) == (torque_ft_lb > 50000.0)  # which limit this case is at
        decel = G_FT_S2 * (float(ac.mu_rolling) * w + brake) / w
        assert got == pytest.approx(v**2 / (2.0 * decel), rel=1e-10)


def test_torque_limit_switches_to_the_friction_limit_at_the_right_load(ac):
    """h_cg = 0, mu_b = 0.3: light cases are friction-limited (K mu_b x the main load is small), heavy
    ones torque-limited. The switch weight W* solves tau / cos(theta(W)) = K mu_b n_b / n x W_m(W)
    (brentq here); the brake force follows each limit on its side and is continuous at W*."""
    bare = _bare(ac, cg_height_ft=0.0)
    surface = ts.Surface(0.55, 0.3)

    def gap(w):
        _brake, torque, _ = _brake_closed_form(
            bare, ts.Surface(0.55, 10.0), w, 60.0
        )  # uncapped: the torque form
        main = w * (1.0 - float(ac.cg_ahead_of_main_ft / ac.wheelbase_ft))
        return torque - 0.55 * 0.3 * float(ac.main_braked_tires / ac.main_tires) * main

    w_star = brentq(gap, 60e3, 200e3, xtol=1e-6)
    assert 90e3 < w_star < 155e3  # inside the aircraft's weights for this mu_b
    eps = 1e-4
    weights = w_star * np.array([1 - 30 * eps, 1 - eps, 1 + eps, 1 + 30 * eps])
    out = ts.landing_ground_roll(bare, None, weights, 0.0, V_KT, 60.0, surface=surface)
    v = V_KT * FT_S_PER_KNOT
    brake = weights * (v**2 / (2.0 * np.asarray(out.distance_ft)) / G_FT_S2 - float(ac.mu_rolling))
    main = weights * (1.0 - float(ac.cg_ahead_of_main_ft / ac.wheelbase_ft))
    friction = 0.55 * 0.3 * main  # every main wheel braked
    np.testing.assert_allclose(brake[:2], friction[:2], rtol=1e-9)  # below W*: the friction cap
    assert np.all(brake[2:] < friction[2:] * (1 - 1e-6))  # above: torque-limited
    for w, b in zip(weights[2:], brake[2:]):
        assert b == pytest.approx(_brake_closed_form(bare, surface, w, 60.0)[1], rel=1e-9)
    # continuous at W*: the jump across +-eps is of the order of the change with weight itself
    assert abs(brake[2] - brake[1]) < 4 * eps * brake[1]


@jax.jit
def _braked_states(ac, soil, k, mu_b, speeds, weight=120e3):
    """GearState of the braked, reversed landing configuration at ground speeds ``speeds`` (Model A),
    each solve from a cold start (one compiled program for every call of the same shapes)."""
    friction, (tau, grip) = ts.landing_braking(ac, k, mu_b)

    def one(v):
        gears = g._gears(ac, soil, 60.0, True)
        thrust = ts.thrust_lbf(ac, v, 1.0, reverse=True)
        kw = {"ground_friction": friction, "thrust": thrust, "slope": 0.0}
        u0 = g._cold_start(ac, weight, v, 1.0, **kw)
        return g._gear_step(ac, gears, weight, v, 1.0, u0=u0, brake=(tau, grip), **kw)[0]

    return jax.vmap(one)(speeds)


def _accel_at_speeds(ac, soil, surface, speeds):
    floats = lambda t: jax.tree_util.tree_map(lambda x: jnp.asarray(x, float), t)
    speeds = jnp.asarray(speeds, float)
    padded = jnp.concatenate([speeds, jnp.full(4 - len(speeds), speeds[-1])])  # one shape: (4,)
    out = _braked_states(floats(ac), floats(soil), surface.brake_effectiveness, surface.mu_braking, padded)
    return jax.tree_util.tree_map(lambda x: x[: len(speeds)], out)


def test_acceleration_is_continuous_where_torque_braking_meets_the_friction_cap(ac, sand):
    """On sand (Model A: theta_m from the tire state), lift unloads the main gear as speed grows, so
    the friction cap K mu_b x W_m falls below the torque-limited force at some V*: found by bisection
    on which limit holds, a(V) does not jump there."""
    a_ = ts.replace(ac, brake_torque_ft_lb=10000.0)
    surface = ts.Surface(0.55, 0.3)
    grip = 0.55 * 0.3

    def capped(v):
        st = _accel_at_speeds(a_, sand, surface, [v])
        assert int(st.status[0]) == Status.OK
        return bool(st.brake_lb[0] >= grip * st.main_load_lb[0] * (1 - 1e-12)), st

    lo, hi = 20.0, 115.0
    assert not capped(lo)[0] and capped(hi)[0]  # the switch is inside
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if capped(mid)[0] else (mid, hi)
    st = _accel_at_speeds(a_, sand, surface, [lo - 1e-3, lo, hi, hi + 1e-3])
    a = np.asarray(st.accel_ft_s2)
    assert np.all(np.asarray(st.status) == Status.OK)
    assert abs(a[2] - a[1]) < 1e-6 * abs(a[1])  # across the switch (lo, hi 1e-10 kt apart)
    slope = abs(a[3] - a[0]) / 2e-3  # the ordinary change of a with speed near V*
    assert abs(a[2] - a[1]) < 10 * slope * (hi - lo) + 1e-9
    # torque-limited below V*, the brake force depends on theta_m: larger than with cos = 1
    tau = float(ts.landing_braking(a_, 0.55, 0.3)[1][0])
    assert float(st.brake_lb[0]) > tau * (1 + 1e-3)


def test_landing_gradients_in_brake_torque_effectiveness_and_friction(ac, sand):
    """IFT gradients of a landing on sand (Model A) with respect to BQ, K and mu_b: the roll meets
    both limits (torque-limited slow, at the friction cap fast), so none of the three is zero."""

    def distance(x):
        bq, k, mu_b = x
        a = ts.replace(ac, brake_torque_ft_lb=bq)
        return ts.landing_ground_roll(
            a, sand, 120e3, 0.0, 105.0, 60.0, surface=ts.Surface(k, mu_b)
        ).distance_ft

    x0 = np.array([10000.0, 0.55, 0.3])
    grad = np.asarray(jax.jacfwd(distance)(jnp.asarray(x0)))
    assert np.all(grad < 0)  # every one of them shortens the roll
    for j, name in enumerate(["brake_torque_ft_lb", "brake_effectiveness", "mu_braking"]):
        fd = float(central_difference(lambda x: distance(jnp.asarray(x)), x0, j, 1e-5 * abs(x0[j])))
        assert grad[j] == pytest.approx(fd, rel=2e-5), (name, grad[j], fd)


def test_the_papers_sod_and_clay_observation_and_the_braking_effectiveness_it_implies(ac):
    """Spec 02: on sod and clay the tires barely sank, yet "the loss of braking effectiveness made
    landing ground rolls about 100 ft longer than on a hard runway". The bundled sod_clay surface's
    K is DERIVED from that (re-derived here from the calibrated aircraft and the tables' landing
    conditions). On a soil that makes no soil forces worth the name, landings with it are about
    100 ft longer than on the hard runway, and the K it takes lies between the sand's and 1."""
    from tiresoil_jax.reproduce import _lockheed as L

    cal, tables = L.calibrated_aircraft(), L.load_tables()
    k_sod, extra = L.sod_clay_effectiveness(cal, tables)
    stored = ts.named_surface("sod_clay")
    assert float(stored.brake_effectiveness) == pytest.approx(k_sod, rel=1e-6)
    assert float(np.mean(extra)) == pytest.approx(L.SOD_CLAY_EXTRA_FT, abs=1e-3)
    assert 0.55 < k_sod < 1.0
    # a stiff soil (Z0 = 66 / 1e5 in): its drag is negligible, its tires stay on top
    stiff = ts.BekkerSoil(k_c=0.0, k_phi=1e5, n=1.0, density_slug_ft3=3.0)
    w, h, v = (np.asarray(x) for x in L._case_grid(tables, "landing"))
    on_sod = ts.landing_ground_roll(cal, stiff, w, h, v, tables.inflation_psi, surface="sod_clay")
    hard = ts.landing_ground_roll(cal, None, w, h, v, tables.inflation_psi)
    assert float(np.max(on_sod.max_soil_drag_lb)) < 0.01 * 0.84 * 0.8 * 99e3
    diff = np.asarray(on_sod.distance_ft - hard.distance_ft)
    assert np.mean(diff) == pytest.approx(100.0, abs=10.0)
    assert np.all((diff > 50.0) & (diff < 160.0))


def test_default_surfaces_follow_the_ground(ac, sand):
    """No soil: the hard runway (K = 1); any soil: the paper's sand (K = 0.55); names and Surfaces
    give the same rolls, landing distances and max landing weights."""
    args = (120e3, 0.0, V_KT, 60.0)
    for soil, name in ((None, "hard_runway"), (sand, "sand")):
        default = ts.landing_ground_roll(ac, soil, *args)
        named = ts.landing_ground_roll(ac, soil, *args, surface=name)
        given = ts.landing_ground_roll(ac, soil, *args, surface=ts.named_surface(name))
        assert float(default.distance_ft) == float(named.distance_ft) == float(given.distance_ft)
    hard = ts.landing_ground_roll(ac, None, *args)
    sandy = ts.landing_ground_roll(ac, None, *args, surface="sand")
    assert float(sandy.distance_ft) > 1.1 * float(hard.distance_ft)  # less braking effectiveness
    d_hard = ts.landing_distance(ac, None, 120e3, 0.0, 60.0)
    d_sand = ts.landing_distance(ac, None, 120e3, 0.0, 60.0, surface="sand")
    assert float(d_sand.distance_ft) > float(d_hard.distance_ft)
    mw = [
        ts.max_landing_weight(
            ac, None, field_length_ft=2600.0, altitude_ft=0.0, inflation_psi=60.0, surface=s
        )
        for s in ("hard_runway", "sand")
    ]
    assert all(int(m.limited_by) == ts.LimitedBy.FIELD_LENGTH for m in mw)
    assert float(mw[1].gross_weight_lb) < float(mw[0].gross_weight_lb)
    # per-case surfaces broadcast with the other inputs
    both = ts.landing_ground_roll(ac, None, *args, surface=ts.Surface(jnp.array([1.0, 0.55]), 0.8))
    np.testing.assert_allclose(both.distance_ft, [hard.distance_ft, sandy.distance_ft], rtol=1e-12)


def test_friction_braking_is_the_other_model(ac):
    """Eq. 28: K mu_b (W - L) in place of rolling friction; the brake torque plays no part."""
    fric = _bare(ac, torque_braking=0.0)
    surface = ts.Surface(0.7, 0.5)
    a = ts.landing_ground_roll(fric, None, 120e3, 0.0, V_KT, 60.0, surface=surface)
    b = ts.landing_ground_roll(
        ts.replace(fric, brake_torque_ft_lb=1.0), None, 120e3, 0.0, V_KT, 60.0, surface=surface
    )
    v = V_KT * FT_S_PER_KNOT
    assert float(a.distance_ft) == pytest.approx(v**2 / (2 * G_FT_S2 * 0.7 * 0.5), rel=1e-12)
    assert float(a.distance_ft) == float(b.distance_ft)


def test_bad_braking_input_gets_clear_errors(ac, sand, tmp_path):
    args = (120e3, 0.0, V_KT, 60.0)
    with pytest.raises(
        ValueError, match=r"aircraft\.brake_torque_ft_lb = -5\.0 is outside the allowed range"
    ):
        ts.landing_ground_roll(ts.replace(ac, brake_torque_ft_lb=-5.0), sand, *args)
    with pytest.raises(
        ValueError, match=r"surface\.brake_effectiveness = 1\.5 is outside the allowed range \[0, 1\]"
    ):
        ts.landing_ground_roll(ac, sand, *args, surface=ts.Surface(1.5, 0.8))
    with pytest.raises(ValueError, match=r"surface\.mu_braking = -0\.1 is outside"):
        ts.landing_distance(ac, None, 120e3, 0.0, 60.0, surface=ts.Surface(1.0, -0.1))
    with pytest.raises(ValueError, match=r"unknown surface 'asphalt'; known surfaces: hard_runway, sand"):
        ts.max_landing_weight(
            ac, None, field_length_ft=3e3, altitude_ft=0.0, inflation_psi=60.0, surface="asphalt"
        )
    with pytest.raises(TypeError, match="surface must be a Surface"):
        ts.landing_ground_roll(ac, sand, *args, surface=0.55)
    with pytest.raises(
        ValueError,
        match=r"aircraft\.torque_braking = 0\.5 is outside the allowed range one of 0 \(friction\), 1 \(torque\)",
    ):
        ts.landing_ground_roll(ts.replace(ac, torque_braking=0.5), sand, *args)
    # under on_error="status" a bad K is INVALID_INPUT in its own lane only
    out = ts.landing_ground_roll(
        ac, sand, *args, surface=ts.Surface(jnp.array([0.55, 1.5]), 0.8), on_error="status"
    )
    assert [int(s) for s in out.status] == [Status.OK, Status.INVALID_INPUT]
    good = ts.landing_ground_roll(ac, sand, *args, surface=ts.Surface(0.55, 0.8))
    assert float(out.distance_ft[0]) == float(good.distance_ft) and np.isnan(float(out.distance_ft[1]))
    # the aircraft file: the model by name, and the keys that moved to the surface
    text = (ts.vehicle._aircraft._data_dir() / "c130e_reference.toml").read_text()
    magic = tmp_path / "magic.toml"
    magic.write_text(text.replace('model = "torque"', 'model = "magic"'))
    with pytest.raises(ValueError, match=r"\[brakes\] model = 'magic' is not one of 'friction', 'torque'"):
        ts.load_aircraft(magic)
    old = tmp_path / "old.toml"
    old.write_text(text.replace("mu_rolling = 0.02", "mu_rolling = 0.02\nmu_braking = 0.4"))
    with pytest.raises(ValueError, match=r"\[friction\] mu_braking is a property of the surface"):
        ts.load_aircraft(old)
    friction = tmp_path / "friction.toml"
    friction.write_text(text.replace('model = "torque"', 'model = "friction"'))
    assert float(ts.load_aircraft(friction).torque_braking) == 0.0


def test_torque_braked_landing_on_sand_matches_the_independent_scipy_roll():
    """benchmarks/reference_groundroll.py adds Eq. 27 to its brentq moment balance, with theta_m from
    its own QUADPACK Model A tire: no code shared with the package."""
    import dataclasses

    from benchmarks import reference_groundroll as ref

    cal = ts.load_aircraft("c130e_calibrated")
    sand = ts.bekker_soil("paper_sand")
    ac_dict = {f.name: float(getattr(cal, f.name)) for f in dataclasses.fields(cal)}
    soil = {f: float(getattr(sand, f)) for f in ("k_c", "k_phi", "n", "density_slug_ft3")}
    want = ref.landing_distance_ft(ac_dict, soil, 120e3, 2000.0, 100.0, 60.0, surface=(0.55, 0.8))
    got = float(ts.landing_ground_roll(cal, sand, 120e3, 2000.0, 100.0, 60.0).distance_ft)
    assert got == pytest.approx(want, rel=1e-3)

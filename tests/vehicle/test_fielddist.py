"""Distances to the screen height and the day's conditions: closed forms, limits, monotonicity, gradients."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import integrate, optimize

import tiresoil_jax as ts
from tests.helpers import assert_case_matches_batch, central_difference
from tiresoil_jax._core.units import FT_S_PER_KNOT, G_FT_S2

# ---- the airborne closed forms, derived by hand ---------------------------------------------


def test_takeoff_air_distance_closed_forms():
    v, n, h = 200.0, 1.2, 50.0
    radius = v**2 / (G_FT_S2 * (n - 1.0))
    # A shallow climb: the arc ends below the screen, then a straight climb at gamma.
    s = 0.05
    gamma = math.asin(s)
    h_tr = radius * (1 - math.cos(gamma))
    s_tr, s_c, t, in_arc = (float(x) for x in ts.takeoff_air_distance(v, s, n, h))
    assert not in_arc
    assert s_tr == pytest.approx(radius * s, rel=1e-12)
    assert s_c == pytest.approx((h - h_tr) / math.tan(gamma), rel=1e-12)
    assert t == pytest.approx((radius * gamma + (h - h_tr) / s) / v, rel=1e-12)
    # A steep one: the arc clears the screen, s = sqrt(R^2 - (R - h)^2).
    s_tr, s_c, t, in_arc = (float(x) for x in ts.takeoff_air_distance(v, 0.2, n, h))
    assert in_arc and s_c == 0.0
    assert s_tr == pytest.approx(math.sqrt(radius**2 - (radius - h) ** 2), rel=1e-12)
    assert t == pytest.approx(radius * math.acos(1 - h / radius) / v, rel=1e-12)
    # Continuous where the arc's top meets the screen (h_TR = h).
    g_edge = math.acos(1 - h / radius)
    both = [ts.takeoff_air_distance(v, math.sin(g_edge) * (1 + e), n, h) for e in (-1e-9, 1e-9)]
    total = [float(a + b) for a, b, *_ in both]
    assert total[0] == pytest.approx(total[1], rel=1e-7)
    # No climb: infinite.
    assert np.isinf(ts.takeoff_air_distance(v, -0.01, n, h)[0])
    # Screen height 0: nothing airborne.
    assert float(sum(ts.takeoff_air_distance(v, 0.05, n, 0.0)[:2])) == 0.0


def test_landing_air_distance_closed_forms():
    va, vf, n, h = 200.0, 190.0, 1.2, 50.0
    theta = math.radians(3.0)
    radius = vf**2 / (G_FT_S2 * (n - 1.0))
    h_f = radius * (1 - math.cos(theta))
    s_a, s_f, t, above = (float(x) for x in ts.landing_air_distance(va, vf, theta, n, h))
    assert not above
    assert s_f == pytest.approx(radius * math.sin(theta), rel=1e-12)
    assert s_a == pytest.approx((h - h_f) / math.tan(theta), rel=1e-12)
    assert t == pytest.approx((h - h_f) / (va * math.sin(theta)) + radius * theta / vf, rel=1e-12)
    # A steep assault approach: the flare starts above the screen.
    steep = math.radians(12.0)
    s_a, s_f, _, above = (float(x) for x in ts.landing_air_distance(va, vf, steep, n, h))
    assert above and s_a == 0.0
    assert s_f == pytest.approx(math.sqrt(radius**2 - (radius - h) ** 2), rel=1e-12)


def test_stall_speed_and_climb_gradient_closed_forms(ac):
    sigma = float(ts.isa(4000.0).density_ratio)
    vs = float(ts.stall_speed_kt(ac, 130e3, sigma, ac.cl_max_takeoff))
    rho = 0.0023769 * sigma
    assert vs == pytest.approx(math.sqrt(2 * 130e3 / (rho * 1745.0 * 2.66)) / FT_S_PER_KNOT, rel=1e-12)
    v = 1.15 * vs
    q = 0.5 * rho * (v * FT_S_PER_KNOT) ** 2
    cl = 130e3 / (q * 1745.0)
    cd = 0.025 + 0.023 + 0.02 + 0.039 * cl**2
    thrust = 4 * sigma * (11500.0 - 45.0 * v)
    assert float(ts.climb_gradient(ac, 130e3, sigma, v)) == pytest.approx(
        (thrust - q * 1745 * cd) / 130e3, rel=1e-12
    )


# ---- takeoff and landing distances ------------------------------------------------------------


def test_takeoff_distance_is_roll_plus_rotation_plus_air(ac):
    w = jnp.array([100e3, 130e3, 155e3])
    out = ts.takeoff_distance(ac, None, w, 2000.0, 60.0)
    sigma = ts.isa(2000.0).density_ratio
    v_lof = 1.1 * ts.stall_speed_kt(ac, w, sigma, ac.cl_max_takeoff)
    roll = ts.takeoff_ground_roll(ac, None, w, 2000.0, v_lof, 60.0)
    np.testing.assert_allclose(out.ground_roll_ft, roll.distance_ft, rtol=1e-12)
    np.testing.assert_allclose(out.liftoff_speed_kt, v_lof, rtol=1e-12)
    np.testing.assert_allclose(out.rotation_ft, 3.0 * v_lof * FT_S_PER_KNOT, rtol=1e-12)
    v_tr = 1.15 * ts.stall_speed_kt(ac, w, sigma, ac.cl_max_takeoff)
    grad = ts.climb_gradient(ac, w, sigma, v_tr)
    s_tr, s_c, t_air, _ = ts.takeoff_air_distance(v_tr * FT_S_PER_KNOT, grad, 1.2, 50.0)
    np.testing.assert_allclose(out.air_distance_ft, s_tr + s_c, rtol=1e-12)
    np.testing.assert_allclose(out.distance_ft, roll.distance_ft + out.rotation_ft + s_tr + s_c, rtol=1e-12)
    np.testing.assert_allclose(out.time_s, roll.time_s + 3.0 + t_air, rtol=1e-12)
    assert bool(jnp.all(out.status == 0)) and bool(jnp.all(out.can_take_off))


def test_landing_distance_is_air_plus_roll(ac):
    w = jnp.array([100e3, 130e3, 155e3])
    out = ts.landing_distance(ac, None, w, 2000.0, 60.0)
    vs = ts.stall_speed_kt(ac, w, ts.isa(2000.0).density_ratio, ac.cl_max_landing)
    roll = ts.landing_ground_roll(ac, None, w, 2000.0, 1.1 * vs, 60.0)
    np.testing.assert_allclose(out.ground_roll_ft, roll.distance_ft, rtol=1e-12)
    s_a, s_f, t_air, _ = ts.landing_air_distance(
        1.2 * vs * FT_S_PER_KNOT, 1.15 * vs * FT_S_PER_KNOT, math.radians(3.0), 1.2, 50.0
    )
    np.testing.assert_allclose(out.distance_ft, s_a + s_f + roll.distance_ft, rtol=1e-12)
    np.testing.assert_allclose(out.time_s, t_air + roll.time_s, rtol=1e-12)


def test_screen_height_zero_leaves_roll_and_rotation(ac, sand):
    # The same shapes as the batched test below: one compiled program serves both.
    w = jnp.array([110e3, 130e3, 150e3])
    out = ts.takeoff_distance(ac, sand, w, 2000.0, 60.0, screen_height_ft=0.0)
    np.testing.assert_allclose(out.distance_ft, out.ground_roll_ft + out.rotation_ft, rtol=1e-14)
    land = ts.landing_distance(ac, None, w, 2000.0, 60.0, screen_height_ft=0.0)
    np.testing.assert_allclose(land.distance_ft, land.ground_roll_ft, rtol=1e-14)


def test_hard_runway_is_the_limit_of_a_stiff_soil(ac, sand):
    w = jnp.array([110e3, 150e3])
    hard = ts.takeoff_distance(ac, None, w, 0.0, 60.0)
    stiff = [ts.takeoff_distance(ac, ts.replace(sand, k_phi=k), w, 0.0, 60.0) for k in (1e6, 1e8)]
    gap = [np.max(np.abs(np.asarray(s.distance_ft / hard.distance_ft) - 1)) for s in stiff]
    # Model A soil drag falls as 1/k: the gap to the hard runway shrinks 100x for 100x stiffer soil.
    assert gap[1] < 2e-7 and gap[0] / gap[1] == pytest.approx(100.0, rel=0.05)


def test_distance_grows_with_weight_altitude_softness_screen_heat_tailwind_and_upslope(ac, sand):
    base = {"gross_weight_lb": 130e3, "altitude_ft": 2000.0, "k_phi": 33.0, "screen_height_ft": 50.0}
    base |= {"isa_deviation_c": 0.0, "headwind_kt": 0.0, "slope_pct": 0.0}
    # Each row moves one input the way that must lengthen the takeoff (and, but for soil, the landing).
    moves = {
        "gross_weight_lb": 140e3,
        "altitude_ft": 4000.0,
        "k_phi": 20.0,
        "screen_height_ft": 80.0,
        "isa_deviation_c": 20.0,
        "headwind_kt": -10.0,
        "slope_pct": 1.5,
    }
    rows = [base] + [{**base, k: v} for k, v in moves.items()]
    col = {k: jnp.array([r[k] for r in rows]) for k in base}

    def run(fn):
        return fn(
            ac,
            ts.replace(sand, k_phi=col["k_phi"]),
            col["gross_weight_lb"],
            col["altitude_ft"],
            60.0,
            screen_height_ft=col["screen_height_ft"],
            isa_deviation_c=col["isa_deviation_c"],
            headwind_kt=col["headwind_kt"],
            slope_pct=col["slope_pct"],
        )

    takeoff = np.asarray(run(ts.takeoff_distance).distance_ft)
    for name, d in zip(moves, takeoff[1:]):
        assert d > takeoff[0], name
    landing = np.asarray(run(ts.landing_distance).distance_ft)
    for name, d in zip(moves, landing[1:]):
        if name == "slope_pct":
            assert d < landing[0], name  # uphill shortens a landing
        elif name != "k_phi":  # softer soil can shorten a landing (its drag brakes)
            assert d > landing[0], name


def test_isa_deviation_is_the_density_altitude(ac):
    # Thrust and air loads see only the density: ISA+20 at 2,000 ft equals ISA at the density altitude.
    sigma = float(ts.isa(2000.0, 20.0).density_ratio)
    h_rho = optimize.brentq(lambda h: float(ts.isa(h).density_ratio) - sigma, 0.0, 8000.0, xtol=1e-10)
    hot = ts.takeoff_ground_roll(ac, None, 130e3, 2000.0, 110.0, 60.0, isa_deviation_c=20.0)
    std = ts.takeoff_ground_roll(ac, None, 130e3, h_rho, 110.0, 60.0)
    assert float(hot.distance_ft) == pytest.approx(float(std.distance_ft), rel=1e-9)


def test_wind_and_slope_against_an_independent_quadrature(ac):
    # s = int_0^(V_LOF - w) V_g / a(V_g + w) dV_g, with a(V_air) the hard-runway equilibrium.
    w_lb, v_lof, wind, slope = 130e3, 110.0, 15.0, 0.01

    def accel(v_ground):
        v_air = v_ground + wind
        st = ts.gear_equilibrium(
            ac,
            None,
            w_lb,
            v_air,
            1.0,
            60.0,
            ground_friction=ac.mu_rolling,
            thrust=ts.thrust_lbf(ac, v_air, 1.0),
            slope=slope,
        )
        return float(st.accel_ft_s2)

    want, _ = integrate.quad(
        lambda v: v * FT_S_PER_KNOT**2 / accel(v), 0.0, v_lof - wind, epsabs=0, epsrel=1e-11
    )
    got = ts.takeoff_ground_roll(ac, None, w_lb, 0.0, v_lof, 60.0, headwind_kt=wind, slope_pct=100 * slope)
    assert float(got.distance_ft) == pytest.approx(want, rel=1e-7)


def test_batched_equals_scalar_and_gradients_against_central_differences(ac, sand):
    # Takeoff on sand, x = (weight, k_phi, altitude, inflation).
    x0 = np.array([130e3, 30.0, 2000.0, 60.0])
    steps = [50.0, 0.01, 1.0, 0.01]

    def dist(x):
        return ts.takeoff_distance(ac, ts.replace(sand, k_phi=x[1]), x[0], x[2], x[3]).distance_ft

    grad = jax.grad(dist)(jnp.asarray(x0))
    for i, h in enumerate(steps):
        assert float(grad[i]) == pytest.approx(float(central_difference(dist, x0, i, h)), rel=2e-5), i
    # Landing (hard runway: the airborne part and the roll's lags), x = (weight, altitude).
    y0 = np.array([130e3, 2000.0])

    def land(y):
        return ts.landing_distance(ac, None, y[0], y[1], 60.0).distance_ft

    grad = jax.grad(land)(jnp.asarray(y0))
    for i, h in enumerate([50.0, 1.0]):
        assert float(grad[i]) == pytest.approx(float(central_difference(land, y0, i, h)), rel=1e-6), i
    w = jnp.array([110e3, 130e3, 150e3])
    batch = ts.takeoff_distance(ac, sand, w, 2000.0, 60.0)
    single = ts.takeoff_distance(ac, sand, 130e3, 2000.0, 60.0)
    assert_case_matches_batch(single, batch, 1, rtol=1e-12)


def test_cannot_take_off_is_infinite_not_nan(ac, sand):
    mud = ts.replace(sand, k_phi=8.0)
    out = ts.takeoff_distance(ac, mud, jnp.array([90e3, 155e3]), 0.0, 60.0)
    assert bool(out.can_take_off[0]) and not bool(out.can_take_off[1])
    assert np.isinf(out.distance_ft[1]) and np.isfinite(out.roll_limit_speed_kt[1])
    assert int(out.status[1]) == 0


def test_bad_inputs_name_the_field(ac):
    with pytest.raises(ValueError, match="screen_height_ft"):
        ts.takeoff_distance(ac, None, 130e3, 0.0, 60.0, screen_height_ft=-5.0)
    with pytest.raises(ValueError, match="screen_height_ft"):
        ts.landing_distance(ac, None, 130e3, 0.0, 60.0, screen_height_ft=500.0)
    with pytest.raises(ValueError, match="isa_deviation_c"):
        ts.takeoff_distance(ac, None, 130e3, 0.0, 60.0, isa_deviation_c=90.0)
    with pytest.raises(ValueError, match="slope_pct"):
        ts.takeoff_ground_roll(ac, None, 130e3, 0.0, 100.0, 60.0, slope_pct=30.0)
    with pytest.raises(ValueError, match="headwind_kt"):
        ts.takeoff_ground_roll(ac, None, 130e3, 0.0, 50.0, 60.0, headwind_kt=55.0)
    with pytest.raises(ValueError, match="headwind_kt"):
        ts.takeoff_distance(ac, None, 80e3, 0.0, 60.0, headwind_kt=-40.0)
    with pytest.raises(ValueError, match="aircraft.cl_max_takeoff"):
        ts.takeoff_distance(ts.replace(ac, cl_max_takeoff=0.0), None, 130e3, 0.0, 60.0)
    with pytest.raises(ValueError, match="liftoff_speed_ratio"):
        ts.takeoff_distance(ts.replace(ac, liftoff_speed_ratio=1.3), None, 130e3, 0.0, 60.0)
    # Under jit: a status code per case, NaN outputs, the good cases untouched.
    h = jnp.array([50.0, -1.0])
    out = jax.jit(
        lambda h: ts.takeoff_distance(ac, None, 130e3, 0.0, 60.0, screen_height_ft=h, on_error="status")
    )(h)
    assert list(np.asarray(out.status)) == [0, ts.Status.INVALID_INPUT]
    assert np.isfinite(out.distance_ft[0]) and np.isnan(out.distance_ft[1]) and not bool(out.can_take_off[1])


def test_aircraft_file_refuses_a_weight_range_it_does_not_allow(tmp_path):
    text = (ts.vehicle._aircraft._data_dir() / "c130e_reference.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("min_operating_lb = 85000.0", "min_operating_lb = 160000.0"))
    with pytest.raises(
        ValueError, match=r"\[weights\] min_operating_lb = 160000.0 exceeds \[weights\] max_takeoff_lb"
    ):
        ts.load_aircraft(bad)
    missing = tmp_path / "missing.toml"
    missing.write_text(text.replace("cl_max = 2.66", ""))
    with pytest.raises(ValueError, match=r"\[takeoff\] cl_max is missing"):
        ts.load_aircraft(missing)

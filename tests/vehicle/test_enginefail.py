"""Engine failure (issue 19 part 1): accelerate-go, accelerate-stop and the balanced field length."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import tiresoil_jax as ts
from tests.helpers import central_difference
from tiresoil_jax._core.status import Status
from tiresoil_jax._core.units import FT_S_PER_KNOT

WEIGHTS = np.array([110e3, 150e3])


@pytest.fixture(scope="module")
def hard_bfl(cal):
    return ts.balanced_field_length(cal, None, WEIGHTS, 0.0, 60.0)


def test_hard_runway_bfl_lies_between_the_all_engines_takeoff_and_the_stop_from_v_r(cal, hard_bfl):
    """With full braking (the hard runway's K = 1) and no soil, the BFL is at least the all-engines
    takeoff distance and, where go and stop balance, at most the accelerate-stop distance with the
    failure at V_LOF (= V_R here); there they agree to 1e-6 at the returned V1, which lies in
    [V_mcg, V_LOF]. A light case's go is longer even at V1 = V_LOF: the BFL is held there."""
    b = hard_bfl
    assert np.all(np.asarray(b.status) == Status.OK)
    aeo = np.asarray(ts.takeoff_distance(cal, None, WEIGHTS, 0.0, 60.0).distance_ft)
    at_vr = ts.accelerate_stop(cal, None, WEIGHTS, 0.0, 60.0, engine_failure_speed_kt=b.liftoff_speed_kt)
    d, stop_vr = np.asarray(b.distance_ft), np.asarray(at_vr.stop_distance_ft)
    balanced = ~np.asarray(b.clamped)
    assert balanced.any()  # the heavy case balances inside [V_mcg, V_LOF]
    assert np.all(d >= aeo)
    assert np.all(d[balanced] <= stop_vr[balanced] * (1 + 1e-12))
    # every answer is the go and stop at its own V_EF (V1 held at V_LOF: the BFL is that go)
    same = ts.accelerate_stop(
        cal, None, WEIGHTS, 0.0, 60.0, engine_failure_speed_kt=b.engine_failure_speed_kt
    )
    np.testing.assert_allclose(same.go_distance_ft, b.go_distance_ft, rtol=1e-9)
    np.testing.assert_allclose(same.stop_distance_ft, b.stop_distance_ft, rtol=1e-9)
    np.testing.assert_allclose(same.v1_kt, b.v1_kt, rtol=1e-9)
    np.testing.assert_allclose(d, np.maximum(same.go_distance_ft, same.stop_distance_ft), rtol=1e-9)
    v1 = np.asarray(b.v1_kt)
    assert np.all(v1 >= np.asarray(b.min_control_speed_kt) - 1e-9) and np.all(
        v1 <= np.asarray(b.liftoff_speed_kt) + 1e-9
    )
    go, stop = np.asarray(b.go_distance_ft), np.asarray(b.stop_distance_ft)
    np.testing.assert_allclose(go[balanced], stop[balanced], rtol=1e-6)
    # A clamped case says which one sets it: go longer at every V1 (light: a short stop from V_LOF).
    for i in np.flatnonzero(~balanced):
        assert int(b.dominated[i]) == ts.Dominated.GO and go[i] > stop[i]
        assert float(b.v1_kt[i]) == pytest.approx(float(b.liftoff_speed_kt[i]), rel=1e-9)


def test_go_and_stop_against_their_limits(cal):
    """V_EF = 0: the go is the takeoff on n - 1 engines (``n_engines`` 3 of 4, the same thrust per
    engine), to the interpolation's accuracy. V_EF = V_LOF: the stop is the all-engines ground roll
    to V_LOF, the recognition second on n - 1 engines, then a braked roll from V1 with reverse on
    n - 1 engines: a landing roll from V1 with no lags and three quarters of the reverse thrust.
    Between them the go shortens and the stop lengthens as V_EF grows."""
    w = 130e3
    v_lof = float(ts.takeoff_distance(cal, None, w, 0.0, 60.0).liftoff_speed_kt)
    v_ef = np.array([0.0, 40.0, 70.0, 90.0, v_lof])
    out = ts.accelerate_stop(cal, None, w, 0.0, 60.0, engine_failure_speed_kt=v_ef)
    go, stop = np.asarray(out.go_distance_ft), np.asarray(out.stop_distance_ft)
    assert np.all(np.diff(go) < 0) and np.all(np.diff(stop) > 0)
    three = ts.takeoff_distance(ts.replace(cal, n_engines=3.0), None, w, 0.0, 60.0)
    assert go[0] == pytest.approx(float(three.distance_ft), rel=1e-3)
    assert float(out.engine_out_climb_gradient[0]) == pytest.approx(float(three.climb_gradient), rel=1e-12)
    roll = float(ts.takeoff_ground_roll(cal, None, w, 0.0, v_lof, 60.0).distance_ft)
    v1 = float(out.v1_kt[-1])
    assert v1 > v_lof
    stopped = ts.replace(
        cal, reverse_thrust_lbf=0.75 * cal.reverse_thrust_lbf, brake_delay_s=0.0, reverse_delay_s=0.0
    )
    brake = float(ts.landing_ground_roll(stopped, None, w, 0.0, v1, 60.0).distance_ft)
    recognition = stop[-1] - roll - brake
    mean_speed_fts = 0.5 * (v_lof + v1) * FT_S_PER_KNOT
    assert recognition == pytest.approx(float(cal.recognition_time_s) * mean_speed_fts, rel=2e-3)


def test_soil_lengthens_the_go_shortens_the_stop_and_weak_braking_lengthens_it(cal):
    """On the paper's sand (Model A) against the hard runway at the same V_EF and braking surface:
    soil drag lengthens the go; with the failure at brake release (V_EF = 0, so that the stop is
    only the recognition and the braked roll) it shortens the stop; less braking effectiveness
    lengthens every stop. The sand's balanced field length balances too, and is longer."""
    sand = ts.bekker_soil("paper_sand")
    v_ef = jnp.array([0.0, 60.0, 90.0])
    surfaces = ts.Surface(jnp.array([[0.55], [0.3]]), 0.8)  # (2, 1) x (3,): K by V_EF
    soft = ts.accelerate_stop(cal, sand, 130e3, 0.0, 60.0, engine_failure_speed_kt=v_ef, surface=surfaces)
    firm = ts.accelerate_stop(cal, None, 130e3, 0.0, 60.0, engine_failure_speed_kt=v_ef, surface=surfaces)
    assert np.all(np.asarray(soft.status) == Status.OK)
    assert np.all(np.asarray(soft.go_distance_ft) > np.asarray(firm.go_distance_ft))
    assert float(soft.stop_distance_ft[0, 0]) < float(firm.stop_distance_ft[0, 0])
    assert np.all(np.asarray(soft.stop_distance_ft[1]) > np.asarray(soft.stop_distance_ft[0]))
    # (at 130,000 lb the sand's go is longer even at V1 = V_LOF: the heavy case balances)
    b = ts.balanced_field_length(cal, sand, 150e3, 0.0, 60.0, surface="sand")
    hard = ts.balanced_field_length(cal, None, 150e3, 0.0, 60.0, surface="sand")
    assert int(b.status) == Status.OK and not bool(b.clamped)
    assert float(b.go_distance_ft) == pytest.approx(float(b.stop_distance_ft), rel=1e-6)
    assert float(b.distance_ft) > float(hard.distance_ft)


def test_bfl_gradients_against_central_differences(cal):
    """The BFL's V_EF is a root of go - stop (IFT): d BFL / d(weight, altitude, K) by jacfwd."""

    def bfl(x):
        w, h, k = x
        return ts.balanced_field_length(cal, None, w, h, 60.0, surface=ts.Surface(k, 0.8)).distance_ft

    x0 = np.array([150e3, 2000.0, 0.7])
    out = ts.balanced_field_length(cal, None, x0[0], x0[1], 60.0, surface=ts.Surface(x0[2], 0.8))
    assert not bool(out.clamped)  # the balanced branch (the clamped one is a plain V1 bound)
    grad = np.asarray(jax.jacfwd(bfl)(jnp.asarray(x0)))
    assert grad[0] > 0 and grad[1] > 0 and grad[2] < 0
    for j, name in enumerate(["gross_weight_lb", "altitude_ft", "brake_effectiveness"]):
        fd = float(central_difference(lambda x: bfl(jnp.asarray(x)), x0, j, 1e-5 * abs(x0[j])))
        assert grad[j] == pytest.approx(fd, rel=1e-5), (name, grad[j], fd)


def test_bad_engine_failure_input(cal):
    kw = {"engine_failure_speed_kt": 200.0}
    with pytest.raises(ValueError, match="engine_failure_speed_kt is above this case's lift-off speed"):
        ts.accelerate_go(cal, None, 130e3, 0.0, 60.0, **kw)
    with pytest.raises(ValueError, match=r"engine_failure_speed_kt = -5\.0 is outside"):
        ts.accelerate_stop(cal, None, 130e3, 0.0, 60.0, engine_failure_speed_kt=-5.0)
    with pytest.raises(ValueError, match=r"aircraft\.recognition_time_s = -1\.0 is outside"):
        ts.balanced_field_length(ts.replace(cal, recognition_time_s=-1.0), None, 130e3, 0.0, 60.0)
    single = ts.replace(cal, n_engines=1.0)
    with pytest.raises(
        ValueError, match=r"aircraft\.n_engines = 1\.0: an engine failure needs at least 2 engines"
    ):
        ts.balanced_field_length(single, None, 130e3, 0.0, 60.0)
    # under on_error="status": INVALID_INPUT in the bad lane only
    out = ts.accelerate_go(
        cal, None, 130e3, 0.0, 60.0, engine_failure_speed_kt=jnp.array([50.0, 200.0]), on_error="status"
    )
    assert [int(s) for s in out.status] == [Status.OK, Status.INVALID_INPUT]
    assert np.isfinite(float(out.distance_ft[0])) and np.isnan(float(out.distance_ft[1]))
    one = ts.balanced_field_length(single, None, 130e3, 0.0, 60.0, on_error="status")
    assert int(one.status) == Status.INVALID_INPUT

"""Trustworthy numbers: every public entry point validates, no wrong answer is marked OK.

Each test here failed on the code before the trustworthy-numbers issue (the item number in its
docstring) and passes after it.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import tiresoil_jax as ts
from tiresoil_jax import Status

AC = ts.load_aircraft("c130e_reference")
SAND = ts.bekker_soil("paper_sand")


def test_model_b_ground_roll_validates_its_soil():
    """Item 1: nu = 0.7 was a 2178-ft takeoff with status OK."""
    soil = ts.replace(ts.soil_from_cbr(4.0), nu=0.7)
    with pytest.raises(ValueError, match=r"soil\.nu = 0\.7 .*\(0, 0\.5\)"):
        ts.takeoff_ground_roll(AC, soil, 120e3, 0.0, 95.0, 70.0)
    with pytest.raises(ValueError, match=r"soil\.nu"):
        ts.gear_tables(AC, soil, gross_weight_lb=[120e3], inflation_psi=[70.0])


@pytest.mark.parametrize(
    "field, value",
    [
        ("wing_area_ft2", math.nan),
        ("mu_rolling", -1.0),
        ("brake_torque_ft_lb", -1.0),
        ("torque_braking", 0.5),
        ("main_tires", 0.0),
    ],
)
def test_aircraft_fields_are_validated_eagerly_and_under_jit(field, value):
    """Item 2: a NaN wing area was an infinite distance with status OK; mu_r = -1 gave 394 ft, OK."""
    bad = ts.replace(AC, **{field: value})
    with pytest.raises(ValueError, match=rf"aircraft\.{field} = "):
        ts.takeoff_ground_roll(bad, None, 120e3, 0.0, 95.0, 70.0)
    out = ts.takeoff_ground_roll(bad, SAND, 120e3, 0.0, 95.0, 70.0, on_error="status")
    assert (
        int(out.status) == Status.INVALID_INPUT and np.isnan(out.distance_ft) and not bool(out.can_take_off)
    )
    jitted = jax.jit(
        lambda v: ts.takeoff_ground_roll(ts.replace(AC, **{field: v}), None, 120e3, 0.0, 95.0, 70.0).status
    )
    assert int(jitted(value)) == Status.INVALID_INPUT
    assert int(jitted(float(getattr(AC, field)))) == Status.OK


def test_invalid_aircraft_lane_leaves_the_batch_unchanged():
    weights = jnp.array([100e3, 120e3, 140e3])
    good = ts.takeoff_ground_roll(AC, SAND, weights, 0.0, 95.0, 70.0)
    mixed = ts.takeoff_ground_roll(
        ts.replace(AC, cd_ground=jnp.array([AC.cd_ground, -1.0, AC.cd_ground])),
        SAND,
        weights,
        0.0,
        95.0,
        70.0,
        on_error="status",
    )
    assert list(np.asarray(mixed.status)) == [0, Status.INVALID_INPUT, 0]
    np.testing.assert_array_equal(np.asarray(mixed.distance_ft)[[0, 2]], np.asarray(good.distance_ft)[[0, 2]])


def test_aircraft_file_values_are_range_checked_and_names_stay_in_the_data_folder(tmp_path):
    """Items 2 and 11: the loader and the ground roll share one table; '../' reached outside data/."""
    text = (ts.vehicle._aircraft._data_dir() / "c130e_reference.toml").read_text()
    path = tmp_path / "bad.toml"
    path.write_text(text.replace("mu_rolling = 0.02", "mu_rolling = 2.0"))
    assert "mu_rolling = 2.0" in path.read_text()
    with pytest.raises(
        ValueError, match=r"\[friction\] mu_rolling = 2\.0 is outside the allowed range \[0, 1\]"
    ):
        ts.load_aircraft(path)
    with pytest.raises(ValueError, match="not a bundled name"):
        ts.load_aircraft("../data/c130e_reference")


def test_bundled_bekker_presets_never_report_not_converged():
    """Item 3: heavy_clay_25 and lean_clay_wes_22 were NaN, NOT_CONVERGED at every weight and inflation."""
    w = jnp.array([60e3, 120e3, 155e3])[:, None]
    p = jnp.array([40.0, 60.0, 85.0, 100.0])[None, :]
    for name in ts.BEKKER_SOILS:
        for fn, v in ((ts.takeoff_ground_roll, 95.0), (ts.landing_ground_roll, 90.0)):
            out = fn(AC, ts.bekker_soil(name), w, 0.0, v, p, on_error="status")
            status = np.asarray(out.status)
            if name == "clay_thailand_38" and fn is ts.landing_ground_roll:
                # Was NOT_CONVERGED, listed here as a known defect: on this n = 0.5 clay the nose
                # tire's F_z(x) jumped by 1e-3 at 56.5 kt (x_nose = -0.42295), so no tire state
                # carried the nose load. The cause was the critical points of p - P (Newton in w on
                # f' crawled for n < 1 and split the runs wrongly), not the two-zone form; with them
                # found in log w the forces are continuous and the case is an overload, like the
                # same weight at 100 psi.
                assert status[1, 2] == status[1, 3] == Status.OVERLOAD, status
            assert not np.any(status == Status.NOT_CONVERGED), (name, fn.__name__, status)
            ok = status == Status.OK
            assert np.all(np.isfinite(np.asarray(out.distance_ft))[ok] | ~np.asarray(out.can_take_off)[ok])
    clay = ts.takeoff_ground_roll(AC, ts.bekker_soil("heavy_clay_25"), w, 0.0, 95.0, p)
    # a stiff clay barely ruts: soil drag only adds to the hard runway's roll, by a few percent
    hard = ts.takeoff_ground_roll(AC, None, w, 0.0, 95.0, p)
    assert np.all(np.asarray(clay.distance_ft) >= np.asarray(hard.distance_ft))
    np.testing.assert_allclose(clay.distance_ft, hard.distance_ft, rtol=5e-2)


@pytest.mark.parametrize("fn, v", [(ts.takeoff_ground_roll, 95.0), (ts.landing_ground_roll, 90.0)])
def test_random_valid_bekker_soils_never_report_not_converged(fn, v):
    """Item 3: random soils over k_phi in [1, 1e4], n in [0.2, 1.8], k_c in [0, 50] (fixed seed)."""
    rng = np.random.default_rng(20261216)
    m = 60
    soil = ts.BekkerSoil(
        rng.uniform(0, 50, m)[:, None, None],
        10 ** rng.uniform(0, 4, m)[:, None, None],
        rng.uniform(0.2, 1.8, m)[:, None, None],
        rng.uniform(2.5, 4.0, m)[:, None, None],
    )
    w = jnp.array([60e3, 155e3])[None, :, None]
    p = jnp.array([40.0, 70.0, 100.0])[None, None, :]
    out = fn(AC, soil, w, 0.0, v, p, on_error="status")
    status = np.asarray(out.status)
    assert not np.any(status == Status.NOT_CONVERGED), np.unique(status, return_counts=True)
    ok = status == Status.OK
    d = np.asarray(out.distance_ft)[ok]
    assert np.all((d > 0) | ~np.isfinite(d)) and not np.any(np.isnan(d))


def test_eager_ground_roll_checks_soil_fields_and_raises_on_not_converged():
    """Item 6: BekkerSoil(0, 33, 3.0, 3.1) came back NaN / INVALID_INPUT without an exception."""
    with pytest.raises(ValueError, match=r"soil\.n = 3\.0 is outside the allowed range \[0, 2\]"):
        ts.takeoff_ground_roll(AC, ts.BekkerSoil(0.0, 33.0, 3.0, 3.1), 120e3, 0.0, 95.0, 70.0)
    with pytest.raises(ValueError, match=r"soil\.k_phi \+ soil\.k_c / width_in"):
        ts.landing_ground_roll(AC, ts.BekkerSoil(0.0, 0.0, 1.0, 3.1), 120e3, 0.0, 95.0, 70.0)
    from tiresoil_jax._core.status import raise_on_status
    from tiresoil_jax.vehicle._groundroll import _detail

    with pytest.raises(
        ts.NotConvergedError, match=r"takeoff_ground_roll: the gear solve did not converge at index \(1,\)"
    ) as err:
        raise_on_status("takeoff_ground_roll", np.array([0, Status.NOT_CONVERGED]), _detail)
    assert (
        isinstance(err.value, RuntimeError)
        and err.value.index == (1,)
        and err.value.status == Status.NOT_CONVERGED
    )


def test_small_n_gradient_is_finite():
    """Item 8: d drag / d k_phi at n = 0.01, k_phi = 1e5 was NaN with status OK."""
    tire = ts.Tire(28.0, 20.0, 60.0, 6.0)

    def drag(k):
        return ts.tire_equilibrium(tire, ts.BekkerSoil(0.0, k, 0.01, 3.1), 30000.0, 50.0).drag_lb

    g = jax.grad(drag)(1e5)
    assert np.isfinite(g)
    assert abs(float(drag(1e5))) < 1e-9  # Z0 = (66/1e5)^100: a rigid surface, no rut, no drag
    # and a roll on that soil is the hard-runway roll
    roll = ts.takeoff_ground_roll(AC, ts.BekkerSoil(0.0, 1e5, 0.01, 3.1), 120e3, 0.0, 95.0, 70.0)
    hard = ts.takeoff_ground_roll(AC, None, 120e3, 0.0, 95.0, 70.0)
    np.testing.assert_allclose(roll.distance_ft, hard.distance_ft, rtol=1e-9)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"lag_steps": 0}, r"lag_steps = 0 is outside the allowed range \[1, 64\]"),
        ({"speed_nodes": 1}, r"speed_nodes = 1 is outside the allowed range \[3, 129\]"),
        ({"speed_nodes": 25.0}, "speed_nodes = 25.0 must be an integer"),
    ],
)
def test_numerical_options_are_validated(kwargs, match):
    """Item 10: lag_steps = 0 silently gave 754 ft instead of 1,020 ft; speed_nodes = 1 crashed."""
    with pytest.raises((ValueError, TypeError), match=match):
        ts.landing_ground_roll(AC, SAND, 120e3, 0.0, 95.0, 70.0, **kwargs)


def test_soil_from_cbr_isa_and_cone_index_validate():
    """Item 10: CBR was clamped, NaN gave a NaN soil, isa extrapolated, cone_index accepted nu = 0.7."""
    for bad in (1.0, 7.0, math.nan):
        with pytest.raises(ValueError, match=r"cbr = .* \[2, 6\]"):
            ts.soil_from_cbr(bad)
    assert np.isnan(float(jax.jit(ts.soil_from_cbr)(7.0).E_psi))
    assert np.isfinite(float(jax.jit(ts.soil_from_cbr)(4.0).E_psi))
    with pytest.raises(ValueError, match="altitude_ft = 40000.0"):
        ts.isa(40000.0)
    assert np.isnan(float(jax.jit(ts.isa)(40000.0).density_ratio))
    with pytest.raises(ValueError, match=r"soil\.nu = 0\.7"):
        ts.cone_index(ts.replace(ts.soil_from_cbr(4.0), nu=0.7))
    with pytest.raises(ValueError, match=r"soil\.nu = 0\.7"):
        ts.thickness_from_cone_index(ts.replace(ts.soil_from_cbr(4.0), nu=0.7), 160.0)


@pytest.mark.parametrize("value", ["abc", None, [1.0, "x"]])
def test_wrong_dtype_input_names_the_field(value):
    """Item 11: "abc" or None failed without naming the field."""
    with pytest.raises(TypeError, match="gross_weight_lb = .* is not a number"):
        ts.takeoff_ground_roll(AC, SAND, value, 0.0, 95.0, 70.0)


def test_non_ok_rolls_are_nan_with_false_flags_and_landings_report_their_status():
    """Items 11, 12: a failed landing said can_take_off = True; failed rows kept finite sinkage and drag."""
    snow = ts.bekker_soil("snow_us")  # every tire sinks to its axle: OVERLOAD
    for fn in (ts.takeoff_ground_roll, ts.landing_ground_roll):
        out = fn(AC, snow, 120e3, 0.0, 95.0, 70.0, on_error="status")
        assert int(out.status) == Status.OVERLOAD
        for name in ("distance_ft", "time_s", "max_main_sinkage_in", "max_soil_drag_lb", "min_accel_g"):
            assert np.isnan(float(getattr(out, name))), name
        assert not bool(out.can_take_off) and not bool(out.marginal)
    ok = ts.landing_ground_roll(AC, SAND, 120e3, 0.0, 95.0, 70.0)
    assert bool(ok.can_take_off) and int(ok.status) == Status.OK


def test_near_marginal_takeoff_is_flagged():
    """Item 12: a 94,378-ft CBR 3 takeoff was a plain OK; min_accel_g and marginal show it."""
    soil = ts.soil_from_cbr(3.0)
    out = ts.takeoff_ground_roll(AC, soil, jnp.array([120e3, 150e3]), 0.0, 95.0, 70.0, on_error="status")
    assert list(np.asarray(out.status)) == [0, 0]
    min_g = np.asarray(out.min_accel_g)
    assert min_g[0] > ts.MARGINAL_ACCEL_G and not bool(out.marginal[0])
    assert 0 < min_g[1] < ts.MARGINAL_ACCEL_G and bool(out.marginal[1]) and float(out.distance_ft[1]) > 15000
    # the smallest acceleration of a roll bounds its distance: s <= V_lof^2 / (2 a_min)
    v = 95.0 * 1.6878098571011957
    assert float(out.distance_ft[1]) <= v * v / (2 * min_g[1] * 9.80665 / 0.3048) * (1 + 1e-6)


def test_float32_ground_rolls_converge_and_match_float64(tmp_path):
    """Item 4: every float32 Model A roll and Model B landing came back NOT_CONVERGED."""
    import os
    import pathlib
    import subprocess
    import sys

    from tests.helpers import precision_check_rolls

    # float32 needs its own process (x64 is fixed at import); float64 is this one's (the same program).
    path = tmp_path / "x32.npz"
    root = str(pathlib.Path(__file__).resolve().parent.parent)
    code = (
        f"import sys; sys.path.insert(0, {root!r}); import numpy as np; "
        "from tests.helpers import precision_check_rolls; np.savez(sys.argv[1], **precision_check_rolls())"
    )
    env = {**os.environ, "TIRESOIL_JAX_ENABLE_X64": "0"}
    subprocess.run([sys.executable, "-c", code, str(path)], check=True, env=env)
    runs = {"0": dict(np.load(path)), "1": precision_check_rolls()}
    assert str(runs["0"]["dtype"]) == "float32" and str(runs["1"]["dtype"]) == "float64"
    for key in ("sandt", "sandl", "cbr4t", "cbr4l"):
        assert np.all(runs["0"][key + "s"] == 0) and np.all(runs["1"][key + "s"] == 0), key
        np.testing.assert_allclose(runs["0"][key], runs["1"][key], rtol=2e-4, err_msg=key)


# ---- property-based: random valid inputs at the public entry points ----

_SETTINGS = settings(
    max_examples=25, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)


@_SETTINGS
@given(
    k_c=st.floats(0.0, 50.0),
    log_k_phi=st.floats(0.0, 4.0),
    n=st.floats(0.2, 1.8),
    load=st.floats(100.0, 60000.0),
    speed=st.floats(0.0, 120.0),
    p_i=st.floats(30.0, 150.0),
)
def test_tire_equilibrium_random_valid_inputs(k_c, log_k_phi, n, load, speed, p_i):
    tire = ts.Tire(28.0, 20.0, p_i, 6.0)
    out = ts.tire_equilibrium(tire, ts.BekkerSoil(k_c, 10**log_k_phi, n, 3.1), load, speed, on_error="status")
    status = int(out.status)
    assert status in (Status.OK, Status.OVERLOAD)
    if status == Status.OK:
        for name in ("drag_lb", "vertical_lb", "sinkage_in", "deflection_in"):
            assert np.isfinite(float(getattr(out, name))), name
        assert abs(float(out.vertical_lb) - load) <= 1e-6 * load
        assert float(out.drag_lb) >= -1e-9 and float(out.sinkage_in) >= 0.0


def test_tire_equilibrium_converges_on_100000_random_valid_cases():
    """Every one of the benchmark's 100,000 random cases (tires, soils with n in [0.3, 1.9], loads,
    speeds to 150 kt) converges within 7 force evaluations, carries its load, and has a finite V_cr
    once flattened. One of them came back NOT_CONVERGED after 32 evaluations while the cap's
    critical points were found by Newton in w (forces discontinuous in the state)."""
    from benchmarks.cases import random_tire_cases
    from tiresoil_jax.model_a._equilibrium import _equilibrium_flat, _leaves

    cases = random_tire_cases(100_000)
    x = jnp.asarray(cases)
    leaves = _leaves(
        ts.Tire(x[:, 2], x[:, 3], x[:, 4], x[:, 5]), ts.BekkerSoil(*x[:, 6:].T), x[:, 0], x[:, 1]
    )
    out, steps = jax.jit(lambda leaves: _equilibrium_flat(*leaves))(leaves)
    assert np.all(np.asarray(out.status) == Status.OK)
    assert int(jnp.max(steps)) <= 7
    np.testing.assert_allclose(out.vertical_lb, cases[:, 0], rtol=1e-10)
    v_cr = np.asarray(out.critical_speed_kt)
    flat = np.asarray(out.flattened)
    assert np.all(np.isfinite(v_cr[flat]) & (v_cr[flat] > 0)) and np.all(np.isinf(v_cr[~flat]))


def test_tire_equilibrium_converges_over_the_documented_ranges():
    """20,000 random cases over the documented ranges, n down to 0 (a quarter of them below 0.1),
    loads from 1e-8 of the capacity to just above it, speeds to 250 kt: every case is OK or an
    OVERLOAD (exactly those above the capacity), OK ones carry their load (1e-9 relative from 1e-6
    of the capacity up). For n -> 0 the
    surface layer of k Z^n, thinner than the angles resolve, dropped out of the forces' tangent
    (Newton then converged only linearly): 41 of 100,000 such cases were NOT_CONVERGED."""
    from tiresoil_jax.model_a._equilibrium import _equilibrium_flat, _leaves

    rng = np.random.default_rng(20261223)
    m = 20_000
    r = rng.uniform(8, 40, m)
    tire = ts.Tire(
        r, rng.uniform(4, 30, m), rng.uniform(10, 250, m), rng.uniform(0, 20, m), r * rng.uniform(0.1, 0.9, m)
    )
    u = rng.random(m)
    n = np.where(
        u < 0.05,
        0.0,
        np.where(u < 0.1, 1.0, np.where(u < 0.35, rng.uniform(0, 0.1, m), rng.uniform(0, 2, m))),
    )
    k_c = np.where(rng.random(m) < 0.3, 0.0, 10 ** rng.uniform(-2, 2.5, m))
    soil = ts.BekkerSoil(k_c, 10 ** rng.uniform(-1, 4, m), n, rng.uniform(1, 5, m))
    tire, soil = jax.tree_util.tree_map(jnp.asarray, (tire, soil))
    speed = jnp.asarray(rng.uniform(0, 250, m))
    capacity = np.asarray(ts.tire_equilibrium(tire, soil, 1.0, speed, on_error="status").capacity_lb)
    frac = np.where(rng.random(m) < 0.1, 10 ** rng.uniform(-8, -2, m), rng.uniform(0, 1.05, m))
    load = frac * capacity
    out, steps = jax.jit(lambda leaves: _equilibrium_flat(*leaves))(
        _leaves(tire, soil, jnp.asarray(load), speed)
    )
    status = np.asarray(out.status)
    assert np.all((status == Status.OK) | (status == Status.OVERLOAD)), np.unique(status, return_counts=True)
    np.testing.assert_array_equal(status == Status.OVERLOAD, load > capacity)
    ok = status == Status.OK
    # Converged means F_z within 1.5e-10 P r b of the load (absolute); relative 1e-9 from 1e-6 of
    # the capacity up.
    prb = np.asarray((tire.inflation_psi + tire.carcass_psi) * tire.radius_in * tire.width_in)
    err = np.abs(np.asarray(out.vertical_lb) - load)
    assert np.all(err[ok] <= 1.5e-10 * prb[ok])
    big = ok & (frac > 1e-6)
    np.testing.assert_allclose(np.asarray(out.vertical_lb)[big], load[big], rtol=1e-9)
    # (Loads of a few 1e-8 of the capacity on stiff soils with n near 0 can run to the 32-evaluation
    # cap, still within the absolute tolerance.)
    assert int(np.max(np.asarray(steps)[frac > 1e-6])) <= 12


_BATCH = 12


@settings(max_examples=6, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1))
def test_ground_rolls_random_valid_inputs(seed):
    """No NaN with status OK, no OK distance that is not positive, OK cases converge (vmapped batch)."""
    rng = np.random.default_rng(seed)
    soil = ts.BekkerSoil(
        rng.uniform(0, 50, _BATCH),
        10 ** rng.uniform(0, 4, _BATCH),
        rng.uniform(0.2, 1.8, _BATCH),
        rng.uniform(2.5, 4.0, _BATCH),
    )
    w = rng.uniform(60e3, 155e3, _BATCH)
    h = rng.uniform(0.0, 8000.0, _BATCH)
    p = rng.uniform(40.0, 100.0, _BATCH)
    for fn, v in ((ts.takeoff_ground_roll, 95.0), (ts.landing_ground_roll, 90.0)):
        out = fn(AC, soil, w, h, v, p, on_error="status")
        status = np.asarray(out.status)
        ok = status == Status.OK
        d = np.asarray(out.distance_ft)
        assert not np.any(np.isnan(d[ok])), fn.__name__
        assert np.all(d[ok] > 0)
        assert np.all(np.isnan(d[~ok]))
        assert not np.any(status == Status.NOT_CONVERGED), (fn.__name__, status)


def test_plots_leave_matplotlib_and_pyplot_alone(tmp_path):
    """Issue 15 item 5: plotting called matplotlib.use('Agg') (the user's backend switched) and pyplot."""
    code = f"""
import sys, matplotlib
matplotlib.use("pdf")
import numpy as np, pandas as pd, tiresoil_jax as ts
rows = [dict(operation=op, soil=s, gross_weight_lb=w, altitude_ft=0.0, inflation_psi=70.0, distance_ft=1000.0 + w / 100,
             status=0, can_take_off=True, marginal=False)
        for op in ("takeoff", "landing") for s in ("a", "b") for w in (1e5, 1.2e5)]
paths = ts.plot_sweep(pd.DataFrame(rows), {str(tmp_path)!r})
assert len(paths) == 2 and all(p.stat().st_size > 0 for p in paths), paths
assert matplotlib.get_backend() == "pdf", matplotlib.get_backend()
assert "matplotlib.pyplot" not in sys.modules
"""
    import subprocess
    import sys

    run = subprocess.run(
        [sys.executable, "-c", code], check=False, capture_output=True, text=True, timeout=300
    )
    assert run.returncode == 0, run.stderr[-2000:]

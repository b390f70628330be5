"""Field-length-limited weights: forward consistency, what limits them, monotonicity, IFT gradients, bad input."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import tiresoil_jax as ts
from tests.helpers import central_difference
from tiresoil_jax import LimitedBy

FIELDS = jnp.array([2500.0, 3500.0, 5000.0, 7000.0])
LANDING_FIELDS = jnp.array([2200.0, 2500.0, 2800.0, 3100.0])


# Sand: the takeoff to the screen (the compile-heavy case); the hard runway: every operation and basis.
@pytest.mark.parametrize(
    "surface, landing, basis",
    [
        ("sand", False, "screen"),
        ("hard", False, "screen"),
        ("hard", False, "ground_roll"),
        ("hard", True, "screen"),
    ],
)
def test_distance_at_the_max_weight_is_the_field_length(ac, sand, surface, landing, basis):
    soil = None if surface == "hard" else sand
    solve = ts.max_landing_weight if landing else ts.max_takeoff_weight
    fields = LANDING_FIELDS if landing else FIELDS
    out = solve(ac, soil, field_length_ft=fields, altitude_ft=3000.0, inflation_psi=60.0, basis=basis)
    fn = ts.landing_distance if landing else ts.takeoff_distance
    field_limited = (np.asarray(out.limited_by) == LimitedBy.FIELD_LENGTH) & np.asarray(out.fits)
    assert field_limited.sum() >= 2, out
    w = jnp.where(out.fits, out.gross_weight_lb, 1e5)
    again = fn(ac, soil, w, 3000.0, 60.0)
    d = np.asarray(again.ground_roll_ft if basis == "ground_roll" else again.distance_ft)
    err = np.abs(d / np.asarray(fields) - 1)[field_limited]
    assert err.max() < 1e-6, err
    assert np.all(d[np.asarray(out.fits)] <= np.asarray(fields)[np.asarray(out.fits)])  # the answer fits
    np.testing.assert_allclose(np.asarray(out.distance_ft)[field_limited], d[field_limited], rtol=1e-12)
    # A longer field never gives a lighter weight.
    assert np.all(np.diff(np.asarray(out.gross_weight_lb)) >= 0)


def test_what_limits_the_weight(ac, sand):
    # (k_phi, inflation, field, altitude) -> the expected answer
    cases = [
        (33.0, 60.0, 1e5, 0.0, LimitedBy.MAX_WEIGHT, True),  # a long field: the aircraft's maximum
        (33.0, 60.0, 800.0, 0.0, LimitedBy.FIELD_LENGTH, False),  # too short even at the lightest weight
        (10.0, 20.0, 20000.0, 0.0, LimitedBy.TIRE, True),  # soft sand, low pressure: a tire overloads first
        (3.0, 60.0, 20000.0, 4000.0, LimitedBy.CANNOT_TAKE_OFF, False),  # mud: no weight reaches lift-off
    ]
    k, p, field, alt, want, fits = (jnp.array(c) for c in zip(*cases))
    out = ts.max_takeoff_weight(
        ac, ts.replace(sand, k_phi=k), field_length_ft=field, altitude_ft=alt, inflation_psi=p
    )
    assert list(np.asarray(out.limited_by)) == [int(w) for w in want]
    assert list(np.asarray(out.fits)) == [bool(f) for f in fits]
    assert bool(jnp.all(out.status == 0)) and not np.isnan(np.asarray(out.gross_weight_lb)).any()
    assert float(out.gross_weight_lb[0]) == ac.max_takeoff_weight_lb
    assert float(out.gross_weight_lb[1]) == 0.0 and float(out.gross_weight_lb[3]) == 0.0
    assert np.isinf(out.distance_ft[3])  # it cannot take off at any weight
    # The tire-limited weight fits, and a little heavier the tire overloads.
    w_tire = float(out.gross_weight_lb[2])
    soft = ts.replace(sand, k_phi=10.0)
    near = ts.takeoff_distance(
        ac, soft, jnp.array([w_tire, w_tire * (1 + 1e-6)]), 0.0, 20.0, on_error="status"
    )
    assert int(near.status[0]) == 0 and int(near.status[1]) == ts.Status.OVERLOAD
    assert float(near.distance_ft[0]) < 20000.0


def test_max_weight_grows_with_field_and_falls_with_altitude_and_softness(ac, sand):
    k = jnp.array([33.0, 33.0, 33.0, 25.0])
    field = jnp.array([4000.0, 4500.0, 4000.0, 4000.0])
    alt = jnp.array([2000.0, 2000.0, 5000.0, 2000.0])
    w = np.asarray(
        ts.max_takeoff_weight(
            ac, ts.replace(sand, k_phi=k), field_length_ft=field, altitude_ft=alt, inflation_psi=60.0
        ).gross_weight_lb
    )
    assert w[1] > w[0] > w[2] and w[0] > w[3]


def test_gradients_by_the_ift_against_central_differences(ac, sand):
    # x = (field length, k_phi, altitude, inflation). The batch holds a field that nothing fits
    # (0.2 L), one that limits the weight (L) and one the maximum weight fits (20 L): d(sum)/dx is
    # the middle case's gradient, and the other two may add neither a gradient nor a NaN.
    x0 = np.array([4000.0, 30.0, 2000.0, 60.0])
    steps = [1.0, 0.01, 1.0, 0.01]
    scale = jnp.array([0.2, 1.0, 20.0])

    def solve(x):
        soil = ts.replace(sand, k_phi=x[1])
        return ts.max_takeoff_weight(
            ac, soil, field_length_ft=x[0] * scale, altitude_ft=x[2], inflation_psi=x[3]
        )

    limits = [int(c) for c in np.asarray(solve(jnp.asarray(x0)).limited_by)]
    assert limits == [LimitedBy.FIELD_LENGTH, LimitedBy.FIELD_LENGTH, LimitedBy.MAX_WEIGHT]
    assert not bool(solve(jnp.asarray(x0)).fits[0])

    def weight(x):
        return jnp.sum(solve(x).gross_weight_lb)

    grad = jax.grad(weight)(jnp.asarray(x0))
    assert np.all(np.isfinite(np.asarray(grad)))
    for i, h in enumerate(steps):
        fd = central_difference(weight, x0, i, h)
        assert float(grad[i]) == pytest.approx(float(fd), rel=1e-5), i


def test_random_valid_inputs_all_converge(ac):
    rng = np.random.default_rng(7)
    n = 64
    x = {
        "altitude_ft": rng.uniform(0.0, 8000.0, n),
        "inflation_psi": rng.uniform(40.0, 100.0, n),
        "isa_deviation_c": rng.uniform(-20.0, 30.0, n),
        "headwind_kt": rng.uniform(-10.0, 30.0, n),
        "slope_pct": rng.uniform(-2.0, 2.0, n),
        "screen_height_ft": rng.uniform(0.0, 80.0, n),
    }
    for solve, fn, longest in (
        (ts.max_takeoff_weight, ts.takeoff_distance, 12000.0),
        (ts.max_landing_weight, ts.landing_distance, 4500.0),
    ):
        x["field_length_ft"] = rng.uniform(1500.0, longest, n)
        out = solve(ac, None, **x)
        assert bool(jnp.all(out.status == 0))
        assert not np.isnan(np.asarray(out.gross_weight_lb)).any()
        kw = {k: v for k, v in x.items() if k != "field_length_ft"}
        kw["gross_weight_lb"] = jnp.where(out.fits, out.gross_weight_lb, 1e5)
        d = np.asarray(fn(ac, None, **kw).distance_ft)
        lim = np.asarray(out.limited_by)
        fits = np.asarray(out.fits)
        field = fits & (lim == LimitedBy.FIELD_LENGTH)
        assert np.all(np.abs(d[field] / x["field_length_ft"][field] - 1) < 1e-6)
        assert np.all(d[fits] <= x["field_length_ft"][fits] * (1 + 2e-9))
        assert field.sum() > n // 4


def test_bad_inputs_name_the_field(ac):
    with pytest.raises(ValueError, match="field_length_ft"):
        ts.max_takeoff_weight(ac, None, field_length_ft=0.0, altitude_ft=0.0, inflation_psi=60.0)
    with pytest.raises(ValueError, match="field_length_ft"):
        ts.max_landing_weight(ac, None, field_length_ft=-100.0, altitude_ft=0.0, inflation_psi=60.0)
    with pytest.raises(ValueError, match="screen_height_ft"):
        ts.max_takeoff_weight(
            ac, None, field_length_ft=5000.0, altitude_ft=0.0, inflation_psi=60.0, screen_height_ft=300.0
        )
    with pytest.raises(ValueError, match="basis"):
        ts.max_takeoff_weight(
            ac, None, field_length_ft=5000.0, altitude_ft=0.0, inflation_psi=60.0, basis="runway"
        )
    with pytest.raises(ValueError, match="aircraft.min_operating_weight_lb"):
        ts.max_takeoff_weight(
            ts.replace(ac, min_operating_weight_lb=200e3),
            None,
            field_length_ft=5000.0,
            altitude_ft=0.0,
            inflation_psi=60.0,
        )
    out = ts.max_takeoff_weight(
        ac,
        None,
        field_length_ft=jnp.array([5000.0, -1.0]),
        altitude_ft=0.0,
        inflation_psi=60.0,
        on_error="status",
    )
    assert list(np.asarray(out.status)) == [0, ts.Status.INVALID_INPUT]
    assert np.isnan(out.gross_weight_lb[1]) and not bool(out.fits[1])


def test_float32_max_weight_converges_within_its_tolerances(ac):
    # float32 cannot resolve the float64 tolerances (1e-9 in log d): the search uses a few ulps instead.
    import os
    import subprocess
    import sys

    code = (
        "import tiresoil_jax as ts\n"
        "ac = ts.load_aircraft('c130e_reference')\n"
        "m = ts.max_takeoff_weight(ac, None, field_length_ft=[3500.0, 5000.0], altitude_ft=4000.0, inflation_psi=60.0)\n"
        "print(m.gross_weight_lb.dtype, *[float(w) for w in m.gross_weight_lb], *[int(s) for s in m.status])\n"
    )
    env = dict(os.environ, TIRESOIL_JAX_ENABLE_X64="0")
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    ).stdout
    dtype, w1, w2, s1, s2 = out.split()
    ref = ts.max_takeoff_weight(
        ac, None, field_length_ft=jnp.array([3500.0, 5000.0]), altitude_ft=4000.0, inflation_psi=60.0
    )
    assert dtype == "float32" and s1 == s2 == "0"
    np.testing.assert_allclose([float(w1), float(w2)], np.asarray(ref.gross_weight_lb), rtol=5e-6)

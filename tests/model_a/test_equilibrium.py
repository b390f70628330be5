"""One-tire equilibrium: reference agreement, monotonicity, batching, gradients, bad input."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import tiresoil_jax as ts
from benchmarks import reference as ref
from tests.helpers import assert_case_matches_batch, central_difference

INPUTS = (
    "load_lb",
    "speed_kt",
    "radius_in",
    "width_in",
    "inflation_psi",
    "carcass_psi",
    "k_c",
    "k_phi",
    "n",
    "rho",
)


def solve(x, on_error="status"):
    """tire_equilibrium of a vector of the 10 continuous inputs (last axis)."""
    load, v, r, b, p_i, p_c, k_c, k_phi, n, rho = (x[..., i] for i in range(10))
    return ts.tire_equilibrium(
        ts.Tire(r, b, p_i, p_c), ts.BekkerSoil(k_c, k_phi, n, rho), load, v, on_error=on_error
    )


def random_cases(rng, count):
    """Random valid inputs spanning both regimes and both sides of V_cr."""
    rows = []
    while len(rows) < count:
        r, b = rng.uniform(15, 30), rng.uniform(8, 22)
        p_i, p_c = rng.uniform(30, 120), rng.uniform(0, 12)
        k_c, k_phi, n, rho = rng.uniform(0, 5), rng.uniform(5, 60), rng.uniform(0.3, 1.9), rng.uniform(1.5, 4)
        P, k = p_i + p_c, k_phi + k_c / b
        z0 = (P / k) ** (1 / n)
        if z0 > 0.5 * r:
            continue
        load = rng.uniform(0.02, 0.8) * 2 * P * r * b * 0.6
        v = rng.choice([0.1, rng.uniform(0, 60), rng.uniform(60, 250)])
        rows.append([load, v, r, b, p_i, p_c, k_c, k_phi, n, rho])
    return np.array(rows)


def test_worked_values_on_paper_sand(c130_main_tire, sand):
    loads = jnp.array([20000.0, 30000.0, 40000.0])
    static = ts.tire_equilibrium(c130_main_tire, sand, loads, 0.0)
    fast = ts.tire_equilibrium(c130_main_tire, sand, loads, 400.0)
    np.testing.assert_allclose(static.vertical_lb, loads, rtol=1e-13)
    np.testing.assert_allclose(static.sinkage_in, 2.0, rtol=1e-13)  # Z0
    np.testing.assert_allclose(static.drag_lb, 1320.0, rtol=1e-12)
    np.testing.assert_allclose(fast.drag_lb, 2640.0, rtol=1e-12)
    assert bool(jnp.all(static.flattened)) and bool(jnp.all(fast.above_critical))
    assert not bool(jnp.any(static.above_critical))
    # No load: untouched tire, zero force, and a finite gradient.
    zero = ts.tire_equilibrium(c130_main_tire, sand, 0.0, 50.0)
    assert int(zero.status) == 0 and float(zero.drag_lb) == 0.0 and float(zero.sinkage_in) == 0.0
    g = jax.grad(lambda L: ts.tire_equilibrium(c130_main_tire, sand, L, 50.0).drag_lb)(0.0)
    assert np.isfinite(g)


def test_agrees_with_independent_scipy_implementation(rng):
    cases = random_cases(rng, 24)
    got = solve(jnp.asarray(cases))
    assert bool(jnp.all(got.status == ts.Status.OK))
    flags = set()
    for i, c in enumerate(cases):
        load, v, r, b, p_i, p_c, k_c, k_phi, n, rho = c
        want = ref.equilibrium(r, b, p_i, p_c, k_c, k_phi, n, rho, load, v)
        for key in ("drag_lb", "sinkage_in", "theta_rad", "dtheta_rad"):
            np.testing.assert_allclose(
                getattr(got, key)[i], want[key], rtol=1e-8, atol=1e-12, err_msg=f"case {i} {key}"
            )
        assert bool(got.above_critical[i]) == want["above_critical"]
        flags.add((bool(got.flattened[i]), bool(got.above_critical[i])))
    assert {(False, False), (True, False), (True, True)} <= flags


def test_monotone_in_load_soil_modulus_and_speed(c130_main_tire, sand):
    loads = jnp.linspace(100.0, 60000.0, 300)
    e = ts.tire_equilibrium(c130_main_tire, sand, loads, 0.0)
    assert bool(jnp.all(jnp.diff(e.sinkage_in) >= -1e-12))
    assert bool(jnp.all(jnp.diff(e.drag_lb) >= -1e-9))
    unflat = ~e.flattened
    assert bool(jnp.all(jnp.diff(e.sinkage_in)[unflat[1:]] > 0))
    assert bool(jnp.all(jnp.diff(e.drag_lb)[unflat[1:]] > 0))
    # Stiffer soil: less sinkage, less static drag.
    ks = jnp.linspace(10.0, 200.0, 50)
    soils = ts.BekkerSoil(k_c=0.0, k_phi=ks, n=1.0, density_slug_ft3=3.1)
    e = ts.tire_equilibrium(c130_main_tire, soils, 30000.0, 0.0)
    assert bool(jnp.all(jnp.diff(e.sinkage_in) < 0)) and bool(jnp.all(jnp.diff(e.drag_lb) < 0))
    # Speed: drag grows up to V_cr, then stays at P b Z0.
    speeds = jnp.linspace(0.0, 200.0, 400)
    e = ts.tire_equilibrium(c130_main_tire, sand, 30000.0, speeds)
    sub = ~e.above_critical
    assert bool(jnp.any(sub)) and bool(jnp.any(~sub))
    assert bool(jnp.all(jnp.diff(e.drag_lb)[sub[1:]] > 0))
    np.testing.assert_allclose(e.drag_lb[~sub], 2640.0, rtol=1e-12)


def test_batched_equals_scalar_and_broadcasts(rng):
    cases = random_cases(rng, 6)
    batched = solve(jnp.asarray(cases))
    for i, c in enumerate(cases):
        single = solve(jnp.asarray(c))
        # Equal to round-off: XLA's vectorised transcendentals may differ from the
        # scalar ones in the last bit.
        assert_case_matches_batch(single, batched, i, rtol=1e-12, atol=1e-12)
    # Arrays of tires x loads x speeds broadcast to the product shape.
    tire = ts.Tire(jnp.array([20.0, 28.0])[:, None, None], 20.0, 60.0, 6.0)
    out = ts.tire_equilibrium(
        tire, ts.bekker_soil("paper_sand"), jnp.array([1e4, 2e4, 3e4])[:, None], jnp.arange(4.0) * 30
    )
    assert out.drag_lb.shape == (2, 3, 4) and out.status.shape == (2, 3, 4)
    direct = ts.tire_equilibrium(ts.Tire(20.0, 20.0, 60.0, 6.0), ts.bekker_soil("paper_sand"), 2e4, 60.0)
    np.testing.assert_allclose(out.drag_lb[0, 1, 2], direct.drag_lb, rtol=1e-14)


def test_compiled_once_per_shape(c130_main_tire, sand):
    from tiresoil_jax.model_a._equilibrium import _equilibrium_batched

    ts.tire_equilibrium(c130_main_tire, sand, jnp.full(7, 1e4), 10.0)
    before = _equilibrium_batched._cache_size()
    for load in (2e4, 3e4, 4e4):
        ts.tire_equilibrium(c130_main_tire, sand, jnp.full(7, load), 20.0)
    assert _equilibrium_batched._cache_size() == before


def _check_gradients(x):
    def outputs(v):
        e = solve(v)
        return jnp.stack([e.drag_lb, e.sinkage_in])

    jac = np.asarray(jax.jacfwd(outputs)(jnp.asarray(x)))
    jac_rev = np.asarray(jax.jacrev(outputs)(jnp.asarray(x)))
    np.testing.assert_allclose(jac, jac_rev, rtol=1e-9, atol=1e-12 * np.abs(jac).max())
    assert np.all(np.isfinite(jac))
    base = np.asarray(outputs(jnp.asarray(x)))
    for j, name in enumerate(INPUTS):
        fd = central_difference(lambda v: outputs(jnp.asarray(v)), x, j, 1e-6 * max(abs(x[j]), 1e-2))
        # Round-off of a central difference is ~eps |f| / h = 2e-10 |f| / |x|; exact zeros
        # (d sinkage / d speed once flattened) and tiny slopes show as that noise.
        floor = 1e-8 * np.abs(base) / max(abs(x[j]), 1e-2)
        err = np.abs(jac[:, j] - fd)
        assert np.all(err <= 1e-5 * np.abs(fd) + floor), (name, jac[:, j], fd)


@pytest.mark.parametrize(
    "x",
    [
        # load, V, r, b, p_i, p_c, k_c, k_phi, n, rho
        [30000.0, 0.5, 28.0, 20.0, 60.0, 6.0, 1.0, 33.0, 1.0, 3.1],  # flattened, near static
        [30000.0, 60.0, 28.0, 20.0, 60.0, 6.0, 1.0, 33.0, 1.0, 3.1],  # flattened, capped zone at flat
        [30000.0, 140.0, 28.0, 20.0, 60.0, 6.0, 1.0, 33.0, 1.0, 3.1],  # above V_cr
        [3000.0, 30.0, 28.0, 20.0, 60.0, 6.0, 1.0, 33.0, 1.0, 3.1],  # not flattened
        [3000.0, 130.0, 19.5, 13.0, 85.0, 8.0, 2.5, 20.0, 0.7, 2.8],  # not flattened, capped at surface
        [12000.0, 45.0, 19.5, 13.0, 85.0, 8.0, 2.5, 20.0, 1.6, 2.8],  # n > 1, flattened
    ],
)
def test_gradients_match_central_differences(x):
    _check_gradients(np.array(x))


def test_gradients_at_random_points(rng):
    for x in random_cases(rng, 3):
        _check_gradients(x)


def test_eager_errors_name_field_value_and_range(c130_main_tire, sand):
    with pytest.raises(ValueError, match=r"tire\.radius_in = -1\.0 .*allowed range \(0, inf\)"):
        ts.tire_equilibrium(ts.Tire(-1.0, 20.0, 60.0, 6.0), sand, 1e4, 0.0)
    with pytest.raises(ValueError, match=r"tire\.inflation_psi = 0\.0"):
        ts.tire_equilibrium(ts.Tire(28.0, 20.0, 0.0, 6.0), sand, 1e4, 0.0)
    with pytest.raises(ValueError, match=r"soil\.n = 2\.5 .*\[0, 2\]"):
        ts.tire_equilibrium(c130_main_tire, ts.replace(sand, n=2.5), 1e4, 0.0)
    with pytest.raises(ValueError, match=r"soil\.density_slug_ft3 = 0\.0"):
        ts.tire_equilibrium(c130_main_tire, ts.replace(sand, density_slug_ft3=0.0), 1e4, 0.0)
    with pytest.raises(ValueError, match=r"load_lb = nan at index \(2,\)"):
        ts.tire_equilibrium(c130_main_tire, sand, jnp.array([1.0, 2.0, jnp.nan]), 0.0)
    with pytest.raises(ValueError, match=r"load_lb = 1000000.0 exceeds the tire's capacity"):
        ts.tire_equilibrium(c130_main_tire, sand, 1e6, 0.0)
    with pytest.raises(ValueError, match="do not broadcast"):
        ts.tire_equilibrium(c130_main_tire, sand, jnp.ones(3) * 1e4, jnp.ones(4))


def test_status_codes_inside_jit_and_bad_cases_do_not_spoil_others(c130_main_tire, sand):
    loads = jnp.array([1e4, jnp.nan, 1e6, 3e4, -5.0])

    @jax.jit
    def run(loads):
        return ts.tire_equilibrium(c130_main_tire, sand, loads, 50.0)

    out = run(loads)
    S = ts.Status
    assert out.status.tolist() == [S.OK, S.INVALID_INPUT, S.OVERLOAD, S.OK, S.INVALID_INPUT]
    assert np.isnan(np.asarray(out.drag_lb)[[1, 2, 4]]).all()
    good = ts.tire_equilibrium(c130_main_tire, sand, jnp.array([1e4, 3e4]), 50.0)
    # Equal to round-off, not bitwise: the batches are programs of other shapes (their vector code
    # may round differently).
    np.testing.assert_allclose(
        np.asarray(out.drag_lb)[[0, 3]], np.asarray(good.drag_lb), rtol=4 * np.finfo(float).eps
    )
    assert list(out.status_message()[:3]) == [
        "ok",
        ts.status_message(S.INVALID_INPUT),
        ts.status_message(S.OVERLOAD),
    ]
    # Gradients of the good cases stay finite next to the bad ones.
    g = jax.grad(lambda L: jnp.sum(jnp.where(run(L).status == 0, run(L).drag_lb, 0.0)))(loads)
    assert np.isfinite(np.asarray(g)).all()
    # on_error='status' eagerly gives the same codes without raising.
    eager = ts.tire_equilibrium(c130_main_tire, sand, loads, 50.0, on_error="status")
    assert eager.status.tolist() == out.status.tolist()


def test_unevaluated_last_newton_step_agrees_with_evaluating_it(rng, monkeypatch):
    # The solve takes its last Newton step without evaluating there (|residual| <= 1e-7: the step
    # lands at round-off, the forces move along their tangent). With that off, every lane is
    # evaluated until its residual is at round-off: one more force evaluation, the same equilibria.
    from tiresoil_jax.model_a import _equilibrium as eq

    cases = jnp.asarray(random_cases(rng, 256))
    load, v, r, b, p_i, p_c, k_c, k_phi, n, rho = (cases[:, i] for i in range(10))
    leaves = eq._leaves(ts.Tire(r, b, p_i, p_c), ts.BekkerSoil(k_c, k_phi, n, rho), load, v)
    got, steps = jax.jit(eq._equilibrium_flat)(*leaves)
    monkeypatch.setattr(eq, "_LINEAR_FINISH", 0.0)
    # (A new function, so that jit traces it again with the patched constant.)
    want, steps_evaluated = jax.jit(lambda *a: eq._equilibrium_flat(*a))(*leaves)
    assert bool(jnp.all(got.status == ts.Status.OK)) and bool(jnp.all(want.status == ts.Status.OK))
    assert float(jnp.mean(steps)) < float(jnp.mean(steps_evaluated)) - 0.5
    assert int(jnp.max(steps)) <= 8  # the two ends and at most six Newton points
    for name in (
        "drag_lb",
        "vertical_lb",
        "sinkage_in",
        "theta_rad",
        "dtheta_rad",
        "dtheta1_rad",
        "dtheta2_rad",
    ):
        np.testing.assert_allclose(
            getattr(got, name), getattr(want, name), rtol=1e-12, atol=1e-13, err_msg=name
        )


def test_float32_equilibria_converge_and_agree_with_float64(tmp_path):
    # float32 (a process-wide switch, so a subprocess): every random valid case converges, and the
    # answers agree with float64 to float32's round-off. (The solve's residual floor is 1e-4 in
    # log F_z there; accepting a point at that floor, without the last Newton step, left 28 % of
    # these cases NOT_CONVERGED by the 3.5e-6 P r b status check.)
    import os
    import subprocess
    import sys

    code = """
import sys, numpy as np
from benchmarks.cases import random_tire_cases, run_jax
out = run_jax(random_tire_cases(400, seed=7))
np.savez(sys.argv[1], drag=np.asarray(out.drag_lb, np.float64), sinkage=np.asarray(out.sinkage_in, np.float64),
         status=np.asarray(out.status), dtype=str(out.drag_lb.dtype))
"""
    runs = {}
    for x64 in ("1", "0"):
        path = tmp_path / f"x{x64}.npz"
        env = {**os.environ, "TIRESOIL_JAX_ENABLE_X64": x64}
        subprocess.run([sys.executable, "-c", code, str(path)], check=True, env=env, cwd=os.getcwd())
        runs[x64] = dict(np.load(path))
    assert str(runs["0"]["dtype"]) == "float32" and str(runs["1"]["dtype"]) == "float64"
    assert np.all(runs["0"]["status"] == 0) and np.all(runs["1"]["status"] == 0)
    for key in ("drag", "sinkage"):
        np.testing.assert_allclose(runs["0"][key], runs["1"][key], rtol=2e-5, err_msg=key)

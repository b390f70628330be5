"""Model A forces: closed forms, the spec's limits and worked values, continuity."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import tiresoil_jax as ts
from benchmarks import reference as ref
from tests.helpers import central_difference


def closed_form_I(theta, dtheta, n):
    """Integer-n closed forms of I(theta, dtheta; n)."""
    a = theta + dtheta
    ca = math.cos(a)
    sin_part = math.sin(a) - math.sin(theta)
    cos2 = 0.5 * dtheta + 0.25 * (math.sin(2 * a) - math.sin(2 * theta))
    cos3 = sin_part - (math.sin(a) ** 3 - math.sin(theta) ** 3) / 3.0
    return {0: sin_part, 1: cos2 - ca * sin_part, 2: cos3 - 2 * ca * cos2 + ca * ca * sin_part}[n]


@pytest.mark.parametrize("n", [0, 1, 2])
def test_bekker_integral_integer_closed_forms(n):
    thetas = np.array([0.0, 0.0, 0.1, 0.4, 0.9, 1e-4])
    dthetas = np.array([0.05, 0.6, 0.3, 0.5, 0.6, 1e-3])
    got = np.asarray(ts.bekker_integral(thetas, dthetas, float(n)))
    want = np.array([closed_form_I(t, d, n) for t, d in zip(thetas, dthetas)])
    # atol: the closed forms themselves cancel to ~1e-16 absolute at tiny angles.
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-16)


def test_bekker_integral_real_n_against_quadpack(rng):
    theta = rng.uniform(0.0, 1.0, 40)
    dtheta = rng.uniform(1e-3, 0.55, 40)
    n = rng.uniform(0.0, 2.0, 40)
    got = np.asarray(ts.bekker_integral(theta, dtheta, n))
    want = np.array([ref.bekker_integral(*x) for x in zip(theta, dtheta, n)])
    np.testing.assert_allclose(got, want, rtol=2e-12)


def test_bekker_integral_smooth_in_n():
    # d I / d n from autodiff matches a central difference, including near n = 0 and 2.
    for n in [0.05, 0.5, 1.0, 1.5, 1.95]:
        g = jax.grad(lambda m: ts.bekker_integral(0.2, 0.3, m))(n)
        h = 1e-6
        fd = (ts.bekker_integral(0.2, 0.3, n + h) - ts.bekker_integral(0.2, 0.3, n - h)) / (2 * h)
        assert np.isfinite(g)
        np.testing.assert_allclose(g, fd, rtol=1e-7)


def test_flat_depth_worked_value(c130_main_tire, sand):
    # 2-in rut at p_i = 60, p_c = 6, n = 1 <=> k = 33.
    assert float(ts.flat_depth_in(c130_main_tire, sand)) == pytest.approx(2.0, rel=1e-14)


def _flattened_state(tire, soil, theta):
    z0 = ts.flat_depth_in(tire, soil)
    return theta, ts.arc_from_flat(theta, z0 / tire.radius_in)


def test_arc_from_flat_is_eq19(c130_main_tire, sand):
    for theta in [0.0, 0.1, 0.5]:
        _, dtheta = _flattened_state(c130_main_tire, sand, theta)
        want = math.acos(math.cos(theta) - 2.0 / 28.0) - theta
        assert float(dtheta) == pytest.approx(want, rel=1e-12)


@pytest.mark.parametrize("width", [20.0, 13.0])
def test_static_and_supercritical_drag_worked_values(sand, width):
    tire = ts.Tire(28.0, width, 60.0, 6.0)
    theta, dtheta = _flattened_state(tire, sand, 0.3)
    static = ts.soil_forces(tire, sand, 0.0, theta, dtheta)
    fast = ts.soil_forces(tire, sand, 300.0, theta, dtheta)
    # Spec: b k Z0^2 / 2 = 1320 lb at b = 20 in; doubles to P b Z0 above V_cr.
    assert float(static.drag_lb) == pytest.approx(width * 33.0 * 2.0**2 / 2.0, rel=1e-12)
    assert float(fast.drag_lb) == pytest.approx(66.0 * width * 2.0, rel=1e-12)
    assert bool(fast.above_critical) and not bool(static.above_critical)
    if width == 20.0:
        assert float(static.drag_lb) == pytest.approx(1320.0, rel=1e-12)
        assert float(fast.drag_lb) == pytest.approx(2640.0, rel=1e-12)
    # Eq. 15: F_z = P r b (sin a + sin theta).
    a = theta + dtheta
    assert float(fast.vertical_lb) == pytest.approx(
        66.0 * 28.0 * width * (math.sin(a) + math.sin(theta)), rel=1e-12
    )


def test_static_limit_reduces_to_eqs_8_9(sand, rng):
    for _ in range(10):
        tire = ts.Tire(rng.uniform(15, 30), rng.uniform(8, 22), rng.uniform(30, 150), rng.uniform(0, 15))
        soil = ts.BekkerSoil(rng.uniform(0, 5), rng.uniform(1, 60), rng.uniform(0.3, 1.8), 3.0)
        z0 = float(ts.flat_depth_in(tire, soil))
        if z0 > 0.5 * tire.radius_in:
            continue
        for theta in [0.0, 0.2]:
            if theta == 0.0:
                dtheta = 0.7 * math.acos(1 - z0 / tire.radius_in)
            else:
                dtheta = float(ts.arc_from_flat(theta, z0 / tire.radius_in))
            general = ts.soil_forces(tire, soil, 0.0, theta, dtheta)
            fx, fz = ts.static_forces(tire, soil, theta, dtheta)
            np.testing.assert_allclose([general.drag_lb, general.vertical_lb], [fx, fz], rtol=1e-12)


def test_uncapped_dynamic_forces_add_eqs_12_13(c130_main_tire, sand):
    # Unflattened tire, low speed: no pressure reaches P, so the general forces
    # are the static (8, 9) plus the unlimited dynamic (12, 13) forces.
    theta, dtheta = 0.0, 0.25
    for v in [5.0, 15.0, 30.0]:
        general = ts.soil_forces(c130_main_tire, sand, v, theta, dtheta)
        sx, sz = ts.static_forces(c130_main_tire, sand, theta, dtheta)
        dx, dz = ts.dynamic_forces(c130_main_tire, sand, v, theta, dtheta)
        assert float(general.dtheta1_rad) == 0.0 and float(general.dtheta2_rad) == 0.0
        np.testing.assert_allclose([general.drag_lb, general.vertical_lb], [sx + dx, sz + dz], rtol=1e-12)


def test_general_forces_against_direct_quadrature(rng):
    # Random tire/soil/state/speed across every regime, vs QUADPACK on min(p, P).
    regimes = set()
    for _ in range(60):
        r, b = rng.uniform(15, 30), rng.uniform(8, 22)
        p_i, p_c = rng.uniform(30, 120), rng.uniform(0, 12)
        k_c, k_phi, n = rng.uniform(0, 5), rng.uniform(2, 60), rng.uniform(0.1, 2.0)
        rho, v = rng.uniform(1.5, 4.0), rng.uniform(0, 160)
        tire, soil = ts.Tire(r, b, p_i, p_c), ts.BekkerSoil(k_c, k_phi, n, rho)
        z0 = float(ts.flat_depth_in(tire, soil))
        if z0 > 0.6 * r:
            continue
        if rng.uniform() < 0.3:
            theta, dtheta = 0.0, rng.uniform(0.05, 1.0) * math.acos(1 - z0 / r)
        else:
            theta = rng.uniform(0.01, 0.8)
            dtheta = float(ts.arc_from_flat(theta, z0 / r))
        got = ts.soil_forces(tire, soil, v, theta, dtheta)
        fx, fz, _capped = ref.forces(r, b, p_i, p_c, k_c, k_phi, n, rho, v, theta, dtheta)
        np.testing.assert_allclose([got.drag_lb, got.vertical_lb], [fx, fz], rtol=1e-10)
        regimes.add(
            (theta > 0, bool(got.above_critical), float(got.dtheta1_rad) > 0, float(got.dtheta2_rad) > 0)
        )
    assert len(regimes) >= 4, regimes  # the sample really covers several regimes


def test_forces_on_soft_soils_at_speed_against_quadrature(rng):
    # Small n at high speed: narrow capped zones next to the surface, where dp/dt is infinite.
    # The earlier 16-cell sign grid was off by up to 2e-4 relative here (74 of 20,000 random
    # equilibria off by more than 1e-8, marked OK).
    rows = []
    while len(rows) < 150:
        r, b, p_i, p_c = rng.uniform(15, 30), rng.uniform(8, 22), rng.uniform(30, 120), rng.uniform(0, 12)
        k_c, k_phi, n = rng.uniform(0, 5), rng.uniform(5, 60), rng.uniform(0.05, 0.6)
        rho, v = rng.uniform(1.5, 4.0), rng.uniform(60, 160)
        z0 = ((p_i + p_c) / (k_phi + k_c / b)) ** (1 / n)
        if z0 < 0.6 * r:
            rows.append(
                [r, b, p_i, p_c, k_c, k_phi, n, rho, v, 0.0, rng.uniform(0.5, 1.0) * math.acos(1 - z0 / r)]
            )
    x = np.array(rows).T
    got = ts.soil_forces(ts.Tire(*x[:4]), ts.BekkerSoil(*x[4:8]), x[8], x[9], x[10])
    want = np.array([ref.forces(*row)[:2] for row in rows])
    np.testing.assert_allclose(got.drag_lb, want[:, 0], rtol=1e-10)
    np.testing.assert_allclose(got.vertical_lb, want[:, 1], rtol=1e-10)
    assert int(jnp.sum(got.capped_mid_zone)) > 10  # the sample really holds interior capped zones


def test_force_tangents_match_central_differences(rng):
    # The crossings carry no gradient (Leibniz); the arc's ends do, even when a run next to them is empty.
    r, b, P, k = 16.1, 8.6, 73.75, 27.5
    from tiresoil_jax.model_a._bekker import _soil_forces_scalar

    count = 60
    n = rng.choice([0.5, 1.0, 2.0, 0.0], count)
    n = np.where(rng.uniform(size=count) < 0.5, rng.uniform(0, 2, count), n)
    q = rng.choice([0.0, 1.0], count) * np.where(
        rng.uniform(size=count) < 0.5, rng.uniform(0, 50, count), rng.uniform(0, 1500, count)
    )
    theta = rng.choice([0.0, 1.0], count) * rng.uniform(0.01, 0.6, count)
    x0 = jnp.asarray(np.stack([theta, rng.uniform(0.02, 0.6, count)], axis=1))

    def forces(x, n, q):
        out = _soil_forces_scalar(r, b, P, k, n, q, x[0], x[1])
        return jnp.stack([out.vertical_lb, out.drag_lb])

    jac = jax.jit(jax.vmap(jax.jacfwd(forces)))(x0, n, q)
    f = jax.jit(jax.vmap(forces))
    for i in range(2):
        h = 1e-6 * np.maximum(np.asarray(x0[:, i]), 0.01)
        e = np.zeros((count, 2))
        e[:, i] = h
        fd = (f(x0 + e, n, q) - f(x0 - e, n, q)) / (2 * h[:, None])
        keep = (x0[:, i] > 0) if i == 0 else np.ones(count, bool)  # theta = 0 is the path's edge
        np.testing.assert_allclose(jac[keep, :, i], fd[keep], rtol=1e-6, atol=1e-6 * P * r * b)


def test_middle_capped_zone_unflattened():
    # Unflattened tire at high speed: p rises above P mid-arc, falls below at both ends.
    # (n = 0.5, k = 33, 80 % of the flattening arc, 100 kt: found by scanning p(t).)
    tire = ts.Tire(28.0, 20.0, 60.0, 6.0)
    soil = ts.BekkerSoil(0.0, 33.0, 0.5, 3.1)
    z0 = (66.0 / 33.0) ** 2
    theta, dtheta = 0.0, 0.8 * math.acos(1 - z0 / 28.0)
    v = 100.0
    got = ts.soil_forces(tire, soil, v, theta, dtheta)
    fx, fz, _ = ref.forces(28.0, 20.0, 60.0, 6.0, 0.0, 33.0, 0.5, 3.1, v, theta, dtheta)
    assert bool(got.capped_mid_zone)
    assert float(got.dtheta1_rad) == 0.0 and float(got.dtheta2_rad) == 0.0
    np.testing.assert_allclose([got.drag_lb, got.vertical_lb], [fx, fz], rtol=1e-10)


def test_critical_speed_separates_regimes_and_forces_are_continuous(c130_main_tire, sand):
    theta, dtheta = _flattened_state(c130_main_tire, sand, 0.3)
    v_cr = float(ts.critical_speed_kt(c130_main_tire, sand, theta, dtheta))
    assert 30.0 < v_cr < 300.0
    below = ts.soil_forces(c130_main_tire, sand, v_cr * (1 - 1e-6), theta, dtheta)
    above = ts.soil_forces(c130_main_tire, sand, v_cr * (1 + 1e-6), theta, dtheta)
    assert not bool(below.above_critical) and bool(above.above_critical)
    np.testing.assert_allclose(below.drag_lb, above.drag_lb, rtol=1e-8)
    np.testing.assert_allclose(below.vertical_lb, above.vertical_lb, rtol=1e-8)
    # An unflattened tire never becomes fully capped.
    assert math.isinf(float(ts.critical_speed_kt(c130_main_tire, sand, 0.0, 0.2)))


def _vcr_states(rng, m):
    """Random flattened states (tire, soil, theta, dtheta): on the equilibrium path (many just
    flattened, theta down to 1e-8) and off it (a shorter arc than the path's)."""
    from tiresoil_jax.model_a import _equilibrium

    rows = []
    while len(rows) < m:
        r, b, p_i, p_c = rng.uniform(15, 30), rng.uniform(8, 22), rng.uniform(30, 120), rng.uniform(0, 12)
        n = rng.choice([rng.uniform(0.05, 2.0), rng.uniform(0.9, 1.1), rng.uniform(1.8, 2.0)])
        k_c, z0 = rng.uniform(0, 5), rng.uniform(0.5, 5.0)
        k_phi = max((p_i + p_c) / z0**n - k_c / b, 1.0)
        tire, soil = ts.Tire(r, b, p_i, p_c), ts.BekkerSoil(k_c, k_phi, n, 2.5)
        path = _equilibrium._tire_path(tire, soil)
        x = float(path.x_max) * rng.uniform() ** rng.choice([1, 6, 20])
        theta, dtheta = (float(v) for v in _equilibrium._path_state(jnp.asarray(x), path))
        if rng.uniform() < 0.3:
            dtheta *= rng.uniform(0.3, 1.0)
        if theta > 1e-8 and dtheta > 1e-6:
            rows.append((tire, soil, theta, dtheta))
    return rows


def test_critical_speed_against_dense_maximisation(rng):
    # V_cr is the maximum over the arc of (P - k Z^n) / sin^2 t. A just-flattened tire peaks far
    # inside the first cell of a 32-cell grid, and for n just above 1 the peak near the surface is
    # sharp: the kernel's three grids and their Newton refinements against 10,000 samples + Brent.
    rows = _vcr_states(rng, 300)

    def column(i, field):
        return jnp.asarray([getattr(row[i], field) for row in rows])

    tire = ts.Tire(*(column(0, f) for f in ("radius_in", "width_in", "inflation_psi", "carcass_psi")))
    soil = ts.BekkerSoil(*(column(1, f) for f in ("k_c", "k_phi", "n", "density_slug_ft3")))
    theta, dtheta = (jnp.asarray([row[i] for row in rows]) for i in (2, 3))
    got = np.asarray(ts.critical_speed_kt(tire, soil, theta, dtheta))
    want = []
    for t, s, th, dth in rows:
        q = ref.critical_q(
            t.radius_in, t.inflation_psi + t.carcass_psi, s.k_phi + s.k_c / t.width_in, s.n, th, dth
        )
        want.append(math.sqrt(288.0 * q / s.density_slug_ft3) / ref.KT)
    np.testing.assert_allclose(got, want, rtol=1e-8)


def test_critical_speed_is_zero_when_the_arc_is_capped_at_rest():
    # n = 0 on a soil with k > P: the static pressure k exceeds P everywhere, the tire flattens at
    # once (no front arc): capped from rest, V_cr = 0 (was NaN, the root of a negative q, in 1,860
    # of 100,000 random equilibria over the documented ranges, all marked OK).
    tire, soil = ts.Tire(28.0, 20.0, 60.0, 6.0), ts.BekkerSoil(0.0, 100.0, 0.0, 3.0)
    assert float(ts.critical_speed_kt(tire, soil, 0.3, 0.0)) == 0.0
    eq = ts.tire_equilibrium(tire, soil, 2e4, 40.0)
    assert bool(eq.flattened) and float(eq.dtheta_rad) == 0.0 and float(eq.critical_speed_kt) == 0.0


def test_critical_speed_gradients_match_central_differences():
    # The maximiser carries no gradient (envelope theorem); the flat and the surface, when they
    # are the maximum, move with theta and with a.
    states = [
        (
            ts.Tire(24.0, 16.0, 100.0, 6.0),
            ts.BekkerSoil(1.0, 18.0, 1.93, 2.5),
            3.7e-5,
            0.47,
        ),  # just flattened
        (ts.Tire(28.0, 20.0, 60.0, 6.0), ts.BekkerSoil(1.0, 33.0, 1.0, 3.1), 0.3, 0.25),  # mid-arc
        (ts.Tire(28.0, 20.0, 60.0, 6.0), ts.BekkerSoil(1.0, 33.0, 1.0, 3.1), 0.3, 0.08),  # off the path
        (ts.Tire(20.0, 12.0, 80.0, 5.0), ts.BekkerSoil(2.0, 40.0, 0.4, 2.8), 0.2, 0.3),  # n < 1
    ]
    for tire, soil, theta, dtheta in states:
        x0 = np.array([theta, dtheta, soil.k_phi, soil.n, tire.inflation_psi])

        def vcr(x, tire=tire, soil=soil):
            t = ts.replace(tire, inflation_psi=x[4])
            s = ts.replace(soil, k_phi=x[2], n=x[3])
            return ts.critical_speed_kt(t, s, x[0], x[1])

        jac = np.asarray(jax.jacfwd(vcr)(jnp.asarray(x0)))
        for j in range(5):
            fd = central_difference(vcr, x0, j, 1e-6 * abs(x0[j]))
            np.testing.assert_allclose(
                jac[j], fd, rtol=1e-5, atol=1e-9 * float(vcr(jnp.asarray(x0))) / abs(x0[j])
            )


def test_forces_continuous_in_speed_and_state(c130_main_tire, sand):
    # Dense sweeps: no jump larger than what the local slope explains.
    speeds = jnp.linspace(0.0, 200.0, 4001)
    theta, dtheta = _flattened_state(c130_main_tire, sand, 0.25)
    f = ts.soil_forces(c130_main_tire, sand, speeds, theta, dtheta)
    for x in (f.drag_lb, f.vertical_lb):
        d = np.abs(np.diff(np.asarray(x)))
        assert d.max() < 5 * np.median(d[d > 0]) + 1e-9
    # Across the flattening point along the equilibrium path.
    z0 = 2.0
    s_flat = math.acos(1 - z0 / 28.0)
    eps = 1e-9
    before = ts.soil_forces(c130_main_tire, sand, 60.0, 0.0, s_flat - eps)
    after = ts.soil_forces(c130_main_tire, sand, 60.0, eps, float(ts.arc_from_flat(eps, z0 / 28.0)))
    np.testing.assert_allclose(before.vertical_lb, after.vertical_lb, rtol=1e-6)
    np.testing.assert_allclose(before.drag_lb, after.drag_lb, rtol=1e-6)


def test_cap_crossings_are_roots_on_random_soils_including_small_n(rng):
    # Every crossing the force kernel locates is a root of f = p - P (to round-off), for random
    # soils with n over all of [0, 2] (small n: the power law is nearly a step near the surface,
    # where a Newton iteration in w left crossings unconverged) and speeds up to far above V_cr.
    from tiresoil_jax.model_a import _bekker

    m = 20_000
    r, P = rng.uniform(10, 30, m), rng.uniform(20, 150, m)
    n = np.where(rng.random(m) < 0.3, rng.uniform(0, 0.05, m), rng.uniform(0, 2, m))
    k = P / rng.uniform(0.01, 10, m) ** np.maximum(n, 0.05) * rng.uniform(0.2, 3, m)
    q = np.where(rng.random(m) < 0.2, 0.0, 10 ** rng.uniform(-2, 3, m))
    theta = np.where(rng.random(m) < 0.3, 0.0, rng.uniform(0, 1.0, m))
    a = theta + 10 ** rng.uniform(-6, 0, m) * (np.pi / 2 - theta)
    A, ca, sa2, wm = k * r**n, np.cos(a), np.sin(a) ** 2, np.cos(theta) - np.cos(a)

    def crossings(*args):
        w, f, _ = _bekker._cap_crossings(*args)
        return w, f(w)

    args = tuple(jnp.asarray(x) for x in (A, n, q, P, ca, sa2, wm))
    w, f_w = (np.asarray(x) for x in jax.jit(jax.vmap(crossings))(*args))
    assert np.all((w >= 0) & (w <= wm[:, None])) and np.all(np.diff(w, axis=1) >= 0)
    assert np.all(np.abs(f_w) < np.inf)

    # Each of the four runs between 0, w1, w2, w3, w_m has one sign of f = p - P: checked on a grid
    # that is geometric near the surface (where small-n crossings sit; runs below 1e-277 w_m, the
    # kernel's floor, are the surface itself) and linear below it.
    def f(x):
        return (
            A[:, None] * x ** n[:, None]
            + q[:, None] * (sa2[:, None] - x * (x + 2 * ca[:, None]))
            - P[:, None]
        )

    grid = wm[:, None] * np.concatenate([np.geomspace(1e-250, 1e-3, 300), np.linspace(1e-3, 1, 200)])
    knots = np.concatenate([np.zeros((m, 1)), w, wm[:, None]], axis=1)
    f_grid = f(grid)
    checked = 0
    for j in range(4):
        lo, hi = knots[:, j : j + 1], knots[:, j + 1 : j + 2]
        run_sign = np.sign(f(0.5 * (lo + hi)))
        strictly = (grid > lo * (1 + 1e-9)) & (grid < hi * (1 - 1e-9)) & (np.abs(f_grid) > 1e-9 * P[:, None])
        bad = strictly & (np.sign(f_grid) != run_sign)
        assert not bad.any(), f"run {j}: f changes sign inside in {bad.any(axis=1).sum()} states"
        checked += strictly.sum()
    assert checked > 100 * m


def test_cap_crossings_converge_within_the_fixed_steps_on_equilibrium_paths(monkeypatch):
    # Under vmap the crossings' straggler loop runs until the slowest lane of a block converges, so
    # every crossing of the states an equilibrium solve evaluates (the flattening point, the path's
    # end, the root) must converge within the fixed steps and the one that measures them, plus one
    # (at most one pass of the loop). With Newton in log w wherever d phi / ds > 0 and a linear
    # model in w, crossings next to an extremum of f took up to 16 steps: the log step from the
    # secant start, on the far side of the root where phi is nearly flat, landed far short.
    from benchmarks.cases import random_tire_cases
    from tiresoil_jax.model_a import _bekker, _equilibrium

    cases = jnp.asarray(random_tire_cases(20_000))
    tire = ts.Tire(cases[:, 2], cases[:, 3], cases[:, 4], cases[:, 5])
    leaves = _equilibrium._leaves(tire, ts.BekkerSoil(*cases[:, 6:].T), cases[:, 0], cases[:, 1])
    path, q, load_pos, _, _ = jax.jit(lambda leaves: jax.vmap(_equilibrium._setup_scalar)(*leaves))(leaves)
    x_root = jax.jit(_equilibrium._solve_lanes)(path, q, load_pos)[0]
    seen = {}
    steps = 12

    def counted_roots(parts, lo, hi, w0, sign_lo, active):
        carry, sizes = (w0, lo, hi, sign_lo, hi, jnp.full_like(w0, jnp.inf)), []
        for _ in range(steps):
            carry, size = _bekker._crossing_step(parts, carry)
            sizes.append(size)
        seen["sizes"], seen["active"] = jnp.stack(sizes), active
        return jnp.where(active, carry[0], hi)

    monkeypatch.setattr(_bekker, "_crossing_roots", counted_roots)

    def step_sizes(path, q, x):
        theta, dtheta = _equilibrium._path_state(x, path)
        _bekker._soil_forces_scalar(path.r, path.b, path.P, path.k, path.n, q, theta, dtheta)
        return seen["sizes"], seen["active"]

    xtol = _bekker._LOG_XTOL
    allowed = _bekker._FIXED_STEPS + 2  # steps after which every later one is below the tolerance
    active_seen = 0
    for x in (x_root, _equilibrium._end_point(path), path.x_max):
        sizes, active = (np.asarray(v) for v in jax.jit(jax.vmap(step_sizes))(path, q, x))
        late = (sizes[:, allowed:, :] > xtol).any(axis=1) & active
        assert not late.any(), f"{late.sum()} crossings need more than {allowed} steps"
        active_seen += active.sum()
    assert active_seen > 20_000  # the three sets hold 28,300 crossings


def test_slope_roots_are_the_extrema_of_the_excess_on_random_states(rng):
    # The critical points of f = p - P (roots of f') split the arc into monotone pieces; they are
    # found by fixed Newton steps in log w. Against 200 bisections of the sign of f' in log w, on
    # states with n over [0, 2] (small n and n = 1 often), q over five decades, every arc.
    from tiresoil_jax.model_a import _bekker

    m = 100_000
    n = np.where(rng.random(m) < 0.3, rng.uniform(0, 0.05, m), rng.uniform(0, 2, m))
    n = np.where(rng.random(m) < 0.1, 1.0, n)
    A, q = 10 ** rng.uniform(-1, 4, m), 10 ** rng.uniform(-2, 3, m)
    a = rng.uniform(1e-6, np.pi / 2, m)
    theta = a * rng.uniform(0, 1, m) * (rng.random(m) < 0.7)
    ca, wm = np.cos(a), np.maximum(np.cos(theta) - np.cos(a), 1e-300)
    between = (n > 1) & (n < 2)
    w_h = np.clip(
        np.where(between, ca * (n - 1) / np.where(between, 2 - n, 1), np.where(n >= 2, wm, 0)), 0, wm
    )
    args = tuple(jnp.asarray(x) for x in (A, n, q, ca, w_h, wm))
    s = np.asarray(jax.jit(jax.vmap(_bekker._slope_roots))(*args))

    C = np.log(n * A / (2 * q))

    def g(s):  # the sign of f' at w = e^s
        return C + (n - 1) * s - np.log(np.exp(s) + ca)

    def f_slope(w):
        return n * A * w ** (n - 1) - 2 * q * (w + ca)

    def bisect(lo, hi, rising):
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            left = (g(mid) < 0) if rising else (g(mid) > 0)
            lo, hi = np.where(left, mid, lo), np.where(left, hi, mid)
        return 0.5 * (lo + hi)

    with np.errstate(all="ignore"):
        log_wh = np.log(np.maximum(w_h, 1e-300))
        rises = between & (f_slope(w_h) > 0)  # f' < 0 at w = 0+ for 1 < n < 2
        slope_top = np.where(
            n < 1, np.where(n > 0, np.inf, -1.0), np.where(n == 1, A - 2 * q * ca, f_slope(w_h))
        )
        falls = (slope_top > 0) & (f_slope(wm) < 0)
        truth = np.stack(
            [
                bisect(np.full(m, -745.0), log_wh, True),
                bisect(np.where(w_h > 0, log_wh, -745.0), np.log(wm), False),
            ],
            1,
        )
    checked = 0
    for j, active in enumerate((rises, falls)):
        inside = active & (truth[:, j] > -700)  # roots below the float range are the surface itself
        rel = np.abs(np.exp(s[inside, j]) - np.exp(truth[inside, j])) / np.exp(truth[inside, j])
        assert rel.max() < 1e-10, (j, rel.max())
        assert np.all(np.exp(s[active & ~inside, j]) < 1e-290)
        checked += inside.sum()
    assert checked > 40_000  # the sample really holds both kinds of extremum


def test_forces_where_the_excess_peaks_deep_in_the_arc():
    # An unflattened tire at 128 kt on a soil with n = 0.32: f = p - P rises steeply from the
    # surface, peaks a fifth of the way down and falls below 0 again before the bottom. Newton in w
    # on f' crawled from the surface and stopped at a tenth of the peak's depth, so the runs were
    # split wrongly: F_z jumped by 6 % between two arcs 1e-11 rad apart (an equilibrium of 100,000
    # random ones came back NOT_CONVERGED after 32 evaluations).
    r, b, p_i, p_c = 24.52001, 11.480950, 88.85883, 1.343726
    k_c, k_phi, n, rho, v = 0.5391508, 54.25766, 0.3159559, 1.935019, 127.8110
    tire, soil = ts.Tire(r, b, p_i, p_c), ts.BekkerSoil(k_c, k_phi, n, rho)
    dtheta = np.array([0.4896770428797457, 0.48967704289098934, 0.3, 0.45, 0.6])
    got = ts.soil_forces(tire, soil, v, 0.0, dtheta)
    want = np.array([ref.forces(r, b, p_i, p_c, k_c, k_phi, n, rho, v, 0.0, d)[:2] for d in dtheta])
    np.testing.assert_allclose(got.drag_lb, want[:, 0], rtol=1e-10)
    np.testing.assert_allclose(got.vertical_lb, want[:, 1], rtol=1e-10)
    eq = ts.tire_equilibrium(tire, soil, 11302.692048335042, v)
    np.testing.assert_allclose(eq.vertical_lb, 11302.692048335042, rtol=1e-12)


def test_force_tangent_keeps_the_surface_layer_of_small_n():
    # n = 0.05 on a stiff soil: k Z^n rises from 0 to nearly P within 6e-18 of the surface, so the
    # open run there is empty in floating point, yet it moves with the arc. Its share of the
    # tangent, k Z^n cos a da at the crossing, was dropped: d F_z / d theta came out 0.54x the
    # central difference, Newton converged only linearly and the equilibrium ended NOT_CONVERGED.
    from tiresoil_jax.model_a._bekker import _soil_forces_scalar

    r, b, P, k, n, q = (
        31.440840772287945,
        11.843917071356408,
        150.8829410835,
        880.6301892727943,
        0.0512670856,
        258.9,
    )
    theta = 0.22967020475523856

    def fz(t, d):
        args = (jnp.asarray(x) for x in (r, b, P, k, n, q, t, d))
        return _soil_forces_scalar(*args).vertical_lb

    for dtheta in (1e-16, 1e-8):
        jvp = float(jax.grad(fz)(theta, dtheta))
        fd = (float(fz(theta + 1e-7, dtheta)) - float(fz(theta - 1e-7, dtheta))) / 2e-7
        np.testing.assert_allclose(jvp, fd, rtol=1e-6)


def test_force_tangents_for_small_n_on_stiff_soils():
    # n < 0.2 and k > P: the open run at the surface is thinner than the angles resolve (1e-21 in
    # depth on the first case, against 1e-16 from the angles), and its tangent scales as the nodes'
    # depth^n: d F_z / d dtheta was 11 % high on that case, and off by more than 1e-4 in 4 % of
    # random states with n < 0.1 (up to 120 %). Blocks below 2^16 ulps now take the thin form.
    from tiresoil_jax.model_a._bekker import _soil_forces_scalar

    r, b, P = 20.0, 12.0, 80.0
    rng = np.random.default_rng(5)
    count = 3000
    n = np.where(rng.random(count) < 0.1, 0.0, rng.uniform(0.0, 0.2, count))
    k = P / rng.uniform(0.2, 5.0, count) ** np.maximum(n, 0.05) * rng.uniform(0.5, 2, count)
    q = np.where(rng.random(count) < 0.3, 0.0, rng.uniform(1, 300, count))
    x0 = np.stack([rng.uniform(0.01, 0.6, count), rng.uniform(0.02, 0.6, count)], axis=1)
    # The measured case first.
    n[0], k[0], q[0], x0[0] = (
        0.010730140919329724,
        114.77415463806066,
        15.600060472933905,
        (0.5416449, 0.3423957),
    )
    n, k, q, x0 = (jnp.asarray(v) for v in (n, k, q, x0))

    def forces(x, n, k, q):
        out = _soil_forces_scalar(r, b, P, k, n, q, x[0], x[1])
        return jnp.stack([out.vertical_lb, out.drag_lb])

    jac = np.asarray(jax.jit(jax.vmap(jax.jacfwd(forces)))(x0, n, k, q))
    # All capped but a film at the surface: d F_z / d dtheta = P r b cos a.
    np.testing.assert_allclose(jac[0, 0, 1], P * r * b * np.cos(float(x0[0].sum())), rtol=1e-6)
    f = jax.jit(jax.vmap(forces))
    for i in range(2):
        e = np.zeros((count, 2))
        e[:, i] = 1e-7
        fd = np.asarray(f(x0 + e, n, k, q) - f(x0 - e, n, k, q)) / 2e-7
        np.testing.assert_allclose(jac[:, :, i], fd, rtol=1e-5, atol=1e-6 * P * r * b)


def test_zone_angle_tangents_match_central_differences(rng):
    # The capped zones' angles move with the cap crossings: their tangents carry the crossing's
    # implicit-function-theorem derivative (the forces need none, the zones do).
    from tiresoil_jax.model_a._bekker import _soil_forces_scalar

    r, b, P, k = 16.1, 8.6, 73.75, 27.5
    count = 80
    n = rng.uniform(0.2, 2.0, count)
    q = rng.uniform(5, 400, count)
    x0 = jnp.asarray(np.stack([rng.uniform(0.05, 0.6, count), rng.uniform(0.05, 0.6, count)], axis=1))

    def zones(x, n, q):
        out = _soil_forces_scalar(r, b, P, k, n, q, x[0], x[1])
        return jnp.stack([out.dtheta1_rad, out.dtheta2_rad])

    jac = np.asarray(jax.jit(jax.vmap(jax.jacfwd(zones)))(x0, n, q))
    f = jax.jit(jax.vmap(zones))
    moving = 0
    for i in range(2):
        h = 1e-7
        e = np.zeros((count, 2))
        e[:, i] = h
        hi, lo, mid = (np.asarray(f(x0 + s * e, n, q)) for s in (1, -1, 0))
        fd = (hi - lo) / (2 * h)
        # Away from a regime change (a zone appearing or vanishing within +-h), the derivative is smooth.
        smooth = (np.abs(hi - 2 * mid + lo) < 1e-9) & (mid > 1e-6)
        np.testing.assert_allclose(jac[:, :, i][smooth], fd[smooth], rtol=1e-5, atol=1e-7)
        moving += int(np.sum(smooth & (np.abs(fd) > 0.05)))
    assert moving > 40  # zones whose angles really move with the state, not only with the arc's ends

"""Model B force tables for the ground roll (tiresoil_jax.model_b._soiltable) and Model B inside the ground roll."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import tiresoil_jax as ts
from tiresoil_jax._core.status import Status
from tiresoil_jax.model_b._soiltable import (
    SPEED_RATIO_NODES,
    ForceTable,
    GearTables,
    force_table,
    hermite_weights,
    table_at,
    table_forces,
)
from tiresoil_jax.model_b._strength import soil_from_cbr


def test_hermite_weights_reproduce_quadratics_and_are_local():
    nodes = jnp.array([0.0, 0.3, 0.5, 1.1, 1.6, 2.0, 3.2])
    f = lambda x: 2.0 - 1.5 * x + 0.7 * x**2
    for x in np.linspace(0.0, 3.2, 37):
        w = hermite_weights(nodes, jnp.asarray(x))
        assert float(jnp.sum(w)) == pytest.approx(1.0, abs=1e-13)
        assert float(w @ f(nodes)) == pytest.approx(f(x), abs=1e-12)
        assert int(jnp.sum(w != 0)) <= 4
    # a cubic is not reproduced (the slopes are quadratic-exact): the test can fail
    g = lambda x: x**3
    w = hermite_weights(nodes, jnp.asarray(2.6))
    assert abs(float(w @ g(nodes)) - 2.6**3) > 1e-3
    # continuity across a node
    a, b = (hermite_weights(nodes, jnp.asarray(1.1 + s)) @ g(nodes) for s in (-1e-9, 1e-9))
    assert float(a) == pytest.approx(float(b), abs=1e-7)


@pytest.fixture(scope="module")
def main_tire():
    return ts.aircraft_spring_tires(ts.load_aircraft("c130e_reference"))[1]


def test_pressure_area_tire_fit(main_tire):
    tire, report = ts.pressure_area_tire(28.0, 20.0, 75.0)
    # the fit is within 10 % over the working range (deflection >= 25 % of the width)
    work = report["deflection_in"] >= 5.0
    assert np.max(np.abs(report["model_lb"][work] / report["target_lb"][work] - 1)) < 0.10
    # every spring stiffens or stays linear up to the largest deflection fitted
    assert float(tire.q2_lb_in2) >= -float(tire.q1_lb_in) / (2 * 7.0) - 1e-9
    # Smiley-Horne scaling with (p + 0.08 p_rated)
    assert float(tire.at_inflation(40.0).q1_lb_in) == pytest.approx(float(tire.q1_lb_in) * 46 / 81)


@pytest.fixture(scope="module")
def cbr4_table(main_tire):
    soil = soil_from_cbr(4.0)
    return soil, force_table(
        main_tire, soil, load_range_lb=(8000.0, 36000.0), inflation_psi=[70.0], load_nodes=5
    )


def test_table_matches_direct_solves_along_speed(main_tire, cbr4_table):
    """Between the speed nodes the table is within 1 % of the contact solve (at a load node)."""
    soil, table = cbr4_table
    assert float(table.bad.sum()) == 0
    load = float(np.exp(table.log_load_nodes[2]))
    vs = float(soil.shear_wave_speed_kt)
    r = np.linspace(0.06, 2.8, 41)
    d, s, inside = jax.vmap(table_forces, in_axes=(None, None, 0, None))(
        table, load, jnp.asarray(r * vs), 70.0
    )
    c = ts.rolling_contact(main_tire.at_inflation(70.0), soil, load, jnp.asarray(r * vs))
    assert bool(jnp.all(inside))
    np.testing.assert_allclose(np.asarray(d), np.asarray(c.drag_lb), rtol=0.01)
    np.testing.assert_allclose(np.asarray(s), np.asarray(c.sinkage_in), rtol=0.03, atol=0.01)
    # out of the table: above the load grid or at another inflation
    assert not bool(table_forces(table, 40000.0, 50.0, 70.0)[2])
    assert not bool(table_forces(table, 20000.0, 50.0, 80.0)[2])


def _random_table(seed=0):
    """A table of the default grid's shape (27 speeds x 7 loads, 5 inflations) with random values and
    about 4 % failed nodes: ``table_at`` is interpolation algebra, so it must hold for any values."""
    rng = np.random.default_rng(seed)
    shape = (SPEED_RATIO_NODES.size, 7, 5)
    log_loads = np.log(1000.0) + np.log(40.0) * np.sort(rng.uniform(0.0, 1.0, 7))
    return ForceTable(
        shear_wave_speed_kt=jnp.asarray(180.0),
        speed_ratio_nodes=jnp.asarray(SPEED_RATIO_NODES),
        log_load_nodes=jnp.asarray(log_loads),
        inflation_nodes_psi=jnp.linspace(40.0, 100.0, 5),
        drag_ratio=jnp.asarray(rng.uniform(0.02, 0.3, shape)),
        sinkage_in=jnp.asarray(rng.uniform(0.5, 6.0, shape)),
        bad=jnp.asarray((rng.uniform(size=shape) < 0.04).astype(float)),
    )


def test_table_at_one_speed_and_inflation_is_the_full_table_there():
    """table_forces on table_at(table, speed, inflation) = table_forces on the table: values to
    rounding, the inside flags exactly (failed corners, inflation out of range), and gradients."""
    table = _random_table()
    rng = np.random.default_rng(1)
    n = 4000
    load = jnp.asarray(np.exp(rng.uniform(np.log(500.0), np.log(45000.0), n)))  # below and above the nodes
    speed = jnp.asarray(rng.uniform(0.0, 600.0, n))  # ratios 0 to 3.3: clamped at both ends
    inflation = jnp.asarray(rng.uniform(35.0, 105.0, n))  # some outside [40, 100]
    inflation = inflation.at[:7].set(jnp.array([40.0, 100.0, 55.0, 70.0, 85.0, 40.0 - 1e-12, 100.0 + 1e-12]))

    def full(t, load, speed, inflation):
        return table_forces(t, load, speed, inflation)

    def reduced(t, load, speed, inflation):
        at = table_at(table_at(t, inflation_psi=inflation), speed_kt=speed)
        return table_forces(at, load, speed, inflation)

    a = jax.jit(jax.vmap(full, in_axes=(None, 0, 0, 0)))(table, load, speed, inflation)
    b = jax.jit(jax.vmap(reduced, in_axes=(None, 0, 0, 0)))(table, load, speed, inflation)
    inside_a, inside_b = np.asarray(a[2]), np.asarray(b[2])
    np.testing.assert_array_equal(inside_a, inside_b)
    # both kinds of flag are exercised, and most cases are inside
    out_of_range = (np.asarray(inflation) < 40.0) | (np.asarray(inflation) > 100.0)
    assert out_of_range.any() and (~inside_a & ~out_of_range & (np.asarray(load) < 40000.0)).any()
    assert inside_a.mean() > 0.5

    # (random node values make the cubic cancel: a rounding floor of the values' scale)
    def close(y, x, rtol=1e-13):
        x, y = np.asarray(x), np.asarray(y)
        np.testing.assert_allclose(y, x, rtol=rtol, atol=rtol * np.max(np.abs(x)))

    for x, y in zip(a[:2], b[:2], strict=True):
        close(y, x)
    # the speed alone (the gear's per-stage contraction), in either order of the two
    c = jax.jit(
        jax.vmap(lambda t, l_, v, p: table_forces(table_at(t, speed_kt=v), l_, v, p), in_axes=(None, 0, 0, 0))
    )(table, load, speed, inflation)
    np.testing.assert_array_equal(np.asarray(c[2]), inside_a)
    close(c[0], a[0])

    # gradients in load, speed and inflation (the optimal-inflation search differentiates the last)
    def grads(fn):
        g = jax.vmap(jax.grad(lambda *x: fn(table, *x)[0], argnums=(0, 1, 2)))
        return jax.jit(g)(load[:400], speed[:400], inflation[:400])

    for x, y in zip(grads(full), grads(reduced), strict=True):
        close(y, x, rtol=1e-12)


def _small_tables(ac, soil):
    nose_t, main_t = ts.aircraft_spring_tires(ac)
    kw = {"inflation_psi": [70.0], "load_nodes": 3, "speed_ratio_nodes": np.array([0.05, 0.5, 1.0, 1.6, 3.0])}
    nose = force_table(nose_t, soil, load_range_lb=(1000.0, 12000.0), **kw)
    main = force_table(main_t, soil, load_range_lb=(10000.0, 36000.0), **kw)
    return jax.tree_util.tree_map(lambda v: v[None], GearTables(nose, main))


def test_model_b_ground_roll_gradient_in_soil_modulus():
    """d(takeoff distance)/d(log E) through the force tables agrees with central differences."""
    ac = ts.load_aircraft("c130e_reference")
    base = soil_from_cbr(5.0)

    def distance(log_e):
        soil = ts.replace(base, E_psi=jnp.exp(log_e), E2_psi=jnp.exp(log_e))
        out = ts.takeoff_ground_roll(
            ac, _small_tables(ac, soil), 120000.0, 0.0, 95.0, 70.0, on_error="status"
        )
        return out.distance_ft

    distance = jax.jit(distance)
    x0 = jnp.log(base.E_psi)
    d0 = distance(x0)
    assert np.isfinite(float(d0))
    # forward mode: one tangent through the table's contact solves (IFT) and the ground roll
    _, g = jax.jvp(distance, (x0,), (jnp.ones_like(x0),))
    h = 1e-3
    fd = (distance(x0 + h) - distance(x0 - h)) / (2 * h)
    assert float(g) < 0  # a stiffer soil sinks less and drags less
    assert float(g) == pytest.approx(float(fd), rel=2e-3)


def test_model_b_ground_roll_statuses_and_monotone_in_weight():
    ac = ts.load_aircraft("c130e_reference")
    tables = _small_tables(ac, soil_from_cbr(5.0))
    w = jnp.array([105000.0, 115000.0, 125000.0])
    out = ts.takeoff_ground_roll(ac, tables, w, 0.0, 95.0 * jnp.sqrt(w / 120000.0), 70.0, on_error="status")
    assert np.all(np.asarray(out.status) == 0)
    assert np.all(np.diff(np.asarray(out.distance_ft)) > 0)
    hard = ts.takeoff_ground_roll(ac, None, w, 0.0, 95.0 * jnp.sqrt(w / 120000.0), 70.0)
    assert np.all(
        np.asarray(out.distance_ft) > np.asarray(hard.distance_ft)
    )  # soil drag lengthens the takeoff
    # an inflation outside the table's nodes is a status, and an eager error names the table
    bad = ts.takeoff_ground_roll(ac, tables, 110000.0, 0.0, 90.0, 90.0, on_error="status")
    assert int(bad.status) == Status.OUT_OF_TABLE and np.isnan(float(bad.distance_ft))
    with pytest.raises(ValueError, match="force tables"):
        ts.takeoff_ground_roll(ac, tables, 110000.0, 0.0, 90.0, 90.0)


def test_spring_tires_first_made_under_jit_are_cached_without_tracers():
    """aircraft_spring_tires is cached; a first call inside a trace must not leave a tracer in the cache."""
    from tiresoil_jax.model_b._soiltable import _spring_tires

    _spring_tires.cache_clear()
    ac = ts.load_aircraft("c130e_reference")
    jax.jit(lambda x: ts.aircraft_spring_tires(ac)[1].spring_x_in * x)(1.0)
    leaves = jax.tree_util.tree_leaves(ts.aircraft_spring_tires(ac))
    assert not any(isinstance(v, jax.core.Tracer) for v in leaves)


def test_table_nodes_are_the_contact_solves_failing_nodes_included(main_tire):
    """The table's batched solve (every node 8 steps, the unfinished finished in a small buffer)
    gives each node the contact solve it gets alone, with the table's step limits; loads up to an
    overloaded tire on CBR 2, so that failing nodes (the stragglers) are in the batch."""
    from tiresoil_jax.model_b._contact import _contact_with_kernels, _newton_lanes, contact_kernels
    from tiresoil_jax.model_b._soiltable import _TABLE_STEPS

    soil = soil_from_cbr(2.0)
    ratios = np.array([0.05, 0.3, 0.9, 1.2, 2.0])
    table = force_table(
        main_tire,
        soil,
        load_range_lb=(6000.0, 90000.0),
        inflation_psi=[50.0, 90.0],
        load_nodes=5,
        speed_ratio_nodes=ratios,
    )
    vs = float(soil.shear_wave_speed_kt)
    loads = np.exp(np.asarray(table.log_load_nodes))

    @jax.jit
    @jax.vmap
    def alone(speed, load, inflation):
        # each node a batch of its own (no first steps, a buffer of one): its own Newton loop
        tire = main_tire.at_inflation(inflation)
        kernels = contact_kernels(main_tire, soil, speed)
        lane = jax.tree_util.tree_map(lambda v: jnp.asarray(v)[None], (tire, kernels, load))
        solved = _newton_lanes(lane, True, max_steps=_TABLE_STEPS, stall_limit=3, first_steps=0, buffer=1)
        solved = jax.tree_util.tree_map(lambda v: v[0], solved)
        c = _contact_with_kernels(tire, kernels, load, jnp.asarray(True), True, False, solved)
        return c.drag_lb / load, c.sinkage_in, (c.status != 0) | c.footprint_truncated

    s, l_, p = (a.reshape(-1) for a in np.meshgrid(ratios * vs, loads, [50.0, 90.0], indexing="ij"))
    ratio, sink, bad = (np.asarray(v).reshape(table.bad.shape) for v in alone(s, l_, p))
    np.testing.assert_array_equal(np.asarray(table.bad) > 0, bad)
    assert 0 < bad.sum() < bad.size / 2
    good = ~bad
    np.testing.assert_allclose(np.asarray(table.drag_ratio)[good], ratio[good], rtol=1e-13)
    np.testing.assert_allclose(np.asarray(table.sinkage_in)[good], sink[good], rtol=1e-13)

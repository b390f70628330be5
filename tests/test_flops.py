"""Executed-work counting with loop trip counts (benchmarks/flops.py), on programs with known counts."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from benchmarks.flops import executed_costs, executed_primitives


def test_while_loop_counts_every_trip_where_xla_counts_one():
    def f(x, n):
        return jax.lax.fori_loop(0, n, lambda i, y: y * 2.0 + 1.0, x)

    x = jnp.ones(1000)
    got = executed_costs(f, x, jnp.asarray(10))
    # 10 trips x (mul + add on 1000) + 11 loop tests + 10 counter increments
    assert got["while_trips"] == 10
    assert got["executed_flops"] == 10 * 2000 + 11 + 10
    xla = jax.jit(f).lower(x, 10).compile().cost_analysis()
    xla = xla[0] if isinstance(xla, list) else xla
    assert xla["flops"] < 0.2 * got["executed_flops"]  # XLA: the body once


def test_vmapped_while_runs_until_the_slowest_lane_and_keeps_finished_lanes():
    f = jax.vmap(lambda x: jax.lax.while_loop(lambda y: y < 10.0, lambda y: y * 2.0, x))
    x = jnp.array([1.0, 2.0, 3.0])
    got = executed_costs(f, x)
    assert got["while_trips"] == 4  # lane 1.0 needs 4 doublings
    # 5 predicate evaluations and 4 bodies (mul + lane select) on 3 lanes
    assert got["executed_flops"] == 5 * 3 + 4 * (3 + 3)
    np.testing.assert_array_equal(f(x), [16.0, 16.0, 12.0])


def test_nested_loops_matmul_and_transcendentals():
    a = jnp.ones((50, 50))

    def inner(x):  # 3 trips of (sin, 50x50 matvec, counter)
        return jax.lax.while_loop(lambda c: c[1] < 3, lambda c: (jnp.sin(c[0]) @ a, c[1] + 1), (x, 0))[0]

    def outer(xs):
        return jax.lax.scan(lambda c, x: (c + inner(x).sum(), None), 0.0, xs)[0]

    got = executed_costs(outer, jnp.ones((4, 50)))
    assert got["while_trips"] == 12
    assert got["executed_transcendentals"] == 4 * 3 * 50
    per_scan_step = 3 * (2 * 50 * 50 + 1) + 4 + 50 + 1  # bodies, loop tests, the sum, the carry add
    assert got["executed_flops"] == pytest.approx(4 * per_scan_step)


def test_cond_counts_only_the_taken_branch():
    def f(x, flag):
        return jax.lax.cond(flag, lambda v: jnp.exp(v) * 2.0, lambda v: v + 1.0, x)

    x = jnp.ones(100)
    assert executed_costs(f, x, True)["executed_transcendentals"] == 100
    taken_false = executed_costs(f, x, False)
    assert taken_false["executed_transcendentals"] == 0 and taken_false["executed_flops"] == 100


def test_primitive_counts_split_the_totals_with_every_trip_and_lane_select():
    # The per-primitive split (benchmarks/ceiling.py prices each class) adds up to the totals.
    def body(y):
        return jnp.exp(y) * 0.5 + jnp.log(y + 2.0) / 3.0

    f = jax.vmap(lambda x: jax.lax.while_loop(lambda y: y < 10.0, lambda y: body(y) + 1.0, x))
    x = jnp.array([0.5, 3.0, 9.0])
    got = executed_primitives(f, x)
    totals = executed_costs(f, x)
    trips = totals["while_trips"]
    assert trips >= 2
    assert got["exp"] == got["log"] == 3 * trips and got["div"] == 3 * trips
    assert got["select_n"] == 3 * trips  # finished lanes keep their carry
    assert got["lt"] == 3 * (trips + 1)  # the predicate, once more than the bodies
    transcendental = got["exp"] + got["log"]
    assert transcendental == totals["executed_transcendentals"]
    assert sum(got.values()) - transcendental == totals["executed_flops"]


def test_ceiling_prices_every_counted_primitive_once():
    # benchmarks.ceiling sorts the executed primitives into priced classes; nothing is lost or
    # counted twice, and unlisted elementwise primitives cost a simple operation.
    from benchmarks.ceiling import _classify

    counts = {"exp": 5.0, "exp2": 1.0, "log": 7.0, "sqrt": 2.0, "div": 3.0, "mul": 11.0, "select_n": 4.0}
    got = _classify(counts)
    assert got["exp"] == 6.0 and got["log"] == 7.0 and got["sqrt"] == 2.0 and got["div"] == 3.0
    assert got["simple"] == 15.0 and got["expm1"] == got["log1p"] == 0.0
    assert sum(got.values()) == sum(counts.values())

"""iterate_lanes (_core/lanes.py): every lane ends in the state it reaches alone, whatever its batch."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tiresoil_jax._core.lanes import iterate_lanes

CAP = 400


def collatz_step(args, state):
    n, steps = state
    return jnp.where(n % 2 == 0, n // 2, 3 * n + args), steps + 1


def collatz_active(args, state):
    n, steps = state
    return (n != 1) & (steps < CAP)


def alone(step, active, args, state):
    """The reference: one lane at a time, a plain while loop (no batch at all)."""
    loop = jax.jit(lambda a, s: jax.lax.while_loop(lambda s: active(a, s), lambda s: step(a, s), s))
    out = []
    for i in range(jax.tree_util.tree_leaves(state)[0].shape[0]):
        out.append(loop(*jax.tree_util.tree_map(lambda x, i=i: x[i], (args, state))))
    return jax.tree_util.tree_map(lambda *v: jnp.stack(v), *out)


@pytest.mark.parametrize(
    ("first_steps", "buffer"),
    [(0, 4), (5, 1), (5, 3), (20, 64), (200, 8), (1000, 8)],
)
def test_collatz_lanes_match_each_lane_alone(first_steps, buffer):
    # step counts from 0 (n = 1) to 111 (n = 27) and lanes capped at CAP (3n - 1 cycles for
    # args = -1): more stragglers than the buffer, a buffer of one, a buffer wider than the batch
    rng = np.random.default_rng(4)
    n = np.concatenate([[1, 27, 2, 97, 871], rng.integers(1, 3000, 40)])
    args = jnp.asarray(np.where(np.arange(n.size) % 7 == 3, -1, 1))
    state = (jnp.asarray(n), jnp.zeros(n.size, dtype=int))
    want = alone(collatz_step, collatz_active, args, state)
    got = jax.jit(
        lambda a, s: iterate_lanes(collatz_step, collatz_active, a, s, first_steps=first_steps, buffer=buffer)
    )(args, state)
    np.testing.assert_array_equal(np.asarray(got[0]), np.asarray(want[0]))
    np.testing.assert_array_equal(np.asarray(got[1]), np.asarray(want[1]))
    steps = np.asarray(want[1])
    assert steps.min() == 0 and steps.max() == CAP and np.median(steps) > 20  # the test has stragglers


def newton_step(a, state):
    x, steps = state
    return x - (x * x - a) / (2.0 * x), steps + 1


def newton_active(a, state):
    x, steps = state
    return (jnp.abs(x * x - a) > 1e-12 * a) & (steps < 80)


def test_float_lanes_are_the_lane_alone_and_batch_independent():
    # to round-off: XLA may contract a * b - c to one FMA in a vector loop and not in scalar code,
    # so floats are compared to 2 ulp, step counts exactly (the integer test above is exact)
    # Newton for sqrt(a) from x = a + 1: a few steps for a ~ 1, about 40 for a ~ 1e12
    a = jnp.asarray(np.geomspace(1e-6, 1e12, 37))
    state = (a + 1.0, jnp.zeros(a.shape, dtype=int))
    want = alone(newton_step, newton_active, a, state)
    run = jax.jit(lambda a, s: iterate_lanes(newton_step, newton_active, a, s, first_steps=4, buffer=5))
    got = run(a, state)
    np.testing.assert_allclose(np.asarray(got[0]), np.asarray(want[0]), rtol=4.5e-16, atol=0)
    np.testing.assert_array_equal(np.asarray(got[1]), np.asarray(want[1]))
    np.testing.assert_allclose(np.asarray(got[0]), np.sqrt(np.asarray(a)), rtol=1e-12)
    assert np.asarray(want[1]).max() > 4 + 5  # stragglers beyond the first steps and one buffer
    # the same lanes in a reversed batch
    rev = run(a[::-1], jax.tree_util.tree_map(lambda x: x[::-1], state))
    np.testing.assert_allclose(np.asarray(rev[0])[::-1], np.asarray(got[0]), rtol=4.5e-16, atol=0)
    np.testing.assert_array_equal(np.asarray(rev[1])[::-1], np.asarray(got[1]))


def test_under_an_outer_vmap():
    # a batch of batches (e.g. a table build vmapped over soils): each row as if alone
    a = jnp.asarray(np.geomspace(1e-3, 1e9, 24).reshape(3, 8))
    state = (a + 1.0, jnp.zeros(a.shape, dtype=int))
    got = jax.jit(
        jax.vmap(lambda a, s: iterate_lanes(newton_step, newton_active, a, s, first_steps=3, buffer=2))
    )(a, state)
    for row in range(3):
        want = alone(newton_step, newton_active, a[row], (state[0][row], state[1][row]))
        np.testing.assert_allclose(np.asarray(got[0][row]), np.asarray(want[0]), rtol=4.5e-16, atol=0)
        np.testing.assert_array_equal(np.asarray(got[1][row]), np.asarray(want[1]))


def test_empty_batch_comes_back_empty():
    a = jnp.zeros((0,))
    got = iterate_lanes(
        newton_step, newton_active, a, (a, jnp.zeros((0,), dtype=int)), first_steps=3, buffer=4
    )
    assert got[0].shape == (0,) and got[1].shape == (0,)


def test_packed_lanes_round_trip_mixed_dtypes_and_shapes():
    from tiresoil_jax._core.lanes import _Packed

    rng = np.random.default_rng(5)
    tree = {
        "a": jnp.asarray(rng.random(6)),
        "b": (jnp.asarray(rng.random((6, 2, 3))), jnp.asarray(rng.integers(-5, 5, (6, 4)), jnp.int32)),
        "c": jnp.asarray(rng.random((6, 1)) > 0.5),
    }
    layout = _Packed(tree)
    packed = layout.pack(tree)
    assert {k: v.shape for k, v in packed.items()} == {
        jnp.dtype(float): (6, 7),
        jnp.dtype(jnp.int32): (6, 4),
        jnp.dtype(bool): (6, 1),
    }
    back = layout.unpack(packed)
    for x, y in zip(jax.tree_util.tree_leaves(tree), jax.tree_util.tree_leaves(back)):
        assert x.dtype == y.dtype and x.shape == y.shape
        np.testing.assert_array_equal(x, y)
    # rows of the packed arrays are lanes: a gather of rows is the gather of every leaf
    rows = jnp.array([4, 0, 4])
    picked = layout.unpack({k: v[rows] for k, v in packed.items()})
    for x, y in zip(jax.tree_util.tree_leaves(tree), jax.tree_util.tree_leaves(picked)):
        np.testing.assert_array_equal(x[rows], y)

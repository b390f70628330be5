import jax
import jax.numpy as jnp
import numpy as np

from tiresoil_jax._core.validate import POSITIVE, Range, all_true, valid_mask


def test_all_true_is_the_broadcast_and_of_its_checks():
    rng = np.random.default_rng(3)
    checks = [rng.random((4, 1)) > 0.2, rng.random((1, 5)) > 0.1, rng.random((4, 5)) > 0.05, np.bool_(True)]
    expected = checks[0] & checks[1] & checks[2] & checks[3]
    assert not expected.all() and expected.any()
    np.testing.assert_array_equal(all_true(checks), expected)
    np.testing.assert_array_equal(jax.jit(all_true)(checks), expected)
    assert bool(all_true([])) and all_true([]).shape == ()


def test_valid_mask_flags_each_lane_outside_any_rule():
    x = jnp.array([1.0, -1.0, jnp.nan, 2.0])
    y = jnp.array([0.5, 0.5, 0.5, 3.0])
    mask = valid_mask([(x, POSITIVE), (y, Range(0.0, 1.0))])
    np.testing.assert_array_equal(mask, [True, False, False, False])


def test_valid_mask_stacked_ranges_equal_each_rules_own_check():
    # Open and closed ends, infinite bounds, values on the bounds, NaN and inf, a OneOf among the
    # Ranges, broadcasting shapes: the stacked check is the AND of each rule's own ok().
    from tiresoil_jax._core.validate import NON_NEGATIVE, OneOf

    rules = [
        POSITIVE,
        NON_NEGATIVE,
        Range(0.0, 1.0),
        Range(0.0, 1.0, lower_open=True, upper_open=True),
        Range(-2.0, 2.0, upper_open=True),
        OneOf((0.0, 1.0)),
        Range(),
    ]
    values = np.array([-2.0, -1.0, 0.0, 0.5, 1.0, 2.0, np.inf, -np.inf, np.nan])
    rng = np.random.default_rng(7)
    shapes = [(400,), (1,), (400,), (400,), (), (400,), (400,)]
    p = np.array([1, 1, 2, 8, 6, 1, 1, 1, 1]) / 22.0  # mostly 0.5 and 1.0, valid for every rule but one
    cols = [rng.choice(values, size=s, p=p) for s in shapes]
    cols[1] = np.array([1.0])
    cols[4] = np.float64(0.5)
    want = np.ones(400, bool)
    for v, rule in zip(cols, rules):
        want &= np.broadcast_to(rule.ok(v), (400,))
    assert want.any() and not want.all()
    got = jax.jit(lambda *c: valid_mask(zip(c, rules)))(*cols)
    np.testing.assert_array_equal(got, want)
    for v, rule in zip(cols, rules):  # one rule at a time, too
        np.testing.assert_array_equal(valid_mask([(v, rule)]), rule.ok(v))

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

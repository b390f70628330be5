"""Model B force tables along a CBR axis (tiresoil_jax.model_b._cbraxis): nodes, the piecewise
quadratic, and the interpolated tables against tables built at the soil itself."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import tiresoil_jax as ts
from tiresoil_jax.model_b._cbraxis import CBR_PIECES, _weights, cbr_axis_tables, cbr_nodes, tables_at_cbr
from tiresoil_jax.model_b._soiltable import gear_tables

ALL = cbr_nodes(2.0, 6.0)


def test_nodes_are_the_ends_and_middles_of_the_pieces_met():
    np.testing.assert_array_equal(ALL, [2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 6.0])
    np.testing.assert_array_equal(cbr_nodes(2.2, 2.9), [2.0, 2.5, 3.0])
    np.testing.assert_array_equal(cbr_nodes(2.9, 3.1), [2.0, 2.5, 3.0, 3.5, 4.0])
    np.testing.assert_array_equal(cbr_nodes(3.0, 4.0), [3.0, 3.5, 4.0])  # touching ends add no piece
    np.testing.assert_array_equal(cbr_nodes(4.0, 4.0), [3.0, 3.5, 4.0])
    np.testing.assert_array_equal(cbr_nodes(4.5, 6.0), [4.0, 5.0, 6.0])
    for lo, hi in ((1.9, 3.0), (3.0, 6.1), (4.0, 3.0), (float("nan"), 3.0)):
        with pytest.raises(ValueError, match=r"CBR interval"):
            cbr_nodes(lo, hi)


@settings(max_examples=60, deadline=None)
@given(st.floats(2.0, 6.0))
def test_weights_are_each_pieces_quadratic(x):
    """Within a piece the weights reproduce any quadratic exactly and touch only its 3 nodes; they
    sum to 1; a function linear on each piece with kinks at 3 and 4 (soil_from_cbr's shape) is
    reproduced exactly everywhere: the rule does not smooth across the kinks."""
    w = np.asarray(_weights(jnp.asarray(ALL), jnp.asarray(x)))
    piece = next(j for j, (a, b) in enumerate(CBR_PIECES) if x <= b)
    used = np.flatnonzero(w != 0)
    assert set(used) <= {2 * piece, 2 * piece + 1, 2 * piece + 2}
    assert w.sum() == pytest.approx(1.0, abs=1e-13)
    a, b = CBR_PIECES[piece]
    quad = lambda c: 1.0 - 0.7 * (c - a) + 0.4 * (c - a) * (c - b)
    within = np.where((ALL >= a) & (ALL <= b), quad(ALL), 0.0)
    assert w @ within == pytest.approx(quad(x), abs=1e-12)
    kinked = np.interp(ALL, [2.0, 3.0, 4.0, 6.0], [0.0, 1.0, 3.0, 3.5])
    assert w @ kinked == pytest.approx(np.interp(x, [2.0, 3.0, 4.0, 6.0], [0.0, 1.0, 3.0, 3.5]), abs=1e-12)


def test_weights_of_a_cubic_are_not_exact():
    """The rule is quadratic: a cubic inside a piece is not reproduced (the test above can fail)."""
    w = np.asarray(_weights(jnp.asarray(ALL), jnp.asarray(4.6)))
    assert abs(w @ ALL**3 - 4.6**3) > 1e-3


@pytest.fixture(scope="module")
def aircraft():
    return ts.load_aircraft("c130e_calibrated")


GRID = {"gross_weight_lb": np.array([130e3]), "inflation_psi": np.array([60.0])}


def test_axis_tables_are_the_node_tables_there_and_close_to_the_soils_own_between(aircraft):
    """At a node the interpolated tables are the node's tables to the bit (V_s included); between
    nodes the takeoff distance on them is within 5e-4 of the one on tables built at the soil itself
    (measured: <= 2e-4 at CBR 2.1-5.9, the table values' own scatter in CBR), while the distance
    changes by ~8 % across the piece."""
    axis = cbr_axis_tables(aircraft, 3.2, 3.8, **GRID)
    np.testing.assert_array_equal(np.asarray(axis.cbr_nodes), [3.0, 3.5, 4.0])
    at = tables_at_cbr(axis, jnp.array([3.0, 3.5, 4.0, 3.3]))
    for name in ("nose", "main"):
        mixed, nodes = getattr(at, name), getattr(axis.tables, name)
        for field in ("drag_ratio", "sinkage_in", "bad", "shear_wave_speed_kt"):
            np.testing.assert_array_equal(
                np.asarray(getattr(mixed, field))[:3], np.asarray(getattr(nodes, field))
            )
    own = gear_tables(aircraft, [ts.soil_from_cbr(3.3)], **GRID)
    np.testing.assert_allclose(
        np.asarray(at.main.shear_wave_speed_kt)[3], np.asarray(own.main.shear_wave_speed_kt)[0], rtol=1e-14
    )

    def distance(tables, index):
        one = jax.tree_util.tree_map(lambda v: v[index : index + 1], tables)
        return float(ts.takeoff_distance(aircraft, one, 130e3, 0.0, 60.0).distance_ft)

    d_axis, d_own = distance(at, 3), distance(own, 0)
    assert abs(d_axis / d_own - 1) < 5e-4
    assert abs(distance(at, 0) / distance(at, 2) - 1) > 0.05

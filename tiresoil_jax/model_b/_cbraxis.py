"""Model B force tables along a CBR axis: one set of tables serves every soil between two CBRs.

``soil_from_cbr`` interpolates the paper's four soils piecewise linearly in CBR (in log E), so
its soil, and with it every contact solve, is a smooth function of CBR on each of the pieces
[2, 3], [3, 4] and [4, 6] and has a kink at 3 and 4. The gear tables are therefore built at
three nodes per piece (its ends and its middle) and interpolated by the piece's quadratic: the
rule is linear in the tables (so as differentiable in CBR as the tables are in their soil) and
does not smooth across the kinks. ``V_s`` is the sample soil's own (the speed axis of a table is
V / V_s).

Accuracy, measured (C-130E, 110-150 klb, 60 psi; benchmarks/README.md, "Model B soil axis"):
against tables built at the soil itself, the takeoff distance differs by at most 0.6 ft (2e-4
relative) at CBR 2.1-5.9; cubic pieces are not better (0.5 ft), because the table values
themselves carry a ~0.5 % scatter in CBR (the contact patch moves over discrete springs).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._core.pytree import params_pytree
from ._soiltable import ForceTable, GearTables, gear_tables
from ._strength import CBR_RANGE, soil_from_cbr

#: The pieces on which ``soil_from_cbr`` is linear in CBR (the paper's soils at CBR 2, 3, 4, 6).
CBR_PIECES = ((2.0, 3.0), (3.0, 4.0), (4.0, 6.0))


def cbr_nodes(lo: float, hi: float) -> np.ndarray:
    """The table nodes for CBRs in [lo, hi]: the ends and middle of every piece that [lo, hi] meets."""
    if not (CBR_RANGE.lower <= lo <= hi <= CBR_RANGE.upper):
        raise ValueError(f"CBR interval [{lo!r}, {hi!r}] must lie in [{CBR_RANGE.lower}, {CBR_RANGE.upper}]")
    pieces = [(a, b) for a, b in CBR_PIECES if a < hi and b > lo]
    if not pieces:  # lo == hi: the piece that holds it (the lower one at a shared end)
        pieces = [next((a, b) for a, b in CBR_PIECES if lo <= b)]
    return np.unique([x for a, b in pieces for x in (a, 0.5 * (a + b), b)]).astype(float)


@params_pytree
class CbrTables:
    """Gear tables at CBR nodes (leading axis M), and the nodes: ``tables_at_cbr`` interpolates them.

    Attributes:
        cbr_nodes: (M,) the nodes, 3 per piece (shared ends counted once), ascending.
        tables: ``GearTables`` with leading axis M.
    """

    cbr_nodes: jax.Array
    tables: GearTables


def cbr_axis_tables(aircraft, lo: float, hi: float, *, gross_weight_lb, inflation_psi) -> CbrTables:
    """The ``CbrTables`` of ``aircraft`` for CBRs in [lo, hi] (eager: 2 x 27 x 7 x Np contact
    solves per node; 3, 5 or 7 nodes), on the ``gear_grid`` of the weights and inflations."""
    nodes = cbr_nodes(float(lo), float(hi))
    tables = gear_tables(
        aircraft,
        [soil_from_cbr(c) for c in nodes],
        gross_weight_lb=gross_weight_lb,
        inflation_psi=inflation_psi,
    )
    return CbrTables(jnp.asarray(nodes), tables)


def _weights(nodes, cbr):
    """(..., M) weights of the piecewise quadratic through ``nodes`` (M = 2 pieces + 1; traceable
    values, static count) at ``cbr``, clamped to the nodes."""
    nodes = jnp.asarray(nodes)
    x = jnp.clip(cbr, nodes[0], nodes[-1])[..., None]
    m_count = nodes.shape[0]
    w = jnp.zeros(jnp.shape(x)[:-1] + (m_count,), dtype=jnp.result_type(x, float))
    taken = jnp.zeros(jnp.shape(x)[:-1], dtype=bool)
    for start in range(0, m_count - 2, 2):  # piece j: nodes (2j, 2j + 1, 2j + 2)
        a, m, b = nodes[start], nodes[start + 1], nodes[start + 2]
        inside = (x[..., 0] <= b) & ~taken
        basis = jnp.concatenate(
            [
                (x - m) * (x - b) / ((a - m) * (a - b)),
                (x - a) * (x - b) / ((m - a) * (m - b)),
                (x - a) * (x - m) / ((b - a) * (b - m)),
            ],
            axis=-1,
        )
        piece = jnp.zeros_like(w).at[..., start : start + 3].set(basis)
        w = jnp.where(inside[..., None], piece, w)
        taken = taken | inside
    return w


def tables_at_cbr(cbr_tables: CbrTables, cbr) -> GearTables:
    """``GearTables`` with a leading axis of ``cbr``'s (1-D) shape: the tables of ``soil_from_cbr(cbr)``,
    interpolated (traceable and differentiable in ``cbr`` and the tables).

    A node that failed (``bad``) flags every CBR whose quadratic uses it. A CBR outside the nodes
    is held at the nearer end; callers keep their CBRs inside (a distribution's support).
    """
    cbr = jnp.asarray(cbr, dtype=float)
    w = _weights(cbr_tables.cbr_nodes, cbr)  # (R, M)
    v_s = soil_from_cbr(jnp.clip(cbr, CBR_RANGE.lower, CBR_RANGE.upper)).shear_wave_speed_kt

    def at(table: ForceTable) -> ForceTable:
        def mix(values):
            return jnp.tensordot(w, values, axes=1)

        def node_axis(values):  # the grid is the same at every node: its first row, per sample
            return jnp.broadcast_to(values[0], cbr.shape + values.shape[1:])

        used_bad = jnp.tensordot((w != 0).astype(w.dtype), table.bad, axes=1) > 0
        return ForceTable(
            v_s,
            node_axis(table.speed_ratio_nodes),
            node_axis(table.log_load_nodes),
            node_axis(table.inflation_nodes_psi),
            mix(table.drag_ratio),
            mix(table.sinkage_in),
            used_bad.astype(table.bad.dtype),
        )

    return GearTables(at(cbr_tables.tables.nose), at(cbr_tables.tables.main))

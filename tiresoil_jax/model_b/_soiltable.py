"""Model B soil forces for the ground roll: a table of contact solves, interpolated.

A ground roll needs the soil drag of each tire at some 25-60 speeds and at
whatever load the gear split gives; a full Model B contact solve costs about a
millisecond. So, as the paper suggests (interpolating between key speed
ratios), the contact is solved once per soil and tire on a grid

    speed ratio V / V_s  x  log(load per tire)  x  inflation pressure

and interpolated by a tensor-product cubic Hermite rule whose node slopes are
three-point differences (exact for quadratics, error O(h^3), C1 across
nodes). The rule is linear in the table values, and the table values are
``rolling_contact`` solutions with implicit-function-theorem gradients, so
ground rolls stay differentiable in E, G, eta2 (and every other soil or tire
field). The stencil is local (4 nodes per axis), so a failed node (overload, no
convergence) flags only the cases whose interpolation touches it.

Outside the grid:
- below ``r_min`` V_s the forces are held at r_min. Steady rolling at vanishing
  speed is the fully relaxed soil, which on the soft soils carries no aircraft
  tire at all (OVERLOAD at V = 0); a takeoff starting from rest spends well
  under a relaxation time below r_min V_s. Stated, not hidden: the drag below
  r_min is underestimated (it rises steeply towards creep speeds).
- below the lowest load node the drag ratio and the sinkage per pound are held
  (drag proportional to load as the load vanishes);
- above the highest load node, or outside the inflation nodes, the case is
  flagged (``Status.OUT_OF_TABLE``): the builder sizes the grid from the inputs.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from .._core.numerics import chebyshev_lobatto
from .._core.pytree import params_pytree, replace
from .._core.validate import is_concrete
from ._contact import _contact_with_kernels, _newton_lanes, check_viscoelastic_soil, contact_kernels
from ._layer import ViscoelasticSoil
from ._springtire import SpringTire, pressure_area_tire

#: Speed-ratio nodes V / V_s: dense at low speed (creep drag) and around 1 (the wave-speed peak).
SPEED_RATIO_NODES = np.array(
    [
        0.05,
        0.08,
        0.12,
        0.18,
        0.26,
        0.36,
        0.48,
        0.6,
        0.7,
        0.78,
        0.85,
        0.9,
        0.94,
        0.97,
        1.0,
        1.03,
        1.06,
        1.1,
        1.15,
        1.22,
        1.3,
        1.4,
        1.55,
        1.75,
        2.0,
        2.4,
        3.0,
    ]
)


# Converged table solves take 3-9 Newton steps; a failing node (an overloaded tire) would hold
# every lane of its batch for the full 60, so table solves stop after 30, or after 3 steps in a
# row without descent.
_TABLE_STEPS = 30
# Every lane of a table gets 8 steps together (converged nodes take 4-7, a few 8-12); the rest, mostly
# failing nodes, are finished 64 at a time (44 and 73 of the 1,323 lanes of the default CBR 3 tables).
_TABLE_FIRST_STEPS = 8
_TABLE_BUFFER = 64


@params_pytree
class ForceTable:
    """Model B drag and sinkage of one tire on one soil, on a grid (leading batch axes allowed).

    Attributes:
        shear_wave_speed_kt: V_s of the soil [kt] (the speed axis is V / V_s).
        speed_ratio_nodes: (Ns,) nodes in V / V_s.
        log_load_nodes: (Nl,) nodes in log(load per tire [lb]).
        inflation_nodes_psi: (Np,) inflation nodes [psi] (Np = 1: one inflation).
        drag_ratio: (Ns, Nl, Np) F_D / F_t.
        sinkage_in: (Ns, Nl, Np) z_s [in].
        bad: (Ns, Nl, Np) 1.0 where the contact solve failed (its values are extrapolated along load).
    """

    shear_wave_speed_kt: jax.Array
    speed_ratio_nodes: jax.Array
    log_load_nodes: jax.Array
    inflation_nodes_psi: jax.Array
    drag_ratio: jax.Array
    sinkage_in: jax.Array
    bad: jax.Array


def _bracket(nodes, x):
    """(interval i, position t in [0, 1] within it, identity rows e) of x clamped to the nodes (n >= 2)."""
    n = nodes.shape[0]
    x = jnp.clip(x, nodes[0], nodes[-1])
    i = jnp.clip(jnp.searchsorted(nodes, x, side="right") - 1, 0, n - 2)
    t = (x - nodes[i]) / (nodes[i + 1] - nodes[i])
    return i, t, jnp.eye(n, dtype=jnp.result_type(nodes, x, float))


def hermite_weights(nodes, x):
    """Weights w (n,) with sum_k w_k f_k the cubic Hermite interpolant at x (clamped to the nodes).

    Node slopes are the three-point (quadratic-exact) differences, one-sided at
    the ends; n = 1 gives [1], n = 2 linear interpolation.
    """
    n = nodes.shape[0]
    if n == 1:
        return jnp.ones(1, jnp.result_type(nodes, x, float))
    i, t, e = _bracket(nodes, x)
    if n == 2:
        return (1.0 - t) * e[i] + t * e[i + 1]
    h = nodes[i + 1] - nodes[i]

    def slope_row(j):
        # three-point derivative at node j from nodes (k-1, k, k+1), k = clip(j, 1, n - 2)
        k = jnp.clip(j, 1, n - 2)
        a, b = nodes[k] - nodes[k - 1], nodes[k + 1] - nodes[k]
        s = nodes[j] - nodes[k]  # -a, 0 or b
        # derivative at x_k + s of the parabola through the three nodes
        c_m = (2.0 * s - b) / (a * (a + b))
        c_0 = (b - a - 2.0 * s) / (a * b)
        c_p = (2.0 * s + a) / (b * (a + b))
        return c_m * e[k - 1] + c_0 * e[k] + c_p * e[k + 1]

    h00 = (1.0 + 2.0 * t) * (1.0 - t) ** 2
    h10 = t * (1.0 - t) ** 2
    h01 = t * t * (3.0 - 2.0 * t)
    h11 = t * t * (t - 1.0)
    return h00 * e[i] + h01 * e[i + 1] + h * (h10 * slope_row(i) + h11 * slope_row(i + 1))


def linear_weights(nodes, x):
    """Weights (n,) of linear interpolation at x (clamped): nonzero on the bracketing nodes only."""
    if nodes.shape[0] == 1:
        return jnp.ones(1, jnp.result_type(nodes, x, float))
    i, t, e = _bracket(nodes, x)
    return (1.0 - t) * e[i] + t * e[i + 1]


def _extrapolate(v, ok, log_loads, j, k1, k2):
    """Fill failed node j (per speed, inflation) linearly from nodes k1, k2 (k2 may be off the grid)."""
    n = v.shape[1]
    if 0 <= k2 < n:
        slope = (v[:, k1] - v[:, k2]) / (log_loads[k1] - log_loads[k2])
        slope = jnp.where(ok[:, k1] & ok[:, k2], slope, 0.0)
    else:
        slope = 0.0
    take = ~ok[:, j] & ok[:, k1]
    v = v.at[:, j].set(jnp.where(take, v[:, k1] + slope * (log_loads[j] - log_loads[k1]), v[:, j]))
    return v, ok.at[:, j].set(ok[:, j] | take)


def _fill_failed(values, bad, log_loads):
    """Failed nodes get values extrapolated linearly along log(load) from the nearest good ones below
    (then above), so that the cubic slopes of the good cells next to them stay sensible."""
    v, ok = values, ~bad
    n = values.shape[1]
    for j in range(1, n):
        v, ok = _extrapolate(v, ok, log_loads, j, j - 1, j - 2)
    for j in range(n - 2, -1, -1):
        v, ok = _extrapolate(v, ok, log_loads, j, j + 1, j + 2)
    return jnp.where(ok, v, 0.0)


def table_forces(table: ForceTable, load_lb, speed_kt, inflation_psi):
    """(drag [lb], sinkage [in], inside) of one tire from its table (scalars; vmap for batches).

    ``inside`` is False where the interpolation needs a failed node or the case is
    above the load range / outside the inflation range of the table.
    """
    loads = table.log_load_nodes
    log_load = jnp.log(jnp.maximum(load_lb, 1e-300))
    floor = jnp.exp(loads[0])
    axes = (
        (table.speed_ratio_nodes, speed_kt / table.shear_wave_speed_kt),
        (loads, log_load),
        (table.inflation_nodes_psi, inflation_psi),
    )
    ws, wl, wp = (hermite_weights(n, x) for n, x in axes)

    def contract(values):
        return jnp.einsum("s,l,p,slp->", ws, wl, wp, values)

    ratio = contract(table.drag_ratio)
    sink = contract(table.sinkage_in)
    # flagged only when a corner of the cell that brackets the case failed; failed nodes further
    # out only enter the cubic's slopes, with the values _fill_failed gave them
    cell = [linear_weights(n, x) for n, x in axes]
    used_bad = jnp.einsum("s,l,p,slp->", *cell, table.bad) > 0
    scale = jnp.minimum(load_lb / floor, 1.0)  # below the lowest load node: drag ~ load
    in_range = (log_load <= loads[-1] + 1e-12) & _inside_inflations(table.inflation_nodes_psi, inflation_psi)
    return ratio * load_lb, sink * scale, in_range & ~used_bad


def _inside_inflations(nodes_psi, inflation_psi):
    """The inflation is within the table's nodes (to 1e-9 of the largest)."""
    tol = 1e-9 * jnp.maximum(jnp.abs(nodes_psi[-1]), 1.0)
    return (inflation_psi >= nodes_psi[0] - tol) & (inflation_psi <= nodes_psi[-1] + tol)


def table_at(table: ForceTable, *, speed_kt=None, inflation_psi=None) -> ForceTable:
    """``table`` at one speed [kt] and/or one inflation [psi] (scalars): each given axis contracted
    with its interpolation weights to a one-node axis at that value.

    The rule is a tensor product, so ``table_forces`` on the result equals ``table_forces`` on
    ``table`` at that speed and inflation (to rounding: the sums run in another order), flags
    included: a failed node counts where a bracketing corner is one (the linear cell weights are
    contracted the same way), an inflation outside the nodes marks every node failed. A gear solve
    at one speed on a tire at one inflation then interpolates along load only (7 nodes, not the 27 x
    7 x 7 of the default grid).
    """
    drag, sink, bad = table.drag_ratio, table.sinkage_in, table.bad
    speed_nodes, inflation_nodes = table.speed_ratio_nodes, table.inflation_nodes_psi
    if inflation_psi is not None:
        x = jnp.asarray(inflation_psi, dtype=drag.dtype)
        p = inflation_nodes
        w, cell = hermite_weights(p, x), linear_weights(p, x)
        outside = jnp.where(_inside_inflations(p, x), 0.0, 1.0)
        drag, sink = (jnp.einsum("p,slp->sl", w, v)[..., None] for v in (drag, sink))
        bad = jnp.einsum("p,slp->sl", cell, bad)[..., None] + outside
        inflation_nodes = x[None]
    if speed_kt is not None:
        ratio = jnp.asarray(speed_kt, dtype=drag.dtype) / table.shear_wave_speed_kt
        w, cell = hermite_weights(speed_nodes, ratio), linear_weights(speed_nodes, ratio)
        drag, sink = (jnp.einsum("s,slp->lp", w, v)[None] for v in (drag, sink))
        bad = jnp.einsum("s,slp->lp", cell, bad)[None]
        speed_nodes = jnp.clip(ratio, speed_nodes[0], speed_nodes[-1])[None]
    return replace(
        table,
        speed_ratio_nodes=speed_nodes,
        inflation_nodes_psi=inflation_nodes,
        drag_ratio=drag,
        sinkage_in=sink,
        bad=bad,
    )


def _grid(load_range_lb, inflation_psi, load_nodes: int):
    lo, hi = load_range_lb
    if not (0 < lo < hi):
        raise ValueError(f"load_range_lb = {load_range_lb!r}: need 0 < min < max")
    # Chebyshev-Lobatto points in log(load): the load dependence is smooth
    c = chebyshev_lobatto(load_nodes)
    log_loads = np.log(lo) + (np.log(hi) - np.log(lo)) * c
    p = np.unique(np.atleast_1d(np.asarray(inflation_psi, dtype=float)))
    return log_loads, p


def inflation_nodes(p_min: float, p_max: float, spacing_psi: float = 15.0) -> np.ndarray:
    """Evenly spaced inflation nodes covering [p_min, p_max], about ``spacing_psi`` apart (>= 3 if p_min < p_max)."""
    if p_max <= p_min:
        return np.array([float(p_min)])
    n = max(3, int(np.ceil((p_max - p_min) / spacing_psi)) + 1)
    return np.linspace(p_min, p_max, n)


def _build(tire, soil: ViscoelasticSoil, speed_ratios, log_loads, inflations, order):
    v_s = soil.shear_wave_speed_kt
    s, l_, p = (jnp.asarray(a) for a in (speed_ratios, log_loads, inflations))
    geometry = replace(tire, spring_x_in=jnp.asarray(tire.spring_x_in, dtype=float))
    # the strip kernels depend on speed and soil only: one set serves every load and inflation
    kernels = jax.lax.map(lambda v: contact_kernels(geometry, soil, v, order=order), s * v_s)
    shape = (s.shape[0], l_.shape[0], p.shape[0])
    si, li, pi = (a.reshape(-1) for a in jnp.indices(shape))
    lanes = (
        jax.vmap(geometry.at_inflation)(p[pi]),
        jax.tree_util.tree_map(lambda k: k[si], kernels),
        jnp.exp(l_)[li],
    )
    solved = _newton_lanes(
        lanes,
        True,
        max_steps=_TABLE_STEPS,
        stall_limit=3,
        first_steps=_TABLE_FIRST_STEPS,
        buffer=_TABLE_BUFFER,
    )

    def one(tire_k, kernels_k, load, u, r, steps):
        c = _contact_with_kernels(tire_k, kernels_k, load, jnp.asarray(True), True, False, (u, r, steps))
        return c.drag_lb / load, c.sinkage_in, (c.status != 0) | c.footprint_truncated

    ratio, sink, bad = (v.reshape(shape) for v in jax.vmap(one)(*lanes, *solved))
    ratio = _fill_failed(jnp.where(bad, 0.0, ratio), bad, l_)
    sink = _fill_failed(jnp.where(bad, 0.0, sink), bad, l_)
    return ForceTable(v_s, s, l_, p, ratio, sink, bad.astype(ratio.dtype))


@functools.partial(jax.jit, static_argnames=("order",))
def _build_jit(tire, soil, speed_ratios, log_loads, inflations, order):
    return _build(tire, soil, speed_ratios, log_loads, inflations, order)


def force_table(
    tire: SpringTire,
    soil: ViscoelasticSoil,
    *,
    load_range_lb,
    inflation_psi,
    load_nodes: int = 7,
    speed_ratio_nodes=SPEED_RATIO_NODES,
    order: int = 12,
) -> ForceTable:
    """Model B drag/sinkage table of ``tire`` on ``soil`` (one soil: scalar fields).

    Args:
        tire: ``SpringTire`` (its ``at_inflation`` gives the other pressures).
        soil: ``ViscoelasticSoil`` with scalar fields; traced fields are fine
            (the table is differentiable in them).
        load_range_lb: (min, max) load per tire [lb] covered by the grid.
        inflation_psi: inflation node(s) [psi]; see ``inflation_nodes``.
        load_nodes: Chebyshev-Lobatto nodes in log(load).
    Costs Ns x Nl x Np contact solves (27 x 7 x Np by default). A footprint that
    reaches the end springs counts as a failed node.
    """
    log_loads, p = _grid(load_range_lb, inflation_psi, load_nodes)
    return _table(tire, soil, log_loads, p, speed_ratio_nodes, order)


def _table(
    tire, soil, log_loads, inflations, speed_ratio_nodes=SPEED_RATIO_NODES, order: int = 12
) -> ForceTable:
    """``force_table`` on a given grid; the grid arrays may be traced (their shapes fix the table's)."""
    soil = jax.tree_util.tree_map(lambda v: jnp.asarray(v, dtype=float), soil)
    fn = _build_jit if is_concrete(soil, log_loads, inflations) else _build
    return fn(tire, soil, np.asarray(speed_ratio_nodes, dtype=float), log_loads, inflations, order=order)


@params_pytree
class GearTables:
    """Model B force tables of an aircraft's nose and main tire on K soils (leading axis K)."""

    nose: ForceTable
    main: ForceTable


@functools.cache
def _spring_tires(nose_geometry, main_geometry, carcass_fraction):
    return tuple(
        pressure_area_tire(r, b, p, carcass_fraction=carcass_fraction)[0]
        for r, b, p in (nose_geometry, main_geometry)
    )


def aircraft_spring_tires(aircraft) -> tuple[SpringTire, SpringTire]:
    """(nose, main) Model B spring tires of ``aircraft`` from the pressure-area rule (``pressure_area_tire``)."""

    def geometry(prefix):
        return tuple(
            float(np.asarray(getattr(aircraft, f"{prefix}_{f}")))
            for f in ("radius_in", "width_in", "rated_psi")
        )

    return _spring_tires(
        geometry("nose"), geometry("main"), float(np.asarray(aircraft.carcass_fraction_of_rated))
    )


def gear_grid(aircraft, *, gross_weight_lb, inflation_psi, load_nodes: int = 7):
    """The grid of ``gear_tables``: ((nose log-load nodes, inflation nodes), (main ..., ...)), numpy.

    Per tire, the loads span 20 % of the lightest to 102 % of the heaviest gross
    weight on the main tires, and 2 % to 20 % of it on the nose tires; the
    inflation nodes are the distinct pressures given when there are at most 7,
    else ``inflation_nodes(min, max)``.
    """
    w = np.asarray(gross_weight_lb, dtype=float)
    p = np.unique(np.asarray(inflation_psi, dtype=float))
    p_nodes = p if p.size <= 7 else inflation_nodes(p.min(), p.max())
    n_nose, n_main = (float(np.asarray(getattr(aircraft, f))) for f in ("nose_tires", "main_tires"))
    w_lo, w_hi = float(w.min()), float(w.max())
    ranges = ((0.02 * w_lo / n_nose, 0.2 * w_hi / n_nose), (0.20 * w_lo / n_main, 1.02 * w_hi / n_main))
    return tuple(_grid(r, p_nodes, load_nodes) for r in ranges)


def gear_tables_on_grid(tires, soil: ViscoelasticSoil, grid, order: int = 12) -> GearTables:
    """Force tables of (nose, main) ``tires`` on one soil, on a ``gear_grid`` (no leading soil axis).

    Everything may be traced (soil fields, grid values): this is the
    differentiable core that ``gear_tables`` and the Model B calibration share.
    """
    return GearTables(*(_table(t, soil, log_loads, p, order=order) for t, (log_loads, p) in zip(tires, grid)))


def gear_table_inputs(aircraft, soils, *, gross_weight_lb, inflation_psi):
    """(soils as a list, the ``gear_grid``, the spring tires) of ``gear_tables``; concrete soils are checked."""
    soils = [soils] if isinstance(soils, ViscoelasticSoil) else list(soils)
    for s in soils:
        if is_concrete(s):
            check_viscoelastic_soil(s)
    grid = gear_grid(aircraft, gross_weight_lb=gross_weight_lb, inflation_psi=inflation_psi)
    return soils, grid, aircraft_spring_tires(aircraft)


def stack_gear_tables(tables) -> GearTables:
    """One ``GearTables`` with a leading soil axis from a list of per-soil ones."""
    return jax.tree_util.tree_map(lambda *v: jnp.stack(v), *tables)


def gear_tables(aircraft, soils, *, gross_weight_lb, inflation_psi, order: int = 12) -> GearTables:
    """Model B force tables of the nose and main tires on each of ``soils`` (a list, or one soil).

    The grid is ``gear_grid(aircraft, gross_weight_lb=..., inflation_psi=...)``.
    Costs 2 x 27 x 7 x Np contact solves per soil.
    """
    soils, grid, tires = gear_table_inputs(
        aircraft, soils, gross_weight_lb=gross_weight_lb, inflation_psi=inflation_psi
    )
    # One soil at a time on the default device: the build hangs XLA:CPU when two host devices run
    # it at once (sharded, shard_map or threads; benchmarks/README.md, "Force tables over two devices").
    return stack_gear_tables([gear_tables_on_grid(tires, s, grid, order) for s in soils])

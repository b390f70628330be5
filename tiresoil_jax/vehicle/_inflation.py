"""The best tire pressure (spec 05, issue 19): the inflation that minimises the takeoff distance or
maximises the field-length-limited takeoff weight, within the tire's allowed range, on soil.

Lower inflation flattens the tire, so it sinks less and drags less on soft soil (Model A: the
contact pressure is capped at p_i + p_c, with the carcass pressure p_c = carcass_fraction_of_rated
x rated pressure, 0.08 x rated after Smiley & Horne, NASA TR R-64, independent of the inflation).
It is bounded by the tire: below some pressure a tire reaches its deflection limit before it
carries its load (Model A's OVERLOAD), and on a soft soil a stiff tire can sink to the axle
above another. Both ends, the allowed range and Model B's force-table range are what can stop the
optimum; ``InflationLimit`` names which one did.

The search is one fixed amount of work per case (under vmap a loop costs its slowest lane): one
loop of ``SEARCH_STEPS`` evaluations of the objective and its slope (forward-mode derivative in the
inflation, IFT through every solve), one copy of the objective in the compiled program, each lane
in its own phase:

1. the objective at ``GRID_NODES`` pressures spanning the range, and at the nominal one;
2. the slope at the best node says on which side of it the optimum lies: the neighbouring node,
   or, where that node is infeasible (a tire overloads or leaves Model B's table), the
   feasibility boundary, found by ``BOUNDARY_STEPS`` bisections between them (its feasible end is
   kept);
3. the slope at that far end: the same sign, and the optimum is that end (a bound); a change of
   sign, and the optimum is the root of the slope between them, by Illinois (regula falsi) steps
   on the slope, its midpoint where the secant point falls near an end of the bracket, for every
   step left (``REFINE_STEPS`` at least).

The answer is the best pressure evaluated. An interior answer whose slope did not vanish sits on
a corner of the objective (``InflationLimit.CORNER``: for the weight objective, where the weight
stops being field-limited and becomes tire-limited; a tire-limited weight carries no slope, so
that side is found by halving). Where the nominal pressure is as good as the search's answer (a
flat objective: the hard runway) it is the answer.

Gradients: the objective is differentiable, f(p*) at the optimum held, which at an interior
optimum is the envelope theorem's gradient (df/dp = 0 there) and at a range end adds the end's
motion (p* = ``inflation_range_psi``'s end, gradient 1 in it). The optimum pressure itself has a
zero gradient at a tire or table boundary (as ``max_takeoff_weight``'s tire limit: there the
objective's gradient is the partial at the held pressure, without the boundary's own motion) and
at an interior optimum: its motion there, -(d2f/dp dtheta) / (d2f/dp2), needs second derivatives of the
objective through every solve, whose program takes many minutes to compile (not computed).
"""

from __future__ import annotations

import enum
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._core.roots import implicit_root
from .._core.shapes import BatchInput
from .._core.status import Status
from .._core.validate import POSITIVE, Rule, check_choice, check_int_option, is_concrete
from ..model_b._layer import ViscoelasticSoil
from ..model_b._soiltable import gear_tables, inflation_nodes
from ._aircraft import Aircraft
from ._cases import (
    CONDITION_RULES,
    Ground,
    day,
    finish,
    padded_call,
    prepare,
    roll_detail,
    run_batched,
    with_defaults,
)
from ._fielddist import SCREEN_HEIGHT_RANGE, _takeoff_lane
from ._gear import _TableGears
from ._groundroll import LAG_STEPS, MAX_LAG_STEPS, MAX_SPEED_NODES, SPEED_NODES
from ._maxweight import BASES, _max_weight_lane, code_names
from ._surface import SURFACE_RULES

#: Objectives: the distance to the screen height (minimised, ft) or the field-length-limited
#: takeoff weight (maximised, lb).
OBJECTIVES = ("takeoff_distance", "max_takeoff_weight")
#: Which tires are set: both gears at one pressure, or one gear with the other at the nominal.
TIRES = ("both", "main", "nose")
#: Pressures of the first sweep over the range (spacing (hi - lo) / 8).
GRID_NODES = 9
#: Bisections of a feasibility boundary: 2^-10 of the node spacing (0.01 psi on a 15-100 psi range).
BOUNDARY_STEPS = 10
#: Illinois steps on the slope inside the bracket of an interior optimum.
REFINE_STEPS = 6


class InflationLimit(enum.IntEnum):
    """What sets the optimum pressure (``OptimalInflation.limited_by``)."""

    #: interior: d(objective)/d(inflation) = 0 there
    NONE = 0
    #: an end of ``inflation_range_psi`` (the tire's allowed range, or the caller's)
    RANGE = 1
    #: lower, a tire overloads on this soil: it reaches its deflection limit before it carries its
    #: load (Model A's OVERLOAD status)
    DEFLECTION = 2
    #: higher, a tire overloads on this soil: it sinks to its axle (Model A's OVERLOAD status)
    SINKAGE = 3
    #: the end of Model B's force tables (their inflation nodes, or a load outside them)
    TABLE = 4
    #: interior, on a corner of the objective: its slope changes sign without passing zero (the
    #: weight objective, where the weight limited by the field length meets the one limited by a tire)
    CORNER = 5


#: The names of the InflationLimit codes, for tables and the CLI.
def limit_names(codes) -> np.ndarray:
    return code_names(InflationLimit, codes, "not ok")


class OptimalInflation(NamedTuple):
    """The best inflation of one case (every leaf has the broadcast shape).

    A case whose status is not OK has NaN floats and False flags. ``objective`` is the distance to
    the screen height [ft] or the field-length-limited weight [lb]; ``gain`` is how much better it is
    than at the nominal inflation (ft shorter, lb heavier); NaN where the nominal inflation itself
    gives no answer (``nominal_status``: a tire overloads there, say).
    """

    inflation_psi: jax.Array  #: the optimum [psi] of the tires set (``tires``)
    objective: jax.Array  #: the objective there [ft or lb]
    nominal_objective: jax.Array  #: the objective at the nominal ``inflation_psi`` [ft or lb]
    gain: jax.Array  #: nominal - optimum distance [ft], or optimum - nominal weight [lb]
    slope: jax.Array  #: d(objective)/d(inflation) at the optimum [ft/psi or lb/psi] (one-sided at a bound)
    at_bound: jax.Array  #: the optimum is an end of the feasible, allowed range (bool)
    limited_by: jax.Array  #: ``InflationLimit`` code (int32; -1 where status is not OK)
    range_low_psi: jax.Array  #: the range searched [psi]: the allowed range within the force tables
    range_high_psi: jax.Array
    nominal_status: jax.Array  #: status of the nominal inflation's evaluation (int32)
    evaluations: jax.Array  #: objective evaluations (ground rolls, or weight searches) of this case
    status: jax.Array


OPTIMAL_INFLATION_RULES = {
    "gross_weight_lb": Rule(POSITIVE, 1e5),
    "field_length_ft": Rule(POSITIVE, 5000.0),
    "inflation_min_psi": Rule(POSITIVE, 30.0),
    "inflation_max_psi": Rule(POSITIVE, 90.0),
    "screen_height_ft": Rule(SCREEN_HEIGHT_RANGE, 50.0),
    **CONDITION_RULES,
    **SURFACE_RULES,
}
_RULE_ITEMS = tuple(OPTIMAL_INFLATION_RULES.items())


def tire_inflation_range(aircraft: Aircraft, tires: str):
    """The allowed inflation range [psi] of the tires set: (low, high), elementwise over the aircraft."""
    lows = {"main": aircraft.main_min_inflation_psi, "nose": aircraft.nose_min_inflation_psi}
    highs = {"main": aircraft.main_max_inflation_psi, "nose": aircraft.nose_max_inflation_psi}
    if tires == "both":
        return jnp.maximum(lows["main"], lows["nose"]), jnp.minimum(highs["main"], highs["nose"])
    return jnp.asarray(lows[tires], float), jnp.asarray(highs[tires], float)


def _table_range(gears, tires: str):
    """The inflation range of Model B's force tables for the tires set (None off Model B)."""
    if not isinstance(gears, _TableGears):
        return None
    nodes = {"nose": gears.nose.inflation_nodes_psi, "main": gears.main.inflation_nodes_psi}
    used = ("nose", "main") if tires == "both" else (tires,)
    return max_of(nodes[t][0] for t in used), min_of(nodes[t][-1] for t in used)


def max_of(values):
    return functools.reduce(jnp.maximum, values)


def min_of(values):
    return functools.reduce(jnp.minimum, values)


def _limit_of(status, side):
    """The InflationLimit of a boundary where the objective's ``status`` fails, on ``side`` (-1 low, +1 high)."""
    overload = jnp.where(side < 0, InflationLimit.DEFLECTION, InflationLimit.SINKAGE)
    return jnp.where(status == Status.OVERLOAD, overload, InflationLimit.TABLE).astype(jnp.int32)


def _inflation_lane(ac, surface_at, x, ok, options):
    objective, tires, basis, speed_nodes, lag_steps = options
    nominal = x["inflation_psi"]
    t_lo, t_hi = tire_inflation_range(ac, tires)
    lo_in, hi_in = x["inflation_min_psi"], x["inflation_max_psi"]
    ok = ok & (lo_in >= t_lo) & (hi_in <= t_hi) & (lo_in < hi_in)
    lo, hi = jnp.where(ok, lo_in, t_lo), jnp.where(ok, hi_in, t_hi)
    lo_code = hi_code = jnp.asarray(InflationLimit.RANGE, jnp.int32)
    table = _table_range(surface_at(nominal), tires)
    if table is not None:  # Model B: only inside the force tables
        lo_code = jnp.where(table[0] > lo, InflationLimit.TABLE, lo_code).astype(jnp.int32)
        hi_code = jnp.where(table[1] < hi, InflationLimit.TABLE, hi_code).astype(jnp.int32)
        lo, hi = jnp.maximum(lo, table[0]), jnp.minimum(hi, table[1])
        ok = ok & (lo < hi)
        lo, hi = jnp.where(ok, lo, table[0]), jnp.where(ok, hi, table[1])
    yes = jnp.asarray(True)

    def evaluate(p, frozen=False):
        """(objective to minimise, (status, evaluations)) at inflation p; ``frozen``: without
        gradients with respect to anything but p (the search)."""
        sg = jax.lax.stop_gradient if frozen else (lambda v: v)
        a, xx, p_nom = (jax.tree_util.tree_map(sg, v) for v in (ac, x, nominal))
        pair = jnp.stack([p_nom if tires == "main" else p, p_nom if tires == "nose" else p])
        gears = surface_at(pair, frozen=frozen)
        if objective == "takeoff_distance":
            d = _takeoff_lane(a, gears, xx, yes, (speed_nodes, lag_steps, True))
            return d.distance_ft, (d.status, jnp.asarray(1, jnp.int32))
        m = _max_weight_lane(a, gears, xx, yes, (False, basis, speed_nodes, lag_steps, True))
        return -m.gross_weight_lb, (m.status, m.evaluations)

    def with_slope(p):
        """(f, df/dp, status, evaluations) at p: the one copy of the objective in the search."""
        f, df, (status, n) = jax.jvp(
            lambda q: evaluate(q, frozen=True), (p,), (jnp.ones_like(p),), has_aux=True
        )
        good = (status == Status.OK) & jnp.isfinite(f) & jnp.isfinite(df)
        return f, jnp.where(good, df, jnp.nan), status, n

    # The search runs without gradients (attached at the end) as one loop of SEARCH_STEPS
    # evaluations, each lane in its own phase: the grid and the nominal, then the bisection of a
    # feasibility boundary (where needed), then Illinois on the slope (with every step left), or done.
    fixed = jax.tree_util.tree_map(jax.lax.stop_gradient, (lo, hi, nominal))
    s_lo, s_hi, s_nominal = fixed
    nodes = s_lo + (s_hi - s_lo) * jnp.linspace(0.0, 1.0, GRID_NODES)
    state = _start(nodes)
    state = jax.lax.fori_loop(
        0,
        SEARCH_STEPS,
        lambda i, st: _search_step(i, st, nodes, s_nominal, lo_code, hi_code, with_slope),
        state,
    )
    return _finish(state, evaluate, objective, ok, lo, hi, nominal, nodes, lo_code, hi_code)


class _Search(NamedTuple):
    """The state of one lane's search (``_search_step``)."""

    mode: jax.Array  #: _GRID, _BISECT, _REFINE or _DONE
    f_nodes: jax.Array  #: (GRID_NODES,) objective (to minimise) at the nodes
    g_nodes: jax.Array  #: (GRID_NODES,) its slope
    s_nodes: jax.Array  #: (GRID_NODES,) status
    f_nominal: jax.Array
    s_nominal: jax.Array
    k: jax.Array  #: the best node
    side: jax.Array  #: +1: the optimum is above p_k, -1 below
    good_end: jax.Array  #: bisection: feasible end, its f and g
    f_good: jax.Array
    g_good: jax.Array
    bad_end: jax.Array  #: bisection: infeasible end and its status
    bad_status: jax.Array
    bisections: jax.Array
    a: jax.Array  #: Illinois bracket [a, b] of the slope (opposite signs), last end replaced
    ga: jax.Array
    b: jax.Array
    gb: jax.Array
    last: jax.Array
    slope_a: jax.Array  #: the slopes at a and b as evaluated (Illinois halves ga, gb)
    slope_b: jax.Array
    best_p: jax.Array  #: the answer so far: pressure, f, g, InflationLimit code
    best_f: jax.Array
    best_g: jax.Array
    code: jax.Array
    evaluations: jax.Array


_GRID, _BISECT, _REFINE, _DONE = 0, 1, 2, 3
#: Evaluations of the search loop: the grid and the nominal, then enough for a boundary and a refinement.
SEARCH_STEPS = GRID_NODES + 1 + BOUNDARY_STEPS + REFINE_STEPS


def _start(nodes):
    z = jnp.zeros_like(nodes[0])
    i0 = jnp.zeros((), jnp.int32)
    grid = jnp.full(nodes.shape, jnp.nan)
    return _Search(
        jnp.asarray(_GRID, jnp.int32),
        grid,
        grid,
        jnp.zeros(nodes.shape, jnp.int32),
        z,
        i0,
        i0,
        i0,
        z,
        z,
        z,
        z,
        i0,
        i0,
        z,
        z,
        z,
        z,
        i0,
        z,
        z,
        z,
        z,
        z,
        i0,
        i0,
    )


def _after_bracket(st: _Search, p_k, f_k, g_k, end, f_e, g_e, end_code):
    """The phase after the far end of the search side is known: done at the end (f still falls
    there) or at p_k (nothing to bracket), or Illinois on the slope in [p_k, end]."""
    falls = (st.side.astype(g_e.dtype) * g_e < 0) | ~jnp.isfinite(g_e) | (end == p_k)
    bracketed = ~falls & jnp.isfinite(g_k)
    at_end = falls & (f_e <= f_k)
    return st._replace(
        mode=jnp.where(bracketed, _REFINE, _DONE).astype(jnp.int32),
        a=p_k,
        ga=g_k,
        b=end,
        gb=g_e,
        last=jnp.zeros_like(st.last),
        slope_a=g_k,
        slope_b=g_e,
        best_p=jnp.where(at_end, end, p_k),
        best_f=jnp.where(at_end, f_e, f_k),
        best_g=jnp.where(at_end, g_e, g_k),
        code=jnp.where(at_end, end_code, InflationLimit.NONE).astype(jnp.int32),
    )


def _search_step(i, st: _Search, nodes, p_nominal, lo_code, hi_code, with_slope):
    """One evaluation of the search, at the point of the lane's phase."""
    mid = 0.5 * (st.good_end + st.bad_end)
    # Illinois' secant point where it lies well inside the bracket, else its midpoint: a slope that
    # is zero on one side (a weight limited by a tire carries no slope) still halves the bracket.
    secant = (st.a * st.gb - st.b * st.ga) / (st.gb - st.ga)
    inner = (secant - (0.9 * st.a + 0.1 * st.b)) * (secant - (0.1 * st.a + 0.9 * st.b)) < 0
    secant = jnp.where(jnp.isfinite(secant) & inner, secant, 0.5 * (st.a + st.b))
    p = jnp.select(
        [st.mode == _GRID, st.mode == _BISECT, st.mode == _REFINE],
        [jnp.where(i < GRID_NODES, nodes[jnp.minimum(i, GRID_NODES - 1)], p_nominal), mid, secant],
        st.best_p,
    )
    f, g, status, n = with_slope(p)
    good = status == Status.OK
    st = st._replace(evaluations=st.evaluations + n)

    # grid: store; after the nominal (step GRID_NODES), pick the best node and the side
    j = jnp.minimum(i, GRID_NODES - 1)
    on_node = (st.mode == _GRID) & (i < GRID_NODES)
    grid = st._replace(
        f_nodes=jnp.where(on_node, st.f_nodes.at[j].set(f), st.f_nodes),
        g_nodes=jnp.where(on_node, st.g_nodes.at[j].set(g), st.g_nodes),
        s_nodes=jnp.where(on_node, st.s_nodes.at[j].set(status), st.s_nodes),
        f_nominal=jnp.where(i == GRID_NODES, f, st.f_nominal),
        s_nominal=jnp.where(i == GRID_NODES, status, st.s_nominal).astype(jnp.int32),
    )
    feasible = grid.s_nodes == Status.OK
    big = jnp.finfo(grid.f_nodes.dtype).max
    key = jnp.where(feasible, jnp.where(jnp.isfinite(grid.f_nodes), grid.f_nodes, big), jnp.inf)
    k = jnp.argmin(key).astype(jnp.int32)
    p_k, f_k, g_k = nodes[k], grid.f_nodes[k], grid.g_nodes[k]
    side = jnp.where(g_k < 0, 1, -1).astype(jnp.int32)
    n_raw = k + side
    off_grid = (n_raw < 0) | (n_raw >= GRID_NODES)
    n_idx = jnp.clip(n_raw, 0, GRID_NODES - 1)
    range_code = jnp.where(side < 0, lo_code, hi_code)
    chosen = grid._replace(k=k, side=side)
    neighbour = _after_bracket(
        chosen,
        p_k,
        f_k,
        g_k,
        jnp.where(off_grid, p_k, nodes[n_idx]),
        jnp.where(off_grid, f_k, grid.f_nodes[n_idx]),
        jnp.where(off_grid, g_k, grid.g_nodes[n_idx]),
        jnp.where(off_grid, range_code, InflationLimit.NONE),
    )
    boundary = chosen._replace(
        mode=jnp.asarray(_BISECT, jnp.int32),
        good_end=p_k,
        f_good=f_k,
        g_good=g_k,
        bad_end=nodes[n_idx],
        bad_status=grid.s_nodes[n_idx],
        bisections=jnp.zeros_like(st.bisections),
        best_p=p_k,
        best_f=f_k,
        best_g=g_k,
    )
    needs_boundary = ~off_grid & ~feasible[n_idx]
    set_up = jax.tree_util.tree_map(lambda u, v: jnp.where(needs_boundary, u, v), boundary, neighbour)
    # nothing feasible, or no finite objective anywhere: done at the best node
    hopeless = ~jnp.any(feasible) | ~jnp.isfinite(f_k)
    hopeless_st = chosen._replace(mode=jnp.asarray(_DONE, jnp.int32), best_p=p_k, best_f=f_k, best_g=g_k)
    set_up = jax.tree_util.tree_map(lambda u, v: jnp.where(hopeless, u, v), hopeless_st, set_up)
    after_grid = jax.tree_util.tree_map(lambda u, v: jnp.where(i == GRID_NODES, u, v), set_up, grid)

    # bisection of the boundary between the feasible p_k side and the infeasible neighbour
    bis = st._replace(
        good_end=jnp.where(good, p, st.good_end),
        f_good=jnp.where(good, f, st.f_good),
        g_good=jnp.where(good, g, st.g_good),
        bad_end=jnp.where(good, st.bad_end, p),
        bad_status=jnp.where(good, st.bad_status, status).astype(jnp.int32),
        bisections=st.bisections + 1,
    )
    p_k = nodes[st.k]
    f_k, g_k = st.f_nodes[st.k], st.g_nodes[st.k]
    bis_done = _after_bracket(
        bis, p_k, f_k, g_k, bis.good_end, bis.f_good, bis.g_good, _limit_of(bis.bad_status, st.side)
    )
    bis = jax.tree_util.tree_map(
        lambda u, v: jnp.where(bis.bisections >= BOUNDARY_STEPS, u, v), bis_done, bis
    )

    # Illinois: replace the end whose slope has g's sign; halve the other's slope if it is kept twice
    same_as_a = jnp.sign(g) == jnp.sign(st.ga)
    better = good & jnp.isfinite(g) & (f < st.best_f)
    use = good & jnp.isfinite(g)
    ref = st._replace(
        a=jnp.where(use & same_as_a, p, st.a),
        ga=jnp.where(use, jnp.where(same_as_a, g, jnp.where(st.last == 1, 0.5 * st.ga, st.ga)), st.ga),
        b=jnp.where(use & ~same_as_a, p, st.b),
        gb=jnp.where(use, jnp.where(same_as_a, jnp.where(st.last == -1, 0.5 * st.gb, st.gb), g), st.gb),
        last=jnp.where(use, jnp.where(same_as_a, -1, 1), st.last).astype(jnp.int32),
        slope_a=jnp.where(use & same_as_a, g, st.slope_a),
        slope_b=jnp.where(use & ~same_as_a, g, st.slope_b),
        best_p=jnp.where(better, p, st.best_p),
        best_f=jnp.where(better, f, st.best_f),
        best_g=jnp.where(better, g, st.best_g),
    )
    # a refinement that fails to evaluate is stopped where it is
    ref = ref._replace(mode=jnp.where(use, ref.mode, _DONE).astype(jnp.int32))

    out = jax.tree_util.tree_map(
        lambda a, b, c, d: jnp.select(
            [st.mode == _GRID, st.mode == _BISECT, st.mode == _REFINE], [a, b, c], d
        ),
        after_grid,
        bis,
        ref,
        st,
    )
    return out


def _finish(st: _Search, evaluate, objective, ok, lo, hi, nominal, nodes, lo_code, hi_code):
    """The OptimalInflation of a finished search, with its gradients attached."""
    sg = jax.lax.stop_gradient
    s_lo, s_hi, s_nominal = sg(lo), sg(hi), sg(nominal)
    feasible = st.s_nodes == Status.OK
    any_feasible = jnp.any(feasible)
    p_star, f_star, g_star, limited = st.best_p, st.best_f, st.best_g, st.code
    # an interior answer whose slope did not vanish is a corner of the objective
    flat_tol = 1e-3 * jnp.maximum(jnp.abs(f_star), 1.0) / jnp.maximum(s_hi - s_lo, 1e-12)
    # (or whose refinement ended on a sign change with a slope that stays large: a tire-limited
    # weight reports no slope, so its side of the corner shows 0 and the other side does not)
    kink = (st.mode == _REFINE) & (jnp.maximum(jnp.abs(st.slope_a), jnp.abs(st.slope_b)) > flat_tol)
    corner = (limited == InflationLimit.NONE) & (~(jnp.abs(g_star) <= flat_tol) | kink)
    limited = jnp.where(corner, InflationLimit.CORNER, limited).astype(jnp.int32)
    # The nominal pressure, when it is as good (a flat objective: the hard runway), is the answer;
    # strictly better, the objective is not unimodal and the search missed it (slope unknown).
    f_nominal, nominal_status = st.f_nominal, st.s_nominal
    nominal_in = (nominal_status == Status.OK) & (s_nominal >= s_lo) & (s_nominal <= s_hi)
    take_nominal = nominal_in & (f_nominal <= f_star)
    nominal_code = jnp.where(
        s_nominal <= s_lo, lo_code, jnp.where(s_nominal >= s_hi, hi_code, InflationLimit.NONE)
    )
    limited = jnp.where(take_nominal, nominal_code, limited).astype(jnp.int32)
    g_star = jnp.where(take_nominal & (f_nominal < f_star), jnp.nan, g_star)
    p_star = jnp.where(take_nominal, s_nominal, p_star)
    f_star = jnp.where(take_nominal, f_nominal, f_star)

    # Gradients: a range end moves with the range (the nominal, when it is the answer); a tire or
    # table boundary and an interior optimum are held (an interior optimum's motion needs the
    # objective's second derivative through every solve: not computed); the objective is f(p) at
    # that p, whose gradient at an interior optimum is the envelope theorem's (df/dp = 0 there).
    at_low = (limited == InflationLimit.RANGE) & (p_star <= s_lo)
    at_high = (limited == InflationLimit.RANGE) & (p_star >= s_hi)
    p_out = jnp.where(take_nominal, nominal, jnp.where(at_low, lo, jnp.where(at_high, hi, sg(p_star))))
    finite = jnp.isfinite(f_star)
    f_root = implicit_root(lambda f: f - evaluate(p_out)[0], jnp.where(finite, f_star, 0.0))
    f_out = jnp.where(finite, f_root, f_star)

    status = jnp.where(~ok, Status.INVALID_INPUT, jnp.where(any_feasible, Status.OK, st.s_nodes[0])).astype(
        jnp.int32
    )
    good = status == Status.OK
    sign = 1.0 if objective == "takeoff_distance" else -1.0
    nan = jnp.nan
    nominal_ok = nominal_status == Status.OK
    bound = (limited != InflationLimit.NONE) & (limited != InflationLimit.CORNER)
    return OptimalInflation(
        inflation_psi=jnp.where(good, p_out, nan),
        objective=jnp.where(good, sign * f_out, nan),
        nominal_objective=jnp.where(good & nominal_ok, sign * f_nominal, nan),
        gain=jnp.where(good & nominal_ok, f_nominal - f_star, nan),
        slope=jnp.where(good, sign * g_star, nan),
        at_bound=good & bound,
        limited_by=jnp.where(good, limited, -1).astype(jnp.int32),
        range_low_psi=jnp.where(good, lo, nan),
        range_high_psi=jnp.where(good, hi, nan),
        nominal_status=nominal_status.astype(jnp.int32),
        evaluations=st.evaluations.astype(jnp.int32),
        status=status,
    )


@functools.partial(
    jax.jit, static_argnames=("objective", "tires", "basis", "all_main", "speed_nodes", "lag_steps")
)
def optimal_inflation_batched(
    aircraft, soil, inputs, tables=None, *, objective, tires, basis, all_main, speed_nodes, lag_steps
):
    """All cases of a batch of best inflations, vmapped and jitted (the sweep's entry)."""
    defaults = {"screen_height_ft": 50.0, "gross_weight_lb": 1e5, "field_length_ft": 5000.0}
    inputs = with_defaults(inputs, hard_runway=soil is None and tables is None, **defaults)
    return run_batched(
        aircraft,
        soil,
        inputs,
        tables,
        lane=_inflation_lane,
        rules=_RULE_ITEMS,
        all_main=all_main,
        options=(objective, tires, basis, speed_nodes, lag_steps),
        builds_gears=True,
    )


def _detail(code, idx):
    if code == Status.INVALID_INPUT:
        return (
            "inflation_range_psi must be (low, high) with low < high inside the tire's allowed range "
            "(aircraft [main_gear] / [nose_gear] min_inflation_psi, max_inflation_psi) and inside "
            "Model B's force tables"
        )
    if code in (Status.OVERLOAD, Status.OUT_OF_TABLE):
        return f"at every pressure searched: {roll_detail(code, idx)}"
    return roll_detail(code, idx)


def _check_range(aircraft, tires, lo, hi):
    """Eager: ``inflation_range_psi`` inside the tire's allowed range, low < high."""
    t_lo, t_hi = (np.asarray(v, float) for v in tire_inflation_range(aircraft, tires))
    lo_a, hi_a = np.asarray(lo, float), np.asarray(hi, float)
    where = {"both": "the main and nose tires", "main": "the main tire", "nose": "the nose tire"}[tires]
    allowed = f"[{np.min(t_lo):g}, {np.max(t_hi):g}] psi"
    if np.any(lo_a < t_lo) or np.any(hi_a > t_hi):
        raise ValueError(
            f"inflation_range_psi = ({lo!r}, {hi!r}) is outside the allowed range of {where}: {allowed} "
            "(aircraft [main_gear] / [nose_gear] min_inflation_psi, max_inflation_psi)"
        )
    if np.any(lo_a >= hi_a):
        raise ValueError(f"inflation_range_psi = ({lo!r}, {hi!r}): need low < high")


def optimal_inflation(
    aircraft: Aircraft,
    soil: Ground,
    *,
    altitude_ft: BatchInput,
    inflation_psi: BatchInput,
    objective: str = "takeoff_distance",
    gross_weight_lb: BatchInput | None = None,
    field_length_ft: BatchInput | None = None,
    inflation_range_psi: tuple | None = None,
    tires: str = "both",
    basis: str = "screen",
    screen_height_ft: BatchInput = 50.0,
    isa_deviation_c: BatchInput = 0.0,
    headwind_kt: BatchInput = 0.0,
    slope_pct: BatchInput = 0.0,
    all_main_tires_drag=True,
    speed_nodes=SPEED_NODES,
    lag_steps=LAG_STEPS,
    on_error="raise",
) -> OptimalInflation:
    """The inflation that minimises the takeoff distance or maximises the field-length-limited
    takeoff weight, per case, within the tire's allowed range (see the module notes for the search).

    Args:
        aircraft, soil: as for ``takeoff_distance`` (soil None: a hard runway, where the takeoff does
            not depend on the inflation). A ``ViscoelasticSoil`` gets force tables over the range.
        altitude_ft: pressure altitude [ft]; inflation_psi: the nominal inflation [psi] (the tires
            not set, and the reference of ``gain``).
        objective: "takeoff_distance" (needs ``gross_weight_lb``; distance to ``screen_height_ft``,
            minimised) or "max_takeoff_weight" (needs ``field_length_ft``; ``max_takeoff_weight``
            with ``basis``, maximised).
        inflation_range_psi: (low, high) [psi], each broadcasting with the other inputs; None: the
            tire's allowed range (aircraft ``[main_gear]`` / ``[nose_gear]`` ``min_inflation_psi``,
            ``max_inflation_psi``; for ``tires="both"`` the intersection). A range outside the tire's
            allowed range is an error (eager) or INVALID_INPUT (under jit).
        tires: "both" (one pressure for every tire), "main" or "nose" (that gear only, the other at
            ``inflation_psi``).
        screen_height_ft, isa_deviation_c, headwind_kt, slope_pct: as for ``takeoff_distance``.

    The tire model behind the bounds: the contact pressure is capped at p_i + p_c with p_c =
    ``carcass_fraction_of_rated`` x the rated pressure (0.08 x rated, Smiley & Horne, NASA TR R-64),
    independent of p_i; a tire overloads when it reaches ``max_deflection_in`` (0.3 x its width)
    before it carries its load, or sinks to its axle. Within those limits the answer is the exact
    optimum of the model, found by gradient (module notes); ``evaluations`` counts the ground rolls
    (distance) or weight searches (weight) it cost.
    """
    check_choice("objective", objective, OBJECTIVES)
    check_choice("tires", tires, TIRES)
    check_choice("basis", basis, BASES)
    if not isinstance(aircraft, Aircraft):
        raise TypeError(f"aircraft must be an Aircraft (see load_aircraft), got {type(aircraft).__name__}")
    speed_nodes = check_int_option("speed_nodes", speed_nodes, 3, MAX_SPEED_NODES)
    lag_steps = check_int_option("lag_steps", lag_steps, 1, MAX_LAG_STEPS)
    weight_objective = objective == "max_takeoff_weight"
    needed, unused = (
        ("field_length_ft", "gross_weight_lb") if weight_objective else ("gross_weight_lb", "field_length_ft")
    )
    values = {"gross_weight_lb": gross_weight_lb, "field_length_ft": field_length_ft}
    if values[needed] is None:
        raise ValueError(f"objective = {objective!r} needs {needed}")
    if values[unused] is not None:
        raise ValueError(f"objective = {objective!r} does not use {unused} (it is for the other objective)")
    if inflation_range_psi is None:
        lo, hi = tire_inflation_range(aircraft, tires)
    else:
        try:
            lo, hi = inflation_range_psi
        except (TypeError, ValueError):
            raise ValueError(
                f"inflation_range_psi = {inflation_range_psi!r}: need (low, high) in psi"
            ) from None
    given = {
        needed: (needed, values[needed]),
        "altitude_ft": ("altitude_ft", altitude_ft),
        "inflation_psi": ("inflation_psi", inflation_psi),
        "inflation_min_psi": ("inflation_range_psi[0]", lo),
        "inflation_max_psi": ("inflation_range_psi[1]", hi),
        **{k: (k, v) for k, v in day(screen_height_ft, isa_deviation_c, headwind_kt, slope_pct).items()},
    }
    if on_error == "raise" and is_concrete(aircraft, lo, hi):
        _check_range(aircraft, tires, lo, hi)
    if isinstance(soil, ViscoelasticSoil):
        soil = _range_tables(aircraft, soil, weight_objective, values[needed], lo, hi, inflation_psi)
    ac, soil, inputs, tables, eager = prepare(
        "optimal_inflation", aircraft, soil, given, OPTIMAL_INFLATION_RULES, on_error
    )
    out = padded_call(
        optimal_inflation_batched,
        ac,
        soil,
        inputs,
        tables,
        objective=objective,
        tires=tires,
        basis=basis,
        all_main=bool(all_main_tires_drag),
        speed_nodes=speed_nodes,
        lag_steps=lag_steps,
    )
    return finish("optimal_inflation", out, eager, _detail)


def _range_tables(aircraft, soil, weight_objective, weights, lo, hi, nominal):
    """Model B force tables over the inflation range (nodes about 15 psi apart, and the nominal) and
    the weights (the aircraft's weight range for the weight objective)."""
    if not is_concrete(weights, lo, hi, nominal, aircraft):
        raise TypeError(
            "optimal_inflation: with a ViscoelasticSoil the weights, inflations and range must be concrete "
            "(they size the force tables); build them with gear_tables() and pass those instead"
        )
    if weight_objective:
        weights = [aircraft.min_operating_weight_lb, aircraft.max_takeoff_weight_lb]
    p = np.concatenate(
        [inflation_nodes(float(np.min(lo)), float(np.max(hi)), 15.0), np.ravel(np.asarray(nominal, float))]
    )
    return gear_tables(aircraft, soil, gross_weight_lb=np.ravel(np.asarray(weights, float)), inflation_psi=p)

"""Field-length-limited weights (spec 05): the heaviest gross weight whose takeoff or landing fits a field.

For each case the answer is sought on [min_operating_weight_lb, max_takeoff_weight_lb] (landing:
max_landing_weight_lb) of the aircraft. The distance d(W) grows with W, so the answer is the root
of r(W) = log(d(W) / L) inside the bracket, unless

* the heaviest weight fits (``LimitedBy.MAX_WEIGHT``), or
* the lightest does not (``fits`` False, ``gross_weight_lb`` 0: nothing fits, and ``limited_by``
  says why: the field is too short, the aircraft cannot take off at all, or a tire overloads), or
* before d(W) reaches L the roll stops reaching lift-off or a tire overloads (``CANNOT_TAKE_OFF``
  or ``TIRE``): the answer is then that boundary, the heaviest weight found that fits.

The root-find is a bracketed regula falsi in (log W, r) with the Illinois modification (nearly
linear there: d grows roughly as a power of W, so the first step from the bracket is usually
within a percent), falling back to bisection in log W while the heavy end of the bracket has no
finite distance. It runs a fixed number of steps for every case and then, only while some case is
still short of its tolerance, more of the same steps (``lax.while_loop``: under vmap the whole batch
waits for its slowest case, so the fixed steps are chosen to finish almost every case).

Gradients of a field-limited weight come from the implicit function theorem on r(W, p) = 0
(``implicit_root``): dW/dp = -(dr/dp) / (dr/dW), never through the iterations. A weight limited by
the aircraft's maximum has the gradient of that field (1 with respect to it, 0 otherwise); a
weight limited by a tire or by the roll reaching lift-off has a zero gradient (a boundary whose
sensitivity is not computed: check ``limited_by``), as has "nothing fits" (0 lb).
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
from .._core.validate import Range, Rule, check_bool_option, check_choice, check_int_option, is_concrete
from ._aircraft import Aircraft
from ._cases import (
    CONDITION_RULES,
    WIND_DETAIL,
    Ground,
    day,
    finish,
    given_conditions,
    landing_surface,
    padded_call,
    prepare,
    run_batched,
    with_defaults,
)
from ._fielddist import SCREEN_HEIGHT_RANGE, _landing_lane, _takeoff_lane
from ._groundroll import LAG_STEPS, MAX_LAG_STEPS, MAX_SPEED_NODES, SPEED_NODES
from ._surface import SURFACE_RULES, Surface


class LimitedBy(enum.IntEnum):
    """What limits a field-length-limited weight (``MaxWeight.limited_by``)."""

    #: the distance at this weight equals the field length (or, if ``fits`` is False, the
    #: lightest weight already needs more than the field)
    FIELD_LENGTH = 0
    #: the aircraft's maximum takeoff (landing) weight fits the field
    MAX_WEIGHT = 1
    #: heavier, the roll no longer reaches lift-off (soil drag and thrust) or the aircraft cannot
    #: climb; with ``fits`` False: not even at the lightest weight
    CANNOT_TAKE_OFF = 2
    #: heavier, a tire overloads on this soil (its deflection limit); with ``fits`` False: at every weight
    TIRE = 3


def code_names(kind: type[enum.IntEnum], codes, not_ok: str = "") -> np.ndarray:
    """Codes 0, 1, ... of ``kind`` (any shape) as their lower-case names; ``not_ok`` where the code
    is -1 (the case's status is not OK)."""
    names = np.array([not_ok, *(c.name.lower() for c in kind)], dtype=object)
    return names[np.asarray(codes) + 1]


def limited_by_names(codes, not_ok: str = "") -> np.ndarray:
    """``LimitedBy`` codes as their names (field_length, max_weight, cannot_take_off, tire)."""
    return code_names(LimitedBy, codes, not_ok)


BASES = ("screen", "ground_roll")
#: Field lengths the model covers [ft].
FIELD_LENGTH_RANGE = Range(0.0, 1e5, lower_open=True)

MAX_WEIGHT_RULES = {
    "field_length_ft": Rule(FIELD_LENGTH_RANGE, 5000.0),
    "screen_height_ft": Rule(SCREEN_HEIGHT_RANGE, 50.0),
    **CONDITION_RULES,
    **SURFACE_RULES,  # the surface's braking: landings and stops use it, takeoffs carry it
}
_RULE_ITEMS = tuple(MAX_WEIGHT_RULES.items())

#: Root-find steps every case takes; then up to MAX_EXTRA_STEPS more while a case is short of its
#: tolerance (measured: see benchmarks/README.md).
FIXED_STEPS = 5
MAX_EXTRA_STEPS = 60
#: |log(d / L)| at which a field-limited weight is converged (distance equal to the field to 1e-9;
#: float32: 64 ulps, 8e-6)
RESIDUAL_TOL = 1e-9
#: bracket width in log W at which a boundary (tire, lift-off) is located (float32: 128 ulps, 1.5e-5)
BOUNDARY_TOL = 1e-7


class MaxWeight(NamedTuple):
    """Field-length-limited weight of each case (every leaf has the broadcast shape).

    ``gross_weight_lb`` is 0 where nothing fits (``fits`` False); a case whose ``status`` is not
    OK has NaN floats and False flags.
    """

    gross_weight_lb: jax.Array  #: heaviest weight that fits [lb]; 0 if none does
    distance_ft: (
        jax.Array
    )  #: distance at that weight [ft] (at the minimum weight if nothing fits; inf if it cannot take off)
    fits: jax.Array  #: some weight in the aircraft's range fits (bool)
    limited_by: jax.Array  #: ``LimitedBy`` code (int32)
    evaluations: jax.Array  #: distance evaluations (ground rolls) the case used
    status: jax.Array


# What one distance evaluation says about a weight.
_FITS, _TOO_LONG, _CANNOT, _TIRE, _FAILED = range(5)


def _classify(evaluation, field):
    """(kind, residual log(d / L), the roll's status, d) of one distance evaluation (d, status)."""
    distance, status = evaluation
    ok = status == Status.OK
    finite = ok & jnp.isfinite(distance)
    r = jnp.log(jnp.where(finite, distance, field) / field)
    kind = jnp.where(
        finite,
        jnp.where(r <= 0, _FITS, _TOO_LONG),
        jnp.where(ok, _CANNOT, jnp.where(status == Status.OVERLOAD, _TIRE, _FAILED)),
    )
    return kind, r, status, distance


class _Bracket(NamedTuple):
    """The search state of one case. Steps 0 and 1 evaluate the heaviest and the lightest weight."""

    u_lo: jax.Array  #: log W of the heaviest weight known to fit
    r_lo: jax.Array  #: its residual log(d / L) (<= 0)
    d_lo: jax.Array
    u_hi: jax.Array  #: log W of the lightest weight known not to fit
    r_hi: jax.Array  #: its residual (meaningful where kind_hi is _TOO_LONG)
    kind_hi: jax.Array
    status_hi: jax.Array
    f_lo: jax.Array  #: the residuals the interpolation uses (Illinois: halved when an end is kept twice)
    f_hi: jax.Array
    side: jax.Array  #: the end the last step moved: -1 lo, +1 hi
    k_max: jax.Array  #: kind, residual, status and distance at the heaviest weight (step 0)
    d_max: jax.Array
    k_min: jax.Array  #: ... and at the lightest (step 1)
    s_min: jax.Array
    d_min: jax.Array
    steps: jax.Array


def _searching(b: _Bracket):
    """The root lies inside the bracket: the heaviest weight does not fit, the lightest does."""
    return (b.k_max != _FITS) & (b.k_min == _FITS)


def _tolerances(dtype):
    """(residual, log-weight bracket) tolerances: RESIDUAL_TOL and BOUNDARY_TOL where the dtype
    resolves them (float64), else a few ulps of the distance and of log W (about 12: W ~ 1e5)."""
    eps = float(jnp.finfo(dtype).eps)
    return max(RESIDUAL_TOL, 64.0 * eps), max(BOUNDARY_TOL, 128.0 * eps)


def _converged(b: _Bracket):
    # The answer is the end that fits: converged once it is within the residual tolerance of the
    # field length, or the weight bracket is narrower than the boundary tolerance.
    residual_tol, boundary_tol = _tolerances(b.u_lo.dtype)
    field_root = (b.kind_hi == _TOO_LONG) & (-b.r_lo <= residual_tol)
    narrow = (b.u_hi - b.u_lo) <= boundary_tol
    return field_root | narrow


def _step(distance_at, field, u_min, u_max, b: _Bracket) -> _Bracket:
    """One step: the heaviest weight (step 0), the lightest (step 1), then regula falsi with the
    Illinois rule in (log W, r), or a bisection in log W while the heavy end has no finite r."""
    finite_hi = b.kind_hi == _TOO_LONG
    frac = -b.f_lo / jnp.where(finite_hi, b.f_hi - b.f_lo, 1.0)
    frac = jnp.where(finite_hi, jnp.clip(frac, 1e-4, 1.0 - 1e-4), 0.5)
    u = jnp.where(b.steps == 0, u_max, jnp.where(b.steps == 1, u_min, b.u_lo + frac * (b.u_hi - b.u_lo)))
    kind, r, status, d = _classify(distance_at(jnp.exp(u)), field)
    first, second = b.steps == 0, b.steps == 1
    fits = kind == _FITS
    lo, hi = ~first & fits, first | (~second & ~fits)  # which end this evaluation replaces
    new = b._replace(
        u_lo=jnp.where(lo, u, b.u_lo),
        r_lo=jnp.where(lo, r, b.r_lo),
        d_lo=jnp.where(lo, d, b.d_lo),
        u_hi=jnp.where(hi, u, b.u_hi),
        r_hi=jnp.where(hi, r, b.r_hi),
        kind_hi=jnp.where(hi, kind, b.kind_hi).astype(jnp.int32),
        status_hi=jnp.where(hi, status, b.status_hi).astype(jnp.int32),
        f_lo=jnp.where(lo, r, jnp.where(hi & (b.side == 1), 0.5 * b.f_lo, b.f_lo)),
        f_hi=jnp.where(hi, r, jnp.where(lo & (b.side == -1), 0.5 * b.f_hi, b.f_hi)),
        side=jnp.where(second, 0, jnp.where(lo, -1, 1)).astype(b.side.dtype),
        k_max=jnp.where(first, kind, b.k_max).astype(jnp.int32),
        d_max=jnp.where(first, d, b.d_max),
        k_min=jnp.where(second, kind, b.k_min).astype(jnp.int32),
        s_min=jnp.where(second, status, b.s_min).astype(jnp.int32),
        d_min=jnp.where(second, d, b.d_min),
        steps=b.steps + 1,
    )
    return new


def _distance_at(lane, ac, gears, x, basis, options):
    """W -> (distance [ft], status) of one case: a lane of the distance functions at gross weight W."""

    def at(weight):
        d = lane(ac, gears, {**x, "gross_weight_lb": weight}, jnp.asarray(True), options)
        if basis == "screen":
            return d.distance_ft, d.status
        if lane is _takeoff_lane:  # the roll to lift-off
            return jnp.where(d.can_take_off, d.ground_roll_ft, jnp.inf), d.status
        return d.ground_roll_ft, d.status

    return at


def _max_weight_lane(ac, gears, x, ok, options):
    landing, basis, speed_nodes, lag_steps, brakes = options
    lane = _landing_lane if landing else _takeoff_lane
    distance_at = _distance_at(lane, ac, gears, x, basis, (speed_nodes, lag_steps, brakes))
    field = x["field_length_ft"]
    w_min = ac.min_operating_weight_lb
    w_max = ac.max_landing_weight_lb if landing else ac.max_takeoff_weight_lb
    sg = jax.lax.stop_gradient

    # The search runs without gradients; they are attached by the IFT at the end. One while_loop
    # holds the one copy of the distance lane in the compiled graph: steps 0 and 1 are the ends of
    # the weight range, then at least FIXED_STEPS root-find steps for every case, more only while
    # some case is still short of its tolerance.
    fixed = jax.tree_util.tree_map(sg, (ac, gears, x))
    search = _distance_at(lane, *fixed, basis, (speed_nodes, lag_steps, brakes))
    field_s = sg(field)
    u_min, u_max = jnp.log(sg(w_min)), jnp.log(sg(w_max))
    zero, i0 = jnp.zeros_like(u_min), jnp.asarray(0, jnp.int32)
    b = _Bracket(u_min, zero, zero, u_max, zero, i0, i0, zero, zero, i0, i0, zero, i0, i0, zero, i0)

    def cond(b):
        more = (b.steps < 2 + FIXED_STEPS) | (~_converged(b) & (b.steps < 2 + FIXED_STEPS + MAX_EXTRA_STEPS))
        return (b.steps < 2) | (_searching(b) & more)

    b = jax.lax.while_loop(cond, lambda b: _step(search, field_s, u_min, u_max, b), b)
    searching = _searching(b)
    k_max, k_min, s_min, d_max, d_min = b.k_max, b.k_min, b.s_min, b.d_max, b.d_min
    field_limited = searching & (b.kind_hi == _TOO_LONG)
    # The end that fits: its distance is at most the field length (and within RESIDUAL_TOL of it, or of
    # a weight bracket narrowed to BOUNDARY_TOL).
    u_star, d_star = b.u_lo, b.d_lo

    # IFT: r(W, p) = log(d(W, p) / L) = 0 at W*; evaluated (under differentiation only) at W* for
    # field-limited cases and at the heaviest fitting weight otherwise, where d is finite.
    def residual(w):
        d, _ = distance_at(w)
        r = jnp.log(jnp.where(jnp.isfinite(d) & (d > 0), d, field) / field)
        return jnp.where(field_limited, r, w - sg(w))

    w_search = jnp.exp(u_star)
    w_field = implicit_root(residual, w_search)
    weight = jnp.where(
        ~searching & (k_max == _FITS),
        w_max,
        jnp.where(field_limited, w_field, sg(w_search)),
    )
    fits = (k_max == _FITS) | (k_min == _FITS)
    weight = jnp.where(fits, weight, 0.0)
    limited = jnp.where(
        k_max == _FITS,
        LimitedBy.MAX_WEIGHT,
        jnp.where(
            k_min != _FITS,
            _limit_of(k_min),
            _limit_of(b.kind_hi),
        ),
    ).astype(jnp.int32)
    # Status: the inputs' first; then a failed solve that decides the answer (at the lightest weight
    # when nothing fits, at the heavy end of the final bracket otherwise); then convergence.
    failed_at = jnp.where(
        k_max == _FITS,
        Status.OK,
        jnp.where(k_min == _FAILED, s_min, jnp.where(b.kind_hi == _FAILED, b.status_hi, Status.OK)),
    )
    not_done = searching & ~_converged(b)
    status = jnp.where(
        ~ok,
        Status.INVALID_INPUT,
        jnp.where(failed_at != Status.OK, failed_at, jnp.where(not_done, Status.NOT_CONVERGED, Status.OK)),
    ).astype(jnp.int32)
    distance = jnp.where(k_max == _FITS, d_max, jnp.where(fits, d_star, d_min))
    good = status == Status.OK
    nan = jnp.nan
    return MaxWeight(
        gross_weight_lb=jnp.where(good, weight, nan),
        distance_ft=jnp.where(good, distance, nan),
        fits=good & fits,
        limited_by=jnp.where(good, limited, -1).astype(jnp.int32),
        evaluations=b.steps,
        status=status,
    )


def _limit_of(kind):
    """The LimitedBy code of the evaluation kind that stops the weight from growing."""
    return jnp.where(
        kind == _TIRE,
        LimitedBy.TIRE,
        jnp.where(kind == _CANNOT, LimitedBy.CANNOT_TAKE_OFF, LimitedBy.FIELD_LENGTH),
    )


@functools.partial(
    jax.jit, static_argnames=("landing", "basis", "all_main", "speed_nodes", "lag_steps", "brakes")
)
def max_weight_batched(
    aircraft, soil, inputs, tables=None, *, landing, basis, all_main, speed_nodes, lag_steps, brakes=True
):
    """All cases of a batch of field-length-limited weights, vmapped and jitted (the sweep's entry);
    ``brakes`` (landing): False for reverse thrust only."""
    inputs = with_defaults(inputs, hard_runway=soil is None and tables is None, screen_height_ft=50.0)
    return run_batched(
        aircraft,
        soil,
        inputs,
        tables,
        lane=_max_weight_lane,
        rules=_RULE_ITEMS,
        all_main=all_main,
        options=(bool(landing), basis, speed_nodes, lag_steps, bool(brakes)),
    )


def _max_weight(landing, aircraft, soil, field_length_ft, altitude_ft, inflation_psi, conditions, options):
    basis, all_main, speed_nodes, lag_steps, on_error, brakes = options
    check_choice("basis", basis, BASES)
    brakes = check_bool_option("brakes", brakes)
    speed_nodes = check_int_option("speed_nodes", speed_nodes, 3, MAX_SPEED_NODES)
    lag_steps = check_int_option("lag_steps", lag_steps, 1, MAX_LAG_STEPS)
    entry = "max_landing_weight" if landing else "max_takeoff_weight"
    given = {
        "field_length_ft": ("field_length_ft", field_length_ft),
        "altitude_ft": ("altitude_ft", altitude_ft),
        "inflation_psi": ("inflation_psi", inflation_psi),
        **given_conditions(conditions),
    }
    w_top = aircraft.max_landing_weight_lb if landing else aircraft.max_takeoff_weight_lb
    table_weights = None
    if is_concrete(aircraft.min_operating_weight_lb, w_top):  # Model B tables must span the search
        table_weights = np.concatenate([np.ravel(aircraft.min_operating_weight_lb), np.ravel(w_top)]).astype(
            float
        )
    ac, soil, inputs, tables, eager = prepare(
        entry, aircraft, soil, given, MAX_WEIGHT_RULES, on_error, table_weights=table_weights
    )
    out = padded_call(
        max_weight_batched,
        ac,
        soil,
        inputs,
        tables,
        landing=landing,
        basis=basis,
        all_main=bool(all_main),
        speed_nodes=speed_nodes,
        lag_steps=lag_steps,
        brakes=brakes,
    )
    return finish(entry, out, eager, _detail)


def _detail(code, idx):
    return {
        Status.OUT_OF_TABLE: "a weight in the search needs Model B soil forces outside the force tables",
        Status.NOT_CONVERGED: "the weight search (or a gear solve it decides on) did not converge",
        Status.OVERLOAD: "a tire is overloaded",
        Status.INVALID_INPUT: WIND_DETAIL,
    }.get(code)


def max_takeoff_weight(
    aircraft: Aircraft,
    soil: Ground,
    *,
    field_length_ft: BatchInput,
    altitude_ft: BatchInput,
    inflation_psi: BatchInput,
    basis: str = "screen",
    screen_height_ft: BatchInput = 50.0,
    isa_deviation_c: BatchInput = 0.0,
    headwind_kt: BatchInput = 0.0,
    slope_pct: BatchInput = 0.0,
    all_main_tires_drag=True,
    speed_nodes=SPEED_NODES,
    lag_steps=LAG_STEPS,
    on_error="raise",
) -> MaxWeight:
    """The heaviest gross weight whose takeoff fits ``field_length_ft`` (spec 05), per case.

    ``basis="screen"``: the distance to ``screen_height_ft`` (``takeoff_distance``) fits;
    ``"ground_roll"``: the ground roll to lift-off does. The weight is sought between
    ``aircraft.min_operating_weight_lb`` and ``aircraft.max_takeoff_weight_lb``; ``limited_by``
    (``LimitedBy``) says what stops it growing, and "nothing fits" is ``fits`` False with a
    weight of 0 and the reason, never a NaN. Conditions as for ``takeoff_distance``; every input
    broadcasts. Gradients with respect to the field length, soil, altitude, inflation and the
    other float inputs come from the implicit function theorem (see the module notes).
    """
    options = (basis, all_main_tires_drag, speed_nodes, lag_steps, on_error, True)
    conditions = day(screen_height_ft, isa_deviation_c, headwind_kt, slope_pct)
    return _max_weight(
        False, aircraft, soil, field_length_ft, altitude_ft, inflation_psi, conditions, options
    )


def max_landing_weight(
    aircraft: Aircraft,
    soil: Ground,
    *,
    field_length_ft: BatchInput,
    altitude_ft: BatchInput,
    inflation_psi: BatchInput,
    basis: str = "screen",
    screen_height_ft: BatchInput = 50.0,
    isa_deviation_c: BatchInput = 0.0,
    headwind_kt: BatchInput = 0.0,
    slope_pct: BatchInput = 0.0,
    all_main_tires_drag=True,
    speed_nodes=SPEED_NODES,
    lag_steps=LAG_STEPS,
    on_error="raise",
    brakes: bool = True,
    surface: Surface | str | None = None,
) -> MaxWeight:
    """The heaviest gross weight whose landing fits ``field_length_ft`` (spec 05), per case.

    ``basis="screen"``: the distance from ``screen_height_ft`` to a stop (``landing_distance``)
    fits; ``"ground_roll"``: the roll from touchdown does. Sought between
    ``aircraft.min_operating_weight_lb`` and ``aircraft.max_landing_weight_lb``; otherwise as
    ``max_takeoff_weight`` (``CANNOT_TAKE_OFF`` does not occur: a landing always stops).
    ``brakes=False``: reverse thrust only; ``surface``: the ground's braking (``landing_ground_roll``).
    """
    options = (basis, all_main_tires_drag, speed_nodes, lag_steps, on_error, brakes)
    conditions = {
        **day(screen_height_ft, isa_deviation_c, headwind_kt, slope_pct),
        **landing_surface(surface, soil),
    }
    return _max_weight(True, aircraft, soil, field_length_ft, altitude_ft, inflation_psi, conditions, options)

"""Engine failure on the takeoff run (spec 05): accelerate-go, accelerate-stop, balanced field length.

Definitions (FAR 25 / military usage, spec 05):

* all engines from brake release to the engine-failure speed V_EF;
* go: the remaining n - 1 engines from V_EF to V_LOF, rotation, then the transition and climb
  to the screen height with the engine-out climb gradient (the failed engine's windmilling
  drag is not in the aircraft data: left out);
* stop: ``aircraft.recognition_time_s`` at the n - 1 engines' thrust, the aircraft still
  accelerating; its end is the decision speed V1, where brakes (the aircraft's braking model on
  the surface's K and mu_b, ``landing_braking``) and reverse thrust on the n - 1 operating
  engines come on together, down to a stop;
* balanced field length (BFL): the V_EF where go and stop are equal, V1 held within
  [V_mcg, V_LOF] (``aircraft.min_control_speed_kt``, equivalent airspeed; V_R is V_LOF here:
  the toolkit's rotation is flown at the lift-off speed).

On soil, soil drag slows the go case and helps the stop, while braking off the runway is less
effective (the surface's K): the toolkit's soil forces in every phase make the difference.

One case costs three sweeps of the gear solve along the speed axis (all engines to V_LOF, n - 1
engines and braked with reverse to the top speed the recognition can reach), each at the
Chebyshev-Lobatto nodes of its a(V) interpolant (``_groundroll``). Every distance and the BFL
root come from those interpolants: the root-find costs no gear solves, and its gradient is the
implicit function theorem's on go(V_EF) - stop(V_EF) = 0 (``implicit_root``).
"""

from __future__ import annotations

import enum
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._core.numerics import chebyshev_lobatto, composite_gauss_legendre, lobatto_weights
from .._core.roots import bisect, implicit_root
from .._core.shapes import BatchInput
from .._core.status import Status
from .._core.units import FT_S_PER_KNOT, G_FT_S2
from .._core.validate import NON_NEGATIVE, POSITIVE, Rule, check_int_option, is_concrete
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
    roll_detail,
    run_batched,
    with_defaults,
)
from ._fielddist import SCREEN_HEIGHT_RANGE, _sigma, climb_gradient, stall_speed_kt, takeoff_air_distance
from ._gear import _cold_start, thrust_lbf
from ._groundroll import (
    MAX_SPEED_NODES,
    SPEED_NODES,
    _first_failure,
    _roll_integrals,
    _speed_sweep,
    landing_braking,
    roll_conditions,
)
from ._surface import SURFACE_RULES, Surface

#: Bisection steps of the BFL and V1-clamp roots on the interpolants (no gear solves): 2^-52 of V_LOF.
_ROOT_STEPS = 52
#: RK4 steps of the recognition interval (on the n - 1 engines' a(V) interpolant).
_RECOGNITION_STEPS = 8


class Dominated(enum.IntEnum):
    """Which case sets the balanced field length when go and stop do not balance inside [V_mcg, V_LOF]."""

    NONE = 0  #: they balance at the returned V1
    GO = 1  #: go is longer than stop at every allowed V1: the BFL is the go distance at the clamp
    STOP = 2  #: stop is longer at every allowed V1


class EngineFailure(NamedTuple):
    """Accelerate-go / accelerate-stop / balanced field length of one case (every leaf has the broadcast shape).

    ``distance_ft`` is the answer of the function called: the go distance (``accelerate_go``), the
    stop distance (``accelerate_stop``) or the balanced field length, the larger of the two at the
    returned V1 (``balanced_field_length``). A case whose status is not OK has NaN floats and False
    flags; a go whose n - 1 engines cannot reach V_LOF or climb has an infinite go distance.
    """

    distance_ft: jax.Array
    go_distance_ft: jax.Array  #: brake release to the screen height with the engine failed at V_EF [ft]
    stop_distance_ft: jax.Array  #: brake release to a stop after the failure at V_EF [ft]
    engine_failure_speed_kt: jax.Array  #: V_EF, true airspeed [kt]
    v1_kt: jax.Array  #: V1: V_EF plus the recognition interval's acceleration, true airspeed [kt]
    liftoff_speed_kt: jax.Array  #: V_LOF, true airspeed [kt]
    min_control_speed_kt: jax.Array  #: V_mcg as a true airspeed at the day's density [kt]
    engine_out_climb_gradient: jax.Array  #: sin(gamma) at V_TR on n - 1 engines [-]
    can_go: jax.Array  #: the n - 1 engines reach V_LOF from V_EF and climb (bool)
    clamped: jax.Array  #: the BFL's V1 is held at V_mcg or V_LOF (bool)
    dominated: jax.Array  #: ``Dominated`` code (int32)
    status: jax.Array


ENGINE_FAILURE_RULES = {
    "gross_weight_lb": Rule(POSITIVE, 1e5),
    "screen_height_ft": Rule(SCREEN_HEIGHT_RANGE, 50.0),
    "engine_failure_speed_kt": Rule(NON_NEGATIVE, 0.0),
    **CONDITION_RULES,
    **SURFACE_RULES,  # the surface's braking: landings and stops use it, takeoffs carry it
}
_RULE_ITEMS = tuple(ENGINE_FAILURE_RULES.items())


@functools.cache
def _rule(speed_nodes: int):
    """(Lobatto nodes on [0, 1], their barycentric weights, composite Gauss points on [0, 1], weights)."""
    points, weights = composite_gauss_legendre(np.linspace(0.0, 1.0, 9), 6)
    return chebyshev_lobatto(speed_nodes), lobatto_weights(speed_nodes), points, weights


class _Curve(NamedTuple):
    """a(V) of one configuration at the Lobatto nodes of [0, v_top] (ground speed, kt)."""

    v_top: jax.Array
    accel: jax.Array  #: (nodes,) [ft/s^2]
    status: jax.Array


def _sweep(ac, gears, weight, sigma, v_top, wind, slope, speed_nodes, *, thrust_fn, friction, brake):
    nodes = jnp.asarray(_rule(speed_nodes)[0])
    speeds = v_top * nodes
    u0 = _cold_start(ac, weight, speeds[0], sigma, friction, thrust_fn(speeds[0]), slope, wind)
    st = _speed_sweep(
        ac,
        gears,
        weight,
        sigma,
        speeds,
        u0,
        ground_friction=friction,
        thrust_fn=thrust_fn,
        slope=slope,
        headwind=wind,
        brake=brake,
    )
    return _Curve(v_top, st.accel_ft_s2, _first_failure(st.status))


def _interp(curve: _Curve, speed_kt, speed_nodes):
    """The curve's interpolant at ground speeds ``speed_kt`` (any shape; barycentric formula)."""
    nodes, w, _, _ = _rule(speed_nodes)
    t = jnp.asarray(speed_kt)[..., None] / curve.v_top
    diff = t - jnp.asarray(nodes)
    exact = jnp.abs(diff) < 1e-14
    c = jnp.asarray(w) / jnp.where(exact, 1.0, diff)
    smooth = jnp.sum(c * curve.accel, axis=-1) / jnp.sum(c, axis=-1)
    at_node = jnp.sum(jnp.where(exact, curve.accel, 0.0), axis=-1)
    return jnp.where(jnp.any(exact, axis=-1), at_node, smooth)


def _roll(curve: _Curve, v_a, v_b, speed_nodes, braking=False):
    """(distance [ft], time [s], finite) over ground speeds v_a..v_b [kt] on the curve: int V / |a| dV.
    Not finite where a(V) <= 0 accelerating (>= 0 braking) at a point of the rule."""
    _, _, points, weights = _rule(speed_nodes)
    a = _interp(curve, v_a + (v_b - v_a) * jnp.asarray(points), speed_nodes)
    a = -a if braking else a
    distance, time = _roll_integrals(jnp.where(a > 0, a, 1.0), v_b, points, weights, v_start_kt=v_a)
    return distance, time, jnp.all(a > 0)


def _recognition(curve: _Curve, v_ef, t_rec, speed_nodes):
    """(V1 [kt], distance [ft]) after ``t_rec`` seconds from V_EF on the curve (RK4 in time)."""
    h = t_rec / _RECOGNITION_STEPS

    def f(y):
        v, _s = y
        return jnp.stack(
            [_interp(curve, jnp.maximum(v, 0.0), speed_nodes) / FT_S_PER_KNOT, v * FT_S_PER_KNOT]
        )

    def step(_, y):
        k1 = f(y)
        k2 = f(y + 0.5 * h * k1)
        k3 = f(y + 0.5 * h * k2)
        k4 = f(y + h * k3)
        return y + h * (k1 + 2 * k2 + 2 * k3 + k4) / 6.0

    v1, s = jax.lax.fori_loop(0, _RECOGNITION_STEPS, step, jnp.stack([v_ef, jnp.zeros_like(v_ef)]))
    return v1, s


def _bisect(f, lo, hi):
    """Root of a decreasing f on [lo, hi] by bisection (f(lo) > 0 > f(hi) assumed; inf allowed)."""
    a, c = bisect(lambda m: f(m) > 0, lo, hi, _ROOT_STEPS)
    return 0.5 * (a + c)


def _engine_failure_lane(ac, gears, x, ok, options):
    speed_nodes, mode = options
    weight, h = x["gross_weight_lb"], x["screen_height_ft"]
    sigma0 = _sigma(x)
    v_s = stall_speed_kt(ac, weight, sigma0, ac.cl_max_takeoff)
    ok, sigma, wind, slope, v_lof_air = roll_conditions(x, ok, ac.liftoff_speed_ratio * v_s)
    two_engines = ac.n_engines >= 2
    v_ef_air = x["engine_failure_speed_kt"]  # true airspeed
    # V_EF is a true airspeed like V_LOF: it must lie between the wind and V_LOF (the BFL finds its own).
    ef_ok = (v_ef_air <= v_lof_air) & (v_ef_air >= jnp.maximum(wind, 0.0))
    ok = ok & two_engines & (ef_ok | (mode == "bfl"))
    v_lof = v_lof_air - wind  # ground speeds from here on
    frac = jnp.where(two_engines, (ac.n_engines - 1.0) / ac.n_engines, 1.0)
    t_rec = ac.recognition_time_s
    mu_r = ac.mu_rolling

    # The recognition can take the aircraft past V_LOF (a failure near lift-off): the n - 1 engines'
    # and the braked curves reach the fastest it can get, V_LOF + (an upper bound of a) t_rec, with
    # a <= g T / W (the larger thrust of standstill and lift-off).
    t_bound = jnp.maximum(thrust_lbf(ac, wind, sigma), thrust_lbf(ac, v_lof_air, sigma))
    v_top = v_lof + G_FT_S2 * jnp.maximum(t_bound, 0.0) / weight * t_rec / FT_S_PER_KNOT + 1e-3
    friction_b, (tau, grip) = landing_braking(ac, x["brake_effectiveness"], x["mu_braking"])
    zero = jnp.zeros_like(v_lof)
    # The three configurations in one vmapped sweep (one copy of the gear solve in the graph):
    # all engines to V_LOF; n - 1 engines; brakes and reverse on the n - 1 engines.
    configs = (
        jnp.stack([v_lof, v_top, v_top]),  # top speed of the curve [kt]
        jnp.stack([jnp.ones_like(frac), frac, frac]),  # thrust: the share of the engines running
        jnp.array([False, False, True]),  # reverse
        jnp.stack([mu_r + zero, mu_r + zero, friction_b + zero]),
        jnp.stack([zero, zero, tau + zero]),
        jnp.stack([zero, zero, grip + zero]),
    )
    n_curves = 2 if mode == "go" else 3

    def one(top, scale, reverse, friction, tau_c, grip_c):
        def thrust_fn(v):
            return scale * thrust_lbf(ac, v + wind, sigma, reverse=reverse)

        return _sweep(
            ac,
            gears,
            weight,
            sigma,
            top,
            wind,
            slope,
            speed_nodes,
            thrust_fn=thrust_fn,
            friction=friction,
            brake=(tau_c, grip_c),
        )

    curves = jax.vmap(one)(*(c[:n_curves] for c in configs))
    all_eng, out_eng = (jax.tree_util.tree_map(lambda v, i=i: v[i], curves) for i in range(2))
    braked = jax.tree_util.tree_map(lambda v: v[-1], curves)
    status = _first_failure(curves.status)

    # The air distances: rotation at V_LOF, transition and climb on n - 1 engines (to the screen).
    v_tr = ac.transition_speed_ratio * v_s
    all_gradient = climb_gradient(ac, weight, sigma, v_tr)
    sin_gamma = all_gradient - (1.0 - frac) * thrust_lbf(ac, v_tr, sigma) / weight
    s_tr, s_c, _t_air, _arc = takeoff_air_distance(
        v_tr * FT_S_PER_KNOT, sin_gamma, ac.transition_load_factor, h
    )
    air = (s_tr + s_c) * (v_tr - wind) / v_tr + ac.rotation_time_s * v_lof * FT_S_PER_KNOT
    can_take_off = _roll(all_eng, 0.0, v_lof, speed_nodes)[2] & jnp.all(all_eng.accel > 0)

    def go(v_ef):
        s_a, _, f_a = _roll(all_eng, 0.0, v_ef, speed_nodes)
        s_b, _, f_b = _roll(out_eng, v_ef, v_lof, speed_nodes)
        finite = f_a & f_b & (sin_gamma > 0)
        return jnp.where(finite, s_a + s_b + air, jnp.inf)

    def v1_of(v_ef):
        return _recognition(out_eng, v_ef, t_rec, speed_nodes)[0]

    def stop_and_v1(v_ef):
        s_a, _, f_a = _roll(all_eng, 0.0, v_ef, speed_nodes)
        v1, s_r = _recognition(out_eng, v_ef, t_rec, speed_nodes)
        s_b, _, f_b = _roll(braked, 0.0, jnp.clip(v1, 0.0, v_top), speed_nodes, braking=True)
        return jnp.where(f_a & f_b, s_a + s_r + s_b, jnp.inf), v1

    v_mcg = ac.min_control_speed_kt_eas / jnp.sqrt(sigma) - wind  # EAS -> ground speed
    if mode == "bfl":
        lo_v1 = jnp.clip(v_mcg, 0.0, v_lof)  # V_mcg above V_LOF: held at V_LOF
        # V_EF range whose V1 lies in [V_mcg, V_LOF]: V1(V_EF) increases with V_EF.
        ef_lo = jnp.where(v1_of(0.0) >= lo_v1, 0.0, _bisect(lambda v: lo_v1 - v1_of(v), 0.0, v_lof))
        ef_hi = jnp.where(v1_of(0.0) >= v_lof, 0.0, _bisect(lambda v: v_lof - v1_of(v), 0.0, v_lof))
        balance = lambda v: go(v) - stop_and_v1(v)[0]
        g_lo, g_hi = balance(ef_lo), balance(ef_hi)
        stop_wins = g_lo <= 0  # stop longer even at the lowest V1 allowed
        go_wins = g_hi >= 0
        root = _bisect(balance, ef_lo, ef_hi)
        v_ef_plain = jax.lax.stop_gradient(jnp.where(stop_wins, ef_lo, jnp.where(go_wins, ef_hi, root)))
        clamped = stop_wins | go_wins
        bound = jnp.where(stop_wins, lo_v1, v_lof)

        def residual(v):
            return jnp.where(clamped, v1_of(v) - bound, balance(v))

        v_ef = implicit_root(residual, v_ef_plain)
        v_ef = jnp.where(clamped & (v1_of(0.0) >= bound), 0.0, v_ef)  # the clamp at V_EF = 0
        dominated = jnp.where(stop_wins, Dominated.STOP, jnp.where(go_wins, Dominated.GO, Dominated.NONE))
    else:
        v_ef = jnp.clip(v_ef_air - wind, 0.0, v_lof)
        clamped, dominated = jnp.asarray(False), jnp.asarray(Dominated.NONE)

    d_go = go(v_ef)
    d_stop, v1 = stop_and_v1(v_ef) if mode != "go" else (jnp.asarray(jnp.nan), jnp.asarray(jnp.nan))
    answer = {"go": d_go, "stop": d_stop, "bfl": jnp.maximum(d_go, d_stop)}[mode]
    status = jnp.where(ok, status, Status.INVALID_INPUT).astype(jnp.int32)
    good = status == Status.OK
    # A case whose all-engines run cannot reach V_LOF has no takeoff to fail an engine on: inf.
    answer = jnp.where(can_take_off, answer, jnp.inf)
    nan = jnp.nan

    def out(v):
        return jnp.where(good, v, nan)

    return EngineFailure(
        distance_ft=out(answer),
        go_distance_ft=out(jnp.where(can_take_off, d_go, jnp.inf)),
        stop_distance_ft=out(d_stop),
        engine_failure_speed_kt=out(v_ef + wind),
        v1_kt=out(v1 + wind),
        liftoff_speed_kt=out(v_lof_air),
        min_control_speed_kt=out(v_mcg + wind),
        engine_out_climb_gradient=out(sin_gamma),
        can_go=good & can_take_off & jnp.isfinite(d_go),
        clamped=good & clamped,
        dominated=jnp.where(good, dominated, Dominated.NONE).astype(jnp.int32),
        status=status,
    )


@functools.partial(jax.jit, static_argnames=("mode", "all_main", "speed_nodes"))
def engine_failure_batched(aircraft, soil, inputs, tables=None, *, mode, all_main, speed_nodes):
    """All cases of an engine-failure batch, vmapped and jitted; ``mode`` "go", "stop" or "bfl"."""
    defaults = {"screen_height_ft": 50.0, "engine_failure_speed_kt": 0.0}
    inputs = with_defaults(inputs, hard_runway=soil is None and tables is None, **defaults)
    return run_batched(
        aircraft,
        soil,
        inputs,
        tables,
        lane=_engine_failure_lane,
        rules=_RULE_ITEMS,
        all_main=all_main,
        options=(speed_nodes, mode),
    )


def _detail(code, idx):
    """What a bad engine-failure case means: the ground roll's details, and its own V_EF range."""
    if code == Status.INVALID_INPUT:
        return (
            "engine_failure_speed_kt is above this case's lift-off speed V_LOF (or below the headwind), "
            f"or {WIND_DETAIL}"
        )
    return roll_detail(code, idx)


def _engine_failure(
    mode, aircraft, soil, gross_weight_lb, altitude_ft, inflation_psi, v_ef, conditions, options
):
    all_main, speed_nodes, on_error, surface = options
    speed_nodes = check_int_option("speed_nodes", speed_nodes, 3, MAX_SPEED_NODES)
    entry = {"go": "accelerate_go", "stop": "accelerate_stop", "bfl": "balanced_field_length"}[mode]
    if not isinstance(aircraft, Aircraft):
        raise TypeError(f"aircraft must be an Aircraft (see load_aircraft), got {type(aircraft).__name__}")
    if (
        on_error == "raise"
        and is_concrete(aircraft.n_engines)
        and np.any(np.asarray(aircraft.n_engines, float) < 2)
    ):
        raise ValueError(
            f"aircraft.n_engines = {aircraft.n_engines!r}: an engine failure needs at least 2 engines "
            f"({entry} flies the remaining n - 1)"
        )
    conditions = {**conditions, **landing_surface(surface, soil)}
    given = {
        "gross_weight_lb": ("gross_weight_lb", gross_weight_lb),
        "altitude_ft": ("altitude_ft", altitude_ft),
        "inflation_psi": ("inflation_psi", inflation_psi),
        **given_conditions(conditions),
    }
    if mode != "bfl":
        given["engine_failure_speed_kt"] = ("engine_failure_speed_kt", v_ef)
    ac, soil, inputs, tables, eager = prepare(entry, aircraft, soil, given, ENGINE_FAILURE_RULES, on_error)
    out = padded_call(
        engine_failure_batched,
        ac,
        soil,
        inputs,
        tables,
        mode=mode,
        all_main=bool(all_main),
        speed_nodes=speed_nodes,
    )
    return finish(entry, out, eager, _detail)


_DOC_ARGS = """
    Args:
        aircraft, soil: as for ``takeoff_distance`` (soil None: a hard runway).
        gross_weight_lb [lb]; altitude_ft: pressure altitude [ft]; inflation_psi [psi];
        engine_failure_speed_kt: V_EF, true airspeed [kt], between the headwind and V_LOF;
        screen_height_ft, isa_deviation_c, headwind_kt, slope_pct: as for ``takeoff_distance``;
        surface: the ground's braking (``landing_ground_roll``), for the stop.
"""


def accelerate_go(
    aircraft: Aircraft,
    soil: Ground,
    gross_weight_lb: BatchInput,
    altitude_ft: BatchInput,
    inflation_psi: BatchInput,
    *,
    engine_failure_speed_kt: BatchInput,
    screen_height_ft: BatchInput = 50.0,
    isa_deviation_c: BatchInput = 0.0,
    headwind_kt: BatchInput = 0.0,
    slope_pct: BatchInput = 0.0,
    surface: Surface | str | None = None,
    all_main_tires_drag=True,
    speed_nodes=SPEED_NODES,
    on_error="raise",
) -> EngineFailure:
    """Accelerate-go distance [ft]: all engines to V_EF, n - 1 engines to V_LOF and the screen height.

    ``distance_ft`` is infinite where the n - 1 engines cannot reach V_LOF or climb (``can_go``).
    """
    conditions = day(screen_height_ft, isa_deviation_c, headwind_kt, slope_pct)
    options = (all_main_tires_drag, speed_nodes, on_error, surface)
    return _engine_failure(
        "go",
        aircraft,
        soil,
        gross_weight_lb,
        altitude_ft,
        inflation_psi,
        engine_failure_speed_kt,
        conditions,
        options,
    )


def accelerate_stop(
    aircraft: Aircraft,
    soil: Ground,
    gross_weight_lb: BatchInput,
    altitude_ft: BatchInput,
    inflation_psi: BatchInput,
    *,
    engine_failure_speed_kt: BatchInput,
    screen_height_ft: BatchInput = 50.0,
    isa_deviation_c: BatchInput = 0.0,
    headwind_kt: BatchInput = 0.0,
    slope_pct: BatchInput = 0.0,
    surface: Surface | str | None = None,
    all_main_tires_drag=True,
    speed_nodes=SPEED_NODES,
    on_error="raise",
) -> EngineFailure:
    """Accelerate-stop distance [ft]: all engines to V_EF, ``recognition_time_s`` on n - 1 engines to V1,
    then brakes and reverse thrust on the n - 1 operating engines to a stop."""
    conditions = day(screen_height_ft, isa_deviation_c, headwind_kt, slope_pct)
    options = (all_main_tires_drag, speed_nodes, on_error, surface)
    return _engine_failure(
        "stop",
        aircraft,
        soil,
        gross_weight_lb,
        altitude_ft,
        inflation_psi,
        engine_failure_speed_kt,
        conditions,
        options,
    )


def balanced_field_length(
    aircraft: Aircraft,
    soil: Ground,
    gross_weight_lb: BatchInput,
    altitude_ft: BatchInput,
    inflation_psi: BatchInput,
    *,
    screen_height_ft: BatchInput = 50.0,
    isa_deviation_c: BatchInput = 0.0,
    headwind_kt: BatchInput = 0.0,
    slope_pct: BatchInput = 0.0,
    surface: Surface | str | None = None,
    all_main_tires_drag=True,
    speed_nodes=SPEED_NODES,
    on_error="raise",
) -> EngineFailure:
    """Balanced field length: the V_EF (and its V1) where accelerate-go and accelerate-stop are equal.

    V1 is held within [V_mcg, V_LOF]; where go and stop do not balance inside it, ``clamped`` is
    True, ``dominated`` says which is longer at every allowed V1 (``Dominated``), and
    ``distance_ft`` is the larger of the two at the clamp. Differentiable (the root by the
    implicit function theorem).
    """
    conditions = day(screen_height_ft, isa_deviation_c, headwind_kt, slope_pct)
    options = (all_main_tires_drag, speed_nodes, on_error, surface)
    return _engine_failure(
        "bfl", aircraft, soil, gross_weight_lb, altitude_ft, inflation_psi, None, conditions, options
    )


for _f in (accelerate_go, accelerate_stop, balanced_field_length):
    _f.__doc__ += _DOC_ARGS

"""Takeoff and landing distances to the screen height (spec 05-field-performance.md).

The ground roll (``_groundroll``, on soil or a hard runway) is the core; the airborne parts
are the conventional closed forms of Raymer (Aircraft Design, sec. 17.8) and Anderson
(Aircraft Performance and Design, ch. 6), which the Lockheed paper calls "conventional
techniques":

* stall speed V_s = sqrt(2 W / (rho S CL_max)) in the takeoff or landing configuration (true
  airspeed), every other speed a multiple of it (the aircraft's ``*_speed_ratio`` fields), so a
  weight or altitude sweep flies at constant CL, like the sweep's speed rule;
* takeoff: rotation for ``rotation_time_s`` at V_LOF; a transition arc at load factor n at
  V_TR, R = V_TR^2 / (g (n - 1)), up to the climb angle gamma = asin((T - D) / W) at V_TR
  (airborne polar CD = cd0 + gear_cd + flap_cd + K CL^2 at CL = W / (q S), gear down); then a
  straight climb to the screen, unless the arc reaches it first;
* landing: a straight approach at V_A on the glide angle, a flare arc at load factor n_f at
  V_F, R = V_F^2 / (g (n_f - 1)), then the landing ground roll from V_TD (its brake and
  reverse lags are the free roll).

Distances are over the ground: each airborne segment is flown in the air mass and its
horizontal length scaled by ground speed / airspeed (its time times the ground speed).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

from .._core.shapes import BatchInput
from .._core.status import Status
from .._core.units import FT_S_PER_KNOT, G_FT_S2
from .._core.validate import POSITIVE, Range, Rule, check_bool_option, check_int_option
from ._aircraft import Aircraft
from ._atmosphere import SEA_LEVEL_DENSITY_SLUG_FT3, isa
from ._cases import (
    CONDITION_RULES,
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
from ._gear import thrust_lbf
from ._groundroll import (
    LAG_STEPS,
    MAX_LAG_STEPS,
    MAX_SPEED_NODES,
    SPEED_NODES,
    _landing_scalar,
    _takeoff_scalar,
    roll_conditions,
    with_input_status,
)
from ._surface import SURFACE_RULES, Surface

#: Screen (obstacle) heights the model covers [ft]: 0 (ground roll + rotation only) to 200 ft.
SCREEN_HEIGHT_RANGE = Range(0.0, 200.0)

DISTANCE_RULES = {
    "gross_weight_lb": Rule(POSITIVE, 1e5),
    "screen_height_ft": Rule(SCREEN_HEIGHT_RANGE, 50.0),
    **CONDITION_RULES,
    **SURFACE_RULES,  # the surface's braking: landings and stops use it, takeoffs carry it
}
_DISTANCE_RULE_ITEMS = tuple(DISTANCE_RULES.items())


class TakeoffDistance(NamedTuple):
    """Takeoff from brake release to the screen height (every leaf has the broadcast shape).

    A case whose ``status`` is not OK has NaN in every float output and False in every flag; one
    that cannot take off (the roll never reaches V_LOF, or the aircraft cannot climb) has an
    infinite distance.
    """

    distance_ft: jax.Array  #: brake release to the screen height, over the ground [ft]
    ground_roll_ft: jax.Array  #: brake release to lift-off [ft]
    rotation_ft: jax.Array  #: rotation_time_s at the lift-off ground speed [ft]
    air_distance_ft: jax.Array  #: transition + climb, lift-off to the screen [ft]
    time_s: jax.Array  #: brake release to the screen height [s]
    can_take_off: jax.Array  #: the roll reaches V_LOF and the climb gradient is positive (bool)
    stall_speed_kt: jax.Array  #: V_s in the takeoff configuration, true airspeed [kt]
    liftoff_speed_kt: jax.Array  #: V_LOF, true airspeed [kt]
    v2_kt: jax.Array  #: V2 = v2_speed_ratio V_s, true airspeed [kt]
    climb_gradient: jax.Array  #: sin(gamma) = (T - D) / W at V_TR [-]
    cleared_in_transition: jax.Array  #: the transition arc reaches the screen height (bool)
    roll_limit_speed_kt: jax.Array  #: ground speed where the roll's a(V) first reaches 0 (NaN if none)
    ground_roll_time_s: jax.Array  #: brake release to lift-off [s]
    min_accel_g: jax.Array  #: the ground roll's ``min_accel_g``
    max_main_sinkage_in: jax.Array
    max_soil_drag_lb: jax.Array
    marginal: jax.Array  #: the ground roll is marginal (``GroundRoll.marginal``)
    status: jax.Array


class LandingDistance(NamedTuple):
    """Landing from the screen height to a full stop (every leaf has the broadcast shape).

    A case whose ``status`` is not OK has NaN in every float output and False in every flag.
    """

    distance_ft: jax.Array  #: screen height to a stop, over the ground [ft]
    air_distance_ft: jax.Array  #: approach + flare [ft]
    approach_ft: jax.Array
    flare_ft: jax.Array
    ground_roll_ft: jax.Array  #: touchdown to a stop [ft]
    time_s: jax.Array  #: screen height to a stop [s]
    stall_speed_kt: jax.Array  #: V_s in the landing configuration, true airspeed [kt]
    approach_speed_kt: jax.Array  #: V_A [kt TAS]
    touchdown_speed_kt: jax.Array  #: V_TD [kt TAS]
    flare_above_screen: jax.Array  #: the flare starts above the screen height (steep approach) (bool)
    ground_roll_time_s: jax.Array  #: touchdown to a stop [s]
    min_accel_g: jax.Array  #: the ground roll's ``min_accel_g`` (smallest braked deceleration)
    max_main_sinkage_in: jax.Array
    max_soil_drag_lb: jax.Array
    marginal: jax.Array
    status: jax.Array


def stall_speed_kt(aircraft: Aircraft, gross_weight_lb, density_ratio, cl_max):
    """Stall speed [kt, true airspeed] sqrt(2 W / (rho S CL_max)) at a density ratio (elementwise)."""
    rho = SEA_LEVEL_DENSITY_SLUG_FT3 * density_ratio
    return jnp.sqrt(2.0 * gross_weight_lb / (rho * aircraft.wing_area_ft2 * cl_max)) / FT_S_PER_KNOT


def climb_gradient(aircraft: Aircraft, gross_weight_lb, density_ratio, airspeed_kt):
    """sin(gamma) = (T - D) / W in steady flight at ``airspeed_kt`` [kt TAS] after lift-off: all
    engines, gear down, takeoff flaps; CD = cd0 + gear_cd + flap_cd + K CL^2 at CL = W / (q S)."""
    q = 0.5 * SEA_LEVEL_DENSITY_SLUG_FT3 * density_ratio * (airspeed_kt * FT_S_PER_KNOT) ** 2
    qs = q * aircraft.wing_area_ft2
    cl = gross_weight_lb / qs
    cd = aircraft.cd0 + aircraft.gear_cd + aircraft.takeoff_flap_cd + aircraft.induced_drag_factor * cl**2
    thrust = thrust_lbf(aircraft, airspeed_kt, density_ratio)
    return (thrust - qs * cd) / gross_weight_lb


def _arc_to_height(radius_ft, height_ft):
    """(horizontal distance, arc angle [rad]) of a circular arc of radius R, tangent to the level
    path at its start, when it has risen ``height_ft`` (<= R)."""
    h = jnp.minimum(height_ft, radius_ft)
    return jnp.sqrt(h * (2.0 * radius_ft - h)), jnp.arccos(1.0 - h / radius_ft)


def takeoff_air_distance(speed_fts, sin_gamma, load_factor, screen_height_ft):
    """Transition + climb in still air: (transition [ft], climb [ft], time [s], cleared in transition).

    Raymer 17.8: R = V^2 / (g (n - 1)), h_TR = R (1 - cos gamma), s_TR = R sin gamma,
    s_C = (h - h_TR) / tan gamma; if h_TR >= h the arc clears the screen, s_TR = sqrt(R^2 - (R - h)^2).
    ``speed_fts`` is V_TR [ft/s]; ``sin_gamma`` in (0, 1]; elementwise. A case with sin_gamma <= 0
    (no climb) gives inf distances and time.
    """
    climbs = sin_gamma > 0
    s = jnp.clip(jnp.where(climbs, sin_gamma, 0.5), 1e-300, 1.0)
    gamma = jnp.arcsin(s)
    radius = speed_fts**2 / (G_FT_S2 * (load_factor - 1.0))
    h_tr = 2.0 * radius * jnp.sin(0.5 * gamma) ** 2  # R (1 - cos gamma), without cancellation
    in_arc = h_tr >= screen_height_ft
    arc_s, arc_angle = _arc_to_height(radius, screen_height_ft)
    climb_height = jnp.maximum(screen_height_ft - h_tr, 0.0)
    cos_gamma = jnp.sqrt(1.0 - s * s)
    s_tr = jnp.where(in_arc, arc_s, radius * s)
    s_c = jnp.where(in_arc, 0.0, climb_height * cos_gamma / s)
    time = jnp.where(in_arc, radius * arc_angle, radius * gamma + climb_height / s) / speed_fts
    inf = jnp.inf
    return (
        jnp.where(climbs, s_tr, inf),
        jnp.where(climbs, s_c, inf),
        jnp.where(climbs, time, inf),
        climbs & in_arc,
    )


def landing_air_distance(approach_fts, flare_fts, glide_angle_rad, load_factor, screen_height_ft):
    """Approach + flare in still air: (approach [ft], flare [ft], time [s], flare above the screen).

    R = V_F^2 / (g (n_f - 1)), h_F = R (1 - cos theta), s_F = R sin theta, s_A = (h - h_F) / tan theta;
    a flare that starts above the screen (h_F > h) is flown from the screen down:
    s_F = sqrt(R^2 - (R - h)^2). Elementwise.
    """
    radius = flare_fts**2 / (G_FT_S2 * (load_factor - 1.0))
    theta = glide_angle_rad
    h_f = 2.0 * radius * jnp.sin(0.5 * theta) ** 2
    above = h_f > screen_height_ft
    arc_s, arc_angle = _arc_to_height(radius, screen_height_ft)
    descent = jnp.maximum(screen_height_ft - h_f, 0.0)
    s_a = jnp.where(above, 0.0, descent / jnp.tan(theta))
    s_f = jnp.where(above, arc_s, radius * jnp.sin(theta))
    t_a = descent / (approach_fts * jnp.sin(theta))
    t_f = jnp.where(above, radius * arc_angle, radius * theta) / flare_fts
    return s_a, s_f, jnp.where(above, 0.0, t_a) + t_f, above


def _takeoff_lane(ac, gears, x, ok, options):
    speed_nodes, lag_steps, _brakes = options
    weight, h = x["gross_weight_lb"], x["screen_height_ft"]
    sigma0 = _sigma(x)
    v_s = stall_speed_kt(ac, weight, sigma0, ac.cl_max_takeoff)
    v_lof = ac.liftoff_speed_ratio * v_s
    ok, sigma, wind, slope, v_lof = roll_conditions(x, ok, v_lof)
    roll = with_input_status(
        _takeoff_scalar(ac, gears, weight, sigma, v_lof, wind, slope, speed_nodes, lag_steps), ok
    )
    v_tr = ac.transition_speed_ratio * v_s
    sin_gamma = climb_gradient(ac, weight, sigma, v_tr)
    v_tr_fts = v_tr * FT_S_PER_KNOT
    s_tr, s_c, t_air, in_arc = takeoff_air_distance(v_tr_fts, sin_gamma, ac.transition_load_factor, h)
    ground_ratio = (v_tr - wind) / v_tr  # the air mass moves: over the ground, time x ground speed
    rotation = ac.rotation_time_s * (v_lof - wind) * FT_S_PER_KNOT
    air = (s_tr + s_c) * ground_ratio
    can = roll.can_take_off & (sin_gamma > 0)
    good = roll.status == Status.OK
    nan = jnp.nan

    def out(v, fill=nan):
        return jnp.where(good, v, fill)

    return TakeoffDistance(
        distance_ft=out(jnp.where(can, roll.distance_ft + rotation + air, jnp.inf)),
        ground_roll_ft=roll.distance_ft,
        rotation_ft=out(rotation),
        air_distance_ft=out(jnp.where(sin_gamma > 0, air, jnp.inf)),
        time_s=out(jnp.where(can, roll.time_s + ac.rotation_time_s + t_air, jnp.inf)),
        can_take_off=good & can,
        stall_speed_kt=out(v_s),
        liftoff_speed_kt=out(v_lof),
        v2_kt=out(ac.v2_speed_ratio * v_s),
        climb_gradient=out(sin_gamma),
        cleared_in_transition=good & in_arc,
        roll_limit_speed_kt=roll.stall_speed_kt,
        ground_roll_time_s=roll.time_s,
        min_accel_g=roll.min_accel_g,
        max_main_sinkage_in=roll.max_main_sinkage_in,
        max_soil_drag_lb=roll.max_soil_drag_lb,
        marginal=roll.marginal,
        status=roll.status,
    )


def _sigma(x):
    return isa(x["altitude_ft"], x["isa_deviation_c"]).density_ratio


def _landing_lane(ac, gears, x, ok, options):
    speed_nodes, lag_steps, brakes = options
    weight, h = x["gross_weight_lb"], x["screen_height_ft"]
    v_s = stall_speed_kt(ac, weight, _sigma(x), ac.cl_max_landing)
    v_a, v_f = ac.approach_speed_ratio * v_s, ac.flare_speed_ratio * v_s
    ok, sigma, wind, slope, v_td = roll_conditions(x, ok, ac.touchdown_speed_ratio * v_s)
    roll = with_input_status(
        _landing_scalar(
            ac,
            gears,
            weight,
            sigma,
            v_td,
            wind,
            slope,
            speed_nodes,
            lag_steps,
            brakes,
            (x["brake_effectiveness"], x["mu_braking"]),
        ),
        ok,
    )
    theta = jnp.deg2rad(ac.glide_angle_deg)
    s_a, s_f, t_air, above = landing_air_distance(
        v_a * FT_S_PER_KNOT, v_f * FT_S_PER_KNOT, theta, ac.flare_load_factor, h
    )
    approach = s_a * (v_a - wind) / v_a
    flare = s_f * (v_f - wind) / v_f
    good = roll.status == Status.OK
    nan = jnp.nan

    def out(v):
        return jnp.where(good, v, nan)

    return LandingDistance(
        distance_ft=out(approach + flare + roll.distance_ft),
        air_distance_ft=out(approach + flare),
        approach_ft=out(approach),
        flare_ft=out(flare),
        ground_roll_ft=roll.distance_ft,
        time_s=out(t_air + roll.time_s),
        stall_speed_kt=out(v_s),
        approach_speed_kt=out(v_a),
        touchdown_speed_kt=out(v_td),
        flare_above_screen=good & above,
        ground_roll_time_s=roll.time_s,
        min_accel_g=roll.min_accel_g,
        max_main_sinkage_in=roll.max_main_sinkage_in,
        max_soil_drag_lb=roll.max_soil_drag_lb,
        marginal=roll.marginal,
        status=roll.status,
    )


@functools.partial(jax.jit, static_argnames=("landing", "all_main", "speed_nodes", "lag_steps", "brakes"))
def distance_batched(
    aircraft, soil, inputs, tables=None, *, landing, all_main, speed_nodes, lag_steps, brakes=True
):
    """All cases of a batch of distances to the screen height, vmapped and jitted (the sweep's entry);
    ``brakes`` (landing): False for reverse thrust only."""
    inputs = with_defaults(inputs, hard_runway=soil is None and tables is None, screen_height_ft=50.0)
    return run_batched(
        aircraft,
        soil,
        inputs,
        tables,
        lane=_landing_lane if landing else _takeoff_lane,
        rules=_DISTANCE_RULE_ITEMS,
        all_main=all_main,
        options=(speed_nodes, lag_steps, bool(brakes)),
    )


def _distance(landing, aircraft, soil, gross_weight_lb, altitude_ft, inflation_psi, conditions, options):
    all_main, speed_nodes, lag_steps, on_error, brakes = options
    speed_nodes = check_int_option("speed_nodes", speed_nodes, 3, MAX_SPEED_NODES)
    lag_steps = check_int_option("lag_steps", lag_steps, 1, MAX_LAG_STEPS)
    brakes = check_bool_option("brakes", brakes)
    entry = "landing_distance" if landing else "takeoff_distance"
    given = {
        "gross_weight_lb": ("gross_weight_lb", gross_weight_lb),
        "altitude_ft": ("altitude_ft", altitude_ft),
        "inflation_psi": ("inflation_psi", inflation_psi),
        **given_conditions(conditions),
    }
    ac, soil, inputs, tables, eager = prepare(entry, aircraft, soil, given, DISTANCE_RULES, on_error)
    out = padded_call(
        distance_batched,
        ac,
        soil,
        inputs,
        tables,
        landing=landing,
        all_main=bool(all_main),
        speed_nodes=speed_nodes,
        lag_steps=lag_steps,
        brakes=brakes,
    )
    return finish(entry, out, eager)


def takeoff_distance(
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
    all_main_tires_drag=True,
    speed_nodes=SPEED_NODES,
    lag_steps=LAG_STEPS,
    on_error="raise",
) -> TakeoffDistance:
    """Takeoff distance from brake release to ``screen_height_ft`` (spec 05), on soil or a hard runway.

    Ground roll (Eqs. 24-26, ``takeoff_ground_roll``) to V_LOF = liftoff_speed_ratio x V_s; then
    rotation for ``aircraft.rotation_time_s`` at V_LOF; the transition arc at
    ``transition_load_factor`` and V_TR = transition_speed_ratio x V_s; a straight climb at
    gamma = asin((T - D) / W) at V_TR to the screen (Raymer, Aircraft Design, sec. 17.8). V_s is
    the stall speed with ``cl_max_takeoff`` at the day's density. The bundled C-130E uses the
    military ratios 1.1 / 1.15 / 1.2, 3 s of rotation and n = 1.2 (data/c130e_reference.toml).

    Args:
        aircraft, soil: as for ``takeoff_ground_roll`` (soil None: a hard runway).
        gross_weight_lb [lb]; altitude_ft: pressure altitude [ft]; inflation_psi [psi];
        screen_height_ft: obstacle height [ft] in [0, 200] (50 military, 35 FAR 25); 0 leaves the
            ground roll plus the rotation;
        isa_deviation_c [deg C], headwind_kt [kt, tailwind negative], slope_pct [%, uphill
            positive]: the day's conditions, as in ``takeoff_ground_roll``.

    Every numeric input broadcasts; each output has the broadcast shape (``TakeoffDistance``).
    ``can_take_off`` is False, with an infinite distance, when the roll cannot reach V_LOF
    (``roll_limit_speed_kt`` says where it stalls) or the climb gradient is not positive.
    Differentiable with respect to every float input.
    """
    conditions = day(screen_height_ft, isa_deviation_c, headwind_kt, slope_pct)
    options = (all_main_tires_drag, speed_nodes, lag_steps, on_error, True)
    return _distance(False, aircraft, soil, gross_weight_lb, altitude_ft, inflation_psi, conditions, options)


def landing_distance(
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
    all_main_tires_drag=True,
    speed_nodes=SPEED_NODES,
    lag_steps=LAG_STEPS,
    on_error="raise",
    brakes: bool = True,
    surface: Surface | str | None = None,
) -> LandingDistance:
    """Landing distance from ``screen_height_ft`` to a full stop (spec 05), on soil or a hard runway.

    A straight approach at V_A = approach_speed_ratio x V_s on ``glide_angle_deg``; a flare arc at
    ``flare_load_factor`` and V_F = flare_speed_ratio x V_s down to touchdown; then the landing
    ground roll (``landing_ground_roll``: its brake and reverse lags are the free roll) from
    V_TD = touchdown_speed_ratio x V_s (Raymer 17.9; Anderson ch. 6). V_s is the stall speed with
    ``cl_max_landing``. The bundled C-130E uses the military 1.2 / 1.15 / 1.1, n_f = 1.2 and a
    3 degree glide. Arguments as for ``takeoff_distance``; the output is a ``LandingDistance``.
    ``brakes=False``: reverse thrust only; ``surface``: the ground's braking (``landing_ground_roll``).
    """
    conditions = {
        **day(screen_height_ft, isa_deviation_c, headwind_kt, slope_pct),
        **landing_surface(surface, soil),
    }
    options = (all_main_tires_drag, speed_nodes, lag_steps, on_error, brakes)
    return _distance(True, aircraft, soil, gross_weight_lb, altitude_ft, inflation_psi, conditions, options)

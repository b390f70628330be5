"""Takeoff and landing ground rolls on soil (spec 02-ground-roll.md).

At each ground speed the gear equilibrium (``_gear``) gives the acceleration
a(V). The ground roll is s = int V / a(V) dV and t = int 1 / a(V) dV. a(V) is
bounded and smooth between Model A's regime changes (kinks where a tire reaches
its critical speed or unflattens), 1 / a(V) is not where a gets small, so a(V)
is solved at Chebyshev-Lobatto speeds and interpolated (barycentric formula), and the
integrals of the interpolant are taken with a 48-point composite Gauss-Legendre
rule: the expensive gear solves scale with the node count only. The solves run
in order of speed in a ``lax.scan``, each warm-started from the previous one.
The landing's time lags are integrated in time first (RK4, same warm starts).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._core.numerics import barycentric_matrix, chebyshev_lobatto, composite_gauss_legendre, lobatto_weights
from .._core.shapes import BatchInput
from .._core.status import Status
from .._core.units import FT_S_PER_KNOT, G_FT_S2
from .._core.validate import POSITIVE, OneOf, Rule, check_bool_option, check_int_option
from ..model_a._params import BekkerSoil
from ..model_b._layer import ViscoelasticSoil
from ..model_b._soiltable import GearTables
from ._aircraft import TORQUE_BRAKING, Aircraft
from ._atmosphere import isa
from ._cases import (
    CONDITION_RULES,
    finish,
    given_conditions,
    landing_surface,
    padded_call,
    prepare,
    roll_detail,
    run_batched,
    with_defaults,
)
from ._gear import _cold_start, _gear_step, thrust_lbf
from ._surface import SURFACE_RULES, Surface


@functools.cache
def speed_rule(speed_nodes: int):
    """(Chebyshev-Lobatto nodes on [0, 1], interpolation matrix to the rule's points, points, weights).

    ``matrix @ f(nodes)`` is the polynomial interpolant of f at the 48 points of a
    composite Gauss-Legendre rule (8 panels x 6), whose weights integrate it.
    """
    nodes = chebyshev_lobatto(speed_nodes)
    points, weights = composite_gauss_legendre(np.linspace(0.0, 1.0, 9), 6)
    return nodes, barycentric_matrix(nodes, lobatto_weights(speed_nodes), points), points, weights


#: A roll whose smallest acceleration along the way (takeoff) or deceleration (landing) is below this
#: fraction of g is flagged ``marginal``: there 1 % of the weight in extra drag changes the local
#: acceleration by half or more, so the distance is as uncertain as the soil data (documented in the README).
MARGINAL_ACCEL_G = 0.02


class GroundRoll(NamedTuple):
    """Result of a takeoff or landing ground roll (every leaf has the broadcast shape).

    A case whose ``status`` is not OK has NaN in every float output and False in every flag.
    """

    distance_ft: jax.Array  #: ground roll [ft]; inf if the aircraft cannot take off
    time_s: jax.Array  #: ground-roll time [s]; inf if it cannot take off
    can_take_off: jax.Array  #: takeoff: a(V) > 0 all the way to lift-off; landing: status OK
    stall_speed_kt: jax.Array  #: takeoff: first speed where a(V) <= 0 (NaN if none)
    max_main_sinkage_in: jax.Array
    max_soil_drag_lb: jax.Array  #: largest total soil drag of all tires along the roll
    min_accel_g: jax.Array  #: smallest |acceleration| along the roll as a fraction of g (takeoff: may be < 0)
    marginal: jax.Array  #: OK and finite, but min_accel_g < MARGINAL_ACCEL_G (bool)
    status: jax.Array


def _masked(out: GroundRoll) -> GroundRoll:
    """NaN floats and False flags wherever the status is not OK; the marginal flag from min_accel_g."""
    good = out.status == Status.OK
    nan = jnp.asarray(jnp.nan)
    finite = good & jnp.isfinite(out.distance_ft)
    return out._replace(
        distance_ft=jnp.where(good, out.distance_ft, nan),
        time_s=jnp.where(good, out.time_s, nan),
        can_take_off=good & out.can_take_off,
        stall_speed_kt=jnp.where(good, out.stall_speed_kt, nan),
        max_main_sinkage_in=jnp.where(good, out.max_main_sinkage_in, nan),
        max_soil_drag_lb=jnp.where(good, out.max_soil_drag_lb, nan),
        min_accel_g=jnp.where(good, out.min_accel_g, nan),
        marginal=finite & (out.min_accel_g < MARGINAL_ACCEL_G),
        status=out.status.astype(jnp.int32),
    )


def _first_failure(statuses):
    """The status of the roll: that of its first gear solve (in the order the roll meets them) that is not OK.

    A tire overloaded at 10 kt makes the roll OVERLOAD, whatever the solves
    warm-started from that broken state do further on.
    """
    bad = statuses != Status.OK
    return jnp.where(jnp.any(bad), statuses[jnp.argmax(bad)], Status.OK).astype(jnp.int32)


def _roll_integrals(accel_magnitude, v_top_kt, points, weights, v_start_kt=0.0):
    """(s [ft], t [s]) = (int V / |a| dV, int dV / |a|) over [v_start, v_top] from |a| at the rule's
    points (on [0, 1], mapped to the interval)."""
    span_fts = (v_top_kt - v_start_kt) * FT_S_PER_KNOT
    speed_fts = v_start_kt * FT_S_PER_KNOT + span_fts * jnp.asarray(points)
    distance = jnp.sum(weights * span_fts * speed_fts / accel_magnitude)
    time = jnp.sum(weights * span_fts / accel_magnitude)
    return distance, time


SPEED_NODES = 25
LAG_STEPS = 4
MAX_SPEED_NODES = 129
MAX_LAG_STEPS = 64


def _extrapolation_ratio(v, v1, v0):
    """(v - v1) / (v1 - v0): how far past the last speed v1 a warm start extrapolates the solutions at
    v0 and v1 linearly (0 where the two speeds coincide, as at the first solve)."""
    step = v1 - v0
    return jnp.where(step != 0, (v - v1) / jnp.where(step != 0, step, 1.0), 0.0)


def _speed_sweep(
    ac, gears, weight, sigma, speeds, u0, *, ground_friction, thrust_fn, slope, headwind, brake=None
):
    """Gear states at ground speeds ``speeds`` (in the order given), each solve warm-started by
    linear extrapolation from the two before it. ``brake``: Eq. 27's (tau, grip) (``_gear._airframe``)."""

    def body(carry, v):
        u1, u0, v1, v0 = carry
        ratio = _extrapolation_ratio(v, v1, v0)
        state, u = _gear_step(
            ac,
            gears,
            weight,
            v,
            sigma,
            ground_friction=ground_friction,
            thrust=thrust_fn(v),
            slope=slope,
            u0=u1 + (u1 - u0) * ratio,
            headwind_kt=headwind,
            brake=brake,
        )
        # After its first failed solve a roll's answer is settled (``_first_failure``): a NaN
        # warm start makes the later solves of that lane free (no iterations).
        u = jnp.where(state.status == Status.OK, u, jnp.nan)
        return (u, u1, v, v1), state

    _, states = jax.lax.scan(body, (u0, u0, speeds[0], speeds[0]), speeds)
    return states


def _takeoff_scalar(ac, gears, weight, sigma, v_lof_air, headwind, slope, speed_nodes, lag_steps):
    """Takeoff roll of one case from rest to the lift-off airspeed ``v_lof_air`` [kt TAS], in a
    ``headwind`` [kt]: the roll ends at the ground speed v_lof_air - headwind (> 0, checked by the
    caller). ``sigma`` is the density ratio, ``slope`` rise/run."""
    del lag_steps
    v_lof = v_lof_air - headwind
    nodes = speed_rule(speed_nodes)[0]
    speeds = v_lof * jnp.asarray(nodes)

    def thrust_fn(v):
        return thrust_lbf(ac, v + headwind, sigma)  # the propellers see the airspeed

    u0 = _cold_start(ac, weight, speeds[0], sigma, ac.mu_rolling, thrust_fn(speeds[0]), slope, headwind)
    states = _speed_sweep(
        ac,
        gears,
        weight,
        sigma,
        speeds,
        u0,
        ground_friction=ac.mu_rolling,
        thrust_fn=thrust_fn,
        slope=slope,
        headwind=headwind,
    )
    drags = states.nose_soil_drag_lb + states.main_soil_drag_lb
    return _takeoff_result(
        v_lof, states.accel_ft_s2, states.main_sinkage_in, drags, states.status, speed_nodes
    )


def _takeoff_result(v_lof, a_nodes, sinks, drags, statuses, speed_nodes) -> GroundRoll:
    """The takeoff roll to the lift-off ground speed ``v_lof`` [kt] from the gear states at its speed
    nodes (ascending): acceleration [ft/s^2], main-gear sinkage [in], soil drag [lb], status."""
    _, matrix, points, w = speed_rule(speed_nodes)
    a = jnp.asarray(matrix) @ a_nodes
    # a(V) on a fine ascending grid from V = 0 (the first Lobatto node) for the stall search.
    a_grid = jnp.concatenate([a_nodes[:1], a])
    v_grid = v_lof * jnp.concatenate([jnp.zeros(1), jnp.asarray(points)])
    positive = a_grid > 0
    can = jnp.all(positive) & jnp.all(a_nodes > 0)
    distance, time = _roll_integrals(jnp.where(a > 0, a, 1.0), v_lof, points, w)
    # First grid speed where a <= 0, refined by linear interpolation with the one before it.
    first = jnp.argmax(~positive)
    prev = jnp.maximum(first - 1, 0)
    a0, v0 = a_grid[prev], v_grid[prev]
    a1, v1 = a_grid[first], v_grid[first]
    stall = jnp.where(first > 0, v0 + a0 * (v1 - v0) / jnp.where(a0 != a1, a0 - a1, 1.0), 0.0)
    status = _first_failure(statuses)
    return GroundRoll(  # masked by the caller (_masked)
        distance_ft=jnp.where(can, distance, jnp.inf),
        time_s=jnp.where(can, time, jnp.inf),
        can_take_off=can,
        stall_speed_kt=jnp.where(can, jnp.nan, stall),
        max_main_sinkage_in=jnp.max(sinks),
        max_soil_drag_lb=jnp.max(drags),
        min_accel_g=jnp.minimum(jnp.min(a_grid), jnp.min(a_nodes)) / G_FT_S2,
        marginal=jnp.asarray(False),
        status=status,
    )


class _Stage(NamedTuple):
    """One step of the landing scan: an RK4 stage of a lag phase, or a node of the final phase."""

    h: jax.Array  #: RK4 time step [s] (lag phases)
    brakes: jax.Array
    reverse: jax.Array
    c: jax.Array  #: RK4 stage fraction of the step
    weight: jax.Array  #: RK4 stage weight
    last: jax.Array  #: the 4th stage: advance the state
    final: jax.Array  #: a final-phase node (brakes and reverse), at speed t_node x v_end
    t_node: jax.Array


class _Carry(NamedTuple):
    v: jax.Array  #: speed at the start of the RK4 step [kt]
    s: jax.Array  #: distance [ft]
    kv: jax.Array  #: dV/dt of the last stage [kt/s]
    ks: jax.Array  #: ds/dt of the last stage [ft/s]
    dv: jax.Array  #: RK4 increments so far
    ds: jax.Array
    u: jax.Array  #: gear solution of the last stage (warm start)
    u_prev: jax.Array
    v_prev: jax.Array  #: speeds of the last two stages (extrapolated warm starts)
    v_prev2: jax.Array


def _brake_delay_s(ac, brakes: bool):
    """Touchdown to brake application [s]; without brakes the reverse thrust's lag is the only one."""
    return ac.brake_delay_s if brakes else ac.reverse_delay_s


def _landing_schedule(ac, lag_steps: int, nodes, brakes: bool = True) -> _Stage:
    """The scan's stages: lag phases in time, [0, t1) neither, [t1, t2) whichever of brakes and reverse
    comes first, ``lag_steps`` RK4 steps each; then the final phase at the speed nodes, fastest first.
    Without brakes the only lag is the reverse thrust's (the second phase has zero length)."""
    t_b, t_r = _brake_delay_s(ac, brakes), ac.reverse_delay_s
    t1, t2 = jnp.minimum(t_b, t_r), jnp.maximum(t_b, t_r)
    n, m = lag_steps, len(nodes)
    h = jnp.concatenate([jnp.full(n, t1 / n), jnp.full(n, (t2 - t1) / n)])
    braked = jnp.concatenate([jnp.zeros(n, bool), jnp.full(n, t_b <= t_r)])
    reverse = jnp.concatenate([jnp.zeros(n, bool), jnp.full(n, t_r < t_b)])
    reps, tiles = (lambda x: jnp.repeat(x, 4)), (lambda x: jnp.tile(x, 2 * n))
    lag = _Stage(
        reps(h),
        reps(braked),
        reps(reverse),
        tiles(jnp.array([0.0, 0.5, 0.5, 1.0])),
        tiles(jnp.array([1.0, 2.0, 2.0, 1.0]) / 6.0),
        tiles(jnp.arange(4) == 3),
        jnp.zeros(8 * n, bool),
        jnp.zeros(8 * n),
    )
    final = _Stage(
        jnp.zeros(m),
        jnp.zeros(m, bool),
        jnp.zeros(m, bool),
        jnp.zeros(m),
        jnp.zeros(m),
        jnp.zeros(m, bool),
        jnp.ones(m, bool),
        jnp.asarray(nodes[::-1]),
    )
    return jax.tree_util.tree_map(lambda x, y: jnp.concatenate([x, y]), lag, final)


def landing_braking(ac, brake_effectiveness, mu_braking, brakes: bool = True):
    """(ground friction coefficient, (tau [lb], grip)) once the brakes are on, on a surface of
    effectiveness K and friction mu_b (``Surface``).

    Eq. 28 (``ac.torque_braking`` 0): K mu_b (W - L) replaces the rolling friction mu_r (W - L).
    Eq. 27 (1): rolling friction stays, and the brakes add tau / cos(theta_m), tau = K n_b 12 BQ / r_m
    (BQ [ft lb] per braked wheel, r_m [in]), at most K mu_b x the braked wheels' share of the main
    load (``_gear._brake_force``). ``brakes`` False: free rolling, no brake force.
    """
    if not brakes:
        return ac.mu_rolling, (0.0, 0.0)
    torque = ac.torque_braking == TORQUE_BRAKING
    k_mu = brake_effectiveness * mu_braking
    tau = brake_effectiveness * ac.main_braked_tires * 12.0 * ac.brake_torque_ft_lb / ac.main_radius_in
    grip = k_mu * ac.main_braked_tires / ac.main_tires
    return jnp.where(torque, ac.mu_rolling, k_mu), (jnp.where(torque, tau, 0.0), jnp.where(torque, grip, 0.0))


def _landing_scalar(
    ac,
    gears,
    weight,
    sigma,
    v_td_air,
    headwind,
    slope,
    speed_nodes,
    lag_steps,
    brakes=True,
    surface=(1.0, 0.8),
):
    """Landing roll of one case from the touchdown airspeed ``v_td_air`` [kt TAS] to rest, in a
    ``headwind`` [kt] (touchdown ground speed v_td_air - headwind > 0, checked by the caller).
    ``brakes`` False: reverse thrust only, the wheels rolling free (mu_r) all the way. ``surface``:
    (K, mu_b) of the ground (``Surface``)."""
    args = (ac, gears, weight, sigma, v_td_air - headwind, headwind, slope, speed_nodes, lag_steps)
    end, outputs = _landing_scan(*args, brakes, surface)
    return _landing_result(ac, end, outputs, speed_nodes, lag_steps, brakes)


def _either_scalar(
    ac,
    gears,
    weight,
    sigma,
    v_air,
    headwind,
    slope,
    speed_nodes,
    lag_steps,
    landing,
    brakes=True,
    surface=(1.0, 0.8),
):
    """A landing from the touchdown airspeed ``v_air`` where ``landing`` (a traced bool), else a takeoff
    to that lift-off airspeed: the case's answer is ``_landing_scalar``'s or ``_takeoff_scalar``'s.

    Both run as one scan, the landing's, whose first ``speed_nodes`` stages are the takeoff's speed
    nodes in a takeoff lane (its later stages repeat the lift-off solve from its own answer, which
    converges at once; a NaN warm start, free, made every reverse-mode gradient of the batch NaN):
    so a program with both operations holds one copy of the gear solve, not two. Compile time grows
    with the copies (a Model A calibration's takeoff and landing programs compile in 10-11 s each on
    the 2-core CPU, and together take about 14 s of the first fit). A takeoff lane solves its gear
    with the Eq. 27 brake terms at tau = grip = 0 (``_takeoff_scalar``: without them), which add
    exact zeros.
    """
    v_ground = v_air - headwind
    args = (ac, gears, weight, sigma, v_ground, headwind, slope, speed_nodes, lag_steps)
    end, outputs = _landing_scan(*args, brakes, surface, takeoff=~landing)
    m = speed_nodes
    takeoff = _takeoff_result(v_ground, *(o[:m] for o in outputs), speed_nodes)
    landed = _landing_result(ac, end, outputs, speed_nodes, lag_steps, brakes)
    return jax.tree_util.tree_map(lambda x, y: jnp.where(landing, x, y), landed, takeoff)


def _landing_scan(
    ac, gears, weight, sigma, v_td, headwind, slope, speed_nodes, lag_steps, brakes, surface, takeoff=None
):
    """The landing's stages from the touchdown ground speed ``v_td`` [kt]: (final carry, per stage
    (acceleration [ft/s^2], main-gear sinkage [in], soil drag [lb], status)).

    ``takeoff`` (a traced bool, ``_either_scalar``): where True, the first ``speed_nodes`` stages are a
    takeoff's gear solves at v_td x its ascending speed nodes, the rest repeats of the last one."""
    braking, (tau, grip) = landing_braking(ac, *surface, brakes)
    nodes = speed_rule(speed_nodes)[0]

    def accel(v_kt, friction, thrust, brake, u):
        return _gear_step(
            ac,
            gears,
            weight,
            v_kt,
            sigma,
            ground_friction=friction,
            thrust=thrust,
            slope=slope,
            u0=u,
            headwind_kt=headwind,
            brake=brake,
        )

    # Lag phases by RK4 on (V [kt], s [ft]), then the final phase (brakes and reverse) from v_end
    # down to rest at Chebyshev-Lobatto speeds. All of it is ONE scan over stages, so that the
    # compiled graph holds one copy of the gear solve.
    def stage(c: _Carry, xs):
        x, to_node = xs
        v_end = jnp.maximum(c.v, 0.0)
        v_eval = jnp.where(x.final, v_end * x.t_node, jnp.maximum(c.v + x.c * x.h * c.kv, 0.0))
        # Final phase: warm start extrapolated linearly from the two previous speeds.
        ratio = jnp.where(x.final, _extrapolation_ratio(v_eval, c.v_prev, c.v_prev2), 0.0)
        guess = c.u + (c.u - c.u_prev) * jnp.clip(ratio, -2.0, 2.0)
        on, reverse = x.brakes | x.final, x.reverse | x.final
        friction = jnp.where(on, braking, ac.mu_rolling)
        thrust = jnp.where(reverse, thrust_lbf(ac, v_eval + headwind, sigma, reverse=True), 0.0)
        brake = (jnp.where(on, tau, 0.0), jnp.where(on, grip, 0.0))
        if takeoff is not None:
            # A takeoff lane: its speed nodes in order, warm-started as ``_speed_sweep`` does.
            v_to = v_td * to_node
            ratio_to = _extrapolation_ratio(v_to, c.v_prev, c.v_prev2)
            guess_to = c.u + (c.u - c.u_prev) * ratio_to  # a repeat (ratio 0): the last answer
            v_eval, guess = jnp.where(takeoff, v_to, v_eval), jnp.where(takeoff, guess_to, guess)
            friction = jnp.where(takeoff, ac.mu_rolling, friction)
            thrust = jnp.where(takeoff, thrust_lbf(ac, v_eval + headwind, sigma), thrust)
            brake = tuple(jnp.where(takeoff, 0.0, b) for b in brake)
        st, u_new = accel(v_eval, friction, thrust, brake, guess)
        u_new = jnp.where(st.status == Status.OK, u_new, jnp.nan)  # settled after a failure (_speed_sweep)
        kv, ks = st.accel_ft_s2 / FT_S_PER_KNOT, v_eval * FT_S_PER_KNOT
        dv, ds = c.dv + x.weight * x.h * kv, c.ds + x.weight * x.h * ks
        # After the 4th stage of an RK4 step, advance the state and reset the increments.
        v0, s0 = jnp.where(x.last, c.v + dv, c.v), jnp.where(x.last, c.s + ds, c.s)
        dv, ds = jnp.where(x.last, 0.0, dv), jnp.where(x.last, 0.0, ds)
        out = (st.accel_ft_s2, st.main_sinkage_in, st.nose_soil_drag_lb + st.main_soil_drag_lb, st.status)
        return _Carry(v0, s0, kv, ks, dv, ds, u_new, c.u, v_eval, c.v_prev), out

    inputs = _landing_schedule(ac, lag_steps, nodes, brakes)
    extra = inputs.final.shape[0] - speed_nodes  # the lag phases' stages
    to_nodes = jnp.asarray(np.concatenate([nodes, np.full(extra, nodes[-1])]))
    zero = jnp.zeros_like(v_td)
    u0 = _cold_start(ac, weight, v_td, sigma, ac.mu_rolling, zero, slope, headwind)
    v_start = v_td
    if takeoff is not None:
        v0_to = v_td * nodes[0]
        u0_to = _cold_start(
            ac, weight, v0_to, sigma, ac.mu_rolling, thrust_lbf(ac, v0_to + headwind, sigma), slope, headwind
        )
        u0, v_start = jnp.where(takeoff, u0_to, u0), jnp.where(takeoff, v0_to, v_td)
    init = _Carry(v_td, zero, zero, zero, zero, zero, u0, u0, v_start, v_start)
    return jax.lax.scan(stage, init, (inputs, to_nodes))


def _landing_result(ac, end: _Carry, outputs, speed_nodes, lag_steps, brakes) -> GroundRoll:
    """The landing roll from ``_landing_scan``'s final carry and per-stage outputs."""
    accels, sinks, drags, statuses = outputs
    _, matrix, points, w = speed_rule(speed_nodes)
    t2 = jnp.maximum(_brake_delay_s(ac, brakes), ac.reverse_delay_s)
    n = lag_steps
    v, s = end.v, end.s
    stopped_in_lag = v <= 0
    v_end = jnp.maximum(v, 0.0)
    a_nodes = accels[8 * n :][::-1]
    a = jnp.asarray(matrix) @ a_nodes
    decelerates = jnp.all(a < 0) & jnp.all(a_nodes[1:] < 0)
    a_safe = jnp.where(a < 0, -a, 1.0)
    s_final, t_final = _roll_integrals(a_safe, v_end, points, w)
    status = _first_failure(statuses)
    distance = jnp.where(stopped_in_lag, s, s + s_final)
    time = jnp.where(stopped_in_lag, t2, t2 + t_final)
    finite = decelerates | stopped_in_lag
    # Deceleration of the final (braked, reversed) phase; the lag phases coast by design.
    min_decel = jnp.where(stopped_in_lag, jnp.inf, jnp.minimum(jnp.min(-a), jnp.min(-a_nodes[1:])))
    return GroundRoll(  # masked by the caller (_masked)
        distance_ft=jnp.where(finite, distance, jnp.inf),
        time_s=jnp.where(finite, time, jnp.inf),
        can_take_off=jnp.asarray(True),
        stall_speed_kt=jnp.asarray(jnp.nan),
        max_main_sinkage_in=jnp.max(sinks),
        max_soil_drag_lb=jnp.max(drags),
        min_accel_g=min_decel / G_FT_S2,
        marginal=jnp.asarray(False),
        status=status,
    )


#: The inputs of a ground roll: allowed range and the safe case of an invalid lane. The speed is the
#: lift-off or touchdown true airspeed.
ROLL_RULES = {
    "gross_weight_lb": Rule(POSITIVE, 1e5),
    "speed_kt": Rule(POSITIVE, 80.0),
    **CONDITION_RULES,
    **SURFACE_RULES,  # the surface's braking: landings and stops use it, takeoffs carry it
}
_ROLL_RULE_ITEMS = tuple(ROLL_RULES.items())
#: ``either_ground_roll``'s inputs: a roll's, and which operation each case is.
_EITHER_RULE_ITEMS = (*_ROLL_RULE_ITEMS, ("landing", Rule(OneOf((0.0, 1.0), ("takeoff", "landing")), 0.0)))
_detail = roll_detail


def roll_conditions(x, ok, speed_kt):
    """(ok, sigma, headwind [kt], slope rise/run, airspeed [kt]) of one case whose lift-off or touchdown
    true airspeed is ``speed_kt``: the case is also invalid where the wind leaves no positive ground
    speed (a tailwind) or blows faster than the aircraft flies (a headwind); such a lane runs the
    safe no-wind case."""
    moving = speed_kt - x["headwind_kt"] > 0
    ok = ok & moving
    headwind = jnp.where(ok, x["headwind_kt"], 0.0)
    speed = jnp.where(ok, speed_kt, jnp.where(moving, speed_kt, 80.0))
    sigma = isa(x["altitude_ft"], x["isa_deviation_c"]).density_ratio
    return ok, sigma, headwind, x["slope_pct"] / 100.0, speed


def _roll_lane(ac, gears, x, ok, options):
    landing, speed_nodes, lag_steps, brakes = options
    ok, sigma, headwind, slope, speed = roll_conditions(x, ok, x["speed_kt"])
    args = (ac, gears, x["gross_weight_lb"], sigma, speed, headwind, slope, speed_nodes, lag_steps)
    braking = (x["brake_effectiveness"], x["mu_braking"])
    if landing is None:  # per case (either_ground_roll)
        out = _either_scalar(*args, x["landing"] > 0.5, brakes, braking)
    else:
        out = _landing_scalar(*args, brakes, braking) if landing else _takeoff_scalar(*args)
    return with_input_status(out, ok)


def with_input_status(roll: GroundRoll, ok) -> GroundRoll:
    """The roll, masked (``_masked``), with INVALID_INPUT where the inputs are not valid (before its own status)."""
    return _masked(roll._replace(status=jnp.where(ok, roll.status, Status.INVALID_INPUT)))


@functools.partial(jax.jit, static_argnames=("landing", "all_main", "speed_nodes", "lag_steps", "brakes"))
def _ground_roll_batched(
    aircraft: Aircraft,
    soil,
    inputs: dict,
    tables=None,
    *,
    landing,
    all_main,
    speed_nodes,
    lag_steps,
    brakes=True,
):
    """All cases of one ground-roll batch, vmapped and jitted (``run_batched`` with the roll lane).

    ``inputs`` is a dict of the ``ROLL_RULES`` names; the conditions left out are the standard
    day, no wind and a level field. ``brakes`` (landing): False for reverse thrust only.
    ``landing`` None: each case's operation from ``inputs["landing"]`` (``either_ground_roll``).
    """
    inputs = with_defaults(inputs, hard_runway=soil is None and tables is None)
    return run_batched(
        aircraft,
        soil,
        inputs,
        tables,
        lane=_roll_lane,
        rules=_EITHER_RULE_ITEMS if landing is None else _ROLL_RULE_ITEMS,
        all_main=all_main,
        options=(None if landing is None else bool(landing), speed_nodes, lag_steps, bool(brakes)),
    )


def _ground_roll(
    landing,
    aircraft,
    soil,
    gross_weight_lb,
    altitude_ft,
    speed_kt,
    inflation_psi,
    conditions,
    all_main_tires_drag,
    speed_nodes,
    lag_steps,
    on_error,
    brakes=True,
    operations=None,
):
    """``landing`` None: per case, ``operations`` (1 landing, 0 takeoff; ``either_ground_roll``)."""
    speed_nodes = check_int_option("speed_nodes", speed_nodes, 3, MAX_SPEED_NODES)
    lag_steps = check_int_option("lag_steps", lag_steps, 1, MAX_LAG_STEPS)
    brakes = check_bool_option("brakes", brakes)
    speed_name = {None: "speed_kt", True: "touchdown_speed_kt", False: "liftoff_speed_kt"}[landing]
    entry = {None: "either_ground_roll", True: "landing_ground_roll", False: "takeoff_ground_roll"}[landing]
    given = {
        "gross_weight_lb": ("gross_weight_lb", gross_weight_lb),
        "speed_kt": (speed_name, speed_kt),
        "altitude_ft": ("altitude_ft", altitude_ft),
        "inflation_psi": ("inflation_psi", inflation_psi),
        **given_conditions(conditions),
    }
    if landing is None:
        given["landing"] = ("landing", operations)
    rules = dict(_EITHER_RULE_ITEMS if landing is None else _ROLL_RULE_ITEMS)
    ac, soil, inputs, tables, eager = prepare(entry, aircraft, soil, given, rules, on_error)
    out = padded_call(
        _ground_roll_batched,
        ac,
        soil,
        inputs,
        tables,
        landing=landing,
        all_main=bool(all_main_tires_drag),
        speed_nodes=speed_nodes,
        lag_steps=lag_steps,
        brakes=brakes,
    )
    return finish(entry, out, eager)


def takeoff_ground_roll(
    aircraft: Aircraft,
    soil: BekkerSoil | ViscoelasticSoil | GearTables | None,
    gross_weight_lb: BatchInput,
    altitude_ft: BatchInput,
    liftoff_speed_kt: BatchInput,
    inflation_psi: BatchInput,
    *,
    isa_deviation_c: BatchInput = 0.0,
    headwind_kt: BatchInput = 0.0,
    slope_pct: BatchInput = 0.0,
    all_main_tires_drag=True,
    speed_nodes=SPEED_NODES,
    lag_steps=LAG_STEPS,
    on_error="raise",
) -> GroundRoll:
    """Takeoff ground roll from rest to lift-off (Eqs. 24-26), on soil or a hard runway.

    Args:
        aircraft: ``Aircraft`` (e.g. ``load_aircraft("c130e_reference")``).
        soil: ``BekkerSoil`` for Model A soil forces on every tire; ``ViscoelasticSoil``
            for Model B (force tables built for these weights and inflations) or
            ``GearTables`` built beforehand (``gear_tables``); None for a hard runway.
        gross_weight_lb: [lb]; altitude_ft: pressure altitude [ft];
        liftoff_speed_kt: true airspeed at lift-off [kt]; inflation_psi: tire inflation
            of both gears [psi].
        isa_deviation_c: temperature above ISA [deg C] (density at the pressure altitude);
        headwind_kt: headwind component [kt], negative for a tailwind: the air loads and
            thrust see the airspeed, the soil the ground speed = airspeed - headwind (pass the
            component you plan with; certified data factor it 50 % headwind / 150 % tailwind,
            FAR 25.105(d)); slope_pct: runway slope [%], uphill positive (Eq. 24's W slope).
        all_main_tires_drag: the paper's rule (every main tire makes soil drag); False
            counts only the rut-following tires of the aircraft data.
        speed_nodes: gear solves along the speed axis (Chebyshev-Lobatto nodes of the
            interpolant of a(V), >= 3); lag_steps: RK4 steps per landing lag phase.

    All numeric inputs broadcast (aircraft and soil fields too); every output has the
    broadcast shape. ``can_take_off`` is False (distance inf, ``stall_speed_kt`` set)
    when a(V) <= 0 before lift-off.
    """
    return _ground_roll(
        False,
        aircraft,
        soil,
        gross_weight_lb,
        altitude_ft,
        liftoff_speed_kt,
        inflation_psi,
        {"isa_deviation_c": isa_deviation_c, "headwind_kt": headwind_kt, "slope_pct": slope_pct},
        all_main_tires_drag,
        speed_nodes,
        lag_steps,
        on_error,
    )


def landing_ground_roll(
    aircraft: Aircraft,
    soil: BekkerSoil | ViscoelasticSoil | GearTables | None,
    gross_weight_lb: BatchInput,
    altitude_ft: BatchInput,
    touchdown_speed_kt: BatchInput,
    inflation_psi: BatchInput,
    *,
    isa_deviation_c: BatchInput = 0.0,
    headwind_kt: BatchInput = 0.0,
    slope_pct: BatchInput = 0.0,
    all_main_tires_drag=True,
    speed_nodes=SPEED_NODES,
    lag_steps=LAG_STEPS,
    on_error="raise",
    brakes: bool = True,
    surface: Surface | str | None = None,
) -> GroundRoll:
    """Landing ground roll from touchdown to rest (Eq. 27 brake-torque or Eq. 28 friction braking).

    ``surface``: the braking effectiveness K and friction mu_b of the ground (a ``Surface``, a
    name of ``surface_names()``, or None: ``"hard_runway"`` with no soil, ``"sand"`` on soil).
    ``aircraft.torque_braking`` picks the braking model (``landing_braking``).
    Brakes come on after ``aircraft.brake_delay_s`` and reverse thrust after
    ``aircraft.reverse_delay_s`` (idle thrust taken as zero before that); the lag
    phases are integrated in time (RK4), the rest in speed. Arguments as for
    ``takeoff_ground_roll``; ``can_take_off`` is always True here.

    ``brakes=False`` is a landing on reverse thrust alone (three of the paper's flight-test
    landings): the wheels roll free (mu_r (W - L)) all the way and the only lag is the
    reverse thrust's.
    """
    return _ground_roll(
        True,
        aircraft,
        soil,
        gross_weight_lb,
        altitude_ft,
        touchdown_speed_kt,
        inflation_psi,
        {
            "isa_deviation_c": isa_deviation_c,
            "headwind_kt": headwind_kt,
            "slope_pct": slope_pct,
            **landing_surface(surface, soil),
        },
        all_main_tires_drag,
        speed_nodes,
        lag_steps,
        on_error,
        brakes,
    )


def either_ground_roll(
    aircraft: Aircraft,
    soil: BekkerSoil | ViscoelasticSoil | GearTables | None,
    gross_weight_lb: BatchInput,
    altitude_ft: BatchInput,
    speed_kt: BatchInput,
    inflation_psi: BatchInput,
    landing: BatchInput,
    *,
    on_error="raise",
    surface: Surface | str | None = None,
) -> GroundRoll:
    """Per case a landing (``landing`` 1: from the touchdown airspeed ``speed_kt``, brakes on, on
    ``surface``) or a takeoff (0: to that lift-off airspeed), each as ``landing_ground_roll`` and
    ``takeoff_ground_roll`` give it with their default options, in one compiled program that holds
    one copy of the gear solve (``_either_scalar``): for a caller that runs both operations at once
    (the Model A calibration), which then compiles one program instead of two. A takeoff costs
    about a landing's stages here. Differentiable both ways (the unused operation's stages of a
    lane stay finite, so its zero cotangents stay zero).
    """
    return _ground_roll(
        None,
        aircraft,
        soil,
        gross_weight_lb,
        altitude_ft,
        speed_kt,
        inflation_psi,
        landing_surface(surface, soil),
        True,
        SPEED_NODES,
        LAG_STEPS,
        on_error,
        True,
        landing,
    )

"""Aircraft ground equilibrium and takeoff / landing ground rolls on soil (spec 02-ground-roll.md).

At each ground speed the nose/main split and the acceleration satisfy Eqs. 24-26
(takeoff) or 27/28 (landing) with Model A forces on every tire, as one
differentiable scalar root-find in the nose-gear load. The ground roll is then
s = int V / a(V) dV and t = int 1 / a(V) dV by composite Gauss-Legendre in V
(the landing's time lags are integrated in time by RK4 first).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._aircraft import Aircraft
from ._atmosphere import SEA_LEVEL_DENSITY_SLUG_FT3, isa
from ._equilibrium import _equilibrium_scalar
from ._params import BekkerSoil
from ._roots import monotone_root
from ._status import Status
from ._units import FT_S_PER_KNOT
from ._validate import POSITIVE, Range, check_eager, is_concrete, valid_mask

G_FT_S2 = 32.174049  # standard gravity [ft/s^2]


class GearState(NamedTuple):
    """Forces and acceleration of the aircraft at one ground speed (lb, ft/s^2)."""

    accel_ft_s2: jax.Array
    nose_load_lb: jax.Array
    main_load_lb: jax.Array
    nose_soil_drag_lb: jax.Array
    main_soil_drag_lb: jax.Array
    main_sinkage_in: jax.Array
    nose_sinkage_in: jax.Array
    lift_lb: jax.Array
    aero_drag_lb: jax.Array
    thrust_lb: jax.Array
    nose_unloaded: jax.Array  #: the moment balance wants a negative nose load (bool)
    status: jax.Array


def thrust_lbf(ac: Aircraft, speed_kt, density_ratio, reverse=False):
    """Total thrust [lbf]: forward sigma^m n (T0 + T1 V + T2 V^2), or reverse -sigma^m n T_rev."""
    lapse = density_ratio**ac.thrust_density_exponent
    forward = ac.thrust_static_lbf + ac.thrust_per_kt_lbf * speed_kt + ac.thrust_per_kt2_lbf * speed_kt**2
    per_engine = jnp.where(reverse, -ac.reverse_thrust_lbf, forward)
    return ac.n_engines * lapse * per_engine


def _gear_tire_forces(ac, soil, nose_load_lb, main_load_lb, speed_kt, inflation_psi):
    """Model A (drag, sinkage, status) per tire of the nose and main gear, as 2-vectors.

    One vmapped tire solve serves both gears, so the compiled graph holds a single
    copy of the Model A solver however often the ground roll calls it.
    """
    loads = jnp.stack([nose_load_lb / ac.nose_tires, main_load_lb / ac.main_tires])
    if soil is None:
        zero = jnp.zeros_like(loads)
        return zero, zero, jnp.zeros(loads.shape, jnp.int32)
    r = jnp.stack([ac.nose_radius_in, ac.main_radius_in])
    b = jnp.stack([ac.nose_width_in, ac.main_width_in])
    p_c = ac.carcass_fraction_of_rated * jnp.stack([ac.nose_rated_psi, ac.main_rated_psi])
    per_gear = (r, b, jnp.broadcast_to(inflation_psi, (2,)), p_c, 0.9 * b)
    shared = (soil.k_c, soil.k_phi, soil.n, soil.density_slug_ft3)
    eq = jax.vmap(_equilibrium_scalar, in_axes=(0, 0, 0, 0, 0, None, None, None, None, 0, None))(
        *per_gear, *shared, loads, speed_kt
    )
    # An overloaded tire (possible at the far end of the nose-load bracket) adds no drag
    # to the residual; if the solution itself overloads a tire, its status says so.
    ok = eq.status == Status.OK
    return jnp.where(ok, eq.drag_lb, 0.0), jnp.where(ok, eq.sinkage_in, 0.0), eq.status


def gear_equilibrium(
    ac: Aircraft, soil: BekkerSoil | None, weight_lb, speed_kt, density_ratio, inflation_psi,
    *, ground_friction, thrust, slope=0.0, all_main_tires_drag=True,
):
    """Nose/main split and acceleration at one speed (scalars; vmap for batches).

    ``ground_friction`` multiplies (W - L): mu_r for a free roll, K mu_b when
    braking (Eq. 28). ``thrust`` [lbf] is the total thrust (negative = reverse).
    ``all_main_tires_drag``: the paper's rule (every main tire makes soil drag)
    or only the rut-following count of the data file.
    """
    rho_air = SEA_LEVEL_DENSITY_SLUG_FT3 * density_ratio
    v_fts = speed_kt * FT_S_PER_KNOT
    q_air = 0.5 * rho_air * v_fts**2
    lift = q_air * ac.wing_area_ft2 * ac.cl_ground
    drag = q_air * ac.wing_area_ft2 * ac.cd_ground
    m0 = q_air * ac.wing_area_ft2 * ac.mean_chord_ft * ac.cm_ground
    on_wheels = jnp.maximum(weight_lb - lift, 0.0)
    friction = ground_friction * on_wheels
    n_main_drag = ac.main_tires if all_main_tires_drag else ac.main_rut_following_tires

    def soil_drags(nose_load):
        drag, sink, status = _gear_tire_forces(ac, soil, nose_load, on_wheels - nose_load, speed_kt, inflation_psi)
        return ac.nose_tires * drag[0], n_main_drag * drag[1], sink[0], sink[1], jnp.max(status)

    def moment_residual(nose_load):
        # Eq. 26 about the main-gear contact (nose-up positive), with D + m a from Eq. 24/28.
        f_nx, f_mx, *_ = soil_drags(nose_load)
        d_plus_ma = thrust - friction - f_nx - f_mx - weight_lb * slope
        return (
            ac.wheelbase_ft * nose_load
            - ac.cg_ahead_of_main_ft * on_wheels
            - ac.thrust_line_height_ft * thrust
            + ac.cg_height_ft * d_plus_ma
            + m0
        )

    if soil is None:
        # No soil drag: the residual is wheelbase x nose_load + R(0), so solve it directly.
        wanted = -moment_residual(jnp.zeros_like(on_wheels)) / ac.wheelbase_ft
    else:
        lo, hi = jnp.zeros_like(on_wheels), on_wheels
        r_lo, r_hi = jax.vmap(moment_residual)(jnp.stack([lo, hi]))
        scale = ac.wheelbase_ft * jnp.maximum(on_wheels, 1.0)
        x0 = jnp.clip(-r_lo / jnp.where(r_hi != r_lo, r_hi - r_lo, 1.0) * on_wheels, lo, hi)
        eps = jnp.finfo(x0.dtype).eps
        solved = monotone_root(
            moment_residual, lo, hi, x0, xtol=64 * eps * jnp.maximum(on_wheels, 1.0), ftol=1024 * eps * scale,
            max_steps=30, sign_lo=jnp.sign(r_lo),
        )
        wanted = jnp.where(r_lo >= 0, 0.0, jnp.where(r_hi <= 0, on_wheels, solved))
    nose_load = jnp.clip(wanted, 0.0, on_wheels)
    f_nx, f_mx, nose_z, main_z, tire_status = soil_drags(nose_load)
    accel = (thrust - drag - friction - f_nx - f_mx - weight_lb * slope) * G_FT_S2 / weight_lb
    accel = jnp.where(tire_status == Status.OK, accel, jnp.nan)
    return GearState(
        accel_ft_s2=accel,
        nose_load_lb=nose_load,
        main_load_lb=on_wheels - nose_load,
        nose_soil_drag_lb=f_nx,
        main_soil_drag_lb=f_mx,
        main_sinkage_in=main_z,
        nose_sinkage_in=nose_z,
        lift_lb=lift,
        aero_drag_lb=drag,
        thrust_lb=thrust,
        nose_unloaded=wanted < 0,
        status=tire_status.astype(jnp.int32),
    )


def composite_gauss_legendre(panels: int, order: int):
    """Nodes and weights of a composite Gauss-Legendre rule on [0, 1] (numpy)."""
    x, w = np.polynomial.legendre.leggauss(order)
    edges = np.linspace(0.0, 1.0, panels + 1)
    half = 0.5 * np.diff(edges)
    nodes = (edges[:-1, None] + half[:, None] * (x[None, :] + 1.0)).ravel()
    weights = (half[:, None] * w[None, :]).ravel()
    return nodes, weights


class GroundRoll(NamedTuple):
    """Result of a takeoff or landing ground roll (every leaf has the broadcast shape)."""

    distance_ft: jax.Array  #: ground roll [ft]; inf if the aircraft cannot take off
    time_s: jax.Array  #: ground-roll time [s]; inf if it cannot take off
    can_take_off: jax.Array  #: takeoff: a(V) > 0 all the way to lift-off (landing: True)
    stall_speed_kt: jax.Array  #: takeoff: first speed where a(V) <= 0 (NaN if none)
    max_main_sinkage_in: jax.Array
    max_soil_drag_lb: jax.Array  #: largest total soil drag of all tires along the roll
    status: jax.Array


_QUAD_PANELS = 8
_QUAD_ORDER = 6


def _takeoff_scalar(ac, soil, weight, altitude, v_lof, inflation, slope, all_main, panels, order):
    atm = isa(altitude)
    frac, w = composite_gauss_legendre(panels, order)
    speeds = v_lof * jnp.asarray(frac)

    def at(v):
        return gear_equilibrium(
            ac, soil, weight, v, atm.density_ratio, inflation, ground_friction=ac.mu_rolling,
            thrust=thrust_lbf(ac, v, atm.density_ratio), slope=slope, all_main_tires_drag=all_main,
        )

    states = jax.vmap(at)(speeds)
    a = states.accel_ft_s2
    positive = a > 0
    can = jnp.all(positive)
    v_lof_fts = v_lof * FT_S_PER_KNOT
    a_safe = jnp.where(positive, a, 1.0)
    distance = jnp.sum(w * v_lof_fts * (speeds * FT_S_PER_KNOT) / a_safe)
    time = jnp.sum(w * v_lof_fts / a_safe)
    # First node where a <= 0, refined by linear interpolation with the node before it.
    first = jnp.argmax(~positive)
    prev = jnp.maximum(first - 1, 0)
    a0 = jnp.where(first > 0, a[prev], a[0])
    v0 = jnp.where(first > 0, speeds[prev], 0.0)
    a1, v1 = a[first], speeds[first]
    stall = jnp.where(first > 0, v0 + a0 * (v1 - v0) / jnp.where(a0 != a1, a0 - a1, 1.0), 0.0)
    status = jnp.max(states.status)
    bad = status != Status.OK
    return GroundRoll(
        distance_ft=jnp.where(bad, jnp.nan, jnp.where(can, distance, jnp.inf)),
        time_s=jnp.where(bad, jnp.nan, jnp.where(can, time, jnp.inf)),
        can_take_off=can & ~bad,
        stall_speed_kt=jnp.where(can | bad, jnp.nan, stall),
        max_main_sinkage_in=jnp.max(states.main_sinkage_in),
        max_soil_drag_lb=jnp.max(states.nose_soil_drag_lb + states.main_soil_drag_lb),
        status=status,
    )


_LAG_RK4_STEPS = 8


def _landing_scalar(ac, soil, weight, altitude, v_td, inflation, slope, all_main, panels, order):
    atm = isa(altitude)
    braking = ac.brake_effectiveness * ac.mu_braking
    t_b, t_r = ac.brake_delay_s, ac.reverse_delay_s

    def accel(v_kt, brakes, reverse):
        state = gear_equilibrium(
            ac, soil, weight, v_kt, atm.density_ratio, inflation,
            ground_friction=jnp.where(brakes, braking, ac.mu_rolling),
            thrust=jnp.where(reverse, thrust_lbf(ac, v_kt, atm.density_ratio, reverse=True), 0.0),
            slope=slope, all_main_tires_drag=all_main,
        )
        return state

    # Lag phases in time: [0, t1) neither, [t1, t2) whichever comes first. RK4 on
    # (V [kt], s [ft]) written as one scan over (phase, step, stage), so that the
    # compiled graph holds one copy of the gear solve.
    t1, t2 = jnp.minimum(t_b, t_r), jnp.maximum(t_b, t_r)
    n = _LAG_RK4_STEPS
    h = jnp.concatenate([jnp.full(n, t1 / n), jnp.full(n, (t2 - t1) / n)])
    brakes = jnp.concatenate([jnp.zeros(n, bool), jnp.full(n, t_b <= t_r)])
    reverse = jnp.concatenate([jnp.zeros(n, bool), jnp.full(n, t_r < t_b)])
    stage_c = jnp.array([0.0, 0.5, 0.5, 1.0])
    stage_w = jnp.array([1.0, 2.0, 2.0, 1.0]) / 6.0

    def stage(carry, inputs):
        v0, s0, kv, ks, dv, ds, sink, drag, status = carry
        h_i, brake_i, rev_i, c, wgt, last = inputs
        v_eval = jnp.maximum(v0 + c * h_i * kv, 0.0)
        st = accel(v_eval, brake_i, rev_i)
        kv, ks = st.accel_ft_s2 / FT_S_PER_KNOT, v_eval * FT_S_PER_KNOT
        dv, ds = dv + wgt * h_i * kv, ds + wgt * h_i * ks
        sink = jnp.maximum(sink, st.main_sinkage_in)
        drag = jnp.maximum(drag, st.nose_soil_drag_lb + st.main_soil_drag_lb)
        status = jnp.maximum(status, st.status)
        # After the 4th stage of a step, advance the state and reset the increments.
        v0, s0 = jnp.where(last, v0 + dv, v0), jnp.where(last, s0 + ds, s0)
        dv, ds = jnp.where(last, 0.0, dv), jnp.where(last, 0.0, ds)
        return (v0, s0, kv, ks, dv, ds, sink, drag, status), None

    reps = lambda x: jnp.repeat(x, 4)
    tiles = lambda x: jnp.tile(x, 2 * n)
    inputs = (reps(h), reps(brakes), reps(reverse), tiles(stage_c), tiles(stage_w), tiles(jnp.arange(4) == 3))
    zero = jnp.zeros_like(v_td)
    init = (v_td, zero, zero, zero, zero, zero, zero, zero, jnp.zeros((), jnp.int32))
    (v, s, _, _, _, _, sink, soil_drag, status), _ = jax.lax.scan(stage, init, inputs)
    stopped_in_lag = v <= 0
    v_end = jnp.maximum(v, 0.0)

    # Final phase (brakes and reverse) from v_end to rest, in speed.
    frac, w = composite_gauss_legendre(panels, order)
    speeds = v_end * jnp.asarray(frac)
    states = jax.vmap(lambda u: accel(u, True, True))(speeds)
    a = states.accel_ft_s2
    decelerates = jnp.all(a < 0)
    a_safe = jnp.where(a < 0, -a, 1.0)
    v_end_fts = v_end * FT_S_PER_KNOT
    s_final = jnp.sum(w * v_end_fts * speeds * FT_S_PER_KNOT / a_safe)
    t_final = jnp.sum(w * v_end_fts / a_safe)
    status = jnp.maximum(status, jnp.max(states.status))
    bad = status != Status.OK
    distance = jnp.where(stopped_in_lag, s, s + s_final)
    time = jnp.where(stopped_in_lag, t2, t2 + t_final)
    finite = decelerates | stopped_in_lag
    return GroundRoll(
        distance_ft=jnp.where(bad, jnp.nan, jnp.where(finite, distance, jnp.inf)),
        time_s=jnp.where(bad, jnp.nan, jnp.where(finite, time, jnp.inf)),
        can_take_off=jnp.asarray(True),
        stall_speed_kt=jnp.asarray(jnp.nan),
        max_main_sinkage_in=jnp.maximum(sink, jnp.max(states.main_sinkage_in)),
        max_soil_drag_lb=jnp.maximum(soil_drag, jnp.max(states.nose_soil_drag_lb + states.main_soil_drag_lb)),
        status=status,
    )


_OPERATION_RULES = {
    "gross_weight_lb": POSITIVE,
    "altitude_ft": Range(-2000.0, 36089.0),
    "speed_kt": POSITIVE,
    "inflation_psi": POSITIVE,
    "slope": Range(-0.2, 0.2),
}


@functools.partial(jax.jit, static_argnames=("landing", "hard_runway", "all_main", "panels", "order"))
def _ground_roll_batched(ac_leaves, soil_leaves, inputs, *, landing, hard_runway, all_main, panels, order):
    leaves = (*ac_leaves, *soil_leaves, *inputs)
    shape = jnp.broadcast_shapes(*(x.shape for x in leaves))
    flat = [jnp.broadcast_to(x, shape).reshape(-1) for x in leaves]
    n_ac, n_soil = len(ac_leaves), len(soil_leaves)
    ac_def = jax.tree_util.tree_structure(Aircraft(*([0.0] * n_ac)))
    soil_def = jax.tree_util.tree_structure(BekkerSoil(0.0, 0.0, 0.0, 0.0))
    scalar = _landing_scalar if landing else _takeoff_scalar

    def one(*xs):
        ac = jax.tree_util.tree_unflatten(ac_def, xs[:n_ac])
        soil = None if hard_runway else jax.tree_util.tree_unflatten(soil_def, xs[n_ac:n_ac + n_soil])
        weight, altitude, speed, inflation, slope = xs[n_ac + n_soil:]
        ok = valid_mask(zip((weight, altitude, speed, inflation, slope), _OPERATION_RULES.values()))
        safe = (jnp.where(ok, weight, 1e5), jnp.where(ok, altitude, 0.0), jnp.where(ok, speed, 80.0),
                jnp.where(ok, inflation, 60.0), jnp.where(ok, slope, 0.0))
        out = scalar(ac, soil, *safe, all_main, panels, order)
        nan = jnp.asarray(jnp.nan)
        return out._replace(
            distance_ft=jnp.where(ok, out.distance_ft, nan),
            time_s=jnp.where(ok, out.time_s, nan),
            can_take_off=ok & out.can_take_off,
            status=jnp.where(ok, out.status, Status.INVALID_INPUT).astype(jnp.int32),
        )

    out = jax.vmap(one)(*flat)
    return jax.tree_util.tree_map(lambda x: x.reshape(shape), out)


def _ground_roll(landing, aircraft, soil, gross_weight_lb, altitude_ft, speed_kt, inflation_psi, slope,
                 all_main_tires_drag, panels, order, on_error):
    if on_error not in ("raise", "status"):
        raise ValueError(f"on_error = {on_error!r}; allowed: 'raise', 'status'")
    if not isinstance(aircraft, Aircraft):
        raise TypeError(f"aircraft must be an Aircraft (see load_aircraft), got {type(aircraft).__name__}")
    if soil is not None and not isinstance(soil, BekkerSoil):
        raise TypeError(f"soil must be a BekkerSoil or None (hard runway), got {type(soil).__name__}")
    as_array = lambda x: jnp.asarray(x, dtype=float)
    ac_leaves = tuple(as_array(x) for x in jax.tree_util.tree_leaves(aircraft))
    soil_leaves = () if soil is None else tuple(as_array(x) for x in jax.tree_util.tree_leaves(soil))
    inputs = tuple(as_array(x) for x in (gross_weight_lb, altitude_ft, speed_kt, inflation_psi, slope))
    speed_name = "touchdown_speed_kt" if landing else "liftoff_speed_kt"
    names = ("gross_weight_lb", "altitude_ft", speed_name, "inflation_psi", "slope")
    if on_error == "raise" and is_concrete(ac_leaves, soil_leaves, inputs):
        for name, value, rule in zip(names, inputs, _OPERATION_RULES.values()):
            check_eager(name, value, rule)
    out = _ground_roll_batched(
        ac_leaves, soil_leaves, inputs, landing=landing, hard_runway=soil is None,
        all_main=bool(all_main_tires_drag), panels=int(panels), order=int(order),
    )
    if on_error == "raise" and is_concrete(out.status):
        bad = out.status == Status.OVERLOAD
        if bool(jnp.any(bad)):
            idx = tuple(int(i) for i in jnp.unravel_index(jnp.argmax(bad), bad.shape)) if bad.shape else ()
            raise ValueError(
                f"a tire is overloaded on this soil (case {idx}): its load exceeds what it carries before "
                "its deflection limit; pass on_error='status' to get Status.OVERLOAD instead"
            )
    return out


def takeoff_ground_roll(aircraft: Aircraft, soil: BekkerSoil | None, gross_weight_lb, altitude_ft,
                        liftoff_speed_kt, inflation_psi, *, slope=0.0, all_main_tires_drag=True,
                        panels=_QUAD_PANELS, order=_QUAD_ORDER, on_error="raise") -> GroundRoll:
    """Takeoff ground roll from rest to lift-off (Eqs. 24-26), on soil or a hard runway.

    Args:
        aircraft: ``Aircraft`` (e.g. ``load_aircraft("c130e_reference")``).
        soil: ``BekkerSoil`` for Model A soil forces on every tire, or None (hard runway).
        gross_weight_lb: [lb]; altitude_ft: pressure altitude, ISA day [ft];
        liftoff_speed_kt: ground speed at lift-off [kt]; inflation_psi: tire inflation
            of both gears [psi]; slope: runway slope (rise/run, uphill positive).
        all_main_tires_drag: the paper's rule (every main tire makes soil drag); False
            counts only the rut-following tires of the aircraft data.
        panels, order: the composite Gauss-Legendre rule in speed.

    All numeric inputs broadcast (aircraft and soil fields too); every output has the
    broadcast shape. ``can_take_off`` is False (distance inf, ``stall_speed_kt`` set)
    when a(V) <= 0 before lift-off.
    """
    return _ground_roll(False, aircraft, soil, gross_weight_lb, altitude_ft, liftoff_speed_kt, inflation_psi,
                        slope, all_main_tires_drag, panels, order, on_error)


def landing_ground_roll(aircraft: Aircraft, soil: BekkerSoil | None, gross_weight_lb, altitude_ft,
                        touchdown_speed_kt, inflation_psi, *, slope=0.0, all_main_tires_drag=True,
                        panels=_QUAD_PANELS, order=_QUAD_ORDER, on_error="raise") -> GroundRoll:
    """Landing ground roll from touchdown to rest (Eqs. 27/28 with K mu_b braking).

    Brakes come on after ``aircraft.brake_delay_s`` and reverse thrust after
    ``aircraft.reverse_delay_s`` (idle thrust taken as zero before that); the lag
    phases are integrated in time (RK4), the rest in speed. Arguments as for
    ``takeoff_ground_roll``; ``can_take_off`` is always True here.
    """
    return _ground_roll(True, aircraft, soil, gross_weight_lb, altitude_ft, touchdown_speed_kt, inflation_psi,
                        slope, all_main_tires_drag, panels, order, on_error)

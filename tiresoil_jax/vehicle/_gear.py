"""Aircraft ground equilibrium at one speed: nose/main split and acceleration (Eqs. 24-28).

The unknowns u = (x_nose, x_main, N) -- the load-path state of a nose tire and
of a main tire (see ``_equilibrium._path_state``) and the nose-gear load -- solve
three equations at once:

    log F_z,nose(x_nose) = log(N / n_nose)
    log F_z,main(x_main) = log((W - L - N) / n_main)
    wheelbase N - (c.g. ahead) (W - L) - h_T T + h_cg (T - friction - soil drag - W slope) + M0 = 0

by Newton's method on the 3 x 3 system (eliminated by hand: each tire couples
only to N), differentiated by the implicit function theorem. One Newton step
costs one force evaluation (with its tangent) per tire; a solve warm-started
from the neighbouring speed of a ground roll takes 2-3 steps. The nested
alternative -- a root-find in N whose every residual runs two tire root-finds --
costs about twenty times more, and is what finishes the few lanes (about 1 in
10^3 solves on random soils: a heavy braked touchdown, the nose near its
capacity) where joint Newton runs out of steps (``_nested_step``). Both run in
one loop whose every step is one force evaluation (``_gear_loop``).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax.custom_batching import custom_vmap

from .._core.lanes import iterate_lanes
from .._core.roots import implicit_root, monotone_root, solved_state
from .._core.status import Status, status_code
from .._core.units import FT_S_PER_KNOT, G_FT_S2, dynamic_pressure_psi
from .._core.validate import (
    NON_NEGATIVE,
    POSITIVE,
    Range,
    Rule,
    as_float,
    check_fields,
    fields_ok,
    floats,
    is_concrete,
    substitute,
)
from ..model_a._bekker import FORCE_FLOATS, SoilForces, cos_difference
from ..model_a._equilibrium import (
    _path_forces,
    _path_sin_theta,
    _path_state,
    _tire_path,
    _TirePath,
    check_bekker_soil,
)
from ..model_a._params import BekkerSoil, Tire, default_max_deflection_in
from ..model_b._soiltable import table_at, table_forces
from ._aircraft import Aircraft, aircraft_valid_mask, check_aircraft
from ._atmosphere import SEA_LEVEL_DENSITY_SLUG_FT3

_MAX_STEPS = 40  # force evaluations of one gear solve (accepted steps and halvings)
_MAX_HALVINGS = 5  # rejected trials before a step is taken regardless
_MAX_NESTED = 160  # force evaluations of the nested fallback (about 10 values of N, a few tire steps each)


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
    brake_lb: jax.Array  #: brake force of Eq. 27 (torque-limited or at K mu_b x braked load); 0 otherwise
    nose_unloaded: jax.Array  #: the moment balance wants a negative nose load (bool)
    status: jax.Array


def thrust_lbf(ac: Aircraft, speed_kt, density_ratio, reverse=False):
    """Total thrust [lbf]: forward sigma^m n (T0 + T1 V + T2 V^2), or reverse -sigma^m n T_rev."""
    lapse = density_ratio**ac.thrust_density_exponent
    forward = ac.thrust_static_lbf + ac.thrust_per_kt_lbf * speed_kt + ac.thrust_per_kt2_lbf * speed_kt**2
    per_engine = jnp.where(reverse, -ac.reverse_thrust_lbf, forward)
    return ac.n_engines * lapse * per_engine


# The surface under the gear is one interface with three implementations: HardRunway, _Gears
# (Model A on every tire) and _TableGears (Model B force tables). Each has
# ``step(ac, weight_lb, speed_kt, frame, thrust, u0) -> (GearState, u)``: the split at one speed,
# warm-started from ``u0`` (x_nose, x_main, N); the ground roll never asks which one it has.


class HardRunway(NamedTuple):
    """No soil: no soil drag. Without Eq. 27 braking the moment balance (Eq. 26) is linear in the
    nose load; with it, the brake force depends on the main load (its friction limit) and on the
    main tire's loaded radius, here the tire flattened on rigid ground at contact pressure
    P = p_i + p_c: sin(theta_m) = (load per tire) / (2 P r b), Model A's rigid limit."""

    main_flat_lb: jax.Array = 1.0  #: 2 P r b of a main tire [lb]
    main_tires: jax.Array = 1.0

    def step(self, ac, weight_lb, speed_kt, frame, thrust, u0):
        del speed_kt, u0
        nose, unloaded, converged = _rigid_split(frame, self, ac.wheelbase_ft, ac.cg_height_ft)
        u = jnp.stack([jnp.zeros_like(nose), jnp.zeros_like(nose), nose])
        nose_load = jnp.clip(nose, 0.0, frame.on_wheels)
        zero = jnp.zeros_like(nose_load)
        brake = _brake_force(frame, nose_load, _rigid_cos(self, frame.on_wheels - nose_load))
        return _gear_state(
            frame,
            weight_lb,
            thrust,
            nose_load,
            jnp.stack([zero, zero]),
            jnp.stack([zero, zero]),
            unloaded,
            jnp.where(converged, Status.OK, Status.NOT_CONVERGED),
            brake,
        ), u


def _hard_runway(ac: Aircraft, inflation_psi) -> HardRunway:
    pressure = inflation_psi + ac.carcass_fraction_of_rated * ac.main_rated_psi
    flat = 2.0 * pressure * ac.main_radius_in * ac.main_width_in
    return HardRunway(jnp.asarray(flat, float), jnp.asarray(ac.main_tires, float))


#: Largest sin(theta) of the rigid-ground flattening used for the loaded radius (theta = 82 deg): a
#: main tire loaded past 2 P r b sin(82 deg) keeps that lever arm (far past any deflection limit).
_RIGID_SIN_MAX = 0.99


def _rigid_cos(gears, main_load_lb):
    """cos(theta_m) of a main tire flattened on rigid ground under the main-gear load [lb]."""
    s = jnp.clip(main_load_lb / (gears.main_tires * gears.main_flat_lb), 0.0, _RIGID_SIN_MAX)
    return jnp.sqrt(1.0 - s * s)


def _rigid_split(frame, gears, wheelbase, h_cg):
    """(N, unloaded, converged) of Eq. 26 with the brake force of a rigidly flattened main tire.

    M(N) = wheelbase N + M0 - h_cg min(B_t(N), B_f(N)) = max(M_t(N), M_f(N)), where B_t =
    tau / cos(theta_m) (torque-limited) and B_f = grip (W - L - N) (friction-limited) both fall as
    N grows, so M_t and M_f both increase and the root of their maximum is the smaller of their
    roots: N_f in closed form, N_t by Newton (M_t is close to linear, so 6 steps from the
    no-brake split reach round-off). IFT gradients through ``implicit_root``.
    """
    w_on = frame.on_wheels
    if frame.brake_torque_lb is None:  # no Eq. 27 braking: linear in N
        nose = -frame.moment0 / wheelbase
        unloaded = jnp.where(nose < 0, -1, jnp.where(nose > w_on, 1, 0)).astype(jnp.int32)
        return nose, unloaded, jnp.asarray(True)
    tau, grip = frame.brake_torque_lb, frame.brake_grip
    cap = gears.main_tires * gears.main_flat_lb

    def m_t(n):
        return wheelbase * n + frame.moment0 - h_cg * tau / _rigid_cos(gears, w_on - n)

    def moment(n):
        return wheelbase * n + frame.moment0 - h_cg * _brake_force(frame, n, _rigid_cos(gears, w_on - n))

    sg = jax.lax.stop_gradient
    n_free = -sg(frame.moment0) / wheelbase
    n_f = (sg(h_cg * grip * w_on) + n_free * wheelbase) / (wheelbase + sg(h_cg * grip))
    n_t = n_free + sg(h_cg * tau / _rigid_cos(gears, w_on - n_free)) / wheelbase
    for _ in range(6):
        s = jnp.clip((w_on - n_t) / cap, 0.0, _RIGID_SIN_MAX)
        c = jnp.sqrt(1.0 - s * s)
        inside = (w_on - n_t) / cap < _RIGID_SIN_MAX
        slope = wheelbase + jnp.where(inside, h_cg * tau * s / (cap * c**3), 0.0)
        n_t = sg(n_t - m_t(n_t) / slope)
    n_plain = jnp.minimum(n_t, n_f)
    unloaded = jnp.where(n_plain < 0, -1, jnp.where(n_plain > w_on, 1, 0)).astype(jnp.int32)
    n_clip = jnp.clip(n_plain, 0.0, w_on)
    scale = wheelbase * jnp.maximum(w_on, 1.0)
    res_tol = _tolerances(w_on.dtype)[1]
    converged = (unloaded != 0) | (jnp.abs(sg(moment(n_clip))) <= res_tol * scale)

    def residual(n):
        return jnp.where(unloaded < 0, n, jnp.where(unloaded > 0, n - w_on, moment(n) / wheelbase))

    return implicit_root(residual, jnp.where(unloaded != 0, n_clip, n_plain)), unloaded, converged


class _Gears(NamedTuple):
    """Model A on both gears, as 2-vectors (index 0 nose, 1 main)."""

    path: _TirePath  #: each leaf shape (2,)
    tires: jax.Array  #: tires sharing the gear's load
    drag_tires: jax.Array  #: tires making soil drag (the paper: all; or rut-following only)

    def step(self, ac, weight_lb, speed_kt, frame, thrust, u0):
        q = dynamic_pressure_psi(self.path.rho[0], speed_kt)
        u, unloaded, overloaded, converged, forces = _solve(
            self, frame, q, ac.wheelbase_ft, ac.cg_height_ft, u0
        )
        return _state(self, frame, weight_lb, thrust, u, unloaded, overloaded, converged, forces), u


def _gears(ac: Aircraft, soil: BekkerSoil, inflation_psi, all_main_tires_drag: bool) -> _Gears:
    """Model A on both gears; ``inflation_psi``: one pressure for both, or (2,) nose and main [psi]."""
    r = jnp.stack([ac.nose_radius_in, ac.main_radius_in])
    b = jnp.stack([ac.nose_width_in, ac.main_width_in])
    p_c = ac.carcass_fraction_of_rated * jnp.stack([ac.nose_rated_psi, ac.main_rated_psi])
    p_i = jnp.broadcast_to(inflation_psi, (2,))
    path = jax.vmap(_tire_path, in_axes=(0, None))(Tire(r, b, p_i, p_c, default_max_deflection_in(b)), soil)
    return _Gears(path, *_tire_counts(ac, all_main_tires_drag))


def _tire_counts(ac: Aircraft, all_main_tires_drag: bool):
    """(tires sharing each gear's load, tires making soil drag), (2,) each: nose, main."""
    n_main_drag = ac.main_tires if all_main_tires_drag else ac.main_rut_following_tires
    tires = jnp.stack([ac.nose_tires, ac.main_tires]).astype(float)
    drag_tires = jnp.stack([ac.nose_tires, n_main_drag]).astype(float)
    return tires, drag_tires


class _Airframe(NamedTuple):
    """Everything at one speed that does not depend on the gear split."""

    lift: jax.Array
    drag: jax.Array
    on_wheels: jax.Array  #: W - L (>= 0)
    net_force: jax.Array  #: T - D - friction - W slope, before soil drag and Eq. 27 braking [lb]
    moment0: jax.Array  #: Eq. 26 residual at N = 0 without soil drag and Eq. 27 braking [ft lb]
    brake_torque_lb: jax.Array  #: tau = K n_b 12 BQ / r_m: Eq. 27's brake force at cos(theta_m) = 1 [lb]
    brake_grip: jax.Array  #: K mu_b n_b / n_main: its friction limit per lb of main-gear load


def _airframe(
    ac, weight_lb, airspeed_kt, density_ratio, ground_friction, thrust, slope, brake=None
) -> _Airframe:
    """``airspeed_kt`` is the true airspeed (ground speed + headwind); negative in a tailwind faster
    than the aircraft, where the air pushes it forward (signed drag) and the wing lifts nothing.
    ``ground_friction`` multiplies W - L (mu_r, or Eq. 28's K mu_b); ``brake`` = (tau, grip) of
    Eq. 27 (``_brake_force``); None (static) without it: the solves then skip the brake terms."""
    v_fts = airspeed_kt * FT_S_PER_KNOT
    q_signed = 0.5 * SEA_LEVEL_DENSITY_SLUG_FT3 * density_ratio * v_fts * jnp.abs(v_fts)
    q_air = jnp.maximum(q_signed, 0.0)
    lift = q_air * ac.wing_area_ft2 * ac.cl_ground
    drag = q_signed * ac.wing_area_ft2 * ac.cd_ground
    m0 = q_air * ac.wing_area_ft2 * ac.mean_chord_ft * ac.cm_ground
    on_wheels = jnp.maximum(weight_lb - lift, 0.0)
    friction = ground_friction * on_wheels
    # Eq. 26 about the main-gear contact (nose-up positive), D + m a from Eq. 24/28.
    d_plus_ma = thrust - friction - weight_lb * slope
    moment0 = (
        -ac.cg_ahead_of_main_ft * on_wheels
        - ac.thrust_line_height_ft * thrust
        + ac.cg_height_ft * d_plus_ma
        + m0
    )
    tau, grip = (None, None) if brake is None else (jnp.asarray(b, float) for b in brake)
    return _Airframe(lift, drag, on_wheels, thrust - drag - friction - weight_lb * slope, moment0, tau, grip)


def _brake_force(frame, nose_load, cos_main):
    """Eq. 27's brake force [lb]: tau / cos(theta_m), at most grip x the main-gear load W - L - N.
    Zero without Eq. 27 braking (tau = grip = 0)."""
    if frame.brake_torque_lb is None:
        return jnp.zeros_like(frame.on_wheels)
    main_load = jnp.maximum(frame.on_wheels - nose_load, 0.0)
    return jnp.minimum(frame.brake_torque_lb / cos_main, frame.brake_grip * main_load)


def _main_cos(gears, x_main):
    """cos(theta_m) of the main tire at its path state (Model A)."""
    path = jax.tree_util.tree_map(lambda v: v[1], gears.path)
    s = _path_sin_theta(x_main, path)
    return jnp.sqrt(1.0 - s * s)


def _tire_loads(gears, frame, nose_load):
    """Load per tire (2,) with a floor far below any force that matters (log residuals)."""
    floor = 1e-9 * gears.path.scale
    loads = jnp.stack([nose_load, frame.on_wheels - nose_load]) / gears.tires
    return jnp.maximum(loads, floor)


def _moment(gears, frame, wheelbase, h_cg, nose_load, drag_per_tire, brake_lb=0.0):
    """Eq. 26 residual [ft lb] at nose load N with the soil drag of each tire (2,) and the brake force."""
    retarding = jnp.sum(gears.drag_tires * drag_per_tire) + brake_lb
    return wheelbase * nose_load + frame.moment0 - h_cg * retarding


def _gear_forces(gears, q, x):
    """Soil forces of the nose and main tire at path states x (2,)."""
    return jax.vmap(_path_forces, in_axes=(0, None, 0))(gears.path, q, x)


def _forces_and_slopes(gears, q, x):
    """Soil forces of both tires and their derivatives along the path, (2,) each."""

    def forces(x):
        return _gear_forces(gears, q, x)

    f, df = jax.jvp(forces, (x,), (jnp.ones_like(x),))
    return f, df


def _solution_forces(args, x):
    """(drag, vertical) [lb] of both tires at path states x (2,): ``_gear_forces`` for ``solved_state``."""
    f = _gear_forces(args[0], args[2], x)
    return f.drag_lb, f.vertical_lb


def _residual_given(args, u, forces):
    """The three normalised gear equations at u = (x_nose, x_main, N), given the tires' (drag,
    vertical) forces at x = u[:2] (2,) each; args = (gears, frame, q, wheelbase, h_cg, unloaded).

    ``unloaded`` (-1 nose off the ground, +1 main off, 0 neither) replaces the
    moment balance by N = 0 or N = W - L there: the aircraft pivots, the solve
    stops pretending it balances.
    """
    gears, frame, _q, wheelbase, h_cg, unloaded = args
    drag, vertical = forces
    x, nose_load = u[:2], u[2]
    r_tires = jnp.log(vertical) - jnp.log(_tire_loads(gears, frame, nose_load))
    w1 = jnp.maximum(frame.on_wheels, 1.0)
    brake = _brake_force(frame, nose_load, _main_cos(gears, x[1]))
    moment = _moment(gears, frame, wheelbase, h_cg, nose_load, drag, brake)
    r3 = jnp.where(
        unloaded < 0, nose_load, jnp.where(unloaded > 0, nose_load - frame.on_wheels, moment / wheelbase)
    )
    return jnp.concatenate([r_tires, (r3 / w1)[None]])


def _live(frame, q, u0):
    """False for a lane with nothing to solve: a NaN start (a roll after its first failed
    solve, see ``_speed_sweep``) or NaN airframe forces."""
    return (
        jnp.all(jnp.isfinite(u0))
        & jnp.isfinite(frame.on_wheels)
        & jnp.isfinite(frame.moment0)
        & jnp.isfinite(q)
    )


def _tires_converged(gears, frame, vertical_lb, nose_load):
    """Both tire equations hold at forces ``vertical_lb`` (2,) under nose load N, to the dtype's tolerance."""
    res = jnp.abs(jnp.log(vertical_lb) - jnp.log(_tire_loads(gears, frame, nose_load)))
    return jnp.all(res <= _tolerances(res.dtype)[1])


def _tolerances(dtype):
    """(step_tol, res_tol) of the gear solve for a dtype.

    res_tol is the relative residual of a converged split: 1e-9 in float64 (the
    forces' regime breakpoints are located to about 1e-9, which bounds how far
    Newton gets near a regime change), but at least 256 eps (3e-5 in float32,
    whose log F_z is not reliable below that). Once the residual at the start of
    a step is below step_tol on a quadratically converging sequence, that step
    is the last one: from there one Newton step lands at the round-off floor.
    """
    eps = float(jnp.finfo(dtype).eps)
    res_tol = max(1e-9, 256.0 * eps)
    return max(1e-6, 16.0 * res_tol), res_tol


class _Bounds(NamedTuple):
    """What the capacity of each tire at this speed allows (its force at the end of its path)."""

    cap_per_tire: jax.Array  #: F_z at x_max, (2,) [lb]
    n_lo: jax.Array  #: lowest nose load both gears can carry [lb]
    n_hi: jax.Array  #: highest [lb]
    infeasible: jax.Array  #: the gears together cannot carry W - L


def _bounds(gears, frame, cap_per_tire) -> _Bounds:
    capacity = cap_per_tire * gears.tires
    w_on = frame.on_wheels
    n_hi = jnp.minimum(w_on, capacity[0])
    n_lo = jnp.maximum(0.0, w_on - capacity[1])
    infeasible = n_lo > n_hi
    return _Bounds(cap_per_tire, jnp.where(infeasible, n_hi, n_lo), n_hi, infeasible)


class _Joint(NamedTuple):
    """Damped joint Newton on the 3 x 3 system (see ``_joint_step``)."""

    u: jax.Array  #: last accepted point (3,)
    du: jax.Array  #: Newton step from it
    t: jax.Array  #: step fraction of the next trial
    norm: jax.Array  #: residual norm at u
    halvings: jax.Array
    unloaded: jax.Array  #: -1 nose off the ground, +1 main off, 0 neither (at u)
    res: jax.Array  #: max |residual| at u
    res_prev: jax.Array  #: the same at the point accepted before u
    overloaded: jax.Array  #: (2,) tire at a capacity bound (at u)
    bracket: tuple  #: (x_l, F_l, x_u, F_u) per tire, (2,) each
    steps: jax.Array  #: evaluations so far (the first one is the start)


def _joint_start(gears, bounds: _Bounds, u0) -> _Joint:
    x_lo, x_max = gears.path.x_min, gears.path.x_max
    zero = jnp.zeros_like(bounds.cap_per_tire)
    bracket = (jnp.broadcast_to(x_lo, (2,)), zero, jnp.broadcast_to(x_max, (2,)), bounds.cap_per_tire)
    one = jnp.ones((), u0.dtype)
    u0 = u0.at[2].set(jnp.clip(u0[2], bounds.n_lo, bounds.n_hi))
    # du = 0, so the first trial is the start itself, accepted whatever its residual; no previous
    # residual yet (0 fails the quadratic test of ``_joint_done``: it needs two accepted points).
    return _Joint(
        u0,
        jnp.zeros_like(u0),
        one,
        jnp.inf * one,
        jnp.zeros((), jnp.int32),
        jnp.zeros((), jnp.int32),
        0.0 * one,
        0.0 * one,
        jnp.zeros((2,), bool),
        bracket,
        jnp.zeros((), jnp.int32),
    )


def _joint_evaluate(gears, frame, wheelbase, h_cg, bounds: _Bounds, u, bracket, f, df):
    """(residual norm, max |residual|, Newton target, unloaded, overloaded, bracket) at u, from the
    forces ``f`` and their slopes ``df`` along the path at x = u[:2].

    ``bracket`` = (x_l, F_l, x_u, F_u) per tire: path points whose forces F_l <= load <= F_u
    bracket the tire's root. F_z is monotone along the path, so every evaluation tightens
    it; a Newton step for x that leaves it (at a kink of F_z(x), where Newton cycles) is
    replaced by the log-secant point of the bracket, kept off its ends.
    """
    x_lo, x_max = gears.path.x_min, gears.path.x_max
    n_lo, n_hi, cap_per_tire = bounds.n_lo, bounds.n_hi, bounds.cap_per_tire
    w_on = frame.on_wheels
    zero = jnp.zeros_like(cap_per_tire)
    x, nose_load = u[:2], u[2]
    loads = _tire_loads(gears, frame, nose_load)
    r = jnp.log(f.vertical_lb) - jnp.log(loads)
    a = df.vertical_lb / f.vertical_lb  # d log F_z / dx > 0 along the path
    a = jnp.where(jnp.isfinite(a) & (a > 0), a, 1.0)
    # d r / d N: -1/N for the nose tire, +1/(W' - N) for the main tire.
    dr_dn = jnp.stack([-1.0, 1.0]) / (loads * gears.tires)
    # Eq. 27 braking: torque-limited it falls with cos(theta_m(x_main)), friction-limited with N.
    if frame.brake_torque_lb is None:  # no Eq. 27 braking (static): none of its terms
        brake, dbrake_dx, dmoment_dn = 0.0, 0.0, wheelbase
    else:
        cos_m, dcos_m = jax.jvp(lambda xm: _main_cos(gears, xm), (x[1],), (jnp.ones_like(x[1]),))
        brake_t = frame.brake_torque_lb / cos_m
        brake_f = frame.brake_grip * jnp.maximum(w_on - nose_load, 0.0)
        torque_limited = brake_t <= brake_f
        brake = jnp.where(torque_limited, brake_t, brake_f)
        dbrake_dx = jnp.where(torque_limited, -brake_t * dcos_m / cos_m, 0.0)
        dmoment_dn = wheelbase + jnp.where(torque_limited, 0.0, h_cg * frame.brake_grip)
    moment = _moment(gears, frame, wheelbase, h_cg, nose_load, f.drag_lb, brake)
    c = h_cg * gears.drag_tires * df.drag_lb  # d(moment)/dx = -c
    c = c.at[1].add(h_cg * dbrake_dx)
    # dx = (-r - dr_dn dN) / a, then wheelbase dN + sum(c (r + dr_dn dN) / a) = -moment.
    # The moment balance wants N below its range (nose lifts, or the main gear is
    # overloaded) or above it (main gear lifts, or the nose gear is overloaded): N
    # stays at the bound and the step solves the tire equations alone.
    below = (nose_load <= n_lo) & (moment > 0)
    above = (nose_load >= n_hi) & (moment < 0)
    denom = dmoment_dn + jnp.sum(c * dr_dn / a)
    dn = jnp.where(below | above, 0.0, (-moment - jnp.sum(c * r / a)) / denom)
    n_new = jnp.clip(nose_load + dn, n_lo, n_hi)
    dn = n_new - nose_load
    x_new = jnp.clip(x + (-r - dr_dn * dn) / a, x_lo, x_max)
    # Tighten each tire's bracket with this evaluation, then check it against the loads
    # at the new N (a side that no longer brackets goes back to the end of the path).
    x_l, f_l, x_u, f_u = bracket
    fz = f.vertical_lb
    low = fz <= loads
    x_l, f_l = jnp.where(low & (x > x_l), x, x_l), jnp.where(low & (x > x_l), fz, f_l)
    x_u, f_u = jnp.where(~low & (x < x_u), x, x_u), jnp.where(~low & (x < x_u), fz, f_u)
    loads_new = _tire_loads(gears, frame, n_new)
    reset_l, reset_u = loads_new < f_l, loads_new > f_u
    x_l, f_l = jnp.where(reset_l, x_lo, x_l), jnp.where(reset_l, zero, f_l)
    x_u, f_u = jnp.where(reset_u, x_max, x_u), jnp.where(reset_u, cap_per_tire, f_u)
    width = x_u - x_l
    f_l_safe = jnp.where(f_l > 0, f_l, 1.0)
    frac = jnp.where(
        f_l > 0, jnp.log(loads_new / f_l_safe) / jnp.log(jnp.maximum(f_u / f_l_safe, 1.0 + 1e-12)), 0.5
    )
    secant = x_l + jnp.clip(jnp.where(jnp.isfinite(frac), frac, 0.5), 0.05, 0.95) * width
    # Round-off at a converged point can put the step an ulp outside: only a real
    # overshoot (a Newton step across a kink) falls back to the secant point.
    slack = 1e-6 * (1.0 + jnp.abs(x))
    outside = (x_new < x_l - slack) | (x_new > x_u + slack)
    x_new = jnp.where(outside, secant, x_new)
    lifts_off = (below & (n_lo <= 0)) | (above & (n_hi >= w_on))
    unloaded = jnp.where(lifts_off, jnp.where(below, -1, 1), 0).astype(jnp.int32)
    overloaded = jnp.stack([above & (n_hi < w_on), below & (n_lo > 0)]) | bounds.infeasible
    r3 = jnp.where(below | above, 0.0, moment / (wheelbase * jnp.maximum(w_on, 1.0)))
    res = jnp.concatenate([r, r3[None]])
    res = jnp.where(jnp.isfinite(res), res, jnp.inf)
    target = jnp.concatenate([x_new, n_new[None]])
    return (
        jnp.sqrt(jnp.sum(res * res)),
        jnp.max(jnp.abs(res)),
        target,
        unloaded,
        overloaded,
        (x_l, f_l, x_u, f_u),
    )


def _joint_trial(s: _Joint):
    """Where the next joint step evaluates: u + t du."""
    return s.u + s.t * s.du


def _joint_step(gears, frame, wheelbase, h_cg, bounds: _Bounds, s: _Joint, f, df) -> _Joint:
    """One damped Newton step from the forces (and slopes) at the trial point ``_joint_trial(s)``.

    The nose load is kept where both tires can carry their share: N <= n_nose
    C_nose and W - L - N <= n_main C_main, with C the capacity of each tire at
    this speed (``_bounds``). Inside that range every tire equation has its root on
    the path, so the solve never chases a load a tire cannot carry. When the moment
    balance wants N past a capacity bound the tire at that bound is overloaded (past
    0 or W - L, a gear lifts off instead).

    The trial is accepted when it lowers the residual norm; the Newton direction at
    the accepted point comes from the same evaluation. A rejected trial halves t;
    after ``_MAX_HALVINGS`` it is taken regardless. Full steps are accepted almost
    always (log F_z is close to linear along the path); halving is what keeps a lane
    whose soil drag swings the nose load (heavy, braking, on a soft soil) from cycling
    between the bounds.
    """
    trial = _joint_trial(s)
    norm, res_max, target, unloaded, overloaded, bracket = _joint_evaluate(
        gears, frame, wheelbase, h_cg, bounds, trial, s.bracket, f, df
    )
    accept = (s.steps == 0) | (norm < (1.0 - 1e-4 * s.t) * s.norm) | (s.halvings >= _MAX_HALVINGS)
    pick = lambda new, old: jnp.where(accept, new, old)
    return _Joint(
        pick(trial, s.u),
        pick(target - trial, s.du),
        pick(jnp.ones_like(s.t), 0.5 * s.t),
        pick(norm, s.norm),
        pick(0, s.halvings + 1),
        pick(unloaded, s.unloaded),
        pick(res_max, s.res),
        pick(s.res, s.res_prev),
        pick(overloaded, s.overloaded),
        bracket,
        s.steps + 1,
    )


def _joint_done(s: _Joint):
    """The step from the last accepted point is the last one: its residual is at res_tol, or below
    step_tol on a quadratically converging sequence (near a regime change of the forces, a kink in
    F_z(x), convergence is only linear)."""
    step_tol, res_tol = _tolerances(s.u.dtype)
    quadratic = s.res <= 10.0 * s.res_prev * s.res_prev
    return (s.res <= res_tol) | ((s.res <= step_tol) & quadratic)


class _Nested(NamedTuple):
    """The nested fallback (see ``_nested_step``)."""

    x: jax.Array  #: path states (2,) where the next step evaluates
    x_l: jax.Array  #: each tire's bracket under the current N, (2,)
    x_u: jax.Array
    n: jax.Array  #: nose load [lb]
    phase: jax.Array  #: 0 at n_lo, 1 at n_hi, 2 regula falsi
    a: jax.Array  #: N bracket (a, g(a)), (b, g(b))
    ga: jax.Array
    b: jax.Array
    gb: jax.Array
    side: jax.Array  #: which end moved last (Illinois)
    flags: tuple  #: (below, above, rooted): finished at n_lo, at n_hi, at a root
    steps: jax.Array
    forces: SoilForces  #: the forces at x of the last step (at the answer once x stops moving)


def _nested_start(gears, bounds: _Bounds, x, f) -> _Nested:
    zero = jnp.zeros_like(bounds.n_lo)
    no = jnp.asarray(False)
    return _Nested(
        x,
        jnp.broadcast_to(gears.path.x_min, (2,)),
        jnp.broadcast_to(gears.path.x_max, (2,)),
        bounds.n_lo,
        jnp.zeros((), jnp.int32),
        zero,
        zero,
        zero,
        zero,
        jnp.zeros((), jnp.int32),
        (no, no, no),
        jnp.zeros((), jnp.int32),
        f,
    )


def _nested_step(gears, frame, wheelbase, h_cg, bounds: _Bounds, s: _Nested, f, df) -> _Nested:
    """One step of the nested solve, from the forces (and slopes) at ``s.x``: for the lanes where
    joint Newton gave up.

    The moment balance g(N) (Eq. 26 over wheelbase (W - L), each tire at its own
    equilibrium under its share of N) increases with N (the wheelbase is far larger
    than h_cg times the slope of soil drag with load), so its root is bracketed by
    the capacity bounds [n_lo, n_hi]. While a tire is off its equilibrium under the
    current N: a Newton step in that tire's x (bisection of its bracket when the step
    leaves it); once both are on it, g(N) is read off the same evaluation and N moves:
    to n_lo, then n_hi (a sign there means a bound: a gear lifts off or a tire is
    overloaded), then by the Illinois variant of regula falsi inside the bracket.
    About ten values of N at a few tire steps each: some twenty times a joint solve.
    """
    res_tol = _tolerances(s.n.dtype)[1]
    tire_tol = 0.1 * res_tol
    w_on = frame.on_wheels
    n_hi = bounds.n_hi
    scale = wheelbase * jnp.maximum(w_on, 1.0)
    x_lo, x_max = jnp.broadcast_to(gears.path.x_min, (2,)), jnp.broadcast_to(gears.path.x_max, (2,))
    eps = jnp.finfo(w_on.dtype).eps
    x, x_l, x_u, n, phase = s.x, s.x_l, s.x_u, s.n, s.phase
    loads = _tire_loads(gears, frame, n)
    r = jnp.log(f.vertical_lb) - jnp.log(loads)
    # A load past a tire's capacity leaves it at the end of its path (r < 0 at x_max).
    on = (jnp.abs(r) <= tire_tol) | ((x >= x_max) & (r < 0)) | ((x <= x_lo) & (r > 0))
    tires_on = jnp.all(on)
    # Tire step: Newton on log F_z (monotone in x), inside the bracket.
    x_l = jnp.where(r < 0, jnp.maximum(x_l, x), x_l)
    x_u = jnp.where(r > 0, jnp.minimum(x_u, x), x_u)
    slope = df.vertical_lb / f.vertical_lb
    x_newton = x - r / jnp.where(jnp.isfinite(slope) & (slope > 0), slope, 1.0)
    inside = jnp.isfinite(x_newton) & (x_newton >= x_l) & (x_newton <= x_u)
    x_step = jnp.where(on, x, jnp.where(inside, x_newton, 0.5 * (x_l + x_u)))
    # N step, once both tires carry their share.
    brake = _brake_force(frame, n, _main_cos(gears, x[1]))
    g = _moment(gears, frame, wheelbase, h_cg, n, f.drag_lb, brake) / scale
    at_lo, at_hi, falsi = phase == 0, phase == 1, phase == 2
    below = at_lo & (g >= 0)
    above = at_hi & (g <= 0)
    a, ga, b, gb, side = s.a, s.ga, s.b, s.gb, s.side
    # Illinois: the end kept twice in a row has its g halved.
    bracket = (
        jnp.where(at_lo, n, jnp.where(falsi & (g < 0), n, a)),
        jnp.where(at_lo, g, jnp.where(falsi & (g < 0), g, jnp.where(falsi & (side > 0), 0.5 * ga, ga))),
        jnp.where(at_hi, n, jnp.where(falsi & (g > 0), n, b)),
        jnp.where(at_hi, g, jnp.where(falsi & (g > 0), g, jnp.where(falsi & (side < 0), 0.5 * gb, gb))),
        jnp.where(falsi, jnp.where(g < 0, -1, 1), 0),
    )
    a_new, ga_new, b_new, gb_new, _ = bracket
    rooted = falsi & ((jnp.abs(g) <= res_tol) | (b_new - a_new <= 16.0 * eps * jnp.maximum(w_on, 1.0)))
    finished = below | above | rooted
    n_falsi = a_new - ga_new * (b_new - a_new) / jnp.where(gb_new != ga_new, gb_new - ga_new, 1.0)
    n_next = jnp.where(at_lo, n_hi, jnp.clip(n_falsi, a_new, b_new))
    move = tires_on & ~finished
    flags = tuple(jnp.where(tires_on, nf, of) for nf, of in zip((below, above, rooted), s.flags))
    keep = lambda new, old: jnp.where(tires_on, new, old)
    return _Nested(
        jnp.where(tires_on, x, x_step),
        jnp.where(move, x_lo, x_l),
        jnp.where(move, x_max, x_u),
        jnp.where(move, n_next, n),
        keep(jnp.minimum(phase + 1, 2), phase),
        *(keep(new, old) for new, old in zip(bracket, (a, ga, b, gb, side))),
        flags,
        s.steps + 1,
        f,
    )


def _nested_done(s: _Nested):
    return s.flags[0] | s.flags[1] | s.flags[2] | (s.steps >= _MAX_NESTED)


# Joint Newton's last step, once it converges at a quadratic rate, is taken without evaluating there
# (False: every lane gets the evaluated check; a test compares the two). The forces are moved along
# their path slopes (the regime flags are the evaluated point's).
_UNEVALUATED_FINISH = True

# Stages of the gear solve's one loop.
_CAPACITY, _JOINT, _CHECK, _NESTED, _DONE = 0, 1, 2, 3, 4


class _GearSolve(NamedTuple):
    stage: jax.Array
    bounds: _Bounds
    joint: _Joint
    nested: _Nested
    u_end: jax.Array  #: joint Newton's answer: its last accepted point plus the step from it (3,)
    converged: jax.Array  #: joint Newton's own verdict; from the check on, with the tire equations at u_end
    needs_nested: jax.Array  #: the check at u_end failed: the nested solve finishes the lane
    forces: SoilForces  #: forces at u_end (from the check)


class _GearResult(NamedTuple):
    u: jax.Array  #: (x_nose, x_main, N)
    unloaded: jax.Array
    overloaded: jax.Array  #: (2,)
    converged: jax.Array
    forces: SoilForces  #: at u
    nested: jax.Array  #: the nested fallback finished this lane


def _pick(c, new, old):
    """``new`` where ``c``, else ``old`` (leaf by leaf)."""
    return jax.tree_util.tree_map(lambda a, b: jnp.where(c, a, b), new, old)


def _gear_start(gears, frame, q, wheelbase, h_cg, u0) -> _GearSolve:
    """The gear solve's state before its first evaluation (see ``_gear_loop``)."""
    x_lo, x_max = jnp.broadcast_to(gears.path.x_min, (2,)), jnp.broadcast_to(gears.path.x_max, (2,))
    # Placeholder forces until the check (shapes and dtypes only: no evaluation).
    dummy_f = jax.tree_util.tree_map(
        lambda v: jnp.zeros((2,), v.dtype), jax.eval_shape(_gear_forces, gears, q, x_max)
    )
    bounds0 = _Bounds(jnp.ones_like(x_max), jnp.zeros_like(q), jnp.zeros_like(q), jnp.asarray(False))
    return _GearSolve(
        jnp.asarray(_CAPACITY, jnp.int32),
        bounds0,
        _joint_start(gears, bounds0, u0),
        _nested_start(gears, bounds0, x_lo, dummy_f),
        u0,
        jnp.asarray(False),
        jnp.asarray(False),
        dummy_f,
    )


def _gear_iteration(args, s: _GearSolve, nested_only=False) -> _GearSolve:
    """One evaluation of both tires' forces and the stage it serves (see ``_gear_loop``);
    ``args``: (gears, frame, q, wheelbase, h_cg, u0)."""
    gears, frame, q, wheelbase, h_cg, u0 = args
    live = _live(frame, q, u0)
    x_max = jnp.broadcast_to(gears.path.x_max, (2,))

    def where_to_evaluate(s: _GearSolve):
        x = jnp.where(s.stage == _JOINT, _joint_trial(s.joint)[:2], x_max)
        x = jnp.where(s.stage == _CHECK, s.u_end[:2], x)
        return jnp.where(s.stage == _NESTED, s.nested.x, x)

    f, df = _forces_and_slopes(gears, q, where_to_evaluate(s))
    at_capacity, at_joint, at_check = s.stage == _CAPACITY, s.stage == _JOINT, s.stage == _CHECK
    # Capacity: the bounds, then joint Newton from u0 (or the check of u0 itself: nested only).
    bounds = _pick(at_capacity, _bounds(gears, frame, f.vertical_lb), s.bounds)
    joint = _pick(at_capacity, _joint_start(gears, bounds, u0), s.joint)
    stepped = _joint_step(gears, frame, wheelbase, h_cg, bounds, joint, f, df)
    joint = _pick(at_joint, stepped, joint)
    joint_ends = at_joint & ((joint.steps >= _MAX_STEPS) | _joint_done(joint) | bounds.infeasible | ~live)
    u_end = jnp.where(joint_ends, joint.u + joint.du, s.u_end)
    converged = jnp.where(joint_ends, _joint_done(joint) | bounds.infeasible, s.converged)
    # Converged at a quadratic rate from the point just evaluated (f, df are at joint.u, accepted
    # this step): the last step lands at round-off (residual ~ 10 res^2 <= 1e-11), so it is taken
    # unevaluated, the forces moved along their slopes (error O(du^2)), and the tire equations
    # are checked with those. Any other end of joint Newton gets the evaluated check below.
    accepted = stepped.halvings == 0
    finish = joint_ends & _joint_done(joint) & accepted & ~bounds.infeasible & live
    finish = finish & jnp.asarray(_UNEVALUATED_FINISH and not nested_only)
    dx = u_end[:2] - joint.u[:2]
    moved = f._replace(**{name: getattr(f, name) + getattr(df, name) * dx for name in FORCE_FLOATS})
    finished = finish & _tires_converged(gears, frame, moved.vertical_lb, u_end[2])
    # Check: the tire equations where Newton's last step landed. A lane at a capacity bound is
    # overloaded whatever the split, and a dead lane has nothing to finish.
    checked = converged & _tires_converged(gears, frame, f.vertical_lb, u_end[2])
    converged = jnp.where(at_check, checked, converged)
    needs = ~checked & ~jnp.any(joint.overloaded) & live
    needs = jnp.asarray(True) if nested_only else needs
    needs_nested = jnp.where(at_check, needs, s.needs_nested)
    forces = _pick(at_check, f, s.forces)
    forces = _pick(finished, moved, forces)
    # Nested: its first step uses the check's evaluation (at the same x).
    start_nested = at_check & needs_nested
    nested = _pick(start_nested, _nested_start(gears, bounds, u_end[:2], f), s.nested)
    nested = _pick(
        start_nested | (s.stage == _NESTED),
        _nested_step(gears, frame, wheelbase, h_cg, bounds, nested, f, df),
        nested,
    )
    first_after_capacity = _CHECK if nested_only else _JOINT
    stage = jnp.where(at_capacity, first_after_capacity, s.stage)
    stage = jnp.where(joint_ends, jnp.where(finished, _DONE, _CHECK), stage)
    stage = jnp.where(at_check, jnp.where(needs_nested, _NESTED, _DONE), stage)
    stage = jnp.where((stage == _NESTED) & _nested_done(nested), _DONE, stage)
    return _GearSolve(
        stage.astype(jnp.int32),
        bounds,
        joint,
        nested,
        u_end,
        converged,
        needs_nested,
        forces,
    )


def _gear_result(frame, s: _GearSolve) -> _GearResult:
    """The answer of a finished gear solve (see ``_gear_loop``)."""
    nested, need = s.nested, s.needs_nested
    below, above, rooted = nested.flags
    n_lo, n_hi, w_on = s.bounds.n_lo, s.bounds.n_hi, frame.on_wheels
    unloaded_n = jnp.where(below & (n_lo <= 0), -1, jnp.where(above & (n_hi >= w_on), 1, 0)).astype(jnp.int32)
    overloaded_n = jnp.stack([above & (n_hi < w_on), below & (n_lo > 0)])
    return _GearResult(
        jnp.where(need, jnp.concatenate([nested.x, nested.n[None]]), s.u_end),
        jnp.where(need, unloaded_n, s.joint.unloaded),
        jnp.where(need, overloaded_n, s.joint.overloaded),
        jnp.where(need, below | above | rooted, s.converged),
        _pick(need, nested.forces, s.forces),
        need,
    )


def _gear_loop(gears, frame, q, wheelbase, h_cg, u0, nested_only=False) -> _GearResult:
    """The gear solve (no gradients: see ``_solve``) as ONE loop whose every step is one evaluation of
    both tires' forces with their slopes along the path (one copy of the force code in the compiled
    program: XLA's compile time grows with the copies, about 8 before): one case's ``while_loop``,
    or vmapped, ``iterate_lanes`` over the batch (``_gear_lanes``).

    Stages: the capacity (both tires at x_max, giving the bounds on N); joint Newton from ``u0``
    (``_joint_step``); the check, an evaluation where its last step lands (at a quadratic rate it
    lands at round-off, but the tire equations are checked there, not assumed; when the step was
    taken from a point just evaluated, at a quadratic rate, the forces are instead moved to where it
    lands along their slopes and the tire equations checked with those: ``_UNEVALUATED_FINISH``,
    which saves about one evaluation in six of a ground roll); and, for the lanes
    (about 1 in 10^3 on random soils) whose check fails while no tire is overloaded, the nested
    solve (``_nested_step``), started from that same evaluation. ``nested_only``: skip joint Newton,
    the nested solve starting at ``u0`` (a test of the fallback).
    """
    if not nested_only:
        return _gear_lanes(gears, frame, q, wheelbase, h_cg, u0)
    return _gear_while((gears, frame, q, wheelbase, h_cg, u0), nested_only=True)


def _gear_while(args, nested_only=False) -> _GearResult:
    """One case's gear solve as one ``while_loop`` (``args``: see ``_gear_iteration``)."""
    s = jax.lax.while_loop(
        lambda s: s.stage != _DONE, lambda s: _gear_iteration(args, s, nested_only), _gear_start(*args)
    )
    return _gear_result(args[1], s)


# Evaluations every gear solve of a batch is offered in its first pass (``iterate_lanes``), and the
# most lanes iterated together.
_FIRST_STEPS = 4
_BUFFER = 4096


@custom_vmap
def _gear_lanes(gears, frame, q, wheelbase, h_cg, u0) -> _GearResult:
    """``_gear_loop`` of one case; vmapped (the ground roll's batch of cases at one speed node), the
    lanes run by ``iterate_lanes``, so that the batch costs about its typical lane's evaluations,
    not its slowest lane's (each lane's answer is the one it gets alone)."""
    return _gear_while((gears, frame, q, wheelbase, h_cg, u0))


@_gear_lanes.def_vmap
def _gear_lanes_batched(axis_size, in_batched, *args):
    # every argument with the batch axis in front (iterate_lanes gathers lanes of each)
    args = jax.tree_util.tree_map(
        lambda a, batched: a if batched else jnp.broadcast_to(a, (axis_size, *jnp.shape(a))),
        args,
        tuple(in_batched),
    )
    s = iterate_lanes(
        _gear_iteration,
        lambda a, s: s.stage != _DONE,
        args,
        jax.vmap(_gear_start)(*args),
        first_steps=_FIRST_STEPS,
        buffer=min(max(8, axis_size // 4), _BUFFER),
    )
    out = jax.vmap(_gear_result)(args[1], s)
    return out, jax.tree_util.tree_map(lambda _: True, out)


def _solve(gears, frame, q, wheelbase, h_cg, u0):
    """Differentiable solution u of the gear equations and the tires' (drag, vertical) forces there,
    with implicit-function-theorem tangents (``solved_state``: the derivative evaluates the forces
    twice, with the path slope and with the parameters, and never differentiates the solve)."""
    sg = jax.lax.stop_gradient
    # The solve itself runs on stopped-gradient inputs.
    plain = tuple(jax.tree_util.tree_map(sg, t) for t in (gears, frame, q, wheelbase, h_cg))
    out = _gear_loop(*plain, sg(u0))
    args = (gears, frame, q, wheelbase, h_cg, out.unloaded)
    forces = (out.forces.drag_lb, out.forces.vertical_lb)
    u, forces = solved_state(_solution_forces, _residual_given, 2, args, sg(out.u), sg(forces))
    return u, out.unloaded, out.overloaded, out.converged, forces


def _gear_state(
    frame, weight_lb, thrust, nose_load, drags, sinks, unloaded, status, brake_lb=0.0
) -> GearState:
    """GearState from a split: per-gear soil drag and sinkage (2,), the Eq. 27 brake force, and its
    status (NaN accel if not OK)."""
    accel = (frame.net_force - jnp.sum(drags) - brake_lb) * G_FT_S2 / weight_lb
    accel = jnp.where(status == Status.OK, accel, jnp.nan)
    return GearState(
        accel_ft_s2=accel,
        nose_load_lb=nose_load,
        main_load_lb=frame.on_wheels - nose_load,
        nose_soil_drag_lb=drags[0],
        main_soil_drag_lb=drags[1],
        main_sinkage_in=sinks[1],
        nose_sinkage_in=sinks[0],
        lift_lb=frame.lift,
        aero_drag_lb=frame.drag,
        thrust_lb=thrust,
        brake_lb=jnp.broadcast_to(jnp.asarray(brake_lb, frame.on_wheels.dtype), frame.on_wheels.shape),
        nose_unloaded=unloaded < 0,
        status=jnp.asarray(status, jnp.int32),
    )


def _state(gears, frame, weight_lb, thrust, u, unloaded, overloaded, converged, forces) -> GearState:
    """GearState of a solved Model A split; ``forces``: the tires' (drag, vertical) at u (2,) each."""
    nose_load = jnp.clip(u[2], 0.0, frame.on_wheels)
    drag, vertical = forces
    p = gears.path
    theta, dtheta = jax.vmap(_path_state)(u[:2], p)
    drags = gears.drag_tires * drag
    sinks = p.r * cos_difference(theta, theta + dtheta)
    # The tire equations at the returned state, and the solver's own verdict on the moment balance.
    converged = _tires_converged(gears, frame, vertical, u[2]) & converged
    status = status_code(jnp.all(p.ok), ~jnp.any(overloaded), converged)
    brake = _brake_force(frame, nose_load, _main_cos(gears, u[1]))
    return _gear_state(frame, weight_lb, thrust, nose_load, drags, sinks, unloaded, status, brake)


def _gear_step(
    ac,
    gears,
    weight_lb,
    speed_kt,
    density_ratio,
    *,
    ground_friction,
    thrust,
    slope,
    u0,
    headwind_kt=0.0,
    brake=None,
):
    """(GearState, u) at ground speed ``speed_kt`` on the surface ``gears``; ``u0`` is the warm start
    (e.g. the previous speed's u). The air loads see the airspeed ``speed_kt + headwind_kt``, the
    soil the ground speed. ``brake``: Eq. 27's (tau, grip), see ``_airframe``."""
    frame = _airframe(
        ac, weight_lb, speed_kt + headwind_kt, density_ratio, ground_friction, thrust, slope, brake
    )
    return gears.step(ac, weight_lb, speed_kt, frame, thrust, u0)


def _cold_start(ac, weight_lb, speed_kt, density_ratio, ground_friction, thrust, slope, headwind_kt=0.0):
    """Initial u: the hard-runway split, both tires at their flattening point."""
    frame = _airframe(ac, weight_lb, speed_kt + headwind_kt, density_ratio, ground_friction, thrust, slope)
    nose = jnp.clip(-frame.moment0 / ac.wheelbase_ft, 0.0, frame.on_wheels)
    zero = jnp.zeros_like(nose)
    return jnp.stack([zero, zero, nose])


#: The inputs of ``gear_equilibrium`` besides the aircraft and soil: allowed range, safe substitute.
_GEAR_RULES = {
    "weight_lb": Rule(POSITIVE, 1e5),
    "speed_kt": Rule(NON_NEGATIVE, 0.0),
    "density_ratio": Rule(POSITIVE, 1.0),
    "inflation_psi": Rule(POSITIVE, 60.0),
    "ground_friction": Rule(Range(0.0, 1.0), 0.02),
    "thrust": Rule(Range(), 0.0),
    "slope": Rule(Range(-0.2, 0.2), 0.0),
}


def gear_equilibrium(
    ac: Aircraft,
    soil: BekkerSoil | None,
    weight_lb,
    speed_kt,
    density_ratio,
    inflation_psi,
    *,
    ground_friction,
    thrust,
    slope=0.0,
    all_main_tires_drag=True,
) -> GearState:
    """Nose/main split and acceleration at one speed (scalars; vmap for batches).

    ``weight_lb`` [lb] > 0, ``speed_kt`` [kt] >= 0, ``density_ratio`` sigma > 0,
    ``inflation_psi`` [psi] > 0 of both gears. ``ground_friction`` in [0, 1] multiplies
    (W - L): mu_r for a free roll, K mu_b when braking (Eq. 28). ``thrust`` [lbf] is the
    total thrust (negative = reverse); ``slope`` in [-0.2, 0.2] (rise/run).
    ``all_main_tires_drag``: the paper's rule (every main tire makes soil drag) or only the
    rut-following count of the data file. Model A forces on every tire; soil=None is a hard
    runway.

    Called eagerly, a field outside its range raises ``ValueError`` naming it (the aircraft's
    and soil's fields too); under jit/vmap such a case has ``Status.INVALID_INPUT`` and NaN
    outputs.
    """
    inputs = {
        "weight_lb": weight_lb,
        "speed_kt": speed_kt,
        "density_ratio": density_ratio,
        "inflation_psi": inflation_psi,
        "ground_friction": ground_friction,
        "thrust": thrust,
        "slope": slope,
    }
    inputs = {k: as_float(k, v) for k, v in inputs.items()}
    if is_concrete(ac, soil, inputs):
        check_aircraft(ac)
        check_fields(_GEAR_RULES, **inputs)
        if soil is not None:
            check_bekker_soil(floats("soil", soil), (ac.nose_width_in, ac.main_width_in))
    ac = floats("aircraft", ac)
    soil = None if soil is None else floats("soil", soil)
    return _gear_equilibrium(ac, soil, inputs, bool(all_main_tires_drag))


# jitted: called eagerly, the gear solve's while_loop would be compiled on its own and every other
# step dispatched op by op (a validation test took 2 minutes).
@functools.partial(jax.jit, static_argnums=3)
def _gear_equilibrium(ac, soil, inputs, all_main_tires_drag) -> GearState:
    ok = fields_ok(_GEAR_RULES, **inputs) & aircraft_valid_mask(ac)
    x = substitute(_GEAR_RULES, ok, **inputs)
    kw = {"ground_friction": x["ground_friction"], "thrust": x["thrust"], "slope": x["slope"]}
    w, v, sigma = x["weight_lb"], x["speed_kt"], x["density_ratio"]
    u0 = _cold_start(ac, w, v, sigma, **kw)
    gears = (
        _hard_runway(ac, x["inflation_psi"])
        if soil is None
        else _gears(ac, soil, x["inflation_psi"], all_main_tires_drag)
    )
    state, _ = _gear_step(ac, gears, w, v, sigma, u0=u0, **kw)
    status = jnp.where(ok, state.status, Status.INVALID_INPUT).astype(jnp.int32)
    keep = status == Status.OK
    return state._replace(
        **{
            name: jnp.where(keep, getattr(state, name), jnp.nan)
            for name in state._fields
            if jnp.issubdtype(getattr(state, name).dtype, jnp.floating)
        },
        nose_unloaded=keep & state.nose_unloaded,
        status=status,
    )


class _TableGears(NamedTuple):
    """Model B soil on both gears: per-tire force tables (index 0 nose, 1 main) and the inflation."""

    nose: object  #: ForceTable
    main: object  #: ForceTable
    tires: jax.Array
    drag_tires: jax.Array
    inflation_psi: jax.Array  #: (2,): nose, main [psi]
    main_flat_lb: jax.Array  #: 2 P r b of a main tire [lb]: its loaded radius for Eq. 27 (``HardRunway``)
    main_tires: jax.Array

    def step(self, ac, weight_lb, speed_kt, frame, thrust, u0):
        del u0  # one scalar equation in N, bracketed: no warm start needed
        return _table_step(ac, self, weight_lb, speed_kt, frame, thrust)


def _table_gears(
    ac: Aircraft, nose_table, main_table, inflation_psi, all_main_tires_drag: bool
) -> _TableGears:
    """``inflation_psi``: one pressure for both gears, or (2,) nose and main [psi].

    The tables are taken at the tires' inflation once (``table_at``): every gear solve of a roll
    then interpolates in speed and load only.
    """
    inflation = jnp.broadcast_to(jnp.asarray(inflation_psi, float), (2,))
    rigid = _hard_runway(ac, inflation[1])
    nose, main = (
        table_at(t, inflation_psi=p) for t, p in ((nose_table, inflation[0]), (main_table, inflation[1]))
    )
    return _TableGears(nose, main, *_tire_counts(ac, all_main_tires_drag), inflation, *rigid)


def _table_tire_forces(gears: _TableGears, frame, nose_load, speed_kt):
    """(drag per tire (2,), sinkage (2,), inside (2,)) at nose load N."""
    loads = jnp.stack([nose_load, frame.on_wheels - nose_load]) / gears.tires
    loads = jnp.maximum(loads, 0.0)
    out = [
        table_forces(t, loads[i], speed_kt, gears.inflation_psi[i])
        for i, t in enumerate((gears.nose, gears.main))
    ]
    return tuple(jnp.stack(v) for v in zip(*out))


def _table_step(ac, gears: _TableGears, weight_lb, speed_kt, frame, thrust):
    """Gear split with Model B tables: the tire loads follow from N, so Eq. 26 is one scalar equation in N."""
    wheelbase, h_cg = ac.wheelbase_ft, ac.cg_height_ft
    w_on = frame.on_wheels
    # At one speed: the Newton steps below interpolate along load only.
    gears = gears._replace(
        nose=table_at(gears.nose, speed_kt=speed_kt), main=table_at(gears.main, speed_kt=speed_kt)
    )

    def brake(n):
        return _brake_force(frame, n, _rigid_cos(gears, w_on - n))

    def moment(n):
        drag, _s, _in = _table_tire_forces(gears, frame, n, speed_kt)
        return _moment(gears, frame, wheelbase, h_cg, n, drag, brake(n)) / wheelbase

    m_lo, m_hi = moment(jnp.zeros_like(w_on)), moment(w_on)
    # d(moment)/dN = wheelbase - h_cg d(drag)/dN > 0 while soil drag grows slower than the
    # moment arm (always, by orders of magnitude here): the root is bracketed by [0, W - L].
    scale = jnp.maximum(w_on, 1.0)
    # Relative tolerances at the dtype's reach (float32 cannot resolve 1e-8 of the moment).
    eps = float(jnp.finfo(w_on.dtype).eps)
    res_tol = max(1e-8, 256.0 * eps)
    root = monotone_root(
        moment,
        jnp.zeros_like(w_on),
        w_on,
        jnp.clip(-frame.moment0 / wheelbase, 0.0, w_on),
        xtol=max(1e-10, 16.0 * eps) * scale,
        ftol=max(1e-12, 16.0 * eps) * scale,
        max_steps=30,
        sign_lo=-1.0,
    )
    nose = jnp.where(m_lo >= 0, 0.0, jnp.where(m_hi <= 0, w_on, root))
    unloaded = jnp.where(m_lo > 0, -1, jnp.where(m_hi < 0, 1, 0)).astype(jnp.int32)
    drag, sink, inside = _table_tire_forces(gears, frame, nose, speed_kt)
    drags = gears.drag_tires * drag
    residual = _moment(gears, frame, wheelbase, h_cg, nose, drag, brake(nose)) / wheelbase  # forces reused
    converged = (unloaded != 0) | (jnp.abs(residual) <= res_tol * scale)
    yes = jnp.asarray(True)
    status = jnp.where(jnp.all(inside), status_code(yes, yes, converged), Status.OUT_OF_TABLE)
    state = _gear_state(frame, weight_lb, thrust, nose, drags, sink, unloaded, status, brake(nose))
    return state, jnp.stack([jnp.zeros_like(nose), jnp.zeros_like(nose), nose])

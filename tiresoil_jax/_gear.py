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
costs about twenty times more.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from ._aircraft import Aircraft
from ._atmosphere import SEA_LEVEL_DENSITY_SLUG_FT3
from ._bekker import cos_difference
from ._equilibrium import _path_forces, _path_state, _tire_path, _TirePath
from ._params import BekkerSoil
from ._roots import monotone_root
from ._soiltable import table_forces
from ._status import Status, status_code
from ._units import FT_S_PER_KNOT, dynamic_pressure_psi

G_FT_S2 = 32.174049  # standard gravity [ft/s^2]
_MAX_STEPS = 40
_STEP_TOL = 1e-6  # residual (relative) below which one more Newton step is the last
_RES_TOL = 1e-10  # residual (relative) of a converged solution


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


class _Gears(NamedTuple):
    """Nose and main gear as 2-vectors (index 0 nose, 1 main)."""

    path: _TirePath  #: each leaf shape (2,)
    tires: jax.Array  #: tires sharing the gear's load
    drag_tires: jax.Array  #: tires making soil drag (the paper: all; or rut-following only)


def _gears(ac: Aircraft, soil: BekkerSoil, inflation_psi, all_main_tires_drag: bool) -> _Gears:
    r = jnp.stack([ac.nose_radius_in, ac.main_radius_in])
    b = jnp.stack([ac.nose_width_in, ac.main_width_in])
    p_c = ac.carcass_fraction_of_rated * jnp.stack([ac.nose_rated_psi, ac.main_rated_psi])
    p_i = jnp.broadcast_to(inflation_psi, (2,))
    # A tire bottoms at 90 % of its section width of deflection (assumed; see Tire.max_deflection_in).
    path = jax.vmap(_tire_path, in_axes=(0, 0, 0, 0, 0, None, None, None, None))(
        r, b, p_i, p_c, 0.9 * b, soil.k_c, soil.k_phi, soil.n, soil.density_slug_ft3
    )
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
    net_force: jax.Array  #: T - D - friction - W slope, before soil drag [lb]
    moment0: jax.Array  #: Eq. 26 residual at N = 0 without soil drag [ft lb]


def _airframe(ac, weight_lb, speed_kt, density_ratio, ground_friction, thrust, slope) -> _Airframe:
    q_air = 0.5 * SEA_LEVEL_DENSITY_SLUG_FT3 * density_ratio * (speed_kt * FT_S_PER_KNOT) ** 2
    lift = q_air * ac.wing_area_ft2 * ac.cl_ground
    drag = q_air * ac.wing_area_ft2 * ac.cd_ground
    m0 = q_air * ac.wing_area_ft2 * ac.mean_chord_ft * ac.cm_ground
    on_wheels = jnp.maximum(weight_lb - lift, 0.0)
    friction = ground_friction * on_wheels
    # Eq. 26 about the main-gear contact (nose-up positive), D + m a from Eq. 24/28.
    d_plus_ma = thrust - friction - weight_lb * slope
    moment0 = -ac.cg_ahead_of_main_ft * on_wheels - ac.thrust_line_height_ft * thrust + ac.cg_height_ft * d_plus_ma + m0
    return _Airframe(lift, drag, on_wheels, thrust - drag - friction - weight_lb * slope, moment0)


def _tire_loads(gears, frame, nose_load):
    """Load per tire (2,) with a floor far below any force that matters (log residuals)."""
    floor = 1e-9 * gears.path.scale
    loads = jnp.stack([nose_load, frame.on_wheels - nose_load]) / gears.tires
    return jnp.maximum(loads, floor)


def _moment(gears, frame, wheelbase, h_cg, nose_load, drag_per_tire):
    """Eq. 26 residual [ft lb] at nose load N with the soil drag of each tire (2,)."""
    return wheelbase * nose_load + frame.moment0 - h_cg * jnp.sum(gears.drag_tires * drag_per_tire)


def _forces_and_slopes(gears, q, x):
    """Soil forces of both tires and their derivatives along the path, (2,) each."""
    def forces(x):
        return jax.vmap(_path_forces, in_axes=(0, None, 0))(gears.path, q, x)

    f, df = jax.jvp(forces, (x,), (jnp.ones_like(x),))
    return f, df


def _residual(gears, frame, q, wheelbase, h_cg, u, unloaded):
    """The three normalised equations at u = (x_nose, x_main, N).

    ``unloaded`` (-1 nose off the ground, +1 main off, 0 neither) replaces the
    moment balance by N = 0 or N = W - L there: the aircraft pivots, the solve
    stops pretending it balances.
    """
    x, nose_load = u[:2], u[2]
    f = jax.vmap(_path_forces, in_axes=(0, None, 0))(gears.path, q, x)
    r_tires = jnp.log(f.vertical_lb) - jnp.log(_tire_loads(gears, frame, nose_load))
    w1 = jnp.maximum(frame.on_wheels, 1.0)
    moment = _moment(gears, frame, wheelbase, h_cg, nose_load, f.drag_lb)
    r3 = jnp.where(unloaded < 0, nose_load, jnp.where(unloaded > 0, nose_load - frame.on_wheels, moment / wheelbase))
    return jnp.concatenate([r_tires, (r3 / w1)[None]])


def _newton(gears, frame, q, wheelbase, h_cg, u0):
    """Newton's method on the 3 x 3 system: (u, unloaded flag, overloaded tires (2,), steps)."""
    x_max = gears.path.x_max
    eps = jnp.finfo(u0.dtype).eps
    ftol = 1024 * eps
    w_on = frame.on_wheels

    def step(u):
        x, nose_load = u[:2], u[2]
        f, df = _forces_and_slopes(gears, q, x)
        loads = _tire_loads(gears, frame, nose_load)
        r = jnp.log(f.vertical_lb) - jnp.log(loads)
        a = df.vertical_lb / f.vertical_lb  # d log F_z / dx > 0 along the path
        a = jnp.where(jnp.isfinite(a) & (a > 0), a, 1.0)
        # d r / d N: -1/N for the nose tire, +1/(W' - N) for the main tire.
        dr_dn = jnp.stack([-1.0, 1.0]) / (loads * gears.tires)
        moment = _moment(gears, frame, wheelbase, h_cg, nose_load, f.drag_lb)
        c = h_cg * gears.drag_tires * df.drag_lb  # d(moment)/dx = -c
        # dx = (-r - dr_dn dN) / a, then wheelbase dN + sum(c (r + dr_dn dN) / a) = -moment.
        denom = wheelbase + jnp.sum(c * dr_dn / a)
        dn = (-moment - jnp.sum(c * r / a)) / denom
        n_new = jnp.clip(nose_load + dn, 0.0, w_on)
        dn = n_new - nose_load
        x_new = jnp.clip(x + (-r - dr_dn * dn) / a, -700.0, x_max)
        overloaded = (x >= x_max) & (r < -ftol)
        # The moment balance wants N < 0 (nose lifts) or N > W - L.
        unloaded = jnp.where((nose_load <= 0) & (moment > 0), -1,
                             jnp.where((nose_load >= w_on) & (moment < 0), 1, 0)).astype(jnp.int32)
        r3 = jnp.where(unloaded != 0, 0.0, moment / (wheelbase * jnp.maximum(w_on, 1.0)))
        res = jnp.max(jnp.abs(jnp.concatenate([jnp.where(overloaded, 0.0, r), r3[None]])))
        return jnp.concatenate([x_new, n_new[None]]), res, unloaded, overloaded

    def cond(state):
        _, res, _, overloaded, i = state
        # res is the residual where the last step started: one Newton step from
        # res <= _STEP_TOL lands at the round-off floor (quadratic convergence).
        return (i < _MAX_STEPS) & (res > _STEP_TOL) & ~jnp.any(overloaded)

    def body(state):
        u, *_, i = state
        # The residual returned is the one at u, where the step started.
        u_new, res, unloaded, overloaded = step(u)
        return u_new, res, unloaded, overloaded, i + 1

    big = jnp.asarray(jnp.inf, u0.dtype)
    init = (u0, big, jnp.zeros((), jnp.int32), jnp.zeros(2, bool), jnp.zeros((), jnp.int32))
    u, _, unloaded, overloaded, steps = jax.lax.while_loop(cond, body, init)
    return u, unloaded, overloaded, steps


def _solve(gears, frame, q, wheelbase, h_cg, u0):
    """Differentiable solution u of the gear equations (IFT through ``custom_root``)."""
    sg = jax.lax.stop_gradient
    u0 = sg(u0)
    # The solve itself runs on stopped-gradient inputs: custom_root differentiates the residual instead.
    u_plain, unloaded, overloaded, _ = _newton(
        *(jax.tree_util.tree_map(sg, t) for t in (gears, frame, q, wheelbase, h_cg)), u0
    )

    def residual(u):
        return _residual(gears, frame, q, wheelbase, h_cg, u, unloaded)

    def solve(_, __):
        return u_plain

    def tangent_solve(g, y):
        jac = jax.vmap(g, out_axes=1)(jnp.eye(3, dtype=y.dtype))
        return jnp.linalg.solve(jac, y)

    u = jax.lax.custom_root(residual, u0, solve, tangent_solve)
    return u, unloaded, overloaded


def _state(gears, frame, q, weight_lb, thrust, u, unloaded, overloaded) -> GearState:
    """GearState of a solved (or hard-runway) split."""
    nose_load = jnp.clip(u[2], 0.0, frame.on_wheels)
    if gears is None:
        zero = jnp.zeros_like(nose_load)
        drags = sinks = jnp.stack([zero, zero])
        status = Status.OK
    else:
        f = jax.vmap(_path_forces, in_axes=(0, None, 0))(gears.path, q, u[:2])
        p = gears.path
        theta, dtheta = jax.vmap(_path_state)(u[:2], p.s_flat, p.z0 / p.r)
        drags = gears.drag_tires * f.drag_lb
        sinks = p.r * cos_difference(theta, theta + dtheta)
        res = jnp.abs(jnp.log(f.vertical_lb) - jnp.log(_tire_loads(gears, frame, u[2])))
        converged = jnp.all(res <= _RES_TOL)
        status = status_code(jnp.all(p.ok), ~jnp.any(overloaded), converged)
    accel = (frame.net_force - jnp.sum(drags)) * G_FT_S2 / weight_lb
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
        nose_unloaded=unloaded < 0,
        status=jnp.asarray(status, jnp.int32),
    )


def _gear_step(ac, gears, weight_lb, speed_kt, density_ratio, *, ground_friction, thrust, slope, u0):
    """(GearState, u) at one speed; ``u0`` is the warm start (e.g. the previous speed's u)."""
    frame = _airframe(ac, weight_lb, speed_kt, density_ratio, ground_friction, thrust, slope)
    if gears is None:
        # No soil drag: the moment balance is linear in N.
        nose = -frame.moment0 / ac.wheelbase_ft
        unloaded = jnp.where(nose < 0, -1, jnp.where(nose > frame.on_wheels, 1, 0)).astype(jnp.int32)
        u = jnp.stack([jnp.zeros_like(nose), jnp.zeros_like(nose), nose])
        return _state(None, frame, None, weight_lb, thrust, u, unloaded, None), u
    if isinstance(gears, _TableGears):
        return _table_step(ac, gears, weight_lb, speed_kt, frame, thrust)
    q = dynamic_pressure_psi(gears.path.rho[0], speed_kt)
    u, unloaded, overloaded = _solve(gears, frame, q, ac.wheelbase_ft, ac.cg_height_ft, u0)
    return _state(gears, frame, q, weight_lb, thrust, u, unloaded, overloaded), u


def _cold_start(ac, weight_lb, speed_kt, density_ratio, ground_friction, thrust, slope):
    """Initial u: the hard-runway split, both tires at their flattening point."""
    frame = _airframe(ac, weight_lb, speed_kt, density_ratio, ground_friction, thrust, slope)
    nose = jnp.clip(-frame.moment0 / ac.wheelbase_ft, 0.0, frame.on_wheels)
    zero = jnp.zeros_like(nose)
    return jnp.stack([zero, zero, nose])


def gear_equilibrium(
    ac: Aircraft, soil: BekkerSoil | None, weight_lb, speed_kt, density_ratio, inflation_psi,
    *, ground_friction, thrust, slope=0.0, all_main_tires_drag=True,
) -> GearState:
    """Nose/main split and acceleration at one speed (scalars; vmap for batches).

    ``ground_friction`` multiplies (W - L): mu_r for a free roll, K mu_b when
    braking (Eq. 28). ``thrust`` [lbf] is the total thrust (negative = reverse).
    ``all_main_tires_drag``: the paper's rule (every main tire makes soil drag)
    or only the rut-following count of the data file. Model A forces on every
    tire; soil=None is a hard runway.
    """
    kw = {"ground_friction": ground_friction, "thrust": thrust, "slope": slope}
    u0 = _cold_start(ac, weight_lb, speed_kt, density_ratio, **kw)
    gears = None if soil is None else _gears(ac, soil, inflation_psi, all_main_tires_drag)
    state, _ = _gear_step(ac, gears, weight_lb, speed_kt, density_ratio, u0=u0, **kw)
    return state


class _TableGears(NamedTuple):
    """Model B soil on both gears: per-tire force tables (index 0 nose, 1 main) and the inflation."""

    nose: object  #: ForceTable
    main: object  #: ForceTable
    tires: jax.Array
    drag_tires: jax.Array
    inflation_psi: jax.Array


def _table_gears(ac: Aircraft, nose_table, main_table, inflation_psi, all_main_tires_drag: bool) -> _TableGears:
    return _TableGears(nose_table, main_table, *_tire_counts(ac, all_main_tires_drag),
                       jnp.asarray(inflation_psi, float))


def _table_tire_forces(gears: _TableGears, frame, nose_load, speed_kt):
    """(drag per tire (2,), sinkage (2,), inside (2,)) at nose load N."""
    loads = jnp.stack([nose_load, frame.on_wheels - nose_load]) / gears.tires
    loads = jnp.maximum(loads, 0.0)
    out = [table_forces(t, loads[i], speed_kt, gears.inflation_psi) for i, t in enumerate((gears.nose, gears.main))]
    return tuple(jnp.stack(v) for v in zip(*out))


def _table_step(ac, gears: _TableGears, weight_lb, speed_kt, frame, thrust):
    """Gear split with Model B tables: the tire loads follow from N, so Eq. 26 is one scalar equation in N."""
    wheelbase, h_cg = ac.wheelbase_ft, ac.cg_height_ft
    w_on = frame.on_wheels

    def moment(n):
        drag, _s, _in = _table_tire_forces(gears, frame, n, speed_kt)
        return _moment(gears, frame, wheelbase, h_cg, n, drag) / wheelbase

    m_lo, m_hi = moment(jnp.zeros_like(w_on)), moment(w_on)
    # d(moment)/dN = wheelbase - h_cg d(drag)/dN > 0 while soil drag grows slower than the
    # moment arm (always, by orders of magnitude here): the root is bracketed by [0, W - L].
    scale = jnp.maximum(w_on, 1.0)
    root = monotone_root(moment, jnp.zeros_like(w_on), w_on, jnp.clip(-frame.moment0 / wheelbase, 0.0, w_on),
                         xtol=1e-10 * scale, ftol=1e-12 * scale, max_steps=30, sign_lo=-1.0)
    nose = jnp.where(m_lo >= 0, 0.0, jnp.where(m_hi <= 0, w_on, root))
    unloaded = jnp.where(m_lo > 0, -1, jnp.where(m_hi < 0, 1, 0)).astype(jnp.int32)
    drag, sink, inside = _table_tire_forces(gears, frame, nose, speed_kt)
    drags = gears.drag_tires * drag
    residual = _moment(gears, frame, wheelbase, h_cg, nose, drag) / wheelbase  # moment(nose), forces reused
    converged = (unloaded != 0) | (jnp.abs(residual) <= 1e-8 * scale)
    yes = jnp.asarray(True)
    status = jnp.where(jnp.all(inside), status_code(yes, yes, converged), Status.OUT_OF_TABLE)
    accel = (frame.net_force - jnp.sum(drags)) * G_FT_S2 / weight_lb
    accel = jnp.where(status == Status.OK, accel, jnp.nan)
    state = GearState(
        accel_ft_s2=accel, nose_load_lb=nose, main_load_lb=w_on - nose, nose_soil_drag_lb=drags[0],
        main_soil_drag_lb=drags[1], main_sinkage_in=sink[1], nose_sinkage_in=sink[0], lift_lb=frame.lift,
        aero_drag_lb=frame.drag, thrust_lb=thrust, nose_unloaded=unloaded < 0,
        status=jnp.asarray(status, jnp.int32),
    )
    return state, jnp.stack([jnp.zeros_like(nose), jnp.zeros_like(nose), nose])

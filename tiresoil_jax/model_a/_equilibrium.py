"""One-tire equilibrium of Model A: the state whose soil reaction carries the load."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .._core import fastmath as fm
from .._core.lanes import iterate_lanes
from .._core.pytree import broadcast_batch
from .._core.roots import newton_step, solved_state
from .._core.shapes import BatchInput
from .._core.status import Status, raise_on_status, raises_eagerly, status_code, status_message
from .._core.units import dynamic_pressure_psi, speed_from_dynamic_pressure_kt
from .._core.validate import (
    NON_NEGATIVE,
    POSITIVE,
    Rule,
    as_float,
    broadcast_shape_or_raise,
    check_eager,
    check_fields,
    fields_ok,
    floats,
    is_concrete,
    substitute,
)
from ._bekker import (
    FORCE_FLOATS,
    SoilForces,
    _critical_q_scalar,
    _soil_forces_scalar,
    arc_from_flat,
    cos_difference,
)
from ._params import RULES, BekkerSoil, Tire


class TireEquilibrium(NamedTuple):
    """Equilibrium of one tire (every leaf has the broadcast shape of the inputs).

    Outputs of cases whose ``status`` is not ``Status.OK`` are NaN (flags False).
    """

    drag_lb: jax.Array  #: F_x, soil retarding force [lb]
    vertical_lb: jax.Array  #: F_z, soil vertical reaction [lb] (= the load)
    sinkage_in: jax.Array  #: depth of the deepest contact point (rut depth) [in]
    deflection_in: jax.Array  #: tire deflection r (1 - cos theta) [in]
    theta_rad: jax.Array  #: half-angle of the flat [rad]
    dtheta_rad: jax.Array  #: angle of the front arc in contact [rad]
    dtheta2_rad: jax.Array  #: capped zone next to the flat [rad]
    dtheta1_rad: jax.Array  #: capped zone at the soil surface [rad]
    flat_depth_in: jax.Array  #: Z0 = (P/k)^(1/n) [in]
    critical_speed_kt: jax.Array  #: V_cr of the equilibrium state [kt] (inf if not flattened)
    capacity_lb: jax.Array  #: most load the tire carries on this soil at this speed [lb]
    above_critical: jax.Array  #: the whole front arc is at the pressure cap (bool)
    flattened: jax.Array  #: theta > 0 (bool)
    status: jax.Array  #: ``Status`` code (int32)

    def status_message(self):
        """Text of each case's status code."""
        return status_message(self.status)


# The one table of the equilibrium's inputs (Model A's parameters, the load and the speed), shared by
# the eager errors and the in-jit status codes; a safe case is substituted for invalid lanes.
_RULES = {**RULES, "load_lb": Rule(NON_NEGATIVE, 1.0e4), "speed_kt": Rule(NON_NEGATIVE, 0.0)}
_MAX_NEWTON_STEPS = 32  # force evaluations of one solve, the two ends included
_LINEAR_FINISH = 1e-7  # |log F_z - log load| below which the last Newton step is taken unevaluated
# Evaluations every lane of a batch gets together (the two ends and three Newton points: 70 % of the
# random cases are done after 5, 99 % after 6, none needs more than 7).
_FIRST_STEPS = 5
# Lanes iterated together: a quarter of the batch, at most this many (a larger block's
# intermediates leave the cache: 1e5 random cases 3.5 s uncapped, 2.1 s in blocks of 4096).
_BUFFER = 4096


def check_bekker_soil(soil: BekkerSoil, widths_in=()) -> None:
    """Eager ValueErrors for a Bekker soil's fields, named ``soil.<field>``.

    ``widths_in``: footprint widths the soil will meet; k_phi + k_c / b must be > 0 for each.
    """
    check_fields(_RULES, soil=soil)
    for b in widths_in:
        check_eager(
            "soil.k_phi + soil.k_c / width_in", soil.k_phi + soil.k_c / jnp.asarray(b, float), POSITIVE
        )


def _path_state(x, path):
    """(theta, dtheta) along the monotone load path of ``path``, parametrised by x.

    x <= 0: not flattened, dtheta = s_flat e^x; x > 0: flattened, with
    sin(theta) = (B s_flat / 2) (e^(c x) - 1), c = 2n + 1, B = ``_flat_shape(n)``.
    The solves use log F_z as their residual. Before flattening F_z is close to
    F_flat e^((2n+1) x) (static ~ dtheta^(2n+1)); after it F_z ~ F_flat + 2 P r b
    sin(theta) with F_flat ~ B P r b s_flat, so the flattened branch's map makes
    log F_z ~ log F_flat + c x there too: log F_z is close to one straight line
    across x = 0. With sin(theta) = x instead, the slope of log F_z jumped by
    2 P r b / F_flat at x = 0 (x 130 on a stiff clay, where Z0 << r), and an
    unguarded Newton step cycled between the two branches. A near-linear
    residual matters under vmap, where the slowest case sets the iteration
    count of the whole batch.
    """
    flattened = x > 0.0
    c = 2.0 * path.n + 1.0
    sin_theta = path.flat_sin_scale * jnp.expm1(c * jnp.clip(x, 0.0, path.x_max))
    theta = jnp.where(flattened, fm.arcsin(jnp.clip(sin_theta, 0.0, 1.0)), 0.0)
    dtheta_flat = arc_from_flat(theta, jnp.minimum(path.z0 / path.r, 1.0))
    dtheta = jnp.where(flattened, dtheta_flat, path.s_flat * jnp.exp(jnp.minimum(x, 0.0)))
    return theta, dtheta


def _path_sin_theta(x, path):
    """sin(theta) of the flat at path state x (0 before the tire flattens): ``_path_state`` without
    its arcsin, for the loaded radius r cos(theta) that brake torque acts on (Eq. 27)."""
    c = 2.0 * path.n + 1.0
    sin_theta = path.flat_sin_scale * jnp.expm1(c * jnp.clip(x, 0.0, path.x_max))
    return jnp.where(x > 0.0, jnp.clip(sin_theta, 0.0, 1.0), 0.0)


def _flat_shape(n):
    """B(n) = int_0^1 (1 - s^2)^n ds ~ F_flat / (P r b s_flat) for a small flattening arc.

    Near the bottom point cos t - cos a ~ (a^2 - t^2) / 2, so the static arc at
    the flattening point (k r^n (a^2/2)^n = P) carries P r b a B(n). Exact at
    n = 0 and 1, within 7 % on [0, 2] (exact 8/15 at n = 2): it only scales the
    path coordinate, so it needs no more.
    """
    return 1.0 / (1.0 + 0.5 * n)


class _TirePath(NamedTuple):
    """Load-independent data of one tire on one soil: the path x -> (theta, dtheta)."""

    r: jax.Array
    b: jax.Array
    P: jax.Array  #: p_i + p_c [psi]
    k: jax.Array  #: k_phi + k_c / b
    n: jax.Array
    rho: jax.Array
    z0: jax.Array  #: Z0 = (P/k)^(1/n) [in]
    s_flat: jax.Array  #: dtheta at the flattening point (x = 0)
    flat_sin_scale: jax.Array  #: B s_flat / 2: sin(theta) = flat_sin_scale (e^(c x) - 1) for x > 0
    x_min: jax.Array  #: lowest x a solve needs: F_z(x_min) < 1e-9 P r b (the gear's load floor)
    x_max: jax.Array  #: end of the path (deflection limit or soil at axle height)
    scale: jax.Array  #: P r b [lb], the force scale
    ok: jax.Array  #: the inputs are valid (invalid ones were replaced by a safe case)


def _tire_path(tire: Tire, soil: BekkerSoil):
    """Validate one tire + soil (scalar fields) and precompute its load path."""
    ok = fields_ok(_RULES, tire=tire, soil=soil) & (soil.k_phi + soil.k_c / tire.width_in > 0)
    safe = substitute(_RULES, ok, tire=tire, soil=soil)
    tire, soil = safe["tire"], safe["soil"]
    r, b, p_i, p_c, dmax = (
        tire.radius_in,
        tire.width_in,
        tire.inflation_psi,
        tire.carcass_psi,
        tire.max_deflection_in,
    )
    k_c, k_phi, n, rho = soil.k_c, soil.k_phi, soil.n, soil.density_slug_ft3
    P = p_i + p_c
    k = k_phi + k_c / b
    z0 = jnp.exp(jnp.log(P / k) / n)
    z0_over_r = z0 / r
    flattens = z0_over_r < 1.0
    # Floored well above 0: sqrt'(0) is infinite, Z0 underflows to 0 as n -> 0 on a stiff soil, and
    # XLA flushes denormals to 0 (so the floor is sqrt(tiny), not tiny: a 1e-154 in rut, float64).
    z0r_safe = jnp.where(flattens, jnp.maximum(z0_over_r, jnp.sqrt(jnp.finfo(z0_over_r.dtype).tiny)), 0.5)
    s_flat = jnp.where(flattens, 2.0 * fm.arcsin(jnp.sqrt(0.5 * z0r_safe)), 0.5 * jnp.pi)
    # A flattening arc below the dtype's range (n -> 0 on a stiff soil: Z0 = (P/k)^(1/n)
    # underflows) is floored; the path then starts 1e-154 rad (float64) too deep.
    s_flat = jnp.maximum(s_flat, jnp.sqrt(jnp.finfo(s_flat.dtype).tiny))
    flat_sin_scale = 0.5 * _flat_shape(n) * s_flat
    # Flattening stops at the deflection limit, or when the soil reaches axle height (a = pi/2).
    theta_bottom = 2.0 * fm.arcsin(jnp.sqrt(0.5 * jnp.minimum(dmax / r, 1.0)))
    theta_axle = fm.arccos(jnp.minimum(z0r_safe, 1.0))
    sin_max = fm.sin(jnp.minimum(theta_bottom, theta_axle))
    x_max = jnp.where(flattens, jnp.log1p(sin_max / flat_sin_scale) / (2.0 * n + 1.0), 0.0)
    # F_z(x) <= F_flat e^x on the unflattened branch (convexity, see _path_lower_bound) and
    # F_flat ~ B s_flat P r b, so x_min is below any load the gear solve asks of a tire.
    # (When F_flat itself is below that, x_min lies on the flattened branch, log F_z ~ log F_flat + c x.)
    x_raw = jnp.log(1e-9 / (2.0 * flat_sin_scale)) - 2.0
    x_min = jnp.maximum(jnp.where(x_raw > 0, x_raw / (2.0 * n + 1.0), x_raw), -700.0)
    return _TirePath(r, b, P, k, n, rho, z0, s_flat, flat_sin_scale, x_min, x_max, P * r * b, ok)


# jitted: the gear solves call it about 7 times per step; traced once, the calls share its jaxpr
# (tracing the capped forces takes about 1.2 s a copy; XLA inlines the calls, nothing else changes).
@jax.jit
def _path_forces(path: _TirePath, q, x):
    """Capped soil forces of the path state x at dynamic pressure q [psi]."""
    theta, dtheta = _path_state(x, path)
    return _soil_forces_scalar(path.r, path.b, path.P, path.k, path.n, q, theta, dtheta)


class _Solve(NamedTuple):
    """State of one equilibrium's solve: every step evaluates the forces (and their slope along the
    path) once, at ``x``. Steps 0 and 1 evaluate the path's ends (x = 0+ and x_max: the flattening
    load and the capacity); from step 2 on, bracketed Newton on log F_z(x) - log load."""

    x: jax.Array  #: where the next step evaluates; once ``done``, the answer (evaluated)
    lo: jax.Array
    hi: jax.Array
    log_flat: jax.Array  #: log F_z at x = 0+ (the flattening point)
    slope_flat: jax.Array  #: d log F_z / dx there (flattened side)
    capacity: jax.Array  #: F_z at x_max [lb]
    fx_prev: jax.Array  #: residual at the previous Newton point
    step: jax.Array  #: size of the last Newton step
    forces: SoilForces  #: forces at ``x`` once ``done`` (at x_max after step 1)
    steps: jax.Array  #: force evaluations so far
    done: jax.Array


def _end_point(path: _TirePath):
    """x = 0+, the flattening point seen from the flattened side (its slope is that branch's)."""
    return jnp.where(path.x_max > 0, jnp.minimum(1e-200, path.x_max), 0.0)


def _predict(path: _TirePath, log_load, log_flat, slope_flat, log_cap, slope_cap):
    """Bracket and first Newton point from the two ends (values and slopes of log F_z).

    Flattened branch (load above the flattening load): inverse cubic Hermite interpolation of x
    against log F_z between x = 0 and x_max, where that cubic is monotone (Fritsch-Carlson), else
    linear. Unflattened: log F_z ~ log F_flat + (2n + 1) x (static F_z ~ dtheta^(2n+1)).
    """
    in_flat = log_load > log_flat
    height = log_cap - log_flat
    t = jnp.clip((log_load - log_flat) / jnp.where(height > 0, height, 1.0), 0.0, 1.0)
    x_max = path.x_max
    # Slopes of x(log F) at both ends, in units of x_max per unit t.
    alpha = height / jnp.where(slope_flat > 0, slope_flat, jnp.inf) / jnp.where(x_max > 0, x_max, 1.0)
    beta = height / jnp.where(slope_cap > 0, slope_cap, jnp.inf) / jnp.where(x_max > 0, x_max, 1.0)
    monotone = (alpha * alpha + beta * beta <= 9.0) & (alpha >= 0) & (beta >= 0)
    t2, t3 = t * t, t * t * t
    cubic = alpha * (t3 - 2.0 * t2 + t) + (3.0 * t2 - 2.0 * t3) + beta * (t3 - t2)
    x_flat = x_max * jnp.where(monotone, cubic, t)
    x_unflat = (log_load - log_flat) / (2.0 * path.n + 1.0)
    # F_z(s_flat e^x) <= F_flat e^x (F_z is convex in dtheta from 0), so x = log(L/F_flat) - 1 brackets.
    lo = jnp.where(in_flat, 0.0, jnp.maximum(log_load - log_flat - 1.0, -700.0))
    hi = jnp.where(in_flat, x_max, 0.0)
    x0 = jnp.clip(jnp.where(in_flat, x_flat, x_unflat), lo, hi)
    return lo, hi, x0


def _solve_step(path: _TirePath, q, load, s: _Solve):
    """One force evaluation of one lane's solve (see ``_solve_lanes``), for a lane not yet done."""
    dtype = path.scale.dtype
    eps = jnp.finfo(dtype).eps
    log_load = jnp.log(load)
    ftol = 1024 * eps
    tiny = path.scale * jnp.sqrt(jnp.finfo(dtype).tiny)

    forces, d_forces = jax.jvp(lambda y: _path_forces(path, q, y), (s.x,), (jnp.ones_like(s.x),))
    fz_here = forces.vertical_lb  # F_z at s.x (at step 1: the capacity)
    # F_flat underflows to 0 when the flattening arc does (n -> 0 on a stiff soil): floored for the logs.
    fz = jnp.maximum(forces.vertical_lb, tiny)
    log_fz, slope = jnp.log(fz), d_forces.vertical_lb / fz
    first, second = s.steps == 0, s.steps == 1
    # Step 0 (x = 0+): the flattening load; step 1 (x = x_max): the capacity, then the first guess.
    log_flat = jnp.where(first, log_fz, s.log_flat)
    slope_flat = jnp.where(first, slope, s.slope_flat)
    lo_p, hi_p, x0 = _predict(path, log_load, log_flat, slope_flat, log_fz, slope)
    overload = second & (load >= fz_here)
    # Newton (from step 2): the point just evaluated is the answer when its residual is at the
    # round-off floor of log F_z, or the step that led here was already below it.
    r = log_fz - log_load
    xtol = 64 * eps * (1.0 + jnp.abs(s.x))
    newton = s.steps >= 2
    # At the floor: the step that led here was below it, or the residual (below sqrt(ftol)) stopped
    # halving there (quadratic convergence would have gone far below).
    stalled = (jnp.abs(r) <= jnp.sqrt(ftol)) & (jnp.abs(r) > 0.5 * jnp.abs(s.fx_prev))
    at_floor = newton & ((s.step <= xtol) | stalled | (r == 0))
    carry, step, _ = newton_step(lambda _: (r, slope), (s.x, s.lo, s.hi, -jnp.ones_like(s.x)))
    # Close enough for the last Newton step to land at round-off (its error ~ r^2): take it, with
    # the forces moved along their tangent (error O(step^2)), instead of evaluating there again.
    # (Also at |r| <= ftol: in float32 that is 1e-4, and the step still gains four digits.)
    final = newton & ~at_floor & (jnp.abs(r) <= max(_LINEAR_FINISH, ftol)) & (step > 0)
    moved = carry[0] - s.x
    forces = forces._replace(
        **{
            name: jnp.where(
                final, getattr(forces, name) + getattr(d_forces, name) * moved, getattr(forces, name)
            )
            for name in FORCE_FLOATS
        }
    )
    x_next = jnp.where(first, path.x_max, jnp.where(second, x0, carry[0]))
    x_done = jnp.where(final, carry[0], s.x)
    lo = jnp.where(second, lo_p, jnp.where(newton, carry[1], s.lo))
    hi = jnp.where(second, hi_p, jnp.where(newton, carry[2], s.hi))
    out_of_steps = s.steps + 1 >= _MAX_NEWTON_STEPS
    done = at_floor | final | overload | out_of_steps
    # Only a lane's last evaluation is its answer (an overload's is the one at x_max).
    forces = jax.tree_util.tree_map(lambda new, old: jnp.where(done, new, old), forces, s.forces)
    nxt = _Solve(
        x=jnp.where(done, x_done, x_next),
        lo=lo,
        hi=hi,
        log_flat=log_flat,
        slope_flat=slope_flat,
        capacity=jnp.where(second, fz_here, s.capacity),
        fx_prev=jnp.where(newton, r, s.fx_prev),
        step=jnp.where(newton, step, s.step),
        forces=forces,
        steps=s.steps + 1,
        done=done,
    )
    # (No select on s.done here: the loop stops a lane once it is done; under vmap the batched
    # while_loop itself keeps the finished lanes' state.)
    return nxt


def _solve_start(path: _TirePath, q):
    """The state before a lane's first force evaluation (at x = 0+)."""
    zero = jnp.zeros_like(path.x_max)
    big = jnp.full_like(zero, jnp.inf)
    blank = jax.eval_shape(lambda: _path_forces(path, q, zero))
    init = _Solve(
        x=_end_point(path),
        lo=zero,
        hi=zero,
        log_flat=zero,
        slope_flat=zero,
        capacity=zero,
        fx_prev=big,
        step=big,
        forces=jax.tree_util.tree_map(lambda a: jnp.zeros(a.shape, a.dtype), blank),
        steps=jnp.zeros((), jnp.int32),
        done=jnp.zeros((), bool),
    )
    return init


def _solve_lanes(path: _TirePath, q, load):
    """The path states x of a batch of equilibria (leading axis: F_z(x) = load, or x_max when it
    exceeds the capacity), the forces there, the capacities and each lane's force evaluations. No
    gradient (``_attach``).

    Each lane is a loop whose body is the solve's one force evaluation (``_solve_step``), run by
    ``iterate_lanes``: every lane gets ``_FIRST_STEPS`` evaluations, a block of lanes at a time,
    and the lanes still running then finish in a buffer of the same size, so that a batch costs
    about its typical lane (5.1 evaluations on 20,000 random cases), not its slowest (7). One copy
    of the force code in the program (compile time grows with copies). Measured on the 2-core
    host against one vmapped ``while_loop``: 20,000 random cases 0.43 -> 0.38 s, 100,000 cases
    9.8 -> 2.2 s (the whole batch's intermediates no longer pass through memory every step),
    results bit-identical.
    """
    lanes = load.shape[0]
    init = jax.vmap(_solve_start)(path, q)
    s = iterate_lanes(
        lambda a, s: _solve_step(*a, s),
        lambda a, s: ~s.done,
        (path, q, load),
        init,
        first_steps=_FIRST_STEPS,
        buffer=min(max(8, lanes // 4), _BUFFER),
    )
    return s.x, s.forces, s.capacity, s.steps


def _setup_scalar(tire: Tire, soil: BekkerSoil, load, speed):
    """Validated inputs of one case: (path, q, the load the solve aims at, the load, ok)."""
    path = _tire_path(tire, soil)
    ok = path.ok & fields_ok(_RULES, load_lb=load, speed_kt=speed)
    safe = substitute(_RULES, ok, load_lb=load, speed_kt=speed)
    load, speed = safe["load_lb"], safe["speed_kt"]
    q = dynamic_pressure_psi(path.rho, speed)
    # Zero load is the untouched state; solve with a tiny positive load instead (log residual).
    eps = jnp.finfo(path.scale.dtype).eps
    load_pos = jnp.where(load <= 0, eps * path.scale, load)
    return path, q, load_pos, load, ok


def _point_forces(args, x):
    """The float leaves of the forces at the path states x (2,): the root and the path's end."""
    path, q = args[0], args[1]
    f = jax.vmap(_path_forces, in_axes=(None, None, 0))(path, q, x)
    return tuple(getattr(f, name) for name in FORCE_FLOATS)


def _given_residual(args, u, values):
    """u = (x, x_cap): log F_z(x) = log load where the load fits (else x at the path's end, an
    overload), and x_cap at the path's end, whose forces are the capacity."""
    path, _q, load_pos, fits = args
    vertical = values[1]
    first = jnp.where(fits, jnp.log(vertical[0]) - jnp.log(load_pos), u[0] - path.x_max)
    return jnp.stack([first, u[1] - path.x_max])


def _attach(path: _TirePath, q, load_pos, load, ok, x_star, forces, capacity):
    """The equilibrium of one lane from its solve, with gradients (``solved_state``): the root's by the
    implicit function theorem, the forces' at the root and at the path's end (the capacity) from
    one evaluation of their slope along the path and one of their change with the parameters, both
    at the two points, in a derivative only."""
    sg = jax.lax.stop_gradient
    fits = load <= capacity
    # The solve's values at the end of the path: only F_z (the capacity) is used from that point.
    at_end = tuple(capacity if name == "vertical_lb" else getattr(forces, name) for name in FORCE_FLOATS)
    values = tuple(jnp.stack([getattr(forces, name), end]) for name, end in zip(FORCE_FLOATS, at_end))
    u0 = jnp.stack([x_star, path.x_max])
    u, values = solved_state(
        _point_forces, _given_residual, None, (path, q, load_pos, fits), sg(u0), sg(values)
    )
    out = forces._replace(**{name: v[0] for name, v in zip(FORCE_FLOATS, values)})
    return _finish(path, q, load, ok, u[0], out, values[1][1])


def _finish(path: _TirePath, q, load, ok, x, out: SoilForces, capacity):
    """The equilibrium's outputs from the solved state x and the forces there."""
    r, P, k, n, rho, z0 = path.r, path.P, path.k, path.n, path.rho, path.z0
    scale = path.scale
    eps = jnp.finfo(scale.dtype).eps
    zero_load = load <= 0
    fits = load <= capacity
    theta, dtheta = _path_state(x, path)
    theta = jnp.where(zero_load, 0.0, theta)
    dtheta = jnp.where(zero_load, 0.0, dtheta)
    out = out._replace(
        drag_lb=jnp.where(zero_load, 0.0, out.drag_lb),
        vertical_lb=jnp.where(zero_load, 0.0, out.vertical_lb),
        dtheta1_rad=jnp.where(zero_load, 0.0, out.dtheta1_rad),
        dtheta2_rad=jnp.where(zero_load, 0.0, out.dtheta2_rad),
    )
    converged = jnp.abs(out.vertical_lb - load) <= jnp.sqrt(eps) * 1e-2 * scale
    status = status_code(ok, fits, converged)
    good = status == Status.OK
    q_cr = _critical_q_scalar(P, k, n, r, theta, dtheta)
    v_cr = speed_from_dynamic_pressure_kt(q_cr, rho)

    def mask(x):
        return jnp.where(good, x, jnp.nan)

    return TireEquilibrium(
        drag_lb=mask(out.drag_lb),
        vertical_lb=mask(out.vertical_lb),
        sinkage_in=mask(r * cos_difference(theta, theta + dtheta)),
        deflection_in=mask(2.0 * r * fm.sin(0.5 * theta) ** 2),  # r (1 - cos theta) without cancellation
        theta_rad=mask(theta),
        dtheta_rad=mask(dtheta),
        dtheta2_rad=mask(out.dtheta2_rad),
        dtheta1_rad=mask(out.dtheta1_rad),
        flat_depth_in=jnp.where(ok, z0, jnp.nan),
        critical_speed_kt=mask(v_cr),
        capacity_lb=jnp.where(ok, capacity, jnp.nan),
        above_critical=good & out.above_critical,
        flattened=good & (theta > 0),
        status=status,
    )


def _equilibrium_flat(tire: Tire, soil: BekkerSoil, load, speed):
    """Equilibria of a batch (every leaf 1-D, one length); also returns each lane's force evaluations."""
    path, q, load_pos, load, ok = jax.vmap(_setup_scalar)(tire, soil, load, speed)
    sg = jax.lax.stop_gradient
    x_star, forces, capacity, steps = _solve_lanes(sg(path), sg(q), sg(load_pos))
    return jax.vmap(_attach)(path, q, load_pos, load, ok, x_star, forces, capacity), steps


@jax.jit
def _equilibrium_batched(inputs):
    return broadcast_batch(lambda *flat: _equilibrium_flat(*flat)[0], *inputs)


def _leaves(tire: Tire, soil: BekkerSoil, load_lb, speed_kt):
    """The inputs (tire, soil, load, speed) as float arrays, the pytrees kept as pytrees (a TypeError
    naming the field for a non-number)."""
    if not isinstance(tire, Tire):
        raise TypeError(f"tire must be a Tire, got {type(tire).__name__}")
    if not isinstance(soil, BekkerSoil):
        raise TypeError(f"soil must be a BekkerSoil, got {type(soil).__name__}")
    return (
        floats("tire", tire),
        floats("soil", soil),
        as_float("load_lb", load_lb),
        as_float("speed_kt", speed_kt),
    )


def tire_equilibrium(
    tire: Tire, soil: BekkerSoil, load_lb: BatchInput, speed_kt: BatchInput, *, on_error: str = "raise"
) -> TireEquilibrium:
    """Equilibrium of a tire rolling on Bekker soil under a vertical load (Model A).

    Finds the flat half-angle theta (or, before the tire flattens, the contact
    arc dtheta) at which the capped soil reaction F_z equals ``load_lb``, and
    returns the soil drag F_x, sinkage and the regime.

    Args:
        tire: ``Tire``; its fields may be arrays.
        soil: ``BekkerSoil``; its fields may be arrays.
        load_lb: vertical load on the tire [lb], >= 0.
        speed_kt: ground speed [kt], >= 0.
        on_error: ``"raise"`` (default), when called eagerly, raises ``ValueError`` for
            an invalid input, ``OverloadError`` (a ``ValueError``) for an overload and
            ``NotConvergedError`` (a ``RuntimeError``); ``"status"`` returns status codes
            (under jit/vmap/grad only status codes are possible).

    All inputs broadcast against each other; every output leaf has the broadcast
    shape. Compiled once per shape. Differentiable in every continuous input
    (implicit-function-theorem gradients through the root-finds).
    """
    raises = raises_eagerly(on_error)
    inputs = _leaves(tire, soil, load_lb, speed_kt)
    tire, soil, load_lb, speed_kt = inputs
    eager = raises and is_concrete(inputs)
    if eager:
        check_fields(_RULES, tire=tire, soil=soil, load_lb=load_lb, speed_kt=speed_kt)
        shape = broadcast_shape_or_raise(tire=tire, soil=soil, load_lb=load_lb, speed_kt=speed_kt)
        check_eager("soil.k_phi + soil.k_c / tire.width_in", soil.k_phi + soil.k_c / tire.width_in, POSITIVE)
    result = _equilibrium_batched(inputs)
    if eager:

        def detail(code, idx):
            if code != Status.OVERLOAD:
                return None
            load = float(jnp.broadcast_to(load_lb, shape)[idx])
            return (
                f"load_lb = {load!r} exceeds the tire's capacity of {float(result.capacity_lb[idx]):.6g} lb "
                "on this soil at this speed (it bottoms at max_deflection_in or sinks to the axle)"
            )

        raise_on_status("tire_equilibrium", result.status, detail)
    return result

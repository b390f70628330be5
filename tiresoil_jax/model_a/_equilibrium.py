"""One-tire equilibrium of Model A: the state whose soil reaction carries the load."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .._core import fastmath as fm
from .._core.pytree import broadcast_batch
from .._core.roots import implicit_root, newton_converged, newton_step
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
from ._bekker import _critical_q_scalar, _soil_forces_scalar, arc_from_flat, cos_difference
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
_MAX_NEWTON_STEPS = 30
_FIXED_NEWTON_STEPS = 6  # every lane; then the stragglers, 1/_STRAGGLER_SHARE of the batch at a time
_STRAGGLER_SHARE = 16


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


def _path_lower_bound(path: _TirePath, f_flat, load):
    """An x with F_z(x) <= load on the unflattened branch (F_z(s_flat e^x) <= F_flat e^x: convexity)."""
    return jnp.maximum(jnp.log(load / f_flat) - 1.0, -700.0)


class _Lane(NamedTuple):
    """One equilibrium's load-independent path and its solve's bracket and first guess."""

    path: _TirePath
    q: jax.Array  #: dynamic pressure [psi]
    load: jax.Array  #: the load the solve aims at [lb] (> 0: a zero load is solved as eps P r b)
    capacity: jax.Array  #: F_z at the end of the path [lb]
    lo: jax.Array
    hi: jax.Array
    x0: jax.Array


def _lane(path: _TirePath, q, load):
    """Bracket and first guess of the root of log F_z(x) = log load, from F_z at x = 0 and x_max.

    Both ends are one vmapped force evaluation (one copy of the force code in the program).
    """
    eps = jnp.finfo(path.scale.dtype).eps
    zero = jnp.zeros_like(path.x_max)
    ends = jax.vmap(lambda x: _path_forces(path, q, x).vertical_lb)(jnp.stack([zero, path.x_max]))
    # F_flat underflows to 0 when the flattening arc does (n -> 0 on a stiff soil): floor it for the logs.
    f_flat = jnp.maximum(ends[0], path.scale * jnp.sqrt(jnp.finfo(path.scale.dtype).tiny))
    capacity = ends[1]
    in_flat = load > f_flat
    log_ratio = jnp.log(load / f_flat)
    # F_z(s_flat e^x) <= F_flat e^x (F_z is convex in dtheta from 0), so x = log(L/F_flat) - 1 brackets.
    lo = jnp.where(in_flat, zero, _path_lower_bound(path, f_flat, load))
    hi = jnp.where(in_flat, path.x_max, zero)
    # On the flattened branch log F_z is close to linear in x (see _path_state).
    x0_flat = log_ratio / jnp.log(jnp.maximum(capacity / f_flat, 1.0 + eps)) * path.x_max
    x0 = jnp.clip(jnp.where(in_flat, x0_flat, log_ratio / (2.0 * path.n + 1.0)), lo, hi)
    return _Lane(path, q, load, capacity, lo, hi, x0)


def _residual(lane: _Lane, x):
    return jnp.log(_path_forces(lane.path, lane.q, x).vertical_lb) - jnp.log(lane.load)


class _Newton(NamedTuple):
    carry: tuple  #: (x, lo, hi, sign of the residual at lo)
    step: jax.Array  #: size of the last step
    fx: jax.Array  #: residual where the last step started
    fx_prev: jax.Array
    steps: jax.Array


def _newton_start(lane: _Lane):
    big = jnp.full_like(lane.x0, jnp.inf)
    # sign -1 at lo: F_z(lo) <= load by construction of the bracket.
    return _Newton(
        (lane.x0, lane.lo, lane.hi, -jnp.ones_like(lane.x0)), big, big, big, jnp.zeros((), jnp.int32)
    )


def _newton_done(lane: _Lane, s: _Newton):
    """Converged (|residual| at the log F_z round-off floor, a step below it, or stalled there), or out of steps."""
    eps = jnp.finfo(lane.x0.dtype).eps
    ftol, xtol = 1024 * eps, 64 * eps * (1.0 + jnp.abs(lane.x0))
    return newton_converged(s.fx, s.fx_prev, s.step, ftol=ftol, xtol=xtol) | (s.steps >= _MAX_NEWTON_STEPS)


def _newton_iterate(lane: _Lane, s: _Newton):
    """One safeguarded Newton step on log F_z; a finished lane stays as it is."""

    def f_and_df(x):
        return jax.jvp(lambda y: _residual(lane, y), (x,), (jnp.ones_like(x),))

    carry, step, fx = newton_step(f_and_df, s.carry)
    new = _Newton(carry, step, fx, s.fx, s.steps + 1)
    done = _newton_done(lane, s)
    return jax.tree_util.tree_map(lambda old, nxt: jnp.where(done, old, nxt), s, new)


def _solve_lanes(lanes: _Lane):
    """Roots x of a batch of lanes (leading axis): fixed work for all, then the stragglers apart.

    Every lane takes ``_FIXED_NEWTON_STEPS`` steps (most converge in 3). The lanes that have
    not converged are then gathered, ``_STRAGGLER_BUFFER`` share of the batch at a time, and
    finished in a while loop of their own, so a slow lane no longer costs a step of the whole
    batch. No gradient: ``_ift_root`` attaches it.
    """
    count = lanes.q.shape[0]
    buffer = max(1, -(-count // _STRAGGLER_SHARE))
    iterate = jax.vmap(_newton_iterate)
    done_fn = jax.vmap(_newton_done)
    state = jax.vmap(_newton_start)(lanes)
    state = jax.lax.fori_loop(0, _FIXED_NEWTON_STEPS, lambda _, s: iterate(lanes, s), state)
    take = jax.tree_util.tree_map

    def group_cond(c):
        _, pending = c
        return jnp.any(pending)

    def group_body(c):
        state, pending = c
        idx = jnp.nonzero(pending, size=buffer, fill_value=count)[0]
        real = idx < count
        safe = jnp.minimum(idx, count - 1)
        sub_lanes = take(lambda a: a[safe], lanes)
        sub = take(lambda a: a[safe], state)
        sub = jax.lax.while_loop(
            lambda s: jnp.any(real & ~done_fn(sub_lanes, s)), lambda s: iterate(sub_lanes, s), sub
        )
        state = take(lambda a, b: a.at[idx].set(b, mode="drop"), state, sub)
        return state, pending.at[idx].set(False, mode="drop")

    state, _ = jax.lax.while_loop(group_cond, group_body, (state, ~done_fn(lanes, state)))
    return state.carry[0], state.steps


def _ift_root(lane: _Lane, x_star):
    """x_star (a root found without gradient) with the implicit-function-theorem gradient attached."""
    return implicit_root(lambda x: _residual(lane, x), x_star)


def _setup_scalar(tire: Tire, soil: BekkerSoil, load, speed):
    """Validated inputs of one case and its solve lane."""
    path = _tire_path(tire, soil)
    ok = path.ok & fields_ok(_RULES, load_lb=load, speed_kt=speed)
    safe = substitute(_RULES, ok, load_lb=load, speed_kt=speed)
    load, speed = safe["load_lb"], safe["speed_kt"]
    q = dynamic_pressure_psi(path.rho, speed)
    # Zero load is the untouched state; solve with a tiny positive load instead (log residual).
    eps = jnp.finfo(path.scale.dtype).eps
    load_pos = jnp.where(load <= 0, eps * path.scale, load)
    return _lane(path, q, load_pos), load, ok


def _finish_scalar(lane: _Lane, load, ok, x):
    """The equilibrium at the root x of one lane (x = x_max when the load exceeds the capacity)."""
    path = lane.path
    r, P, k, n, rho, z0 = path.r, path.P, path.k, path.n, path.rho, path.z0
    scale = path.scale
    eps = jnp.finfo(scale.dtype).eps
    zero_load = load <= 0
    capacity = lane.capacity
    fits = load <= capacity
    x = jnp.where(load >= capacity, path.x_max, x)
    out = _path_forces(path, lane.q, x)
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
    """Equilibria of a batch (every leaf 1-D, one length); also returns each lane's Newton step count."""
    lanes, load, ok = jax.vmap(_setup_scalar)(tire, soil, load, speed)
    x_star, steps = _solve_lanes(jax.lax.stop_gradient(lanes))
    x = jax.vmap(_ift_root)(lanes, jax.lax.stop_gradient(x_star))
    return jax.vmap(_finish_scalar)(lanes, load, ok, x), steps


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

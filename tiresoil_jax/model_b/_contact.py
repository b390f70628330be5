"""Model B contact solve: a multi-spring tire rolling on a viscoelastic layer (Eqs. 42-44).

Strip k of the footprint is centred on spring k (length dx, the spring spacing).
With h_a the axle height above the undisturbed surface, the undeflected tire
reaches delta_k = R sin theta_k - h_a below the surface; compatibility is

    eps_vk + z_k = delta_k,   z_k = sum_j (G1_kj + c_j G2_kj) p_j,

with z the (downward) soil deflection, p_j = f_vj / (b_j dx) the strip pressure,
c_j = mu0 + tan alpha_j - cot theta_j the ratio of tangential to normal load of
strip j, and tan alpha = -dz/dx the slope of the deformed surface (a surface
rising ahead adds drag). The slope comes from the point kernels at the strip
edges, so c solves the small linear system (I + S2 diag p) c = c0 - S1 p.

Unknowns (why this choice): w_k with eps_vk = w_k^2 for w_k >= 0 and
eps_vk = w_k (a gap) for w_k < 0. The pressure near a contact edge goes like
sqrt(eps_v) (Eq. 41's width) but is linear in w, and the deflection is
continuous with a nonzero one-sided slope on each side, so the Jacobian never
becomes singular at an edge and strips can enter or leave contact without
chatter. The axle height h_a is the last unknown; its equation is
(sum_j f_vj - load) / load = 0. All N + 1 equations are solved together by a
damped Newton iteration (backtracking on the residual norm) and differentiated
by the implicit function theorem through ``jax.lax.custom_root``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._core.lanes import iterate_lanes
from .._core.pytree import broadcast_batch, params_pytree, replace
from .._core.roots import bisect, implicit_root
from .._core.shapes import BatchInput
from .._core.status import Status, raise_on_status, raises_eagerly, status_code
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
from ._layer import (
    IN_S_PER_KNOT,
    ViscoelasticSoil,
    _compliance_on_rule,
    _element_from,
    _point_from,
    element_kernels,
    point_kernels,
)
from ._springtire import SpringTire, spring_geometry, spring_vertical_force

_MAX_STEPS = 60


def _tol(dtype):
    # 1.8e-11 in float64, 6e-5 in float32: about eps^(3/4), where Newton has converged quadratically
    return 10.0 * float(jnp.finfo(dtype).eps) ** 0.75


_HALVINGS = 5


@params_pytree
class RollingContact:
    """Result of ``rolling_contact``; per-case fields have the broadcast batch shape.

    Strip fields have a trailing axis of the tire's spring count N.
    """

    drag_lb: jax.Array  #: F_D, horizontal soil force on the tire, against the motion [lb]
    vertical_lb: jax.Array  #: F_t = sum of the strips' vertical forces (= the load when solved) [lb]
    #: moment of the soil forces about the axle [in lb], counter-clockwise positive seen with travel to the
    #: right: vertical forces ahead of the axle count positive, the drag acting below it negative
    moment_in_lb: jax.Array
    sinkage_in: jax.Array  #: z_s, soil deflection at the footprint's trailing edge [in]
    footprint_length_in: jax.Array  #: distance between the rear and front contact edges [in]
    axle_height_in: jax.Array  #: axle height above the undisturbed surface [in]
    max_soil_deflection_in: jax.Array  #: largest soil deflection under the strips [in]
    strip_x_in: jax.Array  #: (N,) strip centres (x positive in the direction of travel) [in]
    pressure_psi: jax.Array  #: (N,) strip pressures p_j [psi]
    soil_deflection_in: jax.Array  #: (N,) downward soil deflection z at the strip centres [in]
    tire_deflection_in: jax.Array  #: (N,) vertical tire deflection eps_v (negative: a gap) [in]
    slope: jax.Array  #: (N,) tan alpha = -dz/dx of the deformed surface at the strips [-]
    tangential_ratio: (
        jax.Array
    )  #: (N,) c_j = mu0 + tan alpha_j - cot theta_j, shear/normal load of each strip
    footprint_truncated: jax.Array  #: the first or last spring is in contact (extend the springs)
    steps: jax.Array  #: Newton steps taken
    status: jax.Array  #: ``Status`` code (int32)


def _strip_geometry(tire: SpringTire):
    x = jnp.asarray(tire.spring_x_in, dtype=float)
    dx = (x[-1] - x[0]) / (x.shape[0] - 1)
    return x, dx, x - 0.5 * dx, x + 0.5 * dx


def contact_kernels(tire: SpringTire, soil: ViscoelasticSoil, speed_kt, *, order: int = 12):
    """(G1, G2, S1, S2): element influence (N, N) and slope (N, N) matrices for one speed.

    z = (G1 + G2 diag c) p is the soil deflection at the strip centres [in] for
    strip pressures p [psi]; dz/dx = (S1 + S2 diag c) p. The strips are evenly
    spaced, so every matrix is Toeplitz: the kernels are evaluated at the 2N - 1
    centre offsets and 2N edge offsets only, then gathered.
    """
    x, dx, _lo, _hi = _strip_geometry(tire)
    n = x.shape[0]
    m = jnp.arange(-(n - 1), n, dtype=float)
    compliance = _compliance_on_rule(soil, jnp.asarray(speed_kt, dtype=float) * IN_S_PER_KNOT, order)
    e1, e2 = _element_from(compliance, order, m * dx, jnp.array([-0.5]) * dx, jnp.array([0.5]) * dx)
    half = jnp.concatenate([m - 0.5, jnp.array([n - 0.5])]) * dx  # (2N,) offsets (m -/+ 1/2) dx
    k1, k2 = _point_from(compliance, order, half)
    idx = jnp.arange(n)[:, None] - jnp.arange(n)[None, :] + (n - 1)  # k - j shifted to >= 0
    # x_k - lo_j = (k - j + 1/2) dx -> half[idx + 1]; x_k - hi_j = (k - j - 1/2) dx -> half[idx]
    return e1[idx, 0], e2[idx, 0], k1[idx + 1] - k1[idx], k2[idx + 1] - k2[idx]


def _contact_kernels_dense(tire: SpringTire, soil: ViscoelasticSoil, speed_kt, *, order: int = 12):
    """Reference for ``contact_kernels`` without the Toeplitz shortcut (tests)."""
    x, _dx, lo, hi = _strip_geometry(tire)
    g1, g2 = element_kernels(soil, speed_kt, x, lo, hi, order=order)
    offsets = jnp.concatenate([x[:, None] - lo[None, :], x[:, None] - hi[None, :]], axis=1)
    k1, k2 = point_kernels(soil, speed_kt, offsets, order=order)
    n = x.shape[0]
    return g1, g2, k1[:, :n] - k1[:, n:], k2[:, :n] - k2[:, n:]


def _pressure(tire: SpringTire, sin_t, dx, w):
    """Strip pressure [psi] and vertical force [lb] as functions of the unknown w."""
    wp = jnp.maximum(w, 0.0)
    e = wp * wp
    force = spring_vertical_force(tire.q1_lb_in, tire.q2_lb_in2, sin_t, e)
    b0 = tire.width_in
    # f_v / (b dx) with b = 2 w sqrt(b0 - w^2) written without the 0/0 at w = 0
    root = jnp.sqrt(jnp.maximum(b0 - e, 0.25 * b0))
    p_small = wp * (tire.q1_lb_in + tire.q2_lb_in2 * e / sin_t) / (2.0 * root * dx)
    p_big = force / (b0 * dx)
    p = jnp.where(e <= 0.5 * b0, p_small, p_big)
    return jnp.where(w > 0, p, 0.0), jnp.where(w > 0, force, 0.0)


def _deflection(w):
    return jnp.where(w >= 0, w * w, w)


def _tangential_ratio(tire, geo, kernels, p, slope_drag):
    _g1, _g2, s1, s2 = kernels
    c0 = tire.friction + geo
    if not slope_drag:
        return c0
    n = p.shape[0]
    return jnp.linalg.solve(jnp.eye(n) + s2 * p[None, :], c0 - s1 @ p)


def _strip_state(tire, kernels, w, slope_drag):
    """(sin theta, pressure, vertical force, tangential ratio c, soil deflection z) of the strips for unknowns w."""
    g1, g2, _s1, _s2 = kernels
    x, dx, _lo, _hi = _strip_geometry(tire)
    sin_t, geo = spring_geometry(tire.radius_in, x)
    p, force = _pressure(tire, sin_t, dx, w)
    c = _tangential_ratio(tire, geo, kernels, p, slope_drag)
    return sin_t, p, force, c, g1 @ p + g2 @ (c * p)


def _residual(tire, kernels, load, u, slope_drag, given_height=False):
    w, h_axle = u[:-1], u[-1]
    sin_t, _p, force, _c, z = _strip_state(tire, kernels, w, slope_drag)
    r = _deflection(w) + z - (tire.radius_in * sin_t - h_axle)
    # the last equation fixes the load, or (given_height) the axle height carried in ``load``
    last = (h_axle - load) if given_height else (jnp.sum(force) - load) / load
    return jnp.concatenate([r, last[None]])


def _rigid_deflection(tire, load):
    """Deflection on a rigid surface carrying ``load`` (bisection; a start for Newton)."""
    x = jnp.asarray(tire.spring_x_in, dtype=float)
    sin_t, _ = spring_geometry(tire.radius_in, x)
    drop = tire.radius_in * (1.0 - sin_t)

    def is_low(d):
        return jnp.sum(spring_vertical_force(tire.q1_lb_in, tire.q2_lb_in2, sin_t, d - drop)) < load

    lo, hi = bisect(is_low, jnp.zeros_like(load), 0.5 * tire.width_in + jnp.zeros_like(load), 60)
    return 0.5 * (lo + hi)


def _start(tire, kernels, load, slope_drag, given_height=False):
    x, _dx, _lo, _hi = _strip_geometry(tire)
    sin_t, _geo = spring_geometry(tire.radius_in, x)
    if given_height:
        # start from the tire pressed into an undeformed surface at this axle height
        e = tire.radius_in * sin_t - load
        w = jnp.where(e > 0, jnp.sqrt(jnp.maximum(e, 0.0)), e)
        return jnp.concatenate([w, jnp.asarray(load)[None]])
    d0 = _rigid_deflection(tire, load)
    e = d0 - tire.radius_in * (1.0 - sin_t)
    w = jnp.where(e > 0, jnp.sqrt(jnp.maximum(e, 0.0)), e)
    _sin, p, _f, _c, z = _strip_state(tire, kernels, w, slope_drag)
    z_mean = jnp.sum(jnp.where(e > 0, z * p, 0.0)) / jnp.maximum(jnp.sum(p), 1e-300)
    return jnp.concatenate([w, (tire.radius_in - d0 - z_mean)[None]])


def _newton_iteration(slope_drag, given_height=False, max_steps=_MAX_STEPS, stall_limit=None):
    """(residual, step, active) of the damped Newton iteration on one case.

    Each takes ``args = (tire, kernels, load)``; the state is ``(u, r, steps, stalls)``.
    ``stall_limit``: stop after that many steps in a row without an acceptable descent.
    """

    def res(args, u):
        tire, kernels, load = args
        return _residual(tire, kernels, load, u, slope_drag, given_height)

    alphas = 0.5 ** jnp.arange(_HALVINGS + 1, dtype=float)
    stall_limit = max_steps if stall_limit is None else stall_limit

    def active(args, state):
        _u, r, i, stalls = state
        return (i < max_steps) & (jnp.max(jnp.abs(r)) > _tol(r.dtype)) & (stalls < stall_limit)

    def step(args, state):
        u, r, i, stalls = state
        jac = jax.jacfwd(lambda v: res(args, v))(u)
        delta = jnp.linalg.solve(jac, r)
        delta = jnp.where(jnp.all(jnp.isfinite(delta)), delta, 0.0)
        trials = u[None, :] - alphas[:, None] * delta[None, :]
        r_trials = jax.vmap(lambda v: res(args, v))(trials)
        norms = jnp.max(jnp.abs(r_trials), axis=1)
        norms = jnp.where(jnp.isfinite(norms), norms, jnp.inf)
        base = jnp.max(jnp.abs(r))
        ok = norms < (1.0 - 1e-4 * alphas) * base
        pick = jnp.where(jnp.any(ok), jnp.argmax(ok), jnp.argmin(norms))
        stalls = jnp.where(jnp.any(ok), 0, stalls + 1)
        return trials[pick], r_trials[pick], i + 1, stalls

    return res, step, active


# The one table of the contact solve's inputs, by field path: allowed range and the safe case swapped
# in for an invalid lane (the paper's 32x8.8 tire at 9,300 lb and 30 kt on its CI 120 soil). The
# third input is the load (rolling_contact) or the axle height (rolling_contact_at_height).
_RULES = {
    "tire.radius_in": Rule(POSITIVE, 23.0),
    "tire.width_in": Rule(POSITIVE, 16.0),
    "tire.q1_lb_in": Rule(POSITIVE, 369.5),
    "tire.q2_lb_in2": Rule(Range(), -38.9),
    "tire.friction": Rule(NON_NEGATIVE, 0.03),
    "tire.inflation_psi": Rule(POSITIVE, 100.0),
    "tire.rated_psi": Rule(POSITIVE, 100.0),
    "soil.E_psi": Rule(POSITIVE, 1600.0),
    "soil.E2_psi": Rule(POSITIVE, 1600.0),
    "soil.E_over_eta2_per_s": Rule(NON_NEGATIVE, 0.7),
    "soil.G_psi": Rule(POSITIVE, 300.0),
    "soil.nu": Rule(Range(0.0, 0.5, lower_open=True, upper_open=True), 0.1885),
    "soil.density_lb_s2_in4": Rule(POSITIVE, 0.000114),
    "soil.damping": Rule(NON_NEGATIVE, 0.3),
    "soil.thickness_in": Rule(Range(1.0, 1e5), 200.0),
    "soil.recovery_per_s": Rule(NON_NEGATIVE, 0.7),
    "load_lb": Rule(POSITIVE, 9300.0),
    "axle_height_in": Rule(POSITIVE, 18.0),
    "speed_kt": Rule(NON_NEGATIVE, 30.0),
}


def _prepared(
    spring_x,
    tire: SpringTire,
    soil: ViscoelasticSoil,
    value,
    speed,
    order: int,
    given_height: bool = False,
):
    """One case's (tire, strip kernels, load or axle height, validity), invalid inputs swapped for safe ones.

    ``tire`` comes without its (shared) strip positions, ``value`` is the load or the axle height.
    """
    third = "axle_height_in" if given_height else "load_lb"
    ok = fields_ok(_RULES, tire=tire, soil=soil, **{third: value}, speed_kt=speed)
    if given_height:  # the axle must be below the undeflected radius for the tire to touch
        ok = ok & (value < tire.radius_in)
    safe = substitute(_RULES, ok, tire=tire, soil=soil, **{third: value}, speed_kt=speed)
    tire = replace(safe["tire"], spring_x_in=spring_x)
    kernels = contact_kernels(tire, safe["soil"], safe["speed_kt"], order=order)
    return tire, kernels, safe[third], ok


# A batch of contact solves: every lane gets 5 Newton steps together (most converge in 3-5); the
# lanes still running, e.g. an overloaded tire that would hold a vmapped loop for all 60 steps,
# are finished an eighth of the batch at a time.
_FIRST_STEPS = 5


def _newton_lanes(
    lanes,
    slope_drag: bool,
    given_height: bool = False,
    *,
    max_steps: int = _MAX_STEPS,
    stall_limit: int | None = None,
    first_steps: int = _FIRST_STEPS,
    buffer: int | None = None,
):
    """The Newton iteration of a batch of cases, ``lanes = (tire, kernels, load)`` with leading axis L.

    Returns (u, residual, steps) per lane, without gradient (``_contact_with_kernels(...,
    solved=...)`` attaches it); each lane's result is the one its own Newton loop gives it alone.
    ``buffer`` (default max(8, L / 8)): how many unfinished lanes are finished together.
    """
    lanes = jax.lax.stop_gradient(lanes)
    count = jax.tree_util.tree_leaves(lanes)[-1].shape[0]
    buffer = max(8, count // 8) if buffer is None else buffer
    res, step, active = _newton_iteration(slope_drag, given_height, max_steps, stall_limit)
    u0 = jax.vmap(lambda t, k, w: _start(t, k, w, slope_drag, given_height))(*lanes)
    zeros = jnp.zeros((count,), dtype=int)
    state = (u0, jax.vmap(res)(lanes, u0), zeros, zeros)
    u, r, steps, _ = iterate_lanes(step, active, lanes, state, first_steps=first_steps, buffer=buffer)
    return u, r, steps


def _contact_with_kernels(tire, kernels, load, ok, slope_drag: bool, given_height: bool, solved):
    """The contact result, with its IFT gradients, for given strip kernels (which depend on speed
    and soil only) and the Newton iteration's ``solved = (u, residual, steps)`` (``_newton_lanes``)."""
    r = tire.radius_in
    u_plain, r_plain, steps = solved

    u = implicit_root(lambda u: _residual(tire, kernels, load, u, slope_drag, given_height), u_plain)
    x, dx, _lo, _hi = _strip_geometry(tire)
    w, h_axle = u[:-1], u[-1]
    sin_t, p, force, c, z = _strip_state(tire, kernels, w, slope_drag)
    _g1, _g2, s1, s2 = kernels
    slope = -(s1 @ p + s2 @ (c * p))
    eps_v = _deflection(w)
    drag = jnp.sum(c * force)
    depth = r * sin_t - eps_v
    moment = jnp.sum(force * (x - depth * c))
    # rear and front contact edges: where the tire deflection changes sign (linear interpolation)
    contact = eps_v > 0
    n = x.shape[0]
    idx = jnp.arange(n)
    rear = jnp.min(jnp.where(contact, idx, n - 1))
    front = jnp.max(jnp.where(contact, idx, 0))
    rm = jnp.maximum(rear - 1, 0)
    fp = jnp.minimum(front + 1, n - 1)
    t_rear = jnp.where(rear > 0, eps_v[rear] / (eps_v[rear] - eps_v[rm]), 0.0)
    t_front = jnp.where(front < n - 1, eps_v[front] / (eps_v[front] - eps_v[fp]), 0.0)
    x_rear = x[rear] - t_rear * dx
    x_front = x[front] + t_front * dx
    sinkage = z[rear] + t_rear * (z[rm] - z[rear])
    converged = jnp.max(jnp.abs(r_plain)) <= 1e3 * _tol(r_plain.dtype)
    sane = (h_axle > 0) & jnp.all(jnp.isfinite(u_plain)) & (jnp.sum(contact) > 0)
    status = status_code(ok, sane, converged)
    good = status == Status.OK

    def mask(v):
        return jnp.where(good, v, jnp.nan)

    return RollingContact(
        drag_lb=mask(drag),
        vertical_lb=mask(jnp.sum(force)),
        moment_in_lb=mask(moment),
        sinkage_in=mask(sinkage),
        footprint_length_in=mask(x_front - x_rear),
        axle_height_in=mask(h_axle),
        max_soil_deflection_in=mask(jnp.max(jnp.where(contact, z, -jnp.inf))),
        strip_x_in=x,
        pressure_psi=mask(p),
        soil_deflection_in=mask(z),
        tire_deflection_in=mask(eps_v),
        slope=mask(slope),
        tangential_ratio=mask(c),
        footprint_truncated=good & (contact[0] | contact[-1]),
        steps=steps,
        status=status,
    )


def _leaves(tire: SpringTire, soil: ViscoelasticSoil, value, speed_kt, third: str = "load_lb"):
    """(tire without its strip positions, soil, the third input, speed) as float pytrees."""
    if not isinstance(tire, SpringTire):
        raise TypeError(f"tire must be a SpringTire, got {type(tire).__name__}")
    if not isinstance(soil, ViscoelasticSoil):
        raise TypeError(f"soil must be a ViscoelasticSoil, got {type(soil).__name__}")
    return (
        floats("tire", replace(tire, spring_x_in=None)),
        floats("soil", soil),
        as_float(third, value),
        as_float("speed_kt", speed_kt),
    )


def _batched(spring_x, leaves, slope_drag, order, given_height=False):
    def batch(*cases):
        tire, kernels, value, ok = jax.vmap(lambda *case: _prepared(spring_x, *case, order, given_height))(
            *cases
        )
        solved = _newton_lanes((tire, kernels, value), slope_drag, given_height)

        def result(t, k, v, o, u, r, n):
            return _contact_with_kernels(t, k, v, o, slope_drag, given_height, (u, r, n))

        return jax.vmap(result)(tire, kernels, value, ok, *solved)

    out = broadcast_batch(batch, *leaves)
    return RollingContact(**{**{k: getattr(out, k) for k in out._field_names}, "strip_x_in": spring_x})


_batched_jit = jax.jit(_batched, static_argnames=("slope_drag", "order", "given_height"))


def check_viscoelastic_soil(soil: ViscoelasticSoil) -> None:
    """Eager ValueErrors naming the first ``soil.<field>`` of a Model B soil outside its range."""
    if not isinstance(soil, ViscoelasticSoil):
        raise TypeError(f"soil must be a ViscoelasticSoil, got {type(soil).__name__}")
    check_fields(_RULES, soil=floats("soil", soil))


def _checked_inputs(tire, soil, value, speed_kt, *, eager: bool, third: str = "load_lb"):
    """(spring_x, leaves); when called eagerly, ValueErrors naming the field for bad input."""
    spring_x = jnp.asarray(tire.spring_x_in, dtype=float)
    if spring_x.ndim != 1 or spring_x.shape[0] < 3:
        raise ValueError(
            f"tire.spring_x_in must be a 1-D array of >= 3 positions, got shape {spring_x.shape}"
        )
    leaves = _leaves(tire, soil, value, speed_kt, third)
    if eager and is_concrete(leaves, spring_x):
        tire_v, soil_v, value_v, speed_v = leaves
        check_fields(_RULES, tire=tire_v, soil=soil_v, **{third: value_v}, speed_kt=speed_v)
        gaps = np.diff(np.asarray(spring_x))
        if np.any(gaps <= 0) or np.ptp(gaps) > 1e-9 * np.abs(gaps).max():
            raise ValueError("tire.spring_x_in must be increasing and evenly spaced")
        if np.abs(np.asarray(spring_x)).max() >= np.min(np.asarray(leaves[0].radius_in)):
            raise ValueError(
                f"tire.spring_x_in reaches |x| = {np.abs(spring_x).max():g} in, not inside the radius"
            )
    return spring_x, leaves


def rolling_contact(
    tire: SpringTire,
    soil: ViscoelasticSoil,
    load_lb: BatchInput,
    speed_kt: BatchInput,
    *,
    slope_drag: bool = True,
    order: int = 12,
    on_error: str = "raise",
) -> RollingContact:
    """Steady rolling of a multi-spring tire on a viscoelastic soil layer (Model B).

    Solves the strip-pressure compatibility (Eq. 44) together with the axle
    height that makes the vertical force equal ``load_lb``, and returns drag,
    moment, sinkage z_s (soil deflection at the footprint's trailing edge),
    footprint length, strip pressures and the deformed soil under the strips.

    Args:
        tire: ``SpringTire`` (scalar fields may be arrays; ``spring_x_in`` is
            shared by the batch).
        soil: ``ViscoelasticSoil``; fields may be arrays.
        load_lb: vertical load [lb], > 0.
        speed_kt: speed [kt], >= 0.
        slope_drag: include the tan(alpha) term of Eq. 37 (the paper's drag);
            ``False`` keeps only mu0 - cot(theta) (see the note on double counting
            in the module docs of ``tiresoil_jax.model_b._contact``).
        order: Gauss-Legendre points per beta panel of the kernel quadrature.
        on_error: ``"raise"``, when called eagerly, raises ``ValueError`` for invalid
            input, ``OverloadError`` (a ``ValueError``) for a load without equilibrium and
            ``NotConvergedError`` (a ``RuntimeError``); ``"status"`` returns status codes
            (always the case under jit).

    All scalar inputs broadcast; strip fields get a trailing axis N. Jit-compiled
    once per shape; differentiable in every continuous input (IFT through the
    joint Newton solve).
    """
    eager = raises_eagerly(on_error)
    spring_x, leaves = _checked_inputs(tire, soil, load_lb, speed_kt, eager=eager)
    eager = eager and is_concrete(leaves, spring_x)
    result = _batched_jit(spring_x, leaves, slope_drag=slope_drag, order=order)
    if eager:
        shape = np.shape(result.status)

        def detail(code, idx):
            load = float(np.broadcast_to(np.asarray(leaves[2]), shape)[idx])
            speed = float(np.broadcast_to(np.asarray(leaves[3]), shape)[idx])
            why = (
                "the quasi-static soil is too soft to converge"
                if code == Status.NOT_CONVERGED
                else "the tire cannot carry this load on this soil"
            )
            return f"no equilibrium for load_lb = {load:g} at speed_kt = {speed:g} ({why})"

        raise_on_status("rolling_contact", result.status, detail)
    return result


def rolling_contact_at_height(
    tire: SpringTire,
    soil: ViscoelasticSoil,
    axle_height_in,
    speed_kt,
    *,
    slope_drag: bool = True,
    order: int = 12,
) -> RollingContact:
    """The contact solve at a given axle height (Eqs. 42-44 without the load search).

    ``axle_height_in`` is the axle's height above the undisturbed surface [in],
    0 < h < R (cases outside come back as ``Status.INVALID_INPUT``). Returns
    the same fields as ``rolling_contact``; ``vertical_lb`` is now the result.
    Batched, jit-compiled once per shape, differentiable (IFT) like
    ``rolling_contact``; status codes only (no eager errors besides field checks).
    """
    spring_x, leaves = _checked_inputs(
        tire, soil, axle_height_in, speed_kt, eager=True, third="axle_height_in"
    )
    return _batched_jit(spring_x, leaves, slope_drag=slope_drag, order=order, given_height=True)


def soil_profile_in(
    tire: SpringTire, soil: ViscoelasticSoil, speed_kt, contact: RollingContact, x_in, *, order: int = 12
):
    """Downward soil deflection z(x) [in] at positions ``x_in`` (1-D, travel direction +x) for one solved case.

    Superposes the element kernels of every strip with the solved pressures and
    tangential ratios: z(x) = sum_j p_j [G1_j(x) + c_j G2_j(x)]. Offsets beyond
    about 40 in from a strip are outside the kernels' quadrature design.
    """
    _x, _dx, lo, hi = _strip_geometry(tire)
    g1, g2 = element_kernels(soil, speed_kt, jnp.asarray(x_in, dtype=float), lo, hi, order=order)
    return g1 @ contact.pressure_psi + g2 @ (contact.tangential_ratio * contact.pressure_psi)


def rut_depth_in(sinkage_in, recovery_per_s, time_s):
    """Rut recovery after the tire has passed: z_r(t) = z_s exp(-gamma t) [in].

    ``recovery_per_s`` = gamma [1/s] (``ViscoelasticSoil.recovery_per_s``);
    gamma = 0 leaves a permanent rut equal to z_s.
    """
    return sinkage_in * jnp.exp(-jnp.asarray(recovery_per_s) * jnp.asarray(time_s))

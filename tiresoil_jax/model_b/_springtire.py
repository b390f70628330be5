"""The multi-spring tire of Model B (after Cook and Ingram; spec 03, Eqs. 35-37, 41).

The tire is a row of independent radial springs; spring j meets the ground at
x_j (positive in the direction of travel) when undeflected, at inclination
theta_j from the horizontal, with x_j = -R cos theta_j (theta = 90 deg straight
down; springs ahead of the axle have theta > 90 deg so that -cot theta_j =
x_j / (R sin theta_j) > 0, the drag reading of spec 03). Spring force against
radial deflection eps: f = (Q1 eps + Q2 eps^2) H(eps); vertical deflection
eps_v = eps sin theta, vertical force f_v = Q1 eps_v + Q2 eps_v^2 / sin theta.

Pressure dependence (for inflation sweeps): Smiley and Horne (NASA TR R-64,
1960) found the vertical load of an aircraft tire at a given deflection to scale
with (p + 0.08 p_rated). ``at_inflation`` applies that factor to Q1 and Q2 of a
tire whose springs were fitted at ``reference_inflation_psi``; the shape of the
load-deflection curve is kept (an assumption of the scaling, stated here).
"""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
import numpy as np

from .._core.pytree import params_pytree, replace

ArrayLike = Any

#: The spec's load-deflection table of the Boeing 367-80 main tire: deflection [in], manufacturer load [lb],
#: the paper's fitted-model load [lb].
PI_TIRE_TABLE = np.array(
    [[0.0, 0.0, 0.0], [1.215, 2500.0, 2293.7], [2.235, 5000.0, 5154.9], [3.0, 7400.0, 7381.1]]
)
#: The paper's fitted spring constants Q1 [lb/in], Q2 [lb/in^2].
PI_TIRE_Q = (369.5, -38.9)


@params_pytree
class SpringTire:
    """A multi-spring tire (Model B).

    Attributes:
        radius_in: undeflected radius R [in].
        width_in: deflected footprint width b0 [in] (Eq. 41: b = b0 sqrt(1 - (1 - 2 eps_v/b0)^2)).
        q1_lb_in: linear spring constant Q1 [lb/in].
        q2_lb_in2: quadratic spring constant Q2 [lb/in^2].
        spring_x_in: (N,) ground-contact x of each spring when undeflected [in],
            increasing, evenly spaced (the strips of the contact solve are centred on them).
        friction: mu0, tire/rigid-surface friction coefficient [-].
        inflation_psi: the inflation pressure Q1, Q2 belong to [psi].
        rated_psi: rated inflation [psi] (for the Smiley-Horne 0.08 p_rated term).
    """

    radius_in: ArrayLike
    width_in: ArrayLike
    q1_lb_in: ArrayLike
    q2_lb_in2: ArrayLike
    spring_x_in: ArrayLike
    friction: ArrayLike = 0.03
    inflation_psi: ArrayLike = 100.0
    rated_psi: ArrayLike = 100.0

    @property
    def count(self) -> int:
        return int(np.shape(self.spring_x_in)[-1])

    def at_inflation(self, inflation_psi):
        """The same tire at another inflation: Q1, Q2 scale with (p + 0.08 p_rated)."""
        factor = (inflation_psi + 0.08 * self.rated_psi) / (self.inflation_psi + 0.08 * self.rated_psi)
        return replace(
            self,
            q1_lb_in=self.q1_lb_in * factor,
            q2_lb_in2=self.q2_lb_in2 * factor,
            inflation_psi=inflation_psi,
        )


def spring_geometry(radius_in, spring_x_in):
    """sin theta_j and -cot theta_j = x_j / (R sin theta_j) of each spring."""
    x = jnp.asarray(spring_x_in, dtype=float)
    sin_t = jnp.sqrt(1.0 - (x / radius_in) ** 2)
    return sin_t, x / (radius_in * sin_t)


def spring_vertical_force(q1, q2, sin_theta, eps_v):
    """f_v of Eq. 36 for vertical deflections eps_v [in] (zero where eps_v <= 0)."""
    e = jnp.maximum(eps_v, 0.0)
    return q1 * e + q2 * e * e / sin_theta


def footprint_width(width_in, eps_v):
    """Eq. 41: local footprint width [in] at vertical deflection eps_v (b0 beyond eps_v = b0/2)."""
    e = jnp.clip(eps_v, 0.0, 0.5 * width_in)
    return width_in * jnp.sqrt(1.0 - (1.0 - 2.0 * e / width_in) ** 2)


def rigid_load_lb(tire: SpringTire, deflection_in):
    """Vertical load [lb] of the tire pressed by ``deflection_in`` onto a rigid flat surface."""
    sin_t, _ = spring_geometry(tire.radius_in, tire.spring_x_in)
    d = jnp.asarray(deflection_in, dtype=float)[..., None]
    eps_v = d - tire.radius_in * (1.0 - sin_t)
    return jnp.sum(spring_vertical_force(tire.q1_lb_in, tire.q2_lb_in2, sin_t, eps_v), axis=-1)


def fit_spring_constants(radius_in, spring_x_in, deflection_in, load_lb):
    """Least-squares Q1 [lb/in], Q2 [lb/in^2] from a rigid-surface load-deflection table.

    The model load is linear in (Q1, Q2), so this is an ordinary linear
    least-squares fit (numpy; called at the edge, not under jit).
    """
    x = np.asarray(spring_x_in, dtype=float)
    sin_t = np.sqrt(1.0 - (x / radius_in) ** 2)
    d = np.asarray(deflection_in, dtype=float)[:, None]
    e = np.maximum(d - radius_in * (1.0 - sin_t), 0.0)
    design = np.stack([e.sum(axis=1), (e * e / sin_t).sum(axis=1)], axis=1)
    (q1, q2), *_ = np.linalg.lstsq(design, np.asarray(load_lb, dtype=float), rcond=None)
    return float(q1), float(q2)


#: Spring spacing of the paper's arrangement: 15 springs over x in [-12, 12] in.
PI_SPRING_SPACING_IN = 24.0 / 14.0


def pi_tire(count: int = 15, *, fitted: bool = True) -> SpringTire:
    """The paper's Boeing 367-80 main tire: R = 23 in, b0 = 16 in, springs 24/14 in apart.

    ``count = 15`` is the paper's arrangement, x in [-12, 12] in. At 9300 lb on
    soft soil the footprint reaches past +-12 in (``footprint_truncated``); an
    odd ``count > 15`` adds springs at the same spacing, which leaves the rigid
    load-deflection fit up to 3 in unchanged (the added springs do not touch a
    rigid surface below 3.4 in of deflection).

    ``fitted=True`` uses Q1, Q2 fitted here to the manufacturer column of the
    spec's table; ``False`` uses the paper's printed 369.5 and -38.9. The
    inflation of the table is not stated in the spec; the tire is labelled
    100 psi rated and inflated (an ASSUMPTION, it only matters for ``at_inflation``).
    """
    x = PI_SPRING_SPACING_IN * (np.arange(count) - 0.5 * (count - 1))
    if fitted:
        q1, q2 = fit_spring_constants(23.0, x, PI_TIRE_TABLE[:, 0], PI_TIRE_TABLE[:, 1])
    else:
        q1, q2 = PI_TIRE_Q
    return SpringTire(23.0, 16.0, q1, q2, jnp.asarray(x), 0.03, 100.0, 100.0)


def pressure_area_load_lb(radius_in, width_in, contact_psi, deflection_in, samples: int = 4001):
    """Rigid-surface load [lb] of a tire whose footprint carries a uniform ``contact_psi``.

    The footprint at deflection d is the set where the undeflected tread
    R - sqrt(R^2 - x^2) lies above d, with the local width of Eq. 41; the load is
    contact_psi x its area (numpy, trapezoid rule in x). With contact_psi =
    p_i + 0.08 p_rated this is Model A's pressure cap read on a rigid surface,
    and it scales with (p + 0.08 p_rated) as Smiley and Horne (NASA TR R-64) found.
    """
    x = np.linspace(-radius_in, radius_in, samples)
    d = np.atleast_1d(np.asarray(deflection_in, dtype=float))[:, None]
    eps = d - (radius_in - np.sqrt(radius_in**2 - x**2))[None, :]
    e = np.clip(eps, 0.0, 0.5 * width_in)
    width = np.where(eps > 0, width_in * np.sqrt(1.0 - (1.0 - 2.0 * e / width_in) ** 2), 0.0)
    return contact_psi * np.trapezoid(width, x, axis=1)


def pressure_area_tire(
    radius_in: float,
    width_in: float,
    rated_psi: float,
    *,
    carcass_fraction: float = 0.08,
    count: int = 21,
    span: float = 0.8,
    max_deflection_fraction: float = 0.35,
    friction: float = 0.03,
) -> tuple[SpringTire, dict]:
    """A Model B spring tire for a tire with no measured load-deflection curve.

    Q1, Q2 are fitted (least squares in load) to ``pressure_area_load_lb`` at the
    rated inflation, for deflections from 5 % to ``max_deflection_fraction`` of
    the width (the working range of a loaded aircraft tire), with ``count``
    springs evenly over x in +-``span`` R. The fit is constrained so that every
    spring stiffens or stays linear up to the largest deflection fitted
    (Q2 >= -Q1 / (2 d_max)): a spring whose force falls with deflection has no
    unique contact solution. Returns (tire at rated inflation, fit report with the
    load errors) -- an ASSUMPTION standing in for the manufacturer's curve.
    """
    x = np.linspace(-span * radius_in, span * radius_in, count)
    d_max = max_deflection_fraction * width_in
    d = np.linspace(0.05 * width_in, d_max, 31)
    target = pressure_area_load_lb(radius_in, width_in, (1.0 + carcass_fraction) * rated_psi, d)
    sin_t = np.sqrt(1.0 - (x / radius_in) ** 2)
    e = np.maximum(d[:, None] - radius_in * (1.0 - sin_t), 0.0)
    lin, quad = e.sum(axis=1), (e * e / sin_t).sum(axis=1)
    (q1, q2), *_ = np.linalg.lstsq(np.stack([lin, quad], axis=1), target, rcond=None)
    if q2 < -q1 / (2.0 * d_max):
        basis = lin - quad / (2.0 * d_max)
        q1 = float(basis @ target / (basis @ basis))
        q2 = -q1 / (2.0 * d_max)
    model = q1 * lin + q2 * quad
    rel = model / target - 1.0
    tire = SpringTire(
        float(radius_in),
        float(width_in),
        float(q1),
        float(q2),
        np.asarray(x, dtype=float),
        friction,
        float(rated_psi),
        float(rated_psi),
    )
    report = {
        "deflection_in": d,
        "target_lb": target,
        "model_lb": model,
        "max_rel_error": float(np.max(np.abs(rel))),
        "rel_error_at_max": float(rel[-1]),
    }
    return tire, report

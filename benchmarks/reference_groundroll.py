"""Plain SciPy takeoff ground roll, written independently of the JAX code.

What a user would write with SciPy: the ISA density ratio in closed form, the
nose/main split at each speed by brentq on the moment balance (Eq. 26), every
tire by the scalar Model A equilibrium of ``reference.py`` (brentq on QUADPACK
forces), and s = int V / a(V) dV by a 16-point Gauss-Legendre rule in speed (adaptive QUADPACK
on the nested solves took over 4 minutes per roll).
Landing: the lags by ``scipy.integrate.solve_ivp``, then Gauss-Legendre in speed.
Scalar Python, one case at a time: the baseline of the ground-roll benchmarks in ``suite.py``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from benchmarks import reference as ref

G = 9.80665 / 0.3048  # standard gravity [ft/s^2]
RHO0 = 0.0023769  # slug/ft^3


def density_ratio(altitude_ft):
    theta = 1.0 - 0.0065 * altitude_ft * 0.3048 / 288.15
    return theta ** (9.80665 / (287.05287 * 0.0065) - 1.0)


def acceleration(ac: dict, soil: dict, weight, v_kt, sigma, p_i, mu=None, thrust=None, brake=None):
    """a(V) [ft/s^2]: mu_r friction and forward thrust unless ``mu`` / ``thrust`` [lbf] are given;
    ``brake`` = (K, mu_b): Eq. 27's brake torque over the main tire's loaded radius r cos(theta),
    at most K mu_b x the braked wheels' load. None if a tire is overloaded."""
    q = 0.5 * RHO0 * sigma * (v_kt * ref.KT) ** 2
    s = ac["wing_area_ft2"]
    lift, drag = q * s * ac["cl_ground"], q * s * ac["cd_ground"]
    m0 = q * s * ac["mean_chord_ft"] * ac["cm_ground"]
    if thrust is None:
        thrust = (
            ac["n_engines"]
            * sigma ** ac["thrust_density_exponent"]
            * (ac["thrust_static_lbf"] + ac["thrust_per_kt_lbf"] * v_kt + ac["thrust_per_kt2_lbf"] * v_kt**2)
        )
    w_on = max(weight - lift, 0.0)
    friction = (ac["mu_rolling"] if mu is None else mu) * w_on
    p_c = ac["carcass_fraction_of_rated"]

    def tire_drag(gear, load):
        r, b = ac[f"{gear}_radius_in"], ac[f"{gear}_width_in"]
        eq = ref.equilibrium(
            r,
            b,
            p_i,
            p_c * ac[f"{gear}_rated_psi"],
            soil["k_c"],
            soil["k_phi"],
            soil["n"],
            soil["density_slug_ft3"],
            load,
            v_kt,
        )
        if eq is None:
            raise OverflowError("tire overloaded")
        return eq["drag_lb"], eq["theta_rad"]

    def soil_drag(nose):
        main_drag, theta_m = tire_drag("main", (w_on - nose) / ac["main_tires"])
        drag = ac["nose_tires"] * tire_drag("nose", nose / ac["nose_tires"])[0] + ac["main_tires"] * main_drag
        if brake is None:
            return drag
        k, mu_b = brake
        torque = (
            k
            * ac["main_braked_tires"]
            * 12.0
            * ac["brake_torque_ft_lb"]
            / (ac["main_radius_in"] * math.cos(theta_m))
        )
        grip = k * mu_b * ac["main_braked_tires"] / ac["main_tires"] * (w_on - nose)
        return drag + min(torque, grip)

    def moment(nose):
        d_plus_ma = thrust - friction - soil_drag(nose)
        return (
            ac["wheelbase_ft"] * nose
            - ac["cg_ahead_of_main_ft"] * w_on
            - ac["thrust_line_height_ft"] * thrust
            + ac["cg_height_ft"] * d_plus_ma
            + m0
        )

    try:
        # Bracket around the hard-runway split (soil drag only shifts it by h_cg x drag / wheelbase).
        nose_hard = (
            -(moment(0.0) - ac["wheelbase_ft"] * 0.0 + ac["cg_height_ft"] * soil_drag(0.0))
            / ac["wheelbase_ft"]
        )
        # (Eq. 27 braking moves load to the nose by up to h_cg x K mu_b W' / wheelbase.)
        shift = 0.0 if brake is None else ac["cg_height_ft"] * brake[0] * brake[1] * w_on / ac["wheelbase_ft"]
        lo, hi = 0.5 * nose_hard, min(2.0 * nose_hard + shift, 0.999 * w_on)
        nose = brentq(moment, lo, hi, xtol=1e-9 * weight, rtol=1e-14)
        return (thrust - drag - friction - soil_drag(nose)) * G / weight
    except OverflowError:
        return None


def takeoff_distance_ft(ac: dict, soil: dict, weight, altitude_ft, v_lof_kt, p_i, nodes=16):
    """Takeoff ground roll [ft] by an n-point Gauss-Legendre rule in speed (inf if a(V) <= 0 on
    the way, nan if a tire is overloaded)."""
    sigma = density_ratio(altitude_ft)
    x, w = np.polynomial.legendre.leggauss(nodes)
    total = 0.0
    for xi, wi in zip(x, w):
        v = 0.5 * v_lof_kt * (xi + 1.0)
        a = acceleration(ac, soil, weight, v, sigma, p_i)
        if a is None:
            return math.nan
        if a <= 0:
            return math.inf
        total += 0.5 * v_lof_kt * wi * v * ref.KT * ref.KT / a
    return total


def landing_distance_ft(
    ac: dict, soil: dict, weight, altitude_ft, v_td_kt, p_i, nodes=16, surface=(0.55, 0.8)
):
    """Landing ground roll [ft]: the free-roll and single-aid lags by scipy's solve_ivp in time,
    then brakes and reverse thrust down to rest by an n-point Gauss-Legendre rule in speed.
    ``surface`` = (K, mu_b); ``ac["torque_braking"]`` 1: Eq. 27 brake torque, 0: Eq. 28 K mu_b."""
    sigma = density_ratio(altitude_ft)
    t_b, t_r = ac["brake_delay_s"], ac["reverse_delay_s"]
    torque = ac["torque_braking"] == 1.0
    reverse = -ac["n_engines"] * sigma ** ac["thrust_density_exponent"] * ac["reverse_thrust_lbf"]

    def config(brakes, rev):
        mu = ac["mu_rolling"] if (torque or not brakes) else surface[0] * surface[1]
        return {
            "mu": mu,
            "thrust": reverse if rev else 0.0,
            "brake": surface if (brakes and torque) else None,
        }

    t1, t2 = min(t_b, t_r), max(t_b, t_r)
    phases = [(0.0, t1, config(False, False)), (t1, t2, config(t_b <= t_r, t_r < t_b))]
    v, s = v_td_kt * ref.KT, 0.0
    for start, end, kw in phases:
        if end <= start:
            continue

        def rhs(_, y, kw=kw):
            a = acceleration(ac, soil, weight, max(y[0], 0.0) / ref.KT, sigma, p_i, **kw)
            return [a, max(y[0], 0.0)]

        sol = solve_ivp(rhs, (start, end), [v, s], rtol=1e-6, atol=1e-6)
        v, s = sol.y[0, -1], sol.y[1, -1]
    if v <= 0:
        return s
    x, w = np.polynomial.legendre.leggauss(nodes)
    v_end_kt = v / ref.KT
    for xi, wi in zip(x, w):
        u = 0.5 * v_end_kt * (xi + 1.0)
        a = acceleration(ac, soil, weight, u, sigma, p_i, **config(True, True))
        if a is None:
            return math.nan
        if a >= 0:
            return math.inf
        s += 0.5 * v_end_kt * wi * u * ref.KT * ref.KT / -a
    return s

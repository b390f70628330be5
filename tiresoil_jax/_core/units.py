"""Unit conversions used by the models (the paper's inch-pound-second units)."""

#: International knot in ft/s (1852 m / 3600 s / 0.3048 m). The paper rounds it to 1.69.
FT_S_PER_KNOT = 1852.0 / 3600.0 / 0.3048

#: 1 lbf in newtons, 1 in in metres (exact definitions).
NEWTON_PER_LBF = 4.4482216152605
METRE_PER_INCH = 0.0254

#: 1 slug/ft^3 in kg/m^3.
KG_M3_PER_SLUG_FT3 = 14.593902937206364 / 0.3048**3

#: Standard gravity (exact by definition) [m/s^2], and in ft/s^2.
G_M_S2 = 9.80665
G_FT_S2 = G_M_S2 / 0.3048


def dynamic_pressure_psi(density_slug_ft3, speed_kt):
    """Stagnation-free dynamic pressure rho V^2 / 2 in psi (Eq. 10).

    ``density_slug_ft3`` in slug/ft^3, ``speed_kt`` in knots. The 1/288 of the
    paper is 1/2 (the dynamic pressure) times 1/144 (ft^2 -> in^2).
    """
    v_ft_s = FT_S_PER_KNOT * speed_kt
    return density_slug_ft3 * v_ft_s * v_ft_s / 288.0


def speed_from_dynamic_pressure_kt(q_psi, density_slug_ft3):
    """The speed [kt] at which ``dynamic_pressure_psi`` equals ``q_psi``: sqrt(288 q / rho) / 1.688."""
    import jax.numpy as jnp

    return jnp.sqrt(288.0 * q_psi / density_slug_ft3) / FT_S_PER_KNOT


def bekker_modulus_from_si(value_kn, n):
    """Convert a Bekker modulus from kN/m^(n+e) to lb/in^(n+e).

    ``value_kn`` is k_c in kN/m^(n+1) (pass ``n``) or k_phi in kN/m^(n+2) (pass
    ``n + 1``): the conversion divides by metres^(n+1) and so depends on the exponent.
    """
    lbf = value_kn * 1000.0 / NEWTON_PER_LBF
    return lbf * METRE_PER_INCH ** (n + 1.0)

"""International Standard Atmosphere, troposphere (0 to 11 km), as pure functions.

Pressure altitude in ft; outputs in the toolkit's units. Differentiable and
elementwise on arrays.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .._core.units import G_M_S2
from .._core.validate import Range, as_float, check_eager, is_concrete

_T0_K = 288.15  # sea-level temperature
_LAPSE_K_PER_M = 0.0065
_R_J_KG_K = 287.05287  # specific gas constant of dry air (ISA)
_M_PER_FT = 0.3048
_EXPONENT = G_M_S2 / (_R_J_KG_K * _LAPSE_K_PER_M)  # 5.25588
#: ISA sea-level density [slug/ft^3]
SEA_LEVEL_DENSITY_SLUG_FT3 = 0.0023769
#: top of the troposphere [ft]
TROPOPAUSE_FT = 11000.0 / _M_PER_FT


class Atmosphere(NamedTuple):
    temperature_k: jax.Array
    pressure_ratio: jax.Array  #: p / p0
    density_ratio: jax.Array  #: sigma = rho / rho0
    density_slug_ft3: jax.Array


#: pressure altitudes the model covers [ft]: 2,000 ft below sea level to the tropopause
ALTITUDE_RANGE = Range(-2000.0, TROPOPAUSE_FT)
#: temperature deviations from ISA the model covers [deg C] (flight-manual charts span about ISA-40 to ISA+40)
ISA_DEVIATION_RANGE = Range(-60.0, 60.0)


def isa(altitude_ft, isa_deviation_c=0.0) -> Atmosphere:
    """The troposphere at pressure altitude ``altitude_ft`` [ft] on a day ``isa_deviation_c`` [deg C]
    warmer than ISA, valid on ``ALTITUDE_RANGE`` and ``ISA_DEVIATION_RANGE``.

    The pressure is the standard one at that pressure altitude; the temperature is the standard one
    plus the deviation, so the density ratio is sigma = delta T_ISA / (T_ISA + dT) (ideal gas). Outside
    the ranges (or NaN): a ValueError when called eagerly, NaN outputs under jit.
    """
    altitude_ft = as_float("altitude_ft", altitude_ft)
    isa_deviation_c = as_float("isa_deviation_c", isa_deviation_c)
    if is_concrete(altitude_ft, isa_deviation_c):
        check_eager("altitude_ft", altitude_ft, ALTITUDE_RANGE)
        check_eager("isa_deviation_c", isa_deviation_c, ISA_DEVIATION_RANGE)
    ok = ALTITUDE_RANGE.ok(altitude_ft, xp=jnp) & ISA_DEVIATION_RANGE.ok(isa_deviation_c, xp=jnp)
    altitude_ft = jnp.where(ok, altitude_ft, jnp.nan)
    h_m = altitude_ft * _M_PER_FT
    theta = 1.0 - _LAPSE_K_PER_M * h_m / _T0_K
    delta = theta**_EXPONENT
    temperature_k = _T0_K * theta + isa_deviation_c
    sigma = delta * (_T0_K / temperature_k)
    return Atmosphere(temperature_k, delta, sigma, SEA_LEVEL_DENSITY_SLUG_FT3 * sigma)


def ground_speed_kt(speed_kt_eas, altitude_ft, isa_deviation_c=0.0):
    """No-wind ground speed [kt] (the true airspeed) of an equivalent airspeed [kt] at a pressure
    altitude [ft] and ISA deviation [deg C]: V_e / sqrt(sigma)."""
    return speed_kt_eas / jnp.sqrt(isa(altitude_ft, isa_deviation_c).density_ratio)

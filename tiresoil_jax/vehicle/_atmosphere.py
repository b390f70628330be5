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


def isa(altitude_ft) -> Atmosphere:
    """ISA troposphere at pressure altitude ``altitude_ft`` [ft], valid on ``ALTITUDE_RANGE``.

    Outside it (or NaN): a ValueError when called eagerly, NaN outputs under jit.
    """
    altitude_ft = as_float("altitude_ft", altitude_ft)
    if is_concrete(altitude_ft):
        check_eager("altitude_ft", altitude_ft, ALTITUDE_RANGE)
    altitude_ft = jnp.where(ALTITUDE_RANGE.ok(altitude_ft, xp=jnp), altitude_ft, jnp.nan)
    h_m = altitude_ft * _M_PER_FT
    theta = 1.0 - _LAPSE_K_PER_M * h_m / _T0_K
    delta = theta**_EXPONENT
    sigma = theta ** (_EXPONENT - 1.0)
    return Atmosphere(_T0_K * theta, delta, sigma, SEA_LEVEL_DENSITY_SLUG_FT3 * sigma)


def ground_speed_kt(speed_kt_eas, altitude_ft):
    """No-wind ground speed [kt] of an equivalent airspeed [kt] at an ISA pressure altitude [ft]: V_e / sqrt(sigma)."""
    return speed_kt_eas / jnp.sqrt(isa(altitude_ft).density_ratio)

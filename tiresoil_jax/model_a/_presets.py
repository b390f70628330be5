"""Named Bekker soils.

``paper_sand`` is the sand of the Lockheed-Georgia flight tests (n = 1,
k = 33 lb/in^3 from 2-in taxi ruts at p_i + p_c = 66 psi). The others are Bekker
values tabulated by J. Y. Wong, *Theory of Ground Vehicles* (Wiley), given there
in kN/m^(n+1) and kN/m^(n+2) and converted here exactly.

None of these sources gives a mass density; the densities below are typical bulk
densities (ASSUMED, not measured): 1600 kg/m^3 for sands, 1700 for loams,
1800 for clays, 350 for snow. They only enter the dynamic pressure.
"""

from __future__ import annotations

from types import MappingProxyType

from .._core.units import KG_M3_PER_SLUG_FT3, bekker_modulus_from_si
from ._params import BekkerSoil

# name: (n, k_c [kN/m^(n+1)], k_phi [kN/m^(n+2)], assumed density [kg/m^3], description)
_WONG_SI = {
    "dry_sand": (1.1, 0.99, 1528.43, 1600.0, "dry sand (Land Locomotion Lab)"),
    "sandy_loam_15": (0.7, 5.27, 1515.04, 1700.0, "sandy loam, 15% moisture (LLL)"),
    "sandy_loam_michigan_11": (0.9, 52.53, 1127.97, 1700.0, "sandy loam, 11% moisture (Michigan)"),
    "clay_thailand_38": (0.5, 13.19, 692.15, 1800.0, "clayey soil, 38% moisture (Thailand)"),
    "heavy_clay_25": (0.13, 12.70, 1555.95, 1800.0, "heavy clay, 25% moisture"),
    "lean_clay_wes_22": (0.2, 16.43, 1724.69, 1800.0, "lean clay, 22% moisture (WES)"),
    "lete_sand": (0.79, 102.0, 5301.0, 1600.0, "LETE sand"),
    "snow_us": (1.6, 4.37, 196.72, 350.0, "snow (US)"),
}

#: Paper's sand: assumed bulk density 1600 kg/m^3 (the paper's value is not known to us).
_PAPER_SAND_DENSITY_KG_M3 = 1600.0


def _build():
    soils = {
        "paper_sand": BekkerSoil(
            k_c=0.0,
            k_phi=33.0,
            n=1.0,
            density_slug_ft3=_PAPER_SAND_DENSITY_KG_M3 / KG_M3_PER_SLUG_FT3,
        )
    }
    descriptions = {"paper_sand": "sand of the Lockheed-Georgia flight tests, k = 33 lb/in^3, n = 1"}
    for name, (n, k_c, k_phi, rho, text) in _WONG_SI.items():
        soils[name] = BekkerSoil(
            k_c=bekker_modulus_from_si(k_c, n),
            k_phi=bekker_modulus_from_si(k_phi, n + 1.0),
            n=n,
            density_slug_ft3=rho / KG_M3_PER_SLUG_FT3,
        )
        descriptions[name] = f"{text} (Wong)"
    return MappingProxyType(soils), MappingProxyType(descriptions)


#: Named Bekker soils, read-only mapping name -> BekkerSoil.
BEKKER_SOILS, BEKKER_SOIL_DESCRIPTIONS = _build()


def bekker_soil(name: str) -> BekkerSoil:
    """The named Bekker soil preset (see ``BEKKER_SOILS`` for the names)."""
    try:
        return BEKKER_SOILS[name]
    except KeyError:
        raise ValueError(
            f"unknown Bekker soil {name!r}; known soils: {', '.join(sorted(BEKKER_SOILS))}"
        ) from None

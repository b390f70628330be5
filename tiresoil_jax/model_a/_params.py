"""Parameter pytrees of Model A: the tire and the Bekker soil."""

from __future__ import annotations

from types import MappingProxyType
from typing import Any

from .._core.pytree import params_pytree
from .._core.validate import NON_NEGATIVE, POSITIVE, Range, Rule

ArrayLike = Any


#: A tire bottoms at this fraction of its section width of deflection (assumed): the section
#: height of an aircraft tire is about 0.9 of its width (56x20.00-20: (56 - 20) / 2 = 18 in).
BOTTOMING_FRACTION_OF_WIDTH = 0.9


def default_max_deflection_in(width_in):
    """The deflection at which a tire of ``width_in`` bottoms when none is given [in]."""
    return BOTTOMING_FRACTION_OF_WIDTH * width_in


@params_pytree
class Tire:
    """A pneumatic tire as Model A sees it.

    Every field is a scalar or an array (batched tires broadcast against each
    other and against the loads and speeds).

    Attributes:
        radius_in: undeflected outer radius r [in].
        width_in: footprint width b [in].
        inflation_psi: inflation pressure p_i [psi].
        carcass_psi: carcass stiffness as an equivalent pressure p_c [psi]; the
            paper measured 6 psi at p_i = 60 psi.
        max_deflection_in: deflection at which the tire bottoms and can carry no
            more [in]. Default ``0.9 * width_in``: the section height of an
            aircraft tire is about 0.9 of its width (56x20.00-20:
            (56 - 20) / 2 = 18 in = 0.9 x 20 in).
    """

    radius_in: ArrayLike
    width_in: ArrayLike
    inflation_psi: ArrayLike
    carcass_psi: ArrayLike
    max_deflection_in: ArrayLike = None

    def __post_init__(self):
        if self.max_deflection_in is None:
            object.__setattr__(self, "max_deflection_in", default_max_deflection_in(self.width_in))

    @property
    def limit_pressure_psi(self):
        """P = p_i + p_c, the most the tire can press on the soil [psi]."""
        return self.inflation_psi + self.carcass_psi


@params_pytree
class BekkerSoil:
    """Bekker pressure-sinkage soil, p = (k_c / b + k_phi) z^n, plus its density.

    Attributes:
        k_c: cohesive modulus [lb/in^(n+1)].
        k_phi: frictional modulus [lb/in^(n+2)].
        n: sinkage exponent [-], in [0, 2].
        density_slug_ft3: mass density rho [slug/ft^3], for the dynamic pressure.
    """

    k_c: ArrayLike
    k_phi: ArrayLike
    n: ArrayLike
    density_slug_ft3: ArrayLike

    def modulus(self, width_in):
        """k = k_phi + k_c / b [lb/in^(n+2)] for a footprint width b [in]."""
        return self.k_phi + self.k_c / width_in


#: Every Model A parameter's allowed range and safe substitute, by field path. The safe case is the
#: paper's 56x20.00-20 main tire on its sand, about 10,000 lb at rest.
RULES = MappingProxyType(
    {
        "tire.radius_in": Rule(POSITIVE, 28.0),
        "tire.width_in": Rule(POSITIVE, 20.0),
        "tire.inflation_psi": Rule(POSITIVE, 60.0),
        "tire.carcass_psi": Rule(NON_NEGATIVE, 6.0),
        "tire.max_deflection_in": Rule(POSITIVE, 18.0),
        "soil.k_c": Rule(NON_NEGATIVE, 0.0),
        "soil.k_phi": Rule(NON_NEGATIVE, 33.0),
        "soil.n": Rule(Range(0.0, 2.0), 1.0),
        "soil.density_slug_ft3": Rule(POSITIVE, 3.0),
    }
)

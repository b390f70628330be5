"""Braking on the ground under the wheels: the surface's effectiveness K and friction mu_b (Eqs. 27, 28).

The paper's K (0.55, from its flight tests on sand) is "the braking effectiveness lost to brake
cycling", and it says that on sod and clay, where the tires barely sank, "the loss in braking
effectiveness" made landings about 100 ft longer than predicted for a hard runway: K and mu_b
belong to the surface, not to the airframe. A ``Surface`` carries them; every landing entry
takes ``surface=`` (a ``Surface``, a name of ``SURFACES``, or None for the default of its soil:
``hard_runway`` with no soil, ``sand`` on any soil).
"""

from __future__ import annotations

import functools
import tomllib
from typing import Any

from .._core.pytree import params_pytree
from .._core.validate import Range, Rule, floats
from ._aircraft import _data_dir

ArrayLike = Any


@params_pytree
class Surface:
    """Braking of a surface (scalars or arrays, broadcast with the other inputs).

    Attributes:
        brake_effectiveness: K in [0, 1], the fraction of the braking force the wheels deliver
            on this surface (lost to brake cycling, and to the ground giving way off the runway).
        mu_braking: mu_b in [0, 1.5], the tire's available braking friction: Eq. 28 brakes with
            K mu_b (W - L); Eq. 27's torque-limited force is capped at K mu_b x the braked load.
    """

    brake_effectiveness: ArrayLike
    mu_braking: ArrayLike


#: Allowed range of each field, and the valid value an invalid lane runs instead under jit.
SURFACE_RULES = {
    "brake_effectiveness": Rule(Range(0.0, 1.0), 1.0),
    "mu_braking": Rule(Range(0.0, 1.5), 0.8),
}

#: Maximum (incipient-skid) braking friction of aircraft tires on dry portland-cement concrete and
#: bituminous pavement: "about 0.8, with no effect of speed or load" (Sawyer and Kolnick, NASA TR
#: R-20, 1959, C-123B flight tests). No public figure for sand or sod: the same value, so that the
#: paper's K carries the whole off-runway loss, as the paper's own Eq. 28 does.
DRY_PAVEMENT_MU_B = 0.8


def _calibrated_effectiveness(key: str):
    """A surface's K stored by the calibration run (``c130e_reference_calibration.toml [surfaces]``)."""
    path = _data_dir() / "c130e_reference_calibration.toml"
    doc = tomllib.loads(path.read_text()) if path.is_file() else {}
    return doc.get("surfaces", {}).get(key)


@functools.cache
def _surfaces() -> dict[str, tuple[Surface, str]]:
    table = {
        "hard_runway": (
            Surface(1.0, DRY_PAVEMENT_MU_B),
            "dry hard runway: K = 1 (no effectiveness lost), mu_b = 0.8 (NASA TR R-20)",
        ),
        "sand": (
            Surface(0.55, DRY_PAVEMENT_MU_B),
            "the paper's sand flight tests: K = 0.55 (spec 02), mu_b = 0.8",
        ),
    }
    k_sod = _calibrated_effectiveness("sod_clay_brake_effectiveness")
    if k_sod is not None:
        table["sod_clay"] = (
            Surface(float(k_sod), DRY_PAVEMENT_MU_B),
            (
                f"sod and clay: K = {float(k_sod):.3f}, DERIVED from the paper's 'about 100 ft longer than a "
                "hard runway' on the calibrated aircraft (tiresoil reproduce lockheed-calibration), mu_b = 0.8"
            ),
        )
    return table


def surface_names() -> list[str]:
    """Names ``named_surface`` knows."""
    return list(_surfaces())


def surface_descriptions() -> dict[str, str]:
    """One line per named surface: its values and where they come from."""
    return {name: text for name, (_s, text) in _surfaces().items()}


def named_surface(name: str) -> Surface:
    """The bundled ``Surface`` called ``name`` (``surface_names()``); a ValueError names the known ones."""
    table = _surfaces()
    if not isinstance(name, str) or name not in table:
        raise ValueError(f"unknown surface {name!r}; known surfaces: {', '.join(table)}")
    return table[name][0]


def resolve_surface(surface, hard_runway: bool) -> Surface:
    """``surface`` as a ``Surface`` of floats: a Surface, a name, or None for the default of the
    ground (``hard_runway`` with no soil, ``sand`` on soil). A TypeError names anything else."""
    if surface is None:
        surface = "hard_runway" if hard_runway else "sand"
    if isinstance(surface, str):
        surface = named_surface(surface)
    if not isinstance(surface, Surface):
        raise TypeError(
            f"surface must be a Surface, one of the names {surface_names()} or None, got {type(surface).__name__}"
        )
    return floats("surface", surface)


def default_surface_inputs(hard_runway: bool) -> dict:
    """The default surface's fields as batched-entry inputs (``with_defaults``)."""
    s = named_surface("hard_runway" if hard_runway else "sand")
    return {f: float(getattr(s, f)) for f in SURFACE_RULES}

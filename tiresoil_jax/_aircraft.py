"""The aircraft as a parameter pytree, and its loader from a TOML data file."""

from __future__ import annotations

import math
import pathlib
import tomllib
from typing import Any

from ._pytree import params_pytree

ArrayLike = Any

# (section, key) -> (Aircraft field, allowed lower bound, strictly greater?)
_SCHEMA = {
    ("aero", "wing_area_ft2"): ("wing_area_ft2", 0.0, True),
    ("aero", "mean_chord_ft"): ("mean_chord_ft", 0.0, True),
    ("aero", "cl_ground"): ("cl_ground", -math.inf, False),
    ("aero", "cd_ground"): ("cd_ground", 0.0, False),
    ("aero", "cm_ground"): ("cm_ground", -math.inf, False),
    ("thrust", "n_engines"): ("n_engines", 0.0, True),
    ("thrust", "static_lbf"): ("thrust_static_lbf", 0.0, False),
    ("thrust", "per_kt_lbf"): ("thrust_per_kt_lbf", -math.inf, False),
    ("thrust", "per_kt2_lbf"): ("thrust_per_kt2_lbf", -math.inf, False),
    ("thrust", "density_exponent"): ("thrust_density_exponent", 0.0, False),
    ("thrust", "reverse_lbf"): ("reverse_thrust_lbf", 0.0, False),
    ("geometry", "thrust_line_height_ft"): ("thrust_line_height_ft", -math.inf, False),
    ("geometry", "cg_height_ft"): ("cg_height_ft", 0.0, False),
    ("geometry", "cg_ahead_of_main_ft"): ("cg_ahead_of_main_ft", 0.0, True),
    ("geometry", "wheelbase_ft"): ("wheelbase_ft", 0.0, True),
    ("main_gear", "n_tires"): ("main_tires", 0.0, True),
    ("main_gear", "radius_in"): ("main_radius_in", 0.0, True),
    ("main_gear", "width_in"): ("main_width_in", 0.0, True),
    ("main_gear", "rated_psi"): ("main_rated_psi", 0.0, True),
    ("main_gear", "rut_following_tires"): ("main_rut_following_tires", 0.0, False),
    ("nose_gear", "n_tires"): ("nose_tires", 0.0, True),
    ("nose_gear", "radius_in"): ("nose_radius_in", 0.0, True),
    ("nose_gear", "width_in"): ("nose_width_in", 0.0, True),
    ("nose_gear", "rated_psi"): ("nose_rated_psi", 0.0, True),
    ("tires", "carcass_fraction_of_rated"): ("carcass_fraction_of_rated", 0.0, False),
    ("friction", "mu_rolling"): ("mu_rolling", 0.0, False),
    ("friction", "mu_braking"): ("mu_braking", 0.0, False),
    ("friction", "brake_effectiveness"): ("brake_effectiveness", 0.0, False),
    ("friction", "brake_delay_s"): ("brake_delay_s", 0.0, False),
    ("friction", "reverse_delay_s"): ("reverse_delay_s", 0.0, False),
}
_SECTIONS = {section for section, _ in _SCHEMA}


@params_pytree
class Aircraft:
    """Longitudinal ground-roll model of an aircraft (all fields scalars or arrays).

    Aerodynamics: lift L = q S CL, drag D = q S CD, pitching moment about the
    c.g. M0 = q S c Cm, with constant ground-roll coefficients. Thrust per
    engine T = sigma^m (T0 + T1 V + T2 V^2) with V in kt; reverse thrust is a
    constant magnitude per engine, times sigma^m. Moments (Eq. 26) are taken
    about the main-gear ground contact, nose-up positive: k1 = -thrust line
    height, k2 = +c.g. height, k3 = -(c.g. ahead of the main gear), k4 =
    +wheelbase. Carcass pressure of each tire p_c = carcass_fraction_of_rated x
    rated pressure, independent of inflation (Smiley & Horne, NASA TR R-64).

    Units: ft, ft^2, lbf, kt, psi, in, s; mu and K dimensionless.
    """

    wing_area_ft2: ArrayLike
    mean_chord_ft: ArrayLike
    cl_ground: ArrayLike
    cd_ground: ArrayLike
    cm_ground: ArrayLike
    n_engines: ArrayLike
    thrust_static_lbf: ArrayLike
    thrust_per_kt_lbf: ArrayLike
    thrust_per_kt2_lbf: ArrayLike
    thrust_density_exponent: ArrayLike
    reverse_thrust_lbf: ArrayLike
    thrust_line_height_ft: ArrayLike
    cg_height_ft: ArrayLike
    cg_ahead_of_main_ft: ArrayLike
    wheelbase_ft: ArrayLike
    main_tires: ArrayLike
    main_radius_in: ArrayLike
    main_width_in: ArrayLike
    main_rated_psi: ArrayLike
    main_rut_following_tires: ArrayLike
    nose_tires: ArrayLike
    nose_radius_in: ArrayLike
    nose_width_in: ArrayLike
    nose_rated_psi: ArrayLike
    carcass_fraction_of_rated: ArrayLike
    mu_rolling: ArrayLike
    mu_braking: ArrayLike
    brake_effectiveness: ArrayLike
    brake_delay_s: ArrayLike
    reverse_delay_s: ArrayLike


def _data_dir() -> pathlib.Path:
    """The bundled data folder: installed as tiresoil_jax/data, or the checkout's data/."""
    installed = pathlib.Path(__file__).parent / "data"
    return installed if installed.is_dir() else pathlib.Path(__file__).parent.parent / "data"


def bundled_aircraft_names() -> list[str]:
    return sorted(p.stem for p in _data_dir().glob("*.toml") if "aero" in tomllib.loads(p.read_text()))


def load_aircraft(name_or_path: str | pathlib.Path) -> Aircraft:
    """Load an ``Aircraft`` from a bundled name (e.g. ``"c130e_reference"``) or a TOML file.

    Raises ValueError naming the file, section and key of a missing, non-numeric
    or out-of-range value.
    """
    path = pathlib.Path(name_or_path)
    if not path.suffix:
        path = _data_dir() / f"{name_or_path}.toml"
        if not path.is_file():
            raise ValueError(f"unknown aircraft {str(name_or_path)!r}; bundled: {', '.join(bundled_aircraft_names())}")
    try:
        doc = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise ValueError(f"{path}: cannot read aircraft file: {err}") from err
    values = {}
    for (section, key), (field, lower, strict) in _SCHEMA.items():
        where = f"{path.name}: [{section}] {key}"
        if section not in doc or key not in doc[section]:
            raise ValueError(f"{where} is missing")
        value = doc[section][key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"{where} = {value!r} is not a finite number")
        if value < lower or (strict and value == lower):
            bound = f"> {lower:g}" if strict else f">= {lower:g}"
            raise ValueError(f"{where} = {value!r} is outside the allowed range ({bound})")
        values[field] = float(value)
    for section, table in doc.items():
        if isinstance(table, dict):
            for key in table:
                if section in _SECTIONS and (section, key) not in _SCHEMA:
                    raise ValueError(f"{path.name}: [{section}] {key} is not a known field")
    return Aircraft(**values)

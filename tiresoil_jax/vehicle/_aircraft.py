"""The aircraft as a parameter pytree, and its loader from a TOML data file."""

from __future__ import annotations

import math
import pathlib
import re
import tomllib
from typing import Any

import numpy as np

from .._core.pytree import params_pytree
from .._core.validate import Range, as_float, check_eager, valid_mask

ArrayLike = Any

# (section, key) of the TOML file -> (Aircraft field, allowed range). One table serves the
# file loader (errors naming file, section and key), the ground rolls' eager errors
# ("aircraft.<field>") and their in-jit INVALID_INPUT status. The upper bounds are the
# widest a transport aircraft's data can sensibly take; they catch unit mistakes.
_SCHEMA = {
    ("aero", "wing_area_ft2"): ("wing_area_ft2", Range(0.0, 1e5, lower_open=True)),
    ("aero", "mean_chord_ft"): ("mean_chord_ft", Range(0.0, 200.0, lower_open=True)),
    ("aero", "cl_ground"): ("cl_ground", Range(-2.0, 4.0)),
    ("aero", "cd_ground"): ("cd_ground", Range(0.0, 2.0)),
    ("aero", "cm_ground"): ("cm_ground", Range(-2.0, 2.0)),
    ("thrust", "n_engines"): ("n_engines", Range(1.0, 16.0)),
    ("thrust", "static_lbf"): ("thrust_static_lbf", Range(0.0, 2e5)),
    ("thrust", "per_kt_lbf"): ("thrust_per_kt_lbf", Range(-2e3, 2e3)),
    ("thrust", "per_kt2_lbf"): ("thrust_per_kt2_lbf", Range(-20.0, 20.0)),
    ("thrust", "density_exponent"): ("thrust_density_exponent", Range(0.0, 3.0)),
    ("thrust", "reverse_lbf"): ("reverse_thrust_lbf", Range(0.0, 2e5)),
    ("geometry", "thrust_line_height_ft"): ("thrust_line_height_ft", Range(-50.0, 100.0)),
    ("geometry", "cg_height_ft"): ("cg_height_ft", Range(0.0, 100.0)),
    ("geometry", "cg_ahead_of_main_ft"): ("cg_ahead_of_main_ft", Range(0.0, 200.0, lower_open=True)),
    ("geometry", "wheelbase_ft"): ("wheelbase_ft", Range(0.0, 300.0, lower_open=True)),
    ("main_gear", "n_tires"): ("main_tires", Range(1.0, 64.0)),
    ("main_gear", "radius_in"): ("main_radius_in", Range(0.0, 60.0, lower_open=True)),
    ("main_gear", "width_in"): ("main_width_in", Range(0.0, 40.0, lower_open=True)),
    ("main_gear", "rated_psi"): ("main_rated_psi", Range(0.0, 400.0, lower_open=True)),
    ("main_gear", "rut_following_tires"): ("main_rut_following_tires", Range(0.0, 64.0)),
    ("nose_gear", "n_tires"): ("nose_tires", Range(1.0, 8.0)),
    ("nose_gear", "radius_in"): ("nose_radius_in", Range(0.0, 60.0, lower_open=True)),
    ("nose_gear", "width_in"): ("nose_width_in", Range(0.0, 40.0, lower_open=True)),
    ("nose_gear", "rated_psi"): ("nose_rated_psi", Range(0.0, 400.0, lower_open=True)),
    ("tires", "carcass_fraction_of_rated"): ("carcass_fraction_of_rated", Range(0.0, 1.0)),
    ("friction", "mu_rolling"): ("mu_rolling", Range(0.0, 1.0)),
    ("friction", "mu_braking"): ("mu_braking", Range(0.0, 1.5)),
    ("friction", "brake_effectiveness"): ("brake_effectiveness", Range(0.0, 1.0)),
    ("friction", "brake_delay_s"): ("brake_delay_s", Range(0.0, 60.0)),
    ("friction", "reverse_delay_s"): ("reverse_delay_s", Range(0.0, 60.0)),
}
#: Aircraft field -> allowed range (see _SCHEMA).
AIRCRAFT_RULES = {field: rule for field, rule in _SCHEMA.values()}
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
    package = pathlib.Path(__file__).resolve().parents[1]
    installed = package / "data"
    return installed if installed.is_dir() else package.parent / "data"


def bundled_aircraft_names() -> list[str]:
    return sorted(p.stem for p in _data_dir().glob("*.toml") if "aero" in tomllib.loads(p.read_text()))


def load_aircraft(name_or_path: str | pathlib.Path) -> Aircraft:
    """Load an ``Aircraft`` from a bundled name (e.g. ``"c130e_reference"``) or a TOML file.

    Raises ValueError naming the file, section and key of a missing, non-numeric
    or out-of-range value.
    """
    path = pathlib.Path(name_or_path)
    if not path.suffix:
        # A bundled name is a bare file stem: "../x" or "a/b" would reach outside the data folder.
        if not re.fullmatch(r"[A-Za-z0-9_\-]+", str(name_or_path)):
            raise ValueError(
                f"aircraft name {str(name_or_path)!r} is not a bundled name (letters, digits, _ and -); "
                f"bundled: {', '.join(bundled_aircraft_names())}; pass a path ending in .toml for a file"
            )
        path = _data_dir() / f"{name_or_path}.toml"
        if not path.is_file():
            raise ValueError(
                f"unknown aircraft {str(name_or_path)!r}; bundled: {', '.join(bundled_aircraft_names())}"
            )
    try:
        doc = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise ValueError(f"{path}: cannot read aircraft file: {err}") from err
    values = {}
    for (section, key), (field, rule) in _SCHEMA.items():
        where = f"{path.name}: [{section}] {key}"
        if section not in doc or key not in doc[section]:
            raise ValueError(f"{where} is missing")
        value = doc[section][key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"{where} = {value!r} is not a finite number")
        if not rule.ok(value):
            raise ValueError(f"{where} = {value!r} is outside the allowed range {rule}")
        values[field] = float(value)
    if values["main_rut_following_tires"] > values["main_tires"]:
        raise ValueError(
            f"{path.name}: [main_gear] rut_following_tires = {values['main_rut_following_tires']!r} "
            f"exceeds n_tires = {values['main_tires']!r}"
        )
    for section, table in doc.items():
        if isinstance(table, dict):
            for key in table:
                if section in _SECTIONS and (section, key) not in _SCHEMA:
                    raise ValueError(f"{path.name}: [{section}] {key} is not a known field")
    return Aircraft(**values)


def check_aircraft(aircraft: Aircraft) -> None:
    """Raise ValueError naming the first aircraft field outside its range (eager, concrete fields)."""
    for field, rule in AIRCRAFT_RULES.items():
        check_eager(f"aircraft.{field}", as_float(f"aircraft.{field}", getattr(aircraft, field)), rule)
    extra = np.asarray(aircraft.main_rut_following_tires, float) - np.asarray(aircraft.main_tires, float)
    if np.any(extra > 0):
        raise ValueError(
            f"aircraft.main_rut_following_tires = {aircraft.main_rut_following_tires!r} exceeds "
            f"aircraft.main_tires = {aircraft.main_tires!r}"
        )


def aircraft_valid_mask(aircraft: Aircraft):
    """Per-case validity of every aircraft field (jit-safe)."""
    ok = valid_mask((getattr(aircraft, f), rule) for f, rule in AIRCRAFT_RULES.items())
    return ok & (aircraft.main_rut_following_tires <= aircraft.main_tires)

"""The aircraft as a parameter pytree, and its loader from a TOML data file."""

from __future__ import annotations

import math
import pathlib
import re
import tomllib
from typing import Any

import numpy as np

from .._core.pytree import params_pytree
from .._core.validate import (
    OneOf,
    Range,
    all_along_last,
    all_true,
    as_float,
    check_eager,
    stacked,
    valid_mask,
)

ArrayLike = Any

#: Braking models (``Aircraft.torque_braking``): Eq. 28, K mu_b (W - L) in place of rolling friction;
#: Eq. 27, the brake torque over the loaded radius, limited by K mu_b x the braked wheels' load.
FRICTION_BRAKING, TORQUE_BRAKING = 0.0, 1.0
#: Fields given by name in the TOML file: (section, key) -> {name: the field's numeric code}.
_CHOICES = {("brakes", "model"): {"friction": FRICTION_BRAKING, "torque": TORQUE_BRAKING}}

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
    ("main_gear", "braked_tires"): ("main_braked_tires", Range(0.0, 64.0)),
    # The tire's allowed inflation range (optimal_inflation searches inside it).
    ("main_gear", "min_inflation_psi"): ("main_min_inflation_psi", Range(0.0, 400.0, lower_open=True)),
    ("main_gear", "max_inflation_psi"): ("main_max_inflation_psi", Range(0.0, 400.0, lower_open=True)),
    ("nose_gear", "n_tires"): ("nose_tires", Range(1.0, 8.0)),
    ("nose_gear", "radius_in"): ("nose_radius_in", Range(0.0, 60.0, lower_open=True)),
    ("nose_gear", "width_in"): ("nose_width_in", Range(0.0, 40.0, lower_open=True)),
    ("nose_gear", "rated_psi"): ("nose_rated_psi", Range(0.0, 400.0, lower_open=True)),
    ("nose_gear", "min_inflation_psi"): ("nose_min_inflation_psi", Range(0.0, 400.0, lower_open=True)),
    ("nose_gear", "max_inflation_psi"): ("nose_max_inflation_psi", Range(0.0, 400.0, lower_open=True)),
    ("tires", "carcass_fraction_of_rated"): ("carcass_fraction_of_rated", Range(0.0, 1.0)),
    ("friction", "mu_rolling"): ("mu_rolling", Range(0.0, 1.0)),
    ("friction", "brake_delay_s"): ("brake_delay_s", Range(0.0, 60.0)),
    ("friction", "reverse_delay_s"): ("reverse_delay_s", Range(0.0, 60.0)),
    # Braking (Eqs. 27/28): the model, and the torque of one braked wheel's brake. The surface's
    # effectiveness K and friction mu_b are not the aircraft's (``Surface``).
    ("brakes", "model"): (
        "torque_braking",
        OneOf(tuple(_CHOICES["brakes", "model"].values()), tuple(_CHOICES["brakes", "model"])),
    ),
    ("brakes", "torque_ft_lb"): ("brake_torque_ft_lb", Range(0.0, 1e6)),
    # Engine failure (spec 05): V_EF to V1, and the minimum control speed on the ground.
    ("engine_failure", "recognition_time_s"): ("recognition_time_s", Range(0.0, 10.0)),
    ("engine_failure", "min_control_speed_kt_eas"): ("min_control_speed_kt_eas", Range(0.0, 300.0)),
    # Field performance (spec 05): stall speeds from CL_max, speeds as multiples of stall, the
    # airborne drag polar of the climb, the conventional rotation/transition/flare constants.
    ("airborne", "cd0"): ("cd0", Range(0.0, 0.5)),
    ("airborne", "induced_drag_factor"): ("induced_drag_factor", Range(0.0, 0.5)),
    ("airborne", "gear_cd"): ("gear_cd", Range(0.0, 0.5)),
    ("takeoff", "cl_max"): ("cl_max_takeoff", Range(0.5, 6.0)),
    ("takeoff", "flap_cd"): ("takeoff_flap_cd", Range(0.0, 0.5)),
    ("takeoff", "liftoff_speed_ratio"): ("liftoff_speed_ratio", Range(1.0, 1.6)),
    ("takeoff", "transition_speed_ratio"): ("transition_speed_ratio", Range(1.0, 1.6)),
    ("takeoff", "v2_speed_ratio"): ("v2_speed_ratio", Range(1.0, 1.6)),
    ("takeoff", "rotation_time_s"): ("rotation_time_s", Range(0.0, 10.0)),
    ("takeoff", "transition_load_factor"): ("transition_load_factor", Range(1.0, 2.0, lower_open=True)),
    ("landing", "cl_max"): ("cl_max_landing", Range(0.5, 6.0)),
    ("landing", "approach_speed_ratio"): ("approach_speed_ratio", Range(1.0, 1.6)),
    ("landing", "flare_speed_ratio"): ("flare_speed_ratio", Range(1.0, 1.6)),
    ("landing", "touchdown_speed_ratio"): ("touchdown_speed_ratio", Range(1.0, 1.6)),
    ("landing", "flare_load_factor"): ("flare_load_factor", Range(1.0, 2.0, lower_open=True)),
    ("landing", "glide_angle_deg"): ("glide_angle_deg", Range(0.0, 15.0, lower_open=True)),
    ("weights", "min_operating_lb"): ("min_operating_weight_lb", Range(0.0, 1e7, lower_open=True)),
    ("weights", "max_takeoff_lb"): ("max_takeoff_weight_lb", Range(0.0, 1e7, lower_open=True)),
    ("weights", "max_landing_lb"): ("max_landing_weight_lb", Range(0.0, 1e7, lower_open=True)),
}
#: Pairs (a, b) of Aircraft fields that must satisfy a <= b (a weight range, the order of the speeds).
_ORDERED = (
    ("main_rut_following_tires", "main_tires"),
    ("main_braked_tires", "main_tires"),
    ("main_min_inflation_psi", "main_max_inflation_psi"),
    ("nose_min_inflation_psi", "nose_max_inflation_psi"),
    ("min_operating_weight_lb", "max_takeoff_weight_lb"),
    ("min_operating_weight_lb", "max_landing_weight_lb"),
    ("liftoff_speed_ratio", "transition_speed_ratio"),
    ("transition_speed_ratio", "v2_speed_ratio"),
    ("touchdown_speed_ratio", "flare_speed_ratio"),
    ("flare_speed_ratio", "approach_speed_ratio"),
)
#: Keys of older aircraft files that are no longer the aircraft's, and where they went.
_MOVED = {
    ("friction", key): f"is a property of the surface, not of the aircraft: pass Surface({key}=...) "
    "or a surface name to the landing functions (tiresoil_jax.Surface, surface_names())"
    for key in ("mu_braking", "brake_effectiveness")
}
#: Where each Aircraft field comes from in the TOML file (for errors that name the file's key).
_KEY_OF = {field: f"[{section}] {key}" for (section, key), (field, _) in _SCHEMA.items()}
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
    rated pressure, independent of inflation (Smiley & Horne, NASA TR R-64). Each gear's tires
    have an allowed inflation range [``*_min_inflation_psi``, ``*_max_inflation_psi``], the
    bounds of ``optimal_inflation`` (the ground rolls take any positive inflation).

    Braking (landing): ``torque_braking`` 1 (file: ``[brakes] model = "torque"``) is Eq. 27, a
    force K n_b 12 BQ / (r_m cos theta_m) from the brake torque BQ = ``brake_torque_ft_lb`` of
    each of the n_b = ``main_braked_tires`` wheels over the main tire's loaded radius, at most
    K mu_b x the braked wheels' load, on top of rolling friction; 0 (``"friction"``) is Eq. 28,
    K mu_b (W - L) in place of rolling friction. K and mu_b belong to the surface (``Surface``).

    Engine failure (spec 05): ``recognition_time_s`` from the failure at V_EF to the first action
    to stop at V1 (the n - 1 engines still at takeoff power), and V1 >= V_mcg =
    ``min_control_speed_kt_eas`` (equivalent airspeed) in the balanced field length.

    Field performance (spec 05): stall speeds V_s = sqrt(2 W / (rho S CL_max)) in the takeoff
    and landing configurations; V_LOF, V_TR, V2, V_A, V_F, V_TD as the ``*_speed_ratio`` multiples
    of them; the airborne drag polar CD = cd0 + gear_cd + takeoff_flap_cd + K CL^2 of the climb;
    rotation time, transition and flare load factors and the glide angle of the conventional air
    distances; the weight range the field-length-limited weights search.

    Units: ft, ft^2, lbf, kt, psi, in, s, deg, lb; mu, K and the coefficients dimensionless.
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
    main_braked_tires: ArrayLike
    main_min_inflation_psi: ArrayLike
    main_max_inflation_psi: ArrayLike
    nose_tires: ArrayLike
    nose_radius_in: ArrayLike
    nose_width_in: ArrayLike
    nose_rated_psi: ArrayLike
    nose_min_inflation_psi: ArrayLike
    nose_max_inflation_psi: ArrayLike
    carcass_fraction_of_rated: ArrayLike
    mu_rolling: ArrayLike
    brake_delay_s: ArrayLike
    reverse_delay_s: ArrayLike
    torque_braking: ArrayLike
    brake_torque_ft_lb: ArrayLike
    recognition_time_s: ArrayLike
    min_control_speed_kt_eas: ArrayLike
    cd0: ArrayLike
    induced_drag_factor: ArrayLike
    gear_cd: ArrayLike
    cl_max_takeoff: ArrayLike
    takeoff_flap_cd: ArrayLike
    liftoff_speed_ratio: ArrayLike
    transition_speed_ratio: ArrayLike
    v2_speed_ratio: ArrayLike
    rotation_time_s: ArrayLike
    transition_load_factor: ArrayLike
    cl_max_landing: ArrayLike
    approach_speed_ratio: ArrayLike
    flare_speed_ratio: ArrayLike
    touchdown_speed_ratio: ArrayLike
    flare_load_factor: ArrayLike
    glide_angle_deg: ArrayLike
    min_operating_weight_lb: ArrayLike
    max_takeoff_weight_lb: ArrayLike
    max_landing_weight_lb: ArrayLike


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
        if (section, key) in _CHOICES:
            names = _CHOICES[(section, key)]
            if not isinstance(value, str) or value not in names:
                raise ValueError(f"{where} = {value!r} is not one of {', '.join(map(repr, names))}")
            value = names[value]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"{where} = {value!r} is not a finite number")
        if not rule.ok(value):
            raise ValueError(f"{where} = {value!r} is outside the allowed range {rule}")
        values[field] = float(value)
    for a, b in _ORDERED:
        if values[a] > values[b]:
            raise ValueError(
                f"{path.name}: {_KEY_OF[a]} = {values[a]!r} exceeds {_KEY_OF[b]} = {values[b]!r}"
            )
    for section, table in doc.items():
        if isinstance(table, dict):
            for key in table:
                if (section, key) in _MOVED:
                    raise ValueError(f"{path.name}: [{section}] {key} {_MOVED[(section, key)]}")
                if section in _SECTIONS and (section, key) not in _SCHEMA:
                    raise ValueError(f"{path.name}: [{section}] {key} is not a known field")
    return Aircraft(**values)


def aircraft_provenance(name_or_path: str | pathlib.Path) -> dict:
    """What an aircraft name stands for, for manifests and reports: its file, description, braking
    model and the keys its file marks ``[calibrated]`` (with the calibration they came from)."""
    path = pathlib.Path(name_or_path)
    if not path.suffix:
        path = _data_dir() / f"{name_or_path}.toml"
    text = path.read_text()
    doc = tomllib.loads(text)
    calibrated = []
    section = None
    for line in text.splitlines():
        head = re.fullmatch(r"\[(\w+)\]\s*(#.*)?", line.strip())
        if head:
            section = head.group(1)
        elif "# [calibrated]" in line and "=" in line:
            calibrated.append(f"[{section}] {line.split('=')[0].strip()}")
    sources = sorted(set(re.findall(r"# \[calibrated\][^(\n]*\(([^)\n]+)\)", text)))
    return {
        "name": str(name_or_path),
        "file": path.name,
        "description": doc.get("description", ""),
        "braking": doc.get("brakes", {}).get("model"),
        "calibrated": calibrated,
        "calibration": sources,
    }


def check_aircraft(aircraft: Aircraft) -> None:
    """Raise ValueError naming the first aircraft field outside its range (eager, concrete fields)."""
    for field, rule in AIRCRAFT_RULES.items():
        check_eager(f"aircraft.{field}", as_float(f"aircraft.{field}", getattr(aircraft, field)), rule)
    for a, b in _ORDERED:
        va, vb = getattr(aircraft, a), getattr(aircraft, b)
        if np.any(np.asarray(va, float) - np.asarray(vb, float) > 0):
            raise ValueError(f"aircraft.{a} = {va!r} exceeds aircraft.{b} = {vb!r}")


def aircraft_valid_mask(aircraft: Aircraft):
    """Per-case validity of every aircraft field (jit-safe)."""
    fields = valid_mask((getattr(aircraft, f), rule) for f, rule in AIRCRAFT_RULES.items())
    # The ordered pairs stacked too (one fused kernel, see valid_mask).
    low, high = (stacked([getattr(aircraft, pair[i]) for pair in _ORDERED]) for i in (0, 1))
    return all_true([fields, all_along_last(low <= high)])

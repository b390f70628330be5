"""The paper's tables: the reference conditions, the no-soil calibration, and the 32 cases.

I/O and orchestration (TOML, CSV, printing); the physics it calls is jitted.
"""

from __future__ import annotations

import dataclasses
import pathlib
import re
import tomllib

import jax
import jax.numpy as jnp
import numpy as np

from .._core.fit import levenberg_marquardt
from .._core.pytree import replace
from ..model_a._presets import bekker_soil
from ..vehicle._aircraft import _CHOICES, Aircraft, _data_dir, load_aircraft
from ..vehicle._atmosphere import ground_speed_kt
from ..vehicle._groundroll import landing_ground_roll, takeoff_ground_roll
from ..vehicle._surface import Surface, named_surface

#: Parameters the no-soil calibration fits, per operation, with the bounds that keep
#: them physical (the rest of the aircraft is public or assumed, see the data file).
CALIBRATED = {
    "takeoff": {
        "thrust_static_lbf": (10000.0, 13000.0),  # [public] T56-A-7 static thrust range, per engine
        "thrust_per_kt_lbf": (-80.0, 0.0),  # [assumed] propeller thrust falls with speed
        "thrust_density_exponent": (0.5, 1.2),  # [assumed] turboprop shaft power ~ sigma^(0.5..1.2)
    },
    # Eq. 27: brake torque per braked wheel. No public figure for the C-130E brake; the bounds put
    # its torque-limited force (4 wheels, K = 0.55, r_m = 28 in) between 0.04 g and 0.8 g at 120,000 lb.
    "landing_torque": {
        "brake_torque_ft_lb": (5000.0, 100000.0),  # [assumed]
        "reverse_thrust_lbf": (0.0, 13000.0),  # [assumed] at most the static forward thrust
    },
    # Eq. 28: the surface's mu_b under the paper's K = 0.55 (only K mu_b enters).
    "landing_friction": {
        "surface.mu_braking": (0.2, 0.8),  # [public] operational 0.4 .. peak 0.8 on a dry hard surface
        "reverse_thrust_lbf": (0.0, 13000.0),
    },
}
#: The numeric code of each braking model's name (the aircraft file's ``[brakes] model``).
_BRAKING_CODES = _CHOICES[("brakes", "model")]
#: The landing fit of each braking model (``Aircraft.torque_braking``).
LANDING_FIT = {1.0: "landing_torque", 0.0: "landing_friction"}
#: The surface of the paper's no-soil column: "on that sand, WITHOUT soil retarding forces" (spec 02),
#: so the flight tests' braking effectiveness K = 0.55 with the soil forces left out.
NO_SOIL_SURFACE = "sand"
CALIBRATION_FILE = "c130e_reference_calibration.toml"


@dataclasses.dataclass(frozen=True)
class Tables:
    names: tuple[str, ...]
    takeoff_weight_lb: np.ndarray
    takeoff_speed_kt_eas: np.ndarray
    landing_weight_lb: np.ndarray
    landing_speed_kt_eas: np.ndarray
    paper_no_soil_ft: dict  # (operation, altitude_ft) -> array of 4
    inflation_psi: float
    altitudes_ft: tuple[float, ...]
    soil: str


def load_tables(path=None) -> Tables:
    path = pathlib.Path(path) if path else _data_dir() / "lockheed_tables.toml"
    doc = tomllib.loads(path.read_text())
    c, p, op = doc["conditions"], doc["paper_no_soil_ft"], doc["operating"]
    paper = {
        ("takeoff", 0.0): np.array(p["takeoff_sea_level"]),
        ("takeoff", 4000.0): np.array(p["takeoff_4000_ft"]),
        ("landing", 0.0): np.array(p["landing_sea_level"]),
        ("landing", 4000.0): np.array(p["landing_4000_ft"]),
    }
    return Tables(
        names=tuple(c["takeoff"]["names"]),
        takeoff_weight_lb=np.array(c["takeoff"]["gross_weight_lb"]),
        takeoff_speed_kt_eas=np.array(c["takeoff"]["speed_kt_eas"]),
        landing_weight_lb=np.array(c["landing"]["gross_weight_lb"]),
        landing_speed_kt_eas=np.array(c["landing"]["speed_kt_eas"]),
        paper_no_soil_ft=paper,
        inflation_psi=float(op["inflation_psi"]),
        altitudes_ft=tuple(float(h) for h in op["altitudes_ft"]),
        soil=op["soil"],
    )


def _case_grid(tables: Tables, operation: str):
    """(weights, altitudes, ground speeds) of the 8 cases of one table, shape (2, 4)."""
    w = tables.takeoff_weight_lb if operation == "takeoff" else tables.landing_weight_lb
    v = tables.takeoff_speed_kt_eas if operation == "takeoff" else tables.landing_speed_kt_eas
    h = np.array(tables.altitudes_ft)[:, None]
    weights = np.broadcast_to(w, (len(h), 4))
    altitudes = np.broadcast_to(h, (len(h), 4))
    return (
        jnp.asarray(weights),
        jnp.asarray(altitudes),
        ground_speed_kt(jnp.asarray(v), jnp.asarray(altitudes)),
    )


def ground_rolls(ac: Aircraft, tables: Tables, operation: str, soil=None, surface=NO_SOIL_SURFACE, **kw):
    """The 8 rolls of one table (shape (altitudes, 4)); landings brake on ``surface`` (the paper's sand)."""
    w, h, v = _case_grid(tables, operation)
    if operation == "takeoff":
        return takeoff_ground_roll(ac, soil, w, h, v, tables.inflation_psi, **kw)
    return landing_ground_roll(ac, soil, w, h, v, tables.inflation_psi, surface=surface, **kw)


def _with_values(ac: Aircraft, surface: Surface, values: dict):
    """(aircraft, surface) with ``values`` in place: names ``surface.<field>`` go to the surface."""
    on_surface = {k.removeprefix("surface."): v for k, v in values.items() if k.startswith("surface.")}
    on_aircraft = {k: v for k, v in values.items() if not k.startswith("surface.")}
    return replace(ac, **on_aircraft), replace(surface, **on_surface)


def calibrate(ac: Aircraft, tables: Tables, operation: str, *, names=None, iterations=60, surface=None):
    """Fit parameters of ``CALIBRATED[operation]`` to the paper's no-soil column (no soil forces).

    ``operation``: "takeoff", "landing_torque" (Eq. 27) or "landing_friction" (Eq. 28); a landing
    fit sets ``torque_braking`` to its model and brakes on ``surface`` (default: the paper's
    "sand", K = 0.55), whose fields the ``surface.`` names fit. Levenberg-Marquardt on the squared
    relative errors of the 8 ground rolls, in the logit of each parameter's position between its
    bounds (so a fit can never leave them; a parameter that ends at a bound says the data wants
    more than is physical). ``names`` picks a subset. Returns (aircraft, fitted dict, relative
    residuals of shape (altitudes, 4)); a fitted ``surface.`` value is in the dict only.
    """
    bounds = CALIBRATED[operation]
    table = "takeoff" if operation == "takeoff" else "landing"
    surface = named_surface(NO_SOIL_SURFACE) if surface is None else surface
    if table == "landing":
        ac = replace(ac, torque_braking={v: k for k, v in LANDING_FIT.items()}[operation])
    names = tuple(bounds) if names is None else tuple(names)
    lo = jnp.array([bounds[n][0] for n in names])
    hi = jnp.array([bounds[n][1] for n in names])
    target = np.stack([tables.paper_no_soil_ft[(table, h)] for h in tables.altitudes_ft])

    def build(u):
        values = lo + (hi - lo) * jax.nn.sigmoid(u)
        return _with_values(ac, surface, dict(zip(names, values)))

    def residual(u):
        a, s = build(u)
        kw = {} if table == "takeoff" else {"surface": s}
        d = ground_rolls(a, tables, table, on_error="status", **kw).distance_ft
        return (d / target - 1.0).ravel()

    res_jit = jax.jit(residual)
    jac_jit = jax.jit(jax.jacfwd(residual))
    start = np.array(
        [
            float(
                getattr(surface, n.removeprefix("surface.")) if n.startswith("surface.") else getattr(ac, n)
            )
            for n in names
        ]
    )
    frac = np.clip((start - np.asarray(lo)) / np.asarray(hi - lo), 1e-3, 1 - 1e-3)
    fit = levenberg_marquardt(
        lambda u: np.asarray(res_jit(u)),
        np.log(frac / (1 - frac)),
        max_iterations=iterations,
        jacobian=lambda u: np.asarray(jac_jit(u)),
    )
    u, r = jnp.asarray(fit.u), fit.residuals
    values = np.asarray(lo + (hi - lo) * jax.nn.sigmoid(u))
    fitted = {n: float(v) for n, v in zip(names, values)}
    return build(u)[0], fitted, np.asarray(r).reshape(target.shape)


#: The paper on sod and clay: soil forces negligible, yet "the loss in braking effectiveness ...
#: caused landing ground rolls to be about 100 ft longer than would be predicted for a hard-surface
#: runway" (spec 02).
SOD_CLAY_EXTRA_FT = 100.0


def sod_clay_effectiveness(ac: Aircraft, tables: Tables, extra_ft: float = SOD_CLAY_EXTRA_FT):
    """(K, extra roll of each landing case [ft], shape (altitudes, 4)): the braking effectiveness K of a
    surface with no soil forces (mu_b as on the hard runway) whose landings of the tables' conditions
    are ``extra_ft`` longer on average than on the hard runway. Derived from the paper's observation,
    not assumed; the roll falls monotonically with K, so brentq on [0.05, 1] finds it."""
    from scipy.optimize import brentq

    hard = named_surface("hard_runway")
    base = np.asarray(ground_rolls(ac, tables, "landing", surface=hard).distance_ft)

    def extra(k):
        s = replace(hard, brake_effectiveness=k)
        return np.asarray(ground_rolls(ac, tables, "landing", surface=s).distance_ft) - base

    k = brentq(lambda k: float(np.mean(extra(k))) - extra_ft, 0.05, 1.0, xtol=1e-10)
    return k, extra(k)


def write_calibration(fitted: dict, residuals: dict, path=None) -> pathlib.Path:
    """Store the fitted values (TOML) with their bounds and the residual of every case."""
    path = pathlib.Path(path) if path else _data_dir() / CALIBRATION_FILE
    lines = [
        "# Fitted by `tiresoil reproduce lockheed-calibration` (tiresoil_jax.reproduce._lockheed.calibrate) to the",
        "# paper's no-soil ground rolls (data/lockheed_tables.toml) on a hard runway, within physical",
        "# bounds; re-run it to reproduce. calibrated_aircraft() applies these values over",
        "# c130e_reference.toml. Residuals are (model / paper - 1) per altitude row, Light..Heavy.",
        "# A parameter AT ITS BOUND means the paper's column wants a value outside the physical range.",
        "",
    ]
    for operation, values in fitted.items():
        if operation == "surfaces":
            continue
        lines.append(f"[{operation}]")
        for k, v in values.items():
            lo, hi = CALIBRATED[operation][k]
            at = "  # AT BOUND" if min(abs(v - lo), abs(v - hi)) <= 1e-6 * (hi - lo) else ""
            key = f'"{k}"' if "." in k else k
            lines.append(f"{key} = {v!r}  # bounds [{lo:g}, {hi:g}]{at}")
        rms = float(np.sqrt(np.mean(np.square(residuals[operation]))))
        for row in np.atleast_2d(residuals[operation]):
            lines.append("# residuals: " + ", ".join(f"{100 * x:+.1f} %" for x in row))
        lines.append(f"# rms residual: {100 * rms:.1f} %")
        lines.append("")
    if "surfaces" in fitted:
        lines.append("[surfaces]")
        lines.append(
            f"# K of sod and clay: their landings {SOD_CLAY_EXTRA_FT:g} ft longer on average than on the hard "
            "runway (the paper), on the calibrated aircraft; extra roll per case:"
        )
        for k, v in fitted["surfaces"].items():
            lines.append(f"{k} = {v!r}")
        for row in np.atleast_2d(residuals["surfaces"]):
            lines.append("# extra roll: " + ", ".join(f"{x:+.0f} ft" for x in row))
        lines.append("")
    path.write_text("\n".join(lines))
    # the calibrated aircraft as a file of its own, beside the calibration
    (path.parent / f"{CALIBRATED_AIRCRAFT}.toml").write_text(calibrated_aircraft_toml(fitted))
    return path


#: The bundled calibrated aircraft: c130e_reference.toml with the stored calibration's values.
CALIBRATED_AIRCRAFT = "c130e_calibrated"


def calibrated_aircraft_toml(fitted: dict) -> str:
    """c130e_reference.toml's text with the ``fitted`` values ({operation: {field: value}}) in place,
    each marked ``[calibrated]``: the bundled ``c130e_calibrated`` aircraft file."""
    from ..vehicle._aircraft import _SCHEMA

    where = {field: key for key, (field, _rule) in _SCHEMA.items()}
    lines = (_data_dir() / "c130e_reference.toml").read_text().splitlines()
    section = None
    values = {where[f]: (v, op) for op, table in _aircraft_values(fitted).items() for f, v in table.items()}
    done = set()
    for i, line in enumerate(lines):
        head = re.fullmatch(r"\[(\w+)\]\s*(#.*)?", line.strip())
        if head:
            section = head.group(1)
            continue
        m = re.match(r"(\w+)\s*=", line)
        if m and (section, m.group(1)) in values:
            v, op = values[(section, m.group(1))]
            lines[i] = f"{m.group(1)} = {v!r}  # [calibrated] {op} no-soil fit ({CALIBRATION_FILE})"
            done.add((section, m.group(1)))
        elif m and section is None and m.group(1) == "name":
            lines[i] = f'name = "{CALIBRATED_AIRCRAFT}"'
        elif m and section is None and m.group(1) == "description":
            lines[i] = line.replace('"C-130E', '"calibrated C-130E', 1)
    missing = set(values) - done
    if missing:
        raise ValueError(f"c130e_reference.toml has no line for {sorted(missing)}")
    banner = [
        f"# GENERATED by `tiresoil reproduce lockheed-calibration` from c130e_reference.toml and {CALIBRATION_FILE}:",
        "# the reference aircraft with the no-soil calibration applied (the [calibrated] lines). Edit those",
        "# files and re-run it; a test checks that this file equals calibrated_aircraft().",
        "",
    ]
    return "\n".join(banner + lines) + "\n"


def _aircraft_values(fitted: dict, braking: float | None = None) -> dict:
    """The fitted tables that set aircraft fields: takeoff, and the landing fit of the braking model
    (``braking``; None: the reference file's own ``[brakes] model``) without its surface values."""
    model = float(load_aircraft("c130e_reference").torque_braking) if braking is None else braking
    out = {}
    for op in ("takeoff", LANDING_FIT[model]):
        if op in fitted:
            out[op] = {k: v for k, v in fitted[op].items() if not k.startswith("surface.")}
    return out


def run_calibration(path=None):
    """Fit takeoff, then each braking model's landing on the result, from the data file's estimates;
    derive the sod/clay braking effectiveness on the aircraft so calibrated; write the file."""
    ac = load_aircraft("c130e_reference")
    tables = load_tables()
    fitted, residuals = {}, {}
    # Takeoff first: the landing's reverse thrust lapses with the thrust density exponent
    # that the takeoff fit sets, so the landing is fitted on the takeoff-calibrated aircraft.
    ac, fitted["takeoff"], residuals["takeoff"] = calibrate(ac, tables, "takeoff")
    landed = {}
    for operation in LANDING_FIT.values():
        landed[operation], fitted[operation], residuals[operation] = calibrate(ac, tables, operation)
    default = landed[LANDING_FIT[float(load_aircraft("c130e_reference").torque_braking)]]
    k_sod, extra = sod_clay_effectiveness(default, tables)
    fitted["surfaces"], residuals["surfaces"] = {"sod_clay_brake_effectiveness": k_sod}, extra
    return write_calibration(fitted, residuals, path), fitted, residuals


def calibrated_aircraft(braking: str | None = None) -> Aircraft:
    """The reference aircraft with the stored calibration applied (if there is one).

    ``braking``: "torque" or "friction" picks that model's landing fit (None: the reference file's
    model). The friction fit's mu_b is a surface value: ``calibrated_surface("friction")``."""
    ac = load_aircraft("c130e_reference")
    model = None if braking is None else _BRAKING_CODES[braking]
    path = _data_dir() / CALIBRATION_FILE
    if path.is_file():
        doc = tomllib.loads(path.read_text())
        values = {k: float(v) for table in _aircraft_values(doc, model).values() for k, v in table.items()}
        ac = replace(ac, **values)
    if model is not None:
        ac = replace(ac, torque_braking=model)
    return ac


def calibrated_surface(braking: str) -> Surface:
    """The surface of the no-soil column (the paper's "sand") as the ``braking`` model's fit left it."""
    surface = named_surface(NO_SOIL_SURFACE)
    doc = tomllib.loads((_data_dir() / CALIBRATION_FILE).read_text())
    table = doc.get(LANDING_FIT[_BRAKING_CODES[braking]], {})
    return replace(
        surface, **{k.removeprefix("surface."): v for k, v in table.items() if k.startswith("surface.")}
    )


TABLE_COLUMNS = [
    "table",
    "weight_condition",
    "altitude_ft",
    "with_soil",
    "gross_weight_lb",
    "speed_kt",
    "inflation_psi",
    "ground_roll_ft",
    "paper_ground_roll_ft",
]


def reproduce_tables(ac: Aircraft | None = None, tables: Tables | None = None):
    """The 32 cases of the paper's Tables 1 and 2 as a pandas DataFrame (columns ``TABLE_COLUMNS``).

    Takeoff and landing; the four weight conditions; each altitude; with and
    without Model A soil forces on the paper's sand. ``speed_kt`` is the ground
    speed used (the conditions' equivalent airspeed / sqrt(sigma)).
    """
    import pandas as pd

    ac = calibrated_aircraft() if ac is None else ac
    tables = load_tables() if tables is None else tables
    soil = bekker_soil(tables.soil)
    rows = []
    for operation in ("takeoff", "landing"):
        w, _h, v = _case_grid(tables, operation)
        for with_soil in (False, True):
            out = ground_rolls(ac, tables, operation, soil=soil if with_soil else None, on_error="status")
            for i, alt in enumerate(tables.altitudes_ft):
                for j, name in enumerate(tables.names):
                    paper = tables.paper_no_soil_ft[(operation, alt)][j] if not with_soil else np.nan
                    rows.append(
                        [
                            operation,
                            name,
                            alt,
                            with_soil,
                            float(w[i, j]),
                            float(v[i, j]),
                            tables.inflation_psi,
                            float(out.distance_ft[i, j]),
                            paper,
                        ]
                    )
    return pd.DataFrame(rows, columns=TABLE_COLUMNS)


def plot_tables(frame, path) -> None:
    """Bar chart of the 32 ground rolls with the paper's no-soil values marked."""
    from ..plots import subplots

    fig, axes = subplots(1, 2, figsize=(12, 4.5))
    for ax, operation in zip(axes, ("takeoff", "landing")):
        sub = frame[frame.table == operation]
        labels = []
        for x, ((alt, name), grp) in enumerate(sub.groupby(["altitude_ft", "weight_condition"], sort=False)):
            hard = grp[~grp.with_soil].iloc[0]
            soft = grp[grp.with_soil].iloc[0]
            ax.bar(x - 0.2, hard.ground_roll_ft, 0.4, color="C0", label="no soil" if x == 0 else None)
            ax.bar(
                x + 0.2,
                soft.ground_roll_ft,
                0.4,
                color="C1",
                label="with soil (prediction)" if x == 0 else None,
            )
            ax.plot(
                [x - 0.4, x],
                [hard.paper_ground_roll_ft] * 2,
                color="k",
                lw=2,
                label="paper, no soil" if x == 0 else None,
            )
            labels.append(f"{name}\n{alt:g} ft")
        ax.set_xticks(range(len(labels)), labels, fontsize=7)
        ax.set_ylabel("ground roll [ft]")
        ax.set_title(f"{operation}, paper's sand")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)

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
from ..vehicle._aircraft import Aircraft, _data_dir, load_aircraft
from ..vehicle._atmosphere import ground_speed_kt
from ..vehicle._groundroll import landing_ground_roll, takeoff_ground_roll

#: Parameters the no-soil calibration fits, per operation, with the bounds that keep
#: them physical (the rest of the aircraft is public or assumed, see the data file).
CALIBRATED = {
    "takeoff": {
        "thrust_static_lbf": (10000.0, 13000.0),  # [public] T56-A-7 static thrust range, per engine
        "thrust_per_kt_lbf": (-80.0, 0.0),  # [assumed] propeller thrust falls with speed
        "thrust_density_exponent": (0.5, 1.2),  # [assumed] turboprop shaft power ~ sigma^(0.5..1.2)
    },
    "landing": {
        "mu_braking": (0.2, 0.8),  # [public] operational 0.4 .. peak 0.8 on a dry hard surface
        "reverse_thrust_lbf": (0.0, 13000.0),  # [assumed] at most the static forward thrust
    },
}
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


def ground_rolls(ac: Aircraft, tables: Tables, operation: str, soil=None, **kw):
    roll = takeoff_ground_roll if operation == "takeoff" else landing_ground_roll
    w, h, v = _case_grid(tables, operation)
    return roll(ac, soil, w, h, v, tables.inflation_psi, **kw)


def calibrate(ac: Aircraft, tables: Tables, operation: str, *, names=None, iterations=60):
    """Fit parameters of ``CALIBRATED[operation]`` to the paper's no-soil column (hard runway).

    Levenberg-Marquardt on the squared relative errors of the 8 ground rolls, in
    the logit of each parameter's position between its bounds (so a fit can
    never leave them; a parameter that ends at a bound says the data wants more
    than is physical). ``names`` picks a subset. Returns (aircraft, fitted dict,
    relative residuals of shape (altitudes, 4)).
    """
    bounds = CALIBRATED[operation]
    names = tuple(bounds) if names is None else tuple(names)
    lo = jnp.array([bounds[n][0] for n in names])
    hi = jnp.array([bounds[n][1] for n in names])
    target = np.stack([tables.paper_no_soil_ft[(operation, h)] for h in tables.altitudes_ft])

    def build(u):
        values = lo + (hi - lo) * jax.nn.sigmoid(u)
        return replace(ac, **dict(zip(names, values)))

    def residual(u):
        d = ground_rolls(build(u), tables, operation, on_error="status").distance_ft
        return (d / target - 1.0).ravel()

    res_jit = jax.jit(residual)
    jac_jit = jax.jit(jax.jacfwd(residual))
    start = np.array([float(getattr(ac, n)) for n in names])
    frac = np.clip((start - np.asarray(lo)) / np.asarray(hi - lo), 1e-3, 1 - 1e-3)
    fit = levenberg_marquardt(
        lambda u: np.asarray(res_jit(u)),
        np.log(frac / (1 - frac)),
        max_iterations=iterations,
        jacobian=lambda u: np.asarray(jac_jit(u)),
    )
    u, r = jnp.asarray(fit.u), fit.residuals
    fitted_ac = build(u)
    fitted = {n: float(getattr(fitted_ac, n)) for n in names}
    return fitted_ac, fitted, np.asarray(r).reshape(target.shape)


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
        lines.append(f"[{operation}]")
        for k, v in values.items():
            lo, hi = CALIBRATED[operation][k]
            at = "  # AT BOUND" if min(abs(v - lo), abs(v - hi)) <= 1e-6 * (hi - lo) else ""
            lines.append(f"{k} = {v!r}  # bounds [{lo:g}, {hi:g}]{at}")
        for row in np.atleast_2d(residuals[operation]):
            lines.append("# residuals: " + ", ".join(f"{100 * x:+.1f} %" for x in row))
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
    values = {where[f]: (v, op) for op, table in fitted.items() for f, v in table.items()}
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


def run_calibration(path=None):
    """Fit takeoff, then landing on the result, from the data file's estimates; write the calibration file."""
    ac = load_aircraft("c130e_reference")
    tables = load_tables()
    fitted, residuals = {}, {}
    # Takeoff first: the landing's reverse thrust lapses with the thrust density exponent
    # that the takeoff fit sets, so the landing is fitted on the takeoff-calibrated aircraft.
    for operation in ("takeoff", "landing"):
        ac, fitted[operation], residuals[operation] = calibrate(ac, tables, operation)
    return write_calibration(fitted, residuals, path), fitted, residuals


def calibrated_aircraft() -> Aircraft:
    """The reference aircraft with the stored calibration applied (if there is one)."""
    ac = load_aircraft("c130e_reference")
    path = _data_dir() / CALIBRATION_FILE
    if path.is_file():
        doc = tomllib.loads(path.read_text())
        values = {k: float(v) for table in doc.values() for k, v in table.items()}
        ac = replace(ac, **values)
    return ac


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

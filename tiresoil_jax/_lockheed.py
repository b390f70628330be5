"""The paper's tables: the reference conditions, the no-soil calibration, and the 32 cases.

I/O and orchestration (TOML, CSV, printing); the physics it calls is jitted.
"""

from __future__ import annotations

import dataclasses
import pathlib
import tomllib

import jax
import jax.numpy as jnp
import numpy as np

from ._aircraft import Aircraft, _data_dir, load_aircraft
from ._atmosphere import isa
from ._groundroll import landing_ground_roll, takeoff_ground_roll
from ._pytree import replace

#: Parameters the no-soil calibration fits, per operation (the rest are public or assumed).
CALIBRATED = {
    "takeoff": ("thrust_static_lbf", "thrust_per_kt_lbf", "cd_ground"),
    "landing": ("mu_braking", "reverse_thrust_lbf"),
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


def ground_speed_kt(speed_kt_eas, altitude_ft):
    """No-wind ground speed of an equivalent airspeed at an ISA altitude."""
    return speed_kt_eas / jnp.sqrt(isa(altitude_ft).density_ratio)


def _case_grid(tables: Tables, operation: str):
    """(weights, altitudes, ground speeds) of the 8 cases of one table, shape (2, 4)."""
    w = tables.takeoff_weight_lb if operation == "takeoff" else tables.landing_weight_lb
    v = tables.takeoff_speed_kt_eas if operation == "takeoff" else tables.landing_speed_kt_eas
    h = np.array(tables.altitudes_ft)[:, None]
    weights = np.broadcast_to(w, (len(h), 4))
    altitudes = np.broadcast_to(h, (len(h), 4))
    return jnp.asarray(weights), jnp.asarray(altitudes), ground_speed_kt(jnp.asarray(v), jnp.asarray(altitudes))


def ground_rolls(ac: Aircraft, tables: Tables, operation: str, soil=None, **kw):
    roll = takeoff_ground_roll if operation == "takeoff" else landing_ground_roll
    w, h, v = _case_grid(tables, operation)
    return roll(ac, soil, w, h, v, tables.inflation_psi, **kw)


def calibrate(ac: Aircraft, tables: Tables, operation: str, *, iterations=30):
    """Fit ``CALIBRATED[operation]`` to the paper's no-soil column (hard runway, Gauss-Newton).

    Minimises the squared relative errors of the 8 ground rolls; positive
    parameters are fitted in log space. Returns (aircraft, fitted dict, relative residuals).
    """
    names = CALIBRATED[operation]
    target = np.stack([tables.paper_no_soil_ft[(operation, h)] for h in tables.altitudes_ft])
    signs = np.array([np.sign(getattr(ac, n)) or 1.0 for n in names])

    def build(u):
        return replace(ac, **{n: s * jnp.exp(x) for n, s, x in zip(names, signs, u)})

    def residual(u):
        d = ground_rolls(build(u), tables, operation, on_error="status").distance_ft
        return (d / target - 1.0).ravel()

    res_jit = jax.jit(residual)
    jac_jit = jax.jit(jax.jacfwd(residual))
    u = jnp.log(jnp.abs(jnp.array([float(getattr(ac, n)) for n in names])))
    damping = 1e-3
    r = res_jit(u)
    for _ in range(iterations):
        J = jac_jit(u)
        A = J.T @ J
        step = jnp.linalg.solve(A + damping * jnp.diag(jnp.diag(A) + 1e-12), -J.T @ r)
        r_new = res_jit(u + step)
        if float(r_new @ r_new) < float(r @ r):
            u, r, damping = u + step, r_new, damping * 0.3
            if float(jnp.max(jnp.abs(step))) < 1e-10:
                break
        else:
            damping *= 10.0
    fitted = {n: float(s * np.exp(x)) for n, s, x in zip(names, signs, np.asarray(u))}
    return build(u), fitted, np.asarray(r).reshape(target.shape)


def write_calibration(fitted: dict, residuals: dict, path=None) -> pathlib.Path:
    path = pathlib.Path(path) if path else _data_dir() / CALIBRATION_FILE
    lines = [
        "# Fitted by `tiresoil calibrate-aircraft` to the paper's no-soil ground rolls",
        "# (data/lockheed_tables.toml) on a hard runway; re-run it to reproduce.",
        "# load_aircraft('c130e_reference') applies these values over the [estimate]s.",
        "",
    ]
    for operation, values in fitted.items():
        lines.append(f"[{operation}]")
        for k, v in values.items():
            lines.append(f"{k} = {v!r}")
        worst = float(np.max(np.abs(residuals[operation])))
        lines.append(f"# worst relative error of the fit: {worst:.4f}")
        lines.append("")
    path.write_text("\n".join(lines))
    return path


def calibrated_aircraft() -> Aircraft:
    """The reference aircraft with the stored calibration applied (if there is one)."""
    ac = load_aircraft("c130e_reference")
    path = _data_dir() / CALIBRATION_FILE
    if path.is_file():
        doc = tomllib.loads(path.read_text())
        values = {k: float(v) for table in doc.values() for k, v in table.items()}
        ac = replace(ac, **values)
    return ac

"""Pi (1988) numerical examples: drag/sinkage vs speed, contact cases, cone index (I/O edge)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from .._core.pytree import replace
from ..model_b._contact import rolling_contact, soil_profile_in
from ..model_b._layer import PI_SOIL_STRENGTH, VISCOELASTIC_SOILS
from ..model_b._springtire import pi_tire
from ..model_b._strength import cone_index, thickness_from_cone_index

PI_LOAD_LB = 9300.0
CONTACT_RATIOS = (0.02, 0.3, 0.91, 1.0, 1.05, 1.4)
_COLUMNS = [
    "soil",
    "speed_ratio",
    "speed_kt",
    "drag_ratio",
    "sinkage_ratio",
    "drag_lb",
    "moment_in_lb",
    "sinkage_in",
    "footprint_length_in",
    "axle_height_in",
    "footprint_truncated",
    "status",
]


def _stacked_soils(names):
    return jax.tree_util.tree_map(lambda *x: jnp.array(x)[:, None], *(VISCOELASTIC_SOILS[n] for n in names))


def _frame(names, ratios, result, tire):
    speeds = np.asarray(_stacked_soils(names).shear_wave_speed_kt) * np.asarray(ratios)
    rows = {
        "soil": np.repeat(np.array(names), speeds.shape[1]),
        "speed_ratio": np.broadcast_to(np.asarray(ratios), speeds.shape).reshape(-1),
        "speed_kt": speeds.reshape(-1),
        "drag_ratio": (np.asarray(result.drag_lb) / PI_LOAD_LB).reshape(-1),
        "sinkage_ratio": (np.asarray(result.sinkage_in) / (2 * float(tire.radius_in))).reshape(-1),
        "drag_lb": np.asarray(result.drag_lb).reshape(-1),
        "moment_in_lb": np.asarray(result.moment_in_lb).reshape(-1),
        "sinkage_in": np.asarray(result.sinkage_in).reshape(-1),
        "footprint_length_in": np.asarray(result.footprint_length_in).reshape(-1),
        "axle_height_in": np.asarray(result.axle_height_in).reshape(-1),
        "footprint_truncated": np.asarray(result.footprint_truncated).reshape(-1),
        "status": np.asarray(result.status).reshape(-1),
    }
    return pd.DataFrame(rows, columns=_COLUMNS)


def drag_sinkage_sweep(points: int = 80, springs: int = 21, lo: float = 0.02, hi: float = 1.6):
    """Drag and sinkage ratios vs V/V_s on the four soils, all ``4 x points`` cases in one batch."""
    names = list(VISCOELASTIC_SOILS)
    soils = _stacked_soils(names)
    ratios = jnp.linspace(lo, hi, points)[None, :]
    tire = pi_tire(springs)
    result = rolling_contact(tire, soils, PI_LOAD_LB, ratios * soils.shear_wave_speed_kt, on_error="status")
    return _frame(names, ratios, result, tire)


def contact_cases(springs: int = 21, soil: str = "ci80", profile_x_in=None):
    """The Fig. 7 cases on one soil: frame of scalars, the ``RollingContact`` result (batch (1, 6)),
    and the deformed soil z(x) [in] on ``profile_x_in`` (default -36..36 in), shape (6, M)."""
    soils = _stacked_soils([soil])
    ratios = jnp.array(CONTACT_RATIOS)[None, :]
    tire = pi_tire(springs)
    speeds = ratios * soils.shear_wave_speed_kt
    result = rolling_contact(tire, soils, PI_LOAD_LB, speeds, on_error="status")
    xs = jnp.linspace(-36.0, 36.0, 145) if profile_x_in is None else jnp.asarray(profile_x_in, dtype=float)
    one_soil = VISCOELASTIC_SOILS[soil]

    @jax.jit
    def profiles(v, p, c):
        return jax.vmap(lambda vv, pp, cc: soil_profile_in(tire, one_soil, vv, _Solved(pp, cc), xs))(v, p, c)

    z = profiles(speeds[0], result.pressure_psi[0], result.tangential_ratio[0])
    return _frame([soil], ratios, result, tire), result, (np.asarray(xs), np.asarray(z))


class _Solved:
    """The two fields of a ``RollingContact`` that ``soil_profile_in`` reads."""

    def __init__(self, pressure_psi, tangential_ratio):
        self.pressure_psi, self.tangential_ratio = pressure_psi, tangential_ratio


def cone_index_table(thickness_in=(10.0, 30.0, 100.0, 200.0, 1000.0)):
    """CI of each soil vs layer thickness, the soil's own CI, and the h the method implies for the table's CI."""
    rows = []
    for name, soil in VISCOELASTIC_SOILS.items():
        table_ci, cbr = PI_SOIL_STRENGTH[name]
        h_fit, bracketed = thickness_from_cone_index(soil, float(table_ci))
        own = float(cone_index(soil))
        for h in thickness_in:
            rows.append(
                {
                    "soil": name,
                    "thickness_in": h,
                    "cone_index_psi": float(cone_index(replace(soil, thickness_in=h))),
                    "table_ci_psi": table_ci,
                    "table_cbr": cbr,
                    "table_thickness_in": float(soil.thickness_in),
                    "ci_at_table_thickness_psi": own,
                    "implied_thickness_in": float(h_fit) if bool(bracketed) else np.nan,
                }
            )
    return pd.DataFrame(rows)


def plot_drag_sinkage(frame: pd.DataFrame, path):
    from ..plots import subplots

    fig, axes = subplots(1, 2, figsize=(11, 4.2))
    for name, group in frame.groupby("soil", sort=False):
        ci, cbr = PI_SOIL_STRENGTH[name]
        axes[0].plot(group.speed_ratio, group.drag_ratio, label=f"CI {ci} / CBR {cbr}")
        axes[1].plot(group.speed_ratio, group.sinkage_ratio, label=f"CI {ci} / CBR {cbr}")
    axes[0].axhline(0.03, color="0.6", lw=0.8, ls=":")
    axes[0].set(xlabel="V / V_s", ylabel="drag ratio F_D / F_t", title="Drag ratio (cf. Pi 1988 Fig. 5)")
    axes[1].set(xlabel="V / V_s", ylabel="sinkage ratio z_s / 2R", title="Sinkage ratio (cf. Fig. 6)")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def plot_contact(frame: pd.DataFrame, result, profile, path, radius_in: float = 23.0):
    from ..plots import subplots

    n = len(frame)
    fig, axes = subplots(2, n, figsize=(3.1 * n, 5.5), sharex=True)
    x = np.asarray(result.strip_x_in)
    for i in range(n):
        p = np.asarray(result.pressure_psi)[0, i]
        z = np.asarray(result.soil_deflection_in)[0, i]
        h = float(np.asarray(result.axle_height_in)[0, i])
        axes[0, i].bar(x, p, width=0.8 * (x[1] - x[0]), color="tab:blue")
        axes[0, i].set(
            title=f"V/V_s = {frame.speed_ratio.iloc[i]:g}", ylabel="pressure (psi)" if i == 0 else None
        )
        xs = np.linspace(x[0], x[-1], 200)
        axes[1, i].plot(profile[0], -profile[1][i], color="tab:brown", label="soil surface")
        axes[1, i].plot(x, -z, "o", ms=2.5, color="tab:brown")
        axes[1, i].plot(xs, h - np.sqrt(radius_in**2 - xs**2), color="0.5", lw=0.8, label="undeflected tire")
        axes[1, i].axhline(0.0, color="0.7", lw=0.6)
        axes[1, i].set(xlabel="x (in), travel ->", ylabel="surface (in)" if i == 0 else None)
    axes[1, 0].legend(fontsize=7)
    fig.suptitle("CI 80 soil, 9300 lb: strip pressures and deformed soil (cf. Pi 1988 Fig. 7)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def plot_cone_index(frame: pd.DataFrame, path):
    from ..plots import subplots

    fig, ax = subplots(figsize=(6, 4))
    for name, group in frame.groupby("soil", sort=False):
        (line,) = ax.semilogx(group.thickness_in, group.cone_index_psi, "o-", label=name)
        ax.plot(
            group.table_thickness_in.iloc[0], group.table_ci_psi.iloc[0], "x", color=line.get_color(), ms=9
        )
    ax.set(
        xlabel="layer thickness h (in)",
        ylabel="cone index CI (psi)",
        title="CI vs h (E2/E = 1); x: the table's (h, CI)",
    )
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)

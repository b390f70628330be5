"""The sweep's ``[uncertainty]`` section: soil scatter propagated to every takeoff row.

Each takeoff row of a distance sweep with ``speed.rule = "aircraft"`` gains the distribution of
its distance to the screen height when its soil scatters (``propagate``, ``quantity="distance"``):
P(distance <= field_length_ft), its Monte Carlo standard error, P(can take off), the mean,
standard deviation and percentiles of the distance, and the distance not exceeded with
``confidence``. A Bekker soil scatters by ``bekker_std`` (per field, in the field's units or as
"P%" of the soil's value: ``SoilDistribution.from_std``), a CBR soil lognormally by
``cbr_sigma_log`` (``SoilDistribution.from_cbr``, its force tables along one CBR axis per
aircraft). Every case of a soil sees the same sample soils (common random numbers, ``seed``), so
the probabilities are monotone along every axis of the sweep.

Cost: ``samples`` takeoffs per row (Monte Carlo) or four tangent takeoffs (``method =
"linear"``): a targeted sweep, not the 60,000-case default.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from ..model_a._presets import bekker_soil
from ..model_b._cbraxis import CbrTables, cbr_nodes
from ..model_b._strength import soil_from_cbr
from ._tablecache import cached_gear_tables
from ._uncertainty import MAX_SAMPLES, METHODS, SAMPLERS, SoilDistribution, propagate

#: The columns a takeoff row gains (NaN, and -1 in the code columns, on landing rows).
UNCERTAINTY_COLUMNS = [
    "p_fits",
    "p_fits_se",
    "p_can_take_off",
    "mean_screen_distance_ft",
    "std_screen_distance_ft",
    "p50_screen_distance_ft",
    "p90_screen_distance_ft",
    "p99_screen_distance_ft",
    "screen_distance_at_confidence_ft",
    "uncertainty_status",
    "linear_check",
]
_CODES = ("uncertainty_status", "linear_check")
KEYS = {
    "method",
    "samples",
    "seed",
    "sampler",
    "field_length_ft",
    "confidence",
    "bekker_std",
    "cbr_sigma_log",
}
#: What ``default_config_toml`` writes about the section (commented out: it is off by default).
DOC = (
    "[uncertainty] (optional, off by default): each takeoff row's distance to the screen height when\n"
    '# its soil scatters (needs kind = "distance" and speed.rule = "aircraft"): columns p_fits, p_fits_se,\n'
    "# p_can_take_off, mean/std/p50/p90/p99_screen_distance_ft, screen_distance_at_confidence_ft,\n"
    '# uncertainty_status, linear_check. method = "monte_carlo" (samples soils per row, seed, sampler\n'
    '# "random" or "sobol") or "linear" (the delta method); field_length_ft [ft] in [1, 1e5]; confidence in\n'
    '# (0, 1); bekker_std = { field = std or "P%" } for the Bekker soils (k_phi, k_c, n, density_slug_ft3);\n'
    "# cbr_sigma_log: the standard deviation of log CBR for the CBR soils (at most 0.1 % of the lognormal\n"
    "# may lie outside CBR [2, 6]). Costs samples takeoffs per row."
)
EXAMPLE = {
    "method": "monte_carlo",
    "samples": 256,
    "seed": 0,
    "field_length_ft": 3000.0,
    "confidence": 0.9,
    "bekker_std": {"k_phi": "25%", "n": 0.05},
    "cbr_sigma_log": 0.1,
}


def _number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def checked(cfg: dict, fail) -> dict | None:
    """The normalised ``[uncertainty]`` section of a config (None without one); ``fail(key, msg)``
    raises the config error. Every soil's distribution is built here, so a soil that cannot
    scatter as asked is refused before anything runs."""
    u = cfg.get("uncertainty")
    if u is None:
        return None
    if not isinstance(u, dict):
        fail("uncertainty", "must be a table")
    for k in u:
        if k not in KEYS:
            fail(f"uncertainty.{k}", f"unknown field; allowed: {sorted(KEYS)}")
    if cfg["kind"] != "distance" or cfg["speed"]["rule"] != "aircraft":
        fail(
            "uncertainty",
            'needs kind = "distance" and speed.rule = "aircraft" (the distance to the screen height)',
        )
    if "takeoff" not in cfg["operation"]:
        fail("uncertainty", 'needs the "takeoff" operation (it answers for takeoffs)')
    out = {"method": u.get("method", "monte_carlo"), "sampler": u.get("sampler", "random")}
    if out["method"] not in METHODS:
        fail("uncertainty.method", f"unknown method {out['method']!r}; allowed: {list(METHODS)}")
    if out["sampler"] not in SAMPLERS:
        fail("uncertainty.sampler", f"unknown sampler {out['sampler']!r}; allowed: {list(SAMPLERS)}")
    for key, default, lo, hi in (("samples", 256, 1, MAX_SAMPLES), ("seed", 0, 0, 2**63 - 1)):
        v = u.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            fail(f"uncertainty.{key}", f"must be an integer in [{lo}, {hi}], got {v!r}")
        out[key] = v
    if out["sampler"] == "sobol" and out["samples"] & (out["samples"] - 1):
        fail("uncertainty.samples", f"= {out['samples']} with sampler = 'sobol' must be a power of two")
    field = u.get("field_length_ft")
    if not _number(field) or not 1.0 <= field <= 1e5:
        fail(
            "uncertainty.field_length_ft",
            f"the field length [ft] each P(fits) is for, in [1, 1e5]; got {field!r}",
        )
    out["field_length_ft"] = float(field)
    conf = u.get("confidence", 0.9)
    if not _number(conf) or not 0.0 < conf < 1.0:
        fail("uncertainty.confidence", f"must be a number in (0, 1), got {conf!r}")
    out["confidence"] = float(conf)
    if cfg["soil"]["bekker"]:
        std = u.get("bekker_std")
        if not isinstance(std, dict) or not std:
            fail(
                "uncertainty.bekker_std",
                'the Bekker soils need their scatter: a table { field = std or "P%" }',
            )
        out["bekker_std"] = {k: v for k, v in std.items()}
        for name in cfg["soil"]["bekker"]:
            try:
                distribution(out, "bekker", name)
            except (ValueError, TypeError) as err:
                fail("uncertainty.bekker_std", f"soil {name!r}: {err}")
    if cfg["soil"]["cbr"]:
        sigma = u.get("cbr_sigma_log")
        if not _number(sigma):
            fail(
                "uncertainty.cbr_sigma_log",
                f"the CBR soils need their scatter (sigma of log CBR); got {sigma!r}",
            )
        out["cbr_sigma_log"] = float(sigma)
        for c in cfg["soil"]["cbr"]:
            try:
                distribution(out, "viscoelastic", c)
            except ValueError as err:
                fail("uncertainty.cbr_sigma_log", f"soil CBR {c:g}: {err}")
    return out


def distribution(u: dict, model: str, key) -> SoilDistribution:
    """The distribution of one sweep soil: a Bekker preset's name or a CBR."""
    if model == "bekker":
        return SoilDistribution.from_std(bekker_soil(key), u["bekker_std"])
    return SoilDistribution.from_cbr(float(key), u["cbr_sigma_log"], source=f"sweep soil CBR {float(key):g}")


def axis_tables(aircraft, u: dict, cbr: list, weights, inflations, cache_dir=None) -> CbrTables:
    """One set of force tables along the CBR axis spanning every CBR soil's support (node soils from
    the disk cache where it has them)."""
    supports = [distribution(u, "viscoelastic", c).cbr_support for c in cbr]
    nodes = cbr_nodes(min(s[0] for s in supports), max(s[1] for s in supports))
    tables, _hits = cached_gear_tables(
        aircraft,
        [soil_from_cbr(c) for c in nodes],
        gross_weight_lb=weights,
        inflation_psi=inflations,
        cache_dir=cache_dir,
    )
    return CbrTables(jnp.asarray(nodes), tables)


def columns(
    u: dict, landing: bool, aircraft, model: str, chunk, tables, padded: int, screen_height_ft
) -> dict:
    """The ``UNCERTAINTY_COLUMNS`` of a chunk (``padded`` rows; NaN and -1 on a landing chunk). Each
    soil's rows are padded to ``padded`` conditions, so every call is one compiled shape."""
    cols = {
        c: np.full(padded, -1 if c in _CODES else np.nan, dtype=np.int32 if c in _CODES else float)
        for c in UNCERTAINTY_COLUMNS
    }
    if landing:
        return cols
    keys = chunk["soil"].to_numpy() if model == "bekker" else chunk["cbr"].to_numpy()
    for key in dict.fromkeys(keys):
        rows = np.flatnonzero(keys == key)
        take = np.concatenate([rows, np.full(padded - rows.size, rows[0])])
        r = propagate(
            "distance",
            distribution(u, model, key),
            aircraft=aircraft,
            gross_weight_lb=chunk["gross_weight_lb"].to_numpy()[take],
            altitude_ft=chunk["altitude_ft"].to_numpy()[take],
            inflation_psi=chunk["inflation_psi"].to_numpy()[take],
            field_length_ft=u["field_length_ft"],
            confidence=u["confidence"],
            method=u["method"],
            samples=u["samples"],
            seed=u["seed"],
            sampler=u["sampler"],
            screen_height_ft=screen_height_ft,
            tables=None if model == "bekker" else tables,
        )
        values = {
            "p_fits": r.p_fits,
            "p_fits_se": r.p_fits_se,
            "p_can_take_off": r.p_can_take_off,
            "mean_screen_distance_ft": r.mean,
            "std_screen_distance_ft": r.std,
            "p50_screen_distance_ft": r.percentiles[50.0],
            "p90_screen_distance_ft": r.percentiles[90.0],
            "p99_screen_distance_ft": r.percentiles[99.0],
            "screen_distance_at_confidence_ft": r.at_confidence,
            "uncertainty_status": r.status,
            "linear_check": -1 if r.linear_check is None else r.linear_check,
        }
        for c, v in values.items():
            cols[c][rows] = np.broadcast_to(np.asarray(v), (padded,))[: rows.size]
    return cols

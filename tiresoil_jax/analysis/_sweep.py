"""Batch sweeps: a config -> the case table -> chunked, sharded, resumable ground rolls -> Parquet.

Everything here is I/O and bookkeeping at the edge; the physics is one jitted,
vmapped ``_ground_roll_batched`` call per chunk. A chunk holds cases of one
(aircraft, operation, soil model) group; its batch axis is sharded over every
device JAX sees (``jax.sharding``), so one CPU, one GPU, several GPUs or
several hosts (after ``jax.distributed.initialize()``) run the same code.

Output layout under DIR:
    manifest.json           config, its hash, toolkit version, the chunk plan
    cases/part-NNNNN.parquet one file per finished chunk, written atomically
A re-run with the same config skips the chunks whose file exists, so an
interrupted sweep resumes; a different config in the same DIR is refused.
"""

from __future__ import annotations

import concurrent.futures
import copy
import hashlib
import itertools
import json
import math
import os
import pathlib
import sys
import time
import tomllib
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from .._core.sharding import case_mesh, gather, lower_per_device, per_device, replicate, split
from .._core.units import FT_S_PER_KNOT
from .._version import __version__
from ..model_a._params import BekkerSoil
from ..model_a._presets import BEKKER_SOILS, bekker_soil
from ..model_b._soiltable import SPEED_RATIO_NODES, gear_grid
from ..model_b._strength import soil_from_cbr
from ..vehicle._aircraft import aircraft_provenance, bundled_aircraft_names, load_aircraft
from ..vehicle._atmosphere import SEA_LEVEL_DENSITY_SLUG_FT3, ground_speed_kt
from ..vehicle._fielddist import distance_batched
from ..vehicle._groundroll import LAG_STEPS, SPEED_NODES, _ground_roll_batched
from ..vehicle._maxweight import BASES, LimitedBy, limited_by_names, max_weight_batched
from . import _sweeprisk
from ._tablecache import cached_gear_tables

#: The bundled default sweep (``tiresoil sweep`` without a config): 59,892 cases.
DEFAULT_SWEEP = {
    "kind": "distance",
    "aircraft": ["c130e_calibrated"],  # the paper's aircraft with its no-soil calibration
    "operation": ["takeoff", "landing"],
    "gross_weight_lb": {"min": 100000.0, "max": 155000.0, "step": 2500.0},
    "altitude_ft": {"min": 0.0, "max": 6000.0, "step": 200.0},
    "inflation_psi": {"min": 40.0, "max": 100.0, "step": 10.0},
    # lift-off / touchdown equivalent airspeed from the weight at constant lift coefficient
    "speed": {
        "rule": "constant_cl",
        "takeoff_kt_eas": 102.0,
        "takeoff_weight_lb": 135000.0,
        "landing_kt_eas": 108.0,
        "landing_weight_lb": 136000.0,
    },
    "soil": {"cbr": [2.0, 3.0, 4.0, 5.0, 6.0], "bekker": ["paper_sand"]},
    "run": {"chunk_size": 1024},  # small batches: fewer vmapped lanes wait on the slowest case
    "takeoff_answers": [],  # none: the default sweep is the distances only
}

_AXES = {"gross_weight_lb": (1.0, 1e7), "altitude_ft": (-2000.0, 36089.0), "inflation_psi": (1.0, 1000.0)}
#: The sweep kinds: ground rolls (and distances) over gross weights, or field-length-limited weights
#: over field lengths (``kind = "max_weight"``: a field_length_ft axis instead of gross_weight_lb).
KINDS = ("distance", "max_weight")
#: Field lengths of a max-weight sweep [ft] (the model's FIELD_LENGTH_RANGE: > 0).
FIELD_LENGTH_FT = (1.0, 1e5)
_TOP = {
    "aircraft",
    "operation",
    "speed",
    "soil",
    "run",
    "kind",
    "field_length_ft",
    "basis",
    "takeoff_answers",
    "uncertainty",
    *_AXES,
}
#: Optional answers a takeoff row of a distance sweep (speed.rule = "aircraft") can add, and their
#: columns: the balanced field length on n - 1 engines and its V1; the best inflation of every tire
#: for the distance to the screen height (within the tire's allowed range and Model B's tables).
TAKEOFF_ANSWERS = {
    "balanced_field_length": ["balanced_field_length_ft", "v1_kt", "bfl_status"],
    "optimal_inflation": [
        "optimal_inflation_psi",
        "optimal_distance_ft",
        "inflation_limited_by",
        "inflation_status",
    ],
}
_UNITLESS = {
    "gross_weight": "gross_weight_lb",
    "weight": "gross_weight_lb",
    "altitude": "altitude_ft",
    "inflation": "inflation_psi",
    "pressure": "inflation_psi",
    "weight_lb": "gross_weight_lb",
    "speed_kt": "speed (table: rule, or speed_kt_eas)",
}
_SPEED_KEYS = {
    "rule",
    "takeoff_kt_eas",
    "takeoff_weight_lb",
    "landing_kt_eas",
    "landing_weight_lb",
    "speed_kt_eas",
    "screen_height_ft",
}
_SOIL_KEYS = {"cbr", "bekker"}
_RUN_KEYS = {"chunk_size", "max_cases"}
OUTPUT_COLUMNS = [
    "distance_ft",
    "time_s",
    "can_take_off",
    "stall_speed_kt",
    "max_main_sinkage_in",
    "max_soil_drag_lb",
    "min_accel_g",
    "marginal",
    "status",
]
#: The extra columns of a sweep with speed.rule = "aircraft": the distances to the screen height.
SCREEN_COLUMNS = ["screen_distance_ft", "air_distance_ft", "screen_time_s"]
#: The output columns of a max-weight sweep (``MaxWeight``'s fields; ``limited_by`` as its name:
#: field_length, max_weight, cannot_take_off, tire, or "" where the status is not OK).
MAX_WEIGHT_COLUMNS = ["gross_weight_lb", "distance_ft", "fits", "limited_by", "evaluations", "status"]
#: A sweep with more cases is refused unless its config raises ``run.max_cases`` (a guard against a
#: mistyped range: the case table is built chunk by chunk, but the returned frame has a row per case;
#: ``sweep(..., collect=False)`` keeps none and the CLI streams sweeps above ``COLLECT_LIMIT``).
MAX_CASES = 2_000_000
#: The CLI keeps a sweep's cases in memory up to this many; above, it streams them from the folder.
COLLECT_LIMIT = 500_000
MAX_CHUNK_SIZE = 1 << 20


class SweepConfigError(ValueError):
    """A bad sweep config (the message names the key)."""


class SweepOutputError(ValueError):
    """An output folder that cannot be used (a file, not writable, unverifiable parts)."""


def _fail(key, msg):
    raise SweepConfigError(f"sweep config: {key}: {msg}")


def _values(key, spec, lo, hi):
    """A list or {min, max, step} (or {min, max, num}) -> sorted float array, checked against [lo, hi]."""
    if isinstance(spec, (int, float)):
        spec = [spec]
    if isinstance(spec, dict):
        extra = set(spec) - {"min", "max", "step", "num"}
        if extra:
            _fail(key, f"unknown field(s) {sorted(extra)}; a range has min, max and step (or num)")
        if "min" not in spec or "max" not in spec:
            _fail(key, "a range needs both min and max")
        a, b = float(spec["min"]), float(spec["max"])
        if a > b:
            _fail(key, f"min = {a:g} > max = {b:g}")
        if "step" in spec:
            step = float(spec["step"])
            if not step > 0:
                _fail(key, f"step = {step:g} must be > 0")
            values = a + step * np.arange(math.floor((b - a) / step + 1e-9) + 1)
        else:
            num = spec.get("num", 2)
            if isinstance(num, bool) or not isinstance(num, int) or num < 1:
                _fail(key, f"num = {num!r} must be a positive integer")
            values = np.linspace(a, b, num)
    elif isinstance(spec, list) and spec:
        if any(isinstance(v, bool) for v in spec):
            _fail(key, f"values must be numbers, got {spec!r}")
        try:
            values = np.array([float(v) for v in spec])
        except (TypeError, ValueError):
            _fail(key, f"values must be numbers, got {spec!r}")
    else:
        _fail(key, f"expected a number, a non-empty list or a {{min, max, step}} table, got {spec!r}")
    if not np.all(np.isfinite(values)) or values.min() < lo or values.max() > hi:
        _fail(key, f"values {values.min():g}..{values.max():g} outside the allowed range [{lo:g}, {hi:g}]")
    return np.unique(values)


def _check_keys(section, given, allowed):
    for k in given:
        if k not in allowed:
            hint = f" (units are part of the name: did you mean {_UNITLESS[k]}?)" if k in _UNITLESS else ""
            _fail(f"{section}{k}", f"unknown field{hint}; allowed: {sorted(allowed)}")


# What ``default_config_toml`` writes above each key: its meaning, unit and allowed values.
_KEY_DOCS = {
    "kind": (
        'what each case answers: "distance" (the ground roll, and with speed.rule = "aircraft" the\n'
        '# distance to the screen height, at each gross weight) or "max_weight" (the heaviest weight\n'
        "# whose distance fits each field: then give field_length_ft [ft] in [1, 1e5] instead of\n"
        '# gross_weight_lb, optionally basis = "screen" (default) or "ground_roll", and the speeds are\n'
        '# the aircraft\'s own: speed.rule = "aircraft" [, screen_height_ft])'
    ),
    "aircraft": "aircraft: bundled names ({bundled}) or paths of aircraft TOML files",
    "operation": 'operations: "takeoff" and/or "landing"',
    "gross_weight_lb": "gross weight [lb], in [1, 1e7]: a list, {{min, max, step}} or {{min, max, num}}",
    "altitude_ft": "field pressure altitude [ft], ISA, in [-2000, 36089]: a list or a range table",
    "inflation_psi": "inflation pressure of every tire [psi], in [1, 1000]: a list or a range table",
    "speed": (
        'lift-off / touchdown speed. rule = "constant_cl": V = V_ref sqrt(W / W_ref) in equivalent\n'
        "# airspeed [kt EAS] from a reference speed and weight per operation, in [1, 400] kt.\n"
        "# Or instead: speed_kt_eas = [...] (a table of speeds, crossed with every other axis).\n"
        '# Or rule = "aircraft" [, screen_height_ft = 50]: the aircraft\'s own V_LOF / V_TD (multiples of\n'
        "# its stall speed) and the distances to the screen height as extra columns\n"
        "# (screen_distance_ft, air_distance_ft, screen_time_s)."
    ),
    "soil": (
        "soils. cbr: California Bearing Ratios, in [2, 6] (Model B, viscoelastic layer from CBR);\n"
        "# bekker: named Bekker soils (Model A; `tiresoil soils` lists them). One of them may be []."
    ),
    "takeoff_answers": (
        'extra answers of each takeoff row, with speed.rule = "aircraft": "balanced_field_length"\n'
        '# (columns balanced_field_length_ft, v1_kt, bfl_status) and/or "optimal_inflation" (the best\n'
        "# inflation of every tire for the distance to the screen height: optimal_inflation_psi,\n"
        "# optimal_distance_ft, inflation_limited_by, inflation_status; the same for every inflation of\n"
        "# the axis); the status columns are codes as status, -1 on landing rows. Each costs several\n"
        "# ground rolls per case (the BFL 3 speed sweeps, the inflation 26 rolls with their slopes)."
    ),
    "run": (
        "chunk_size: cases per chunk, in [1, {max_chunk}] (part of the sweep's identity: a resume\n"
        "# needs the same value); max_cases: a sweep with more cases is refused (a mistyped range guard)."
    ),
}


def _toml_value(v) -> str:
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"


def default_config_toml() -> str:
    """``DEFAULT_SWEEP`` as a commented TOML file: every key with its unit and allowed values."""
    docs = {
        k: v.format(bundled=", ".join(sorted(bundled_aircraft_names())), max_chunk=MAX_CHUNK_SIZE)
        for k, v in _KEY_DOCS.items()
    }
    lines = [
        "# tiresoil sweep config: the Cartesian product of every axis below is run.",
        "# Written by `tiresoil sweep --write-config`; run it with `tiresoil sweep FILE --out DIR`.",
        "",
    ]
    for k, v in DEFAULT_SWEEP.items():
        if not isinstance(v, dict) or {"min", "max"} <= set(v):
            lines += [f"# {docs[k]}", f"{k} = {_toml_value(v)}", ""]
    for k, v in DEFAULT_SWEEP.items():
        if isinstance(v, dict) and not {"min", "max"} <= set(v):
            table = {**v, "max_cases": MAX_CASES} if k == "run" else v
            lines += [f"# {docs[k]}", f"[{k}]", *(f"{f} = {_toml_value(x)}" for f, x in table.items()), ""]
    example = _sweeprisk.EXAMPLE
    lines += [
        f"# {_sweeprisk.DOC}",
        "# [uncertainty]",
        *(f"# {f} = {_toml_value(x)}" for f, x in example.items()),
        "",
    ]
    return "\n".join(lines)


def load_config(config=None) -> dict:
    """Validate a sweep config (a dict, a TOML path, or None for ``DEFAULT_SWEEP``) -> normalised dict.

    Raises ``SweepConfigError`` naming the key for an unknown field, a range with
    min > max, a missing unit suffix, values out of range, or an unknown
    aircraft / soil / operation. Fields not given take ``DEFAULT_SWEEP``'s values.
    """
    raw = _read_config(config)
    cfg = _merged_with_defaults(raw)
    cfg["aircraft"] = _checked_aircraft(cfg["aircraft"])
    cfg["operation"] = _checked_operations(cfg["operation"])
    _checked_kind(cfg, raw)
    for k, (lo, hi) in _AXES.items():
        if k in cfg:
            cfg[k] = [float(v) for v in _values(k, cfg[k], lo, hi)]
    cfg["soil"] = _checked_soils(cfg["soil"])
    cfg["speed"] = _checked_speed_rule(cfg["speed"])
    if cfg["kind"] == "max_weight" and cfg["speed"]["rule"] != "aircraft":
        _fail(
            "speed.rule",
            'a max_weight sweep flies the aircraft\'s own speeds at each weight it tries: rule = "aircraft" '
            f"(the default of this kind), got {cfg['speed']['rule']!r}",
        )
    _check_run(cfg)
    cfg["takeoff_answers"] = _checked_takeoff_answers(cfg)
    uncertainty = _sweeprisk.checked(cfg, _fail)
    if uncertainty is not None:
        cfg["uncertainty"] = uncertainty
    return cfg


def _checked_takeoff_answers(cfg: dict) -> list[str]:
    value = cfg.get("takeoff_answers", [])
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        _fail("takeoff_answers", f"expected a list of names, got {value!r}")
    unknown = [v for v in value if v not in TAKEOFF_ANSWERS]
    if unknown:
        _fail("takeoff_answers", f"unknown {unknown}; allowed: {sorted(TAKEOFF_ANSWERS)}")
    if value and (cfg["kind"] != "distance" or cfg["speed"]["rule"] != "aircraft"):
        _fail(
            "takeoff_answers",
            'needs kind = "distance" and speed.rule = "aircraft" (they fly the aircraft\'s own speeds)',
        )
    if value and "takeoff" not in cfg["operation"]:
        _fail("takeoff_answers", 'needs the "takeoff" operation')
    return sorted(set(value), key=list(TAKEOFF_ANSWERS).index)


def _checked_kind(cfg: dict, raw: dict) -> None:
    """The sweep kind and its own keys (set in place): a max-weight sweep has field lengths and a
    basis, and no weight axis (the weight is its answer)."""
    kind = cfg["kind"]
    if kind not in KINDS:
        _fail("kind", f"unknown kind {kind!r}; allowed: {', '.join(map(repr, KINDS))}")
    if kind == "distance":
        for k in ("field_length_ft", "basis"):
            if k in raw:
                _fail(k, 'only a kind = "max_weight" sweep has it (the default kind is "distance")')
        return
    if "gross_weight_lb" in raw:
        _fail(
            "gross_weight_lb",
            'a kind = "max_weight" sweep has no weight axis: the weight is its answer, sought between '
            "the aircraft's min_operating_weight_lb and its maximum (give field_length_ft instead)",
        )
    if "field_length_ft" not in raw:
        _fail("field_length_ft", 'a kind = "max_weight" sweep needs the field lengths [ft] it answers for')
    del cfg["gross_weight_lb"]
    cfg["field_length_ft"] = [
        float(v) for v in _values("field_length_ft", raw["field_length_ft"], *FIELD_LENGTH_FT)
    ]
    basis = cfg.setdefault("basis", "screen")
    if basis not in BASES:
        _fail("basis", f"unknown basis {basis!r}; allowed: {', '.join(map(repr, BASES))}")


def _read_config(config) -> dict:
    """The raw config: {} for None, a copy of a dict, or a TOML file's tables."""
    if config is None:
        return {}
    if isinstance(config, dict):
        return copy.deepcopy(config)
    path = pathlib.Path(config)
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise SweepConfigError(f"sweep config: file {str(path)!r} not found") from None
    except tomllib.TOMLDecodeError as e:
        raise SweepConfigError(f"sweep config: {path}: not valid TOML: {e}") from None


def _merged_with_defaults(raw: dict) -> dict:
    """``DEFAULT_SWEEP`` updated with the raw config's known keys (a given soil table replaces the default soils)."""
    _check_keys("", raw, _TOP)
    cfg = copy.deepcopy(DEFAULT_SWEEP)
    for k in ("speed", "soil", "run"):
        if k in raw:
            if not isinstance(raw[k], dict):
                _fail(k, "must be a table")
            _check_keys(f"{k}.", raw[k], {"speed": _SPEED_KEYS, "soil": _SOIL_KEYS, "run": _RUN_KEYS}[k])
    if "soil" in raw:  # a given soil table replaces the default soils entirely
        cfg["soil"] = {"cbr": [], "bekker": []}
    if isinstance(raw.get("speed"), dict) and raw["speed"].get("rule") == "aircraft":
        cfg["speed"] = {}  # the aircraft's own speeds: none of the default rule's reference speeds apply
    if raw.get("kind") == "max_weight" and not (
        isinstance(raw.get("speed"), dict) and "rule" in raw["speed"]
    ):
        cfg["speed"] = {"rule": "aircraft"}  # the kind's speeds: the aircraft's own at each weight tried
    for k, v in raw.items():
        if isinstance(v, dict) and k in ("speed", "soil", "run"):
            cfg[k].update(v)
        else:
            cfg[k] = v
    return cfg


def _checked_aircraft(value) -> list[str]:
    """Bundled names or TOML paths, each once."""
    names = value if isinstance(value, list) else [value]
    known = set(bundled_aircraft_names())
    if not names:
        _fail("aircraft", "no aircraft: give at least one bundled name or TOML file path")
    for a in names:
        if not isinstance(a, str) or (a not in known and not pathlib.Path(a).is_file()):
            _fail("aircraft", f"unknown aircraft {a!r}; bundled: {sorted(known)} (or a TOML file path)")
    return list(dict.fromkeys(str(a) for a in names))  # a name given twice is one aircraft


def _checked_operations(value) -> list[str]:
    ops = value if isinstance(value, list) else [value]
    if not ops:
        _fail("operation", "no operation: give 'takeoff' and/or 'landing'")
    for op in ops:
        if op not in ("takeoff", "landing"):
            _fail("operation", f"unknown operation {op!r}; allowed: 'takeoff', 'landing'")
    return list(dict.fromkeys(ops))


def _checked_soils(soil: dict) -> dict:
    """CBR values (Model B, in [2, 6]) and bundled Bekker soil names (Model A); at least one soil."""
    cbr = soil.get("cbr", [])
    soil["cbr"] = [float(v) for v in _values("soil.cbr", cbr, 2.0, 6.0)] if cbr != [] else []
    bek = soil.get("bekker", [])
    bek = [bek] if isinstance(bek, str) else list(bek)
    for name in bek:
        if not isinstance(name, str) or name not in BEKKER_SOILS:
            _fail("soil.bekker", f"unknown Bekker soil {name!r}; known: {sorted(BEKKER_SOILS)}")
    soil["bekker"] = list(dict.fromkeys(bek))
    if not soil["cbr"] and not bek:
        _fail("soil", "no soil: give soil.cbr (Model B) and/or soil.bekker (Model A)")
    return soil


def _checked_speed_rule(sp: dict) -> dict:
    """A table of equivalent airspeeds, the constant-CL rule's reference speeds and weights, or the
    aircraft's own speeds (multiples of its stall speed) with the screen height."""
    if sp.get("rule") == "aircraft":
        extra = set(sp) - {"rule", "screen_height_ft"}
        if extra:
            _fail(f"speed.{min(extra)}", 'not a key of rule = "aircraft" (its keys: screen_height_ft)')
        h = sp.get("screen_height_ft", 50.0)
        if (
            isinstance(h, bool)
            or not isinstance(h, (int, float))
            or not (math.isfinite(h) and 0.0 <= h <= 200.0)
        ):
            _fail("speed.screen_height_ft", f"must be a finite number in [0, 200], got {h!r}")
        return {"rule": "aircraft", "screen_height_ft": float(h)}
    if "speed_kt_eas" in sp:
        sp["rule"] = "table"
        sp["speed_kt_eas"] = [float(v) for v in _values("speed.speed_kt_eas", sp["speed_kt_eas"], 1.0, 400.0)]
        return sp
    if sp.get("rule") != "constant_cl":
        _fail(
            "speed.rule",
            f"unknown rule {sp.get('rule')!r}; allowed: 'constant_cl', 'aircraft' (or give speed.speed_kt_eas)",
        )
    for k, (lo, hi) in (
        ("takeoff_kt_eas", (1.0, 400.0)),
        ("takeoff_weight_lb", _AXES["gross_weight_lb"]),
        ("landing_kt_eas", (1.0, 400.0)),
        ("landing_weight_lb", _AXES["gross_weight_lb"]),
    ):
        v = sp[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and lo <= v <= hi):
            _fail(f"speed.{k}", f"must be a finite number in [{lo:g}, {hi:g}], got {v!r}")
        sp[k] = float(v)
    return sp


def _check_run(cfg: dict) -> None:
    """The chunk size, and the case count against run.max_cases (set in place)."""
    size = cfg["run"]["chunk_size"]
    if isinstance(size, bool) or not isinstance(size, int) or not 1 <= size <= MAX_CHUNK_SIZE:
        _fail("run.chunk_size", f"must be an integer in [1, {MAX_CHUNK_SIZE}], got {size!r}")
    limit = cfg["run"].get("max_cases", MAX_CASES)
    if isinstance(limit, bool) or not isinstance(limit, int) or limit < 1:
        _fail("run.max_cases", f"must be a positive integer, got {limit!r}")
    cfg["run"]["max_cases"] = limit
    n = case_count(cfg)
    if n > limit:
        _fail(
            "run.max_cases",
            f"the sweep has {n:,} cases, more than the limit of {limit:,}; set "
            f"run.max_cases = {n} to run it (it is computed chunk by chunk; the result "
            "holds one row per case)",
        )


def config_hash(cfg: dict) -> str:
    """Hash of everything that changes the results (not the chunk size's effect on files: it is included)."""
    return hashlib.sha256(json.dumps(cfg, sort_keys=True).encode()).hexdigest()[:16]


def _axes(cfg: dict):
    """The product axes of the case table, in its order (the last varies fastest)."""
    soils = [("viscoelastic", f"cbr_{c:g}", c) for c in cfg["soil"]["cbr"]]
    soils += [("bekker", name, np.nan) for name in cfg["soil"]["bekker"]]
    sp = cfg["speed"]
    speeds = sp["speed_kt_eas"] if sp["rule"] == "table" else [np.nan]
    return [
        cfg["aircraft"],
        cfg["operation"],
        soils,
        cfg[_weight_axis(cfg)],
        cfg["altitude_ft"],
        cfg["inflation_psi"],
        speeds,
    ]


def _weight_axis(cfg: dict) -> str:
    """The case table's fourth axis: the gross weight, or a max-weight sweep's field length."""
    return "field_length_ft" if cfg.get("kind") == "max_weight" else "gross_weight_lb"


def case_count(cfg: dict) -> int:
    """Number of cases of a (normalised) config, without building them."""
    return math.prod(len(a) for a in _axes(cfg))


def case_rows(cfg: dict, start: int = 0, stop: int | None = None) -> pd.DataFrame:
    """Cases ``start:stop`` of the config's Cartesian product (fixed order), built from their ids alone.

    A chunk's rows come straight from its case ids (a mixed-radix decode), so a sweep never holds
    more of its case table than one chunk.
    """
    axes = _axes(cfg)
    stop = case_count(cfg) if stop is None else stop
    ids = np.arange(start, stop, dtype=np.int64)
    idx = np.unravel_index(ids, [len(a) for a in axes])
    models, names, cbrs = zip(*axes[2])
    frame = pd.DataFrame(
        {
            "case_id": ids,
            "aircraft": np.asarray(axes[0], dtype=str)[idx[0]],
            "operation": np.asarray(axes[1], dtype=str)[idx[1]],
            "soil_model": np.asarray(models, dtype=str)[idx[2]],
            "soil": np.asarray(names, dtype=str)[idx[2]],
            "cbr": np.asarray(cbrs, dtype=float)[idx[2]],
            _weight_axis(cfg): np.asarray(axes[3], float)[idx[3]],
            "altitude_ft": np.asarray(axes[4], float)[idx[4]],
            "inflation_psi": np.asarray(axes[5], float)[idx[5]],
            "speed_kt_eas": np.asarray(axes[6], float)[idx[6]],
        }
    )
    if cfg.get("kind") == "max_weight":  # the speeds follow from the weight each search tries
        return frame.drop(columns="speed_kt_eas")
    sp = cfg["speed"]
    if sp["rule"] == "constant_cl":
        take = frame["operation"].to_numpy() == "takeoff"
        v_ref = np.where(take, sp["takeoff_kt_eas"], sp["landing_kt_eas"])
        w_ref = np.where(take, sp["takeoff_weight_lb"], sp["landing_weight_lb"])
        frame["speed_kt_eas"] = v_ref * np.sqrt(frame["gross_weight_lb"].to_numpy() / w_ref)
    elif sp["rule"] == "aircraft":
        frame["speed_kt_eas"] = _aircraft_speeds_eas(frame)
    frame["speed_kt"] = np.asarray(
        ground_speed_kt(
            jnp.asarray(frame["speed_kt_eas"].to_numpy()), jnp.asarray(frame["altitude_ft"].to_numpy())
        )
    )
    return frame


def _aircraft_speeds_eas(frame: pd.DataFrame) -> np.ndarray:
    """Lift-off / touchdown EAS [kt] of each row from its aircraft's CL_max and speed ratio (spec 05)."""
    out = np.empty(len(frame))
    for name in frame["aircraft"].unique():
        ac = load_aircraft(name)
        rows = (frame["aircraft"] == name).to_numpy()
        take = frame["operation"].to_numpy()[rows] == "takeoff"
        cl = np.where(take, float(ac.cl_max_takeoff), float(ac.cl_max_landing))
        ratio = np.where(take, float(ac.liftoff_speed_ratio), float(ac.touchdown_speed_ratio))
        w = frame["gross_weight_lb"].to_numpy()[rows]
        v_s = np.sqrt(2.0 * w / (SEA_LEVEL_DENSITY_SLUG_FT3 * float(ac.wing_area_ft2) * cl)) / FT_S_PER_KNOT
        out[rows] = ratio * v_s
    return out


def output_columns(cfg: dict) -> list[str]:
    """The output columns of the config's sweep (the screen distances with speed.rule = "aircraft";
    ``MAX_WEIGHT_COLUMNS`` for a max-weight sweep)."""
    if cfg.get("kind") == "max_weight":
        return list(MAX_WEIGHT_COLUMNS)
    extra = [c for a in cfg.get("takeoff_answers", []) for c in TAKEOFF_ANSWERS[a]]
    extra += _sweeprisk.UNCERTAINTY_COLUMNS if cfg.get("uncertainty") else []
    return OUTPUT_COLUMNS + (SCREEN_COLUMNS if cfg["speed"]["rule"] == "aircraft" else []) + extra


def case_table(cfg: dict) -> pd.DataFrame:
    """The Cartesian product of the config's inputs: one row per case, in a fixed order."""
    return case_rows(cfg)


def _plan(cfg: dict, chunk_size: int):
    """Chunks [(group key, start, stop)]: contiguous case ranges within one (aircraft, operation, model) group.

    The groups follow from the product's shape (the soil axis lists the Model B soils, then the
    Model A ones). A group of n cases is cut into ceil(n / chunk_size) chunks of (nearly) equal
    size, so that padding every chunk of a group to one shape (one compile per group) wastes at
    most a case per chunk.
    """
    axes = _axes(cfg)
    inner = math.prod(len(a) for a in axes[3:])
    models = [m for m, _, _ in axes[2]]
    plan, start = [], 0
    for ac_name in axes[0]:
        for op in axes[1]:
            for model in dict.fromkeys(models):
                n = models.count(model) * inner
                pieces = -(-n // chunk_size)
                edges = start + np.round(np.linspace(0, n, pieces + 1)).astype(int)
                plan += [((ac_name, op, model), int(a), int(b)) for a, b in itertools.pairwise(edges)]
                start += n
    return plan


def run_chunk(
    aircraft,
    operation,
    model,
    chunk: pd.DataFrame,
    *,
    soil_index=None,
    tables=None,
    mesh=None,
    padded_size=None,
    screen_height_ft=None,
    basis=None,
    takeoff_answers=(),
    uncertainty=None,
    axis_tables=None,
    lower_only=False,
):
    """Ground rolls of one chunk (one group) as a dict of numpy output columns; one jitted, sharded call.

    With ``lower_only``, nothing runs: the chunk's main program (ground rolls, distances or
    max weights; not the ``takeoff_answers`` or ``uncertainty`` ones) is returned traced and
    lowered (``lower_per_device``), for ``_run_chunks`` to compile ahead.

    With ``screen_height_ft``, the distances to the screen height too (``SCREEN_COLUMNS``): the
    chunk's speeds must then be the aircraft's own (speed.rule = "aircraft"). With ``basis``
    ("screen" or "ground_roll"), the chunk is a max-weight sweep's (a field_length_ft column, no
    weights or speeds): the field-length-limited weights (``MAX_WEIGHT_COLUMNS``). ``takeoff_answers``
    (with ``screen_height_ft``): the ``TAKEOFF_ANSWERS`` columns, NaN (status "") on landing rows.
    ``uncertainty`` (the config's checked section, with ``screen_height_ft``): the
    ``UNCERTAINTY_COLUMNS`` (``_sweeprisk``; ``axis_tables``: a Model B chunk's ``CbrTables``).

    The chunk is padded to ``padded_size`` cases (a multiple of the device count), so that every
    chunk of a sweep has the same shape and compiles once.
    """
    mesh = case_mesh() if mesh is None else mesh
    n = len(chunk)
    n_dev = mesh.devices.size
    padded = -(-max(n, padded_size or 0) // n_dev) * n_dev

    def column(values, fill, dtype=float):
        v = np.asarray(values, dtype=dtype)
        return split(np.concatenate([v, np.full(padded - n, fill, dtype=dtype)]), mesh)

    if basis is not None:
        inputs = {"field_length_ft": column(chunk["field_length_ft"], 5000.0)}
    else:
        inputs = {
            "gross_weight_lb": column(chunk["gross_weight_lb"], 1e5),
            "speed_kt": column(chunk["speed_kt"], 80.0),
        }
    inputs |= {
        "altitude_ft": column(chunk["altitude_ft"], 0.0),
        "inflation_psi": column(chunk["inflation_psi"], 60.0),
        "slope_pct": column(np.zeros(n), 0.0),
    }
    ac = replicate(jax.tree_util.tree_map(lambda x: np.asarray(x, dtype=float), aircraft), mesh)
    if model == "bekker":
        names = chunk["soil"]
        presets = {name: bekker_soil(name) for name in names.unique()}
        fields = [
            names.map({k: float(getattr(v, f)) for k, v in presets.items()}).to_numpy(float)
            for f in BekkerSoil._field_names
        ]
        soil = BekkerSoil(*(column(v, v[0]) for v in fields))
        tabs = None
    else:
        soil = column(soil_index, 0, np.int32)  # each case's soil: an index into the tables
        tabs = replicate((tables.nose, tables.main), mesh)
    options = {
        "landing": operation == "landing",
        "all_main": True,
        "speed_nodes": SPEED_NODES,
        "lag_steps": LAG_STEPS,
    }
    if screen_height_ft is None:
        main, static = _ground_roll_batched, options
    else:
        inputs["screen_height_ft"] = column(np.full(n, screen_height_ft), screen_height_ft)
        if basis is not None:
            main, static = max_weight_batched, {"basis": basis, **options}
        else:
            # The distance lanes compute the same lift-off / touchdown speeds from the aircraft
            # (case_rows gave the chunk those speeds), so the ground roll columns are the screen
            # distance's roll.
            del inputs["speed_kt"]
            main, static = distance_batched, options
    if lower_only:
        return lower_per_device(main, mesh, ac, soil, inputs, tabs, **static)
    out = gather(per_device(main, mesh, ac, soil, inputs, tabs, **static))
    if screen_height_ft is None:
        return {k: getattr(out, k)[:n] for k in OUTPUT_COLUMNS}
    if basis is not None:
        cols = out._asdict() | {"limited_by": limited_by_names(out.limited_by)}
        return {k: np.asarray(cols[k])[:n] for k in MAX_WEIGHT_COLUMNS}
    landing = options["landing"]
    cols = {
        "distance_ft": out.ground_roll_ft,
        "time_s": out.ground_roll_time_s,
        "can_take_off": out.can_take_off if not landing else out.status == 0,
        "stall_speed_kt": np.full(padded, np.nan) if landing else out.roll_limit_speed_kt,
        "max_main_sinkage_in": out.max_main_sinkage_in,
        "max_soil_drag_lb": out.max_soil_drag_lb,
        "min_accel_g": out.min_accel_g,
        "marginal": out.marginal,
        "status": out.status,
        "screen_distance_ft": out.distance_ft,
        "air_distance_ft": out.air_distance_ft,
        "screen_time_s": out.time_s,
    }
    cols |= _takeoff_answers(takeoff_answers, landing, aircraft, ac, soil, inputs, tabs, column, padded)
    if uncertainty is not None:
        cols |= _sweeprisk.columns(
            uncertainty, landing, aircraft, model, chunk, axis_tables, padded, screen_height_ft
        )
    return {k: np.asarray(v)[:n] for k, v in cols.items()}


def _takeoff_answers(names, landing, aircraft, ac, soil, inputs, tabs, column, padded) -> dict:
    """The ``TAKEOFF_ANSWERS`` columns of a chunk (NaN and status "" on a landing chunk)."""
    from ..vehicle._enginefail import engine_failure_batched
    from ..vehicle._inflation import limit_names, optimal_inflation_batched, tire_inflation_range

    cols = {}
    mesh = inputs["altitude_ft"].sharding.mesh  # (the chunk's: its columns are split over it)
    if landing:
        for name in names:
            for c in TAKEOFF_ANSWERS[name]:
                if c.endswith("status"):  # -1: not computed (a landing row)
                    cols[c] = np.full(padded, -1, dtype=np.int32)
                elif c == "inflation_limited_by":
                    cols[c] = np.full(padded, "", dtype=object)
                else:
                    cols[c] = np.full(padded, np.nan)
        return cols
    if "balanced_field_length" in names:
        b = gather(
            per_device(
                engine_failure_batched,
                mesh,
                ac,
                soil,
                inputs,
                tabs,
                mode="bfl",
                all_main=True,
                speed_nodes=SPEED_NODES,
            )
        )
        cols |= {
            "balanced_field_length_ft": b.distance_ft,
            "v1_kt": b.v1_kt,
            "bfl_status": b.status,
        }
    if "optimal_inflation" in names:
        lo, hi = (float(v) for v in tire_inflation_range(aircraft, "both"))
        ranged = {
            **inputs,
            "inflation_min_psi": column(np.full(padded, lo), lo),
            "inflation_max_psi": column(np.full(padded, hi), hi),
        }
        r = gather(
            per_device(
                optimal_inflation_batched,
                mesh,
                ac,
                soil,
                ranged,
                tabs,
                objective="takeoff_distance",
                tires="both",
                basis="screen",
                all_main=True,
                speed_nodes=SPEED_NODES,
                lag_steps=LAG_STEPS,
            )
        )
        cols |= {
            "optimal_inflation_psi": r.inflation_psi,
            "optimal_distance_ft": r.objective,
            "inflation_limited_by": limit_names(r.limited_by),
            "inflation_status": r.status,
        }
    return cols


def _cbr_tables(aircraft, name, cfg, cache_dir=None, progress=None):
    """Model B force tables of one aircraft on the config's CBR soils (from the disk cache where it has
    them); a warning names each gap, and ``progress`` gets a line per soil."""
    cbr = cfg["soil"]["cbr"]
    weights = _table_weights(aircraft, cfg)
    grid = gear_grid(aircraft, gross_weight_lb=weights, inflation_psi=cfg["inflation_psi"])
    solves = sum(len(SPEED_RATIO_NODES) * len(loads) * len(p) for loads, p in grid)
    if progress is not None:
        where = f"; cache {cache_dir}" if cache_dir is not None else ""
        progress.stage(
            f"sweep: {name}: Model B force tables on {len(cbr)} soil(s), about {solves:,} contact "
            f"solves each unless cached{where}"
        )
    t0 = [time.perf_counter()]

    def on_soil(k, cached):
        now = time.perf_counter()
        if progress is not None:
            how = "read from the cache" if cached else f"computed in {now - t0[0]:.1f} s"
            progress.stage(f"sweep:   CBR {cbr[k]:g}: {how}")
        t0[0] = now

    tables, _hits = cached_gear_tables(
        aircraft,
        [soil_from_cbr(c) for c in cbr],
        gross_weight_lb=weights,
        inflation_psi=cfg["inflation_psi"],
        cache_dir=cache_dir,
        on_soil=on_soil,
    )
    for note in table_gaps(tables, cbr):
        warnings.warn(f"sweep: {name}: {note}", stacklevel=3)
    return tables


def _table_weights(aircraft, cfg: dict) -> list[float]:
    """The gross weights the Model B tables span: the config's, or a max-weight sweep's search range
    (the aircraft's min_operating_weight_lb to its heaviest maximum over the config's operations)."""
    if cfg.get("kind") != "max_weight":
        return cfg["gross_weight_lb"]
    tops = {"takeoff": aircraft.max_takeoff_weight_lb, "landing": aircraft.max_landing_weight_lb}
    return [float(aircraft.min_operating_weight_lb), max(float(tops[op]) for op in cfg["operation"])]


class _Store:
    """A sweep's output folder: its manifest (config, hash, the plan, each finished part's checksum)
    and its parts. Only process 0 opens one (``sweep``); the other processes of a distributed
    sweep write nothing."""

    def __init__(self, out, manifest):
        self.out, self.manifest = out, manifest

    @property
    def parts(self) -> dict[int, dict]:
        """The verified finished parts: chunk index -> {rows, bytes, sha256}."""
        return {int(i): r for i, r in self.manifest["parts"].items()}

    @classmethod
    def open(cls, out, cfg, inputs, digest, n_cases, plan) -> _Store:
        """Prepare ``out`` for this sweep, or resume it: a manifest of another sweep, an unreadable one,
        or parts without one are refused; parts that fail their checksum are dropped (recomputed)."""
        parts = out / "cases"
        manifest_path = out / "manifest.json"
        records = {}  # (sweep() has created the folder and locked it)
        if manifest_path.exists():
            try:
                old = json.loads(manifest_path.read_text())
                old_hash, records = old["config_hash"], {int(k): v for k, v in old.get("parts", {}).items()}
            except (OSError, ValueError, KeyError, TypeError, AttributeError):
                raise SweepOutputError(
                    f"--out {out}: manifest.json is unreadable; the folder cannot be "
                    "resumed: use another --out folder or delete it"
                ) from None
            if old_hash != digest:
                raise SweepConfigError(
                    f"sweep config: {out} holds a different sweep (hash {old_hash} != {digest}: the config, an "
                    "input file or the toolkit version changed); use another --out directory or delete it"
                )
        elif list(parts.glob("part-*.parquet")):
            raise SweepOutputError(
                f"--out {out}: holds result parts but no manifest.json; they cannot be "
                "verified: use another --out folder or delete it"
            )
        files = {i: _part_path(out, i) for i in range(len(plan))}
        records = {i: r for i, r in records.items() if i in files and _part_ok(files[i], r)}
        manifest = {
            "config": cfg,
            # what each aircraft name stood for: its file, braking model and calibrated keys
            "aircraft": {a: aircraft_provenance(a) for a in cfg["aircraft"]},
            "inputs": inputs,
            "config_hash": digest,
            "tiresoil_jax_version": __version__,
            "cases": n_cases,
            "columns": [*case_rows(cfg, 0, 0).columns, *output_columns(cfg), "version"],
            "chunks": [
                {"chunk": i, "group": list(g), "start": a, "stop": b, "file": str(files[i].relative_to(out))}
                for i, (g, a, b) in enumerate(plan)
            ],
            "parts": {str(i): r for i, r in sorted(records.items())},
        }
        store = cls(out, manifest)
        store.save()
        return store

    def save(self):
        _write_atomic(self.out / "manifest.json", lambda p: p.write_text(json.dumps(self.manifest, indent=1)))

    def write_part(self, i: int, frame: pd.DataFrame):
        """Chunk ``i``'s cases as its Parquet part, then its record in the manifest (both atomic)."""
        path = _part_path(self.out, i)
        _write_atomic(path, lambda p: frame.to_parquet(p, engine="pyarrow", index=False))
        self.manifest["parts"][str(i)] = {
            "rows": len(frame),
            "bytes": path.stat().st_size,
            "sha256": _file_sha256(path),
        }
        self.save()


class _Progress:
    """What a sweep is doing, on stderr (or ``stream``).

    On a terminal: a one-line bar with cases/s and ETA, redrawn in place. Otherwise (a log
    file, a pipe): a line per ``every_s`` seconds of chunks, and one at the end. Stages
    (force tables, resume, nothing to do) are lines of their own either way.
    """

    def __init__(self, total, done, quiet, stream=None, every_s: float = 5.0):
        self.total, self.done, self.ran = total, done, 0
        self.stream = sys.stderr if stream is None else stream
        self.on = not quiet
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.every_s, self.width = every_s, 0
        self.t0 = self.last = time.perf_counter()

    def _write(self, text):
        self.stream.write(text)
        self.stream.flush()

    def stage(self, message: str):
        """A line of its own (ends a bar drawn on a terminal first)."""
        if self.on:
            self._write(("\n" if self.tty and self.width else "") + message + "\n")
            self.width = 0

    def start_chunks(self):
        """The clock of cases/s and ETA starts here (after the force tables)."""
        self.t0 = self.last = time.perf_counter()

    def line(self) -> str:
        dt = time.perf_counter() - self.t0
        rate = self.ran / dt if dt > 0 else 0.0
        left = self.total - self.done
        eta = f"ETA {left / rate:,.0f} s" if rate > 0 and left else ("done" if not left else "ETA -")
        return f"{self.done:,}/{self.total:,} cases ({100 * self.done / max(self.total, 1):.0f} %), {rate:,.0f} cases/s, {eta}"

    def update(self, n):
        self.done += n
        self.ran += n
        if not self.on:
            return
        if self.tty:
            bar = "#" * int(30 * self.done / max(self.total, 1))
            text = f"[{bar:<30}] {self.line()}"
            # pad to the last line's width: a shorter line must not leave the end of a longer one
            self._write("\r" + text.ljust(self.width))
            self.width = len(text)
        elif time.perf_counter() - self.last >= self.every_s or self.done >= self.total:
            self.last = time.perf_counter()
            self._write(f"sweep: {self.line()}\n")

    def close(self):
        if self.on and self.tty and self.width:
            self._write("\n")
        self.width = 0


class _Lock:
    """An exclusive lock on a sweep folder (``OUT/.lock``, ``fcntl.flock``), held while the sweep runs.

    The kernel drops the lock when its process ends, however it ends, so a killed sweep never
    leaves a stale lock behind. A second sweep into a locked folder is refused with the
    holder's pid, host and start time. (flock is local to one machine: on a network file
    system shared by several hosts, give each host's sweep its own folder, or use
    ``jax.distributed`` so that only process 0 writes.)
    """

    def __init__(self, out: pathlib.Path):
        self.path = out / ".lock"
        self.fd = None

    def acquire(self) -> _Lock:
        import socket

        try:
            import fcntl
        except ImportError:  # not POSIX (Windows): no flock; say so rather than pretend
            warnings.warn(
                f"{self.path}: no file locking on this platform; run one sweep per folder", stacklevel=3
            )
            return self
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.read(fd, 512).decode(errors="replace").strip() or "another process"
            os.close(fd)
            raise SweepOutputError(
                f"--out {self.path.parent}: another sweep is running into this folder ({holder}); "
                "wait for it to finish (then run again to resume or read it), or use another --out"
            ) from None
        os.ftruncate(fd, 0)
        stamp = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime())
        os.write(fd, f"pid {os.getpid()} on {socket.gethostname()}, since {stamp}".encode())
        self.fd = fd
        return self

    def release(self):
        if self.fd is not None:
            os.close(self.fd)  # closing drops the flock
            self.fd = None


def _write_atomic(path: pathlib.Path, write):
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    write(tmp)
    os.replace(tmp, path)


def table_gaps(tables, cbr) -> list[str]:
    """What part of a sweep's Model B grid cannot be computed: one line per soil, tire and inflation.

    A failed table node is a contact solve that found no equilibrium within the table's Newton
    budget. Most are overloads (heavy loads at low inflation on soft soil); a few are isolated
    nodes at light loads above the shear-wave speed where the Newton iteration cycles between
    two contact sets (a strip at the footprint edge alternating in and out of contact), which
    the full 60-step ``rolling_contact`` solve does not resolve either. Cases whose bracketing
    cell holds such a node are OUT_OF_TABLE; this says where, before any case runs.
    """
    notes = []
    for k, c in enumerate(cbr):
        for tire, table in (("nose", tables.nose), ("main", tables.main)):
            bad = np.asarray(table.bad)[k] > 0  # (speed, load, inflation)
            if not bad.any():
                continue
            loads = np.exp(np.asarray(table.log_load_nodes)[k])
            ratios = np.asarray(table.speed_ratio_nodes)[k]
            v_s = float(np.asarray(table.shear_wave_speed_kt)[k])
            for j, p in enumerate(np.asarray(table.inflation_nodes_psi)[k]):
                sub = bad[:, :, j]
                if not sub.any():
                    continue
                first_load = loads[np.argmax(sub.any(axis=0))]
                speeds = ratios[sub.any(axis=1)] * v_s
                kind = (
                    "an isolated node: the contact solve does not converge there"
                    if sub.sum() == 1
                    else "the tire overloads on this soil, or the solve does not converge"
                )
                notes.append(
                    f"CBR {c:g}, {tire} tire at {p:g} psi: no contact equilibrium found ({kind}) at "
                    f"{int(sub.sum())} of {sub.size} grid nodes, from {first_load:,.0f} lb per tire, "
                    f"at {speeds.min():.0f}-{speeds.max():.0f} kt; the cases that need those nodes "
                    "are OUT_OF_TABLE"
                )
    return notes


def _input_fingerprint(cfg: dict) -> dict:
    """SHA-256 of every input file a sweep reads (each aircraft's TOML), keyed by the config's name for it.

    Part of the sweep's hash: editing an aircraft file and resuming would otherwise mix two aircraft.
    """
    from ..vehicle._aircraft import _data_dir

    out = {}
    for name in cfg["aircraft"]:
        path = pathlib.Path(name)
        path = path if path.suffix else _data_dir() / f"{name}.toml"
        out[name] = hashlib.sha256(path.read_bytes()).hexdigest()
    return out


def _part_path(out: pathlib.Path, chunk: int) -> pathlib.Path:
    """Where chunk ``chunk`` of a sweep in folder ``out`` is written."""
    return out / "cases" / f"part-{chunk:05d}.parquet"


def _file_sha256(path: pathlib.Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _part_ok(path: pathlib.Path, record: dict | None) -> bool:
    """A finished part is trusted only if the manifest recorded it and its size, checksum and rows agree."""
    if record is None or not path.is_file():
        return False
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        if path.stat().st_size != record["bytes"] or _file_sha256(path) != record["sha256"]:
            return False
        return pq.ParquetFile(path).metadata.num_rows == record["rows"]
    except (OSError, KeyError, ValueError, TypeError, pa.ArrowException):
        return False


def _prepare_out_dir(out: pathlib.Path) -> None:
    """Create the output folder, or a one-line SweepOutputError saying why it cannot be used."""
    if out.exists() and not out.is_dir():
        raise SweepOutputError(f"--out {out}: exists and is not a folder")
    try:
        (out / "cases").mkdir(parents=True, exist_ok=True)
        probe = out / f".write-test-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as err:
        raise SweepOutputError(f"--out {out}: cannot write there ({err.strerror or err})") from None


def sweep(
    config=None,
    out_dir=None,
    *,
    quiet: bool = True,
    max_chunks: int | None = None,
    collect: bool = True,
    table_cache=None,
) -> pd.DataFrame | None:
    """Run a sweep; returns one row per case: its inputs, outputs, status and the toolkit version.

    Args:
        config: dict, TOML path, or None (``DEFAULT_SWEEP``); see ``load_config``.
        out_dir: with a directory, every finished chunk is written to
            ``out_dir/cases/part-NNNNN.parquet`` and a re-run resumes; None keeps
            everything in memory. The folder is locked while the sweep runs: a
            second sweep into it raises ``SweepOutputError``.
        quiet: no progress on stderr (a bar on a terminal, a line every 5 s otherwise).
        max_chunks: stop after computing this many chunks (testing, staged runs); >= 0.
        collect: False (with ``out_dir``) returns None instead of the cases as one frame:
            each chunk is written and dropped, so memory stays flat in the case count
            (``summarize_sweep`` and ``plot_sweep`` take the folder and stream its parts).
        table_cache: a folder for the Model B force tables (``_tablecache``): tables found
            there are read, not computed; None computes them (the CLI passes
            ``$TIRESOIL_JAX_TABLE_CACHE_DIR`` or ``~/.cache/tiresoil_jax/tables``).
    Columns carry units: distance_ft, time_s, max_main_sinkage_in, max_soil_drag_lb, min_accel_g, ...
    Rows whose status is not 0 have NaN outputs and False flags (``status_message`` says why);
    ``marginal`` marks OK rows whose smallest acceleration is below ``MARGINAL_ACCEL_G`` of g.

    Resume trusts nothing it cannot check: the hash covers the config, the content of every
    input file and the toolkit version; the manifest records each finished part's rows, size
    and SHA-256, and a part that disagrees (truncated, edited, missing from the manifest) is
    recomputed. A folder with parts but no readable manifest is refused.
    """
    if max_chunks is not None and (
        isinstance(max_chunks, bool) or not isinstance(max_chunks, int) or max_chunks < 0
    ):
        raise SweepConfigError(f"max_chunks = {max_chunks!r} must be an integer >= 0")
    if not collect and out_dir is None:
        raise SweepConfigError("collect = False needs out_dir: the cases must go somewhere")
    cfg = load_config(config)
    inputs = _input_fingerprint(cfg)
    digest = config_hash({"config": cfg, "inputs": inputs, "version": __version__})
    n_cases = case_count(cfg)
    plan = _plan(cfg, cfg["run"]["chunk_size"])
    # Several processes (jax.distributed): every process computes every chunk's shard of cases;
    # process 0 alone locks and writes the folder and decides which chunks are left to do.
    writer = jax.process_index() == 0
    lock = store = failure = None
    todo = list(range(len(plan)))
    try:
        if out_dir is not None and writer:
            try:
                _prepare_out_dir(pathlib.Path(out_dir))
                lock = _Lock(pathlib.Path(out_dir)).acquire()
                store = _Store.open(pathlib.Path(out_dir), cfg, inputs, digest, n_cases, plan)
                todo = [i for i in todo if i not in store.parts]
            except (SweepOutputError, SweepConfigError) as err:
                failure = err
        todo = _agree_with_process_0(todo, len(plan), failure)
        done_cases = n_cases - sum(plan[i][2] - plan[i][1] for i in todo)
        progress = _Progress(n_cases, done_cases, quiet or not writer)
        if not todo:
            progress.stage(f"sweep: all {n_cases:,} cases are already in {out_dir}: nothing to compute")
        elif done_cases:
            progress.stage(f"sweep: resuming: {done_cases:,} of {n_cases:,} cases already in {out_dir}")
        # with a folder, every process drops its chunks once computed: process 0 has written them
        keep = out_dir is None
        results = _run_chunks(cfg, plan, todo, store, progress, max_chunks, table_cache, keep)
        progress.close()
    finally:
        if lock is not None:
            lock.release()
    if jax.process_count() > 1 and out_dir is not None:
        from jax.experimental import multihost_utils

        multihost_utils.sync_global_devices("tiresoil sweep written")  # the folder is complete for all
    if not collect:
        return None
    if store is not None:
        # Every recorded part was verified at the start of this run or written by it: no second checksum pass.
        return _read_parts(store.out, store.parts)
    if out_dir is not None:  # another process than 0: the folder process 0 wrote
        return read_sweep(out_dir)
    return (
        pd.concat([results[i] for i in sorted(results)], ignore_index=True)
        if results
        else case_rows(cfg, 0, 0)
    )


def _agree_with_process_0(todo: list[int], n_chunks: int, failure: Exception | None) -> list[int]:
    """Process 0's list of chunks to do, on every process (one process: ``todo``, or ``failure`` raised).

    The processes of a distributed sweep must run the same chunks in the same order (each chunk
    is one collective program); a failure of process 0 to open the folder stops them all.
    """
    if jax.process_count() == 1:
        if failure is not None:
            raise failure
        return todo
    from jax.experimental import multihost_utils

    mask = np.zeros(n_chunks + 1, dtype=np.int32)
    mask[todo] = 1
    mask[-1] = failure is not None
    mask = np.asarray(multihost_utils.broadcast_one_to_all(mask))
    if mask[-1]:
        if failure is not None:
            raise failure
        raise SweepOutputError("process 0 could not use the output folder (its error says why)")
    return [int(i) for i in np.flatnonzero(mask[:-1])]


def _run_chunks(cfg, plan, todo, store, progress, max_chunks, table_cache, keep) -> dict[int, pd.DataFrame]:
    """Compute the chunks ``todo`` of ``plan`` (at most ``max_chunks``): into the store (if any), and
    returned by chunk index if ``keep``.

    Each group's program is compiled ahead, in a thread, from its first chunk (Model A groups at
    once, Model B groups once their aircraft's force tables exist), and its first chunk waits for
    that compile. Why: XLA:CPU compiles one program on one core (with the elemental emitters the
    package selects) and releases the GIL, so the compiles of a cold sweep run beside the table
    builds, the other compiles and the chunks instead of one after the other with a core idle.
    """
    mesh = case_mesh()
    aircraft = {name: load_aircraft(name) for name in cfg["aircraft"]}
    cbr = cfg["soil"]["cbr"]
    padded = {}  # one padded chunk shape per group
    for g, a, b in plan:
        padded[g] = max(padded.get(g, 0), b - a)
    tables = {}
    uncertainty = cfg.get("uncertainty")
    axis_tables = {}  # [uncertainty]: per aircraft, one CbrTables for every CBR soil
    todo = list(todo) if max_chunks is None else list(todo)[:max_chunks]

    def chunk_call(i, lower_only=False):
        """run_chunk for chunk i (its Model B tables built first where it needs them)."""
        (ac_name, op, model), a, b = plan[i]
        chunk = case_rows(cfg, a, b)
        index = None
        if model == "viscoelastic":
            if ac_name not in tables:
                tables[ac_name] = _cbr_tables(aircraft[ac_name], ac_name, cfg, table_cache, progress)
            index = np.searchsorted(np.asarray(cbr), chunk["cbr"].to_numpy())
            if not lower_only and uncertainty is not None and op == "takeoff" and ac_name not in axis_tables:
                progress.stage(f"sweep: {ac_name}: Model B force tables along the CBR axis ([uncertainty])")
                axis_tables[ac_name] = _sweeprisk.axis_tables(
                    aircraft[ac_name],
                    uncertainty,
                    cbr,
                    _table_weights(aircraft[ac_name], cfg),
                    cfg["inflation_psi"],
                    table_cache,
                )
        cols = run_chunk(
            aircraft[ac_name],
            op,
            model,
            chunk,
            soil_index=index,
            tables=tables.get(ac_name),
            mesh=mesh,
            padded_size=padded[plan[i][0]],
            screen_height_ft=cfg["speed"].get("screen_height_ft")
            if cfg["speed"]["rule"] == "aircraft"
            else None,
            basis=cfg.get("basis"),
            takeoff_answers=tuple(cfg.get("takeoff_answers", ())),
            uncertainty=uncertainty,
            axis_tables=axis_tables.get(ac_name),
            lower_only=lower_only,
        )
        return chunk, cols

    firsts = {}  # group -> its first chunk to do
    for i in todo:
        firsts.setdefault(plan[i][0], i)
    compiles = concurrent.futures.ThreadPoolExecutor(max(1, min(len(firsts), os.cpu_count() or 1)))
    ahead = {}  # group -> its program's compile
    try:
        # Model A first: its programs compile while the Model B tables are built.
        for g in sorted(firsts, key=lambda g: g[2] == "viscoelastic"):
            ahead[g] = compiles.submit(chunk_call(firsts[g], lower_only=True)[1].compile)
        results = {}
        started, group = False, None
        for i in todo:
            (ac_name, op, model), a, b = plan[i]
            if plan[i][0] != group:  # a new group: a new program (compiled ahead, or read from the cache)
                group = plan[i][0]
                mine = [j for j in todo if plan[j][0] == group]
                n = sum(plan[j][2] - plan[j][1] for j in mine)
                label = "Model B (CBR)" if model == "viscoelastic" else "Model A (Bekker)"
                progress.stage(f"sweep: {ac_name}, {op}, {label} soils: {n:,} cases in {len(mine)} chunk(s)")
                if group in ahead:
                    ahead.pop(group).result()
            if not started:
                progress.start_chunks()
                started = True
            chunk, cols = chunk_call(i)
            frame = chunk.assign(**cols, version=__version__)
            if store is not None:
                store.write_part(i, frame)
            if keep:
                results[i] = frame
            progress.update(b - a)
        return results
    finally:
        compiles.shutdown(wait=True, cancel_futures=True)


def read_sweep(out_dir) -> pd.DataFrame:
    """The verified, finished chunks of a sweep directory as one DataFrame, ordered by case_id.

    Only parts that the manifest records, with matching size and checksum, are read; a
    recorded part that does not match is left out with a warning naming it (a re-run of the
    sweep recomputes it). A folder without a readable manifest raises ``SweepOutputError``.
    """
    frames = [pd.read_parquet(p, engine="pyarrow") for p in _verified_parts(pathlib.Path(out_dir))]
    if not frames:
        return pd.DataFrame()
    return pd.concat(frames, ignore_index=True).sort_values("case_id", ignore_index=True)


def _read_parts(out: pathlib.Path, records: dict) -> pd.DataFrame:
    """The parts of ``records`` (chunk -> manifest record, already verified) as one frame."""
    frames = [pd.read_parquet(_part_path(out, i), engine="pyarrow") for i in sorted(records)]
    if not frames:
        return pd.DataFrame()
    return pd.concat(frames, ignore_index=True).sort_values("case_id", ignore_index=True)


_SUMMARY_COLUMNS = ["case_id", "operation", "soil", "status", "can_take_off", "marginal", "distance_ft"]
_MAX_WEIGHT_SUMMARY_COLUMNS = [
    "case_id",
    "operation",
    "soil",
    "status",
    "fits",
    "limited_by",
    "gross_weight_lb",
]
# Log-spaced distance bins of a streamed median: 1 ft to 1e7 ft, 2.3e-4 relative width.
_MEDIAN_BINS = np.linspace(0.0, 7.0, 70_001)


def _is_max_weight(frame: pd.DataFrame) -> bool:
    return "limited_by" in frame.columns


def _outcome_counts(frame: pd.DataFrame) -> pd.DataFrame:
    """Per (operation, soil): case counts by outcome (int64, additive over parts of a sweep).

    A max-weight sweep's outcomes: a weight fits (and what limits it), or nothing fits."""
    from .._core.status import Status

    f = frame.assign(_ok=frame["status"] == 0)
    for code in (Status.OVERLOAD, Status.NOT_CONVERGED, Status.OUT_OF_TABLE, Status.INVALID_INPUT):
        f[f"_{code.name.lower()}"] = f["status"] == int(code)
    not_ok = {
        "overload": ("_overload", "sum"),
        "out_of_table": ("_out_of_table", "sum"),
        "not_converged": ("_not_converged", "sum"),
        "invalid": ("_invalid_input", "sum"),
    }
    if _is_max_weight(f):
        fits = f["_ok"] & f["fits"].astype(bool)
        limits = {c.name.lower(): fits & (f["limited_by"] == c.name.lower()) for c in LimitedBy}
        f = f.assign(_fits=fits, _none=f["_ok"] & ~fits, **{f"_{k}": v for k, v in limits.items()})
        groups = f.groupby(["operation", "soil"], sort=False)
        return groups.agg(
            cases=("case_id", "size"),
            ok=("_ok", "sum"),
            fits=("_fits", "sum"),
            **{f"by_{k}": (f"_{k}", "sum") for k in limits},
            nothing_fits=("_none", "sum"),
            **not_ok,
        )
    take = f["operation"] == "takeoff"
    f = f.assign(
        _takes_off=f["_ok"] & take & f["can_take_off"],
        _grounded=f["_ok"] & take & ~f["can_take_off"],
        _marginal=f["_ok"] & f["marginal"].astype(bool),
    )
    groups = f.groupby(["operation", "soil"], sort=False)
    return groups.agg(
        cases=("case_id", "size"),
        ok=("_ok", "sum"),
        takes_off=("_takes_off", "sum"),
        cannot_take_off=("_grounded", "sum"),
        marginal=("_marginal", "sum"),
        **not_ok,
    )


def _ok_values(frame: pd.DataFrame) -> pd.Series:
    """The summarised value of the OK rows: the distance, or a max-weight sweep's weight where one fits."""
    if _is_max_weight(frame):
        keep = (frame["status"] == 0) & frame["fits"].astype(bool)
        return frame.loc[keep, "gross_weight_lb"]
    keep = (frame["status"] == 0) & np.isfinite(frame["distance_ft"])
    return frame.loc[keep, "distance_ft"]


def _median_name(columns) -> str:
    return "median_max_weight_lb" if "limited_by" in columns else "median_ok_ft"


def _finish_summary(counts: pd.DataFrame, medians, name: str) -> pd.DataFrame:
    out = counts.astype("Int64")
    # not a landing's question: a landing always stops
    takeoff_only = [c for c in ("takes_off", "cannot_take_off", "by_cannot_take_off") if c in out.columns]
    landing = out.index.get_level_values("operation") == "landing"
    out.loc[landing, takeoff_only] = pd.NA
    out[name] = medians
    return out


def summarize_sweep(frame) -> pd.DataFrame:
    """Per (operation, soil): case counts by outcome and the median distance of the OK rows.

    ``frame``: a sweep's cases, or its output folder. A folder is read one verified part
    at a time (the columns the summary needs only), so memory stays flat in the case
    count; its medians come from log-spaced histograms, to 2.3e-4 relative (those of a
    frame are exact).

    Not-OK rows (any status but 0) are their own columns, never counted as "does not take off";
    ``marginal`` counts OK rows whose smallest acceleration is below ``MARGINAL_ACCEL_G`` of g.

    A max-weight sweep's summary counts the cases where a weight fits, by what limits it
    (``by_field_length``, ``by_max_weight``, ``by_cannot_take_off``, ``by_tire``), those where
    nothing fits, and the median maximum weight of the fitting cases (``median_max_weight_lb``).
    """
    if not isinstance(frame, pd.DataFrame):
        return _summarize_dir(pathlib.Path(frame))
    values = _ok_values(frame)
    medians = values.groupby([frame["operation"], frame["soil"]], sort=False).median()
    return _finish_summary(_outcome_counts(frame), medians, _median_name(frame.columns))


def _read_manifest(out: pathlib.Path) -> dict:
    """A finished or running sweep's manifest.json (a SweepOutputError naming the folder if unreadable)."""
    try:
        manifest = json.loads((out / "manifest.json").read_text())
    except (OSError, ValueError) as err:
        raise SweepOutputError(f"{out}: no readable manifest.json ({err})") from None
    if not isinstance(manifest, dict) or not isinstance(manifest.get("parts", {}), dict):
        raise SweepOutputError(f"{out}: manifest.json is not a sweep manifest")
    return manifest


def _verified_parts(out: pathlib.Path):
    """The path of each finished part that checks out against its manifest record, in chunk order."""
    records = _read_manifest(out).get("parts", {})
    for i in sorted(int(k) for k in records):
        path = _part_path(out, i)
        if _part_ok(path, records[str(i)]):
            yield path
        else:  # a summary that silently lost a part would read as a complete one
            warnings.warn(
                f"{path}: does not match its manifest record (size, rows or SHA-256); left out "
                "(a re-run of the sweep recomputes it)",
                stacklevel=3,
            )


def _summarize_dir(out: pathlib.Path) -> pd.DataFrame:
    columns = _MAX_WEIGHT_SUMMARY_COLUMNS if _folder_kind(out) == "max_weight" else _SUMMARY_COLUMNS
    counts, hists = [], {}
    for path in _verified_parts(out):
        part = pd.read_parquet(path, engine="pyarrow", columns=columns)
        counts.append(_outcome_counts(part))
        values = _ok_values(part)
        for key, g in values.groupby([part["operation"], part["soil"]], sort=False):
            h, _ = np.histogram(np.clip(np.log10(np.maximum(g.to_numpy(), 1.0)), 0.0, 7.0), _MEDIAN_BINS)
            hists[key] = hists.get(key, 0) + h
    name = _median_name(columns)
    if not counts:
        return _finish_summary(_outcome_counts(pd.DataFrame(columns=columns)), np.nan, name)
    total = pd.concat(counts).groupby(level=["operation", "soil"], sort=False).sum()
    medians = pd.Series(np.nan, index=total.index)
    for key, h in hists.items():
        cum, n = np.cumsum(h), int(h.sum())
        # the bins holding the two middle cases (one case if n is odd), averaged as pandas does
        j = np.searchsorted(cum, [(n - 1) // 2 + 1, n // 2 + 1])
        medians[key] = float(np.mean(10.0 ** (0.5 * (_MEDIAN_BINS[j] + _MEDIAN_BINS[j + 1]))))
    return _finish_summary(total, medians, name)


def _folder_kind(out: pathlib.Path) -> str:
    """The kind of the sweep whose folder is ``out`` (its manifest's config)."""
    config = _read_manifest(out).get("config")
    return config.get("kind", "distance") if isinstance(config, dict) else "distance"


def _lowest_altitude_slice(out: pathlib.Path) -> pd.DataFrame:
    """The plotted rows of a sweep folder (its lowest altitude), read part by part with a filter."""
    cols = ["operation", "soil", "altitude_ft", "inflation_psi", "status"]
    if _folder_kind(out) == "max_weight":
        cols += ["field_length_ft", "gross_weight_lb", "fits", "limited_by"]
    else:
        cols += ["gross_weight_lb", "distance_ft", "can_take_off", "marginal"]
    try:
        alt = min(_read_manifest(out)["config"]["altitude_ft"])
    except (KeyError, TypeError, ValueError) as err:
        raise SweepOutputError(f"{out}: manifest.json has no config altitudes ({err})") from None
    frames = [
        pd.read_parquet(p, engine="pyarrow", columns=cols, filters=[("altitude_ft", "==", alt)])
        for p in _verified_parts(out)
    ]
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=cols)


def soil_label(soil: str) -> str:
    """A sweep's soil name as a chart says it: "CBR 2 (Model B)", "paper_sand (Model A)"."""
    if soil.startswith("cbr_"):
        return f"CBR {soil[4:]} (Model B)"
    return f"{soil} (Model A)"


def plot_sweep(frame, out_dir) -> list[pathlib.Path]:
    """PNGs of a sweep next to its data: ground roll vs weight per soil, and the takeoff-feasibility carpet.

    ``frame``: the sweep's cases, or its output folder (then only the plotted slice, the
    lowest altitude, is read, part by part).
    """
    if not isinstance(frame, pd.DataFrame):
        frame = _lowest_altitude_slice(pathlib.Path(frame))
    from ..plots import subplots

    out = pathlib.Path(out_dir)
    written = []
    if frame.empty:
        return written
    if _is_max_weight(frame):
        return [_plot_max_weight(frame, out)]
    # the reference slice: lowest altitude, the inflation nearest 70 psi
    alt = frame["altitude_ft"].min()
    p_ref = frame["inflation_psi"].iloc[(frame["inflation_psi"] - 70.0).abs().argmin()]
    ref = frame[(frame["altitude_ft"] == alt) & (frame["inflation_psi"] == p_ref)]
    fig, axes = subplots(1, 2, figsize=(11, 4.2), sharex=True)
    for ax, op in zip(axes, ("takeoff", "landing")):
        sub = ref[ref["operation"] == op]
        for soil, g in sub.groupby("soil", sort=False):
            d = g["distance_ft"].where(np.isfinite(g["distance_ft"]))
            ax.plot(g["gross_weight_lb"] / 1000, d, marker=".", label=soil_label(soil))
        ax.set(
            title=f"{op}, {alt:g} ft, {p_ref:g} psi",
            xlabel="gross weight [1000 lb]",
            ylabel="ground roll [ft]",
        )
        if op == "takeoff":  # near-marginal takeoffs (a(V) close to 0) run off any linear scale
            ax.set_yscale("log")
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    path = out / "ground_roll_vs_weight.png"
    fig.savefig(path, dpi=110)
    written.append(path)
    take = frame[(frame["operation"] == "takeoff") & (frame["altitude_ft"] == alt)]
    if not take.empty:
        # One colour per outcome, a non-OK row is never "does not take off": the cell shows the
        # worst outcome over its inflations (not computed > cannot > marginal > takes off).
        ok = take["status"] == 0
        outcome = np.select([~ok, ~take["can_take_off"], take["marginal"].astype(bool)], [3, 2, 1], 0)
        carpet = take.assign(outcome=outcome).groupby(["soil", "gross_weight_lb"], sort=False)["outcome"]
        carpet = carpet.max().unstack()
        from matplotlib.colors import BoundaryNorm, ListedColormap

        cmap = ListedColormap(["#1a9850", "#fee08b", "#d73027", "#9e9e9e"])
        fig, ax = subplots(figsize=(8, 3.6))
        im = ax.imshow(
            carpet.to_numpy(float),
            aspect="auto",
            cmap=cmap,
            norm=BoundaryNorm([-0.5, 0.5, 1.5, 2.5, 3.5], 4),
            origin="lower",
            extent=(carpet.columns.min() / 1000, carpet.columns.max() / 1000, -0.5, len(carpet) - 0.5),
        )
        ax.set_yticks(range(len(carpet)), [soil_label(x) for x in carpet.index])
        ax.set(
            title=f"takeoff outcome (worst over the inflations), {alt:g} ft", xlabel="gross weight [1000 lb]"
        )
        bar = fig.colorbar(im, ax=ax, ticks=[0, 1, 2, 3])
        bar.ax.set_yticklabels(["takes off", "marginal", "cannot take off", "not computed"])
        fig.tight_layout()
        path = out / "takeoff_feasibility.png"
        fig.savefig(path, dpi=110)
        written.append(path)
    return written


def _plot_max_weight(frame: pd.DataFrame, out: pathlib.Path) -> pathlib.Path:
    """A max-weight sweep's chart: the field-length-limited weight vs field length, one curve per soil
    (lowest altitude, the inflation nearest 70 psi); x on the axis where nothing fits."""
    from ..plots import subplots

    alt = frame["altitude_ft"].min()
    p_ref = frame["inflation_psi"].iloc[(frame["inflation_psi"] - 70.0).abs().argmin()]
    ref = frame[(frame["altitude_ft"] == alt) & (frame["inflation_psi"] == p_ref)]
    ops = [op for op in ("takeoff", "landing") if (ref["operation"] == op).any()]
    fig, axes = subplots(1, len(ops), figsize=(5.5 * len(ops), 4.2), squeeze=False)
    for ax, op in zip(axes[0], ops):
        sub = ref[ref["operation"] == op].sort_values("field_length_ft")
        for i, (soil, g) in enumerate(sub.groupby("soil", sort=False)):
            fit = (g["status"] == 0) & g["fits"].astype(bool)
            ax.plot(
                g["field_length_ft"][fit],
                g["gross_weight_lb"][fit] / 1000,
                marker=".",
                color=f"C{i}",
                label=soil_label(soil),
            )
            none = (g["status"] == 0) & ~g["fits"].astype(bool)
            if none.any():
                ax.plot(
                    g["field_length_ft"][none], np.zeros(int(none.sum())), "x", color=f"C{i}", clip_on=False
                )
        ax.set(
            title=f"max {op} weight, {alt:g} ft, {p_ref:g} psi (x: nothing fits)",
            xlabel="available field length [ft]",
            ylabel=f"maximum {op} weight [1000 lb]",
        )
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    path = out / "max_weight_vs_field_length.png"
    fig.savefig(path, dpi=110)
    return path

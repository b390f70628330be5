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

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from ._aircraft import bundled_aircraft_names, load_aircraft
from ._groundroll import LAG_STEPS, SPEED_NODES, _ground_roll_batched
from ._presets import BEKKER_SOILS, bekker_soil
from ._sharding import case_mesh, gather, replicate, split
from ._soiltable import gear_tables
from ._strength import soil_from_cbr
from ._version import __version__

#: The bundled default sweep (``tiresoil sweep`` without a config): 59,892 cases.
DEFAULT_SWEEP = {
    "aircraft": ["c130e_reference"],
    "operation": ["takeoff", "landing"],
    "gross_weight_lb": {"min": 100000.0, "max": 155000.0, "step": 2500.0},
    "altitude_ft": {"min": 0.0, "max": 6000.0, "step": 200.0},
    "inflation_psi": {"min": 40.0, "max": 100.0, "step": 10.0},
    # lift-off / touchdown equivalent airspeed from the weight at constant lift coefficient
    "speed": {"rule": "constant_cl", "takeoff_kt_eas": 102.0, "takeoff_weight_lb": 135000.0,
              "landing_kt_eas": 108.0, "landing_weight_lb": 136000.0},
    "soil": {"cbr": [2.0, 3.0, 4.0, 5.0, 6.0], "bekker": ["paper_sand"]},
    "run": {"chunk_size": 1024},  # small batches: fewer vmapped lanes wait on the slowest case
}

_AXES = {"gross_weight_lb": (1.0, 1e7), "altitude_ft": (-2000.0, 36089.0), "inflation_psi": (1.0, 1000.0)}
_TOP = {"aircraft", "operation", "speed", "soil", "run", *_AXES}
_UNITLESS = {"gross_weight": "gross_weight_lb", "weight": "gross_weight_lb", "altitude": "altitude_ft",
             "inflation": "inflation_psi", "pressure": "inflation_psi", "weight_lb": "gross_weight_lb",
             "speed_kt": "speed (table: rule, or speed_kt_eas)"}
_SPEED_KEYS = {"rule", "takeoff_kt_eas", "takeoff_weight_lb", "landing_kt_eas", "landing_weight_lb", "speed_kt_eas"}
_SOIL_KEYS = {"cbr", "bekker"}
_RUN_KEYS = {"chunk_size"}
OUTPUT_COLUMNS = ["distance_ft", "time_s", "can_take_off", "stall_speed_kt", "max_main_sinkage_in",
                  "max_soil_drag_lb", "status"]


class SweepConfigError(ValueError):
    """A bad sweep config (the message names the key)."""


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
            values = np.linspace(a, b, int(spec.get("num", 2)))
    elif isinstance(spec, list) and spec:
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


def load_config(config=None) -> dict:
    """Validate a sweep config (a dict, a TOML path, or None for ``DEFAULT_SWEEP``) -> normalised dict.

    Raises ``SweepConfigError`` naming the key for an unknown field, a range with
    min > max, a missing unit suffix, values out of range, or an unknown
    aircraft / soil / operation. Fields not given take ``DEFAULT_SWEEP``'s values.
    """
    if config is None:
        raw = {}
    elif isinstance(config, dict):
        raw = copy.deepcopy(config)
    else:
        path = pathlib.Path(config)
        try:
            raw = tomllib.loads(path.read_text())
        except FileNotFoundError:
            raise SweepConfigError(f"sweep config: file {str(path)!r} not found") from None
        except tomllib.TOMLDecodeError as e:
            raise SweepConfigError(f"sweep config: {path}: not valid TOML: {e}") from None
    _check_keys("", raw, _TOP)
    cfg = copy.deepcopy(DEFAULT_SWEEP)
    for k in ("speed", "soil", "run"):
        if k in raw:
            if not isinstance(raw[k], dict):
                _fail(k, "must be a table")
            _check_keys(f"{k}.", raw[k], {"speed": _SPEED_KEYS, "soil": _SOIL_KEYS, "run": _RUN_KEYS}[k])
    if "soil" in raw:  # a given soil table replaces the default soils entirely
        cfg["soil"] = {"cbr": [], "bekker": []}
    for k, v in raw.items():
        if isinstance(v, dict) and k in ("speed", "soil", "run"):
            cfg[k].update(v)
        else:
            cfg[k] = v
    names = cfg["aircraft"] if isinstance(cfg["aircraft"], list) else [cfg["aircraft"]]
    known = set(bundled_aircraft_names())
    for a in names:
        if a not in known and not pathlib.Path(str(a)).is_file():
            _fail("aircraft", f"unknown aircraft {a!r}; bundled: {sorted(known)} (or a TOML file path)")
    cfg["aircraft"] = [str(a) for a in names]
    ops = cfg["operation"] if isinstance(cfg["operation"], list) else [cfg["operation"]]
    for op in ops:
        if op not in ("takeoff", "landing"):
            _fail("operation", f"unknown operation {op!r}; allowed: 'takeoff', 'landing'")
    cfg["operation"] = list(dict.fromkeys(ops))
    for k, (lo, hi) in _AXES.items():
        cfg[k] = [float(v) for v in _values(k, cfg[k], lo, hi)]
    cbr = cfg["soil"].get("cbr", [])
    cfg["soil"]["cbr"] = [float(v) for v in _values("soil.cbr", cbr, 2.0, 6.0)] if cbr != [] else []
    bek = cfg["soil"].get("bekker", [])
    bek = [bek] if isinstance(bek, str) else list(bek)
    for name in bek:
        if name not in BEKKER_SOILS:
            _fail("soil.bekker", f"unknown Bekker soil {name!r}; known: {sorted(BEKKER_SOILS)}")
    cfg["soil"]["bekker"] = bek
    if not cfg["soil"]["cbr"] and not bek:
        _fail("soil", "no soil: give soil.cbr (Model B) and/or soil.bekker (Model A)")
    sp = cfg["speed"]
    if "speed_kt_eas" in sp:
        sp["rule"] = "table"
        sp["speed_kt_eas"] = [float(v) for v in _values("speed.speed_kt_eas", sp["speed_kt_eas"], 1.0, 400.0)]
    elif sp.get("rule") != "constant_cl":
        _fail("speed.rule", f"unknown rule {sp.get('rule')!r}; allowed: 'constant_cl' (or give speed.speed_kt_eas)")
    else:
        for k in ("takeoff_kt_eas", "takeoff_weight_lb", "landing_kt_eas", "landing_weight_lb"):
            if not float(sp[k]) > 0:
                _fail(f"speed.{k}", f"must be > 0, got {sp[k]!r}")
    size = cfg["run"]["chunk_size"]
    if not isinstance(size, int) or size < 1:
        _fail("run.chunk_size", f"must be a positive integer, got {size!r}")
    return cfg


def config_hash(cfg: dict) -> str:
    """Hash of everything that changes the results (not the chunk size's effect on files: it is included)."""
    return hashlib.sha256(json.dumps(cfg, sort_keys=True).encode()).hexdigest()[:16]


def _sigma(alt_ft):
    from ._atmosphere import isa

    return np.asarray(isa(jnp.asarray(alt_ft)).density_ratio)


def case_table(cfg: dict) -> pd.DataFrame:
    """The Cartesian product of the config's inputs: one row per case, in a fixed order."""
    soils = [("viscoelastic", f"cbr_{c:g}", c) for c in cfg["soil"]["cbr"]]
    soils += [("bekker", name, np.nan) for name in cfg["soil"]["bekker"]]
    sp = cfg["speed"]
    speeds = sp["speed_kt_eas"] if sp["rule"] == "table" else [np.nan]
    rows = itertools.product(cfg["aircraft"], cfg["operation"], soils, cfg["gross_weight_lb"], cfg["altitude_ft"],
                             cfg["inflation_psi"], speeds)
    frame = pd.DataFrame(
        [(a, op, m, s, c, w, h, p, v) for a, op, (m, s, c), w, h, p, v in rows],
        columns=["aircraft", "operation", "soil_model", "soil", "cbr", "gross_weight_lb", "altitude_ft",
                 "inflation_psi", "speed_kt_eas"],
    )
    if sp["rule"] == "constant_cl":
        take = frame["operation"] == "takeoff"
        v_ref = np.where(take, sp["takeoff_kt_eas"], sp["landing_kt_eas"])
        w_ref = np.where(take, sp["takeoff_weight_lb"], sp["landing_weight_lb"])
        frame["speed_kt_eas"] = v_ref * np.sqrt(frame["gross_weight_lb"].to_numpy() / w_ref)
    frame["speed_kt"] = frame["speed_kt_eas"] / np.sqrt(_sigma(frame["altitude_ft"].to_numpy()))
    frame.insert(0, "case_id", np.arange(len(frame), dtype=np.int64))
    return frame


def _plan(cases: pd.DataFrame, chunk_size: int):
    """Chunks [(group key, start, stop)]: contiguous case ranges within one (aircraft, operation, model) group.

    A group of n cases is cut into ceil(n / chunk_size) chunks of (nearly) equal size, so that
    padding every chunk of a group to one shape (one compile per group) wastes at most a case
    per chunk.
    """
    keys = list(zip(cases["aircraft"], cases["operation"], cases["soil_model"]))
    plan, start = [], 0
    for i in range(1, len(keys) + 1):
        if i == len(keys) or keys[i] != keys[start]:
            n = i - start
            pieces = -(-n // chunk_size)
            edges = start + np.round(np.linspace(0, n, pieces + 1)).astype(int)
            plan += [(keys[start], int(a), int(b)) for a, b in itertools.pairwise(edges)]
            start = i
    return plan


def run_chunk(aircraft, operation, model, chunk: pd.DataFrame, *, soil_index=None, tables=None, mesh=None,
              padded_size=None):
    """Ground rolls of one chunk (one group) as a dict of numpy output columns; one jitted, sharded call.

    The chunk is padded to ``padded_size`` cases (a multiple of the device count), so that every
    chunk of a sweep has the same shape and compiles once.
    """
    mesh = case_mesh() if mesh is None else mesh
    n = len(chunk)
    n_dev = mesh.devices.size
    padded = -(-max(n, padded_size or 0) // n_dev) * n_dev

    def column(values, fill):
        v = np.asarray(values, dtype=float)
        return split(np.concatenate([v, np.full(padded - n, fill)]), mesh)

    inputs = (column(chunk["gross_weight_lb"], 1e5), column(chunk["altitude_ft"], 0.0),
              column(chunk["speed_kt"], 80.0), column(chunk["inflation_psi"], 60.0), column(np.zeros(n), 0.0))
    ac_leaves = replicate(tuple(np.asarray(x, dtype=float) for x in jax.tree_util.tree_leaves(aircraft)), mesh)
    if model == "bekker":
        names = chunk["soil"]
        presets = {name: bekker_soil(name) for name in names.unique()}
        leaves = [names.map({k: float(getattr(v, f)) for k, v in presets.items()}).to_numpy(float)
                  for f in ("k_c", "k_phi", "n", "density_slug_ft3")]
        soil_leaves = tuple(column(v, v[0]) for v in leaves)
        kind, tabs = "bekker", None
    else:
        soil_leaves = (column(soil_index, 0.0),)
        kind, tabs = "table", replicate((tables.nose, tables.main), mesh)
    out = _ground_roll_batched(ac_leaves, soil_leaves, inputs, tabs, landing=operation == "landing",
                               soil_kind=kind, all_main=True, speed_nodes=SPEED_NODES, lag_steps=LAG_STEPS)
    out = gather(out)
    return {k: getattr(out, k)[:n] for k in OUTPUT_COLUMNS}


class _Progress:
    """A one-line progress bar with cases/s and ETA (stderr, only on a terminal)."""

    def __init__(self, total, done, quiet):
        self.total, self.done, self.t0, self.ran = total, done, time.perf_counter(), 0
        self.on = (not quiet) and sys.stderr.isatty()

    def update(self, n):
        self.done += n
        self.ran += n
        if not self.on:
            return
        dt = time.perf_counter() - self.t0
        rate = self.ran / dt if dt > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else float("inf")
        frac = self.done / self.total
        bar = "#" * int(30 * frac)
        sys.stderr.write(f"\r[{bar:<30}] {self.done}/{self.total} cases  {rate:,.0f} cases/s  ETA {eta:,.0f} s ")
        sys.stderr.flush()

    def close(self):
        if self.on:
            sys.stderr.write("\n")


def _write_atomic(path: pathlib.Path, write):
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    write(tmp)
    os.replace(tmp, path)


def sweep(config=None, out_dir=None, *, quiet: bool = True, max_chunks: int | None = None) -> pd.DataFrame:
    """Run a sweep; returns one row per case: its inputs, outputs, status and the toolkit version.

    Args:
        config: dict, TOML path, or None (``DEFAULT_SWEEP``); see ``load_config``.
        out_dir: with a directory, every finished chunk is written to
            ``out_dir/cases/part-NNNNN.parquet`` and a re-run resumes; None keeps
            everything in memory.
        quiet: no progress bar (it shows only on a terminal anyway).
        max_chunks: stop after computing this many chunks (testing, staged runs).
    Columns carry units: distance_ft, time_s, max_main_sinkage_in, max_soil_drag_lb, ...
    Rows whose status is not 0 have NaN outputs (``status_message`` says why).
    """
    cfg = load_config(config)
    digest = config_hash(cfg)
    cases = case_table(cfg)
    plan = _plan(cases, cfg["run"]["chunk_size"])
    writer = jax.process_index() == 0
    files = {}
    if out_dir is not None:
        out = pathlib.Path(out_dir)
        parts = out / "cases"
        manifest_path = out / "manifest.json"
        if manifest_path.exists():
            old = json.loads(manifest_path.read_text())
            if old.get("config_hash") != digest:
                raise SweepConfigError(
                    f"sweep config: {out} holds a different sweep (hash {old.get('config_hash')} != {digest}); "
                    "use another --out directory or delete it")
        if writer:
            parts.mkdir(parents=True, exist_ok=True)
            manifest = {"config": cfg, "config_hash": digest, "tiresoil_jax_version": __version__,
                        "cases": len(cases), "columns": list(cases.columns) + OUTPUT_COLUMNS + ["version"],
                        "chunks": [{"chunk": i, "group": list(g), "start": a, "stop": b,
                                    "file": f"cases/part-{i:05d}.parquet"} for i, (g, a, b) in enumerate(plan)]}
            _write_atomic(manifest_path, lambda p: p.write_text(json.dumps(manifest, indent=1)))
        files = {i: parts / f"part-{i:05d}.parquet" for i in range(len(plan))}
    todo = [i for i in range(len(plan)) if not (i in files and files[i].exists())]
    done_cases = sum(plan[i][2] - plan[i][1] for i in range(len(plan)) if i not in todo)
    progress = _Progress(len(cases), done_cases, quiet)
    mesh = case_mesh()
    aircraft = {name: load_aircraft(name) for name in cfg["aircraft"]}
    cbr = cfg["soil"]["cbr"]
    padded = {}  # one padded chunk shape per group
    for g, a, b in plan:
        padded[g] = max(padded.get(g, 0), b - a)
    tables = {}
    results = {}
    for computed, i in enumerate(todo):
        if max_chunks is not None and computed >= max_chunks:
            break
        (ac_name, op, model), a, b = plan[i]
        chunk = cases.iloc[a:b]
        index = None
        if model == "viscoelastic":
            if ac_name not in tables:
                tables[ac_name] = gear_tables(aircraft[ac_name], [soil_from_cbr(c) for c in cbr],
                                              gross_weight_lb=cfg["gross_weight_lb"],
                                              inflation_psi=cfg["inflation_psi"])
            index = np.searchsorted(np.asarray(cbr), chunk["cbr"].to_numpy())
        cols = run_chunk(aircraft[ac_name], op, model, chunk, soil_index=index, tables=tables.get(ac_name),
                         mesh=mesh, padded_size=padded[plan[i][0]])
        frame = chunk.reset_index(drop=True).assign(**cols, version=__version__)
        if i in files:
            if writer:
                _write_atomic(files[i], lambda p, f=frame: f.to_parquet(p, engine="pyarrow", index=False))
        else:
            results[i] = frame
        progress.update(b - a)
    progress.close()
    if out_dir is not None:
        return read_sweep(out_dir)
    return pd.concat([results[i] for i in sorted(results)], ignore_index=True) if results else cases.iloc[:0]


def read_sweep(out_dir) -> pd.DataFrame:
    """The finished chunks of a sweep directory as one DataFrame, ordered by case_id."""
    parts = sorted((pathlib.Path(out_dir) / "cases").glob("part-*.parquet"))
    if not parts:
        return pd.DataFrame()
    frame = pd.concat([pd.read_parquet(p, engine="pyarrow") for p in parts], ignore_index=True)
    return frame.sort_values("case_id", ignore_index=True)


def plot_sweep(frame: pd.DataFrame, out_dir) -> list[pathlib.Path]:
    """PNGs of a sweep next to its data: ground roll vs weight per soil, and the takeoff-feasibility carpet."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = pathlib.Path(out_dir)
    written = []
    if frame.empty:
        return written
    # the reference slice: lowest altitude, the inflation nearest 70 psi
    alt = frame["altitude_ft"].min()
    p_ref = frame["inflation_psi"].iloc[(frame["inflation_psi"] - 70.0).abs().argmin()]
    ref = frame[(frame["altitude_ft"] == alt) & (frame["inflation_psi"] == p_ref)]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharex=True)
    for ax, op in zip(axes, ("takeoff", "landing")):
        sub = ref[ref["operation"] == op]
        for soil, g in sub.groupby("soil", sort=False):
            d = g["distance_ft"].where(np.isfinite(g["distance_ft"]))
            ax.plot(g["gross_weight_lb"] / 1000, d, marker=".", label=soil)
        ax.set(title=f"{op}, {alt:g} ft, {p_ref:g} psi", xlabel="gross weight [1000 lb]", ylabel="ground roll [ft]")
        if op == "takeoff":  # near-marginal takeoffs (a(V) close to 0) run off any linear scale
            ax.set_yscale("log")
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    path = out / "ground_roll_vs_weight.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)
    take = frame[(frame["operation"] == "takeoff") & (frame["altitude_ft"] == alt)]
    if not take.empty:
        ok = take.assign(feasible=take["can_take_off"] & (take["status"] == 0))
        carpet = ok.groupby(["soil", "gross_weight_lb"], sort=False)["feasible"].mean().unstack()
        fig, ax = plt.subplots(figsize=(8, 3.6))
        im = ax.imshow(carpet.to_numpy(float), aspect="auto", cmap="RdYlGn", vmin=0, vmax=1, origin="lower",
                       extent=(carpet.columns.min() / 1000, carpet.columns.max() / 1000, -0.5, len(carpet) - 0.5))
        ax.set_yticks(range(len(carpet)), carpet.index)
        ax.set(title=f"takeoff feasible (share of inflations, status OK), {alt:g} ft",
               xlabel="gross weight [1000 lb]")
        fig.colorbar(im, ax=ax, label="share of cases that take off")
        fig.tight_layout()
        path = out / "takeoff_feasibility.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written

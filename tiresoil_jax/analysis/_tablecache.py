"""Model B force tables cached on disk: one file per (aircraft tires, soil, grid, code) entry.

A sweep's five default soils cost some 13,000 contact solves (30-40 s on 2 cores);
the tables depend only on the spring tires, the soil, the grid and the code that
computes them, so a second sweep with the same soils reads them back instead.

Each entry is ``<key>.npz``. The key is a SHA-256 of everything the table depends on:
- the cache format and a fingerprint of the source of ``tiresoil_jax._core`` and
  ``tiresoil_jax.model_b`` (any edit to the solver changes every key),
  the JAX version and the float width;
- every leaf (dtype, shape, bytes) of the two spring tires, the soil and the grid,
  the speed-ratio nodes and the quadrature order.

The file holds the table arrays, its own key and a SHA-256 of the array bytes. On
reading, an entry whose arrays do not match their checksum, whose key is not the
one asked for, whose shapes are not the grid's, or that cannot be read at all is
rebuilt and rewritten (a warning names it), never used. Writes are atomic
(a temporary file, then ``os.replace``), so two sweeps sharing a cache can at worst
both compute an entry.
"""

from __future__ import annotations

import functools
import hashlib
import io
import os
import pathlib
import warnings
import zipfile

import jax
import jax.numpy as jnp
import numpy as np

from ..model_b._layer import ViscoelasticSoil
from ..model_b._soiltable import (
    SPEED_RATIO_NODES,
    ForceTable,
    GearTables,
    gear_table_inputs,
    gear_tables_on_grid,
    stack_gear_tables,
)

#: Environment variable naming the cache folder of the CLI ("" turns the cache off).
CACHE_ENV = "TIRESOIL_JAX_TABLE_CACHE_DIR"
_FORMAT = "tiresoil_jax force table cache v1"
_FIELDS = ForceTable._field_names


def default_cache_dir() -> pathlib.Path | None:
    """``$TIRESOIL_JAX_TABLE_CACHE_DIR``, else ``~/.cache/tiresoil_jax/tables``; None when it is set to ""."""
    path = os.environ.get(CACHE_ENV, str(pathlib.Path.home() / ".cache" / "tiresoil_jax" / "tables"))
    return pathlib.Path(path) if path else None


@functools.cache
def code_fingerprint() -> str:
    """SHA-256 of the source files the tables are computed by (``_core`` and ``model_b``)."""
    root = pathlib.Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for path in sorted([*(root / "_core").glob("*.py"), *(root / "model_b").glob("*.py")]):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def _hash_leaves(h, tree) -> None:
    for leaf in jax.tree_util.tree_leaves(tree):
        a = np.ascontiguousarray(np.asarray(leaf))
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())


def table_key(tires, soil: ViscoelasticSoil, grid, order: int) -> str:
    """The cache key of one soil's (nose, main) tables: see the module docstring."""
    h = hashlib.sha256()
    width = jnp.asarray(0.0).dtype.name  # float64 or float32 tables differ
    h.update(f"{_FORMAT}|{code_fingerprint()}|jax {jax.__version__}|{width}|order {order}".encode())
    _hash_leaves(h, (tires, soil, grid, np.asarray(SPEED_RATIO_NODES)))
    return h.hexdigest()


def _arrays_digest(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _to_arrays(tables: GearTables) -> dict[str, np.ndarray]:
    return {
        f"{tire}.{f}": np.asarray(getattr(getattr(tables, tire), f))
        for tire in ("nose", "main")
        for f in _FIELDS
    }


def _expected_shapes(grid) -> dict[str, tuple]:
    ns = len(SPEED_RATIO_NODES)
    out = {}
    for tire, (log_loads, p) in zip(("nose", "main"), grid):
        node = (ns, len(log_loads), len(p))
        shapes = {
            "shear_wave_speed_kt": (),
            "speed_ratio_nodes": (ns,),
            "log_load_nodes": (len(log_loads),),
            "inflation_nodes_psi": (len(p),),
        }
        for f in _FIELDS:
            out[f"{tire}.{f}"] = shapes.get(f, node)
    return out


def _read(path: pathlib.Path, key: str, grid) -> GearTables | str:
    """The entry's tables, or why it cannot be used (a one-line reason)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            stored_key = str(z["key"])
            digest = str(z["sha256"])
            arrays = {n: z[n] for n in z.files if n not in ("key", "sha256")}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as err:
        return f"unreadable ({type(err).__name__})"
    if stored_key != key:
        return "holds another table (its key differs from its file name)"
    if _arrays_digest(arrays) != digest:
        return "its arrays do not match their SHA-256"
    expected = _expected_shapes(grid)
    if {n: a.shape for n, a in arrays.items()} != expected:
        return "its arrays do not have the grid's shapes"
    tables = [ForceTable(*(jnp.asarray(arrays[f"{tire}.{f}"]) for f in _FIELDS)) for tire in ("nose", "main")]
    return GearTables(*tables)


def _write(path: pathlib.Path, key: str, tables: GearTables) -> None:
    arrays = _to_arrays(tables)
    buf = io.BytesIO()
    np.savez(buf, key=np.array(key), sha256=np.array(_arrays_digest(arrays)), **arrays)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_bytes(buf.getvalue())
    os.replace(tmp, path)


def cached_gear_tables(
    aircraft,
    soils,
    *,
    gross_weight_lb,
    inflation_psi,
    cache_dir=None,
    order: int = 12,
    on_soil=None,
) -> tuple[GearTables, int]:
    """``gear_tables`` with a disk cache: (tables with leading soil axis K, entries read from the cache).

    Args:
        aircraft, soils, gross_weight_lb, inflation_psi, order: as ``gear_tables``.
        cache_dir: the cache folder (created when needed); None computes every table.
        on_soil: called as ``on_soil(k, cached)`` after soil k is read or computed (progress).
    A cache folder that cannot be written warns once and the tables are still returned.
    """
    soils, grid, tires = gear_table_inputs(
        aircraft, soils, gross_weight_lb=gross_weight_lb, inflation_psi=inflation_psi
    )
    root = None if cache_dir is None else pathlib.Path(cache_dir)
    out, hits, write_ok = [], 0, True
    for k, soil in enumerate(soils):
        soil = jax.tree_util.tree_map(lambda v: np.asarray(v, dtype=float), soil)
        tables = None
        if root is not None:
            key = table_key(tires, soil, grid, order)
            path = root / f"{key}.npz"
            if path.exists():
                got = _read(path, key, grid)
                if isinstance(got, GearTables):
                    tables, hits = got, hits + 1
                else:
                    warnings.warn(f"table cache: {path}: {got}; rebuilt", stacklevel=2)
        cached = tables is not None
        if tables is None:
            tables = jax.block_until_ready(gear_tables_on_grid(tires, soil, grid, order))
            if root is not None and write_ok:
                try:
                    _write(path, key, tables)
                except OSError as err:
                    write_ok = False
                    warnings.warn(f"table cache: cannot write {root} ({err}); not cached", stacklevel=2)
        out.append(tables)
        if on_soil is not None:
            on_soil(k, cached)
    return stack_gear_tables(out), hits

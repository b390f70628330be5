"""Model B force tables on disk (tiresoil_jax.analysis._tablecache): hits, keys, corrupt entries."""

import warnings
import zipfile

import jax
import numpy as np
import pytest

import tiresoil_jax as ts
from tiresoil_jax._core.pytree import replace
from tiresoil_jax.analysis import _tablecache as tc
from tiresoil_jax.model_b._soiltable import aircraft_spring_tires, gear_grid

# One inflation: 2 tires x 27 speeds x 7 loads = 378 contact solves per soil.
GRID = {"gross_weight_lb": [110000.0, 140000.0], "inflation_psi": [70.0]}


@pytest.fixture(scope="module")
def aircraft():
    return ts.load_aircraft("c130e_reference")


@pytest.fixture(scope="module")
def computed(aircraft):
    """The tables of CBR 4, computed without a cache."""
    tables, hits = tc.cached_gear_tables(aircraft, [ts.soil_from_cbr(4.0)], **GRID)
    assert hits == 0
    return tables


def _same(a, b):
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def _entry(tmp_path):
    (path,) = tmp_path.glob("*.npz")
    return path


def test_second_call_reads_the_tables_back_exactly(aircraft, computed, tmp_path):
    soil = ts.soil_from_cbr(4.0)
    seen = []
    first, hits = tc.cached_gear_tables(
        aircraft, [soil], **GRID, cache_dir=tmp_path, on_soil=lambda k, c: seen.append(c)
    )
    assert hits == 0 and seen == [False]
    _same(first, computed)
    again, hits = tc.cached_gear_tables(
        aircraft, [soil], **GRID, cache_dir=tmp_path, on_soil=lambda k, c: seen.append(c)
    )
    assert hits == 1 and seen == [False, True]
    _same(again, computed)
    assert len(list(tmp_path.glob("*.npz"))) == 1


def test_key_changes_with_everything_the_table_depends_on(aircraft, monkeypatch):
    soil = ts.soil_from_cbr(4.0)
    tires = aircraft_spring_tires(aircraft)
    grid = gear_grid(aircraft, **GRID)
    base = tc.table_key(tires, soil, grid, 12)
    assert tc.table_key(tires, soil, grid, 12) == base
    changed = [
        tc.table_key(tires, replace(soil, E_psi=np.nextafter(soil.E_psi, np.inf)), grid, 12),
        tc.table_key(tires, replace(soil, thickness_in=soil.thickness_in + 1.0), grid, 12),
        tc.table_key((tires[0], replace(tires[1], friction=0.04)), soil, grid, 12),
        tc.table_key(tires, soil, gear_grid(aircraft, **{**GRID, "inflation_psi": [80.0]}), 12),
        tc.table_key(tires, soil, gear_grid(aircraft, **{**GRID, "gross_weight_lb": [1e5, 1.4e5]}), 12),
        tc.table_key(tires, soil, grid, 10),
    ]
    monkeypatch.setattr(tc, "code_fingerprint", lambda: "edited solver")
    changed.append(tc.table_key(tires, soil, grid, 12))
    assert len({base, *changed}) == len(changed) + 1


def _corrupt_bytes(path):
    data = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as z:  # flip a byte inside the stored drag_ratio array of the main tire
        info = z.getinfo("main.drag_ratio.npy")
    at = info.header_offset + 30 + len(info.filename) + info.compress_size // 2
    data[at] ^= 0x40
    path.write_bytes(bytes(data))


def _other_entry(path, tmp_path, aircraft):
    # the tables of another soil, renamed to this entry's key
    other = tmp_path / "other"
    tc.cached_gear_tables(aircraft, [ts.soil_from_cbr(5.0)], **GRID, cache_dir=other)
    path.write_bytes(_entry(other).read_bytes())


@pytest.mark.parametrize(
    "damage, reason",
    [
        (lambda p, t, a: _corrupt_bytes(p), "SHA-256|unreadable"),
        (lambda p, t, a: p.write_bytes(p.read_bytes()[: p.stat().st_size // 2]), "unreadable"),
        (lambda p, t, a: p.write_bytes(b""), "unreadable"),
        (_other_entry, "holds another table"),
    ],
    ids=["flipped-byte", "truncated", "empty", "another-key"],
)
def test_a_damaged_entry_is_rebuilt_never_used(aircraft, computed, tmp_path, damage, reason):
    soil = ts.soil_from_cbr(4.0)
    tc.cached_gear_tables(aircraft, [soil], **GRID, cache_dir=tmp_path)
    path = _entry(tmp_path)
    damage(path, tmp_path, aircraft)
    with pytest.warns(UserWarning, match=reason):
        tables, hits = tc.cached_gear_tables(aircraft, [soil], **GRID, cache_dir=tmp_path)
    assert hits == 0
    _same(tables, computed)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the rewritten entry is good again
        again, hits = tc.cached_gear_tables(aircraft, [soil], **GRID, cache_dir=tmp_path)
    assert hits == 1
    _same(again, computed)


def test_an_unwritable_cache_warns_and_still_returns_the_tables(aircraft, computed, tmp_path):
    blocked = tmp_path / "a_file"
    blocked.write_text("")
    with pytest.warns(UserWarning, match="cannot write"):
        tables, hits = tc.cached_gear_tables(
            aircraft, [ts.soil_from_cbr(4.0)], **GRID, cache_dir=blocked / "tables"
        )
    assert hits == 0
    _same(tables, computed)


def test_a_bad_soil_is_refused_before_any_table(aircraft, tmp_path):
    soil = replace(ts.soil_from_cbr(4.0), nu=0.7)
    with pytest.raises(ValueError, match="nu"):
        tc.cached_gear_tables(aircraft, [soil], **GRID, cache_dir=tmp_path)
    assert not list(tmp_path.glob("*.npz"))


def test_default_cache_dir_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv(tc.CACHE_ENV, str(tmp_path))
    assert tc.default_cache_dir() == tmp_path
    monkeypatch.setenv(tc.CACHE_ENV, "")
    assert tc.default_cache_dir() is None

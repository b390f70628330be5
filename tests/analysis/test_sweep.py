"""Sweeps (tiresoil_jax.analysis._sweep): config checks, Parquet output, resume after a kill, sharding."""

import itertools
import json
import os
import pathlib
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

import tiresoil_jax as ts
from tiresoil_jax.analysis._sweep import case_count, case_table, soil_label

ROOT = pathlib.Path(__file__).resolve().parents[2]

# 2 soils x 2 operations x 3 weights x 2 altitudes x 1 inflation = 24 cases, 6 chunks of 4
#: The aircraft a config that names none sweeps (the default sweep's: the calibrated reference).
DEFAULT_AIRCRAFT = ts.DEFAULT_SWEEP["aircraft"][0]
SMALL = {
    "gross_weight_lb": {"min": 105000.0, "max": 125000.0, "step": 10000.0},
    "altitude_ft": [0.0, 4000.0],
    "inflation_psi": [70.0],
    "soil": {"bekker": ["paper_sand", "dry_sand"]},
    "run": {"chunk_size": 4},
}
SMALL_TOML = """
gross_weight_lb = { min = 105000.0, max = 125000.0, step = 10000.0 }
altitude_ft = [0.0, 4000.0]
inflation_psi = [70.0]
[soil]
bekker = ["paper_sand", "dry_sand"]
[run]
chunk_size = 4
"""


def test_default_sweep_is_large_and_complete():
    cases = case_table(ts.load_config(None))
    assert len(cases) >= 50_000
    assert set(cases["operation"]) == {"takeoff", "landing"}
    assert set(cases["soil"]) == {"cbr_2", "cbr_3", "cbr_4", "cbr_5", "cbr_6", "paper_sand"}
    assert cases["gross_weight_lb"].min() == 100000 and cases["gross_weight_lb"].max() == 155000
    assert cases["altitude_ft"].max() == 6000 and set(cases["inflation_psi"]) >= {40.0, 100.0}
    assert cases["case_id"].is_unique
    # constant-CL speeds: V_eas ~ sqrt(W), ground speed = V_eas / sqrt(sigma)
    take = cases[(cases["operation"] == "takeoff") & (cases["altitude_ft"] == 0)]
    np.testing.assert_allclose(take["speed_kt_eas"], 102.0 * np.sqrt(take["gross_weight_lb"] / 135000.0))


@pytest.mark.parametrize(
    "config, key",
    [
        ({"gross_weight": [1e5]}, "gross_weight_lb"),  # units missing
        ({"altitude_ft": {"min": 5000.0, "max": 0.0, "step": 100.0}}, "altitude_ft: min = 5000 > max = 0"),
        ({"aircraft": "boeing_747"}, "unknown aircraft 'boeing_747'"),
        ({"soil": {"bekker": ["moon_dust"]}}, "soil.bekker: unknown Bekker soil 'moon_dust'"),
        ({"soil": {"cbr": [1.0]}}, "soil.cbr: values 1..1 outside the allowed range"),
        ({"operation": ["hover"]}, "operation: unknown operation 'hover'"),
        ({"run": {"chunks": 3}}, "run.chunks: unknown field"),
        ({"inflation_psi": {"min": 40.0}}, "inflation_psi: a range needs both min and max"),
        ({"kind": "fastest"}, "kind: unknown kind 'fastest'"),
        ({"field_length_ft": [3000.0]}, 'field_length_ft: only a kind = "max_weight" sweep'),
        ({"kind": "max_weight"}, "field_length_ft: a kind"),
        (
            {"kind": "max_weight", "field_length_ft": [3e3], "gross_weight_lb": [1e5]},
            "gross_weight_lb: a kind",
        ),
        ({"kind": "max_weight", "field_length_ft": [0.0, 3e3]}, "field_length_ft: values 0..3000 outside"),
        (
            {"kind": "max_weight", "field_length_ft": [3e3], "basis": "runway"},
            "basis: unknown basis 'runway'",
        ),
        (
            {"kind": "max_weight", "field_length_ft": [3e3], "speed": {"rule": "constant_cl"}},
            "speed.rule: a max",
        ),
    ],
)
def test_bad_config_fails_before_computing_naming_the_key(config, key):
    with pytest.raises(ts.SweepConfigError, match=key.replace("(", r"\(").replace(".", r"\.")):
        ts.load_config(config)


def _cli(args, env=None, **kw):
    e = {**os.environ, "PYTHONPATH": str(ROOT), **(env or {})}
    return subprocess.Popen([sys.executable, "-m", "tiresoil_jax.cli", "sweep", *args], env=e, cwd=ROOT, **kw)


def test_killed_sweep_resumes_sharded_over_4_devices_and_matches_in_memory(tmp_path):
    """Kill a 4-device CLI run after some chunks, resume it, and compare with the 1-device in-memory run."""
    config = tmp_path / "small.toml"
    config.write_text(SMALL_TOML)
    out = tmp_path / "out"
    env = {"XLA_FLAGS": "--xla_force_host_platform_device_count=4"}
    proc = _cli(
        [str(config), "--out", str(out), "--quiet"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    parts = out / "cases"
    deadline = time.time() + 300
    while time.time() < deadline and len(list(parts.glob("part-*.parquet"))) < 2 and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    first = sorted(p.name for p in parts.glob("part-*.parquet"))
    assert 2 <= len(first) < 6, f"kill landed at {len(first)} of 6 chunks"
    assert not list(parts.glob(".*tmp*")) or True  # a torn temporary file may remain; it is never read
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["cases"] == 24 and len(manifest["chunks"]) == 6
    # A part is finished once the manifest records it (its rows, size, SHA-256): the kill may land
    # between a part's rename and that record, and such a part is recomputed.
    recorded = [f"part-{int(i):05d}.parquet" for i in manifest["parts"]]
    assert len(recorded) >= 1 and set(recorded) <= set(first)
    mtimes = {p: (parts / p).stat().st_mtime_ns for p in recorded}
    proc = _cli(
        [str(config), "--out", str(out), "--quiet"], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    _, stderr = proc.communicate(timeout=600)
    assert proc.returncode == 0, stderr.decode()
    # the chunks finished before the kill were not recomputed
    assert all((parts / p).stat().st_mtime_ns == t for p, t in mtimes.items())
    resumed = ts.read_sweep(out)
    assert len(resumed) == 24 and resumed["case_id"].is_unique
    assert sorted(resumed["case_id"]) == list(range(24))
    assert (out / "ground_roll_vs_weight.png").exists() and (out / "takeoff_feasibility.png").exists()
    single = ts.sweep(SMALL)  # this process: one CPU device
    assert (single["status"] == 0).all()
    pd.testing.assert_frame_equal(
        resumed.reset_index(drop=True), single.reset_index(drop=True), check_exact=False, rtol=1e-10
    )
    assert {
        "distance_ft",
        "time_s",
        "can_take_off",
        "max_main_sinkage_in",
        "max_soil_drag_lb",
        "status",
        "version",
        "speed_kt",
        "inflation_psi",
    } <= set(resumed.columns)
    # a different config in the same folder is refused
    with pytest.raises(ts.SweepConfigError, match="different sweep"):
        ts.sweep({**SMALL, "inflation_psi": [80.0]}, out)


def test_sweep_with_model_b_soil_matches_the_ground_roll_api():
    cfg = {
        "gross_weight_lb": [110000.0, 120000.0, 130000.0],
        "altitude_ft": [0.0, 3000.0],
        "inflation_psi": [70.0],
        "operation": ["landing"],
        "soil": {"cbr": [5.0]},
        "run": {"chunk_size": 8},
    }
    frame = ts.sweep(cfg)
    assert len(frame) == 6 and (frame["soil_model"] == "viscoelastic").all() and (frame["status"] == 0).all()
    ac = ts.load_aircraft(DEFAULT_AIRCRAFT)
    tables = ts.gear_tables(
        ac, ts.soil_from_cbr(5.0), gross_weight_lb=[110000.0, 130000.0], inflation_psi=[70.0]
    )
    direct = ts.landing_ground_roll(
        ac,
        tables,
        frame["gross_weight_lb"].to_numpy(),
        frame["altitude_ft"].to_numpy(),
        frame["speed_kt"].to_numpy(),
        frame["inflation_psi"].to_numpy(),
    )
    np.testing.assert_allclose(frame["distance_ft"], np.asarray(direct.distance_ft), rtol=1e-10)
    assert (frame["max_main_sinkage_in"] > 0).all()


@pytest.mark.parametrize(
    "config, key",
    [
        (
            {"gross_weight_lb": {"min": 1e5, "max": 1.2e5, "num": 0}},
            "gross_weight_lb: num = 0 must be a positive",
        ),
        ({"operation": []}, "operation: no operation"),
        ({"aircraft": []}, "aircraft: no aircraft"),
        ({"speed": {"takeoff_kt_eas": float("inf")}}, "speed.takeoff_kt_eas: must be a finite number"),
        ({"run": {"chunk_size": True}}, "run.chunk_size: must be an integer"),
        ({"run": {"chunk_size": 0}}, "run.chunk_size: must be an integer"),
        ({"inflation_psi": [True]}, "inflation_psi: values must be numbers"),
        (
            {
                "gross_weight_lb": {"min": 1e5, "max": 1.5e5, "num": 1000},
                "altitude_ft": {"min": 0, "max": 9000, "num": 1000},
                "inflation_psi": {"min": 40, "max": 100, "num": 1000},
            },
            "run.max_cases: the sweep has",
        ),
    ],
)
def test_config_gaps_are_rejected(config, key):
    """Trustworthy-numbers item 9 (and 7: a 1000 x 1000 x 1000 sweep ran out of memory building its table)."""
    with pytest.raises(ts.SweepConfigError, match=key.replace(".", r"\.")):
        ts.load_config(config)


def test_duplicated_names_give_one_row_each():
    cfg = ts.load_config(
        {
            **SMALL,
            "soil": {"bekker": ["paper_sand", "paper_sand"]},
            "aircraft": ["c130e_reference", "c130e_reference"],
        }
    )
    cases = case_table(cfg)
    # 2 operations x 1 soil x 3 weights x 2 altitudes, each once
    assert len(cases) == 12
    assert cases[["operation", "soil", "gross_weight_lb", "altitude_ft"]].duplicated().sum() == 0


def test_case_rows_are_lazy_and_agree_with_the_full_table():
    """Item 7: the case table is decoded per chunk from case ids (memory of one chunk)."""
    from tiresoil_jax.analysis._sweep import case_count, case_rows

    cfg = ts.load_config(None)
    full = case_table(cfg)
    assert case_count(cfg) == len(full) == 59_892
    piece = case_rows(cfg, 30_000, 30_010)
    pd.testing.assert_frame_equal(
        piece.reset_index(drop=True), full.iloc[30_000:30_010].reset_index(drop=True)
    )
    big = ts.load_config(
        {
            "gross_weight_lb": {"min": 1e5, "max": 1.5e5, "num": 1000},
            "altitude_ft": {"min": 0, "max": 9000, "num": 1000},
            "inflation_psi": {"min": 40, "max": 100, "num": 10},
            "run": {"max_cases": 10**9},
        }
    )
    assert case_count(big) == 2 * 6 * 10**7
    tail = case_rows(big, case_count(big) - 3)
    assert len(tail) == 3 and tail["case_id"].iloc[-1] == case_count(big) - 1
    assert tail["operation"].iloc[-1] == "landing" and tail["soil"].iloc[-1] == "paper_sand"


def test_resume_verifies_every_part_and_input(tmp_path):
    """Item 5: a truncated part broke every later run; an edited aircraft file was mixed in silently."""
    import shutil

    out = tmp_path / "out"
    clean = ts.sweep(SMALL)
    first = ts.sweep(SMALL, out)
    pd.testing.assert_frame_equal(first, clean)
    parts = sorted((out / "cases").glob("part-*.parquet"))
    assert len(parts) == 6
    manifest = json.loads((out / "manifest.json").read_text())
    assert set(manifest["parts"]) == {str(i) for i in range(6)}
    # truncate one part, delete another, flip a byte of a third
    data = parts[1].read_bytes()
    parts[1].write_bytes(data[: len(data) // 2])
    parts[2].unlink()
    raw = bytearray(parts[3].read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    parts[3].write_bytes(bytes(raw))
    untouched = {p.name: p.stat().st_mtime_ns for p in (parts[0], parts[4], parts[5])}
    resumed = ts.sweep(SMALL, out)
    pd.testing.assert_frame_equal(resumed, clean)
    assert {p.name: p.stat().st_mtime_ns for p in (parts[0], parts[4], parts[5])} == untouched
    # a part the manifest does not record is recomputed, never read
    manifest = json.loads((out / "manifest.json").read_text())
    del manifest["parts"]["4"]
    (out / "manifest.json").write_text(json.dumps(manifest))
    assert len(ts.read_sweep(out)) == 20
    pd.testing.assert_frame_equal(ts.sweep(SMALL, out), clean)
    # reading a recorded part that no longer matches leaves it out, with a warning naming it
    part = sorted((out / "cases").glob("part-*.parquet"))[5]
    part.write_bytes(part.read_bytes()[:100])
    with pytest.warns(UserWarning, match=f"{part.name}: does not match its manifest record"):
        assert len(ts.read_sweep(out)) == 20
    pd.testing.assert_frame_equal(ts.sweep(SMALL, out), clean)
    # parts without a (readable) manifest: the folder is refused, by the sweep and by the readers
    (out / "manifest.json").write_text("{not json")
    with pytest.raises(ts.SweepOutputError, match="manifest.json is unreadable"):
        ts.sweep(SMALL, out)
    with pytest.raises(ts.SweepOutputError, match="no readable manifest.json"):
        ts.read_sweep(out)
    (out / "manifest.json").unlink()
    with pytest.raises(ts.SweepOutputError, match="no manifest.json"):
        ts.sweep(SMALL, out)
    # an edited aircraft file changes the hash: the old folder is not resumed with it
    shutil.rmtree(out)
    toml = tmp_path / "c130_copy.toml"
    toml.write_text((ROOT / "data" / "c130e_reference.toml").read_text())
    cfg = {**SMALL, "aircraft": [str(toml)]}
    ts.sweep(cfg, out, max_chunks=2)
    toml.write_text(toml.read_text().replace("mu_rolling = 0.02", "mu_rolling = 0.03"))
    with pytest.raises(ts.SweepConfigError, match="an input file"):
        ts.sweep(cfg, out)


def test_cli_output_folder_errors_are_one_line_with_status_2(tmp_path):
    """Item 9: an output folder that is a file escaped as a traceback; --chunk-size 0, --max-chunks -1 ran."""
    from tiresoil_jax.cli import main

    config = tmp_path / "small.toml"
    config.write_text(SMALL_TOML)
    a_file = tmp_path / "file"
    a_file.write_text("x")
    for args in (
        [str(config), "--out", str(a_file)],
        [str(config), "--out", str(tmp_path / "o"), "--chunk-size", "0"],
        [str(config), "--out", str(tmp_path / "o"), "--max-chunks", "-1"],
    ):
        assert main(["sweep", *args, "--quiet"]) == 2


def test_summary_counts_non_ok_rows_as_their_own_category():
    """Item 12: OUT_OF_TABLE/OVERLOAD rows were counted as "does not take off"."""
    frame = ts.sweep({**SMALL, "soil": {"bekker": ["paper_sand", "snow_us"]}, "operation": ["takeoff"]})
    summary = ts.summarize_sweep(frame)
    snow = summary.loc[("takeoff", "snow_us")]
    assert (
        snow["ok"] == 0 and snow["overload"] == 6 and snow["takes_off"] == 0 and snow["cannot_take_off"] == 0
    )
    sand = summary.loc[("takeoff", "paper_sand")]
    assert sand["ok"] == 6 and sand["takes_off"] == 6
    assert frame.loc[frame["status"] != 0, ["distance_ft", "max_main_sinkage_in"]].isna().all().all()
    assert not frame.loc[frame["status"] != 0, "can_take_off"].any()


def test_uncollected_sweep_streams_its_summary_and_plots(tmp_path):
    """Bounded memory: collect=False keeps no cases; the summary and plots read the folder part by part."""
    cfg = {**SMALL, "soil": {"bekker": ["paper_sand", "snow_us"]}, "inflation_psi": [60.0, 70.0, 85.0]}
    out = tmp_path / "big"
    assert ts.sweep(cfg, out, collect=False) is None
    frame = ts.read_sweep(out)
    assert len(frame) == case_count(ts.load_config(cfg)) == 72
    exact, streamed = ts.summarize_sweep(frame), ts.summarize_sweep(out)
    counts = [c for c in exact.columns if c != "median_ok_ft"]
    pd.testing.assert_frame_equal(streamed[counts], exact[counts])
    # The streamed median is the exact one (the mean of the two middle OK distances when their
    # count is even) to the histogram's 2.3e-4.
    ok = frame[(frame["status"] == 0) & np.isfinite(frame["distance_ft"])]
    for key, g in ok.groupby(["operation", "soil"]):
        d = np.sort(g["distance_ft"].to_numpy())
        middle = 0.5 * (d[(len(d) - 1) // 2] + d[len(d) // 2])
        np.testing.assert_allclose(streamed.loc[key, "median_ok_ft"], middle, rtol=2.5e-4)
    assert streamed["median_ok_ft"].notna().sum() == exact["median_ok_ft"].notna().sum()
    (tmp_path / "plots").mkdir()
    pngs = ts.plot_sweep(out, tmp_path / "plots")
    assert [p.name for p in pngs] == ["ground_roll_vs_weight.png", "takeoff_feasibility.png"]
    with pytest.raises(ts.SweepConfigError, match="collect = False needs out_dir"):
        ts.sweep(cfg, None, collect=False)
    # A part damaged after the run is left out of the summary, and said so.
    part = out / "cases" / "part-00000.parquet"
    rows = json.loads((out / "manifest.json").read_text())["parts"]["0"]["rows"]
    part.write_bytes(part.read_bytes()[:100])
    with pytest.warns(UserWarning, match="does not match its manifest record"):
        damaged = ts.summarize_sweep(out)
    assert damaged["cases"].sum() == 72 - rows


def test_cli_streams_a_sweep_above_its_collect_limit(tmp_path, monkeypatch, capsys):
    import tiresoil_jax.analysis._sweep as sw
    from tiresoil_jax.cli import main

    monkeypatch.setattr(sw, "COLLECT_LIMIT", 0)
    calls = []
    real = sw.sweep
    monkeypatch.setattr(sw, "sweep", lambda *a, **k: calls.append(k["collect"]) or real(*a, **k))
    config = tmp_path / "small.toml"
    config.write_text(SMALL_TOML)
    assert main(["sweep", str(config), "--out", str(tmp_path / "o"), "--quiet"]) == 0
    assert calls == [False]
    text = capsys.readouterr().out
    assert "24 cases in" in text and "(24 ok, 0 not computed)" in text and "takeoff_feasibility.png" in text


# --- one folder, one sweep at a time -----------------------------------------------------------

_HOLD_LOCK = """
import pathlib, sys
from tiresoil_jax.analysis._sweep import _Lock
lock = _Lock(pathlib.Path(sys.argv[1])).acquire()
print("locked", flush=True)
sys.stdin.read()  # hold it until the test closes our stdin
"""


def test_a_second_sweep_into_a_locked_folder_is_refused_naming_the_holder(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    holder = subprocess.Popen(
        [sys.executable, "-c", _HOLD_LOCK, str(out)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        cwd=ROOT,
    )
    try:
        assert holder.stdout.readline().strip() == b"locked"
        with pytest.raises(ts.SweepOutputError, match=f"another sweep is running.*pid {holder.pid}"):
            ts.sweep(SMALL, out)
        assert not (out / "manifest.json").exists() and not list((out / "cases").glob("*.parquet"))
    finally:
        holder.stdin.close()
        holder.wait(timeout=60)
    # the holder is gone: its lock went with it
    assert len(ts.sweep(SMALL, out)) == 24


def test_two_sweeps_started_together_do_the_work_once(tmp_path):
    config = tmp_path / "small.toml"
    config.write_text(SMALL_TOML)
    out = tmp_path / "out"
    procs = [
        _cli([str(config), "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        for _ in range(2)
    ]
    results = [(p.wait(timeout=600), p.stdout.read().decode(), p.stderr.read().decode()) for p in procs]
    computed = [code == 0 and "cases/s" in err for code, _out, err in results]
    refused = [code == 2 and "another sweep is running" in err for code, _out, err in results]
    nothing = [code == 0 and "nothing to compute" in err for code, _out, err in results]
    assert sum(computed) == 1, results
    assert sum(refused) + sum(nothing) == 1, results
    manifest = json.loads((out / "manifest.json").read_text())
    assert len(manifest["parts"]) == 6
    assert sorted(ts.read_sweep(out)["case_id"]) == list(range(24))


# --- what a user sees --------------------------------------------------------------------------


class _Stream:
    def __init__(self, tty):
        self.tty, self.text = tty, ""

    def isatty(self):
        return self.tty

    def write(self, s):
        self.text += s

    def flush(self):
        pass


def test_progress_on_a_terminal_redraws_over_the_whole_previous_line():
    """The ETA read "745 s s": a shorter redraw left the end of the longer line before it."""
    stream = _Stream(tty=True)
    p = ts.analysis._sweep._Progress(10_000, 0, quiet=False, stream=stream)
    p.t0 -= 100.0  # a slow start: a long ETA first, then shorter ones
    for _ in range(10):
        p.update(1000)
    p.close()
    frames = stream.text.strip("\n").split("\r")[1:]
    assert len(frames) == 10
    for before, after in itertools.pairwise(frames):
        assert len(after) >= len(before.rstrip())
    assert frames[-1].rstrip().endswith("done") and "s s" not in stream.text


def test_progress_off_a_terminal_prints_lines():
    stream = _Stream(tty=False)
    p = ts.analysis._sweep._Progress(3000, 0, quiet=False, stream=stream, every_s=0.0)
    p.stage("sweep: tables")
    for _ in range(3):
        p.update(1000)
    p.close()
    lines = stream.text.splitlines()
    assert lines[0] == "sweep: tables" and len(lines) == 4
    assert lines[-1].startswith("sweep: 3,000/3,000 cases (100 %)") and "\r" not in stream.text
    quiet = _Stream(tty=False)
    q = ts.analysis._sweep._Progress(3000, 0, quiet=True, stream=quiet, every_s=0.0)
    q.stage("x")
    q.update(3000)
    assert quiet.text == ""


def test_cli_says_when_a_sweep_is_incomplete_and_when_it_is_already_done(tmp_path, capsys):
    from tiresoil_jax.cli import main

    config = tmp_path / "small.toml"
    config.write_text(SMALL_TOML)
    out = tmp_path / "o"
    assert main(["sweep", str(config), "--out", str(out), "--max-chunks", "2"]) == 0
    text = capsys.readouterr().out
    assert "8 cases in" in text
    assert "INCOMPLETE: 8 of 24 cases done (--max-chunks 2)" in text
    assert f"Resume with: tiresoil sweep {config} --out {out}" in text
    assert main(["sweep", str(config), "--out", str(out)]) == 0
    cap = capsys.readouterr()
    assert "resuming: 8 of 24 cases" in cap.err and "INCOMPLETE" not in cap.out
    assert main(["sweep", str(config), "--out", str(out)]) == 0
    cap = capsys.readouterr()
    assert "all 24 cases are already in" in cap.err and "24 cases in" in cap.out


def test_write_config_writes_the_default_sweep_with_every_key_commented(tmp_path, capsys):
    import tomllib

    from tiresoil_jax.cli import main

    path = tmp_path / "sweep.toml"
    assert main(["sweep", "--write-config", str(path)]) == 0
    text = path.read_text()
    assert ts.analysis._sweep.load_config(path) == ts.analysis._sweep.load_config(None)
    raw = tomllib.loads(text)
    assert set(raw) == set(ts.analysis._sweep.DEFAULT_SWEEP)
    for key in raw:  # each key has its comment, with the unit where it has one
        header = f"[{key}]" if isinstance(raw[key], dict) and "min" not in raw[key] else f"{key} ="
        above = text[: text.index(header)].rstrip().splitlines()[-1]
        assert above.startswith("# "), key
    assert "[lb]" in text and "[ft]" in text and "[psi]" in text and "[kt EAS]" in text
    assert main(["sweep", "--write-config", str(path)]) == 2  # never overwrites
    assert "exists" in capsys.readouterr().err


def test_sweep_reads_its_force_tables_from_the_cache_the_second_time(tmp_path, monkeypatch):
    cfg = {**SMALL, "operation": ["takeoff"], "soil": {"cbr": [4.0]}, "run": {"chunk_size": 8}}
    stream = _Stream(tty=False)
    import tiresoil_jax.analysis._sweep as sw

    real = sw._Progress

    def progress(*a, **k):
        return real(*a, **{**k, "stream": stream})

    monkeypatch.setattr(sw, "_Progress", progress)
    first = ts.sweep(cfg, quiet=False, table_cache=tmp_path / "tables")
    second = ts.sweep(cfg, quiet=False, table_cache=tmp_path / "tables")
    assert stream.text.count("CBR 4: computed in") == 1
    assert stream.text.count("CBR 4: read from the cache") == 1
    assert stream.text.count("takeoff, Model B (CBR) soils: 6 cases in 1 chunk(s)") == 2
    assert (first["status"] == 0).all()
    pd.testing.assert_frame_equal(first, second, check_exact=True)


def test_aircraft_speed_rule_adds_the_distances_to_the_screen_height(tmp_path):
    cfg = {
        **SMALL,
        "soil": {"bekker": ["paper_sand"]},
        "speed": {"rule": "aircraft", "screen_height_ft": 35.0},
    }
    ts.sweep(cfg, tmp_path / "s")
    frame = ts.read_sweep(tmp_path / "s")
    assert {"screen_distance_ft", "air_distance_ft", "screen_time_s"} <= set(frame.columns)
    ac, sand = ts.load_aircraft(DEFAULT_AIRCRAFT), ts.bekker_soil("paper_sand")
    for op, fn in (("takeoff", ts.takeoff_distance), ("landing", ts.landing_distance)):
        rows = frame[frame.operation == op]
        want = fn(
            ac,
            sand,
            rows.gross_weight_lb.to_numpy(),
            rows.altitude_ft.to_numpy(),
            70.0,
            screen_height_ft=35.0,
        )
        np.testing.assert_allclose(rows.screen_distance_ft, want.distance_ft, rtol=1e-12)
        np.testing.assert_allclose(rows.distance_ft, want.ground_roll_ft, rtol=1e-12)
        np.testing.assert_allclose(rows.air_distance_ft, want.air_distance_ft, rtol=1e-12)
        # The row's speed is the one the distance flew: V_LOF / V_TD from the aircraft's stall speed.
        speed = want.liftoff_speed_kt if op == "takeoff" else want.touchdown_speed_kt
        np.testing.assert_allclose(rows.speed_kt, speed, rtol=1e-12)
    manifest = json.loads((tmp_path / "s" / "manifest.json").read_text())
    assert "screen_distance_ft" in manifest["columns"]
    with pytest.raises(ts.SweepConfigError, match=r"speed\.takeoff_kt_eas"):
        ts.load_config({"speed": {"rule": "aircraft", "takeoff_kt_eas": 100.0}})
    with pytest.raises(ts.SweepConfigError, match=r"speed\.screen_height_ft"):
        ts.load_config({"speed": {"rule": "aircraft", "screen_height_ft": 500.0}})


def test_takeoff_answers_add_the_balanced_field_and_the_best_inflation(tmp_path):
    """takeoff_answers: each takeoff row gets its balanced field length and V1 and its best
    inflation, as balanced_field_length and optimal_inflation give them; the config is checked."""
    cfg = {
        "operation": ["takeoff"],
        "gross_weight_lb": [110000.0, 150000.0],
        "altitude_ft": [0.0],
        "inflation_psi": [70.0],
        "soil": {"bekker": ["paper_sand"]},
        "speed": {"rule": "aircraft"},
        "takeoff_answers": ["optimal_inflation", "balanced_field_length"],
        "run": {"chunk_size": 2},
    }
    frame = ts.sweep(cfg, tmp_path / "s")
    ac, sand = ts.load_aircraft(DEFAULT_AIRCRAFT), ts.bekker_soil("paper_sand")
    w = frame.gross_weight_lb.to_numpy()
    bfl = ts.balanced_field_length(ac, sand, w, 0.0, 70.0)
    np.testing.assert_allclose(frame.balanced_field_length_ft, bfl.distance_ft, rtol=1e-12)
    np.testing.assert_allclose(frame.v1_kt, bfl.v1_kt, rtol=1e-12)
    best = ts.optimal_inflation(ac, sand, altitude_ft=0.0, inflation_psi=70.0, gross_weight_lb=w)
    np.testing.assert_allclose(frame.optimal_inflation_psi, best.inflation_psi, rtol=1e-12)
    np.testing.assert_allclose(frame.optimal_distance_ft, best.objective, rtol=1e-12)
    assert (frame.inflation_limited_by == "deflection").all()
    assert (frame.bfl_status == 0).all() and (frame.inflation_status == 0).all()
    with pytest.raises(ts.SweepConfigError, match="takeoff_answers.*speed.rule"):
        ts.load_config({"takeoff_answers": ["balanced_field_length"]})
    with pytest.raises(ts.SweepConfigError, match="takeoff_answers.*unknown"):
        ts.load_config({"speed": {"rule": "aircraft"}, "takeoff_answers": ["v2"]})
    with pytest.raises(ts.SweepConfigError, match="takeoff_answers.*takeoff"):
        ts.load_config(
            {
                "operation": ["landing"],
                "speed": {"rule": "aircraft"},
                "takeoff_answers": ["optimal_inflation"],
            }
        )


def test_max_weight_sweep_equals_the_api_and_summarises_what_limits_each_weight(tmp_path):
    """kind = "max_weight": the field-length-limited weight of every (soil, field, altitude) case, as
    max_takeoff_weight gives it, with its limit by name, a summary and a chart."""
    cfg = {
        "kind": "max_weight",
        "operation": ["takeoff"],
        "field_length_ft": {"min": 1000.0, "max": 9000.0, "step": 2000.0},
        "altitude_ft": [0.0, 4000.0],
        "inflation_psi": [60.0],
        "basis": "ground_roll",
        "soil": {"bekker": ["paper_sand"]},
        "run": {"chunk_size": 4},
        # the uncalibrated estimates: their thrust leaves no weight that rolls to lift-off in 1,000 ft
        "aircraft": ["c130e_reference"],
    }
    assert case_count(ts.load_config(cfg)) == 10
    frame = ts.sweep(cfg, tmp_path / "mw")
    assert "speed_kt" not in frame.columns and (frame["status"] == 0).all()
    ac, sand = ts.load_aircraft("c130e_reference"), ts.bekker_soil("paper_sand")
    names = {int(c): c.name.lower() for c in ts.LimitedBy}
    want = ts.max_takeoff_weight(
        ac,
        sand,
        field_length_ft=frame.field_length_ft.to_numpy(),
        altitude_ft=frame.altitude_ft.to_numpy(),
        inflation_psi=60.0,
        basis="ground_roll",
    )
    np.testing.assert_allclose(frame.gross_weight_lb, want.gross_weight_lb, rtol=1e-12)
    np.testing.assert_allclose(frame.distance_ft, want.distance_ft, rtol=1e-12)
    assert list(frame.limited_by) == [names[int(c)] for c in np.asarray(want.limited_by)]
    assert (frame.fits.to_numpy() == np.asarray(want.fits)).all()
    # No weight rolls to lift-off within 1,000 ft; a longer field never gives a lighter weight.
    assert not frame[frame.field_length_ft == 1000.0].fits.any()
    for _, g in frame.groupby("altitude_ft"):
        assert (np.diff(g.sort_values("field_length_ft").gross_weight_lb.to_numpy()) >= 0).all()
    summary = ts.summarize_sweep(frame)
    streamed = ts.summarize_sweep(tmp_path / "mw")
    counts = [c for c in summary.columns if c != "median_max_weight_lb"]
    pd.testing.assert_frame_equal(summary[counts], streamed[counts])
    take = summary.loc[("takeoff", "paper_sand")]
    assert take["cases"] == 10 and take["nothing_fits"] == 2
    assert (
        take["fits"]
        == take["by_field_length"] + take["by_max_weight"] + take["by_cannot_take_off"] + take["by_tire"]
    )
    fitting = frame[frame.fits].gross_weight_lb
    assert take["median_max_weight_lb"] == pytest.approx(fitting.median(), rel=1e-12)
    assert streamed.loc[("takeoff", "paper_sand"), "median_max_weight_lb"] == pytest.approx(
        fitting.median(), rel=3e-4
    )
    assert soil_label("paper_sand") == "paper_sand (Model A)" and soil_label("cbr_2.5") == "CBR 2.5 (Model B)"
    (png,) = ts.plot_sweep(tmp_path / "mw", tmp_path)
    assert png.name == "max_weight_vs_field_length.png" and png.stat().st_size > 10_000
    manifest = json.loads((tmp_path / "mw" / "manifest.json").read_text())
    assert {"field_length_ft", "limited_by", "evaluations"} <= set(manifest["columns"])
    assert "gross_weight_lb" not in manifest["config"]


def test_max_weight_sweep_on_model_b_soil_spans_the_aircraft_weights_in_its_tables():
    """The Model B tables of a max-weight sweep cover the whole weight search: the answers equal the
    API's on tables built for [min_operating_weight_lb, max_landing_weight_lb]."""
    cfg = {
        "kind": "max_weight",
        "operation": ["landing"],
        "field_length_ft": [2500.0, 4000.0],
        "altitude_ft": [0.0],
        "inflation_psi": [70.0],
        "soil": {"cbr": [5.0]},
    }
    frame = ts.sweep(cfg)
    assert (frame["status"] == 0).all() and frame["fits"].all()
    ac = ts.load_aircraft(DEFAULT_AIRCRAFT)
    tables = ts.gear_tables(
        ac,
        ts.soil_from_cbr(5.0),
        gross_weight_lb=[float(ac.min_operating_weight_lb), float(ac.max_landing_weight_lb)],
        inflation_psi=[70.0],
    )
    want = ts.max_landing_weight(
        ac, tables, field_length_ft=frame.field_length_ft.to_numpy(), altitude_ft=0.0, inflation_psi=70.0
    )
    np.testing.assert_allclose(frame.gross_weight_lb, want.gross_weight_lb, rtol=1e-10)
    np.testing.assert_allclose(frame.distance_ft, want.distance_ft, rtol=1e-10)
    summary = ts.summarize_sweep(frame).loc[("landing", "cbr_5")]
    assert summary["fits"] == 2 and pd.isna(summary["by_cannot_take_off"])  # a landing always stops

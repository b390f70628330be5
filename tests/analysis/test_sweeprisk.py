"""The sweep's [uncertainty] section (tiresoil_jax.analysis._sweeprisk): its config checks, and its
columns against propagate on the same soils and conditions."""

import tomllib

import numpy as np
import pandas as pd
import pytest

import tiresoil_jax as ts
from tiresoil_jax.analysis import _sweeprisk
from tiresoil_jax.analysis._sweep import SweepConfigError, default_config_toml, load_config

WEIGHTS = [110e3, 130e3, 150e3]
UNCERTAINTY = {
    "samples": 64,
    "field_length_ft": 3000.0,
    "bekker_std": {"k_phi": "12%", "n": 0.05},
    "cbr_sigma_log": 0.1,
}
CFG = {
    "aircraft": ["c130e_calibrated"],
    "operation": ["takeoff"],
    "gross_weight_lb": WEIGHTS,
    "altitude_ft": [0.0],
    "inflation_psi": [60.0],
    "speed": {"rule": "aircraft"},
    "soil": {"cbr": [3.5], "bekker": ["paper_sand"]},
    "run": {"chunk_size": 3},  # one soil per chunk: propagate's own batch shape
    "uncertainty": UNCERTAINTY,
}


def test_sweep_columns_are_propagate_on_each_soil():
    """Each takeoff row's columns are propagate's Monte Carlo on its soil (k_phi 12 % = 3.96 and
    n +- 0.05 about the paper's sand; CBR 3.5 with sigma of log CBR 0.1), the same samples for
    every row: P(fits 3,000 ft) falls with weight, and the sweep's own screen distance is the
    median soil's."""
    frame = ts.sweep(CFG)
    ac = ts.load_aircraft("c130e_calibrated")
    for soil, dist in (
        (
            "paper_sand",
            ts.SoilDistribution.from_std(ts.bekker_soil("paper_sand"), {"k_phi": 0.12 * 33.0, "n": 0.05}),
        ),
        ("cbr_3.5", ts.SoilDistribution.from_cbr(3.5, 0.1)),
    ):
        rows = frame[frame.soil == soil]
        mc = ts.propagate(
            "distance",
            dist,
            aircraft=ac,
            gross_weight_lb=WEIGHTS,
            altitude_ft=0.0,
            inflation_psi=60.0,
            field_length_ft=3000.0,
            samples=64,
        )
        np.testing.assert_array_equal(rows.p_fits, mc.p_fits)
        np.testing.assert_allclose(rows.p90_screen_distance_ft, mc.percentiles[90.0], rtol=1e-12)
        np.testing.assert_allclose(rows.mean_screen_distance_ft, mc.mean, rtol=1e-12)
        np.testing.assert_allclose(rows.std_screen_distance_ft, mc.std, rtol=1e-9)
        np.testing.assert_array_equal(rows.uncertainty_status, 0)
        np.testing.assert_array_equal(rows.linear_check, -1)
        assert list(rows.p_fits) == sorted(rows.p_fits, reverse=True) and rows.p_fits.iloc[0] == 1.0
        # the median soil's distance: the sweep's own (Model B: through the CBR-axis tables, 5e-4)
        np.testing.assert_allclose(
            rows.screen_distance_ft, mc.deterministic, rtol=5e-4 if soil == "cbr_3.5" else 1e-12
        )


def test_landing_rows_get_nan_and_minus_one():
    u = load_config(CFG)["uncertainty"]
    chunk = pd.DataFrame(
        {"soil": ["paper_sand"] * 2, "gross_weight_lb": [1e5] * 2, "altitude_ft": 0.0, "inflation_psi": 60.0}
    )
    cols = _sweeprisk.columns(u, True, None, "bekker", chunk, None, 2, 50.0)
    assert set(cols) == set(_sweeprisk.UNCERTAINTY_COLUMNS)
    assert np.all(np.isnan(cols["p_fits"])) and np.all(cols["uncertainty_status"] == -1)


@pytest.mark.parametrize(
    "change, key, match",
    [
        ({"uncertainty": []}, "uncertainty", "must be a table"),
        ({"uncertainty": {**UNCERTAINTY, "sample": 4}}, "uncertainty.sample", "unknown field"),
        ({"speed": {"rule": "constant_cl"}}, "uncertainty", 'speed.rule = "aircraft"'),
        ({"operation": ["landing"]}, "uncertainty", '"takeoff" operation'),
        ({"uncertainty": {**UNCERTAINTY, "method": "exact"}}, "uncertainty.method", "unknown method"),
        ({"uncertainty": {**UNCERTAINTY, "samples": 0}}, "uncertainty.samples", r"integer in \[1"),
        (
            {"uncertainty": {**UNCERTAINTY, "samples": 100, "sampler": "sobol"}},
            "uncertainty.samples",
            "power of two",
        ),
        ({"uncertainty": {**UNCERTAINTY, "seed": -1}}, "uncertainty.seed", "integer"),
        (
            {"uncertainty": {k: v for k, v in UNCERTAINTY.items() if k != "field_length_ft"}},
            "uncertainty.field_length_ft",
            "field length",
        ),
        ({"uncertainty": {**UNCERTAINTY, "confidence": 1.0}}, "uncertainty.confidence", r"\(0, 1\)"),
        (
            {"uncertainty": {k: v for k, v in UNCERTAINTY.items() if k != "bekker_std"}},
            "uncertainty.bekker_std",
            "need their scatter",
        ),
        (
            {"uncertainty": {**UNCERTAINTY, "bekker_std": {"k_c": "10%"}}},
            "uncertainty.bekker_std",
            "k_c = 0.0 cannot scatter",
        ),
        (
            {"uncertainty": {**UNCERTAINTY, "bekker_std": {"k_phi": "much"}}},
            "uncertainty.bekker_std",
            "a percentage like",
        ),
        (
            {"uncertainty": {**UNCERTAINTY, "bekker_std": {"k_phi": True}}},
            "uncertainty.bekker_std",
            "a percentage like",
        ),
        (
            {"uncertainty": {**UNCERTAINTY, "bekker_std": {"phi": 1.0}}},
            "uncertainty.bekker_std",
            "unknown field 'phi'",
        ),
        (
            {"uncertainty": {**UNCERTAINTY, "cbr_sigma_log": "wide"}},
            "uncertainty.cbr_sigma_log",
            "sigma of log CBR",
        ),
        ({"soil": {"cbr": [2.0, 3.5]}}, "uncertainty.cbr_sigma_log", r"CBR 2: .* 50 % of its soils outside"),
    ],
)
def test_bad_sections_are_named(change, key, match):
    with pytest.raises(SweepConfigError, match=match) as err:
        load_config({**CFG, **change})
    assert key in str(err.value)


def test_write_config_documents_the_section_and_its_example_loads():
    text = default_config_toml()
    assert "# [uncertainty]" in text and "cbr_sigma_log" in text
    block = "\n".join(
        line[2:]
        for line in text.splitlines()
        if line.startswith("# ") and "=" in line and line[2:].split(" ")[0] in _sweeprisk.KEYS
    )
    section = tomllib.loads(block)
    assert section == _sweeprisk.EXAMPLE
    cfg = load_config({**CFG, "uncertainty": section})
    assert cfg["uncertainty"]["samples"] == 256 and cfg["uncertainty"]["method"] == "monte_carlo"

"""Decode accuracy against simulator truth: geometry, white balance, colour, linearity."""

from __future__ import annotations

import json

import pytest

from tests.conftest import CAPTURE_MATRIX, run_pipeline

# Runs in one test worker with the other users of its session fixture (./run test).
pytestmark = pytest.mark.xdist_group("matrix")


@pytest.fixture(scope="module")
def evaluation(simulated_matrix):
    truth_dir, decoded_dir = simulated_matrix
    result = run_pipeline(
        "eval", "decode", "--truth", truth_dir, "--decoded", decoded_dir, "--json"
    )
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    print(
        "\ncamera                illuminant  tilt   ΔE mean  ΔE max  limit mean  limit max"
        "  gap   neutral C*  reproj px  spine px"
    )
    for metrics in report["captures"].values():
        print(
            f"{metrics['camera']:21s} {metrics['illuminant']:10s} {metrics['tilt_deg']:5.1f}"
            f"  {metrics['delta_e2000_mean']:7.2f} {metrics['delta_e2000_max']:7.2f}"
            f"  {metrics['delta_e2000_mean_limit']:10.2f} {metrics['delta_e2000_max_limit']:9.2f}"
            f"  {metrics['delta_e2000_mean'] - metrics['delta_e2000_mean_limit']:5.2f}"
            f"  {metrics['neutral_chroma_max']:10.2f} {metrics['reprojection_rms_px']:9.2f}"
            f"  {metrics['spine_position_error_px']:8.2f}"
        )
    return report


def test_matrix_covers_both_cameras_three_illuminants_and_tilt(evaluation):
    captures = evaluation["captures"].values()
    assert {(m["camera"], m["illuminant"]) for m in captures} == set(CAPTURE_MATRIX)
    assert max(m["tilt_deg"] for m in captures) > 15.0


def test_geometry(evaluation):
    for stem, m in evaluation["captures"].items():
        assert m["reprojection_rms_px"] <= 0.5, stem
        assert m["spine_position_error_px"] <= 1.0, stem


def test_white_balance_keeps_held_out_neutrals_neutral(evaluation):
    for stem, m in evaluation["captures"].items():
        assert m["neutral_chroma_max"] <= 1.0, stem


def test_colour_close_to_the_physical_limit(evaluation):
    for stem, m in evaluation["captures"].items():
        assert m["colour_correction"] == "colorchecker:root_polynomial_2", stem
        assert m["delta_e2000_mean"] - m["delta_e2000_mean_limit"] <= 0.5, stem
        # The oracle is a bound for the same model: noise can only make us worse on average.
        assert m["delta_e2000_mean"] >= m["delta_e2000_mean_limit"] - 0.25, stem


def test_nikon_under_daylight_is_accurate(evaluation):
    nikon_d65 = [
        m
        for m in evaluation["captures"].values()
        if m["camera"].startswith("Nikon") and m["illuminant"] == "D65"
    ]
    assert nikon_d65 and nikon_d65[0]["delta_e2000_mean"] <= 2.5


def test_linearity_on_the_grey_ramp(evaluation):
    for stem, m in evaluation["captures"].items():
        assert m["linearity_r2_min"] >= 0.999, stem

"""Pigment models on synthetic compositing charts from measured paint (dissertation §5.4–5.6)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.evaluation.chart_eval import evaluate_charts, table_5_1
from pipeline.pigment.fitting import fit
from pipeline.pigment.km import layer_reflectance
from pipeline.pigment.objectives import Chart
from pipeline.pigment.paints import DEFAULT_PAINTS_CSV
from pipeline.pigment.prediction import predict

PAINTS = DEFAULT_PAINTS_CSV


@pytest.fixture(scope="module")
def paints():
    from pipeline.pigment.paints import d65_weights, read_paints

    measured = read_paints(PAINTS)
    return measured, d65_weights(measured.wavelengths_nm)


def test_kubelka_munk_limits():
    A, S, xi = np.array([0.3]), np.array([0.8]), np.array([0.6])
    assert layer_reflectance(A, S, 0.0, xi) == pytest.approx(xi, abs=1e-9)
    a = 1 + A / S
    assert layer_reflectance(A, S, 1e3, xi) == pytest.approx(a - np.sqrt(a * a - 1), abs=1e-9)


@pytest.mark.slow
def test_hold_one_out_against_table_5_1(monkeypatch):
    """N = 8, chart seeds 1–3 (mean ΔE76), K = 3 (the choice of K per chart is
    ``eval charts``' matter, ~10 min: here its honesty is tested on a small chart), printed
    like Table 5.1."""
    monkeypatch.setenv("PIPELINE_JOBS", "2")  # six charts: the longest test, on both cores
    result = evaluate_charts(PAINTS, n=8, k=3)
    print("\nhold-one-out ΔE76, N = 8, chart seeds 1-3 (mean):\n" + table_5_1(result))
    de = {
        c: {m: result["de76"][c][m]["all"] for m in ("alpha", "rbf", "km")}
        for c in ("thin", "thick")
    }
    assert de["thin"]["km"] <= 1.0 and de["thin"]["rbf"] <= 1.5
    assert de["thin"]["alpha"] > max(de["thin"]["km"], de["thin"]["rbf"])
    assert de["thick"]["rbf"] <= 5.0 and de["thick"]["km"] <= 6.0
    assert de["thick"]["alpha"] > max(de["thick"]["km"], de["thick"]["rbf"])


def _hue(Lab: np.ndarray) -> float:
    return float(np.degrees(np.arctan2(Lab[..., 2], Lab[..., 1])))


def test_km_reproduces_its_chart_and_glazes_yellow_over_blue(paints):
    from pipeline.pigment.paints import THICKNESS, synthetic_chart

    measured, weights = paints
    thin = synthetic_chart(measured, 8, THICKNESS["thin"], 1, weights)
    chart = Chart(thin.B, thin.C, thin.S)
    model = fit(chart, "km", weights=weights, k=3)
    bg, fg = np.repeat(thin.B, 8, axis=0), np.tile(thin.B, (8, 1))
    error = np.linalg.norm(predict(model, fg, bg) - thin.C.reshape(-1, 3), axis=1).mean()
    print(f"\nKM on its own thin chart: mean ΔE76 {error:.2f}")
    assert error <= 1.0
    # The model serialises to JSON and predicts the same from it.
    again = json.loads(json.dumps(model))
    assert np.allclose(predict(again, fg[:5], bg[:5]), predict(model, fg[:5], bg[:5]))

    thick = synthetic_chart(measured, 8, THICKNESS["thick"], 1, weights)
    yellow = int(np.argmax(thick.B[:, 2]))  # largest b*
    blue = int(np.argmin(thick.B[:, 2]))  # smallest b*
    truth = thick.C[blue, yellow]
    others = Chart(thick.B, thick.C, thick.S)
    hue_error = {}
    for method in ("km", "alpha"):
        # K fixed: the choice of K is test_km_primaries_are_chosen_on_the_training_chart_alone's.
        kwargs = {"weights": weights, "k": 3} if method == "km" else {}
        guess = predict(fit(others, method, **kwargs), thick.B[yellow], thick.B[blue])
        hue_error[method] = abs((_hue(guess) - _hue(truth) + 180) % 360 - 180)
    print(
        f"yellow over blue (thick): hue angle error KM {hue_error['km']:.1f}°, "
        f"alpha {hue_error['alpha']:.1f}°"
    )
    assert hue_error["km"] < hue_error["alpha"]


def test_km_with_four_primaries_finds_its_own_proportions(paints):
    """K is configurable; with K = 4 many proportions give one colour, and the inversion's
    sum-to-one prior (Eq. 5.13's, reused in Eq. 5.18) must pick those the chart was fitted
    with. Without it this model reproduced its thick chart 7.4 ΔE76 off (0.66 with its
    fitted proportions)."""
    from pipeline.pigment.paints import THICKNESS, synthetic_chart

    measured, weights = paints
    thick = synthetic_chart(measured, 8, THICKNESS["thick"], 1, weights)
    model = fit(Chart(thick.B, thick.C, thick.S), "km", weights=weights, k=4)
    bg, fg = np.repeat(thick.B, 8, axis=0), np.tile(thick.B, (8, 1))
    error = np.linalg.norm(predict(model, fg, bg) - thick.C.reshape(-1, 3), axis=1).mean()
    print(f"\nKM (K = 4) on its own thick chart: mean ΔE76 {error:.2f}")
    assert np.array(model["m"]).shape == (8, 4)
    assert error <= 2.5


def test_km_with_four_primaries_predicts_a_held_out_white(paints):
    """Thin chart seed 1's pigment 6 is 63 % titanium white: inside the other seven's
    colour gamut, far from their scattering. Held out, its one colour must be inverted to
    proportions of the scale the chart was fitted with. With the sum to one held softly
    (w_sum = 1.5) the seven's fitted sums drifted to 0.81–1.10, the inversion took another
    scale and its 15 composites missed by 15.2 ΔE76 on average (max 23.1); held to one,
    0.73 (max 3.5)."""
    from pipeline.pigment.paints import THICKNESS, synthetic_chart

    measured, weights = paints
    thin = synthetic_chart(measured, 8, THICKNESS["thin"], 1, weights)
    chart, white = Chart(thin.B, thin.C, thin.S), 6
    model = fit(chart.without(white), "km", weights=weights, k=4)
    bg, fg, truth = chart.held_out(white)
    error = np.linalg.norm(predict(model, fg, bg) - truth, axis=1)
    sums = np.array(model["m"]).sum(axis=1)
    print(f"\nheld-out white, K = 4: mean ΔE76 {error.mean():.2f}, max {error.max():.2f}")
    assert np.abs(sums - 1).max() < 0.01
    assert error.mean() < 2.0


def test_km_bulk_table_follows_the_per_query_solve(paints, monkeypatch):
    """Above BULK_QUERIES pairs, KM proportions come from a Lab table and the spectra are
    composited in float32: measured against the per-query solve on the same pairs."""
    from pipeline.pigment import prediction
    from pipeline.pigment.paints import THICKNESS, synthetic_chart

    measured, weights = paints
    thin = synthetic_chart(measured, 8, THICKNESS["thin"], 1, weights)
    model = fit(Chart(thin.B, thin.C, thin.S), "km", weights=weights, k=3)
    colours = np.concatenate([thin.B, thin.C.reshape(-1, 3)])
    pick = np.random.default_rng(0).integers(0, len(colours), (prediction.BULK_QUERIES + 1, 2))
    fg, bg = colours[pick[:, 0]], colours[pick[:, 1]]
    bulk = predict(model, fg, bg, refine=False)
    monkeypatch.setattr(prediction, "BULK_QUERIES", len(fg))
    exact = predict(model, fg, bg, refine=False)
    error = np.linalg.norm(bulk - exact, axis=1)
    print(
        f"\nKM bulk (33³ Lab table, float32) vs per-query on {len(fg)} chart-colour pairs: "
        f"ΔE76 mean {error.mean():.2f}, p95 {np.percentile(error, 95):.2f}, max {error.max():.2f}"
    )
    assert error.mean() <= 1.0 and error.max() <= 4.0


def test_unknown_model_is_refused():
    with pytest.raises(ValueError, match="unknown pigment model 'oil'"):
        fit(Chart(np.zeros((2, 3)), np.zeros((2, 2, 3)), np.zeros(3)), "oil")


@pytest.mark.slow  # two fits with the K choice's hold-one-out: ≈ 30 s
def test_km_primaries_are_chosen_on_the_training_chart_alone(paints):
    """K is chosen by a hold-one-out on the chart a model is fitted on: scrambling the cells
    of the pigment an evaluation holds out changes neither the K chosen without it nor the
    model; the choice is the candidate with the lowest validation error, and every
    candidate's is recorded."""
    from pipeline.pigment.fitting import K_CANDIDATES
    from pipeline.pigment.paints import THICKNESS, synthetic_chart

    measured, weights = paints
    table = synthetic_chart(measured, 5, THICKNESS["thin"], 4, weights)
    chart = Chart(table.B, table.C, table.S)
    model = fit(chart.without(0), "km", weights=weights, restarts=2)
    errors = {int(k): e for k, e in model["k_validation"].items()}
    print(f"\nvalidation ΔE76 per K on a 4-pigment chart: {errors}; chosen K = {model['k']}")
    assert set(errors) == set(K_CANDIDATES) and model["k"] == min(errors, key=errors.get)
    scrambled = chart.C.copy()
    scrambled[0, :], scrambled[:, 0] = scrambled[0, ::-1], scrambled[::-1, 0]
    other = Chart(chart.B, scrambled, chart.S)
    assert fit(other.without(0), "km", weights=weights, restarts=2) == model


def test_km_primaries_setting():
    from pipeline.errors import InputError
    from pipeline.pigment.fitting import km_primaries

    assert km_primaries("auto") is None and km_primaries(4) == 4 and km_primaries("3") == 3
    for bad in (0, 7, "four", 2.5, True):
        with pytest.raises(InputError, match="set auto or a whole number 1-6"):
            km_primaries(bad)


def test_band_floor_is_what_averaging_the_paints_over_bands_loses(paints):
    """`eval charts`' band floor: the chart from its own paints' K and S averaged over L
    bands. Exact at the measured resolution, falling as bands are added, and at §5.5.3's
    eight bands several ΔE76 on a thick chart."""
    from pipeline.evaluation.chart_eval import band_floor
    from pipeline.pigment.paints import THICKNESS, synthetic_chart

    measured, weights = paints
    table = synthetic_chart(measured, 6, THICKNESS["thick"], 2, weights)
    floor = {n: band_floor(measured, table, weights, n) for n in (8, 16, 19, 38)}
    assert floor[38] < 1e-9
    assert floor[8] > floor[16] > floor[19] > 0
    assert floor[8] > 3.0


def test_eval_charts_refuses_bands_the_paints_do_not_have():
    import subprocess
    import sys

    for bad in ("2", "39"):
        result = subprocess.run(
            [sys.executable, "-m", "pipeline", "eval", "charts", "--bands", bad],
            capture_output=True,
            text=True,
        )
        assert result.returncode == 2
        assert result.stderr.strip().splitlines() == [
            f"error: --bands: {bad} bands; give 3-38 (the paints are measured at 38 wavelengths)"
        ]

"""``eval spines``: the vectorize stage's spines against the simulator's true spines."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from pipeline.errors import InputError
from pipeline.evaluation.vectorize_eval import end_errors, evaluate_spines
from tests.conftest import run_pipeline


def test_end_errors_pair_the_ends_and_measure_a_shortened_spine():
    t = np.linspace(0.0, 1.0, 200)
    truth = np.stack([300.0 * t, 40.0 * np.sin(3.0 * t)], axis=1)
    assert end_errors(truth, truth) == (0.0, 0.0)
    assert end_errors(truth[::-1], truth) == (0.0, 0.0)
    cut = truth[:-50]  # stops 50 samples (≈ 76 px of arc) short of the true end
    gap = float(np.linalg.norm(truth[-1] - truth[-51]))
    assert end_errors(cut, truth) == pytest.approx((0.0, gap))
    assert end_errors(cut[::-1], truth) == pytest.approx((gap, 0.0))  # the spine's own first end


@pytest.mark.xdist_group("builds")  # in the worker that holds the sample builds
def test_eval_spines_measures_every_vectorised_exemplar_of_the_sample(sample_builds, tmp_path):
    clone = sample_builds["a"][0]
    result = run_pipeline("eval", "spines", "--json", cwd=clone)
    assert result.returncode == 0, result.stderr
    measured = json.loads(result.stdout)
    print("\neval spines (the suite's sample clone):")
    for name, summary in sorted(measured.items()):
        ends, distance = summary["end_error_px"], summary["mean_distance_px"]
        print(f"  {name}: end error {ends}, mean distance {distance}")
    for name in ("charcoal", "vine"):
        folders = list((clone / "processed" / "vectorize" / name).glob("*/vector.json"))
        assert measured[name]["exemplars"] == len(folders) == len(measured[name]["per_exemplar"])
    # Brush spines lie on the true brush path (test_mask_vectorize.py holds them to it).
    assert measured["charcoal"]["mean_distance_px"]["median"] < 3.0
    # The vine's spines stop where its end curl begins (curl_radius; the proposal alone
    # ran 21-28 px on into the curl) and follow its stem between the leaves.
    assert measured["vine"]["end_error_px"]["median"] < 12.0
    assert measured["vine"]["mean_distance_px"]["median"] < 4.5
    bad = run_pipeline("eval", "spines", "--library", "nope", cwd=clone)
    assert bad.returncode == 2 and bad.stderr.startswith("error: params.yaml: no library")
    # A vector.json that is not JSON (a stage killed mid-write by hand) is named, not a
    # traceback; the clone itself is left as built.
    one = next((clone / "processed" / "mask" / "vine").glob("*/exemplar.json")).parent
    shutil.copytree(one, tmp_path / "mask" / one.name)
    (tmp_path / "vectorize" / one.name).mkdir(parents=True)
    (tmp_path / "vectorize" / one.name / "vector.json").write_text("{not json")
    with pytest.raises(InputError, match=r"vector\.json: unreadable.*re-run the vectorize"):
        evaluate_spines(tmp_path / "mask", tmp_path / "vectorize", clone / "raw" / "sample")

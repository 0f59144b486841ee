"""Reproducibility: the simulator is deterministic; the DVC pipeline runs in a fresh clone."""

from __future__ import annotations

import pytest

from pipeline.hashing import sha256_tree
from pipeline.simulate.capture import simulate_capture
from tests.conftest import dvc


@pytest.mark.slow
def test_two_generations_are_byte_identical(tmp_path):
    for name in ("a", "b"):
        simulate_capture(
            tmp_path / name,
            medium="watercolour",
            seed=42,
            illuminant="FL2",
            camera="Sigma SDMerill (NPL)",
        )
    first, second = sha256_tree(tmp_path / "a"), sha256_tree(tmp_path / "b")
    assert len(first) == 2 + 2 * 16  # DNG, truth JSON, mask and alpha per exemplar
    assert first == second


@pytest.mark.slow
def test_another_seed_gives_another_capture(tmp_path):
    a = simulate_capture(tmp_path, medium="charcoal", seed=1)
    b = simulate_capture(tmp_path, medium="charcoal", seed=2)
    assert a.read_bytes() != b.read_bytes()


@pytest.mark.xdist_group("builds")  # in the worker that holds the sample builds
def test_dvc_repro_in_a_fresh_clone(sample_builds):
    """``pipeline repro`` in a fresh git clone runs every stage; a second ``dvc repro`` runs
    none (what it recorded is what DVC would have)."""
    clone, first, _ = sample_builds["a"]
    for stage in (
        "sample",
        "decode@sample",
        "mask@charcoal",
        "vectorize@charcoal",
        "precompute@charcoal",
        "release@charcoal",
        "release@vine",
        "charts@acrylic_thin",
        "release_pigment@acrylic_thin",
        "interactions@smear",
        "smudges@smudge",
        "release_smear@smear",
        "release_smudge@smudge",
    ):
        assert f"{stage}: done in" in first, stage
    # charcoal, the vine, the chart, the smear sheet, the smudge sheet before and after
    assert len(list((clone / "processed" / "decode" / "sample").glob("*.exr"))) == 6
    vectors = list((clone / "processed" / "vectorize" / "charcoal").glob("*/vector.json"))
    assert len(vectors) == 16
    second = dvc("repro", cwd=clone)
    assert "Running stage" not in second
    assert "up to date" in dvc("status", cwd=clone)

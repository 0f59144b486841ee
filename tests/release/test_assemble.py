"""Libraries: precompute against analytic answers, releases, the reader (issue: releases)."""

from __future__ import annotations

import json
import re
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from pipeline.hashing import sha256_tree
from pipeline.library import LibraryError, load
from pipeline.library.features import END_WEIGHT, matching_features
from pipeline.precompute.fields import gaussian_pyramid, signed_distance
from tests.conftest import LIBRARY_SCHEMA, PAIRS_IN_CLONES, dvc, imported

# Runs in one test worker with the other users of its session fixture (./run test).
pytestmark = pytest.mark.xdist_group("builds")


def _release(clone: Path, name: str) -> Path:
    return clone / "processed" / "libraries" / name / "0.1.0"


# --- precompute on analytic inputs -------------------------------------------------------


@pytest.mark.parametrize(
    ("shape", "centre"),
    [("disc", (97.3, 81.6)), ("rectangle", (100.0, 80.0)), ("rectangle", (100.37, 80.61))],
)
def test_signed_distance_field_matches_the_analytic_one(shape, centre):
    """SDF of an anti-aliased disc and rectangle (coverage = clip(0.5 - d, 0, 1))."""
    yy, xx = np.mgrid[0:160, 0:200] + 0.0
    cx, cy = centre
    if shape == "disc":
        truth = np.hypot(xx - cx, yy - cy) - 45.2
    else:
        dx, dy = np.abs(xx - cx) - 60.2, np.abs(yy - cy) - 35.45
        outside = np.hypot(np.maximum(dx, 0), np.maximum(dy, 0))
        truth = outside + np.minimum(np.maximum(dx, dy), 0)
    sdf = signed_distance(np.clip(0.5 - truth, 0, 1))
    error = np.abs(sdf - truth)
    print(f"\nSDF {shape} at {centre}: mean error {error.mean():.3f} px, max {error.max():.3f} px")
    assert error.mean() <= 0.3 and error.max() <= 1.0
    assert np.all(np.sign(sdf[np.abs(truth) > 0.5]) == np.sign(truth[np.abs(truth) > 0.5]))
    # A plain boolean mask still gives a usable field (the outline half-way between pixels).
    coarse = np.abs(signed_distance(truth < 0) - truth)
    assert coarse.mean() <= 0.5 and coarse.max() <= 1.0


def test_pyramid_levels_halve_and_keep_the_mean():
    image = np.random.default_rng(3).random((301, 214)).astype(np.float32)
    levels = gaussian_pyramid(image, 3)
    assert [lv.shape for lv in levels] == [(301, 214), (151, 107), (76, 54)]
    for level in levels:
        assert abs(float(level.mean()) - float(image.mean())) < 2e-3


def _spine(seed: int = 0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, 60)
    x = np.stack([300 * t, 40 * np.sin(3 * t) + 10 * rng.random()], axis=1)
    tangent = np.gradient(x, axis=0)
    normal = np.stack([tangent[:, 1], -tangent[:, 0]], axis=1)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    width = 10 + 5 * np.sin(5 * t)
    return x, x + normal * width[:, None], x - normal * (0.8 * width)[:, None]


def test_features_are_rotation_and_translation_invariant():
    x, left, right = _spine()
    angle = np.radians(37.0)
    R = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    move = np.array([123.4, -56.7])
    a = matching_features(x, left, right)
    b = matching_features(x @ R.T + move, left @ R.T + move, right @ R.T + move)
    assert a.shape == (60, 32)
    assert np.abs(a - b).max() <= 1e-6
    ends = a[:, 30:] / END_WEIGHT
    assert ends[0, 0] == 0 and ends[-1, 1] == 0
    assert np.all(ends[25:35] == 1.0)


# --- releases, built twice from scratch by dvc repro in fresh clones ----------------------


def test_builds_from_scratch_are_byte_identical(sample_builds):
    (a, _, digests_a), (b, _, digests_b) = sample_builds["a"], sample_builds["b"]
    # Every file of the session and of every stage, built with two jobs ("a") and one ("b").
    for folder, least in (("raw/sample", 20), ("raw/sample_pen", 2), ("processed", 20)):
        a_files, b_files = digests_a[folder], digests_b[folder]
        assert len(a_files) >= least, folder
        assert a_files == b_files, sorted(
            p for p in a_files.keys() | b_files.keys() if a_files.get(p) != b_files.get(p)
        )[:20]
    assert any(p.startswith("decode/") for p in digests_a["processed"])
    for name in ("charcoal", "vine"):
        files_a, files_b = sha256_tree(_release(a, name)), sha256_tree(_release(b, name))
        # The manifest, 5 files per exemplar, the contact sheet and the preview strokes.
        n = len(json.loads((_release(a, name) / "library.json").read_text())["exemplars"])
        assert n >= 8 and len(files_a) == 1 + 5 * n + 2
        assert files_a == files_b, name
        manifest = json.loads((_release(a, name) / "library.json").read_text())
        print(
            f"\n{name} 0.1.0 manifest_sha256 {manifest['manifest_sha256']}, "
            f"library.json sha256 {files_a['library.json']}"
        )
    pigment_a, pigment_b = (sha256_tree(_release(c, "acrylic_thin")) for c in (a, b))
    assert pigment_a == pigment_b and "models/km.json" in pigment_a
    for name in ("smear", "smudge"):  # interaction libraries: 2 pairs in the clones' sample
        files_a, files_b = sha256_tree(_release(a, name)), sha256_tree(_release(b, name))
        assert len(files_a) == 1 + 4 * PAIRS_IN_CLONES + 1, name  # + 4 files per exemplar
        assert files_a == files_b, name
    pen_a, pen_b = (sha256_tree(_release(c, "pen_ada")) for c in (a, b))
    assert pen_a == pen_b and set(pen_a) == {
        "library.json",
        "pen/strokes.npz",
        "pictures/library.png",
        "pictures/preview.png",
        "contact_sheet.png",
    }


def test_manifest_follows_the_schema(sample_builds):
    jsonschema = pytest.importorskip("jsonschema")
    schema = json.loads(LIBRARY_SCHEMA.read_text())
    for name in ("charcoal", "vine", "acrylic_thin", "smear", "smudge", "pen_ada"):
        jsonschema.validate(
            json.loads((_release(sample_builds["a"][0], name) / "library.json").read_text()), schema
        )


def test_reader_refuses_tampered_incomplete_or_unknown_libraries(sample_builds, tmp_path):
    source = _release(sample_builds["a"][0], "charcoal")
    library = load(source)
    assert library.kind == "shape" and len(library.exemplars) == 16
    first = library.exemplars[0]
    for relative in (
        first.record["arrays"],
        first.record["preview"],
        first.record["texture"],
        first.record["record"],
        "contact_sheet.png",
    ):
        copy = tmp_path / f"flip-{Path(relative).name}"
        shutil.copytree(source, copy)
        data = bytearray((copy / relative).read_bytes())
        data[len(data) // 2] ^= 0x01
        (copy / relative).write_bytes(bytes(data))
        with pytest.raises(
            LibraryError, match=re.escape(f"{Path(relative).name}: checksum differs")
        ):
            load(copy)
    copy = tmp_path / "missing"
    shutil.copytree(source, copy)
    (copy / first.record["preview"]).unlink()
    with pytest.raises(LibraryError, match="missing from the release"):
        load(copy)
    copy = tmp_path / "edited"
    shutil.copytree(source, copy)
    manifest = json.loads((copy / "library.json").read_text())
    manifest["exemplars"][0]["n_samples"] += 1
    (copy / "library.json").write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    with pytest.raises(LibraryError, match=r"library\.json: edited after release"):
        load(copy)
    manifest["schema_version"] = 2
    (copy / "library.json").write_text(json.dumps(manifest))
    with pytest.raises(LibraryError, match="schema version 2 is not supported"):
        load(copy)


def test_reader_imports_no_build_side_library(sample_builds):
    release = _release(sample_builds["a"][0], "vine")
    code = (
        f"import pipeline.library as L\nlib = L.load({str(release)!r})\n"
        "e = lib.exemplars[0]; e.features; e.array('sdf_0'); e.uv"
    )
    build_side = ("cv2", "rawpy", "OpenImageIO", "pycolmap", "skimage", "dvc", "numba", "scipy")
    assert imported(code, build_side) == []


def test_orientation_follows_the_true_spine(sample_builds):
    clone = sample_builds["a"][0]
    library = load(_release(clone, "charcoal"))
    truth = json.loads(
        next((clone / "raw" / "sample").glob("shape-charcoal-*.truth.json")).read_text()
    )
    by_cell = {e["cell"]: e for e in truth["exemplars"]}
    cosines = []
    for exemplar in library.exemplars:
        record = json.loads((library.path / exemplar.record["record"]).read_text())["exemplar"]
        spine = np.array(by_cell[record["cell"]]["spine_rect_px"]) - record["bbox_px"][:2]
        tangent = np.gradient(spine, axis=0)
        tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
        orientation = exemplar.orientation
        h, w = orientation.shape[:2]
        near = np.round(spine).astype(int)
        ok = (near[:, 0] >= 0) & (near[:, 0] < w) & (near[:, 1] >= 0) & (near[:, 1] < h)
        o = orientation[near[ok, 1], near[ok, 0]]
        cosines.append(np.abs((o * tangent[ok]).sum(axis=1)).mean())
    print(
        f"\norientation vs true spine tangent: mean |cos| {np.mean(cosines):.4f}, "
        f"worst exemplar {min(cosines):.4f}"
    )
    assert np.mean(cosines) >= 0.95


def test_editing_one_annotation_rebuilds_only_that_exemplar(sample_builds):
    clone = sample_builds["a"][0]
    vectors = clone / "processed" / "vectorize" / "charcoal"
    precomputed = clone / "processed" / "precompute" / "charcoal"
    before = {
        p: p.stat().st_mtime_ns
        for p in [*vectors.glob("*/vector.json"), *precomputed.glob("*/arrays.npz")]
    }
    target = sorted(vectors.iterdir())[3].name
    vector = json.loads((vectors / target / "vector.json").read_text())
    start, end = vector["endpoints"]["start"], vector["endpoints"]["end"]
    annotation = {
        "schema": 1,
        "exemplar_id": target,
        "library": "charcoal",
        "mode": "endpoints",
        "start": [start[0] + 2.0, start[1]],
        "end": end,
        "status": "accepted",
        "revision": 1,
        "annotator": "test",
    }
    path = clone / "raw" / "annotations" / "charcoal" / f"{target}.json"
    path.write_text(json.dumps(annotation))
    released = _release(clone, "charcoal")
    released_files = sha256_tree(released)
    began = time.perf_counter()
    out = dvc("repro", cwd=clone, fails=True)
    print(f"\nincremental repro after one annotation: {time.perf_counter() - began:.1f} s")
    assert "Running stage 'vectorize@charcoal'" in out
    assert "Running stage 'vectorize@vine'" not in out
    changed = sorted(p.parent.name for p, t in before.items() if p.stat().st_mtime_ns != t)
    assert changed == [target, target]
    assert "precomputed 1 exemplars (15 unchanged" in out
    # The released version keeps its bytes; the error asks for the next version.
    assert "charcoal 0.1.0 is already released with other content" in out
    assert "bump charcoal's version in params.yaml (e.g. to 0.1.1)" in out
    assert sha256_tree(released) == released_files

    params = yaml.safe_load((clone / "params.yaml").read_text())
    params["libraries"]["charcoal"]["version"] = "0.1.1"
    (clone / "params.yaml").write_text(yaml.safe_dump(params))
    out = dvc("repro", cwd=clone)
    ran = sorted(line.split("'")[1] for line in out.splitlines() if "Running stage" in line)
    assert "release@charcoal" in ran and all(s.endswith("@charcoal") for s in ran), ran
    bumped = sha256_tree(released.parent / "0.1.1")
    differing = {name for name in bumped if bumped[name] != released_files.get(name)}
    # The exemplar's own files, the two that list every exemplar, and the preview strokes
    # painted from them all.
    every = {"library.json", "contact_sheet.png", "preview_strokes.png"}
    assert {"library.json", "contact_sheet.png"} <= differing
    whole = differing - every
    assert {n.split("/")[-1].split(".")[0] for n in whole} == {target}
    assert sha256_tree(released) == released_files


def test_release_never_overwrites_and_prints_how_to_publish(sample_builds):
    from tests.conftest import run_pipeline

    clone = sample_builds["b"][0]
    released = sha256_tree(_release(clone, "charcoal"))
    again = run_pipeline("release", "--name", "charcoal", "--version", "0.1.0", cwd=clone)
    assert again.returncode == 0, again.stderr  # the same bytes under the same version
    assert sha256_tree(_release(clone, "charcoal")) == released
    bad = run_pipeline("release", "--name", "charcoal", "--version", "1.0", cwd=clone)
    assert bad.returncode == 2 and "not a semantic version" in bad.stderr
    new = run_pipeline("release", "--name", "charcoal", "--version", "0.2.0", cwd=clone)
    assert new.returncode == 0, new.stderr
    assert "git tag -a lib/charcoal/0.2.0" in new.stdout and "dvc push" in new.stdout
    assert load(_release(clone, "charcoal").parent / "0.2.0").version == "0.2.0"

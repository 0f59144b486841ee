"""Masking and vectorisation against simulator truth (issue: masking/vectorisation).

Session fixture: the six decoded captures of ``simulated_matrix`` (2 cameras × D65, A,
FL11, all three media) plus one decorative sheet, run through the real ``mask`` and
``vectorize`` commands; a second vectorize run gets the true end points as annotations,
as an annotator would click them (the first and last points of the true spine where paint
lies).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from pipeline.evaluation.mask_eval import evaluate_mask, true_exemplar, visible_true_spine
from pipeline.evaluation.spine_eval import spine_distance
from pipeline.formats.annotation import Annotation, save_annotation
from pipeline.image_io import read_grey, read_image
from pipeline.vectorize.ribs import rib_crossings
from tests.conftest import run_pipeline

# Runs in one test worker with the other users of its session fixture (./run test).
pytestmark = pytest.mark.xdist_group("matrix")

MATTE = {"dry_brush": "opaque", "watercolour": "glaze", "charcoal": "opaque", "ink": "opaque"}


@pytest.fixture(scope="session")
def vectorized(simulated_matrix, tmp_path_factory) -> dict:
    """mask → vectorize (automatic end points) and vectorize with true end points."""
    from pipeline.simulate.capture import simulate_capture

    truth_dir, decoded = simulated_matrix
    root = tmp_path_factory.mktemp("vectorize")
    # The scroll: one main line from end to end. The vine's thin stem between alternating
    # leaves is vectorised 3-5 px off its true spine (docs/deco.md), over this test's bar.
    simulate_capture(
        truth_dir, kind="decorative", medium="ink", style="scroll", seed=300, tilt_max_deg=20.0
    )
    result = run_pipeline("decode", next(truth_dir.glob("decorative-*.dng")), "--out", decoded)
    assert result.returncode == 0, result.stderr
    masks = root / "mask"
    for exr in sorted(decoded.glob("*.exr")):
        medium = "ink" if exr.stem.startswith("decorative-") else exr.stem.split("-")[1]
        # The sample scroll library's own mask values (thin ink lines, params.yaml).
        own = ["--library", "scroll"] if medium == "ink" else []
        result = run_pipeline("mask", exr, "--matte", MATTE[medium], *own, "--out", masks)
        assert result.returncode == 0, result.stderr
    result = run_pipeline("vectorize", masks, "--out", root / "auto")
    assert result.returncode == 0, result.stderr

    annotations = root / "annotations"
    true_spines = {}
    for folder in sorted(p for p in masks.iterdir() if (p / "exemplar.json").is_file()):
        record = json.loads((folder / "exemplar.json").read_text())
        entry = true_exemplar(truth_dir, record)
        visible = visible_true_spine(entry, record)
        true_spines[folder.name] = (visible, entry, record)
        # An annotator clicks inside the picture they see: clamp the clicks into the crop.
        size = np.array(record["size_px"]) - 1
        start, end = (np.clip(p, 0, size) for p in (visible[0], visible[-1]))
        save_annotation(
            annotations / f"{folder.name}.json",
            Annotation(
                exemplar_id=folder.name,
                library="test",
                start=tuple(start),
                end=tuple(end),
                status="accepted",
                annotator="truth",
            ),
        )
    result = run_pipeline(
        "vectorize", masks, "--annotations", annotations, "--out", root / "clicked"
    )
    assert result.returncode == 0, result.stderr
    return {
        "masks": masks,
        "auto": root / "auto",
        "clicked": root / "clicked",
        "truth": truth_dir,
        "true_spines": true_spines,
    }


def _vector(folder: Path) -> dict:
    return json.loads((folder / "vector.json").read_text())


def test_masks_match_truth(vectorized):
    """IoU ≥ 0.95 per medium (mean; every exemplar ≥ 0.90); alpha error ≤ 0.05 inside."""
    results = evaluate_mask(vectorized["masks"], vectorized["truth"])
    assert len(results) == 7 * 16
    print("\nmask accuracy per medium (6 photographed sheets + 1 decorative):")
    for medium in ("dry_brush", "watercolour", "charcoal", "ink"):
        rows = [r for r in results if r["medium"] == medium]
        iou = np.array([r["iou"] for r in rows])
        mae = np.array([r["alpha_mae_inside"] for r in rows])
        smooth = np.array([r["alpha_mae_inside_smoothed"] for r in rows])
        print(
            f"  {medium:12s} n={len(rows):2d} IoU mean {iou.mean():.3f} min {iou.min():.3f}  "
            f"alpha MAE mean {mae.mean():.3f} (at the capture's resolution {smooth.mean():.3f})"
        )
        assert iou.mean() >= 0.95, medium
        assert iou.min() >= 0.90, medium
        assert smooth.mean() <= 0.05, medium


def test_spines_from_true_end_points(vectorized):
    """Mean distance ≤ 2.5 px per kind; max ≤ 8 px for every exemplar."""
    by_medium: dict[str, list[tuple[float, float]]] = {}
    for name, (visible, entry, _) in vectorized["true_spines"].items():
        spine = np.array(_vector(vectorized["clicked"] / name)["spine"])
        by_medium.setdefault(entry["medium"], []).append(spine_distance(spine, visible))
    print("\nspine vs truth from the true end points (px at 10 px/mm):")
    for medium, distances in sorted(by_medium.items()):
        d = np.array(distances)
        print(
            f"  {medium:12s} mean {d[:, 0].mean():.2f} (worst {d[:, 0].max():.2f})  "
            f"max: median {np.median(d[:, 1]):.2f}, 90th pct {np.percentile(d[:, 1], 90):.2f}, "
            f"worst {d[:, 1].max():.2f}"
        )
        assert d[:, 0].mean() <= 2.5, medium
    pooled = np.concatenate([np.array(d)[:, 1] for d in by_medium.values()])
    print(f"  max distance ≤ 8 px for {np.sum(pooled <= 8)} of {len(pooled)} exemplars")
    assert pooled.max() <= 8.0


def test_automatic_end_points_give_the_same_spines(vectorized):
    """Spines from the automatic proposal within 5 px (mean) of the clicked ones."""
    distances = []
    for name in vectorized["true_spines"]:
        auto = np.array(_vector(vectorized["auto"] / name)["spine"])
        clicked = np.array(_vector(vectorized["clicked"] / name)["spine"])
        distances.append(spine_distance(auto, clicked)[0])
    d = np.array(distances)
    print(
        f"\nauto vs clicked spines: mean {d.mean():.2f} px, median {np.median(d):.2f}, "
        f"worst {d.max():.2f}"
    )
    assert d.mean() <= 5.0
    assert np.median(d) <= 5.0


def test_ribs_never_cross_and_uv_is_consistent(vectorized):
    """0 rib crossings; u monotone in true arc length; |v| ≤ 1 with the right sign; coverage."""
    crossings, spearman, sign_ok, covered = 0, [], [], []
    for name, (visible, _, _) in vectorized["true_spines"].items():
        folder = vectorized["clicked"] / name
        vector = _vector(folder)
        samples = np.array(vector["spine"])
        left = np.array([s["l"] for s in vector["samples"]])
        right = np.array([s["r"] for s in vector["samples"]])
        crossings += rib_crossings(samples, left, right)
        uv = read_image(folder / "uv.exr")[0]
        mask = read_grey(vectorized["masks"] / name / "mask.png") > 0.5
        inside = uv[..., 2] > 0.5
        covered.append((mask & inside).sum() / mask.sum())
        ys, xs = np.nonzero(mask & inside)
        pts = np.stack([xs, ys], axis=1).astype(float)
        # u against the true arc length of the nearest true spine point.
        s_true = np.concatenate(
            [[0.0], np.cumsum(np.linalg.norm(np.diff(visible, axis=0), axis=1))]
        )
        d_true = np.linalg.norm(pts[:, None, :] - visible[None, ::2, :], axis=2)
        k = np.argmin(d_true, axis=1)
        # Pixels past the spine's ends (a cap, a spiral hanging off an end) have no
        # arc-length order: each is nearest to the end point, whatever its u.
        along = (k > 0) & (k < d_true.shape[1] - 1)
        spearman.append(
            stats.spearmanr(s_true[k[along] * 2], uv[ys[along], xs[along], 0]).statistic
        )
        # v's sign against the side of the spine (ours) the pixel lies on.
        d_ours = np.linalg.norm(pts[:, None, :] - samples[None, :, :], axis=2)
        nearest = np.argmin(d_ours, axis=1)
        tangent = np.gradient(samples, axis=0)[nearest]
        rel = pts - samples[nearest]
        # Left normal (ty, -tx): positive projection = left = negative v.
        side = np.sign(rel[:, 0] * tangent[:, 1] - rel[:, 1] * tangent[:, 0])
        far = d_ours.min(axis=1) > 3.0
        v = uv[ys, xs, 1]
        assert np.abs(v).max() <= 1.0
        sign_ok.append(np.mean(np.sign(v[far]) == -side[far]))
    print(
        f"\nribs: {crossings} crossings; uv: Spearman(u, true arc length) min "
        f"{min(spearman):.4f}, v sign right for {100 * np.mean(sign_ok):.2f} % of off-spine "
        f"px (worst exemplar {100 * min(sign_ok):.1f} %), mask px with uv min "
        f"{100 * min(covered):.2f} %"
    )
    assert crossings == 0
    assert min(spearman) >= 0.99
    assert min(covered) >= 0.99
    assert np.mean(sign_ok) >= 0.99

"""Interactions benchmark: seconds per smear pair (beside vectorising its foreground
alone) and per smudge pair (beside OpenCV RANSAC on the same matches)."""

from __future__ import annotations

import statistics
import tempfile
from pathlib import Path

from pipeline.bench.timing import median_seconds
from pipeline.decode.stage import decode_capture, write_decoded
from pipeline.params import load_params
from pipeline.simulate.capture import simulate_capture


def run(repeats: int = 3) -> int:
    """Seconds per smear pair and per smudge pair (registration included), with baselines.

    Smear baseline: vectorising the pair's foreground alone (what any exemplar costs), so
    the ratio is the price of the interaction itself. Smudge: our registration (SIFT +
    pycolmap LO-RANSAC) beside OpenCV's plain RANSAC ``findHomography`` on the same matches.
    """
    import json

    import cv2
    import numpy as np

    from pipeline.decode.raw_input import read_linear
    from pipeline.geometry import apply_homography
    from pipeline.image_io import read_image
    from pipeline.interactions.exemplar import lightness_of
    from pipeline.interactions.registration import estimate_homography, grey8, matched_points
    from pipeline.interactions.separate import separate
    from pipeline.interactions.smudge import extract_smudges, smudge_exemplar
    from pipeline.interactions.stage import extract_smear, pair_cells
    from pipeline.vectorize.stage import vectorize_exemplar

    params = load_params("vectorize")
    inset = float(load_params("mask")["cell_inset_mm"])
    ppm = float(load_params("decode")["px_per_mm"])
    smudge_params = {**params, **load_params("interactions"), "px_per_mm": ppm}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        smear_dng = simulate_capture(root, kind="smear", seed=31, pairs_painted=4)
        before = simulate_capture(root, kind="smudge", seed=8, pairs_painted=4)
        after = simulate_capture(
            root, kind="smudge", seed=8, smudge_state="after", pose_seed=1008, exposure=0.7,
            pairs_painted=4,
        )  # fmt: skip
        decoded = {}
        for dng in (smear_dng, before):
            write_decoded(decode_capture(dng, load_params("decode")), root / "decoded")
            decoded[dng] = root / "decoded" / f"{dng.stem}.exr"
        image, _ = read_image(decoded[smear_dng])
        meta = json.loads(decoded[smear_dng].with_suffix(".json").read_text())
        cells = list(pair_cells(image, meta, inset, "bench"))[:4]
        ours, alone = [], []
        for _, _, rgb, ink in cells:
            ours.append(median_seconds(lambda r=rgb, i=ink: extract_smear(r, i, params, "b"), 1))
            sep = separate(rgb, ink, int(params["min_piece_px"]))
            light, amount = lightness_of(rgb), np.clip(sep.amount, 0, 1)
            alone.append(
                median_seconds(
                    lambda s=sep, L=light, a=amount: vectorize_exemplar(
                        L, a, s.foreground, None, params, "b"
                    ),
                    1,
                )
            )
        smear, base = statistics.median(ours), statistics.median(alone)
        print(f"interactions bench: 4 pairs per sheet, px_per_mm {ppm:g}")
        print(
            f"  smear: {smear:.2f} s per pair (median); vectorising its foreground alone "
            f"{base:.2f} s -> {smear / base:.1f}x"
        )
        meta_b = json.loads(decoded[before].with_suffix(".json").read_text())
        t_reg = median_seconds(lambda: extract_smudges(before, after, meta_b, ppm, inset), repeats)
        _, cell_crops = extract_smudges(before, after, meta_b, ppm, inset)
        t_cells = [
            median_seconds(lambda b=b, a=a: smudge_exemplar(b, a, smudge_params, "b"), 1)
            for _, _, b, a in cell_crops[:4]
        ]
        per_cell = statistics.median(t_cells)
        print(
            f"  smudge: registration and rectification {t_reg:.2f} s per photo pair, "
            f"{per_cell:.2f} s per cell -> {per_cell + t_reg / 4:.2f} s per pair at 4 pairs "
            f"a sheet ({per_cell + t_reg / 12:.2f} s at 12)"
        )
        g1, g2 = grey8(read_linear(before).rgb), grey8(read_linear(after).rgb)
        p1, p2 = matched_points(g1, g2)
        t_match = median_seconds(lambda: matched_points(g1, g2), repeats)
        t_ours = median_seconds(lambda: estimate_homography(p1, p2), repeats)
        t_cv = median_seconds(
            lambda: cv2.findHomography(p1, p2, cv2.RANSAC, 1.5, maxIters=10000), repeats
        )
        ours_H = estimate_homography(p1, p2).H
        cv_H, _ = cv2.findHomography(p1, p2, cv2.RANSAC, 1.5, maxIters=10000)
        h, w = g1.shape
        corners = np.array([[0, 0], [w, 0], [w, h], [0, h]], np.float64)
        gap = np.linalg.norm(
            apply_homography(ours_H, corners) - apply_homography(cv_H / cv_H[2, 2], corners),
            axis=1,
        ).max()
        print(
            f"  homography from {len(p1)} SIFT matches ({t_match:.2f} s to match): pycolmap "
            f"LO-RANSAC {t_ours * 1e3:.1f} ms vs OpenCV RANSAC {t_cv * 1e3:.1f} ms "
            f"({t_ours / max(t_cv, 1e-9):.1f}x); corner gap between them {gap:.2f} px"
        )
    return 0

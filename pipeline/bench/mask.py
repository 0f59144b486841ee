"""Mask benchmark: one simulated sheet against a global Otsu threshold."""

from __future__ import annotations

import tempfile
from pathlib import Path

from pipeline.bench.timing import median_seconds
from pipeline.decode.stage import decode_capture, write_decoded
from pipeline.params import load_params
from pipeline.simulate.capture import simulate_capture


def run(repeats: int = 5) -> int:
    """Mask one simulated sheet (16 dry-brush exemplars, tilted up to 20°): time per capture
    and IoU against the simulator's truth. Baseline in the same run: one global Otsu
    threshold of the sheet's luminance (scikit-image), cut by the same exemplar boxes."""
    from dataclasses import replace

    import numpy as np
    from skimage.filters import threshold_otsu

    from pipeline.evaluation.mask_eval import evaluate_mask
    from pipeline.masking.paper import luminance
    from pipeline.masking.stage import mask_capture, read_decoded, write_exemplar

    params = load_params("mask")
    with tempfile.TemporaryDirectory() as tmp:
        tmp_dir = Path(tmp)
        dng = simulate_capture(tmp_dir / "raw", medium="dry_brush", seed=11, tilt_max_deg=20.0)
        write_decoded(decode_capture(dng, load_params("decode")), tmp_dir / "decoded")
        image, meta, stem = read_decoded(tmp_dir / "decoded" / f"{dng.stem}.exr")

        def ours():
            return mask_capture(image, meta, stem, params, "opaque")

        def otsu() -> np.ndarray:
            Y = luminance(image)
            return Y < threshold_otsu(Y)

        masked, dark = ours(), otsu()  # warm-up
        t_ours, t_otsu = median_seconds(ours, repeats), median_seconds(otsu, repeats)
        for exemplar in masked.exemplars:
            write_exemplar(tmp_dir / "ours", exemplar)
            x0, y0 = exemplar.record["bbox_px"][:2]
            h, w = exemplar.mask.shape
            cut = dark[y0 : y0 + h, x0 : x0 + w]
            write_exemplar(tmp_dir / "otsu", replace(exemplar, mask=cut, alpha=cut * 1.0))
        scores = {k: evaluate_mask(tmp_dir / k, tmp_dir / "raw") for k in ("ours", "otsu")}
    n = len(masked.exemplars)
    print(f"mask bench: one simulated {image.shape[1]}×{image.shape[0]} sheet, {n} exemplars")
    for label, key, t in (
        ("our mask stage", "ours", t_ours),
        ("global Otsu (baseline)", "otsu", t_otsu),
    ):
        iou = [r["iou"] for r in scores[key]]
        mae = [r["alpha_mae_inside_smoothed"] for r in scores[key]]
        print(
            f"  {label:22s} {t:6.3f} s per capture (median of {repeats}); IoU median "
            f"{np.median(iou):.3f} (min {min(iou):.3f}); alpha MAE inside {np.median(mae):.3f}"
        )
    print(f"  ratio ours / baseline: {t_ours / t_otsu:.1f}x the time")
    return 0

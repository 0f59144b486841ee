"""Decode benchmark: our full decode of a 6.3 MP simulated DNG (read, demosaic, markers,
rectification, flat field, white balance, colour correction, EXR + preview + JSON) against
rawpy's plain ``postprocess()`` of the same file; then seconds per capture over the sample
session."""

from __future__ import annotations

import statistics
import tempfile
from pathlib import Path

import rawpy

from pipeline.bench.timing import median_seconds
from pipeline.decode.stage import decode_capture, write_decoded
from pipeline.params import load_params
from pipeline.simulate.capture import simulate_capture


def run(repeats: int = 5) -> int:
    """Time our decode against ``rawpy.postprocess()``; print medians and their ratio."""
    params = load_params("decode")
    with tempfile.TemporaryDirectory() as tmp:
        tmp_dir = Path(tmp)
        dng = simulate_capture(tmp_dir / "raw", medium="dry_brush", seed=11)

        def baseline() -> None:
            with rawpy.imread(str(dng)) as raw:
                raw.postprocess()

        def ours() -> None:
            write_decoded(decode_capture(dng, params), tmp_dir / "decoded")

        ours()  # warm-up: imports, OpenCV kernels, page cache
        baseline()
        t_base = median_seconds(baseline, repeats)
        t_ours = median_seconds(ours, repeats)
        megapixels = 2048 * 3072 / 1e6
        print(f"decode bench: {megapixels:.1f} MP simulated DNG, median of {repeats}")
        print(f"  rawpy postprocess() (baseline): {t_base:.3f} s")
        print(f"  our full decode:                {t_ours:.3f} s")
        print(f"  ratio ours / baseline:          {t_ours / t_base:.2f} (goal <= 2.0)")
        sample = sorted(Path("raw/sample").glob("*.dng"))
        if not sample:
            sample = [
                simulate_capture(tmp_dir / "sample", medium=m, seed=k)
                for k, m in enumerate(("dry_brush", "watercolour", "charcoal"))
            ]
        per_capture = [
            median_seconds(lambda p=p: write_decoded(decode_capture(p, params), tmp_dir / "s"), 1)
            for p in sample
        ]
        print(
            f"  sample session: {len(sample)} captures, median "
            f"{statistics.median(per_capture):.3f} s per capture"
        )
    return 0

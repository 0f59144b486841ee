"""The sample session: which captures the simulator renders, with which seeds and poses."""

from __future__ import annotations

from pathlib import Path

from pipeline.simulate.capture import EXPOSURE, ChartRequest, simulate_capture


def sample_requests(sample: dict, out: Path, truth_px_per_mm: float, chart_n: int) -> list[dict]:
    """Keyword arguments of :func:`simulate_capture` for every capture of the session.

    Parameters
    ----------
    sample
        ``params.yaml: sample``: media, sheets per kind, the first seed, light and camera.
    out
        The session folder.
    truth_px_per_mm
        Resolution of the recorded truth (``params.yaml: decode.px_per_mm``).
    chart_n
        Base paints of each chart (``params.yaml: charts.n``).

    Seeds follow one another in the order media, decorative, charts, smears, smudges; a
    smudge's after shot photographs the same sheet (its before's seed) from another pose.
    """
    common = {
        "out_dir": out,
        "illuminant": sample["illuminant"],
        "camera": sample["camera"],
        "tilt_max_deg": float(sample["tilt_max_deg"]),
        "truth_px_per_mm": float(truth_px_per_mm),
    }
    seed = int(sample["seed"])
    requests = []
    for medium in sample["media"]:
        requests.append({**common, "kind": "shape", "medium": medium, "seed": seed})
        seed += 1
    for style in sample.get("decorative", []):
        cells = sample.get("decorative_cells")
        requests.append(
            {**common, "kind": "decorative", "medium": "ink", "seed": seed, "style": style}
            | ({"cells": int(cells)} if cells else {})
        )
        seed += 1
    if sample.get("charts"):
        from pipeline.pigment.paints import read_paints

        paints = read_paints(sample.get("paints"))
        for thickness in sample["charts"]:
            chart = ChartRequest(paints, int(chart_n), thickness, chart_seed=seed)
            requests.append({**common, "kind": "chart", "seed": seed, "chart": chart})
            seed += 1
    pairs = [("smear", "before")] * int(sample.get("smear_sheets", 0))
    pairs += [("smudge", "before"), ("smudge", "after")] * int(sample.get("smudge_sheets", 0))
    for kind, state in pairs:
        sheet_seed = seed - (state == "after")
        requests.append(
            {
                **common,
                "kind": kind,
                "seed": sheet_seed,
                "smudge_state": state,
                # The camera moves between the smudge's before and after shots.
                "pose_seed": sheet_seed + 1000 if state == "after" else None,
                "exposure": 0.7 if state == "after" else EXPOSURE,
                "pairs_painted": int(sample["pairs_per_sheet"]),
            }
        )
        seed += 1
    return requests


def simulate_request(request: dict) -> Path:
    """One capture of the session (module level, so a worker process can run it)."""
    return simulate_capture(**request)

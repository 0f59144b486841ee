"""Evaluate the vectorize stage's spines against the simulator's true spines
(docs/architecture.md §0, ground truth; docs/stages/vectorize.md).

For each vectorised exemplar whose capture has a ``<stem>.truth.json``, its spine is
compared with the true spine over the painted region (:func:`visible_true_spine`, what an
annotator would click):

- ``end_errors_px``: how far the spine's two ends lie from the true spine's, the ends
  paired the way that fits better (a spine may run either way);
- ``mean_distance_px`` / ``max_distance_px``: the symmetric mean and Hausdorff distance
  between the two polylines.

A decorative spine whose end runs into a curl or a leaf (§4.4.2: the spine is the main
line; ornaments hang off it) shows as an end error of the ornament's size.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.errors import InputError, read_json
from pipeline.evaluation.mask_eval import true_exemplar, visible_true_spine
from pipeline.evaluation.spine_eval import spine_distance


def end_errors(spine: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """Distances (px) of ``spine``'s first and last points from ``truth``'s ends, paired
    start–start and end–end or crosswise, whichever sums less.

    >>> truth = np.array([[0.0, 0.0], [100.0, 0.0]])
    >>> end_errors(np.array([[100.0, 3.0], [30.0, 0.0]]), truth)
    (3.0, 30.0)
    """
    a, b = np.asarray(spine, float)[[0, -1]]
    s, e = np.asarray(truth, float)[[0, -1]]
    straight = (float(np.linalg.norm(a - s)), float(np.linalg.norm(b - e)))
    crossed = (float(np.linalg.norm(a - e)), float(np.linalg.norm(b - s)))
    return straight if sum(straight) <= sum(crossed) else crossed


def evaluate_spines(mask_dir: Path, vector_dir: Path, truth_dir: Path) -> list[dict]:
    """Per exemplar of a library with truth: its id, ``end_errors_px``,
    ``mean_distance_px`` and ``max_distance_px`` (exemplars without truth are left out).

    Raises
    ------
    InputError
        A missing or unreadable ``exemplar.json``, truth or ``vector.json`` (named, with the
        stage that writes it).
    """
    rows = []
    for folder in sorted(p for p in Path(mask_dir).iterdir() if (p / "exemplar.json").is_file()):
        record = read_json(folder / "exemplar.json", "re-run the mask stage")
        stem = record.get("source", {}).get("capture")
        try:
            entry = true_exemplar(Path(truth_dir), record)
            truth = None if entry is None else visible_true_spine(entry, record)
        except (OSError, ValueError, KeyError) as exc:
            where = Path(truth_dir) / f"{stem}.truth.json"
            problem = f"unreadable ({type(exc).__name__})"
            raise InputError(where, problem, "simulate the capture again") from None
        if truth is None:
            continue
        vector = read_json(
            Path(vector_dir) / folder.name / "vector.json", "re-run the vectorize stage"
        )
        spine = np.array(vector["spine"], float)
        mean, largest = spine_distance(spine, truth)
        rows.append(
            {
                "exemplar": folder.name,
                "end_errors_px": [round(e, 2) for e in end_errors(spine, truth)],
                "mean_distance_px": round(mean, 2),
                "max_distance_px": round(largest, 2),
            }
        )
    return rows


def summarise_spines(rows: list[dict]) -> dict:
    """Median, 90th percentile and maximum of the end errors (both ends of every exemplar)
    and of the mean distances; ``exemplars`` is how many were measured.

    >>> rows = [{"end_errors_px": [1.0, 3.0], "mean_distance_px": 0.5},
    ...         {"end_errors_px": [2.0, 40.0], "mean_distance_px": 4.5}]
    >>> summarise_spines(rows)["end_error_px"]["median"]
    2.5
    """
    ends = np.array([e for row in rows for e in row["end_errors_px"]], float)
    means = np.array([row["mean_distance_px"] for row in rows], float)

    def stats(values: np.ndarray) -> dict:
        return {
            "median": round(float(np.median(values)), 2),
            "p90": round(float(np.percentile(values, 90)), 2),
            "max": round(float(values.max()), 2),
        }

    return {"exemplars": len(rows), "end_error_px": stats(ends), "mean_distance_px": stats(means)}

"""Pen recordings → the strokes of a pen library (§2.3, §2.3.2, §2.5.1).

Every pen stroke of every page is resampled uniformly in arc length, its pose brought to
one convention — pressure 0–1, tilt as two angles (``tilt_x``, ``tilt_y``, degrees), and
rotation (degrees, unwrapped along the stroke and placed within ±180° of the library's
circular mean so strokes compare) — and given both feature designs of §2.5.1. Mouse and
touch strokes carry no pose and are left out (counted); so are strokes shorter than
``min_samples`` (dots, a mis-tap).

Optionally (``positional``), the §2.3.2 positional component of chosen attributes is
removed: a quadratic polynomial in the page position fitted by least squares, subtracted,
and its mean added back.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise

import numpy as np

from pipeline.formats.pen import Recording
from pipeline.geometry import arc_length
from pipeline.library.pen_features import FEATURES, pen_features, resample
from pipeline.library.reader import PenStrokes

ATTRIBUTES = ("pressure", "tilt_x", "tilt_y", "rotation")


@dataclass(frozen=True)
class StrokeSet:
    """All strokes of a library, concatenated: stroke ``k`` is rows
    ``offsets[k]:offsets[k + 1]``."""

    positions: np.ndarray  # (N, 2) px
    pose: np.ndarray  # (N, 4) ATTRIBUTES
    offsets: np.ndarray  # (S + 1,)
    page: np.ndarray  # (S,) which recording (in the order given) each stroke is from
    features: dict[str, np.ndarray]  # design → (N, F)
    spacing: float
    skipped: dict[str, int]
    positional: dict[str, list[float]]

    def pen_strokes(self) -> PenStrokes:
        """The view a released library gives of these strokes (float32 as released)."""
        arrays = self.arrays()
        return PenStrokes(
            arrays["positions"].astype(np.float64),
            arrays["pose"].astype(np.float64),
            self.offsets.astype(np.int64),
            {k: v.astype(np.float32).astype(np.float64) for k, v in self.features.items()},
            self.spacing,
        )

    def arrays(self) -> dict[str, np.ndarray]:
        """What the library's ``pen/strokes.npz`` holds."""
        return {
            "positions": self.positions.astype(np.float32),
            "pose": self.pose.astype(np.float32),
            "offsets": self.offsets.astype(np.int64),
            "page": self.page.astype(np.int64),
            **{f"features_{k}": v.astype(np.float32) for k, v in self.features.items()},
        }


def _quadratic_terms(positions: np.ndarray, surface: np.ndarray) -> np.ndarray:
    u = positions / surface - 0.5
    x, y = u[:, 0], u[:, 1]
    return np.stack([np.ones_like(x), x, y, x * x, x * y, y * y], axis=1)


def remove_positional(
    positions: np.ndarray, values: np.ndarray, surface: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``values`` minus their quadratic fit over the page, plus their mean (§2.3.2);
    and the six coefficients (1, x, y, x², xy, y² over the page normalised to ±0.5)."""
    A = _quadratic_terms(positions, surface)
    coefficients, *_ = np.linalg.lstsq(A, values, rcond=None)
    return values - A @ coefficients + values.mean(), coefficients


def library_strokes(
    recordings: list[Recording],
    spacing: float,
    min_samples: int = 8,
    positional: tuple[str, ...] = (),
) -> StrokeSet:
    """The strokes of a pen library from its recordings (pages in the order given).

    Raises
    ------
    ValueError
        No stroke with pose is left (only mouse or touch input, or only dots).
    """
    positions, poses, surfaces, pages = [], [], [], []
    skipped = {"no_pose": 0, "short": 0}
    for number, recording in enumerate(recordings):
        for stroke in recording.strokes:
            if not stroke.has_pose:
                skipped["no_pose"] += 1
                continue
            points = np.stack([stroke.x, stroke.y], axis=1)
            if arc_length(points)[-1] < (min_samples - 1) * spacing:
                skipped["short"] += 1
                continue
            resampled, at = resample(points, spacing)
            s = arc_length(points)
            keep = np.concatenate([[True], np.diff(s) > 0])
            twist = stroke.pose["twist"]
            rotation = np.rad2deg(np.unwrap(np.deg2rad(twist))) if twist is not None else None
            columns = []
            for name in ATTRIBUTES:
                values = rotation if name == "rotation" else stroke.pose[name]
                if values is None:
                    values = np.zeros(len(points))
                columns.append(np.interp(at, s[keep], values[keep]))
            positions.append(resampled)
            poses.append(np.stack(columns, axis=1))
            surfaces.append(np.broadcast_to(recording.surface, resampled.shape))
            pages.append(number)
    if not positions:
        raise ValueError(
            f"no pen stroke with pose of at least {min_samples} samples "
            f"({skipped['no_pose']} without pose, {skipped['short']} too short)"
        )
    # Rotation in one branch: each stroke within ±180° of the library's circular mean.
    angles = np.deg2rad(np.concatenate([p[:, 3] for p in poses]))
    mean = np.rad2deg(np.arctan2(np.sin(angles).mean(), np.cos(angles).mean()))
    for p in poses:
        p[:, 3] -= 360.0 * np.round((p[:, 3].mean() - mean) / 360.0)
    offsets = np.concatenate([[0], np.cumsum([len(p) for p in positions])])
    P, H, surface = np.concatenate(positions), np.concatenate(poses), np.concatenate(surfaces)
    fits = {}
    for name in positional:
        column = ATTRIBUTES.index(name)
        H[:, column], coefficients = remove_positional(P, H[:, column], surface)
        fits[name] = [float(c) for c in coefficients]
    features = {
        design: np.concatenate(
            [pen_features(P[a:b], spacing, design) for a, b in pairwise(offsets)]
        )
        for design in FEATURES
    }
    page = np.array(pages, np.int64)
    return StrokeSet(P, H, offsets, page, features, float(spacing), skipped, fits)

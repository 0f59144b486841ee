"""Outline and ribs of an exemplar (dissertation §3.5.1).

"The stroke outline is automatically extracted plus a small margin to preserve boundary
effects. Ribs connecting the spine to the outline are added greedily, avoiding
intersections." A sample is ``t = (x, l, r)``: spine point, left and right outline points.
Left is the left hand of a walker along the spine on screen (image ``y`` points down):
for a tangent ``(tx, ty)`` the left normal is ``(ty, -tx)``; ``v = -1`` on the left rib
end, ``+1`` on the right.
"""

from __future__ import annotations

import cv2
import numpy as np


def outline_polygon(mask: np.ndarray, margin_px: int) -> np.ndarray:
    """The stroke region's outer contour grown by ``margin_px``, as a closed ``(n, 2)`` polygon."""
    grown = mask.astype(np.uint8)
    if margin_px > 0:
        disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * margin_px + 1,) * 2)
        grown = cv2.dilate(np.pad(grown, margin_px + 1), disk)[
            margin_px + 1 : -margin_px - 1, margin_px + 1 : -margin_px - 1
        ]
    contours, _ = cv2.findContours(grown, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        raise ValueError("empty mask: no outline")
    contour = max(contours, key=cv2.contourArea)
    return contour[:, 0, :].astype(np.float64)


def spine_normals(samples: np.ndarray) -> np.ndarray:
    """Unit left normals ``(ty, -tx)`` of a sampled spine (central differences)."""
    tangent = np.gradient(samples, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    return np.stack([tangent[:, 1], -tangent[:, 0]], axis=1)


def _ray_hits(origins: np.ndarray, directions: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """First intersection of each ray with a closed polygon, as (distance, edge position).

    Returns
    -------
    ``(n, 2)``: ray parameter ``s`` (inf when no hit) and the polygon position
    ``edge index + fraction`` of the hit.
    """
    a = polygon
    b = np.roll(polygon, -1, axis=0)
    e = b - a  # (m, 2)
    o = origins[:, None, :]
    d = directions[:, None, :]
    denom = d[..., 0] * e[None, :, 1] - d[..., 1] * e[None, :, 0]
    w = a[None] - o
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (w[..., 0] * e[None, :, 1] - w[..., 1] * e[None, :, 0]) / denom
        q = (w[..., 0] * d[..., 1] - w[..., 1] * d[..., 0]) / denom
    valid = (np.abs(denom) > 1e-12) & (s > 1e-9) & (q >= 0) & (q <= 1)
    s = np.where(valid, s, np.inf)
    k = np.argmin(s, axis=1)
    rows = np.arange(len(origins))
    return np.stack([s[rows, k], k + np.nan_to_num(q[rows, k], posinf=0, neginf=0)], axis=1)


def segments_cross(p1: np.ndarray, p2: np.ndarray, q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Whether segments ``p1–p2`` and ``q1–q2`` properly cross (touching ends do not count).

    Broadcasts over leading dimensions.
    """

    def orient(a, b, c):
        return np.sign(
            (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1])
            - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0])
        )

    d1, d2 = orient(q1, q2, p1), orient(q1, q2, p2)
    d3, d4 = orient(p1, p2, q1), orient(p1, p2, q2)
    return (d1 * d2 < 0) & (d3 * d4 < 0)


def greedy_ribs(samples: np.ndarray, polygon: np.ndarray, side: float) -> np.ndarray:
    """Rib ends on one side: the outline along each normal, made non-crossing greedily.

    §3.5.1: ribs are added in spine order; a rib that would cross the ribs already placed
    (inside a tight bend the normals converge) takes the previous rib's outline point
    instead, so ribs fan out but never cross.

    Parameters
    ----------
    samples
        ``(n, 2)`` spine samples.
    polygon
        Closed outline.
    side
        ``+1`` left (along the left normal), ``-1`` right.
    """
    normals = spine_normals(samples) * side
    hits = _ray_hits(samples, normals, polygon)
    ends = samples + normals * np.where(np.isfinite(hits[:, :1]), hits[:, :1], 0.0)
    # No hit (the spine pokes out of the outline): the nearest outline vertex.
    missing = ~np.isfinite(hits[:, 0])
    if missing.any():
        d = np.linalg.norm(samples[missing, None, :] - polygon[None], axis=2)
        ends[missing] = polygon[np.argmin(d, axis=1)]
    placed = [ends[0]]
    for i in range(1, len(samples)):
        candidate = ends[i]
        previous = np.array(placed)
        starts = samples[: len(placed)]
        crosses = segments_cross(samples[i], candidate, starts, previous).any()
        crosses |= segments_cross(samples[i], candidate, samples[:-1], samples[1:]).any()
        if crosses:
            candidate = placed[-1]
        placed.append(candidate)
    return np.array(placed)


def rib_crossings(samples: np.ndarray, left: np.ndarray, right: np.ndarray) -> int:
    """Number of pairs of ribs (either side) that cross each other."""
    starts = np.concatenate([samples, samples])
    ends = np.concatenate([left, right])
    n = len(starts)
    i, j = np.triu_indices(n, k=1)
    return int(segments_cross(starts[i], ends[i], starts[j], ends[j]).sum())

"""The vector representation of an interaction exemplar, for smears and smudges (§3.5.2).

Both kinds are a foreground F (the brush, or the smudging tool) passing over a background
stroke B. What the synthesis needs of them (§3.7.3) is F vectorised and oriented in the
direction it moved, the overlap Ω = F ∩ B, the trailing region Ψ, the eight polylines of
Π = Ω ∪ Ψ between the key points p1…p7 and, for smudges, the blending-attenuation mask
(Ω's left, upper and right sides blurred).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage
from scipy.special import ndtr

from pipeline.colorimetry.cielab import f_lab
from pipeline.decode.calibration import REC709_TO_XYZ
from pipeline.formats.annotation import Annotation
from pipeline.interactions.region import (
    POLYLINE_NAMES,
    RIM_PX,
    KeyPoints,
    key_points,
    trailing_region,
    with_hidden_entry,
)
from pipeline.vectorize.stage import Vectorized, VectorizeError, vectorize_exemplar

POLYLINE_COLOURS = [
    (255, 60, 60), (255, 160, 0), (255, 255, 0), (0, 200, 255),
    (60, 120, 255), (200, 0, 255), (255, 0, 140), (0, 255, 120),
]  # fmt: skip
"""Contact-sheet colours of the eight polylines, in :data:`POLYLINE_NAMES` order."""
ATTENUATED_SIDES = ("p3-p1", "p1-p5", "p5-p2", "p2-p4")
"""Ω's left, upper (entry, two polylines) and right sides: what the attenuation blurs."""


@dataclass(frozen=True)
class InteractionRegion:
    """F oriented along its motion, Ω, Ψ, the key points and polylines, L_Ψ / L_Ω."""

    foreground: Vectorized
    omega: np.ndarray
    psi: np.ndarray
    keys: KeyPoints
    trailing_ratio: float

    @property
    def u(self) -> np.ndarray:
        """F's u (NaN outside F's outline)."""
        return np.where(self.foreground.region, self.foreground.uv[..., 0], np.nan)


def lightness_of(rgb: np.ndarray) -> np.ndarray:
    """L* relative to the cell's paper (its median luminance)."""
    Y = rgb @ REC709_TO_XYZ[1]
    return 116.0 * f_lab(np.clip(Y / max(float(np.median(Y)), 1e-6), 0, None)) - 16.0


def flipped(v: Vectorized) -> Vectorized:
    """The same stroke parameterised from its other end (u → 1 − u, v → −v)."""
    return Vectorized(
        v.spine,
        v.samples[::-1],
        v.right[::-1],
        v.left[::-1],
        v.outline,
        np.stack([1.0 - v.uv[..., 0], -v.uv[..., 1]], axis=-1),
        v.region,
        (v.endpoints[1], v.endpoints[0]),
        v.endpoint_source,
    )


def u_of_samples(samples: np.ndarray) -> np.ndarray:
    """Normalised arc length of spine samples."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(samples, axis=0), axis=1))])
    return s / max(s[-1], 1e-9)


def vector_json(v: Vectorized) -> dict:
    """Spine samples, left and right rib ends and u per sample, rounded (JSON)."""
    r = lambda a: np.round(np.asarray(a, float), 3).tolist()  # noqa: E731
    return {
        "spine": r(v.samples),
        "left": r(v.left),
        "right": r(v.right),
        "u": r(u_of_samples(v.samples)),
    }


def background_vectors(
    lightness_L: np.ndarray, alpha: np.ndarray, mask: np.ndarray, params: dict, where: str
) -> dict:
    """B vectorised by the vectorize stage's code (:func:`vector_json`), or why it could not
    be (an ``error`` entry: B is context for matching, not needed to apply the operator)."""
    try:
        return vector_json(vectorize_exemplar(lightness_L, alpha, mask, None, params, where))
    except VectorizeError as exc:
        return {"error": str(exc)}


def _median_in(values: np.ndarray, where: np.ndarray) -> float:
    return float(np.median(values[where])) if where.any() else 0.0


def interaction_region(
    lightness_L: np.ndarray,
    alpha: np.ndarray,
    foreground: np.ndarray,
    omega: np.ndarray,
    beside: np.ndarray,
    dragged: np.ndarray,
    params: dict,
    where: str,
    ends: Annotation | None = None,
) -> InteractionRegion:
    """Vectorise F, orient it along its motion, grow Ω where B hides under F's entry side
    (:func:`~pipeline.interactions.region.with_hidden_entry`) and find Ψ and the key points
    (§3.7.3).

    Parameters
    ----------
    foreground, omega
        F and Ω = F ∩ B (bool, the crop's px).
    beside
        Pixels off F that flank Ω's sides (``~F`` for a smear; ``~F & B`` for a smudge,
        whose tool leaves no trace on the paper before B).
    dragged
        Background paint carried per pixel: F moved towards the side that holds more.
    ends
        F's end points when known (else the vectorize stage proposes them).

    Raises
    ------
    VectorizeError, RegionError
        F cannot be vectorised, or Ω does not cut across F.
    """
    fg = vectorize_exemplar(lightness_L, alpha, foreground, ends, params, where)
    u = np.nan_to_num(np.where(foreground, fg.uv[..., 0], np.nan), nan=0.5)
    # Compared inside F (its antialiased edge over paper reads as a mixture), by medians.
    core = ndimage.binary_erosion(foreground, iterations=RIM_PX)
    before = trailing_region(foreground, omega, 1.0 - u) & core
    after = trailing_region(foreground, omega, u) & core
    if _median_in(dragged, before) > _median_in(dragged, after):
        fg = flipped(fg)
        u = 1.0 - u
    omega = with_hidden_entry(omega, foreground, u, dragged)
    psi = trailing_region(foreground, omega, u)
    keys = key_points(
        omega, beside, fg.uv, fg.samples, fg.left, fg.right, u_of_samples(fg.samples), psi
    )
    p = keys.points
    uv_at = lambda q: float(fg.uv[round(q[1]), round(q[0]), 0])  # noqa: E731
    du = lambda a, b: abs(uv_at(p[a]) - uv_at(p[b]))  # noqa: E731
    L_omega = (du("p1", "p3") + du("p5", "p6") + du("p2", "p4")) / 3
    L_psi = (du("p7", "p3") + du("p7", "p6") + du("p7", "p4")) / 3
    return InteractionRegion(fg, omega, psi, keys, round(L_psi / max(L_omega, 1e-6), 4))


def attenuation_mask(region: InteractionRegion, sigma_px: float) -> np.ndarray:
    """The blending-attenuation mask of a smudge (§3.5.2): Ω's sides blurred.

    ``Φ(d / σ)`` of the signed distance ``d`` to :data:`ATTENUATED_SIDES` (positive inside
    Π): 0.5 on those sides, → 1 inside Π away from them (Ω's exit edge into Ψ stays whole),
    → 0 outside; float32 in [0, 1].
    """
    pi = region.omega | region.psi
    sides = np.zeros(pi.shape, np.uint8)
    for name in ATTENUATED_SIDES:
        pts = np.round(region.keys.polylines[name]).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(sides, [pts], False, 1, 1)
    distance = ndimage.distance_transform_edt(sides == 0)
    return ndtr(np.where(pi, distance, -distance) / sigma_px).astype(np.float32)


def region_arrays(region: InteractionRegion) -> dict[str, np.ndarray]:
    """Ω, Ψ and F's u, v for an exemplar's ``arrays.npz`` (u, v NaN outside F's outline)."""
    fg = region.foreground
    return {
        "omega": region.omega.astype(np.uint8),
        "psi": region.psi.astype(np.uint8),
        "u": region.u.astype(np.float16),
        "v": np.where(fg.region, fg.uv[..., 1], np.nan).astype(np.float16),
    }


def region_record(region: InteractionRegion) -> dict:
    """Key points, the eight polylines in order, F's vectors, L_Ψ / L_Ω, region sizes."""
    return {
        "key_points": region.keys.points,
        "polylines": {k: np.round(region.keys.polylines[k], 3).tolist() for k in POLYLINE_NAMES},
        "polyline_order": list(POLYLINE_NAMES),
        "foreground": vector_json(region.foreground),
        "trailing_ratio": region.trailing_ratio,
        "omega_px": int(region.omega.sum()),
        "psi_px": int(region.psi.sum()),
    }


def region_overlay(photo: np.ndarray, arrays: dict, polylines: dict) -> np.ndarray:
    """An 8-bit picture with Ω tinted green, Ψ yellow and the eight polylines drawn."""
    out = photo.astype(np.float32)
    for mask, tint in ((arrays["omega"], (0, 220, 0)), (arrays["psi"], (255, 230, 0))):
        on = mask.astype(bool)
        out[on] = 0.55 * out[on] + 0.45 * np.array(tint)
    out = np.ascontiguousarray(np.round(out).astype(np.uint8))
    for name, colour in zip(POLYLINE_NAMES, POLYLINE_COLOURS, strict=True):
        pts = np.round(np.array(polylines[name])).astype(np.int32)
        cv2.polylines(out, [pts.reshape(-1, 1, 2)], False, colour, 2)
    return out

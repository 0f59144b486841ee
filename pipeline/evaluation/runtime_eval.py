"""How much a library's painted strokes look like its exemplars (``eval runtime``, §3.6).

Coverage and mean colour do not see texture: a stroke made of one rib stretched along the
path passes both. These statistics compare the texture of painted strokes with the
exemplars' own, each measured the same way on lightness L* where coverage exceeds 0.6:

- ``hf``: standard deviation of the high-pass residual ``L − G_σ=2 px * L``;
- ``anisotropy``: gradient energy along the stroke over gradient energy across it (a rib
  stretched along the path has almost none along), with derivative filters whose energy
  does not depend on how the stroke lies on the pixel grid (``gradient``); and the same
  ``RIM`` px or more inside the measured pixels (``interior_anisotropy``: the texture
  without the outline, whose slope against the spine is the stroke's shape);
- ``correlation_length``: the lag (px, along the stroke) at which the autocorrelation of
  the residual falls below 0.5;
- ``longest_repeat_run`` / ``max_uses_of_one_sample``: how often the matching reused one
  exemplar sample in a row and in all (§2.5.2 allows one repeat).

- ``thin_stroke_error``: for strokes 0.25, 0.5 and 1 × the library's median thickness
  (a 500-px line and sine wave), the RMS difference of lightness L* from the same stroke
  painted 4 × as large and averaged over 4 × 4 pixels (what the stroke looks like when
  nothing is lost between the exemplar's pixels and the canvas's); at 1 × it is the
  resampling's own floor, and thinner strokes that read the exemplar sparser than its
  pixels without filtering it (aliasing) miss by several times more. ``1_tapered_tips``:
  the same at 1 × with the pressure taper, over the tips only.

Painted strokes follow long queries (a 1000-px line, sine wave, sparse and dense zigzags, a
400-px curve; widths 0.8, 1.0, 1.2 × the library's median thickness; with and without a
pressure taper), and each exemplar is re-painted from the others along its own spine
(hold-one-out coverage IoU against its alpha).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import binary_erosion, correlate1d, gaussian_filter, map_coordinates
from scipy.spatial import cKDTree

from pipeline.geometry import resample_polyline, unit_tangents
from pipeline.library.reader import Library
from pipeline.progress import progress as show_progress
from pipeline.runtime.brush import STROKE_KINDS, Brush, Stroke
from pipeline.runtime.canvas import Canvas
from pipeline.runtime.preview import WIDTHS, long_queries, taper
from pipeline.runtime.query import Query, query_pixels

COVERED = 0.6
"""Pixels with more coverage than this carry the texture being measured."""
SIGMA = 2.0
"""Gaussian σ (px) of the low-pass the residual is taken against."""
MAX_LAG = 40
"""Longest along-stroke lag (px) of the autocorrelation."""
PARTS = ("first", "middle", "last")
TANGENT_DENSITY = 8
"""Points per path sample where the nearest point on the path is looked up."""
MASK_THRESHOLD = 0.4
"""Coverage that counts as painted for the hold-one-out IoU (the mask stage's threshold)."""
RIM = 3
"""Depth (px) of the outline's band left out of ``interior_anisotropy``."""
THIN_WIDTHS = (0.25, 0.5, 1.0)
"""Widths (× the median thickness) of ``thin_stroke_error``'s strokes."""
SUPERSAMPLING = 4
"""How much larger ``thin_stroke_error``'s reference strokes are painted."""
TIP_SHARE = 0.12
"""The share of a tapered stroke's length at either end that ``thin_stroke_error``'s
``tips`` compare."""
FARID_PREFILTER = np.array([0.037659, 0.249153, 0.426375, 0.249153, 0.037659])
FARID_DERIVATIVE = np.array([0.109604, 0.276691, 0.0, -0.276691, -0.109604])
"""Farid and Simoncelli's 5-tap interpolator and derivative (2004, docs/references.md): the
pair whose gradient direction least depends on the direction of an image's structure."""
_DERIVATIVE = FARID_DERIVATIVE[::-1] / np.abs(FARID_DERIVATIVE @ np.arange(-2, 3))
"""The derivative taps as :func:`scipy.ndimage.correlate1d` weights, scaled to unit slope."""


@dataclass(frozen=True)
class Texture:
    """Texture statistics of one stroke image (see the module docstring)."""

    hf: float
    hf_thirds: tuple[float, float, float]
    anisotropy: float
    interior_anisotropy: float
    correlation_length: float


def measured_pixels(coverage: np.ndarray, s: np.ndarray) -> np.ndarray:
    """The pixels whose texture is measured: covered more than ``COVERED``, on the stroke."""
    return (coverage > COVERED) & np.isfinite(s)


def gradient(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(d/dy, d/dx)`` of an image by the separable 5-tap filters of Farid and Simoncelli.

    Central differences (``np.gradient``) weigh the grain's finest detail by its direction
    on the grid: the same watercolour stroke painted along 0° and 45° reads an along/across
    energy of 0.040 and 0.030, and exemplars lie on their sheets at any angle.

    >>> y, x = np.mgrid[0:9, 0:9].astype(float)
    >>> [round(float(g[4, 4]), 3) for g in gradient(2 * x + y)]
    [1.0, 2.0]
    """
    dy = correlate1d(correlate1d(image, _DERIVATIVE, axis=0), FARID_PREFILTER, axis=1)
    dx = correlate1d(correlate1d(image, _DERIVATIVE, axis=1), FARID_PREFILTER, axis=0)
    return dy, dx


def texture(L: np.ndarray, coverage: np.ndarray, s: np.ndarray, tangent: np.ndarray) -> Texture:
    """Texture statistics of a stroke image.

    Parameters
    ----------
    L
        ``(h, w)`` lightness L* (0–100).
    coverage
        ``(h, w)`` paint coverage in [0, 1].
    s
        ``(h, w)`` position along the stroke in [0, 1] (NaN off it).
    tangent
        ``(h, w, 2)`` unit (x, y) direction of the stroke at each measured pixel.
    """
    residual = L - gaussian_filter(L, SIGMA)
    mask = measured_pixels(coverage, s)
    if mask.sum() < 50:
        raise ValueError("fewer than 50 covered pixels: no texture to measure")
    hf = float(residual[mask].std())
    thirds = []
    for lo, hi in ((0.0, 1 / 3), (1 / 3, 2 / 3), (2 / 3, 1.0 + 1e-9)):
        part = mask & (s >= lo) & (s < hi)
        thirds.append(float(residual[part].std()) if part.sum() >= 20 else float("nan"))
    gy, gx = gradient(L)
    along = gx * tangent[..., 0] + gy * tangent[..., 1]
    across = -gx * tangent[..., 1] + gy * tangent[..., 0]
    inside = binary_erosion(mask, iterations=RIM)

    def ratio(where: np.ndarray) -> float:
        return float((along[where] ** 2).sum() / max((across[where] ** 2).sum(), 1e-12))

    interior = ratio(inside) if inside.sum() >= 20 else float("nan")
    correlation = _correlation_length(residual, mask, tangent)
    return Texture(hf, tuple(thirds), ratio(mask), interior, correlation)


def _correlation_length(residual: np.ndarray, mask: np.ndarray, tangent: np.ndarray) -> float:
    """Lag (px) where the residual's autocorrelation along the stroke falls below 0.5."""
    rows, cols = np.nonzero(mask)
    r0 = residual[rows, cols]
    tx, ty = tangent[rows, cols, 0], tangent[rows, cols, 1]
    previous = 1.0
    for lag in range(1, MAX_LAG + 1):
        y, x = rows + lag * ty, cols + lag * tx
        inside = _lookup(mask, y, x)
        if inside.sum() < 20:
            return float(lag)
        r1 = map_coordinates(residual, [y[inside], x[inside]], order=1)
        a = r0[inside]
        rho = float((a * r1).sum() / np.sqrt(max((a * a).sum() * (r1 * r1).sum(), 1e-12)))
        if rho < 0.5:
            return lag - 1 + (previous - 0.5) / max(previous - rho, 1e-12)
        previous = rho
    return float(MAX_LAG)


def _lookup(mask: np.ndarray, y: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``mask`` at the pixels nearest to (y, x); false outside it."""
    i, j = np.floor(y + 0.5).astype(np.intp), np.floor(x + 0.5).astype(np.intp)
    inside = (i >= 0) & (i < mask.shape[0]) & (j >= 0) & (j < mask.shape[1])
    inside[inside] = mask[i[inside], j[inside]]
    return inside


def _tangent_field(x: np.ndarray, where: np.ndarray, origin=(0, 0)) -> np.ndarray:
    """``(h, w, 2)`` the unit tangent of the path ``x`` (px) at each pixel's nearest point
    on it, for the pixels ``where`` is true in a window whose top-left is ``origin`` (x, y;
    zero elsewhere): "along the stroke" is the path's direction, whatever texture
    coordinates a runtime lays."""
    dense = resample_polyline(x, TANGENT_DENSITY * len(x))
    t = unit_tangents(dense)
    rows, cols = np.nonzero(where)
    nearest = cKDTree(dense).query(np.stack([cols + origin[0], rows + origin[1]], axis=1))[1]
    field = np.zeros((*where.shape, 2))
    field[rows, cols] = t[nearest]
    return field


def stroke_texture(stroke: Stroke) -> Texture:
    """Texture statistics of a synthesised stroke (on white paper)."""
    u = stroke.uv[..., 0].astype(np.float64)
    tangent = _tangent_field(stroke.query.x, measured_pixels(stroke.coverage, u), stroke.origin)
    return texture(stroke.Lab[..., 0], stroke.coverage, u, tangent)


def exemplar_texture(exemplar) -> Texture:
    """Texture statistics of a library exemplar, along its own spine."""
    smp = exemplar.samples
    spine = Query(smp.x, smp.l, smp.r, smp.thickness, np.zeros((len(smp.x), 1)))
    shape = exemplar.lightness.shape
    pixels = query_pixels(spine, shape)
    s = np.full(shape, np.nan)
    s[pixels.rows, pixels.cols] = pixels.s / max(len(smp.x) - 1, 1)
    tangent = _tangent_field(smp.x, measured_pixels(exemplar.alpha, s))
    return texture(100.0 * exemplar.lightness, exemplar.alpha, s, tangent)


def repeat_stats(flat: np.ndarray) -> tuple[int, int]:
    """Longest run of one repeated library sample in a match, and most uses of one sample."""
    longest, run = 1, 1
    for a, b in itertools.pairwise(flat):
        run = run + 1 if a == b else 1
        longest = max(longest, run)
    return longest, int(np.bincount(flat).max())


def hold_one_out_iou(library: Library) -> list[float]:
    """Coverage IoU of each exemplar re-painted from the others along its own spine."""
    ious = []
    for exemplar in library.exemplars:
        smp = exemplar.samples
        width = float(smp.thickness.max())
        brush = Brush(library, exclude=(exemplar.id,))
        stroke = brush.stroke(smp.x, np.clip(smp.thickness / width, 0, 1), width, "#000000")
        h, w = exemplar.alpha.shape
        canvas = Canvas(w, h)
        canvas.paint(stroke)
        painted = canvas.coverage >= MASK_THRESHOLD
        truth = exemplar.alpha >= MASK_THRESHOLD
        ious.append(float((painted & truth).sum() / max((painted | truth).sum(), 1)))
    return ious


def _on_paper(stroke: Stroke, shape: tuple[int, int]) -> np.ndarray:
    """The stroke's lightness L* on white paper over a canvas of ``shape`` from (0, 0)."""
    L = np.full(shape, 100.0)
    x0, y0 = stroke.origin
    h, w = stroke.shape
    L[y0 : y0 + h, x0 : x0 + w] = stroke.Lab[..., 0]
    return L


def thin_stroke_error(brush: Brush, factor: float, tips: bool = False) -> float:
    """RMS L* of strokes ``factor`` × the median thickness against themselves painted
    :data:`SUPERSAMPLING` × as large and box-averaged (pixels either touches), over the
    half-size line and sine wave whose two sizes were matched to the same exemplar
    segments (NaN if none were). With ``tips``, the strokes carry the preview's pressure
    taper and only their first and last :data:`TIP_SHARE` (by x) are compared: where the
    taper narrows the stroke across but not along."""
    k = SUPERSAMPLING
    width = factor * brush.median_thickness
    squares, count = 0.0, 0
    for _, path in long_queries()[:2]:
        path = 0.5 * path + width + 20
        pressure = taper(len(path)) if tips else None
        small = brush.stroke(path, pressure, width, "#000000")
        # The large stroke's pixel centres over the small one's: x_small = (x_large + ½) / k − ½.
        large = brush.stroke(k * path + (k - 1) / 2, pressure, k * width, "#000000")
        if [s["exemplar"] for s in small.segments] != [s["exemplar"] for s in large.segments]:
            continue
        h, w = (
            int(np.ceil(path[:, 1].max() + width + 20)),
            int(np.ceil(path[:, 0].max() + width + 20)),
        )
        mine = _on_paper(small, (h, w))
        truth = _on_paper(large, (k * h, k * w)).reshape(h, k, w, k).mean(axis=(1, 3))
        touched = (mine < 99.5) | (truth < 99.5)
        if tips:
            x, (x0, x1) = np.arange(w), (path[0, 0], path[-1, 0])
            near_end = (x < x0 + TIP_SHARE * (x1 - x0)) | (x > x1 - TIP_SHARE * (x1 - x0))
            touched &= near_end[None, :]
        squares += float(np.sum((mine[touched] - truth[touched]) ** 2))
        count += int(touched.sum())
    return float(np.sqrt(squares / count)) if count else float("nan")


def _query_row(name: str, factor: float, tapered: bool, stroke: Stroke, ref: Texture) -> dict:
    measured = stroke_texture(stroke)
    longest, uses = repeat_stats(stroke.match.flat)
    return {
        "path": name,
        "width_factor": factor,
        "taper": tapered,
        "samples": len(stroke.query),
        "segments": len(stroke.match.segments),
        "longest_repeat_run": longest,
        "max_uses_of_one_sample": uses,
        "hf_ratio": [t / ref.hf for t in measured.hf_thirds],
        "anisotropy_log_ratio": abs(float(np.log(measured.anisotropy / ref.anisotropy))),
        "interior_anisotropy_log_ratio": abs(
            float(np.log(measured.interior_anisotropy / ref.interior_anisotropy))
        ),
        "correlation_length_ratio": measured.correlation_length / ref.correlation_length,
    }


def evaluate_library(library: Library, progress: bool = False) -> dict:
    """Per-library statistics of ``eval runtime``: repeats are the worst over the long
    queries, texture ratios their median, and the hold-one-out IoU over the exemplars."""
    if library.kind not in STROKE_KINDS:
        raise ValueError(f"{library.path}: a {library.kind!r} library paints no strokes")
    textures = [exemplar_texture(e) for e in library.exemplars]
    ref = Texture(
        float(np.median([t.hf for t in textures])),
        (np.nan, np.nan, np.nan),
        float(np.median([t.anisotropy for t in textures])),
        float(np.nanmedian([t.interior_anisotropy for t in textures])),
        float(np.median([t.correlation_length for t in textures])),
    )
    brush = Brush(library)
    margin = 40 + 1.5 * brush.median_thickness
    cases = [
        (name, path + margin, factor, tapered)
        for name, path in long_queries()
        for factor in WIDTHS
        for tapered in (False, True)
    ]
    if progress:
        cases = show_progress(cases, f"eval runtime {library.name}", "stroke")
    rows = []
    for name, path, factor, tapered in cases:
        pressure = taper(len(path)) if tapered else None
        stroke = brush.stroke(path, pressure, factor * brush.median_thickness, "#000000")
        rows.append(_query_row(name, factor, tapered, stroke, ref))
    thirds = np.array([r["hf_ratio"] for r in rows])
    ious = hold_one_out_iou(library)
    thin = {f"{factor:g}": thin_stroke_error(brush, factor) for factor in THIN_WIDTHS}
    thin["1_tapered_tips"] = thin_stroke_error(brush, 1.0, tips=True)
    return {
        "library": library.name,
        "version": library.version,
        "longest_repeat_run": max(r["longest_repeat_run"] for r in rows),
        "max_uses_of_one_sample": max(r["max_uses_of_one_sample"] for r in rows),
        "hf_ratio": {part: float(np.nanmedian(thirds[:, k])) for k, part in enumerate(PARTS)},
        "anisotropy_log_ratio": float(np.median([r["anisotropy_log_ratio"] for r in rows])),
        "interior_anisotropy_log_ratio": float(
            np.nanmedian([r["interior_anisotropy_log_ratio"] for r in rows])
        ),
        "correlation_length_ratio": float(np.median([r["correlation_length_ratio"] for r in rows])),
        "hold_one_out_iou_median": float(np.median(ious)),
        "hold_one_out_iou_min": float(np.min(ious)),
        "thin_stroke_error": thin,
        "exemplars": {
            "hf": ref.hf,
            "anisotropy": ref.anisotropy,
            "interior_anisotropy": ref.interior_anisotropy,
            "correlation_length_px": ref.correlation_length,
        },
        "queries": rows,
    }


def report_line(result: dict) -> str:
    """One line of ``eval runtime``'s table."""
    hf, thin = result["hf_ratio"], result["thin_stroke_error"]
    return (
        f"{result['library']:16s} {result['version']:8s} repeat run {result['longest_repeat_run']}"
        f"  uses {result['max_uses_of_one_sample']}"
        f"  hf {hf['first']:.2f}/{hf['middle']:.2f}/{hf['last']:.2f}"
        f"  anisotropy |log| {result['anisotropy_log_ratio']:.2f}"
        f" (interior {result['interior_anisotropy_log_ratio']:.2f})"
        f"  correlation length {result['correlation_length_ratio']:.2f}"
        f"  hold-one-out IoU {result['hold_one_out_iou_median']:.3f}"
        f"  thin-stroke ΔL* 0.25/0.5/1 × {thin['0.25']:.1f}/{thin['0.5']:.1f}/{thin['1']:.1f},"
        f" tapered tips {thin['1_tapered_tips']:.1f}"
    )

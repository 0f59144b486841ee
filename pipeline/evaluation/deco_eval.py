"""``eval deco``: DecoBrush's patterns against the exemplars' (dissertation §4.5, Fig. 4.9).

Per decorative library, on long queries (the preview pictures' 1000-px line, sine wave
and zigzag at the library's median thickness) and hold-one-out along each exemplar's own
spine (the library without it), for DecoBrush and for the warp-only path
(:class:`pipeline.runtime.brush.Brush`, §3.6.2) in the same run:

- ``neighbourhood_energy_ratio``: the mean distance (SDF px) from an output pixel's oriented
  5×5 neighbourhood to the nearest exemplar neighbourhood, ÷ the same for each exemplar's
  pixels against the other exemplars' (leave-one-out). Neighbourhoods are taken at the
  exemplars' scale (output offsets and distances divided by the stroke's scale), up along
  the query's direction, on pixels within 3 work px of ink.
- ``ornaments_per_1000px_ratio``: ornaments per 1000 px of spine ÷ the exemplars'. An
  ornament is a skeleton branch beyond a path's two ends (a leaf), a closed loop (a ring)
  or an end branch that turns by more than 270° (a curl, a spiral); branches shorter than
  the line's width are spurs, not ornaments.
- ``broken_ends_per_1000px_ratio``: spurs (skeleton ends of branches shorter than the
  line's width that end within a line width of paper: notches, nubs; not the short
  branch a round leaf's skeleton ends in at its centre) and the ends of fragments, per
  1000 px, ÷ the exemplars',
  both counts plus one half (so a ratio exists where the exemplars have none).
- ``detached_hairlines``: components apart from the largest whose mean width is under
  half the exemplars' thinnest line; the exemplars' own count is reported beside it.
- ``line_width_step_ratio``: the widest step of the main line's width between
  neighbouring spine samples (:func:`pipeline.runtime.deco.line_half_width`, exemplar px,
  the middle 80 % of the spine), the median over strokes ÷ the median over exemplars: a
  seam between exemplars of unlike line weight is a step the exemplars do not have.

scikit-image skeletons: this is the build side, never the runtime.
"""

from __future__ import annotations

from itertools import product

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree
from skimage.morphology import skeletonize

from pipeline.library.reader import Library
from pipeline.precompute.fields import oriented_neighbourhoods, signed_distance
from pipeline.runtime.brush import Brush, Stroke
from pipeline.runtime.deco import CLIP, DecoBrush, line_half_width, spine_depth
from pipeline.runtime.preview import long_queries as preview_queries

SAMPLES_PER_STROKE = 4000
"""Output pixels whose neighbourhoods are measured per stroke (seeded, evenly spread)."""
CURL_TURN = 1.5 * np.pi
LONG = ("line", "sine", "zigzag_sparse")
"""The long queries (:func:`pipeline.runtime.preview.long_queries`) measured."""
SHIFTS = (0.0, 0.25, 0.5, 0.75, 1.1, 1.6)
"""Shifts (px along x and y) at which each long query is painted by default: a
fraction of a pixel moves the work grid under the path, and with it where a seam leaves a
nub; over three strokes one nub moves the broken-end ratio by 0.5, over 18 by 0.09."""


def long_queries() -> dict[str, np.ndarray]:
    """The line, sine wave and zigzag of the preview pictures (1000 px wide)."""
    return {name: path for name, path in preview_queries() if name in LONG}


# -- skeleton statistics ---------------------------------------------------------------


def _neighbour_count(skeleton: np.ndarray) -> np.ndarray:
    kernel = np.ones((3, 3), int)
    kernel[1, 1] = 0
    return ndimage.convolve(skeleton.astype(int), kernel, mode="constant") * skeleton


def _trace(skeleton: np.ndarray, degree: np.ndarray, start: tuple[int, int], limit: int):
    """Pixels from an end point along the skeleton to a junction, another end or ``limit``."""
    path, previous, current = [start], None, start
    h, w = skeleton.shape
    while len(path) < limit:
        r, c = current
        step = [
            (r + dr, c + dc)
            for dr in (-1, 0, 1)
            for dc in (-1, 0, 1)
            if (dr or dc)
            and 0 <= r + dr < h
            and 0 <= c + dc < w
            and skeleton[r + dr, c + dc]
            and (r + dr, c + dc) != previous
            and (r + dr, c + dc) not in path[-3:]
        ]
        if not step:
            return path, "end"
        previous, current = current, step[0]
        path.append(current)
        if degree[current] >= 3:
            return path, "junction"
    return path, "limit"


def _turning(path: list[tuple[int, int]]) -> float:
    """Total absolute turning (rad) of a traced pixel path, on chords of 4 px."""
    points = np.array(path, np.float64)[::4]
    if len(points) < 3:
        return 0.0
    steps = np.diff(points, axis=0)
    angles = np.unwrap(np.arctan2(steps[:, 0], steps[:, 1]))
    return float(np.abs(np.diff(angles)).sum())


def shape_stats(ink: np.ndarray, line_width: float) -> dict:
    """Ornaments, spurs, fragment ends, thin components and skeleton length of a binary
    pattern (``line_width``: the line width below which a branch is a spur, px)."""
    ink = ndimage.binary_opening(ink, iterations=1) if ink.sum() > 50 else ink
    labels, count = ndimage.label(ink, structure=np.ones((3, 3)))
    if count == 0:
        return {"ornaments": 0, "broken_ends": 0, "skeleton_px": 0, "thin_components": 0}
    sizes = ndimage.sum(ink, labels, range(1, count + 1))
    main = int(np.argmax(sizes)) + 1
    skeleton = skeletonize(ink)
    degree = _neighbour_count(skeleton)
    depth = ndimage.distance_transform_edt(ink)
    ends = np.argwhere(skeleton & (degree == 1))
    spur_length = max(round(line_width), 3)
    ornaments = broken = 0
    component_ends: dict[int, int] = {}
    for r, c in ends:
        path, how = _trace(skeleton, degree, (int(r), int(c)), 4000)
        label = int(labels[r, c])
        if how == "junction" and len(path) < spur_length:
            # A nub on an outline ends within a line width of paper; a short branch ending
            # deeper is the medial axis of a broad blade (a round leaf), neither a nub nor
            # an ornament of its own.
            broken += depth[r, c] <= line_width
            continue
        if label != main and skeleton[labels == label].sum() < 3 * spur_length:
            broken += 1  # a fragment
            continue
        component_ends[label] = component_ends.get(label, 0) + 1
        if _turning(path[: 40 * spur_length]) > CURL_TURN:
            ornaments += 1
    ornaments += sum(max(n - 2, 0) for n in component_ends.values())
    holes = ndimage.label(ndimage.binary_fill_holes(ink) & ~ink)[1]
    ornaments += holes
    # Thin components: mean width 2 · area / skeleton length.
    thin = 0
    for label in range(1, count + 1):
        if label == main:
            continue
        length = max(int(skeleton[labels == label].sum()), 1)
        if 2 * sizes[label - 1] / length < 0.5 * line_width and length >= 3 * spur_length:
            thin += 1
    return {
        "ornaments": int(ornaments),
        "broken_ends": int(broken),
        "skeleton_px": int(skeleton.sum()),
        "thin_components": thin,
    }


# -- neighbourhood energy --------------------------------------------------------------


def _library_hoods(library: Library) -> list[np.ndarray]:
    return [
        np.clip(e.array("neighbourhoods_0").astype(np.float32) / 10.0, -CLIP, CLIP)
        for e in library.exemplars
    ]


def exemplar_energy(hoods: list[np.ndarray], rng: np.random.Generator) -> float:
    """Mean distance of each exemplar's neighbourhoods to the others' nearest (LOO)."""
    out = []
    for k, own in enumerate(hoods):
        others = np.concatenate([h for j, h in enumerate(hoods) if j != k])
        pick = rng.choice(len(own), min(len(own), 1000), replace=False)
        out.append(cKDTree(others).query(own[pick], eps=0.5)[0])
    return float(np.mean(np.concatenate(out)))


def stroke_energy(
    sdf: np.ndarray, scale: float, direction: np.ndarray, tree: cKDTree, rng
) -> float:
    """Mean distance of an output's neighbourhoods (at the exemplars' scale) to the
    nearest exemplar one; ``direction`` ``(h, w, 2)`` the query's per pixel."""
    near = ndimage.binary_dilation(sdf < 0, iterations=max(round(3 * scale), 1))
    ys, xs = np.nonzero(near)
    if len(ys) == 0:
        return float("nan")
    pick = rng.choice(len(ys), min(len(ys), SAMPLES_PER_STROKE), replace=False)
    pixels = np.stack([xs[pick], ys[pick]], axis=1)
    # Offsets of one exemplar pixel are ``scale`` output pixels; distances 1/scale.
    hoods = oriented_neighbourhoods(sdf / scale, direction * scale, pixels, radius=2)
    return float(np.mean(tree.query(np.clip(hoods, -CLIP, CLIP), eps=0.5)[0]))


def _direction(stroke: Stroke) -> np.ndarray:
    """The query's unit direction at every pixel of the stroke's window (nearest sample)."""
    x = stroke.query.x - np.array(stroke.origin)
    t = np.gradient(x, axis=0)
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-9)
    h, w = stroke.shape
    rows, cols = np.mgrid[0:h, 0:w]
    nearest = cKDTree(x).query(np.stack([cols.ravel(), rows.ravel()], axis=1))[1]
    return t[nearest].reshape(h, w, 2)


def _sdf_of(stroke: Stroke) -> np.ndarray:
    """The output's own signed distance, from its coverage (the same for both methods)."""
    return signed_distance(np.pad(stroke.coverage, 4))[4:-4, 4:-4]


# -- the evaluation --------------------------------------------------------------------


def line_step(ink: np.ndarray, spine: np.ndarray, scale: float = 1.0) -> float:
    """The widest change of the main line's width (px ÷ ``scale``) between neighbouring
    samples of ``spine`` (px of ``ink``) over the middle 80 % of it."""
    width = 2.0 * line_half_width(spine_depth(ink, spine)) / scale
    n = len(width)
    middle = width[int(0.1 * n) : max(int(0.9 * n), int(0.1 * n) + 2)]
    return float(np.abs(np.diff(middle)).max()) if len(middle) > 1 else 0.0


def _measure(stroke: Stroke, scale: float, tree, line_width: float, rng) -> dict:
    sdf = _sdf_of(stroke)
    stats = shape_stats(sdf < 0, line_width * scale)
    spine_px = float(np.linalg.norm(np.diff(stroke.query.x, axis=0), axis=1).sum()) / scale
    spine = stroke.query.x - np.array(stroke.origin)
    return {
        "line_step_px": line_step(sdf < 0, spine, scale),
        "energy": stroke_energy(sdf, scale, _direction(stroke), tree, rng),
        "ornaments_per_1000px": 1000.0 * stats["ornaments"] / spine_px,
        "broken_per_1000px": 1000.0 * stats["broken_ends"] / spine_px,
        "thin_components": stats["thin_components"],
    }


def _exemplar_shapes(library: Library) -> tuple[float, float, float, int]:
    """Ornaments and broken ends per 1000 px of the exemplars' spines, their thinnest
    median line width, and their thin components."""
    widths = [float(np.median(e.samples.thickness)) for e in library.exemplars]
    line_width = 0.5 * min(widths)
    ornaments = broken = length = thin = 0.0
    for e in library.exemplars:
        stats = shape_stats(e.array("sdf_0").astype(np.float32) < 0, line_width)
        ornaments += stats["ornaments"]
        broken += stats["broken_ends"]
        thin += stats["thin_components"]
        length += float(np.linalg.norm(np.diff(e.samples.x, axis=0), axis=1).sum())
    per = 1000.0 / max(length, 1.0)
    return ornaments * per, broken * per, line_width, int(thin)


def evaluate_deco(
    library: Library,
    hold_out: int | None = None,
    seed: int = 0,
    offsets: tuple[float, ...] = SHIFTS,
) -> dict:
    """Every measure of the module docstring for one decorative library (``hold_out``: how
    many exemplars to hold out in turn, default all; ``offsets``: shifts, px along x and
    y, of the long queries, each another stroke)."""
    rng = np.random.default_rng(seed)
    hoods = _library_hoods(library)
    tree = cKDTree(np.concatenate(hoods))
    base_energy = exemplar_energy(hoods, rng)
    ex_orn, ex_broken, line_width, ex_thin = _exemplar_shapes(library)
    ex_step = float(
        np.median([line_step(e.array("sdf_0") < 0, e.samples.x) for e in library.exemplars])
    )
    deco, warp = DecoBrush(library), Brush(library)
    width = deco.median_thickness
    rows = []
    for (name, path), offset in product(long_queries().items(), offsets):
        query = f"{name}+{offset:g}px" if offset else name
        for method, brush in (("deco", deco), ("warp", warp)):
            stroke = brush.stroke(path + 2 * width + offset, width=width)
            scale = max(width, 1.0) / brush.median_thickness
            rows.append(
                {"query": query, "method": method, **_measure(stroke, scale, tree, line_width, rng)}
            )
    held = library.exemplars if hold_out is None else library.exemplars[:hold_out]
    for e in held:
        s = e.samples
        pressure = np.clip(s.thickness / s.thickness.max(), 0.05, 1.0)
        for method, make in (("deco", DecoBrush), ("warp", Brush)):
            brush = make(library, exclude=(e.id,))
            stroke = brush.stroke(s.x.astype(np.float64), pressure, float(s.thickness.max()))
            scale = float(np.median(s.thickness.max() * pressure)) / brush.median_thickness
            rows.append(
                {
                    "query": f"hold_out:{e.id}",
                    "method": method,
                    **_measure(stroke, max(scale, 1e-3), tree, line_width, rng),
                }
            )
    summary = {}
    for method in ("deco", "warp"):
        mine = [r for r in rows if r["method"] == method]
        for part, chosen in (
            ("long", [r for r in mine if ":" not in r["query"]]),
            ("hold_out", [r for r in mine if ":" in r["query"]]),
            ("all", mine),
        ):
            if not chosen:
                continue
            summary[f"{method}_{part}"] = {
                "neighbourhood_energy_ratio": float(np.nanmean([r["energy"] for r in chosen]))
                / base_energy,
                "ornaments_per_1000px_ratio": float(
                    np.mean([r["ornaments_per_1000px"] for r in chosen])
                )
                / max(ex_orn, 1e-9),
                "broken_ends_per_1000px_ratio": (
                    float(np.mean([r["broken_per_1000px"] for r in chosen])) + 0.5
                )
                / (ex_broken + 0.5),
                "detached_hairlines": int(sum(r["thin_components"] for r in chosen)),
                "line_width_step_ratio": float(np.median([r["line_step_px"] for r in chosen]))
                / max(ex_step, 1e-9),
            }
    deco_all, warp_all = summary["deco_all"], summary["warp_all"]
    summary["energy_vs_warp"] = (
        deco_all["neighbourhood_energy_ratio"] / warp_all["neighbourhood_energy_ratio"]
    )
    return {
        "library": library.name,
        "version": library.version,
        "exemplars": {
            "neighbourhood_energy": base_energy,
            "ornaments_per_1000px": ex_orn,
            "broken_ends_per_1000px": ex_broken,
            "thin_components": ex_thin,
            "line_width_px": line_width,
            "line_step_px": ex_step,
        },
        "summary": summary,
        "strokes": rows,
    }


def deco_report(result: dict) -> str:
    """Human-readable lines of one library's evaluation."""
    lines = [f"{result['library']} {result['version']}:"]
    for key in ("deco_long", "deco_hold_out", "deco_all", "warp_all"):
        if key not in result["summary"]:
            continue
        s = result["summary"][key]
        lines.append(
            f"  {key:14s} energy {s['neighbourhood_energy_ratio']:.2f}  ornaments "
            f"{s['ornaments_per_1000px_ratio']:.2f}  broken ends "
            f"{s['broken_ends_per_1000px_ratio']:.2f}  hairlines {s['detached_hairlines']}"
            f"  line-width steps {s['line_width_step_ratio']:.2f}"
        )
    lines.append(f"  energy deco / warp {result['summary']['energy_vs_warp']:.2f}")
    return "\n".join(lines)

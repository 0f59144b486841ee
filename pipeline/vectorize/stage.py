"""The ``vectorize`` stage: spine, outline, ribs and uv per exemplar (§4.4.2, §3.5.1).

Reads ``<mask dir>/<exemplar_id>/`` (``lightness.png``, ``alpha.png``, ``mask.png``), an
optional annotation ``<annotations>/<exemplar_id>.json``, and writes
``<out>/<exemplar_id>/``:

- ``vector.json``: ``spine`` (the samples ``[x, y]``), ``samples`` (``x``, ``l``, ``r``
  per sample), ``ribs``, ``outline``, ``u`` per sample, width, end points and where they
  came from, the solver and its fit — all in the exemplar's px;
- ``uv.exr``: float channels R = u, G = v, B = 1 inside the stroke region (0 outside,
  where u and v are 0);
- ``contact.png``: spine (red), ribs (yellow left, magenta right) and outline (green)
  over the exemplar.
"""

from __future__ import annotations

import json
import shutil
import sys
from dataclasses import dataclass
from functools import cached_property, partial
from pathlib import Path

import cv2
import numpy as np
from scipy import ndimage

from pipeline import __version__
from pipeline.atomic import atomic_dir, remove_stale_dirs, write_json_atomic
from pipeline.contact_sheet import contact_sheet, thumbnail
from pipeline.errors import InputError
from pipeline.formats.annotation import Annotation, AnnotationError, load_annotation
from pipeline.geometry import arc_length
from pipeline.image_io import read_grey, read_rgb8, write_exr
from pipeline.inputs import inputs_sha256
from pipeline.morphology import fill_holes
from pipeline.parallel import ItemResult, run_items
from pipeline.png import write_png
from pipeline.progress import report, sweep_stopped_run
from pipeline.vectorize.endpoints import curl_free_span, propose_endpoints
from pipeline.vectorize.etf import edge_tangent_flow
from pipeline.vectorize.ribs import greedy_ribs, outline_polygon
from pipeline.vectorize.spine import (
    SpineGraph,
    SpineResult,
    SpineWeights,
    resample_spine,
    shortest_path,
    solve_spine,
    spine_graph,
)
from pipeline.vectorize.uv import uv_from_ribs


class VectorizeError(InputError):
    """An exemplar that cannot be vectorised as given (mask or annotation)."""


@dataclass
class Vectorized:
    """The vector representation of one exemplar (exemplar px)."""

    spine: SpineResult
    samples: np.ndarray
    left: np.ndarray
    right: np.ndarray
    outline: np.ndarray
    uv: np.ndarray
    region: np.ndarray
    endpoints: tuple[np.ndarray, np.ndarray]
    endpoint_source: str


def apply_mask_edits(mask: np.ndarray, annotation: Annotation | None) -> np.ndarray:
    """The mask with the annotator's brush strokes (add / erase) painted in."""
    if annotation is None or not annotation.mask_edits:
        return mask
    canvas = mask.astype(np.uint8).copy()
    for edit in annotation.mask_edits:
        pts = np.round(np.array(edit.points)).astype(np.int32).reshape(-1, 1, 2)
        value = 1 if edit.op == "add" else 0
        thickness = max(1, round(2 * edit.radius_px))
        cv2.polylines(canvas, [pts], False, value, thickness)
        for x, y in pts[:, 0]:
            cv2.circle(canvas, (int(x), int(y)), max(1, round(edit.radius_px)), value, -1)
    return canvas > 0


def closed_region(region: np.ndarray, radius_px: int) -> np.ndarray:
    """The region with gaps narrower than ``2 radius_px`` closed and holes filled."""
    if radius_px <= 0:
        return region
    pad = radius_px + 1
    disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius_px + 1,) * 2)
    closed = cv2.morphologyEx(np.pad(region.astype(np.uint8), pad), cv2.MORPH_CLOSE, disk)
    return fill_holes(closed[pad:-pad, pad:-pad] > 0)


def _check_point(name: str, point: np.ndarray, prepared: PreparedExemplar, where: str):
    h, w = prepared.solid.shape
    x, y = point
    if not (0 <= x < w and 0 <= y < h):
        raise VectorizeError(
            where,
            f"the {name} point ({x:.1f}, {y:.1f}) lies outside the {w}×{h} exemplar",
            "click it on the stroke in the annotation UI",
        )
    off = prepared.distance_outside[int(y), int(x)]
    if off > prepared.snap_tolerance_px:
        raise VectorizeError(
            where,
            f"the {name} point ({x:.1f}, {y:.1f}) is {off:.0f} px off the stroke",
            "click it on the stroke in the annotation UI",
        )


def stroke_region(mask: np.ndarray, min_piece_px: int, where: str) -> np.ndarray:
    """The mask as one piece (tiny specks ignored), or a clear error."""
    if not mask.any():
        raise VectorizeError(where, "the mask is empty", "re-run mask or paint it in the UI")
    labels, _ = ndimage.label(mask)
    sizes = np.bincount(labels.ravel())[1:]
    big = np.nonzero(sizes >= min_piece_px)[0]
    if len(big) == 0:
        raise VectorizeError(where, "the mask holds only specks", "paint the stroke in the UI")
    if len(big) > 1:
        raise VectorizeError(
            where,
            f"the mask is in {len(big)} pieces (sizes {', '.join(str(s) for s in sizes[big])} px)",
            "join them with the mask brush in the annotation UI, or reject the exemplar",
        )
    return labels == big[0] + 1


def exemplar_tangent(lightness_L: np.ndarray, params: dict) -> np.ndarray:
    """The edge tangent flow of an exemplar's lightness (§4.4.2; depends on nothing else)."""
    tangent, _ = edge_tangent_flow(
        lightness_L / 100.0, int(params["etf_radius_px"]), int(params["etf_iterations"])
    )
    return tangent


class PreparedExemplar:
    """What stays fixed while an annotator edits the spine: region, flow and spine graph.

    The annotation UI proposes a spine on every click; preparing once per exemplar (and
    mask edit) keeps a proposal to the Dijkstra solve and the rib casting.
    """

    def __init__(
        self,
        mask: np.ndarray,
        tangent: np.ndarray,
        mask_edits: Annotation | None,
        params: dict,
        where: str = "<exemplar>",
    ):
        self.params = params
        self.where = where
        self.tangent = tangent
        self.region = stroke_region(
            apply_mask_edits(mask, mask_edits), int(params["min_piece_px"]), where
        )
        # The spine is solved in the region with wide bristle gaps closed too (real
        # dry-brush strokes leave gaps wider than the mask stage closes); the outline
        # stays the mask's.
        self.solid = closed_region(self.region, int(params["region_closing_px"]))
        self.snap_tolerance_px = float(params["snap_tolerance_px"])

    @cached_property
    def distance_outside(self) -> np.ndarray:
        """Distance (px) of every pixel from the solid region."""
        return ndimage.distance_transform_edt(~self.solid)

    @cached_property
    def half_width(self) -> np.ndarray:
        """Distance (px) of every pixel of the solid region from its edge."""
        return ndimage.distance_transform_edt(self.solid)

    @cached_property
    def graph(self) -> SpineGraph:
        """The Dijkstra solver's band graph over the solid region."""
        return spine_graph(self.solid, self.tangent, int(self.params["band_px"]))

    @cached_property
    def outline(self) -> np.ndarray:
        """The region's outline polygon (§3.5.1)."""
        return outline_polygon(self.region, int(self.params["outline_margin_px"]))


def proposed_ends(
    prepared: PreparedExemplar, alpha: np.ndarray, weights: SpineWeights
) -> tuple[np.ndarray, np.ndarray]:
    """Automatic start and end points; with ``curl_radius`` set (decorative libraries),
    moved in off any curl or spiral the path between them ends in (§4.4.2: the spine is
    the main line, its end ornaments hang off it).

    Raises
    ------
    VectorizeError
        An empty region.
    """
    try:
        start, end = propose_endpoints(prepared.solid, alpha)
    except ValueError as exc:
        raise VectorizeError(prepared.where, str(exc), "check the mask") from exc
    radius = float(prepared.params["curl_radius"])
    if radius <= 0:
        return start, end
    try:
        path, _ = shortest_path(prepared.graph, start, end, weights)
    except ValueError as exc:
        raise VectorizeError(prepared.where, str(exc), "fix the mask") from exc
    cols, rows = np.round(path).astype(int).T
    half_width = float(np.median(prepared.half_width[rows, cols]))
    first, last, dense = curl_free_span(path, half_width, radius)
    return dense[first], dense[last]


def exemplar_spine(
    prepared: PreparedExemplar, alpha: np.ndarray, annotation: Annotation | None
) -> tuple[SpineResult, np.ndarray, np.ndarray, str]:
    """The spine from the annotation (rough polyline or end points) or the proposal.

    Returns the spine, its start and end points and where they came from
    (``"annotation"`` or ``"proposal"``).

    Raises
    ------
    VectorizeError
        End points outside the image, off the stroke, equal or not connected.
    """
    params, where = prepared.params, prepared.where
    if annotation is not None and annotation.mode == "spine" and annotation.spine:
        polyline = np.array(annotation.spine)
        for k, name in ((0, "first spine"), (-1, "last spine")):
            _check_point(name, polyline[k], prepared, where)
        return solve_spine("hand_drawn", polyline), polyline[0], polyline[-1], "annotation"
    weights = SpineWeights(
        float(params["w_f"]), float(params["w_c"]), float(params["p"]), float(params["w_d"])
    )
    if annotation is not None and annotation.start and annotation.end:
        start, end = np.array(annotation.start), np.array(annotation.end)
        source = "annotation"
    else:
        start, end = proposed_ends(prepared, alpha, weights)
        source = "proposal"
    _check_point("start", start, prepared, where)
    _check_point("end", end, prepared, where)
    if np.linalg.norm(end - start) < 2.0:
        raise VectorizeError(
            where, "the start and end points are the same", "click two different ends"
        )
    try:
        spine = solve_spine(
            "dijkstra_etf",
            prepared.graph,
            start=start,
            end=end,
            weights=weights,
            max_fit_residual_px=float(params["max_fit_residual_px"]),
        )
    except ValueError as exc:
        raise VectorizeError(where, str(exc), "fix the mask or the end points") from exc
    return spine, start, end, source


def exemplar_ribs(
    prepared: PreparedExemplar, spine: SpineResult
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Spine samples and their left and right rib ends (§3.5.1 greedy ribs)."""
    params = prepared.params
    samples = resample_spine(
        spine.curve,
        float(params["sample_spacing_px"]),
        int(params["samples_min"]),
        int(params["samples_max"]),
    )
    left = greedy_ribs(samples, prepared.outline, +1.0)
    right = greedy_ribs(samples, prepared.outline, -1.0)
    return samples, left, right


def vectorize_exemplar(
    lightness_L: np.ndarray,
    alpha: np.ndarray,
    mask: np.ndarray,
    annotation: Annotation | None,
    params: dict,
    where: str = "<exemplar>",
) -> Vectorized:
    """Spine, samples, ribs, outline and uv of one exemplar (pure function).

    Raises
    ------
    VectorizeError
        Empty mask, a mask in several pieces, end points outside the image, off the
        stroke or equal.
    """
    prepared = PreparedExemplar(
        mask, exemplar_tangent(lightness_L, params), annotation, params, where
    )
    spine, start, end, source = exemplar_spine(prepared, alpha, annotation)
    samples, left, right = exemplar_ribs(prepared, spine)
    margin = int(params["outline_margin_px"])
    region = prepared.region
    inside = cv2.fillPoly(
        np.zeros(region.shape, np.uint8), [np.round(prepared.outline).astype(np.int32)], 1
    ).astype(bool) | cv2.dilate(region.astype(np.uint8), np.ones((2 * margin + 1,) * 2)).astype(
        bool
    )
    uv = uv_from_ribs(samples, left, right, inside, float(params["mba_finest_px"]))
    return Vectorized(
        spine, samples, left, right, prepared.outline, uv, inside, (start, end), source
    )


def _r(points: np.ndarray) -> list:
    return np.round(np.asarray(points, np.float64), 3).tolist()


def vector_record(exemplar_id: str, v: Vectorized, params: dict) -> dict:
    """The ``vector.json`` object."""
    s = arc_length(v.samples)
    return {
        "id": exemplar_id,
        "pipeline_version": __version__,
        "spine": _r(v.samples),
        "samples": [
            {"x": _r(x), "l": _r(lp), "r": _r(rp)}
            for x, lp, rp in zip(v.samples, v.left, v.right, strict=True)
        ],
        "u": np.round(s / max(s[-1], 1e-9), 6).tolist(),
        "width_px": np.round(
            np.linalg.norm(v.left - v.samples, axis=1)
            + np.linalg.norm(v.right - v.samples, axis=1),
            3,
        ).tolist(),
        "ribs": {
            "left": [[*_r(x), *_r(lp)] for x, lp in zip(v.samples, v.left, strict=True)],
            "right": [[*_r(x), *_r(r)] for x, r in zip(v.samples, v.right, strict=True)],
        },
        "outline": _r(v.outline),
        "spine_dense": _r(v.spine.curve[:: max(1, len(v.spine.curve) // 200)]),
        "length_px": round(float(s[-1]), 3),
        "endpoints": {
            "start": _r(v.endpoints[0]),
            "end": _r(v.endpoints[1]),
            "source": v.endpoint_source,
        },
        "solver": {
            "method": v.spine.method,
            "fit": v.spine.fit,
            "fit_residual_px": round(v.spine.fit_residual_px, 4),
            "path_cost": None if v.spine.path_cost is None else round(v.spine.path_cost, 4),
        },
        "uv_coverage": round(float(np.isfinite(v.uv[..., 0]).mean()), 6),
        "params": {k: params[k] for k in sorted(params)},
    }


def overlay(lightness_L: np.ndarray, v: Vectorized) -> np.ndarray:
    """8-bit picture: outline (green), ribs (yellow / magenta), spine (red) over the exemplar."""
    grey = np.round(np.clip(lightness_L / 100.0, 0, 1) * 255).astype(np.uint8)
    image = np.ascontiguousarray(np.dstack([grey] * 3))
    cv2.polylines(image, [np.round(v.outline).astype(np.int32)], True, (40, 190, 40), 1)
    for x, lp, rp in zip(v.samples, v.left, v.right, strict=True):
        cv2.line(
            image, tuple(np.round(x).astype(int)), tuple(np.round(lp).astype(int)), (230, 200, 0), 1
        )
        cv2.line(
            image, tuple(np.round(x).astype(int)), tuple(np.round(rp).astype(int)), (220, 0, 220), 1
        )
    cv2.polylines(image, [np.round(v.samples).astype(np.int32)], False, (230, 20, 20), 2)
    for point, colour in ((v.endpoints[0], (0, 160, 0)), (v.endpoints[1], (0, 0, 200))):
        cv2.circle(image, tuple(np.round(point).astype(int)), 4, colour, -1)
    return image


def read_exemplar(folder: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lightness (L*), alpha and mask of a mask-stage exemplar folder."""

    def grey(name: str) -> np.ndarray:
        try:
            return read_grey(folder / name)
        except OSError as exc:
            raise VectorizeError(folder / name, "missing or unreadable", "re-run mask") from exc

    return grey("lightness.png") * 100.0, grey("alpha.png"), grey("mask.png") > 0.5


def write_vectorized(
    out_dir: Path, exemplar_id: str, lightness_L, v: Vectorized, params, digest: str = ""
) -> None:
    """Write ``vector.json``, ``uv.exr`` and ``contact.png`` of one exemplar atomically.

    ``digest`` (:func:`pipeline.inputs.inputs_sha256` of the inputs) is recorded
    so an unchanged exemplar is not rebuilt.
    """
    with atomic_dir(Path(out_dir) / exemplar_id) as tmp:
        write_json_atomic(
            tmp / "vector.json", {**vector_record(exemplar_id, v, params), "inputs_sha256": digest}
        )
        valid = np.isfinite(v.uv[..., 0])
        uv = np.where(valid[..., None], v.uv, 0.0)
        write_exr(
            tmp / "uv.exr",
            np.dstack([uv, valid.astype(np.float32)]),
            {"exemplar:id": exemplar_id, "exemplar:channels": "R=u G=v B=inside"},
        )
        write_png(tmp / "contact.png", overlay(lightness_L, v))


def vectorize_one(
    folder: Path, out_dir: Path, params: dict, annotations_dir: Path | None
) -> ItemResult:
    """Vectorise one mask folder's exemplar into ``out_dir`` (skipped when unchanged)."""
    exemplar_id = folder.name
    try:
        annotation = None
        if annotations_dir is not None:
            path = Path(annotations_dir) / f"{exemplar_id}.json"
            if path.is_file():
                annotation = load_annotation(path)
        if annotation is not None and annotation.status == "rejected":
            shutil.rmtree(out_dir / exemplar_id, ignore_errors=True)
            by = annotation.annotator or "annotator"
            return ItemResult("skipped", [f"note: {exemplar_id}: rejected by {by}"])
        inputs = [folder / n for n in ("lightness.png", "alpha.png", "mask.png")]
        if annotation is not None:
            inputs.append(Path(annotations_dir) / f"{exemplar_id}.json")
        digest = inputs_sha256(inputs, params)
        previous = out_dir / exemplar_id / "vector.json"
        if previous.is_file() and read_vector(previous.parent).get("inputs_sha256") == digest:
            tile = thumbnail(read_rgb8(previous.parent / "contact.png"), 240)
            return ItemResult("unchanged", tile=(tile, [exemplar_id[-24:]]))
        lightness_L, alpha, mask = read_exemplar(folder)
        v = vectorize_exemplar(lightness_L, alpha, mask, annotation, params, str(folder))
    except (VectorizeError, AnnotationError) as exc:
        return ItemResult("failed", [f"error: {exc}"])
    write_vectorized(out_dir, exemplar_id, lightness_L, v, params, digest)
    return ItemResult("done", tile=(thumbnail(overlay(lightness_L, v), 240), [exemplar_id[-24:]]))


def run_vectorize(
    mask_dir: Path, out_dir: Path, params: dict, annotations_dir: Path | None = None
) -> int:
    """Vectorise every exemplar of a mask folder, on every core; one line per failure."""
    folders = sorted(p.parent for p in Path(mask_dir).glob("*/exemplar.json"))
    sweep_stopped_run(out_dir, "vectorize")
    for stale in remove_stale_dirs(out_dir, {f.name for f in folders}):
        report(f"note: {stale}: no longer in {mask_dir}, removed")
    work = partial(vectorize_one, out_dir=out_dir, params=params, annotations_dir=annotations_dir)
    outcomes, tiles = run_items(work, folders, desc="vectorize", unit="exemplar", out_dir=out_dir)
    if tiles:
        write_png(out_dir / "contact_sheet.png", contact_sheet(tiles, columns=6))
    unchanged, skipped, failed = (outcomes[k] for k in ("unchanged", "skipped", "failed"))
    print(
        f"vectorized {len(tiles)} of {len(folders)} exemplars into {out_dir}"
        + (f" ({unchanged} unchanged)" if unchanged else "")
        + (f" ({skipped} rejected)" if skipped else "")
        + (f"; {failed} failed" if failed else ""),
        file=sys.stderr,
    )
    return 2 if failed else 0


def read_vector(folder: Path) -> dict:
    """A written ``vector.json``."""
    return json.loads((Path(folder) / "vector.json").read_text())

"""Spine proposals for the annotation UI: the vectorize stage's code, answered at once.

Given end points (DecoBrush, §4.4.2) or a rough polyline (RealBrush, §3.5.1), the
service runs the same functions as the ``vectorize`` stage and returns spine, ribs and
outline. The parts that do not change while the annotator clicks — the exemplar's
images, its edge tangent flow and, per mask edit, the region and the solver's graph —
are kept in small LRU caches, so a proposal costs one Dijkstra solve and the rib casting.
"""

from __future__ import annotations

import json
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from pipeline.formats.annotation import Annotation
from pipeline.image_io import read_grey, read_image, to_srgb8
from pipeline.vectorize.stage import (
    PreparedExemplar,
    exemplar_ribs,
    exemplar_spine,
    exemplar_tangent,
    read_exemplar,
)
from pipeline.vectorize.uv import uv_from_ribs

VERTEX_TOLERANCE_PX = 2.0
"""How far the editable vertices may stray from the solved spine (Douglas–Peucker)."""


class _LRU:
    """A tiny thread-safe least-recently-used cache."""

    def __init__(self, size: int):
        self.size = size
        self._items: OrderedDict = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key, make: Callable[[], object]):
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                return self._items[key]
        value = make()  # outside the lock: other exemplars are not held up
        with self._lock:
            self._items[key] = value
            self._items.move_to_end(key)
            while len(self._items) > self.size:
                self._items.popitem(last=False)
        return value


def _r(points: np.ndarray) -> list:
    return np.round(np.asarray(points, np.float64), 2).tolist()


def editable_vertices(curve: np.ndarray, tolerance_px: float = VERTEX_TOLERANCE_PX) -> np.ndarray:
    """A few vertices that follow a dense spine within ``tolerance_px`` (for dragging)."""
    approx = cv2.approxPolyDP(curve.astype(np.float32).reshape(-1, 1, 2), tolerance_px, False)
    return approx.reshape(-1, 2).astype(np.float64)


class SpineService:
    """Spine, ribs and outline of an exemplar folder for a (partial) annotation."""

    def __init__(self, params_of: Callable[[str], dict], cache_size: int = 16):
        self._params_of = params_of
        self._params: dict[str, dict] = {}
        self._images = _LRU(cache_size)
        self._prepared = _LRU(2 * cache_size)

    def params(self, folder: Path) -> dict:
        """The vectorize values of the exemplar's library (its folder's parent, as in
        ``<masks>/<library>/<exemplar_id>/``): what the vectorize stage would use."""
        library = Path(folder).parent.name
        if library not in self._params:
            self._params[library] = self._params_of(library)
        return self._params[library]

    def _exemplar(self, folder: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        def load():
            lightness_L, alpha, mask = read_exemplar(folder)
            return lightness_L, alpha, mask, exemplar_tangent(lightness_L, self.params(folder))

        return self._images.get(str(folder), load)

    def prepared(self, folder: Path, annotation: Annotation | None) -> PreparedExemplar:
        """The prepared exemplar for the annotation's mask edits (cached)."""
        _, _, mask, tangent = self._exemplar(folder)
        edits = [] if annotation is None else annotation.to_json()["mask_edits"]
        key = (str(folder), json.dumps(edits))
        return self._prepared.get(
            key,
            lambda: PreparedExemplar(mask, tangent, annotation, self.params(folder), str(folder)),
        )

    def propose(self, folder: Path, annotation: Annotation | None) -> dict:
        """Spine, vertices, ribs and outline (exemplar px) as a JSON-ready object.

        Raises
        ------
        pipeline.vectorize.stage.VectorizeError
            Points off the stroke or outside the image, a mask in several pieces, ...
        """
        began = time.perf_counter()
        _, alpha, _, _ = self._exemplar(folder)
        prepared = self.prepared(folder, annotation)
        spine, start, end, source = exemplar_spine(prepared, alpha, annotation)
        samples, left, right = exemplar_ribs(prepared, spine)
        if annotation is not None and annotation.mode == "spine" and annotation.spine:
            vertices = np.array(annotation.spine)
        else:
            vertices = editable_vertices(spine.curve)
        return {
            "start": _r(start),
            "end": _r(end),
            "source": source,
            "spine": _r(samples),
            "vertices": _r(vertices),
            "ribs": {"left": _r(left), "right": _r(right)},
            "outline": _r(prepared.outline),
            "solver": {"method": spine.method, "fit": spine.fit},
            "seconds": round(time.perf_counter() - began, 4),
        }

    def uv_picture(self, folder: Path, annotation: Annotation | None) -> np.ndarray:
        """The uv field of the proposed spine as 8-bit RGBA: u red, v green, outside clear."""
        _, alpha, _, _ = self._exemplar(folder)
        prepared = self.prepared(folder, annotation)
        spine, _, _, _ = exemplar_spine(prepared, alpha, annotation)
        samples, left, right = exemplar_ribs(prepared, spine)
        uv = uv_from_ribs(
            samples, left, right, prepared.region, float(prepared.params["mba_finest_px"])
        )
        valid = np.isfinite(uv[..., 0])
        rgba = np.zeros((*valid.shape, 4), np.uint8)
        rgba[..., 0] = np.round(np.where(valid, uv[..., 0], 0) * 255)
        rgba[..., 1] = np.round(np.where(valid, uv[..., 1], 0) * 255)
        rgba[..., 3] = np.where(valid, 200, 0)
        return rgba


def exemplar_picture(folder: Path, layer: str) -> np.ndarray:
    """An exemplar's picture for the UI: ``colour`` (sRGB over white paper) or ``mask``/``alpha``.

    Raises
    ------
    ValueError
        An unknown layer.
    """
    if layer == "colour":
        rgba, _ = read_image(Path(folder) / "rgba.exr")
        a = np.clip(rgba[..., 3:4], 0.0, 1.0)
        return to_srgb8(rgba[..., :3] * a + (1.0 - a))
    if layer in ("mask", "alpha"):
        return np.round(read_grey(Path(folder) / f"{layer}.png") * 255).astype(np.uint8)
    raise ValueError(f"unknown layer {layer!r}")

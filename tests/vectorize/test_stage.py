"""Vectorisation building blocks on synthetic images with analytic answers, and bad input."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from pipeline.formats.annotation import (
    AnnotationError,
    annotation_path,
    load_annotation,
    parse_annotation,
)
from pipeline.params import load_params
from pipeline.vectorize.endpoints import propose_endpoints
from pipeline.vectorize.etf import edge_tangent_flow
from pipeline.vectorize.graph_baseline import baseline_path_cost
from pipeline.vectorize.spine import SpineWeights, disc_maximum, shortest_path, spine_graph
from pipeline.vectorize.stage import VectorizeError, run_vectorize, vectorize_exemplar
from pipeline.vectorize.uv import mba

PARAMS = load_params("vectorize")


def _bar(h=120, w=300, x0=30, x1=270, y0=40, y1=80) -> np.ndarray:
    mask = np.zeros((h, w), bool)
    mask[y0:y1, x0:x1] = True
    return mask


def _streaky(mask: np.ndarray, seed: int = 0) -> np.ndarray:
    """Lightness with horizontal bristle streaks inside the mask."""
    rng = np.random.default_rng(seed)
    streaks = cv2.GaussianBlur(
        rng.standard_normal(mask.shape).astype(np.float32), (0, 0), 20, sigmaY=1
    )
    return np.where(mask, 30.0 + 100.0 * streaks, 100.0).astype(np.float32)


def test_mba_reproduces_a_smooth_surface():
    rng = np.random.default_rng(1)
    pts = rng.uniform(0, 200, (3000, 2))

    def f(x, y):
        return 0.01 * x + 0.002 * (y - 100) ** 2 / 10 + np.sin(x / 40.0)

    surface = mba(pts, f(pts[:, 0], pts[:, 1]), (200, 200))
    yy, xx = np.mgrid[0:200, 0:200] + 0.5
    error = np.abs(surface - f(xx, yy))[20:-20, 20:-20]
    assert error.mean() < 0.01 and error.max() < 0.08


def test_compiled_dijkstra_finds_the_optimal_path_cost():
    mask = _bar()
    tangent, _ = edge_tangent_flow(_streaky(mask) / 100.0)
    graph = spine_graph(mask, tangent)
    weights = SpineWeights()
    start, end = np.array([35.0, 60.0]), np.array([265.0, 55.0])
    path, cost = shortest_path(graph, start, end, weights)
    assert cost == pytest.approx(baseline_path_cost(graph, start, end, weights), rel=1e-6)
    # The centring term keeps a straight bar's spine on its middle row.
    assert np.abs(path[10:-10, 1] - 59.5).max() <= 2.0


@pytest.mark.parametrize("diameter", [1, 3, 5, 9, 21, 53, 101])
def test_disc_maximum_is_the_elliptical_dilation(diameter):
    """The centring field's local maximum, by nested rectangles, equals OpenCV's ellipse."""
    rng = np.random.default_rng(diameter)
    image = rng.random((83, 127)).astype(np.float32)
    element = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (diameter, diameter))
    assert np.array_equal(disc_maximum(image, diameter), cv2.dilate(image, element))
    with pytest.raises(ValueError, match="odd diameter"):
        disc_maximum(image, diameter + 1)


def test_proposal_centres_the_ends_of_a_blunt_stroke():
    start, end = propose_endpoints(_bar())
    ends = sorted([tuple(start), tuple(end)])
    assert abs(ends[0][1] - 59.5) <= 2 and abs(ends[1][1] - 59.5) <= 2
    assert ends[0][0] < 40 and ends[1][0] > 260


def test_bad_input_gets_a_clear_error_naming_the_exemplar():
    mask = _bar()
    light = _streaky(mask)
    alpha = mask.astype(np.float32)
    with pytest.raises(VectorizeError, match="ex1: the mask is empty"):
        vectorize_exemplar(light, alpha, np.zeros_like(mask), None, PARAMS, "ex1")
    two = mask.copy()
    two[:, 140:160] = False
    with pytest.raises(VectorizeError, match="2 pieces"):
        vectorize_exemplar(light, alpha, two, None, PARAMS, "ex2")
    for start, end, message in (
        ((-5, 60), (250, 60), "outside the 300×120 exemplar"),
        ((150, 5), (250, 60), "off the stroke"),
        ((100, 60), (100.5, 60), "the same"),
    ):
        annotation = parse_annotation(
            {
                "schema": 1,
                "exemplar_id": "ex3",
                "library": "t",
                "start": list(start),
                "end": list(end),
                "status": "accepted",
            }
        )
        with pytest.raises(VectorizeError, match=message):
            vectorize_exemplar(light, alpha, mask, annotation, PARAMS, "ex3")


def test_stage_goes_on_after_a_bad_exemplar(tmp_path):
    mask = _bar()
    for name, m in (("good", mask), ("empty", np.zeros_like(mask))):
        folder = tmp_path / "mask" / name
        folder.mkdir(parents=True)
        cv2.imwrite(str(folder / "mask.png"), m.astype(np.uint8) * 255)
        cv2.imwrite(str(folder / "alpha.png"), (m * 65535).astype(np.uint16))
        cv2.imwrite(
            str(folder / "lightness.png"),
            (np.clip(_streaky(m), 0, 100) / 100 * 65535).astype(np.uint16),
        )
        (folder / "exemplar.json").write_text(json.dumps({"id": name}))
    status = run_vectorize(tmp_path / "mask", tmp_path / "out", PARAMS)
    assert status == 2
    assert (tmp_path / "out" / "good" / "vector.json").is_file()
    assert not (tmp_path / "out" / "empty").exists()
    vector = json.loads((tmp_path / "out" / "good" / "vector.json").read_text())
    assert 30 <= len(vector["spine"]) <= 100


@pytest.mark.parametrize(
    ("obj", "message"),
    [
        ({"schema": 2, "exemplar_id": "a", "library": "b"}, "schema version 2"),
        ({"schema": 1, "exemplar_id": "../etc", "library": "b"}, "exemplar_id must be"),
        ({"schema": 1, "exemplar_id": "a", "library": "b", "colour": 1}, "unknown field"),
        ({"schema": 1, "exemplar_id": "a", "library": "b", "start": [1]}, "start must be"),
        ({"schema": 1, "exemplar_id": "a", "library": "b", "status": "ok"}, "status must be"),
        ({"schema": 1, "exemplar_id": "a", "library": "b", "revision": -1}, "revision"),
    ],
)
def test_annotations_are_validated(obj, message):
    with pytest.raises(AnnotationError, match=message):
        parse_annotation(obj, "raw/annotations/b/a.json")


def test_annotation_files_round_trip_and_names_are_safe(tmp_path):
    path = annotation_path(tmp_path, "lib", "ex-01")
    path.parent.mkdir(parents=True)
    path.write_text(
        json.dumps(
            {
                "schema": 1,
                "exemplar_id": "ex-01",
                "library": "lib",
                "mode": "spine",
                "spine": [[1, 2], [3, 4]],
                "revision": 2,
            }
        )
    )
    annotation = load_annotation(path)
    assert annotation.spine == ((1.0, 2.0), (3.0, 4.0)) and annotation.revision == 2
    assert parse_annotation(annotation.to_json()) == annotation
    with pytest.raises(ValueError):
        annotation_path(tmp_path, "lib", "../../secret")
    path.write_text("{not json")
    with pytest.raises(AnnotationError, match="not valid JSON"):
        load_annotation(path)


def _scroll_line(curl: bool) -> tuple[np.ndarray, np.ndarray]:
    """An ink line 8 px wide along a gentle arc from (30, 150) to (250, 90), with (or
    without) a spiral winding in from its end at (250, 90); the mask and that junction."""
    s = np.linspace(0.0, 1.0, 200)
    line = np.stack([30 + 220 * s, 150 - 60 * s - 30 * np.sin(np.pi * s)], axis=1)
    points = [line]
    if curl:
        # Leaves the line's end along its direction and winds in round a centre 24 px
        # (6 half-widths) to its side, 3 px closer per radian: rings 19 px apart, gaps of
        # 10 px (wider than the band round the region, which must not bridge them).
        u = (line[-1] - line[-2]) / np.linalg.norm(line[-1] - line[-2])
        n = np.array([-u[1], u[0]])
        centre = line[-1] + 24.0 * n
        t = np.linspace(0.0, 2.2 * np.pi, 400)
        r = 24.0 - 3.0 * t
        phi = np.arctan2(-n[1], -n[0]) + t
        points.append(centre + r[:, None] * np.stack([np.cos(phi), np.sin(phi)], axis=1))
    mask = np.zeros((220, 320), np.uint8)
    for p in points:
        cv2.polylines(mask, [np.round(p).astype(np.int32)], False, 1, 8)
    return mask.astype(bool), line[-1]


@pytest.mark.parametrize("curl", [True, False])
def test_a_decorative_spine_stops_where_its_end_spiral_begins(curl):
    mask, junction = _scroll_line(curl)
    lightness = np.where(mask, 20.0, 100.0).astype(np.float32)
    alpha = mask.astype(np.float32)
    decorative = {**PARAMS, "region_closing_px": 0, "curl_radius": 8}
    trimmed = vectorize_exemplar(lightness, alpha, mask, None, decorative).spine.curve
    whole = vectorize_exemplar(lightness, alpha, mask, None, {**decorative, "curl_radius": 0})
    gap = [min(np.linalg.norm(c[[0, -1]] - junction, axis=1)) for c in (trimmed, whole.spine.curve)]
    print(f"\nspine end from the line's end (curl {curl}): {gap[0]:.1f} px, untrimmed {gap[1]:.1f}")
    assert gap[0] < 10.0
    if curl:
        assert gap[1] > 15.0  # the proposal alone runs on into the spiral
    else:
        assert gap[0] == pytest.approx(gap[1], abs=0.5)  # nothing to trim: the same spine

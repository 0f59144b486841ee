"""DecoBrush (§4.5): its parts on constructed inputs, and the vine library of a real build."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy import ndimage
from scipy.spatial import cKDTree

from pipeline.evaluation.deco_eval import (
    SHIFTS,
    _exemplar_shapes,
    _sdf_of,
    evaluate_deco,
    shape_stats,
)
from pipeline.evaluation.deco_eval import long_queries as measured_queries
from pipeline.library import load
from pipeline.runtime.deco import (
    GRID,
    RADIUS,
    DecoBrush,
    _arap,
    _graph_cut,
    _moved,
    ornament_places,
    spine_depth,
    without_specks,
)
from pipeline.runtime.matching import Match
from pipeline.runtime.preview import long_queries
from pipeline.runtime.query import make_query
from pipeline.runtime.svg import level_set

CHROMIUM = "/usr/bin/chromium"


def test_level_set_traces_a_disc_and_its_hole():
    """A ring of radii 10 and 20: two closed paths whose enclosed areas are the circles'."""
    rows, cols = np.mgrid[0:60, 0:60]
    r = np.hypot(rows - 30.0, cols - 30.0)
    field = np.maximum(r - 20.0, 10.0 - r)  # negative inside the ring
    paths = level_set(field)
    assert len(paths) == 2
    areas = sorted(
        abs(0.5 * np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]))
        for p in paths
    )
    assert areas[0] == pytest.approx(np.pi * 100, rel=0.02)
    assert areas[1] == pytest.approx(np.pi * 400, rel=0.02)
    for p in paths:  # on the zero level: every vertex 10 or 20 px from the centre
        d = np.hypot(p[:, 0] - 30, p[:, 1] - 30)
        assert np.min(np.abs(d[:, None] - [10.0, 20.0]), axis=1).max() < 0.15


def test_graph_cut_goes_round_the_ink():
    """A black line crosses the overlap: the cut keeps it from one side (no seam across it)
    and runs through paper where both sides are paper."""
    IA = np.ones((20, 40))
    IB = np.ones((20, 40))
    IA[8:12, :] = 0.0  # A has a horizontal line, B has it too but shifted by 3 rows
    IB[11:15, :] = 0.0
    only_a = np.zeros_like(IA, bool)
    only_b = np.zeros_like(IA, bool)
    only_a[:, 0], only_b[:, -1] = True, True
    label_b = _graph_cut(IA, IB, only_a, only_b)
    assert not label_b[:, 0].any() and label_b[:, -1].all()
    # Where the labels change along a row, both images agree there (paper) or the jump
    # costs; the cut's columns on the lines' rows must not be where A and B differ most.
    changes = np.argwhere(np.diff(label_b.astype(int), axis=1) != 0)
    assert len(changes) > 0
    mismatch = [abs(IA[r, c] - IB[r, c + 1]) + abs(IA[r, c + 1] - IB[r, c]) for r, c in changes]
    assert np.mean(mismatch) < 1.0


def test_arap_keeps_a_rigid_shape_rigid():
    """A rotated grid whose start is jittered: ARAP restores its edge lengths (§4.5.2)."""
    ys, xs = np.mgrid[0:6, 0:20]
    rest = np.stack([xs.ravel(), ys.ravel()], axis=1).astype(float)
    idx = np.arange(len(rest)).reshape(6, 20)
    tri = np.concatenate(
        [
            np.stack([idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel()], 1),
            np.stack([idx[:-1, :-1].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()], 1),
        ]
    )
    angle = 0.3
    R = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    moved = rest @ R.T + [5.0, 2.0]
    fixed = {int(v): moved[v] for v in idx[2, ::4]}
    start = moved + np.random.default_rng(1).normal(0.0, 0.4, moved.shape)
    out = _arap(rest, tri, start, fixed)
    edges = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])

    def error(p):
        length = np.linalg.norm(p[edges[:, 0]] - p[edges[:, 1]], axis=1)
        return np.abs(length - np.linalg.norm(rest[edges[:, 0]] - rest[edges[:, 1]], axis=1))

    print(f"\nARAP edge-length error: start {error(start).mean():.3f}, out {error(out).mean():.3f}")
    assert error(out).mean() < 0.2 * error(start).mean()
    assert np.abs(out - moved).max() < 0.3


def test_shape_stats_count_leaves_rings_and_curls():
    """Ornaments of constructed patterns: two branches, one ring, nothing on a bar."""
    bar = np.zeros((60, 200), bool)
    bar[28:33, 10:190] = True
    assert shape_stats(bar, 5)["ornaments"] == 0
    leaves = bar.copy()
    leaves[8:30, 60:65] = True
    leaves[31:52, 120:125] = True
    assert shape_stats(leaves, 5)["ornaments"] == 2
    rows, cols = np.mgrid[0:60, 0:200]
    r = np.hypot(rows - 30, cols - 100)
    ring = bar | ((r > 12) & (r < 17))
    assert shape_stats(ring, 5)["ornaments"] == 2  # the bar cuts the ring into two loops


def test_shape_stats_tell_a_nub_from_a_round_leaf():
    """A bump on a bar's outline is a broken end; a round leaf on a stalk is not, though
    its skeleton ends in a short branch at its centre (16 px deep in the ink)."""
    rows, cols = np.mgrid[0:120, 0:200]
    bar = (np.abs(rows - 40) <= 5) & (cols >= 10) & (cols <= 190)
    bump = bar | ((np.abs(cols - 60) <= 2) & (rows >= 44) & (rows <= 49))
    assert shape_stats(bump, 8)["broken_ends"] == 1
    stalk = (np.abs(cols - 100) <= 6) & (rows >= 40) & (rows <= 52)
    leaf = bar | stalk | (np.hypot(rows - 52, cols - 100) <= 18)
    assert shape_stats(leaf, 8)["broken_ends"] == 0


def test_specks_go_and_asked_for_ink_stays():
    """A 9-px speck beside a large piece becomes paper (with its ring); the large piece's
    values do not change; the same speck inside ``keep`` stays."""
    rows, cols = np.mgrid[0:60, 0:80]
    values = np.hypot(rows - 30.0, cols - 25.0) - 12.0  # a disc of radius 12
    values = np.minimum(values, np.hypot(rows - 30.0, cols - 65.0) - 1.6)  # a speck
    out = without_specks(values, 0.0, 50, 12.7)
    assert (out[25:36, 60:71] >= 0).all()
    assert (out[28:33, 63:68][values[28:33, 63:68] < 0] == 12.7).all()
    assert np.array_equal(out[:, :45], values[:, :45])
    keep = np.zeros_like(values, bool)
    keep[30, 65] = True
    assert np.array_equal(without_specks(values, 0.0, 50, 12.7, keep), values)


def test_a_leaf_and_a_ring_go_whole_with_one_segment():
    """§4.5.1/§4.5.3: every vertex of a leaf beside the stem, and of both arcs of a ring
    round it, is selected by one place along the spine (so a segment takes it whole or
    not at all); the stem elsewhere by its own nearest spine sample."""
    h, w = 64, 200
    rows, cols = np.mgrid[0:h, 0:w]
    stem = np.abs(rows - 32) <= 3
    leaf = np.hypot(rows - 14, cols - 60) <= 10
    stalk = (np.abs(cols - 60) <= 2) & (rows >= 14) & (rows <= 32)
    ring = np.abs(np.hypot(rows - 32, cols - 140) - 15) <= 2.5
    ink = stem | leaf | stalk | ring
    spine = np.stack([np.arange(0.0, 200.0, 6.0), np.full(34, 32.0)], axis=1)
    gr, gc = np.mgrid[0:h:GRID, 0:w:GRID]
    along = np.linspace(0, len(spine) - 1, 8 * len(spine))
    dense = np.stack(
        [np.interp(along, np.arange(len(spine)), spine[:, 0]), np.full(len(along), 32.0)], 1
    )
    distance, nearest = cKDTree(dense).query(np.stack([gc.ravel(), gr.ravel()], 1))
    sigma, distance = along[nearest].reshape(gr.shape), distance.reshape(gr.shape)
    place, ornament, off_stem = ornament_places(
        ink, spine_depth(ink, spine), (gr, gc), sigma, distance
    )
    on = ink[gr, gc]
    leaf_v = leaf[gr, gc] & (gr < 24)
    assert ornament[leaf_v].all() and off_stem[leaf_v].all()
    assert np.ptp(place[leaf_v]) == 0 and 9.0 <= place[leaf_v][0] <= 11.0  # x 54-66 px
    arcs = ring[gr, gc] & (np.abs(gr - 32) > 8)
    assert ornament[arcs].all() and np.ptp(place[arcs]) == 0
    assert 22.0 <= place[arcs][0] <= 24.7  # the ring's centre, x 140 px
    far = on & (np.abs(gc - 100) < 8)
    assert not ornament[far].any() and np.array_equal(place[far], sigma[far])


@pytest.fixture(scope="module")
def vine(sample_builds):
    return load(sample_builds["a"][0] / "processed" / "libraries" / "vine" / "0.1.0")


@pytest.mark.xdist_group("builds")
def test_deco_patterns_match_the_exemplars(vine):
    """Long queries and two held-out spines: DecoBrush's neighbourhoods are as near the
    exemplars' as the exemplars are to each other (≤ 1.5×), nearer than the warp's, and its
    patterns carry the exemplars' ornaments (0.6-1.5× per 1000 px), no detached hairline."""
    result = evaluate_deco(vine, hold_out=2, offsets=(0.0,))
    s = result["summary"]
    print(
        f"\nvine: energy deco {s['deco_all']['neighbourhood_energy_ratio']:.2f} "
        f"warp {s['warp_all']['neighbourhood_energy_ratio']:.2f}; ornaments "
        f"{s['deco_all']['ornaments_per_1000px_ratio']:.2f}; broken ends "
        f"{s['deco_all']['broken_ends_per_1000px_ratio']:.2f}"
    )
    assert s["deco_all"]["neighbourhood_energy_ratio"] <= 1.5
    assert s["energy_vs_warp"] < 1.0
    assert 0.6 <= s["deco_long"]["ornaments_per_1000px_ratio"] <= 1.5
    assert s["deco_all"]["detached_hairlines"] == 0


@pytest.mark.xdist_group("builds")
def test_segments_of_unlike_line_weight_meet_at_one_width(vine):
    """The vine's thinnest and boldest stems laid one after the other along a straight
    query: at the seam both segments' main lines take one half-width (the geometric mean of
    theirs), the query's own ends keep their exemplar's; in the thin segment's deformed
    mesh near the seam the stem is widened by its gain, and what lies beyond its edge (a
    leaf, the paper round it) is moved out by the stem's change, not scaled."""
    brush = DecoBrush(vine)
    mid = [
        float(np.median(d.half_width[len(d.half_width) // 4 : -len(d.half_width) // 4]))
        for d in brush.data
    ]
    thin, bold = int(np.argmin(mid)), int(np.argmax(mid))
    n, half_n = 40, 20
    m_thin, m_bold = len(brush.data[thin].half_width), len(brush.data[bold].half_width)
    samples = np.r_[
        np.arange(m_thin // 2 - half_n, m_thin // 2), np.arange(m_bold // 2, m_bold // 2 + half_n)
    ]
    exemplars = np.r_[np.full(half_n, thin), np.full(half_n, bold)]
    match = Match(np.zeros(n, int), exemplars, samples, ((0, half_n - 1), (half_n, n - 1)), 0.0)
    (start_a, end_a), (start_b, end_b) = brush._line_gains(match)
    hw_a = brush.data[thin].half_width[samples[half_n - 1]]
    hw_b = brush.data[bold].half_width[samples[half_n]]
    print(f"\nstems at the seam {hw_a:.1f} / {hw_b:.1f} px, gains {end_a:.3f} / {start_b:.3f}")
    assert hw_b / hw_a > 1.2  # unlike enough for the check to mean something
    assert start_a == end_b == 1.0
    assert hw_a * end_a == pytest.approx(hw_b * start_b) == pytest.approx(np.sqrt(hw_a * hw_b))

    points = np.stack([np.arange(n) * brush.spacing, np.zeros(n)], axis=1)
    query = make_query(points, np.ones(n), brush.median_thickness, brush.spacing)
    plain, _ = brush._layer(query, match, 0, half_n - 1)
    wide, _ = brush._layer(query, match, 0, half_n - 1, (start_a, end_a))
    along = np.linspace(0, n - 1, 8 * n)
    dense = np.stack([np.interp(along, np.arange(n), query.x[:, k]) for k in (0, 1)], axis=1)
    d_plain, d_wide = (cKDTree(dense).query(mesh)[0] for mesh in (plain, wide))
    near_seam = np.abs(plain[:, 0] - query.x[half_n - 1, 0]) < 2 * brush.spacing
    stem = near_seam & (d_plain > 0.3 * hw_a) & (d_plain < 0.9 * hw_a)
    leaf = near_seam & (d_plain > 2.5 * hw_a)
    widened = float(np.median(d_wide[stem] / d_plain[stem]))
    moved = float(np.median(d_wide[leaf] - d_plain[leaf]))
    print(
        f"stem widened {widened:.3f} (gain {end_a:.3f}), leaf moved {moved:.2f} px "
        f"(stem change {hw_a * (end_a - 1):.2f})"
    )
    assert stem.sum() >= 10 and leaf.sum() >= 10
    assert widened == pytest.approx(end_a, abs=0.03)
    assert moved == pytest.approx(hw_a * (end_a - 1), abs=0.25)


def _ink_beyond_ends(ink: np.ndarray, spine: np.ndarray) -> tuple[int, int]:
    """Ink pixels whose nearest point of the (densified) spine is its first / its last."""
    along = np.linspace(0, len(spine) - 1, 8 * len(spine))
    at = np.arange(len(spine))
    dense = np.stack([np.interp(along, at, spine[:, 0]), np.interp(along, at, spine[:, 1])], 1)
    rows, cols = np.nonzero(ink)
    _, nearest = cKDTree(dense).query(np.stack([cols, rows], 1))
    return int((nearest == 0).sum()), int((nearest == len(dense) - 1).sum())


@pytest.mark.xdist_group("builds")
def test_an_exemplars_ends_come_with_the_querys_ends(vine):
    """§4.5.1: the pattern beyond an exemplar's first and last spine sample (the vine's end
    curl) is painted where the query ends. Along each exemplar's own spine the stroke holds
    as much ink beyond its two ends as the exemplar (scaled to the stroke's width)."""
    brush = DecoBrush(vine)
    ratios = {0: [], 1: []}
    for e in vine.exemplars:
        s = e.samples
        pressure = np.clip(s.thickness / s.thickness.max(), 0.05, 1.0)
        stroke = brush.stroke(s.x.astype(np.float64), pressure, float(s.thickness.max()))
        theirs = _ink_beyond_ends(e.alpha >= 0.5, s.x)
        ours = _ink_beyond_ends(stroke.coverage >= 0.5, stroke.query.x - np.array(stroke.origin))
        for end in (0, 1):
            if theirs[end] > 30:
                ratios[end].append(ours[end] / (theirs[end] * stroke.scale**2))
    first, last = (float(np.median(ratios[k])) for k in (0, 1))
    print(f"\nink beyond the ends ÷ the exemplars': first {first:.2f}, last {last:.2f}")
    assert 0.7 <= first <= 1.4 and 0.7 <= last <= 1.4


@pytest.mark.xdist_group("builds")
def test_a_fold_of_the_mesh_keeps_its_ink(vine):
    """Where a sharp turn folds a segment's mesh over itself, the output pixel takes the
    inkiest of the exemplar points folded onto it, whichever triangle comes first (the
    rasteriser before kept the last one written: paper over a ring cracked it)."""
    brush = DecoBrush(vine)
    coverage = brush.data[0].coverage
    ink = np.argwhere(ndimage.binary_erosion(coverage >= 0.99, iterations=6))[0]
    paper = np.argwhere(ndimage.binary_erosion(coverage <= 0.0, iterations=6))[0]
    square = np.array([[0.0, 0.0], [6.0, 0.0], [6.0, 6.0], [0.0, 6.0]])
    for first, second in ((ink, paper), (paper, ink)):
        rest = np.concatenate([square + first[::-1] - 3, square + second[::-1] - 3])
        mesh = np.concatenate([square + 10, square + 10])  # both laid on one place
        triangles = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
        ex, X, Y, _, _ = brush._raster(mesh, (triangles, rest, 0), (30, 30), np.zeros(2))
        inside = ex[11:16, 11:16] == 0
        laid = ndimage.map_coordinates(coverage, [Y[11:16, 11:16], X[11:16, 11:16]], order=1)
        assert inside.all() and (laid > 0.99).all()


@pytest.mark.xdist_group("builds")
def test_refine_smooths_a_scribble_and_locks_the_rest(vine):
    """§4.5.5: jagged scribbles added above and below the stem, at three places along it,
    come out with smoother outlines (lower spread of the outline's turning) in the median,
    each gains ink, and no pixel away from them changes. Several places, because what one
    scribble becomes depends on the ornament the layout put beside it."""
    brush = DecoBrush(vine)
    path = np.stack([np.linspace(40.0, 540.0, 50), np.full(50, 120.0)], axis=1)
    stroke = brush.stroke(path, width=brush.median_thickness)
    h, w = stroke.shape
    rows, cols = np.mgrid[0:h, 0:w]
    blobs = []
    for x in (140, 290, 440):
        for dy in (-40, 40):
            cy, cx = 120 + dy - stroke.origin[1], x - stroke.origin[0]
            angle = np.arctan2(rows - cy, cols - cx)
            radius = (
                14 + 4 * np.sin(9 * angle) + np.random.default_rng(3).uniform(-1.5, 1.5, (h, w))
            )
            blobs.append(np.hypot(rows - cy, cols - cx) < radius)
    add = np.any(blobs, axis=0)
    refined = brush.refine(stroke, add=add)
    reach = int(np.ceil((3 + 2) * stroke.scale))
    away = ~_dilate(add, reach)
    assert np.array_equal(refined.coverage[away], stroke.coverage[away])
    ratios = []
    for blob in blobs:
        near = _dilate(blob, reach)
        gained = (refined.coverage >= 0.5) & near & (stroke.coverage < 0.5)
        assert gained.sum() > 0.3 * blob.sum()  # the scribble did add ink
        ratios.append(_turning_spread((refined.coverage >= 0.5) & near) / _turning_spread(blob))
    print(f"\nrefine: outline turning spread ÷ the scribble's {np.round(ratios, 2)}")
    assert np.median(ratios) < 1.0


def _dilate(mask: np.ndarray, px: int) -> np.ndarray:
    from scipy import ndimage

    return ndimage.binary_dilation(mask, iterations=max(px, 1))


def _turning_spread(mask: np.ndarray) -> float:
    """Standard deviation of the turning angle along a mask's outlines (chords of 3 px)."""
    from pipeline.runtime.svg import level_set

    turns = []
    for p in level_set(0.5 - mask.astype(float)):
        q = p[::3]
        if len(q) < 8:
            continue
        steps = np.diff(np.vstack([q, q[:1]]), axis=0)
        angle = np.unwrap(np.arctan2(steps[:, 1], steps[:, 0]))
        turns.append(np.diff(angle))
    return float(np.std(np.concatenate(turns)))


@pytest.mark.xdist_group("builds")
def test_svg_in_chromium_matches_the_png(vine, tmp_path):
    """`render --svg`: the SVG drawn by real Chromium covers what the PNG covers (IoU)."""
    import json
    from pathlib import Path

    from playwright.sync_api import sync_playwright

    from pipeline.image_io import read_rgb8
    from tests.conftest import run_pipeline

    if not Path(CHROMIUM).exists():
        pytest.fail("/usr/bin/chromium is missing: ./run test installs Debian's chromium")
    x = np.linspace(0.0, 600.0, 200)
    points = np.stack([50 + x, 130 + 60 * np.sin(2 * np.pi * 2 * x / 600)], axis=1)
    stroke = {"points": points.tolist(), "width": 40, "color": "#203060"}
    spec = {"canvas": [700, 260], "paper": "#ffffff", "strokes": [stroke]}
    (tmp_path / "p.json").write_text(json.dumps(spec))
    run_pipeline(
        "render",
        "--library",
        vine.path,
        "--path",
        tmp_path / "p.json",
        "--out",
        tmp_path / "p.png",
        "--svg",
        tmp_path / "p.svg",
    )
    svg = (tmp_path / "p.svg").read_text()
    assert svg.startswith("<?xml") and 'fill-rule="evenodd"' in svg
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 700, "height": 260})
        page.goto((tmp_path / "p.svg").as_uri())
        page.screenshot(path=str(tmp_path / "svg.png"))
        browser.close()
    ink_png = read_rgb8(tmp_path / "p.png").mean(axis=2) < 128
    ink_svg = read_rgb8(tmp_path / "svg.png")[..., :3].mean(axis=2) < 128
    iou = (ink_png & ink_svg).sum() / (ink_png | ink_svg).sum()
    print(f"\nSVG in Chromium vs PNG: IoU {iou:.3f}")
    assert ink_png.sum() > 2000 and iou > 0.95


@pytest.mark.xdist_group("builds")
def test_a_pattern_along_a_long_query_is_one_piece(vine):
    """The pattern's line runs unbroken from end to end: along the line, the sine wave and
    the sparse zigzag at 0.8, 1.0 and 1.2 × the median thickness, shifted half a pixel,
    the painted ink is one connected piece, as every exemplar is. (Coordinate synthesis
    leaves the ink under the query's spine as the layout lays it, and no piece the spine
    runs through is taken for a speck; on the demo's chain library the runtime before
    broke 2 of these 9 strokes, and 3 of 45 over five queries and three shifts.)"""
    brush = DecoBrush(vine)
    width = brush.median_thickness
    for (name, path), factor in itertools.product(long_queries()[:3], (0.8, 1.0, 1.2)):
        stroke = brush.stroke(path + 2 * width + 0.5, width=factor * width)
        pieces = ndimage.label(stroke.coverage >= 0.5, np.ones((3, 3)))[1]
        assert pieces == 1, f"{name} at {factor} ×: {pieces} pieces"


@pytest.mark.xdist_group("builds")
def test_long_patterns_break_hardly_more_than_the_exemplars(vine):
    """§4.5.4 repairs seams and breaks nothing the layout laid whole. Over the measured
    long queries at ``eval deco``'s six shifts (18 strokes): no pixel of the layout's ink
    whose whole 5×5 neighbourhood is ink gets another coordinate (the nearest
    neighbourhoods of a corner no exemplar has could crack a ring or punch a hole), though
    synthesis moves others; and the vine's broken ends (nubs, fragments) per 1000 px of
    query are within the issue's 1.5 × the exemplars' (ratio (ours + ½) / (exemplars' +
    ½)). The runtime before (correction free to turn the layout's solid ink to paper, its
    seams' patchwork of distances low-passed as lightly as the rest, a folded mesh's
    paper laid over its ink) left 6 here (ratio 1.55) and 10 on the demo's vine (1.91);
    now 4 and 4 (1.36)."""
    brush = DecoBrush(vine)
    runs = []
    synthesise = brush._synthesise

    def recorded(field, **kwargs):
        out = synthesise(field, **kwargs)
        runs.append((field, out))
        return out

    brush._synthesise = recorded
    width = brush.median_thickness
    _, exemplars, line_width, _ = _exemplar_shapes(vine)
    broken, length, moved = 0, 0.0, 0
    for path, shift in itertools.product(measured_queries().values(), SHIFTS):
        stroke = brush.stroke(path + 2 * width + shift, width=width)
        broken += shape_stats(_sdf_of(stroke) < 0, line_width)["broken_ends"]
        length += float(np.linalg.norm(np.diff(stroke.query.x, axis=0), axis=1).sum())
        layout, out = runs[-1]
        solid = ndimage.distance_transform_edt(brush._values(layout, 0) < brush.level)
        changed = _moved(layout, out)
        assert not (changed & (solid > RADIUS * np.sqrt(2))).any()
        moved += int(changed.sum())
    ratio = (1000 * broken / length + 0.5) / (exemplars + 0.5)
    print(f"\nvine, 18 long strokes: {broken} broken ends, ratio {ratio:.2f}; {moved} px moved")
    assert moved > 1000
    assert ratio <= 1.5

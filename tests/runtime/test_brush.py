"""The synthesis runtime against simulator truth, on libraries built by ``dvc repro``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pipeline.colorimetry.colour_science import colour
from pipeline.evaluation.interaction_eval import (
    BLUE,
    RED,
    bar_canvas,
    evaluate_interaction,
    interaction_line,
    share_towards,
)
from pipeline.evaluation.mask_eval import true_exemplar
from pipeline.evaluation.runtime_eval import evaluate_library, report_line
from pipeline.image_io import read_grey
from pipeline.library import LibraryError, load
from pipeline.png import png_bytes
from pipeline.runtime import Brush, Canvas, Interaction, Pigment
from pipeline.runtime.hand import Hand
from pipeline.runtime.interaction import MIN_EDGE_PX, across_omega, omega_edges, trailing_end
from pipeline.runtime.painting import eraser_coverage
from tests.conftest import imported, run_pipeline

# Runs in one test worker with the other users of its session fixture (./run test).
pytestmark = pytest.mark.xdist_group("builds")

MASK_THRESHOLD = 0.4  # the mask stage's alpha threshold (params.yaml: mask)


def _release(clone: Path, name: str) -> Path:
    return clone / "processed" / "libraries" / name / "0.1.0"


@pytest.fixture(scope="module")
def libraries(sample_builds) -> dict:
    clone = sample_builds["a"][0]
    return {
        "clone": clone,
        "charcoal": load(_release(clone, "charcoal")),
        "pigment": load(_release(clone, "acrylic_thin")),
        "smear": load(_release(clone, "smear")),
        "smudge": load(_release(clone, "smudge")),
        "pen": load(_release(clone, "pen_ada")),
    }


def _truth_query(library, exemplar, truth_dir: Path):
    """The held-out exemplar's true spine, pressure and width, and its true mask (its px)."""
    record = json.loads((library.path / exemplar.record["record"]).read_text())["exemplar"]
    entry = true_exemplar(truth_dir, record)
    origin = np.array(record["bbox_px"][:2])
    points = np.array(entry["spine_rect_px"]) - origin
    true_mask = read_grey(truth_dir / entry["mask"]) >= 0.5
    canvas_mask = np.zeros(tuple(record["size_px"][::-1]), bool)
    ox, oy = np.array(entry["origin_px"]) - origin
    ys, xs = np.nonzero(true_mask)
    keep = (ys + oy >= 0) & (ys + oy < canvas_mask.shape[0]) & (xs + ox >= 0)
    keep &= xs + ox < canvas_mask.shape[1]
    canvas_mask[ys[keep] + oy, xs[keep] + ox] = True
    width_px = entry["width_mm"] * record["px_per_mm"]
    return points, np.array(entry["pressure"]), width_px, canvas_mask


def test_hold_one_out_realism(libraries):
    """Each exemplar re-painted from the others along its true spine and pressure.

    Coverage IoU against the true mask (median ≥ 0.75); the stroke's mean L* where it has
    paint against the held-out capture's (mean over exemplars within ±5, mean |ΔL*| ≤ 2.5,
    each within ±5 for ≥ 80 %); long segments (mean ≥ 12 samples, none shorter than 3).
    """
    library = libraries["charcoal"]
    truth_dir = libraries["clone"] / "raw" / "sample"
    rows = []
    for exemplar in library.exemplars:
        points, pressure, width, true_mask = _truth_query(library, exemplar, truth_dir)
        brush = Brush(library, exclude=(exemplar.id,))
        stroke = brush.stroke(points, pressure, width=width, color="#000000")
        canvas = Canvas(true_mask.shape[1], true_mask.shape[0])
        canvas.paint(stroke)
        painted = canvas.coverage >= MASK_THRESHOLD
        iou = (painted & true_mask).sum() / max((painted | true_mask).sum(), 1)
        # Mean L* of each stroke where it has paint (coverage ≥ 0.05), as in the capture.
        ours = float(canvas.Lab[..., 0][canvas.coverage >= 0.05].mean())
        measured = float(100 * exemplar.lightness[exemplar.alpha >= 0.05].mean())
        lengths = [b - a + 1 for a, b in stroke.match.segments]
        rows.append((exemplar.id, iou, ours - measured, np.mean(lengths), min(lengths)))
    iou = np.array([r[1] for r in rows])
    dL = np.array([r[2] for r in rows])
    seg = np.array([r[3] for r in rows])
    print(
        f"\nhold-one-out on {len(rows)} charcoal exemplars: coverage IoU median "
        f"{np.median(iou):.3f} "
        f"(min {iou.min():.3f}); mean L* difference median {np.median(dL):+.2f} "
        f"(|max| {np.abs(dL).max():.2f}); mean segment length {seg.mean():.1f} samples "
        f"(shortest segment {min(r[4] for r in rows)})"
    )
    within = float(np.mean(np.abs(dL) <= 5.0))
    print(f"  mean L* within ±5 of the held-out exemplar's for {within:.0%} of them")
    assert np.median(iou) >= 0.75
    # Over all held-out exemplars the mean L* is within ±5; single exemplars darker than
    # every other one in the library cannot be reached from the rest (measured: 14 of 16).
    assert abs(dL.mean()) <= 5.0 and np.abs(dL).mean() <= 2.5
    assert within >= 0.8
    assert seg.mean() >= 12
    assert min(r[4] for r in rows) >= 3  # no sample-to-sample jitter


def test_long_strokes_keep_the_medium_along_their_whole_length(libraries):
    """``eval runtime`` on the sample charcoal library (§2.5.2, §3.6.1).

    Along long lines, waves, zigzags and a curve at 0.8–1.2 × the median thickness, with
    and without a taper: no exemplar sample repeats more than twice in a row or is used
    more than three times; each third keeps the exemplars' high-frequency lightness energy
    (0.8–1.25 of theirs), their balance of along- and across-stroke gradients (|log| of
    the ratio ≤ 0.4) and their grain's length along the stroke (0.75–1.35 of theirs). A
    stroke made of one rib stretched along the path has a tenth of the energy in its
    middle and no gradient along it. A stroke a quarter of the median thickness looks
    like itself painted four times larger and shrunk to within 3 × the resampling's own
    difference at the median thickness (the demo's charcoal: 1.35 against 0.74 ΔL*; read
    unfiltered, 4.5).
    """
    result = evaluate_library(libraries["charcoal"])
    print("\n" + report_line(result))
    assert result["longest_repeat_run"] <= 2
    assert result["max_uses_of_one_sample"] <= 3
    assert all(0.8 <= v <= 1.25 for v in result["hf_ratio"].values()), result["hf_ratio"]
    assert result["anisotropy_log_ratio"] <= 0.4
    assert 0.75 <= result["correlation_length_ratio"] <= 1.35
    assert result["hold_one_out_iou_median"] >= 0.83
    thin = result["thin_stroke_error"]
    assert thin["0.25"] <= 3 * thin["1"], thin
    manifest = json.loads((libraries["charcoal"].path / "library.json").read_text())
    assert "preview_strokes.png" in manifest["files"]
    smear_manifest = json.loads((libraries["smear"].path / "library.json").read_text())
    assert "preview_strokes.png" not in smear_manifest["files"]


def test_segments_meet_without_a_translucent_band(libraries):
    """Where two segments meet, the paint is there or not, as in the exemplars: within a
    sample of a seam the share of translucent pixels (coverage 0.25–0.75) stays what it is
    inside the segments (the preview's seven long queries at 0.8, 1.0 and 1.2 × the median
    thickness, pooled). A cross-fade of the two coverages over the whole overlap made pale
    bands where their grain differed: 1.28 × the inside share on this build's charcoal
    (the demo's dry_brush: 2.44 ×); the seams of :func:`seam_weight` give 1.07 × (1.29 ×)."""
    from pipeline.runtime.preview import WIDTHS, long_queries

    brush = Brush(libraries["charcoal"])
    counts = np.zeros((2, 2))  # (at seams, inside) × (translucent, all)
    for _, path in long_queries():
        for factor in WIDTHS:
            stroke = brush.stroke(path + 100.0, width=factor * brush.median_thickness)
            s = stroke.uv[..., 0] * (len(stroke.query) - 1)
            inside = np.isfinite(s) & (stroke.coverage > 0.02)
            seams = np.array([b + 0.5 for _, b in stroke.match.segments[:-1]])
            if len(seams) == 0:
                continue
            near = inside & (np.min(np.abs(s[..., None] - seams), axis=-1) <= 1.0)
            translucent = (stroke.coverage > 0.25) & (stroke.coverage < 0.75)
            for row, where in enumerate((near, inside & ~near)):
                counts[row] += (translucent[where].sum(), where.sum())
    at_seams, elsewhere = counts[:, 0] / counts[:, 1]
    print(f"translucent share: at seams {at_seams:.3f}, inside segments {elsewhere:.3f}")
    assert counts[0, 1] > 1000
    assert at_seams <= 1.15 * elsewhere


def test_same_call_same_bytes(libraries):
    brush = Brush(libraries["charcoal"])
    t = np.linspace(0, 1, 50)
    points = np.stack([50 + 400 * t, 200 + 60 * np.sin(4 * t)], axis=1)
    pictures = []
    for _ in range(2):
        canvas = Canvas(520, 400)
        canvas.paint(brush.stroke(points, 0.5 + 0.5 * np.sin(np.pi * t), 45, "#224488"))
        pictures.append(png_bytes(canvas.srgb8()))
    assert pictures[0] == pictures[1]


def _width_along(stroke, points: np.ndarray, radius: float = 14.0) -> np.ndarray:
    """Painted px (coverage > 0.5) within ``radius`` of each path point: ∝ local width."""
    rows, cols = np.nonzero(stroke.coverage > 0.5)
    x0, y0 = stroke.origin
    painted = np.stack([cols + x0, rows + y0], axis=1)
    return np.array(
        [np.count_nonzero(np.linalg.norm(painted - p, axis=1) < radius) for p in points]
    )


def test_a_mouse_stroke_is_painted_with_the_pen_librarys_pressure(libraries):
    """HelpingHand (§2.5): no pressure given, the artist's synthesised pressure is used."""
    brush, hand = Brush(libraries["charcoal"]), Hand(libraries["pen"])
    t = np.linspace(0, 1, 160)
    loops = np.stack(
        [60 + 420 * t - 45 * np.cos(4 * np.pi * t), 90 - 38 * np.sin(4 * np.pi * t)], 1
    )
    with_hand = brush.stroke(loops, width=30, hand=hand)
    constant = brush.stroke(loops, width=30)
    pressure = hand.pose(loops).pressure
    inner = slice(8, -8)  # a disc at a stroke's very end sees half a stroke
    a, b = _width_along(with_hand, loops)[inner], _width_along(constant, loops)[inner]
    r = np.corrcoef(a, pressure[inner])[0, 1]
    print(
        f"\npainted width ~ synthesised pressure: r = {r:.2f}; constant-pressure spread "
        f"{b.std() / b.mean():.2f}, synthesised {a.std() / a.mean():.2f}"
    )
    assert r > 0.6 and a.std() / a.mean() > 2 * b.std() / b.mean()
    ends = _width_along(with_hand, loops[[0, -1]]).mean()
    assert ends < 0.5 * _width_along(constant, loops[[0, -1]]).mean()  # the pen lifts lightly


def test_km_glaze_beats_plain_alpha(libraries):
    """Yellow glazed over blue with the chart's KM model lands nearer the true composite."""
    pigment = libraries["pigment"]
    chart = json.loads((pigment.path / "chart" / "chart.json").read_text())
    truth = json.loads(
        next((libraries["clone"] / "raw" / "sample").glob("chart-*.truth.json")).read_text()
    )["chart"]
    B = np.array(chart["base"])
    blue, yellow = int(np.argmin(B[:, 2])), int(np.argmax(B[:, 2]))
    true_composite = np.array(truth["C"][blue][yellow])
    brush = Brush(libraries["charcoal"])
    points = np.array([[40.0, 150.0], [360.0, 150.0]])
    errors = {}
    for name, compositor in (("km", Pigment(pigment, "km")), ("alpha", None)):
        canvas = Canvas(400, 300, paper=("lab", *B[blue]))
        stroke = brush.stroke(points, width=120, color=("lab", *B[yellow]), shading="flat")
        canvas.paint(stroke, compositor)
        full = canvas.coverage >= 0.97
        glazed = canvas.Lab[full].mean(axis=0)
        errors[name] = float(colour.delta_E(glazed, true_composite, method="CIE 2000"))
    print(
        f"\nyellow (paint {yellow}) glazed over blue (paint {blue}): ΔE2000 to the true "
        f"composite: KM {errors['km']:.2f}, plain alpha {errors['alpha']:.2f}"
    )
    assert errors["km"] < errors["alpha"]


def _window(canvas: Canvas, stroke) -> tuple[slice, slice]:
    (x0, y0), (h, w) = stroke.origin, stroke.shape
    assert x0 >= 0 and y0 >= 0 and y0 + h <= canvas.shape[0] and x0 + w <= canvas.shape[1]
    return slice(y0, y0 + h), slice(x0, x0 + w)


def test_smear_drags_the_crossed_paint_along(libraries):
    """A red stroke across a blue bar (§3.7.5): blue carried along the stroke's direction
    beyond the bar — its share measured from the painted colours — and not against it."""
    brush, smear = Brush(libraries["charcoal"]), Interaction(libraries["smear"])
    plain, smeared = bar_canvas(brush), bar_canvas(brush)
    stroke = brush.stroke([[40, 240], [460, 120]], width=50, color=RED, shading="flat")
    window = _window(plain, stroke)
    spine = stroke.query.x - [window[1].start, window[0].start]
    (region,) = smear.regions(stroke.uv, plain.coverage[window], plain.Lab[window], spine)
    blue = plain.Lab[window][region.crossing.omega & (plain.coverage[window] > 0.99)].mean(0)
    plain.paint(stroke)
    used = smeared.paint(stroke, smear=smear)
    assert used == [region.exemplar]
    u = stroke.uv[..., 0]
    full = stroke.coverage >= 0.99
    red = plain.Lab[window]
    # The share of blue in each painted pixel: where its colour lies from red towards blue.
    share = share_towards(smeared.Lab[window], red, blue)
    c = region.crossing
    operator = next(o for o in smear.operators if o.id == region.exemplar)
    t = across_omega(u, stroke.uv[..., 1], c.entry, c.exit, trailing_end(operator, c))
    ahead = full & (u < c.u_in - 0.02)
    trailing = full & (t > 1.0) & (t <= 1.5) & (region.alpha > 0)  # Ψ's first half
    far = full & (u > 2 * c.u_out - c.u_in)
    exemplar = libraries["smear"].exemplar(region.exemplar)
    e_u, e_v = (exemplar.array(k).astype(float) for k in ("u", "v"))
    e_t = across_omega(e_u, np.clip(e_v, -1, 1), operator.entry, operator.exit, operator.u_spans[2])
    psi = exemplar.array("psi").astype(bool) & (e_t > 1.0) & (e_t <= 1.5)
    print(
        f"\nsmear over a blue bar with {region.exemplar}: share of blue ahead of the bar "
        f"max {np.abs(share[ahead]).max():.3f}, in it {share[full & c.omega].mean():.3f}, "
        f"behind it (Ψ's first half) {share[trailing].mean():.3f} (the exemplar's "
        f"{exemplar.operator[psi].mean():.3f}), far behind {np.abs(share[far]).max():.3f}"
    )
    assert np.abs(share[ahead]).max() < 1e-6  # not against the stroke's direction
    assert share[trailing].mean() > 0.05
    assert abs(share[trailing].mean() - exemplar.operator[psi].mean()) <= 0.05
    # C_p = α C_b + (1 − α) C_f (flat shading: C_f is solid), laid with the coverage.
    before = bar_canvas(brush).Lab[window]
    top = region.alpha[..., None] * region.colour + (1 - region.alpha[..., None]) * stroke.solid
    expected = before + stroke.coverage[..., None] * (top - before)
    assert np.abs(smeared.Lab[window][full] - expected[full]).max() < 1e-3


def test_smear_across_two_bars_composites_them_in_u_order(libraries):
    """Two crossings (blue, then green): two regions in ascending u, each carrying its own
    bar's colour; behind the second bar its green dominates what the stroke carries."""
    brush, smear = Brush(libraries["charcoal"]), Interaction(libraries["smear"])
    canvas = Canvas(600, 300)
    for x, colour_ in ((180, BLUE), (400, "#20a040")):
        canvas.paint(brush.stroke([[x, 20], [x, 280]], width=60, color=colour_, shading="flat"))
    bars = {name: canvas.Lab[150, x].copy() for name, x in (("blue", 180), ("green", 400))}
    stroke = brush.stroke([[40, 160], [540, 140]], width=50, color=RED, shading="flat")
    window = _window(canvas, stroke)
    spine = stroke.query.x - [window[1].start, window[0].start]
    regions = smear.regions(stroke.uv, canvas.coverage[window], canvas.Lab[window], spine)
    assert len(regions) == 2 and regions[0].crossing.u_out < regions[1].crossing.u_in
    carried = [r.colour[r.crossing.omega].mean(axis=0) for r in regions]
    gaps = [[float(np.linalg.norm(c - bars[b])) for b in ("blue", "green")] for c in carried]
    print(f"\ncarried colours' ΔE to (blue, green): first region {gaps[0]}, second {gaps[1]}")
    assert gaps[0][0] < gaps[0][1] and gaps[1][1] < gaps[1][0]
    plain = Canvas(600, 300)
    plain.Lab[...], plain.coverage[...] = canvas.Lab, canvas.coverage
    plain.paint(stroke)
    canvas.paint(stroke, smear=smear)
    after = (stroke.uv[..., 0] > regions[1].crossing.u_out + 0.01) & (stroke.coverage >= 0.99)
    red = plain.Lab[window][after]
    basis = np.stack([bars["blue"] - red.mean(0), bars["green"] - red.mean(0)], axis=1)
    shares = np.linalg.lstsq(basis, (canvas.Lab[window][after] - red).mean(0), rcond=None)[0]
    print(f"behind the green bar: share of blue {shares[0]:.3f}, of green {shares[1]:.3f}")
    assert shares[1] > shares[0] and shares[1] > 0.05


def _steepest_fall(distance_px: np.ndarray, values: np.ndarray) -> float:
    """The steepest fall per px of the mean of ``values`` in 1-px bins of ``distance_px``:
    an edge's sharpness, whatever streaks run across the bins."""
    bins = np.floor(distance_px - distance_px.min()).astype(int)
    profile = np.bincount(bins, values) / np.maximum(np.bincount(bins), 1)
    return float(max(-np.diff(profile).min(), 0.0))


def test_smudge_lays_the_crossed_paint_beyond_it(libraries):
    """A clean tool across a blue bar (§3.7.6): the paper before the bar untouched; the bar
    wiped under the tool by the share its exemplar's photos lost; blue pigment laid beyond
    it, faded at the tool's edges by the attenuation mask and out to nothing at its sides
    and far end (no step where the exemplar's trace was cut; the streaks the finger drew
    along the motion are the exemplar's, and the profiles average along them)."""
    brush, smudge = Brush(libraries["charcoal"]), Interaction(libraries["smudge"])
    canvas = bar_canvas(brush)
    paper = canvas.Lab[0, 0].copy()
    before, solid = canvas.Lab.copy(), canvas.coverage >= 0.99
    path = np.array([[60.0, 150.0], [440.0, 250.0]])
    used = canvas.smudge(path, smudge, width=60)
    assert len(used) == 1
    changed = np.linalg.norm(canvas.Lab - before, axis=-1)
    # Along the path: x grows with u; the bar spans x 215..285.
    rows, cols = np.mgrid[0 : canvas.shape[0], 0 : canvas.shape[1]]
    d = path[1] - path[0]
    along = ((cols - path[0][0]) * d[0] + (rows - path[0][1]) * d[1]) / float(d @ d)
    across = np.abs((cols - path[0][0]) * d[1] - (rows - path[0][1]) * d[0]) / np.hypot(*d)
    tool = (along >= 0) & (along <= 1) & (across <= 30)
    ahead = tool & (cols < 200)
    beyond = tool & (cols > 300) & (cols < 340)
    laid = canvas.Lab[beyond & (across < 15)]
    centre = changed[beyond & (across < 15)].mean()
    edge = changed[beyond & (across > 26)].mean()
    side = (cols > 305) & (cols < 420) & (across > 18) & (across < 40)
    sides = _steepest_fall(across[side], changed[side])
    end = (cols > 340) & (across < 15)
    far_end = _steepest_fall(along[end] * np.hypot(*d), changed[end])
    # The wipe: the share of the bar's paint lifted off in the tool's core, from L*.
    core = solid & (np.abs(cols - 250) < 30) & (across < 15)
    lifted = (canvas.Lab[core, 0] - before[core, 0]) / (paper[0] - before[core, 0])
    exemplar = libraries["smudge"].exemplar(used[0])
    omega, v = exemplar.array("omega").astype(bool), exemplar.array("v").astype(float)
    d0, d1 = exemplar.array("before").astype(float), exemplar.array("after").astype(float)
    photo_core = omega & (np.abs(np.nan_to_num(v, nan=2.0)) < 0.5) & (d0 > 0.9)
    photographed = float((d0 - d1)[photo_core].mean())
    print(
        f"\nsmudge across a blue bar with {used[0]}: max change ahead {changed[ahead].max():.2e}, "
        f"off the tool {changed[~tool & (before[..., 0] > 99)].max():.2e}; beyond the bar b* "
        f"{laid[:, 2].mean():.1f} (paper {paper[2]:.1f}); ΔE at the tool's centre "
        f"{centre:.2f}, at its edges {edge:.2f}; steepest fall of the mean ΔE per px at its "
        f"sides {sides:.2f}, at its far end {far_end:.2f}; share of the bar lifted "
        f"{lifted.mean():.3f} (the exemplar's photos: {photographed:.3f})"
    )
    assert changed[ahead].max() < 1e-6
    assert changed[~tool & (np.abs(cols - 250) > 45)].max() < 1e-6  # nothing off the tool
    assert laid[:, 2].mean() < paper[2] - 2.0  # blue pigment (b* < 0) laid on the paper
    assert edge < 0.7 * centre
    assert sides < 0.2 * centre and far_end < 0.2 * centre  # no edge sharper than 5 px
    assert abs(lifted.mean() - photographed) < 0.1


def test_smudge_uncovers_the_paint_beneath(libraries):
    """Red painted over a blue bar, then smudged across: where the tool lifts the red, the
    blue beneath shows (the canvas keeps what each pixel held before its last paint), not
    the paper; a single layer over paper is wiped towards the paper as before."""
    brush, smudge = Brush(libraries["charcoal"]), Interaction(libraries["smudge"])
    canvas = bar_canvas(brush)
    blue = canvas.Lab[200, 250].copy()
    canvas.paint(brush.stroke([[250, 30], [250, 370]], width=70, color=RED, shading="flat"))
    red, paper = canvas.Lab[200, 250].copy(), canvas.paper
    assert np.abs(canvas.beneath[200, 250] - blue).max() < 1e-4  # kept in float32
    before, beneath = canvas.Lab.copy(), canvas.beneath.copy()
    canvas.smudge(np.array([[60.0, 150.0], [440.0, 250.0]]), smudge, width=60)
    rows, cols = np.mgrid[0 : canvas.shape[0], 0 : canvas.shape[1]]
    on_path = np.abs(rows - (150 + (cols - 60) * 100 / 380)) < 12
    core = on_path & (np.abs(cols - 250) < 25) & (np.linalg.norm(before - red, axis=-1) < 1)
    core &= np.linalg.norm(beneath - blue, axis=-1) < 1  # not over a gap in the blue bar
    change = (canvas.Lab - before)[core]
    # The change as shares of the way to the blue beneath and to the paper.
    basis = np.stack([blue - red, paper - red], axis=1)
    to_blue, to_paper = np.linalg.lstsq(basis, change.mean(axis=0), rcond=None)[0]
    print(f"\nsmudge over red on blue: lifted towards the blue {to_blue:.3f}, paper {to_paper:.3f}")
    assert to_blue > 0.1 and abs(to_paper) < 0.1 * to_blue


def test_opacity_lays_a_thinner_layer_and_a_lighter_touch(libraries):
    """A stroke at opacity 0.4 changes every pixel by 0.4 of what the same stroke does at
    full opacity; a smudge at opacity 0.5 lifts and lays about half of what it does at 1."""
    brush, smudge = Brush(libraries["charcoal"]), Interaction(libraries["smudge"])
    stroke = brush.stroke([[40, 240], [460, 120]], width=50, color=RED)
    before = bar_canvas(brush)
    changes = {}
    for opacity in (1.0, 0.4):
        canvas = bar_canvas(brush)
        canvas.paint(stroke, opacity=opacity)
        changes[opacity] = canvas.Lab - before.Lab
    moved = np.linalg.norm(changes[1.0], axis=-1) > 1.0
    ratio = (changes[0.4][moved] / changes[1.0][moved])[np.abs(changes[1.0][moved]) > 0.5]
    print(f"\nopacity 0.4 ÷ 1: change per pixel {ratio.min():.4f}…{ratio.max():.4f}")
    assert moved.sum() > 5000 and np.allclose(ratio, 0.4, atol=1e-6)
    path = np.array([[60.0, 150.0], [440.0, 250.0]])
    touched = {}
    for opacity in (1.0, 0.5):
        canvas = bar_canvas(brush)
        canvas.smudge(path, smudge, width=60, opacity=opacity)
        touched[opacity] = np.linalg.norm(canvas.Lab - before.Lab, axis=-1)
    where = touched[1.0] > 1.0
    share = touched[0.5][where].sum() / touched[1.0][where].sum()
    print(f"smudge at opacity 0.5: {share:.3f} of the change at 1")
    assert where.sum() > 2000 and 0.4 <= share <= 0.6


def test_a_preview_made_by_workers_is_the_same_picture(libraries, monkeypatch):
    """The release hands the preview's strokes to its workers; the picture is the one a
    single process paints."""
    from pipeline.release.assemble import _preview_strokes
    from pipeline.runtime.preview import preview_picture

    monkeypatch.setenv("PIPELINE_JOBS", "2")
    library = libraries["charcoal"]
    alone = preview_picture(Brush(library)).srgb8()
    shared = preview_picture(Brush(library), synthesise=_preview_strokes(library.path)).srgb8()
    assert alone.shape == shared.shape and np.array_equal(alone, shared)
    assert (alone < 128).mean() > 0.05  # strokes were painted


def test_the_eraser_fades_round_its_ends_as_along_its_sides(libraries):
    """The eraser's coverage rises from nothing to full over the outer quarter of its
    half-width, across its sides and along its axis at both ends (no hard cap)."""
    stroke = Brush(libraries["charcoal"]).stroke([[60, 150], [440, 150]], width=60, color=RED)
    coverage = eraser_coverage(stroke)
    row = coverage[150 - stroke.origin[1]]
    column = coverage[:, 250 - stroke.origin[0]]
    full = np.flatnonzero(row >= 0.999)
    print(f"\neraser: full from x {full[0] + stroke.origin[0]} to {full[-1] + stroke.origin[0]}")
    for profile in (row, row[::-1], column, column[::-1]):
        rise = profile[: np.flatnonzero(profile >= 0.999)[0] + 1]
        ramp = rise[(rise > 0.02) & (rise < 0.98)]
        assert len(ramp) >= 4 and np.all(np.diff(ramp) >= -0.05), np.round(rise, 2)
    assert row[full[0] : full[-1] + 1].min() >= 0.999 and len(full) > 300


def test_eval_runtime_smears_and_smudges_look_like_their_exemplars(libraries):
    """``eval runtime``'s smear and smudge keys (§3.7.5, §3.7.6) over five crossing angles:
    in every one the colour a smear carries past the bar is its exemplar's share, with no
    seam at the bar's edge sharper than the exemplar's own, and a smudge lifts what its
    photos lost; the pigment a smudge lays has (median over the angles) the exemplar's
    structure along and across the motion and fades out at the tool's sides and far end as
    the exemplar's does."""
    smear = evaluate_interaction(libraries["smear"], libraries["charcoal"])
    smudge = evaluate_interaction(libraries["smudge"], libraries["charcoal"])
    print(f"\n{interaction_line(smear)}\n{interaction_line(smudge)}")
    assert smear["carried_share"] > 0.05
    assert smear["share_error"] <= 0.05
    assert smear["seam_step_ratio"] <= 2.0
    assert smudge["lift_error"] <= 0.1
    assert smudge["anisotropy_log_ratio"] <= 0.4
    assert 0.75 <= smudge["side_falloff_ratio"] <= 1.35
    assert 0.75 <= smudge["end_falloff_ratio"] <= 1.35


def test_bad_input_is_refused_clearly(libraries):
    brush = Brush(libraries["charcoal"])
    canvas = Canvas(300, 200)
    cases = [
        ([], "path is a list"),
        ([[10, 10]], "at least two distinct points"),
        ([[10, 10], [10, 10]], "at least two distinct points"),
        ([[10, np.nan], [90, 40]], "NaN"),
        ([[10, 10], [1e308, 40]], "beyond 16384 px"),
    ]
    for points, message in cases:
        with pytest.raises(ValueError, match=message):
            brush.stroke(points)
    with pytest.raises(ValueError, match="pressure"):
        brush.stroke([[0, 0], [50, 0]], pressure=[0.5, 2.0])
    with pytest.raises(ValueError, match="colour"):
        brush.stroke([[0, 0], [50, 0]], color="red-ish")
    off = brush.stroke([[1000, 1000], [1200, 1100]])
    with pytest.raises(ValueError, match="off the 300×200 canvas"):
        canvas.paint(off)
    with pytest.raises(LibraryError, match="holds no strokes"):
        Brush(libraries["pigment"])
    with pytest.raises(LibraryError, match="holds no pigment models"):
        Pigment(libraries["charcoal"])
    with pytest.raises(LibraryError, match="has no interaction operators"):
        Interaction(libraries["charcoal"])
    smudge = Interaction(libraries["smudge"])
    with pytest.raises(ValueError, match="off the 300×200 canvas"):
        canvas.smudge([[1000, 1000], [1200, 1100]], smudge, width=40)
    with pytest.raises(ValueError, match="positive width"):
        canvas.smudge([[10, 10], [90, 40]], smudge, width=0)
    with pytest.raises(ValueError, match="NaN"):
        canvas.smudge([[10, np.nan], [90, 40]], smudge, width=20)
    with pytest.raises(LibraryError, match="cannot smudge"):
        canvas.smudge([[10, 10], [90, 40]], Interaction(libraries["smear"]), width=20)


def test_render_command(libraries, tmp_path):
    path = tmp_path / "path.json"
    path.write_text(json.dumps({"points": [[30, 60], [200, 90], [380, 70]], "width": 40}))
    library = _release(libraries["clone"], "charcoal")
    result = run_pipeline(
        "render", "--library", library, "--path", path, "--out", tmp_path / "o.png"
    )
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "o.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    strokes = [{"points": [[30, 60], [380, 70]], "width": 40}, {"points": [[30, 90], [380, 100]],
               "width": 40, "opacity": 0.5}]  # fmt: skip
    path.write_text(json.dumps(strokes))
    svg = tmp_path / "o.svg"
    args = ("--path", path, "--out", tmp_path / "o.png", "--svg", svg)
    result = run_pipeline("render", "--library", library, *args)
    assert result.returncode == 0, result.stderr
    paths = [line for line in svg.read_text().splitlines() if line.startswith("  <path")]
    assert len(paths) == 2 and "fill-opacity" not in paths[0]
    assert 'fill-opacity="0.5"' in paths[1]
    path.write_text(json.dumps({"points": [[30, 60], [200, 90]], "opacity": 1.5}))
    bad = run_pipeline("render", "--library", library, "--path", path, "--out", tmp_path / "q.png")
    assert bad.returncode == 2 and "opacity must be a number in (0, 1]" in bad.stderr
    path.write_text(json.dumps({"points": [[30, 60]]}))
    bad = run_pipeline("render", "--library", library, "--path", path, "--out", tmp_path / "p.png")
    assert bad.returncode == 2 and "two distinct points" in bad.stderr
    path.write_text(json.dumps({"points": [[30, 60], [1e308, 60]]}))
    far = run_pipeline("render", "--library", library, "--path", path, "--out", tmp_path / "p.png")
    assert far.returncode == 2 and far.stderr.splitlines() == [
        f"error: {path}: stroke 0: a point lies beyond 16384 px"
    ]  # one line: no overflow warning before it
    assert not (tmp_path / "p.png").exists()


def test_omega_edges_are_the_percentiles_of_each_v_bin():
    """Ω's entry and exit per v bin (one sort for all bins) are np.percentile's 2nd and 98th
    of the bin's u, exactly; a bin with fewer than MIN_EDGE_PX pixels keeps the span."""
    rng = np.random.default_rng(4)
    for size in (0, 3, 50, 2000):
        u, v = np.round(rng.random(size), 3), rng.uniform(-1, 1, size) ** 3
        entry, exit_ = omega_edges(u, v, (0.25, 0.5), 16)
        bins = np.clip(((v + 1) / 2 * 16).astype(int), 0, 15)
        for j in range(16):
            at = u[bins == j]
            expected = np.percentile(at, [2.0, 98.0]) if len(at) >= MIN_EDGE_PX else (0.25, 0.5)
            assert (entry[j], exit_[j]) == tuple(expected)


def test_end_caps_continue_the_stroke_parameterisation():
    """Past the path's ends (s, v) run on from the body's: v across the end segment's line
    and ``beyond`` the distance past it, in half-thicknesses. A radial v took the side's
    sign and jumped from +|v| to −|v| across the spine's extension: a seam in every cap."""
    from pipeline.runtime.query import REACH, make_query, query_pixels

    points = np.array([[50.0, 50.0], [150.0, 50.0]])
    query = make_query(points, np.ones(2), width=20.0, spacing=2.0)
    pixels = query_pixels(query, None)
    at = {(int(r), int(c)): k for k, (r, c) in enumerate(np.stack([pixels.rows, pixels.cols], 1))}
    for row, col, v, beyond in ((49, 45, 0.1, -0.5), (51, 45, -0.1, -0.5), (53, 156, -0.3, 0.6)):
        k = at[(row, col)]
        assert pixels.v[k] == pytest.approx(v, abs=1e-9)  # left is +v: (t_y, −t_x)
        assert pixels.beyond[k] == pytest.approx(beyond, abs=1e-9)
    body = pixels.beyond == 0
    assert np.all(pixels.s[~body] % (len(query) - 1) == 0)  # caps sit at the end samples
    assert np.all(np.hypot(pixels.v, pixels.beyond) <= REACH)  # the caps are still discs
    assert (~body).sum() == pytest.approx(np.pi * (REACH * 10) ** 2, rel=0.1)


def test_runtime_imports_nothing_from_the_build_side():
    build_side = ("cv2", "rawpy", "OpenImageIO", "pycolmap", "skimage", "dvc", "colour", "numba")
    assert imported("import pipeline.runtime", (*build_side, "fastapi")) == []


def test_ribs_sweep_round_a_corner_tighter_than_the_stroke():
    """Round a right-angled corner of a stroke 40 px wide, ``s`` runs on smoothly: on an
    arc about the corner's outer side it rises through the turn (projected onto the path,
    the whole outer wedge had the corner's one sample: its rib laid round as rings), and
    on the outer half no two neighbouring pixels differ by more than a sample. (On the
    inner side of so tight a turn the stroke overlaps itself and ``s`` must jump.)"""
    from pipeline.runtime.query import make_query, pixels_uv, query_pixels

    points = np.array([[40.0, 40.0], [140.0, 40.0], [140.0, 140.0]])
    query = make_query(points, np.ones(3), width=40.0, spacing=4.0)
    pixels = query_pixels(query, (200, 200))
    uv = pixels_uv(query, pixels, (0, 0), (200, 200)).astype(np.float64)
    s = np.where(uv[..., 1] >= 0, uv[..., 0] * (len(query) - 1), np.nan)  # left: outside
    for axis in (0, 1):
        assert np.nanmax(np.abs(np.diff(s, axis=axis))) <= 1.0
    corner = int(np.argmin(np.linalg.norm(query.x - [140.0, 40.0], axis=1)))
    angle = np.linspace(-np.pi / 2, 0.0, 19)  # the outer wedge: up (−y) round to right (+x)
    arc = [s[round(40 + 16 * np.sin(a)), round(140 + 16 * np.cos(a))] for a in angle]
    assert np.all(np.diff(arc) > 0)
    assert arc[0] < corner - 1 and arc[-1] > corner + 1


def test_a_path_crossing_itself_lays_its_later_pass_over_the_earlier():
    """A stroke 30 px wide runs right, turns up, left, and down across its own first leg:
    at the crossing every pixel of the later, downward leg's body takes that leg's
    samples. By the nearest sample alone the two legs split the crossing along its
    diagonals, a straight cut through both."""
    from pipeline.runtime.query import make_query, pixels_uv, query_pixels

    points = np.array([[20.0, 100.0], [250.0, 100.0], [250.0, 20.0], [150.0, 20.0], [150.0, 180.0]])
    query = make_query(points, np.ones(len(points)), width=30.0, spacing=3.0)
    pixels = query_pixels(query, (220, 300))
    s = pixels_uv(query, pixels, (0, 0), (220, 300))[..., 0].astype(np.float64)
    s *= len(query) - 1
    turn = int(np.argmin(np.linalg.norm(query.x - [150.0, 20.0], axis=1)))
    crossing = s[88:113, 138:163]  # within 12 px of both legs' spines
    assert np.all(crossing > turn)
    assert np.all(s[100, 60:120] < turn)  # the first leg away from the crossing keeps its own


def test_an_end_cap_paints_the_exemplars_tip_at_the_strokes_scale():
    """An exemplar whose spine ends where its ribs have narrowed to a pixel, with its tip
    (dark and light bars across the stroke) beyond: a blunt query's end cap reaches as far
    past the exemplar's end sample as the query reaches past its own, at the texture's
    scale, and carries the bars. Scaled by the end rib, the whole cap came from a pixel or
    two of the exemplar: one flat tone."""
    from types import SimpleNamespace

    from pipeline.library.features import matching_features
    from pipeline.library.reader import Samples

    xs = np.linspace(20.0, 300.0, 71)
    half = np.where(xs > 292.0, 1.0, 20.0)  # the last two ribs a pixel long
    x = np.stack([xs, np.full_like(xs, 50.0)], axis=1)
    across = np.stack([0 * half, half], axis=1)
    left, right = x - across, x + across  # left is (t_y, −t_x): up
    rows, cols = np.mgrid[0:100, 0:400]
    inside = (np.abs(rows - 50) <= 20) & (cols >= 20) & (cols <= 340)
    bars = np.where((cols // 6) % 2 == 0, 0.2, 0.6)
    lightness = np.where(inside, np.where(cols > 300, bars, 0.3), 1.0).astype(np.float32)
    exemplar = SimpleNamespace(
        id="e",
        lightness=lightness,
        alpha=inside.astype(np.float32),
        samples=Samples(x, left, right, np.linspace(0, 1, len(xs))),
        features=matching_features(x, left, right),
    )
    library = SimpleNamespace(kind="shape", exemplars=[exemplar], path=Path("synthetic"))
    brush = Brush(library)
    stroke = brush.stroke(np.array([[100.0, 100.0], [400.0, 100.0]]), None, 40.0, "#000000")
    canvas = Canvas(500, 200)
    canvas.paint(stroke)
    cap = canvas.coverage[80:121, 405:425] > 0.6
    assert cap.sum() > 100
    assert canvas.Lab[80:121, 405:425, 0][cap].std() > 5.0


def test_a_dry_stretch_meets_a_solid_one_streak_by_streak():
    """A dry exemplar (paper streaks along it, 3 px of paper every 6) matched beside a
    solid one: each streak of paper ends at its own place, spread over several samples, as
    bristles touch down one by one (here: the ends' interquartile range 5.05 samples,
    neighbouring streaks' ends a median 3.2 apart). A seam wandering smoothly with the rib
    position within ±2 samples cut the dry stretch off nearly square (1.65 and 0.6). Away
    from the boundary each segment's paint is its own."""
    from types import SimpleNamespace

    from pipeline.library.features import matching_features
    from pipeline.library.reader import Samples
    from pipeline.runtime.matching import Match
    from pipeline.runtime.query import make_query, query_pixels

    xs = np.linspace(20.0, 320.0, 61)
    x = np.stack([xs, np.full_like(xs, 60.0)], axis=1)
    across = np.array([0.0, 40.0])
    left, right = x - across, x + across
    rows, cols = np.mgrid[0:120, 0:340]
    inside = (np.abs(rows - 60) <= 40) & (cols >= 20) & (cols <= 320)
    streaks = inside & ((rows // 3) % 2 == 0)
    exemplars = [
        SimpleNamespace(
            id=name,
            lightness=np.where(alpha, 0.2, 1.0).astype(np.float32),
            alpha=alpha.astype(np.float32),
            samples=Samples(x, left, right, np.linspace(0, 1, len(xs))),
            features=matching_features(x, left, right),
        )
        for name, alpha in (("dry", streaks), ("solid", inside))
    ]
    brush = Brush(SimpleNamespace(kind="shape", exemplars=exemplars, path=Path("synthetic")))
    t = np.linspace(0.0, 1.0, 200)
    query = make_query(np.stack([40 + 590 * t, 100 + 0 * t], 1), np.ones(200), 80.0, 5.0)
    n, half = len(query), len(query) // 2
    sample = np.r_[np.arange(half) + 5, np.arange(n - half) + 5] % 61
    exemplar = np.r_[np.zeros(half, int), np.ones(n - half, int)]
    match = Match(sample, exemplar, sample, ((0, half - 1), (half, n - 1)), 0.0)
    pixels = query_pixels(query, None)
    _, coverage = brush._warp(query, match, pixels)
    boundary = half - 0.5
    ends, rows_px = [], []
    for v in np.unique(np.round(pixels.v[np.abs(pixels.v) < 0.9] * 40)):
        row = (np.round(pixels.v * 40) == v) & (np.abs(pixels.s - boundary) <= 12)
        s, c = pixels.s[row], coverage[row]
        order = np.argsort(s)
        s, c = s[order], c[order]
        if c[s < boundary - 9].max() < 0.5:  # a paper streak of the dry exemplar
            ends.append(s[c < 0.5].max())
            rows_px.append(v)
    q1, q3 = np.percentile(ends, [25, 75])
    streak_ends = [np.median(g) for g in np.split(ends, np.flatnonzero(np.diff(rows_px) > 1) + 1)]
    apart = np.median(np.abs(np.diff(streak_ends)))
    print(
        f"paper rows {len(ends)} in {len(streak_ends)} streaks, their ends' interquartile"
        f" range {q3 - q1:.2f} samples, neighbouring streaks' ends {apart:.2f} apart"
    )
    assert len(streak_ends) >= 10
    assert q3 - q1 >= 3.0 and apart >= 1.5
    assert boundary - 9 <= min(ends) and max(ends) <= boundary + 9


def _striped_library(period_px: float, along: bool = False):
    """One straight exemplar 40 px thick, 300 px long, its lightness striped across the
    stroke every ``period_px`` along it (two thirds of each period 0.3, the rest 0.7), or
    with ``along`` streaked along it every ``period_px`` across."""
    from types import SimpleNamespace

    from pipeline.library.features import matching_features
    from pipeline.library.reader import Samples

    xs = np.linspace(20.0, 320.0, 51)
    x = np.stack([xs, np.full_like(xs, 60.0)], axis=1)
    across = np.array([0.0, 20.0])
    rows, cols = np.mgrid[0:120, 0:340]
    inside = (np.abs(rows - 60) <= 20) & (cols >= 20) & (cols <= 320)
    stripes = np.where(((rows if along else cols) / period_px) % 1.0 < 0.5, 0.3, 0.7)
    exemplar = SimpleNamespace(
        id="striped",
        lightness=np.where(inside, stripes, 1.0).astype(np.float32),
        alpha=inside.astype(np.float32),
        samples=Samples(x, x - across, x + across, np.linspace(0, 1, len(xs))),
        features=matching_features(x, x - across, x + across),
    )
    return SimpleNamespace(kind="shape", exemplars=[exemplar], path=Path("synthetic"))


def test_a_thin_stroke_reads_the_grain_filtered_not_aliased():
    """Stripes 3 exemplar px apart painted a quarter of the exemplar's thickness: four
    exemplar px fall in each query pixel, finer than a pixel can hold, so the stroke
    shows their mean (0.43), not a false pattern. Read at one point per pixel (no
    mipmap), the same stroke's lightness spread 0.187 (std; 0.019 filtered) in beats of
    the stripes against the pixel grid. At the exemplar's own thickness nothing is
    filtered: the stripes keep their contrast (0.189)."""
    brush = Brush(_striped_library(3.0))
    spread = {}
    for width in (10.0, 40.0):
        stroke = brush.stroke(np.array([[50.0, 100.0], [650.0, 100.0]]), None, width, "#000000")
        L = stroke.Lab[..., 0][stroke.coverage > 0.95] / 100.0
        spread[width] = float(L.std())
        print(f"width {width:.0f}: lightness mean {L.mean():.3f}, std {L.std():.3f}")
    assert spread[10.0] < 0.05
    assert spread[40.0] > 0.15


def test_a_tapered_tip_reads_the_streaks_filtered_across():
    """Streaks 3 exemplar px apart along a stroke whose pressure falls to 0.2 at its ends:
    near a tip (pressure 0.26–0.39) the exemplar is read 2.6–3.8 px across per px but
    about one along, and the reads averaged across its footprint give the streaks' mean
    (lightness std 0.027) where one read per pixel beat them against the pixel grid
    (0.170). In the body (pressure 1) they keep their contrast (0.190)."""
    brush = Brush(_striped_library(3.0, along=True))
    t = np.linspace(0.0, 1.0, 200)
    path = np.stack([50 + 600 * t, np.full_like(t, 100.0)], axis=1)
    pressure = 0.2 + 0.8 * np.clip(np.minimum(t, 1 - t) / 0.25, 0, 1)
    stroke = brush.stroke(path, pressure, 40.0, "#000000")
    x = np.arange(stroke.shape[1]) + stroke.origin[0]
    columns = {"tip": (x >= 62) & (x <= 86), "body": (x >= 300) & (x <= 400)}
    spread = {}
    for part, keep in columns.items():
        inside = (stroke.coverage > 0.95) & keep[None, :]
        spread[part] = float(stroke.Lab[..., 0][inside].std() / 100.0)
    print(f"lightness std, tip {spread['tip']:.3f}, body {spread['body']:.3f}")
    assert spread["tip"] < 0.5 * spread["body"]

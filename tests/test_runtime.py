"""The synthesis runtime against simulator truth, on libraries built by ``dvc repro``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import imported, run_pipeline

from pipeline.colorimetry.colour_science import colour
from pipeline.evaluation.mask_eval import true_exemplar
from pipeline.image_io import read_grey
from pipeline.library import LibraryError, load
from pipeline.runtime import Brush, Canvas, Interaction, Pigment
from pipeline.runtime.interaction import crossings, length_over_width
from pipeline.runtime.png import png_bytes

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


BLUE, RED = "#2040c0", "#c02020"


def _blue_bar(brush: Brush) -> Canvas:
    canvas = Canvas(500, 400)
    canvas.paint(brush.stroke([[250, 30], [250, 370]], width=70, color=BLUE, shading="flat"))
    return canvas


def _window(canvas: Canvas, stroke) -> tuple[slice, slice]:
    (x0, y0), (h, w) = stroke.origin, stroke.shape
    assert x0 >= 0 and y0 >= 0 and y0 + h <= canvas.shape[0] and x0 + w <= canvas.shape[1]
    return slice(y0, y0 + h), slice(x0, x0 + w)


def test_smear_drags_the_crossed_paint_along(libraries):
    """A red stroke across a blue bar (§3.7.5): unchanged before the bar, the warped
    operator's share of blue inside and behind it, fading behind it as the exemplar does."""
    brush, smear = Brush(libraries["charcoal"]), Interaction(libraries["smear"])
    plain, smeared = _blue_bar(brush), _blue_bar(brush)
    stroke = brush.stroke([[40, 130], [460, 270]], width=50, color=RED, shading="flat")
    window = _window(plain, stroke)
    before_Lab, before_cov = plain.Lab[window].copy(), plain.coverage[window].copy()
    (crossing,) = crossings(stroke.uv, before_cov, before_Lab)
    alpha, carried, _ = smear.alpha(
        stroke.coverage, stroke.uv, before_cov, before_Lab,
        length_over_width(stroke.query.x, stroke.query.thickness),
    )  # fmt: skip
    plain.paint(stroke)
    used = smeared.paint(stroke, smear=smear)
    assert len(used) == 1
    op = next(o for o in smear.operators if o.id == used[0])
    exemplar = libraries["smear"].exemplar(used[0])
    omega = exemplar.array("omega").astype(bool)
    u = stroke.uv[..., 0]
    full = stroke.coverage >= 0.99
    de = np.linalg.norm(smeared.Lab[window] - plain.Lab[window], axis=-1)
    ahead = full & (u < crossing.u_in - 0.02)
    span = crossing.u_out - crossing.u_in
    behind = [
        full & (u > crossing.u_out + k * span / 4) & (u <= crossing.u_out + (k + 1) * span / 4)
        for k in range(2)
    ]
    print(
        f"\nsmear over a blue bar with {used[0]}: ΔE ahead of the bar max {de[ahead].max():.2e}; "
        f"share of blue in Ω_q {alpha[crossing.omega].mean():.3f} (exemplar's Ω "
        f"{exemplar.operator[omega].mean():.3f}); behind it {alpha[behind[0]].mean():.3f}, "
        f"then {alpha[behind[1]].mean():.3f}; ΔE to plain paint behind it "
        f"{de[behind[0]].mean():.1f}"
    )
    assert de[ahead].max() < 1e-6
    assert abs(alpha[crossing.omega].mean() - exemplar.operator[omega].mean()) <= 0.05
    assert alpha[behind[0]].mean() > alpha[behind[1]].mean() > 0.0
    assert de[behind[0]].mean() > 2.0
    # C_p = α C_b + (1 − α) C_f (flat shading: C_f is solid), laid with the coverage.
    top = alpha[..., None] * carried + (1 - alpha[..., None]) * stroke.solid
    expected = before_Lab + stroke.coverage[..., None] * (top - before_Lab)
    assert np.abs(smeared.Lab[window][full] - expected[full]).max() < 1e-3
    assert op.u_spans[0] < op.u_spans[1] < op.u_spans[2]


def test_smudge_lays_the_crossed_paint_beyond_it(libraries):
    """A clean tool across a blue bar (§3.7.6): the paper before the bar untouched, blue
    pigment laid beyond it, faded at the tool's edges by the attenuation mask."""
    brush, smudge = Brush(libraries["charcoal"]), Interaction(libraries["smudge"])
    canvas = _blue_bar(brush)
    paper = canvas.Lab[0, 0].copy()
    tool = brush.stroke([[60, 150], [440, 250]], width=60)
    window = _window(canvas, tool)
    before = canvas.Lab.copy()
    (crossing,) = crossings(tool.uv, canvas.coverage[window], canvas.Lab[window])
    alpha, _, _ = smudge.alpha(
        tool.coverage, tool.uv, canvas.coverage[window], canvas.Lab[window],
        length_over_width(tool.query.x, tool.query.thickness),
    )  # fmt: skip
    used = canvas.smudge(tool, smudge)
    assert len(used) == 1
    u, v = tool.uv[..., 0], np.abs(tool.uv[..., 1])
    changed = np.linalg.norm(canvas.Lab - before, axis=-1)
    ahead = np.isfinite(u) & (u < crossing.u_in - 0.02)
    span = crossing.u_out - crossing.u_in
    beyond = (u > crossing.u_out) & (u < crossing.u_out + span) & (before[window][..., 2] > -5)
    laid = canvas.Lab[window][beyond & (v < 0.5)]
    centre, edge = alpha[beyond & (v < 0.5)].mean(), alpha[beyond & (v > 0.9) & (v <= 1)].mean()
    print(
        f"\nsmudge across a blue bar with {used[0]}: max change ahead "
        f"{changed[window][ahead].max():.2e}; "
        f"beyond the bar b* {laid[:, 2].mean():.1f} (paper {paper[2]:.1f}), alpha at the "
        f"tool's centre {centre:.3f}, at its edges {edge:.3f}"
    )
    assert changed[window][ahead].max() < 1e-6
    outside = np.ones(canvas.shape, bool)
    outside[window] = ~np.isfinite(u)
    assert changed[outside].max() < 1e-6  # nothing off the tool's footprint
    assert laid[:, 2].mean() < paper[2] - 2.0  # blue pigment (b* < 0) laid on the paper
    assert edge < 0.7 * centre


def test_bad_input_is_refused_clearly(libraries):
    brush = Brush(libraries["charcoal"])
    canvas = Canvas(300, 200)
    cases = [
        ([], "path is a list"),
        ([[10, 10]], "at least two distinct points"),
        ([[10, 10], [10, 10]], "at least two distinct points"),
        ([[10, np.nan], [90, 40]], "NaN"),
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


def test_render_command(libraries, tmp_path):
    path = tmp_path / "path.json"
    path.write_text(json.dumps({"points": [[30, 60], [200, 90], [380, 70]], "width": 40}))
    library = _release(libraries["clone"], "charcoal")
    result = run_pipeline(
        "render", "--library", library, "--path", path, "--out", tmp_path / "o.png"
    )
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "o.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    path.write_text(json.dumps({"points": [[30, 60]]}))
    bad = run_pipeline("render", "--library", library, "--path", path, "--out", tmp_path / "p.png")
    assert bad.returncode == 2 and "two distinct points" in bad.stderr
    assert not (tmp_path / "p.png").exists()


def test_runtime_imports_nothing_from_the_build_side():
    build_side = ("cv2", "rawpy", "OpenImageIO", "pycolmap", "skimage", "dvc", "colour", "numba")
    assert imported("import pipeline.runtime", (*build_side, "fastapi")) == []

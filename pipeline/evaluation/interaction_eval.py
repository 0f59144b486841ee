"""How smears and smudges painted by the runtime look against their exemplars (§3.7;
``eval runtime``'s ``smear`` and ``smudge`` keys).

Each library paints the same scenes: a flat blue bar, painted with a stroke library, crossed
at :data:`ANGLES_DEG` by a red smeared stroke or by a clean smudging tool. What a scene
measures, each the same way on the exemplar the runtime chose (its own photos):

Smear (§3.7.5)

- ``carried_share``: the share of the bar's colour in the painted colours over the first
  half of Ψ beyond the crossing (where each pixel lies from the stroke's own colour towards
  the bar's), against ``operator_share``, the exemplar's operator over its own Ψ's first
  half; ``share_error`` their difference;
- ``seam_step_ratio``: the largest step of that share per px across Ω's exit edge (the
  bar's far edge), ÷ the same step of the exemplar's operator across its Ω's exit.

Smudge (§3.7.6)

- ``lifted_share``: the share of the bar's paint the tool lifted where it crossed it,
  against ``photographed_share``, what the exemplar's before and after photos lost;
- ``anisotropy_log_ratio``: |log| of (along-motion ÷ across-motion gradient energy) of the
  pigment laid beyond the bar ÷ that of the exemplar's after photo over its Ψ (streaks
  along the motion have little along);
- ``side_falloff_ratio``, ``end_falloff_ratio``: the distance over which that pigment
  falls from 80 % to 20 % of its core value towards the tool's sides (in half-widths) and
  towards Ψ's far end (in Ψ's lengths), ÷ the exemplar's.
"""

from __future__ import annotations

import numpy as np

from pipeline.library.reader import Exemplar, Library
from pipeline.runtime.brush import Brush
from pipeline.runtime.canvas import Canvas
from pipeline.runtime.interaction import (
    Crossing,
    Interaction,
    InteractionOperator,
    across_omega,
    trailing_end,
)

ANGLES_DEG = (-30.0, -16.0, 0.0, 16.0, 30.0)
"""Directions of the crossing stroke or tool (the bar is vertical)."""
BLUE, RED = "#2040c0", "#c02020"
CANVAS = (500, 400)
"""Scene canvas (width, height); the bar runs down its middle."""
BAR_WIDTH, STROKE_WIDTH, TOOL_WIDTH = 70.0, 50.0, 60.0
"""Widths (px) of the bar, of the smeared stroke and of the smudging tool."""
HALF_LENGTH = 210.0
"""Half the length (px) of the crossing stroke or tool path, centred on the bar."""
SOLID = 0.99
"""Coverage from which a pixel is the paint's own colour."""
EDGE_BAND_PX = 6
"""Px either side of Ω's exit edge over which the seam step is taken."""
CORE_V = 0.6
"""|v| within which the pigment laid by a smudge is its core (anisotropy, end profile)."""
V_BINS = 8
"""Bins across the stroke (over |v| ≤ 0.8) of the seam profiles."""
TV_BINS = 16
"""Bins along and across Ψ of a smudge's pigment for its anisotropy."""
MIN_BIN_PIXELS = 3
"""Pixels a bin of the anisotropy or of a fall-off profile needs to count (fewer: a few
pixels at Ψ's edges, or the photo's noise)."""
FALLOFF_BINS = 20
"""Bins of a smudge's pigment profiles across the tool and along Ψ."""
END_T = 2.5
"""The along-Ψ profile runs to this t (:func:`across_omega`): past Ψ's end (t = 2), where
the exemplar's trace may still hold pigment below the extraction's threshold."""


def share_towards(Lab: np.ndarray, start: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Where each colour lies on the way from ``start`` to ``target`` (0 at start, 1 at
    target; ``start`` per pixel or one colour), by projection in CIELAB."""
    towards = target - start
    return ((Lab - start) * towards).sum(-1) / np.maximum((towards * towards).sum(-1), 1e-12)


def exit_step(share: np.ndarray, distance_px: np.ndarray, v: np.ndarray) -> float:
    """Largest step per px of ``share`` across an exit edge, anywhere along it.

    Per bin of |v| ≤ 0.8, the mean share in 1-px bins of the signed distance to the edge
    within ±:data:`EDGE_BAND_PX`, and the largest difference between neighbouring bins.
    """
    near = np.abs(distance_px) < EDGE_BAND_PX
    near &= np.abs(v) <= 0.8
    d = np.floor(distance_px[near]).astype(int) + EDGE_BAND_PX
    iv = np.clip(((v[near] + 0.8) / 1.6 * V_BINS).astype(int), 0, V_BINS - 1)
    flat = iv * 2 * EDGE_BAND_PX + d
    size = V_BINS * 2 * EDGE_BAND_PX
    count = np.bincount(flat, minlength=size).reshape(V_BINS, -1)
    mean = np.bincount(flat, share[near], size).reshape(V_BINS, -1) / np.maximum(count, 1)
    steps = []
    for row, n in zip(mean, count, strict=True):
        ok = n >= 2
        both = ok[1:] & ok[:-1]
        if both.sum() >= EDGE_BAND_PX:
            steps.append(float(np.abs(np.diff(row))[both].max()))
    if not steps:
        raise ValueError("no v bin has pixels on both sides of the exit edge")
    return float(np.max(steps))


def _exit_distance(u, v, crossing_exit: np.ndarray, length_px: float) -> np.ndarray:
    """Signed px along the stroke from Ω's exit edge (per v bin, as :func:`across_omega`)."""
    centres = -1.0 + (np.arange(len(crossing_exit)) + 0.5) * 2.0 / len(crossing_exit)
    return (u - np.interp(v, centres, crossing_exit)) * length_px


def _scene_path(angle_deg: float) -> np.ndarray:
    a = np.deg2rad(angle_deg)
    d = HALF_LENGTH * np.array([np.cos(a), np.sin(a)])
    centre = np.array([CANVAS[0] / 2, CANVAS[1] / 2])
    return np.stack([centre - d, centre + d])


def bar_canvas(brush: Brush) -> Canvas:
    """The scenes' canvas: a flat blue bar down its middle, :data:`BAR_WIDTH` wide."""
    canvas = Canvas(*CANVAS)
    x = CANVAS[0] / 2
    bar = brush.stroke([[x, 20], [x, CANVAS[1] - 20]], width=BAR_WIDTH, color=BLUE, shading="flat")
    canvas.paint(bar)
    return canvas


def _exemplar_t(exemplar: Exemplar, op: InteractionOperator):
    """u, v and t (:func:`across_omega`) of an exemplar's pixels, and F's spine length."""
    u = exemplar.array("u").astype(np.float64)
    v = np.clip(exemplar.array("v").astype(np.float64), -1, 1)
    t = across_omega(u, v, op.entry, op.exit, op.u_spans[2])
    spine = np.asarray(exemplar.details["foreground"]["spine"], np.float64)
    return u, v, t, float(np.linalg.norm(np.diff(spine, axis=0), axis=1).sum())


def _one_region(regions: list, what: str):
    if not regions:
        raise ValueError(f"the {what} found no crossing with the bar")
    return max(regions, key=lambda r: int(r.crossing.omega.sum()))


def smear_scene(brush: Brush, smear: Interaction, library: Library, angle_deg: float) -> dict:
    """One red smeared stroke across the blue bar: its statistics (module docstring)."""
    plain, smeared = bar_canvas(brush), bar_canvas(brush)
    stroke = brush.stroke(_scene_path(angle_deg), width=STROKE_WIDTH, color=RED, shading="flat")
    canvas, local = plain.window(stroke)
    region = _one_region(
        smear.regions(
            stroke.uv[local],
            plain.coverage[canvas],
            plain.Lab[canvas],
            stroke.query.x - [canvas[1].start, canvas[0].start],
        ),
        "smear",
    )
    c: Crossing = region.crossing
    bar = plain.Lab[canvas][c.omega & (plain.coverage[canvas] >= SOLID)].mean(axis=0)
    plain.paint(stroke)
    smeared.paint(stroke, smear=smear)
    share = share_towards(smeared.Lab[canvas], plain.Lab[canvas], bar)
    op = smear.choose(region.crossing)
    u, v = (stroke.uv[local][..., k].astype(np.float64) for k in (0, 1))
    full = stroke.coverage[local] >= SOLID
    t = across_omega(u, v, c.entry, c.exit, trailing_end(op, c))
    trailing = full & (t > 1.0) & (t <= 1.5) & (region.alpha > 0)
    length = float(np.linalg.norm(np.diff(stroke.query.x, axis=0), axis=1).sum())
    painted_step = exit_step(share[full], _exit_distance(u, v, c.exit, length)[full], v[full])

    exemplar = library.exemplar(region.exemplar)
    e_u, e_v, e_t, e_length = _exemplar_t(exemplar, op)
    on = np.isfinite(e_u)
    operator = exemplar.operator.astype(np.float64)
    psi = exemplar.array("psi").astype(bool) & (e_t > 1.0) & (e_t <= 1.5)
    e_step = exit_step(operator[on], _exit_distance(e_u, e_v, op.exit, e_length)[on], e_v[on])
    carried, own = float(share[trailing].mean()), float(operator[psi].mean())
    return {
        "angle_deg": angle_deg,
        "exemplar": region.exemplar,
        "carried_share": carried,
        "operator_share": own,
        "share_error": abs(carried - own),
        "seam_step": painted_step,
        "exemplar_seam_step": e_step,
        "seam_step_ratio": painted_step / max(e_step, 1e-6),
    }


def tv_anisotropy(density: np.ndarray, t: np.ndarray, v: np.ndarray) -> float:
    """Along-motion ÷ across-motion gradient energy of ``density`` binned on (t, v) of Ψ
    (:data:`TV_BINS` square bins over t ∈ [1, 2], |v| ≤ :data:`CORE_V`): the deposit's
    structure in the stroke's own coordinates, whatever the scene's scale and angle.

    Only the rows of bins past the densest (in Ψ's first half) are measured: the pigment's
    fade along the motion and its streaks, not its rise from the bar's edge, which a painted
    bar's sharp edge shows on the paper and a photographed bar's blurred edge hides."""
    it = np.floor((t - 1.0) * TV_BINS).astype(int)
    iv = np.floor((v + CORE_V) / (2 * CORE_V) * TV_BINS).astype(int)
    keep = (it >= 0) & (it < TV_BINS) & (iv >= 0) & (iv < TV_BINS)
    flat = it[keep] * TV_BINS + iv[keep]
    count = np.bincount(flat, minlength=TV_BINS**2).reshape(TV_BINS, TV_BINS)
    mean = np.bincount(flat, density[keep], TV_BINS**2).reshape(TV_BINS, TV_BINS)
    mean = mean / np.maximum(count, 1)
    ok = count >= MIN_BIN_PIXELS
    rows = np.where(ok.any(axis=1), (mean * ok).sum(axis=1) / np.maximum(ok.sum(axis=1), 1), -1)
    ok[: min(int(np.argmax(rows)) + 1, TV_BINS // 2)] = False
    along = np.diff(mean, axis=0)[ok[1:] & ok[:-1]]
    across = np.diff(mean, axis=1)[ok[:, 1:] & ok[:, :-1]]
    if len(along) < TV_BINS or len(across) < TV_BINS:
        raise ValueError("too few pixels of Ψ for its anisotropy")
    return float((along**2).mean() / max((across**2).mean(), 1e-12))


def falloff(position: np.ndarray, density: np.ndarray, lo: float, hi: float) -> float:
    """Distance over which the binned mean of ``density`` (20 bins over [lo, hi]) falls
    from 80 % to 20 % of its peak, the last time it does (``hi`` if it never does; 0 past
    the last pixel in range)."""
    edges = np.linspace(lo, hi, FALLOFF_BINS + 1)
    which = np.digitize(position, edges) - 1
    keep = (which >= 0) & (which < FALLOFF_BINS)
    count = np.bincount(which[keep], minlength=FALLOFF_BINS)
    profile = np.bincount(which[keep], density[keep], FALLOFF_BINS) / np.maximum(count, 1)
    centres = (edges[:-1] + edges[1:]) / 2
    # Past the last bin with pixels (the trace ends: nothing was laid there) the profile
    # is 0; empty bins before it are gaps, left out.
    ok = count >= MIN_BIN_PIXELS
    ok[np.arange(FALLOFF_BINS) > np.flatnonzero(ok).max(initial=-1)] = True
    centres, profile = centres[ok], np.where(count[ok] >= MIN_BIN_PIXELS, profile[ok], 0.0)
    if len(profile) < 4 or profile.max() <= 0:
        raise ValueError("too few pixels with pigment for a fall-off profile")
    crossed = []
    for level in 0.8 * profile.max(), 0.2 * profile.max():
        k = int(np.nonzero(profile >= level)[0][-1])
        if k == len(profile) - 1:
            crossed.append(hi)
            continue
        a, b = profile[k], profile[k + 1]
        crossed.append(centres[k] + (a - level) / max(a - b, 1e-12) * (centres[k + 1] - centres[k]))
    return float(crossed[1] - crossed[0])


def _deposit_stats(density, v, t, mask) -> dict:
    """Anisotropy and fall-offs of pigment laid over Ψ (``mask``: where it can be laid)."""
    core = mask & (t > 1.0) & (np.abs(v) < CORE_V)
    side = mask & (t > 1.0) & (t < 1.5)
    return {
        "anisotropy": tv_anisotropy(density[core], t[core], v[core]),
        "side_falloff": falloff(np.abs(v[side]), density[side], 0.0, 1.0),
        "end_falloff": falloff(t[core], density[core], 1.0, END_T),
    }


def smudge_scene(brush: Brush, smudge: Interaction, library: Library, angle_deg: float) -> dict:
    """One clean tool smudged across the blue bar: its statistics (module docstring)."""
    canvas = bar_canvas(brush)
    path = _scene_path(angle_deg)
    query, window, uv = canvas.tool_window(path, TOOL_WIDTH)
    before_Lab, before_cover = canvas.Lab[window].copy(), canvas.coverage[window].copy()
    region = _one_region(
        smudge.regions(uv, before_cover, before_Lab, query.x - [window[1].start, window[0].start]),
        "smudge",
    )
    used = canvas.smudge(path, smudge, width=TOOL_WIDTH)
    if region.exemplar not in used:
        raise ValueError(f"the smudge used {used}, not the region's {region.exemplar}")
    c: Crossing = region.crossing
    op = smudge.choose(region.crossing)
    u, v = uv[..., 0], uv[..., 1]
    t = across_omega(u, v, c.entry, c.exit, trailing_end(op, c))
    after = canvas.Lab[window]
    solid = before_cover >= SOLID
    bar = before_Lab[solid & c.omega].mean(axis=0)
    core = solid & c.omega & (t > 0.2) & (t < 0.8) & (np.abs(v) < 0.5)
    lifted = share_towards(after[core], before_Lab[core], canvas.paper)
    paper = np.isfinite(u) & (before_cover < 0.01)
    density = share_towards(after, canvas.paper, bar)
    painted = _deposit_stats(density, v, t, paper)

    exemplar = library.exemplar(region.exemplar)
    e_u, e_v, e_t, _ = _exemplar_t(exemplar, op)
    d0 = exemplar.array("before").astype(np.float64)
    d1 = exemplar.array("after").astype(np.float64)
    photo_core = exemplar.array("omega").astype(bool) & (np.abs(np.nan_to_num(e_v, nan=2.0)) < 0.5)
    photo_core &= d0 > 0.9
    own = _deposit_stats(d1, e_v, e_t, np.isfinite(e_u) & (d0 < 0.05))
    lifted_share, photographed = float(lifted.mean()), float((d0 - d1)[photo_core].mean())
    return {
        "angle_deg": angle_deg,
        "exemplar": region.exemplar,
        "lifted_share": lifted_share,
        "photographed_share": photographed,
        "lift_error": abs(lifted_share - photographed),
        "anisotropy": painted["anisotropy"],
        "exemplar_anisotropy": own["anisotropy"],
        "anisotropy_log_ratio": abs(float(np.log(painted["anisotropy"] / own["anisotropy"]))),
        "side_falloff_ratio": painted["side_falloff"] / max(own["side_falloff"], 1e-6),
        "end_falloff_ratio": painted["end_falloff"] / max(own["end_falloff"], 1e-6),
    }


WORST = {
    "smear": ("share_error", "seam_step_ratio"),
    "smudge": ("lift_error",),
}
"""Per kind, the criteria reported as their worst (largest) over the scenes."""
MEDIAN = {
    "smear": ("carried_share", "operator_share"),
    "smudge": (
        "lifted_share",
        "photographed_share",
        "anisotropy_log_ratio",
        "side_falloff_ratio",
        "end_falloff_ratio",
    ),
}
"""Per kind, the statistics reported as their median over the scenes (the texture ratios,
as ``eval runtime`` reports a stroke library's over its queries)."""


def evaluate_interaction(library: Library, brush_library: Library) -> dict:
    """``eval runtime``'s entry for a smear or smudge library: every scene's statistics,
    the worst of the error criteria over them (:data:`WORST`) and the median of the rest
    (:data:`MEDIAN`), the bar painted with ``brush_library``."""
    interaction, brush = Interaction(library), Brush(brush_library)
    scene = smear_scene if library.kind == "smear" else smudge_scene
    rows = [scene(brush, interaction, library, angle) for angle in ANGLES_DEG]
    summary = {k: float(np.median([r[k] for r in rows])) for k in MEDIAN[library.kind]}
    summary |= {k: float(max(r[k] for r in rows)) for k in WORST[library.kind]}
    return {
        "library": library.name,
        "version": library.version,
        "kind": library.kind,
        "brush": f"{brush_library.name} {brush_library.version}",
        **summary,
        "scenes": rows,
    }


def interaction_line(result: dict) -> str:
    """One line of ``eval runtime``'s table for a smear or smudge library."""
    head = f"{result['library']:16s} {result['version']:8s} {result['kind']:6s}"
    if result["kind"] == "smear":
        return (
            f"{head} carried share {result['carried_share']:.3f} (exemplars "
            f"{result['operator_share']:.3f}, worst error {result['share_error']:.3f})  "
            f"seam step ÷ exemplar's {result['seam_step_ratio']:.2f}"
        )
    return (
        f"{head} lifted {result['lifted_share']:.3f} (photos {result['photographed_share']:.3f}, "
        f"worst error {result['lift_error']:.3f})  anisotropy |log| "
        f"{result['anisotropy_log_ratio']:.2f}  fall-off ÷ exemplar's: sides "
        f"{result['side_falloff_ratio']:.2f}, far end {result['end_falloff_ratio']:.2f}"
    )

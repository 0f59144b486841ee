"""Simulate one photographed capture sheet: a DNG plus the truth recorded beside it.

``simulate_capture`` renders a sheet with known exemplars, reference cards, test swatches
and (optionally) a ColorChecker spectrally under a named illuminant, photographs it with a
named camera from a random handheld pose, and writes::

    <out>/<stem>.dng            the raw capture (rawpy/LibRaw decodes it)
    <out>/<stem>.truth.json     spines, homography, illuminant, camera, patches with true Lab
    <out>/<stem>.truth/         per-exemplar true masks and coverage (PNG, rectified px)

Deterministic per seed (docs/architecture.md §0, ground truth). Kinds of sheet are
registered in :data:`KINDS`; later kinds (decorative, smear, smudge, chart) add an entry.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from pipeline import __version__
from pipeline.atomic import write_json_atomic
from pipeline.capture.sheet import Rect, SheetLayout, mm_to_px, sheet_layout
from pipeline.colorimetry.spectra import (
    camera_names,
    camera_weights,
    flat_reflectance,
    reflectances_colorchecker,
    reflectances_test_swatches,
    resolve_illuminant,
    resolve_name,
    xyz_weights_d65,
)
from pipeline.geometry import apply_homography
from pipeline.pigment.paints import THICKNESS, Paints
from pipeline.png import write_png
from pipeline.simulate.camera import (
    CFA_PATTERN,
    SENSORS,
    camera_homography,
    dng_colour_matrix,
    expose_and_mosaic,
    illumination_falloff,
    project_scene,
)
from pipeline.simulate.chart import Glare, painted_chart
from pipeline.simulate.decorative import decorative_stroke
from pipeline.simulate.dng import write_dng
from pipeline.simulate.media import MEDIA, Medium, StrokeRaster, combine, render_stroke
from pipeline.simulate.scene import (
    TABLE_REFLECTANCE,
    paper_reflectance,
    render_scene,
    sheet_surfaces,
)
from pipeline.simulate.smear import pair_layers, pair_truth, smear_pairs
from pipeline.simulate.smudge import DensityLayer, smudge_pairs
from pipeline.simulate.smudge import pair_truth as smudge_truth
from pipeline.simulate.strokes import StrokeGeometry, random_stroke

SCENE_PX_PER_MM = 12.0
"""Resolution of the rendered scene (finer than any simulated sensor samples the sheet)."""
TRUTH_SPINE_SAMPLES = 64
EXPOSURE = 0.85


@dataclass(frozen=True)
class ChartRequest:
    """What a simulated chart capture paints (kind ``"chart"``, §5.4)."""

    paints: Paints
    n: int = 8
    thickness_name: str = "thin"
    chart_seed: int = 1
    glare_cell: tuple[int, int] | None = None
    """A (row, col) to put a specular highlight on (it clips)."""
    glare_sigma_mm: float = 1.2
    """Size of the highlight: 1.2 mm clips part of a cell's centre, 4 mm all of it."""
    missing_cells: tuple[tuple[int, int], ...] = ()
    """Cells the painter forgot (left bare paper), to test the stage's error."""

    @property
    def thickness(self) -> float:
        return THICKNESS[self.thickness_name]


@dataclass(frozen=True)
class SimulatedExemplar:
    """One known exemplar on the sheet."""

    exemplar_id: str
    cell: int
    cell_rect: Rect
    geometry: StrokeGeometry
    medium: Medium
    seed: int
    extras: tuple[StrokeGeometry, ...] = ()
    """Ornaments drawn with the stroke (decorative leaves, curls, rings), not spine truth."""
    ornaments: tuple[dict, ...] = ()
    """Their truth (:data:`pipeline.simulate.decorative.Ornament`)."""

    def render(self, px_per_mm: float) -> StrokeRaster:
        """The exemplar rendered into its cell at ``px_per_mm``."""
        rasters = [
            render_stroke(g, self.medium, self.seed + k, px_per_mm, self.cell_rect)
            for k, g in enumerate((self.geometry, *self.extras))
        ]
        return combine(rasters)


def _shape_exemplars(
    sheet: SheetLayout, medium: Medium, rng: np.random.Generator
) -> list[SimulatedExemplar]:
    """Single strokes, one per cell, varied curvature, pressure and thickness (§3.5.1)."""
    exemplars = []
    for k, cell in enumerate(sheet.cells):
        geometry = random_stroke(rng, cell, medium.width_range_mm)
        exemplars.append(
            SimulatedExemplar(
                f"cell{k + 1:02d}", k + 1, cell, geometry, medium, int(rng.integers(2**31))
            )
        )
    return exemplars


def _decorative_exemplars(
    sheet: SheetLayout,
    medium: Medium,
    rng: np.random.Generator,
    style: str = "vine",
    cells: int | None = None,
) -> list[SimulatedExemplar]:
    """Decorative patterns of one ``style``, one per cell of the first ``cells`` (§4.4)."""
    exemplars = []
    for k, cell in enumerate(sheet.cells[:cells]):
        main, extras, ornaments = decorative_stroke(rng, cell, medium.width_range_mm, style)
        seed = int(rng.integers(2**31))
        exemplars.append(
            SimulatedExemplar(
                f"cell{k + 1:02d}", k + 1, cell, main, medium, seed, extras, tuple(ornaments)
            )
        )
    return exemplars


KINDS: dict[str, tuple[str, Callable[..., list[SimulatedExemplar]]]] = {
    "shape": ("shapes", _shape_exemplars),
    "decorative": ("shapes", _decorative_exemplars),
    "chart": ("chart", lambda sheet, medium, rng: []),  # painted cells: simulate.chart
    "smear": ("pairs", lambda sheet, medium, rng: []),  # painted pairs: simulate.smear
    "smudge": ("pairs", lambda sheet, medium, rng: []),  # painted pairs: simulate.smudge
}
"""Kind of capture → (sheet layout, exemplar generator)."""


def capture_stem(kind: str, medium: str, camera: str, illuminant: str, seed: int) -> str:
    """File stem of a simulated capture, e.g. ``shape-dry_brush-nikon5100-D65-s3``."""
    camera_slug = re.sub(r"[^a-z0-9]", "", camera.split("(")[0].lower())
    illuminant_slug = re.sub(r"[^A-Za-z0-9.]", "", illuminant)
    return f"{kind}-{medium}-{camera_slug}-{illuminant_slug}-s{seed}"


def _mask_png(path: Path, values: np.ndarray) -> None:
    """Write values in [0, 1] as an 8-bit grey PNG atomically."""
    write_png(path, np.round(np.clip(values, 0, 1) * 255).astype(np.uint8))


def simulate_capture(
    out_dir: Path,
    *,
    kind: str = "shape",
    medium: str = "dry_brush",
    seed: int = 0,
    illuminant: str = "D65",
    camera: str = "Nikon 5100 (NPL)",
    paper: str = "a4",
    tilt_max_deg: float = 25.0,
    colorchecker: bool = True,
    truth_px_per_mm: float = 10.0,
    chart: ChartRequest | None = None,
    smear_paints: tuple[str, str] = ("red", "blue"),
    smudge_state: str = "before",
    pose_seed: int | None = None,
    exposure: float = EXPOSURE,
    pairs_painted: int | None = None,
    paper_colour: str = "bright",
    style: str = "vine",
    cells: int | None = None,
) -> Path:
    """Render, photograph and write one simulated capture; return the DNG path.

    Parameters
    ----------
    out_dir
        Folder for the DNG, truth JSON and truth masks.
    kind
        A key of :data:`KINDS`.
    medium
        A key of :data:`pipeline.simulate.media.MEDIA`.
    seed
        Everything random (strokes, pose, noise, swatches) derives from it.
    illuminant, camera
        colour-science names (``SDS_ILLUMINANTS``, ``MSDS_CAMERA_SENSITIVITIES``); a unique
        case-insensitive prefix is accepted.
    paper
        ``a4`` or ``letter``.
    tilt_max_deg
        Largest tilt of the camera off the sheet normal.
    colorchecker
        Lay a ColorChecker in the sheet's optional zone.
    truth_px_per_mm
        Resolution of the rectified truth (the decoder's ``px_per_mm``).
    chart
        For ``kind="chart"``: the paints, N, thickness, chart seed and an optional glare
        cell; ``medium`` is then ignored and the stem carries the thickness name.
    smear_paints
        For ``kind="smear"``: the foreground and background paints
        (:data:`pipeline.simulate.smear.PAINTS`); the stem carries them.
    smudge_state
        For ``kind="smudge"``: ``"before"`` or ``"after"`` the smudge (the stem ends so).
    pose_seed, exposure
        Another camera pose (default: from ``seed``) and exposure for the same sheet — the
        second photo of a before/after pair.
    pairs_painted
        For ``smear`` and ``smudge``: paint only the first this many cells (the others stay
        empty); the pairs painted are the same as on a full sheet of the same seed.
    paper_colour
        :data:`pipeline.simulate.scene.PAPER_COLOURS`: the sheet printed on bright or on
        cream paper (the stem carries a colour other than bright).
    style, cells
        For ``kind="decorative"``: the design (:data:`pipeline.simulate.decorative.STYLES`;
        the stem carries it in place of the medium, always ink) and how many of the sheet's
        cells are painted (default all).
    """
    if kind not in KINDS:
        raise ValueError(f"unknown kind {kind!r}; choose one of {', '.join(KINDS)}")
    if kind == "smear":
        medium = "-".join(smear_paints)
    elif kind == "smudge":
        if smudge_state not in ("before", "after"):
            raise ValueError(f"smudge_state must be before or after, not {smudge_state!r}")
        medium = smear_paints[1]
    elif kind == "chart":
        if chart is None:
            raise ValueError("a chart capture needs a ChartRequest (paints, n, thickness)")
        medium = chart.thickness_name
    elif medium not in MEDIA:
        raise ValueError(f"unknown medium {medium!r}; choose one of {', '.join(MEDIA)}")
    illuminant = resolve_illuminant(illuminant)
    camera = resolve_name(camera, camera_names(), "camera")
    layout_name, make_exemplars = KINDS[kind]
    sheet = sheet_layout(paper, layout_name)
    paper_spectrum = paper_reflectance(paper_colour)
    seeds = np.random.SeedSequence(seed).spawn(4)
    rng_strokes, rng_pose, rng_noise, rng_sheet = (np.random.default_rng(s) for s in seeds)
    if pose_seed is not None:  # the same sheet from another pose (and with other noise)
        _, pose, noise, _ = np.random.SeedSequence(pose_seed).spawn(4)
        rng_pose, rng_noise = np.random.default_rng(pose), np.random.default_rng(noise)

    options = {"style": style, "cells": cells} if kind == "decorative" else {}
    exemplars = make_exemplars(sheet, MEDIA.get(medium), rng_strokes, **options)
    painted, chart_truth, pairs = [], None, []
    if kind == "smear":
        pairs = smear_pairs(sheet.cells[:pairs_painted], rng_strokes, *smear_paints)
        painted = pair_layers(pairs)
    elif kind == "smudge":
        pairs = smudge_pairs(sheet.cells[:pairs_painted], rng_strokes, smear_paints[1])
        after = smudge_state == "after"
        painted = [DensityLayer(p, after, paper_spectrum) for p in pairs]
    if kind == "chart":
        painted, chart_truth = painted_chart(
            sheet.cells[0],
            chart.paints,
            chart.n,
            chart.thickness,
            chart.chart_seed,
            paper_spectrum,
            rng_strokes,
        )
        painted = [c for c in painted if (c.row, c.col) not in chart.missing_cells]
        if chart.missing_cells:
            chart_truth["missing_cells"] = [list(c) for c in chart.missing_cells]
        if chart.glare_cell is not None:
            cell = next(c for c in painted if (c.row, c.col) == chart.glare_cell)
            x0, y0, x1, y1 = cell.rect_mm
            painted.append(Glare(((x0 + x1) / 2, (y0 + y1) / 2), chart.glare_sigma_mm))
            chart_truth["glare_cell"] = list(chart.glare_cell)
    swatch_names, _ = reflectances_test_swatches()
    swatch_indices = rng_sheet.choice(len(swatch_names), len(sheet.swatches), replace=False)
    surfaces = sheet_surfaces(sheet, np.sort(swatch_indices), colorchecker)

    scene_shape = (
        round(sheet.height_mm * SCENE_PX_PER_MM),
        round(sheet.width_mm * SCENE_PX_PER_MM),
    )
    texture = (
        1.0
        + 0.004
        * cv2.GaussianBlur(rng_sheet.standard_normal(scene_shape).astype(np.float32), (0, 0), 1.5)
        / 0.19
    )
    strokes: list[tuple[StrokeRaster, Rect, Medium]] = [
        (e.render(SCENE_PX_PER_MM), e.cell_rect, e.medium) for e in exemplars
    ]
    weights = camera_weights(camera, illuminant)
    scene = render_scene(
        sheet, surfaces, strokes, weights, SCENE_PX_PER_MM, texture, painted, paper_spectrum
    )

    sensor = SENSORS[camera]
    H, pose = camera_homography(rng_pose, sheet, sensor, tilt_max_deg)
    table_rgb = flat_reflectance(TABLE_REFLECTANCE) @ weights
    image = project_scene(scene, SCENE_PX_PER_MM, H, sensor, table_rgb)
    falloff = illumination_falloff(rng_pose, sensor)
    for k in range(3):
        image[..., k] *= falloff
    mosaic = expose_and_mosaic(image, sensor, rng_noise, exposure)

    cc = reflectances_colorchecker()
    xyz_to_camera = dng_colour_matrix(cc @ camera_weights(camera, "D65"), cc @ xyz_weights_d65())
    neutral = flat_reflectance(1.0) @ weights
    as_shot = neutral / neutral.max() * (1.0 + rng_pose.normal(0.0, 0.02, 3))

    out_dir = Path(out_dir)
    label = style if kind == "decorative" else medium
    on_paper = label if paper_colour == "bright" else f"{label}-{paper_colour}"
    stem = capture_stem(kind, on_paper, camera, illuminant, seed)
    if kind == "smudge":
        stem = f"{stem}-{smudge_state}"
    dng_path = out_dir / f"{stem}.dng"
    write_dng(
        dng_path,
        mosaic,
        cfa_pattern=CFA_PATTERN,
        black_level=sensor.black_level,
        white_level=sensor.white_level,
        xyz_to_camera=xyz_to_camera,
        as_shot_neutral=as_shot,
        make="Simulated",
        model=camera,
    )

    truth_dir = out_dir / f"{stem}.truth"
    exemplar_truth = []
    for e in exemplars:
        raster = e.render(truth_px_per_mm)
        _mask_png(truth_dir / f"{e.exemplar_id}.mask.png", raster.paint_region(truth_px_per_mm))
        _mask_png(truth_dir / f"{e.exemplar_id}.alpha.png", raster.coverage)
        spine_mm, pressure = e.geometry.resampled(TRUTH_SPINE_SAMPLES)
        exemplar_truth.append(
            {
                "id": e.exemplar_id,
                "cell": e.cell,
                "medium": e.medium.name,
                "cell_rect_mm": list(e.cell_rect),
                "origin_px": [
                    round(e.cell_rect[0] * truth_px_per_mm),
                    round(e.cell_rect[1] * truth_px_per_mm),
                ],
                "width_mm": round(e.geometry.width_mm, 6),
                "spine_mm": np.round(spine_mm, 6).tolist(),
                "spine_rect_px": np.round(mm_to_px(spine_mm, truth_px_per_mm), 6).tolist(),
                "spine_capture_px": np.round(apply_homography(H, spine_mm), 6).tolist(),
                "pressure": np.round(pressure, 6).tolist(),
                "mask": f"{stem}.truth/{e.exemplar_id}.mask.png",
                "alpha": f"{stem}.truth/{e.exemplar_id}.alpha.png",
                **({"ornaments": list(e.ornaments)} if kind == "decorative" else {}),
            }
        )
    truth = {
        "pipeline_version": __version__,
        "kind": kind,
        "medium": medium,
        **({"style": style} if kind == "decorative" else {}),
        "seed": seed,
        "camera": camera,
        "illuminant": illuminant,
        "paper": paper,
        "paper_colour": paper_colour,
        "layout": layout_name,
        "colorchecker": colorchecker,
        "capture_size": [sensor.width, sensor.height],
        "raw": {
            "bits": sensor.bits,
            "black_level": sensor.black_level,
            "white_level": sensor.white_level,
            "cfa": CFA_PATTERN,
            "exposure": exposure,
        },
        "pose": {k: round(v, 6) for k, v in pose.items()},
        "homography_mm_to_capture": np.round(H, 12).tolist(),
        "truth_px_per_mm": truth_px_per_mm,
        "fiducial_corners_capture_px": {
            str(mid): np.round(apply_homography(H, corners), 6).tolist()
            for mid, corners in sheet.marker_corners_mm().items()
        },
        "patches": [s.to_truth() for s in surfaces],
        "exemplars": exemplar_truth,
    }
    if chart_truth is not None:
        truth["chart"] = chart_truth
    if pairs:
        record = smudge_truth if kind == "smudge" else pair_truth
        truth["pairs"] = [record(p, truth_dir, stem, truth_px_per_mm, _mask_png) for p in pairs]
    write_json_atomic(out_dir / f"{stem}.truth.json", truth)
    return dng_path

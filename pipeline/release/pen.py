"""Release a pen library: an artist's strokes with pose and features, and their pictures (§2).

``processed/libraries/<name>/<version>/``::

    library.json            manifest (kind "pen", ``exemplars`` empty, ``pen``)
    pen/strokes.npz         positions, pose, offsets, features_velocity, features_shape_context
    pictures/library.png    the strokes where they were drawn; width = pressure, hue = tilt
    pictures/preview.png    test strokes with pose synthesised from the library (§2.5.2):
                            closest, weighted average, optimal sequence; and a stylised
                            shaky line (§2.6.1), grey the input
    contact_sheet.png       both

Everything is a pure function of the pen stage's output and params: the same recordings
give the same bytes.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import cv2
import numpy as np

from pipeline.contact_sheet import contact_sheet
from pipeline.errors import InputError
from pipeline.png import png_bytes
from pipeline.release.assemble import check_release_target
from pipeline.release.folder import ReleaseFolder, immutable_release

PREVIEW_SIZE = (1000, 620)


def _colour(tilt: float) -> tuple[int, int, int]:
    """A hue from blue (tilt −45° or less) to red (+45°), BGR."""
    t = float(np.clip((tilt + 45.0) / 90.0, 0.0, 1.0))
    return (int(200 * (1 - t)), 40, int(200 * t))


def draw_strokes(
    image: np.ndarray, strokes: list[tuple[np.ndarray, np.ndarray | None]], max_width: float
) -> None:
    """Draw polylines into ``image`` (BGR): width from pressure, colour from tilt_x
    (``pose`` columns PEN_ATTRIBUTES; None: grey and thin)."""
    for points, pose in strokes:
        p = np.round(points * 4).astype(np.int32)  # 2 bits of sub-pixel precision
        for i in range(len(p) - 1):
            if pose is None:
                colour, width = (170, 170, 170), 1
            else:
                colour = _colour(pose[i, 1])
                width = max(round(1 + max_width * pose[i, 0]), 1)
            cv2.line(image, tuple(p[i]), tuple(p[i + 1]), colour, width, cv2.LINE_AA, 2)


def library_picture(
    positions: np.ndarray, pose: np.ndarray, offsets: np.ndarray, page: np.ndarray
) -> np.ndarray:
    """The library's strokes where they were drawn, one page beside the other, each page
    fitted into 800 px."""
    pictures = []
    bounds = np.stack([offsets[:-1], offsets[1:]], axis=1)
    for number in np.unique(page):
        rows = bounds[page == number]
        points = np.concatenate([positions[a:b] for a, b in rows])
        lo, hi = points.min(axis=0) - 20, points.max(axis=0) + 20
        scale = 800.0 / max(float((hi - lo).max()), 1.0)
        size = np.ceil((hi - lo) * scale).astype(int) + 1
        image = np.full((size[1], size[0], 3), 255, np.uint8)
        draw_strokes(image, [((positions[a:b] - lo) * scale, pose[a:b]) for a, b in rows], 4.0)
        pictures.append(image)
    height = max(p.shape[0] for p in pictures)
    padded = [
        np.pad(p, ((0, height - p.shape[0]), (0, 10), (0, 0)), constant_values=255)
        for p in pictures
    ]
    return np.concatenate(padded, axis=1)


def preview_picture(library_folder: Path) -> np.ndarray:
    """Pose synthesised along test strokes by each selection method, and a stylised line."""
    from pipeline.library import load
    from pipeline.runtime.hand import METHODS, Hand

    hand = Hand(load(library_folder))
    image = np.full((PREVIEW_SIZE[1], PREVIEW_SIZE[0], 3), 255, np.uint8)
    t = np.linspace(0, 1, 200)
    for row, method in enumerate(METHODS):
        y = 80 + 150 * row
        wave = np.stack([60 + 560 * t, y + 40 * np.sin(2 * np.pi * 1.5 * t)], axis=1)
        loops = np.stack(
            [700 + 240 * t + 30 * np.cos(6 * np.pi * t), y + 30 * np.sin(6 * np.pi * t)], axis=1
        )
        for path in (wave, loops):
            draw_strokes(image, [(path, hand.pose(path, method).array())], 12.0)
        cv2.putText(image, method, (10, y - 50), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
    rng = np.random.default_rng(0)
    shaky = np.stack([60 + 880 * t, 560 + 25 * np.sin(2 * np.pi * t)], axis=1)
    shaky += np.cumsum(rng.normal(0, 0.8, shaky.shape), axis=0) * 0.3
    trajectory, pose = hand.draw(shaky)
    draw_strokes(image, [(shaky, None)], 1.0)
    draw_strokes(image, [(trajectory, pose.array())], 12.0)
    cv2.putText(image, "stylised", (10, 510), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
    return image


def assemble_pen_library(
    name: str, version: str, stage_dir: Path, params: dict, out_root: Path
) -> Path:
    """Release the pen stage's strokes; return the release folder.

    Raises
    ------
    InputError
        No pen stage output, or an existing version with other content.
    """
    target = check_release_target(name, version, out_root)
    npz, summary_file = stage_dir / "strokes.npz", stage_dir / "strokes.json"
    if not npz.is_file() or not summary_file.is_file():
        raise InputError(stage_dir, "no pen stage output", f"run dvc repro pen@{name} first")
    summary = json.loads(summary_file.read_text())
    data = npz.read_bytes()
    with np.load(io.BytesIO(data), allow_pickle=False) as arrays:
        positions, pose, offsets = arrays["positions"], arrays["pose"], arrays["offsets"]
        page = arrays["page"]
    with immutable_release(target) as tmp:
        folder = ReleaseFolder(tmp)
        folder.put("pen/strokes.npz", data)
        library = library_picture(positions.astype(np.float64), pose, offsets, page)
        folder.put("pictures/library.png", png_bytes(library[..., ::-1]))
        pen = {
            "strokes": "pen/strokes.npz",
            "stroke_count": summary["strokes"],
            "samples": summary["samples"],
            "spacing_px": summary["spacing_px"],
            "attributes": summary["attributes"],
            "features": ["velocity", "shape_context"],
            "artists": summary["artists"],
            "skipped": summary["skipped"],
            "positional": summary["positional"],
        }
        sources = [
            {"capture": Path(s["file"]).stem, "file": s["file"], "sha256": s["sha256"]}
            for s in summary["sources"]
        ]
        # The preview reads the release through the library reader, as a painter would.
        folder.write_manifest(name, version, "pen", params, sources, [], pen=pen)
        preview = preview_picture(tmp)
        folder.put("pictures/preview.png", png_bytes(preview[..., ::-1]))
        tiles = [(library, [f"{name}: {pen['stroke_count']} strokes"]), (preview, ["preview"])]
        folder.put("contact_sheet.png", png_bytes(contact_sheet(tiles, columns=2)[..., ::-1]))
        folder.write_manifest(name, version, "pen", params, sources, [], pen=pen)
    return target

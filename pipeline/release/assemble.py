"""Assemble a versioned library release from the stage outputs (docs/architecture.md §9).

``processed/libraries/<name>/<version>/``::

    library.json                 manifest (docs/formats/library.md and its JSON Schema)
    exemplars/<id>.npz           what the runtime reads (numpy alone; never pickles)
    exemplars/<id>.json          the exemplar's mask record and vector representation
    previews/<id>.png            16-bit lightness, for people
    previews/<id>.spine.png      spine, ribs and outline over it
    textures/<id>.tx.exr         OpenImageIO MIP-mapped texture of the lightness pyramid
    contact_sheet.png            every exemplar with its spine
    preview_strokes.png          the library painting long strokes (a stroke library's)

Every byte is a function of the inputs, params and code: JSON is written with sorted keys,
``.npz`` archives with fixed member dates, textures with a fixed ``DateTime``; a release
folder is written to a temporary folder and renamed, and an existing version is never
overwritten.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from pipeline.atomic import dumps_json
from pipeline.contact_sheet import contact_sheet, thumbnail
from pipeline.errors import InputError, read_json
from pipeline.image_io import FIXED_DATETIME, read_grey, read_rgb8
from pipeline.library.reader import KINDS, load
from pipeline.parallel import ordered_map
from pipeline.png import png_bytes
from pipeline.release.folder import ReleaseFolder, immutable_release
from pipeline.runtime.brush import STROKE_KINDS
from pipeline.runtime.deco import open_brush
from pipeline.runtime.preview import StrokeRequest, preview_picture

SEMVER = re.compile(r"^(0|[1-9]\d*)\.(0|[1-9]\d*)\.(0|[1-9]\d*)$")


def write_texture(path: Path, lightness: np.ndarray) -> None:
    """A tiled, MIP-mapped EXR texture (``.tx.exr``) of a lightness image in [0, 1]."""
    image = np.ascontiguousarray(lightness, dtype=np.float32)[..., None]
    spec = oiio.ImageSpec(image.shape[1], image.shape[0], 1, oiio.FLOAT)
    spec.attribute("DateTime", FIXED_DATETIME)
    buf = oiio.ImageBuf(spec)
    buf.set_pixels(oiio.ROI(), image)
    config = oiio.ImageSpec()
    config.tile_width = config.tile_height = 64
    config.attribute("maketx:filtername", "gaussian")
    config.attribute("compression", "zip")
    config.attribute("DateTime", FIXED_DATETIME)
    tmp = path.with_name(f".{path.name}.tmp.tx.exr")
    path.parent.mkdir(parents=True, exist_ok=True)
    if not oiio.ImageBufAlgo.make_texture(oiio.MakeTxTexture, buf, str(tmp), config):
        raise OSError(f"{path}: cannot write texture ({oiio.geterror()})")
    tmp.replace(path)


def check_release_target(name: str, version: str, out_root: Path) -> Path:
    """``out_root/<name>/<version>``, after checking the name and the version.

    Raises
    ------
    InputError
        Bad name or version.
    """
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", name):
        raise InputError(name, "not a valid library name", "use letters, digits, _ . -")
    if not SEMVER.match(version):
        raise InputError(version, "not a semantic version", "give MAJOR.MINOR.PATCH, e.g. 1.0.0")
    return Path(out_root) / name / version


STAGES_FIX = "run the stages before releasing (dvc repro)"


def assemble_library(
    name: str,
    version: str,
    kind: str,
    stage_dirs: dict[str, Path],
    params: dict,
    out_root: Path,
) -> Path:
    """Write release ``out_root/<name>/<version>/``; return its folder.

    Parameters
    ----------
    stage_dirs
        ``{"mask": ..., "vectorize": ..., "precompute": ...}`` folders of this library.
    params
        Every params section that built it (recorded in the manifest).

    Raises
    ------
    InputError
        Bad name or version, an existing release of that version, or missing stage outputs.
    """
    if kind not in KINDS:
        raise InputError(kind, "unknown library kind", f"use one of {', '.join(KINDS)}")
    target = check_release_target(name, version, out_root)
    ids = sorted(p.parent.name for p in Path(stage_dirs["precompute"]).glob("*/arrays.npz"))
    if not ids:
        raise InputError(stage_dirs["precompute"], "no precomputed exemplars", "run dvc repro")
    entries, sources, tiles = [], {}, []
    with immutable_release(target) as tmp:
        folder = ReleaseFolder(tmp)
        put = folder.put
        for exemplar_id in ids:
            mask_dir = Path(stage_dirs["mask"]) / exemplar_id
            vector_dir = Path(stage_dirs["vectorize"]) / exemplar_id
            record = read_json(mask_dir / "exemplar.json", STAGES_FIX)
            # The stage's rebuild key hashes the code that built it; the library records
            # what it holds, so a change of code that leaves the exemplar alone leaves it.
            vector = {
                k: v
                for k, v in read_json(vector_dir / "vector.json", STAGES_FIX).items()
                if k != "inputs_sha256"
            }
            put(
                f"exemplars/{exemplar_id}.npz",
                (Path(stage_dirs["precompute"]) / exemplar_id / "arrays.npz").read_bytes(),
            )
            put(
                f"exemplars/{exemplar_id}.json",
                dumps_json({"exemplar": record, "vector": vector}).encode(),
            )
            put(f"previews/{exemplar_id}.png", (mask_dir / "lightness.png").read_bytes())
            put(f"previews/{exemplar_id}.spine.png", (vector_dir / "contact.png").read_bytes())
            texture = tmp / "textures" / f"{exemplar_id}.tx.exr"
            write_texture(texture, read_grey(mask_dir / "lightness.png"))
            folder.record(f"textures/{exemplar_id}.tx.exr")
            source = record["source"]
            sources[source["capture"]] = {
                "capture": source["capture"],
                "file": source["file"],
                "sha256": source["sha256"],
            }
            entries.append(
                {
                    "id": exemplar_id,
                    "arrays": f"exemplars/{exemplar_id}.npz",
                    "record": f"exemplars/{exemplar_id}.json",
                    "preview": f"previews/{exemplar_id}.png",
                    "texture": f"textures/{exemplar_id}.tx.exr",
                    "source_capture": source["capture"],
                    "cell": record.get("cell"),
                    "size_px": record["size_px"],
                    "px_per_mm": record["px_per_mm"],
                    "n_samples": len(vector["spine"]),
                    "length_px": vector["length_px"],
                }
            )
            tiles.append(
                (thumbnail(read_rgb8(vector_dir / "contact.png"), 220), [exemplar_id[-24:]])
            )
        put("contact_sheet.png", png_bytes(contact_sheet(tiles, columns=6)))
        manifest = (name, version, kind, params, [sources[k] for k in sorted(sources)], entries)
        folder.write_manifest(*manifest)
        if kind in STROKE_KINDS:  # painted by the runtime from the release as written
            brush = _release_brush(str(tmp))
            picture = preview_picture(brush, synthesise=_preview_strokes(tmp)).srgb8()
            put("preview_strokes.png", png_bytes(picture))
            folder.write_manifest(*manifest)
    return target


def _preview_strokes(release: Path) -> Callable[[list[StrokeRequest]], Iterable]:
    """The preview's strokes made by the stage's workers (a decorative library's take
    seconds each), each worker opening the release once."""
    return lambda requests: ordered_map(
        functools.partial(_preview_stroke, str(release)), requests, "preview", "stroke"
    )


@functools.lru_cache(maxsize=1)
def _release_brush(release: str):
    """The brush of the release at ``release``, opened once per process."""
    return open_brush(load(Path(release)))


def _preview_stroke(release: str, request: StrokeRequest):
    """One preview row's stroke, by the brush of the release at ``release``."""
    return _release_brush(release).stroke(*request)


def release_commands(name: str, version: str) -> list[list[str]]:
    """The commands that publish a release: a git tag and a DVC push."""
    return [
        ["git", "tag", "-a", f"lib/{name}/{version}", "-m", f"library {name} {version}"],
        ["dvc", "push"],
    ]

"""Fuzz targets: each feeds one input (bytes) to a reader and allows only its documented
error (an :class:`~pipeline.errors.InputError`, the runtime's ``ValueError``). Any other
exception, a hang or a native crash is a finding.

>>> sorted(TARGETS)
['annotation', 'images', 'manifest', 'painting', 'paints', 'path', 'pen']
"""

from __future__ import annotations

import json
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np

from pipeline.errors import InputError


@dataclass(frozen=True)
class Target:
    """A reader under fuzzing: ``seeds()`` valid inputs, ``run(data)`` one input."""

    seeds: Callable[[], list[bytes]]
    run: Callable[[bytes], None]
    allowed: tuple[type[Exception], ...]

    def one_input(self, data: bytes) -> None:
        """Feed ``data``; the allowed errors are the reader refusing it, as it should."""
        try:
            self.run(data)
        except self.allowed:
            pass


@cache
def _scratch() -> Path:
    """A folder for the files the readers open (one per process, reused by every input)."""
    return Path(tempfile.mkdtemp(prefix="pipeline-fuzz-"))


def _as_file(name: str, data: bytes) -> Path:
    path = _scratch() / name
    path.write_bytes(data)
    return path


# ---------------------------------------------------------------- annotation files


def _annotation_seeds() -> list[bytes]:
    from pipeline.formats.annotation import Annotation, MaskEdit

    endpoints = Annotation("e01", "lib", start=(1, 2), end=(30, 40), status="accepted")
    spine = Annotation(
        "e01", "lib", mode="spine", spine=((0, 0), (5, 5), (9, 2)), status="accepted",
        mask_edits=(MaskEdit("add", 4.0, ((1, 1), (2, 3))),), comment="fixed", revision=3,
    )  # fmt: skip
    return [json.dumps(a.to_json()).encode() for a in (endpoints, spine)]


def _annotation(data: bytes) -> None:
    from pipeline.formats.annotation import load_annotation

    load_annotation(_as_file("e01.json", data))


# ---------------------------------------------------------------- library manifests


@cache
def _seed_library() -> Path:
    """A one-exemplar smudge release, written by the release writer."""
    from pipeline.atomic import dumps_json, npz_bytes
    from pipeline.release.folder import ReleaseFolder

    root = _scratch() / "library"
    root.mkdir()
    arrays = {"operator": np.zeros((4, 4), np.float32), "before": np.ones((4, 4), np.float16)}
    folder = ReleaseFolder(root)
    folder.put("exemplars/a.npz", npz_bytes(arrays))
    folder.put("exemplars/a.json", dumps_json({"exemplar": {}}).encode())
    entry = {"id": "a", "arrays": "exemplars/a.npz", "record": "exemplars/a.json"}
    folder.write_manifest("t", "0.1.0", "smudge", {}, [], [entry])
    return root


def _manifest_seeds() -> list[bytes]:
    return [(_seed_library() / "library.json").read_bytes()]


def _manifest(data: bytes) -> None:
    """The mutated manifest, re-hashed as a careful forger would (else the hash check alone
    would refuse it), then every exemplar's arrays and record read."""
    from pipeline.atomic import dumps_json
    from pipeline.hashing import sha256_bytes
    from pipeline.library import load

    try:
        manifest = json.loads(data)
    except (ValueError, RecursionError):
        manifest = None
    if isinstance(manifest, dict):
        manifest.pop("manifest_sha256", None)
        try:
            manifest["manifest_sha256"] = sha256_bytes(dumps_json(manifest).encode())
            data = dumps_json(manifest).encode()
        except (TypeError, ValueError, RecursionError):
            pass  # not re-serialisable (NaN, deep nesting): the raw bytes go in
    (_seed_library() / "library.json").write_bytes(data)
    library = load(_seed_library())
    for exemplar in library.exemplars:
        for name in ("operator", "before"):
            exemplar.array(name)
        exemplar.details  # noqa: B018 (reading it is the test)


# ---------------------------------------------------------------- path files


def _path_seeds() -> list[bytes]:
    return [
        b'[{"points": [[60, 80], [300, 140], [560, 90]], "width": 40, "color": "#203060"}]',
        json.dumps(
            {
                "canvas": [400, 300],
                "paper": "#fffaf0",
                "strokes": [
                    {
                        "points": [[10, 10], [200, 120]],
                        "pressure": [0.2, 0.9],
                        "width": 20,
                        "color": [0.5, 0.2, 0.1],
                        "shading": "flat",
                    },
                ],
            }
        ).encode(),
    ]


def _path(data: bytes) -> None:
    """The path file read and each stroke's query built (what a brush matches against)."""
    from pipeline.runtime.query import make_query
    from pipeline.runtime.render import read_path_file

    spec = read_path_file(_as_file("path.json", data))
    for s in spec["strokes"]:
        make_query(s["points"], s["pressure"], s["width"] or 20.0, 4.0)


# ---------------------------------------------------------------- paintings


def _painting_seeds() -> list[bytes]:
    ref = {"name": "ink", "version": "0.1.0", "manifest_sha256": "0" * 64}
    pigment = {**ref, "name": "acrylic"}
    hand = {**ref, "name": "ada"}
    return [
        json.dumps(
            {
                "schema": 1, "revision": 3, "canvas": [400, 300], "paper": "#fbfaf6",
                "libraries": {"ink": ref, "acrylic": pigment, "ada": hand},
                "strokes": [
                    {"id": "a1", "tool": "brush", "library": "ink", "pointer": "pen",
                     "points": [[10, 10], [200, 120]], "pressure": [0.2, 0.9], "width": 20,
                     "color": "#203060", "tilt_x": [-20, -22], "tilt_y": [30, 31],
                     "twist": [10, 14]},
                    {"tool": "glaze", "library": "ink", "pigment": "acrylic", "method": "km",
                     "points": [[50, 10], [60, 250]], "width": 80, "color": ["lab", 80, 5, 60]},
                    {"tool": "brush", "library": "ink", "hand": "ada", "pointer": "mouse",
                     "points": [[10, 200], [300, 210]], "width": 30},
                ],
            }
        ).encode()
    ]  # fmt: skip


def _painting(data: bytes) -> None:
    """A painting parsed and written back: what it holds parses again to the same."""
    from pipeline.runtime.painting import parse_painting

    try:
        obj = json.loads(data)
    except (ValueError, RecursionError):
        return
    painting = parse_painting(obj, "painting")
    again = parse_painting(json.loads(json.dumps(painting.to_json())), "again")
    assert again.to_json() == painting.to_json()


# ---------------------------------------------------------------- pen recordings

PEN_SUFFIXES = (".json", ".cyn", ".svc")
"""The first byte of a ``pen`` input picks the reader: a recording, a .cyn or an .svc."""


def _pen_seeds() -> list[bytes]:
    stroke = {
        "pointer_type": "pen", "t": [0, 7, 14], "x": [10, 12, 15], "y": [20, 21, 23],
        "pressure": [0.1, 0.5, 0.3], "tilt_x": [-20, -21, -22], "tilt_y": [30, 30, 31],
        "twist": [10, 11, 12], "altitude": [0.9, 0.9, 0.9], "azimuth": [2.1, 2.1, 2.2],
    }  # fmt: skip
    mouse = {k: None for k in stroke} | {k: stroke[k] for k in ("t", "x", "y")}
    mouse["pointer_type"] = "mouse"
    recording = {
        "schema": 1, "artist": "ada", "page": "p1", "prompt": "", "source": "browser",
        "surface": [1200, 700], "revision": 2, "strokes": [stroke, mouse],
    }  # fmt: skip
    cyn = b"# s t x y p r tx ty\n1 0 0.1 0.2 0.3 45 0.1 -0.2\n1 7 0.11 0.21 0.5 46 0.1 -0.2\n"
    svc = b"3\n1000 2000 0 1 40 50 300\n1010 2004 7 1 41 50 400\n1020 2010 14 0 41 50 0\n"
    return [b"\x00" + json.dumps(recording).encode(), b"\x01" + cyn, b"\x02" + svc]


def _pen(data: bytes) -> None:
    """A recording parsed and written back, or an imported .cyn / .svc (which parses)."""
    from pipeline.formats.pen import parse_recording
    from pipeline.pen.importers import import_recording

    if not data:
        return
    suffix = PEN_SUFFIXES[data[0] % len(PEN_SUFFIXES)]
    if suffix != ".json":
        import_recording(_as_file(f"page{suffix}", data[1:]), "ada")
        return
    try:
        obj = json.loads(data[1:])
    except (ValueError, RecursionError):
        return
    recording = parse_recording(obj, "recording")
    again = parse_recording(json.loads(json.dumps(recording.to_json())), "again")
    assert again.to_json() == recording.to_json()


# ---------------------------------------------------------------- paint tables


def _paints_seeds() -> list[bytes]:
    from pipeline.pigment.paints import DEFAULT_PAINTS_CSV

    header, *rows = DEFAULT_PAINTS_CSV.read_bytes().splitlines(keepends=True)
    names = sorted({row.split(b",")[0] for row in rows})[:2]
    return [header + b"".join(row for row in rows if row.split(b",")[0] in names)]


def _paints(data: bytes) -> None:
    from pipeline.pigment.paints import read_paints

    read_paints(_as_file("paints.csv", data))


# ---------------------------------------------------------------- image files

IMAGE_SUFFIXES = (".dng", ".tif", ".jpg", ".png")
"""The first byte of an ``images`` input picks the file's suffix, the rest is the file."""


@cache
def _image_seeds() -> tuple[bytes, ...]:
    import OpenImageIO as oiio

    from pipeline.simulate.dng import write_dng

    rng = np.random.default_rng(0)
    mosaic = rng.integers(512, 4000, (64, 96), dtype=np.uint16)
    dng = _scratch() / "seed.dng"
    write_dng(
        dng, mosaic, cfa_pattern="RGGB", black_level=512, white_level=4095,
        xyz_to_camera=np.eye(3), as_shot_neutral=np.ones(3), make="Fuzz", model="Seed",
    )  # fmt: skip
    seeds = [b"\x00" + dng.read_bytes()]
    pixels = rng.integers(0, 255, (24, 32, 3), dtype=np.uint8)
    for k, suffix in enumerate(IMAGE_SUFFIXES[1:], start=1):
        path = _scratch() / f"seed{suffix}"
        out = oiio.ImageOutput.create(str(path))
        out.open(str(path), oiio.ImageSpec(32, 24, 3, oiio.UINT8))
        out.write_image(pixels)
        out.close()
        seeds.append(bytes([k]) + path.read_bytes())
    return tuple(seeds)


def _image(data: bytes) -> None:
    from pipeline.decode.raw_input import read_linear

    if not data:
        return
    suffix = IMAGE_SUFFIXES[data[0] % len(IMAGE_SUFFIXES)]
    read_linear(_as_file(f"capture{suffix}", data[1:]))


TARGETS: dict[str, Target] = {
    "annotation": Target(_annotation_seeds, _annotation, (InputError,)),
    "manifest": Target(_manifest_seeds, _manifest, (InputError,)),
    "path": Target(_path_seeds, _path, (ValueError,)),
    "painting": Target(_painting_seeds, _painting, (ValueError,)),
    "pen": Target(_pen_seeds, _pen, (InputError,)),
    "paints": Target(_paints_seeds, _paints, (InputError,)),
    "images": Target(lambda: list(_image_seeds()), _image, (InputError,)),
}
"""Target name → its seeds, its input function and the errors it may raise."""

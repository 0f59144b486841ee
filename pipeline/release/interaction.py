"""Release a smear or smudge library from the interaction stages' outputs (§3.5.2, §3.7).

``processed/libraries/<name>/<version>/``::

    library.json                  manifest (kind "smear" or "smudge")
    exemplars/<id>.npz            the stage's arrays: ``operator``, ``foreground``,
                                  ``background``, ``omega``, ``psi``, ``u``, ``v``; smudges
                                  also ``before``, ``after``, ``attenuation``
    exemplars/<id>.json           the stage's record: key points p1…p7, the eight polylines
                                  in order, F's (and B's) vectors, paints, registration
    previews/<id>.png             Ω, Ψ, the polylines and the operator (the stage's picture)
    previews/<id>.operator.png    the operator, 16-bit (smudge: (operator + 1) / 2)
    contact_sheet.png             every exemplar's preview

Bytes depend only on the stage outputs and params (sorted JSON, fixed ``.npz`` dates).
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from pipeline.atomic import dumps_json
from pipeline.contact_sheet import contact_sheet, thumbnail
from pipeline.errors import InputError
from pipeline.image_io import read_rgb8
from pipeline.png import png_bytes
from pipeline.release.assemble import check_release_target
from pipeline.release.folder import ReleaseFolder, immutable_release

RECORD = {"smear": "interaction.json", "smudge": "smudge.json"}
"""The record each interaction stage writes beside an exemplar's arrays."""


def _operator_png(operator: np.ndarray, kind: str) -> bytes:
    value = operator.astype(np.float64)
    if kind == "smudge":
        value = (value + 1.0) / 2.0  # moved pigment −1…1
    return png_bytes(np.round(np.clip(value, 0.0, 1.0) * 65535).astype(np.uint16))


def _sources(record: dict) -> list[dict]:
    """The captures an exemplar came from (a smudge has two: before and after)."""
    return record["sources"] if "sources" in record else [record["source"]]


def assemble_interaction_library(
    name: str, version: str, kind: str, stage_dir: Path, params: dict, out_root: Path
) -> Path:
    """Write release ``out_root/<name>/<version>/`` of a smear or smudge library.

    Parameters
    ----------
    stage_dir
        The ``interactions`` (smear) or ``smudges`` (smudge) output folder.

    Raises
    ------
    InputError
        Bad name or version, an existing release, or no exemplars in ``stage_dir``.
    """
    if kind not in RECORD:
        raise InputError(kind, "not an interaction kind", "use smear or smudge")
    target = check_release_target(name, version, out_root)
    folders = sorted(p.parent for p in Path(stage_dir).glob(f"*/{RECORD[kind]}"))
    if not folders:
        raise InputError(
            stage_dir, f"no {kind} exemplars", "run the interactions or smudges stage first"
        )
    entries, sources, tiles = [], {}, []
    with immutable_release(target) as tmp:
        folder = ReleaseFolder(tmp)
        for source_dir in folders:
            exemplar_id = source_dir.name
            record = json.loads((source_dir / RECORD[kind]).read_text())
            arrays = (source_dir / "arrays.npz").read_bytes()
            folder.put(f"exemplars/{exemplar_id}.npz", arrays)
            folder.put(f"exemplars/{exemplar_id}.json", dumps_json(record).encode())
            folder.put(f"previews/{exemplar_id}.png", (source_dir / "contact.png").read_bytes())
            with np.load(io.BytesIO(arrays), allow_pickle=False) as npz:
                operator = npz["operator"]
                size = [int(operator.shape[1]), int(operator.shape[0])]
                folder.put(f"previews/{exemplar_id}.operator.png", _operator_png(operator, kind))
            for source in _sources(record):
                sources[source["capture"]] = {k: source[k] for k in ("capture", "file", "sha256")}
            entries.append(
                {
                    "id": exemplar_id,
                    "arrays": f"exemplars/{exemplar_id}.npz",
                    "record": f"exemplars/{exemplar_id}.json",
                    "preview": f"previews/{exemplar_id}.png",
                    "source_capture": _sources(record)[0]["capture"],
                    "cell": record["cell"],
                    "size_px": size,
                    "px_per_mm": record["px_per_mm"],
                    "n_samples": len(record["foreground"]["spine"]),
                    "trailing_ratio": record["trailing_ratio"],
                }
            )
            tiles.append(
                (thumbnail(read_rgb8(source_dir / "contact.png"), 360), [exemplar_id[-28:]])
            )
        folder.put("contact_sheet.png", png_bytes(contact_sheet(tiles, columns=3)))
        folder.write_manifest(
            name, version, kind, params, [sources[k] for k in sorted(sources)], entries
        )
    return target

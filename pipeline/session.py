"""Capture sessions and the libraries built from them, added to ``params.yaml``.

``python -m pipeline session add NAME SOURCE...`` copies an artist's captures into
``raw/NAME/``, versions them with ``dvc add`` and names the session under ``sessions:``;
``python -m pipeline library add NAME --session S ...`` names a library under
``libraries:``. ``dvc.yaml`` loops over both, so ``dvc repro`` then builds exactly the new
stages (docs/architecture.md §1).

``params.yaml`` is edited as text: one flow-style line is added at the end of its section,
so the file's comments and layout stay as they are.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

from pipeline.decode.raw_input import IMAGE_SUFFIXES, NOTE_SUFFIXES, RAW_SUFFIXES
from pipeline.errors import InputError

NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*")
LIBRARY_SECTIONS = ("libraries", "pigments", "smears", "smudges")
CAPTURES = ("sheet", "scan")


def _check_name(name: str, what: str) -> None:
    if not NAME.fullmatch(name):
        raise InputError(
            name, f"not a valid {what} name", "use letters, digits and _, starting with a letter"
        )


def _read(params_file: Path) -> dict:
    try:
        return yaml.safe_load(params_file.read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise InputError(params_file, f"not readable as YAML ({exc})", "fix the file") from exc


def add_entry(params_file: Path, section: str, key: str, entry: dict) -> None:
    """Append ``key: {entry}`` at the end of ``section`` of ``params_file`` (created if
    missing), keeping every other line as it is."""
    line = f"  {key}: {yaml.safe_dump(entry, default_flow_style=True, sort_keys=False).strip()}"
    lines = params_file.read_text().splitlines()
    if f"{section}:" not in lines:
        lines += ["", f"{section}:", line]
    else:
        end = lines.index(f"{section}:") + 1
        last = end - 1
        while end < len(lines) and (not lines[end].strip() or lines[end][0] in " #"):
            if lines[end].startswith("  ") and lines[end].strip():
                last = end  # the section's last indented line
            end += 1
        lines.insert(last + 1, line)
    text = "\n".join(lines) + "\n"
    parsed = yaml.safe_load(text)
    if parsed.get(section, {}).get(key) != entry:
        raise InputError(params_file, f"could not add {section}.{key}", "add it by hand")
    with tempfile.NamedTemporaryFile("w", dir=params_file.parent, delete=False) as tmp:
        tmp.write(text)
    Path(tmp.name).replace(params_file)


def capture_files(sources: list[Path]) -> list[Path]:
    """The capture files among ``sources`` (folders expanded, notes and dot-files left out).

    Raises
    ------
    InputError
        A source that does not exist, or a file that is no capture decode reads.
    """
    files: list[Path] = []
    for source in sources:
        if source.is_dir():
            files += sorted(
                p
                for p in source.iterdir()
                if p.is_file()
                and not p.name.startswith(".")
                and p.suffix.lower() not in NOTE_SUFFIXES
            )
        elif source.is_file():
            files.append(source)
        else:
            raise InputError(source, "no such file or folder", "check the path")
    readable = RAW_SUFFIXES | IMAGE_SUFFIXES
    for path in files:
        if path.suffix.lower() not in readable:
            raise InputError(
                path,
                f"not a capture decode reads ({path.suffix or 'no suffix'})",
                f"give camera RAW or {', '.join(sorted(IMAGE_SUFFIXES))} files",
            )
    return files


def add_session(
    name: str,
    sources: list[Path],
    capture: str,
    root: Path = Path("."),
    scan_dpi: float | None = None,
) -> Path:
    """Copy ``sources`` into ``root/raw/<name>/``, ``dvc add`` it, name it in params.yaml
    (with ``scan_dpi`` for scans whose files declare none).

    Returns
    -------
    The session folder.

    Raises
    ------
    InputError
        A bad or used name, an unknown capture kind, or sources with no capture.
    """
    _check_name(name, "session")
    if capture not in CAPTURES:
        raise InputError(capture, "unknown capture kind", f"use one of {', '.join(CAPTURES)}")
    if scan_dpi is not None and (capture != "scan" or not 50 <= scan_dpi <= 10000):
        raise InputError(
            "--scan-dpi", f"{scan_dpi} for a {capture} session", "give a scan's dpi (50-10000)"
        )
    params_file = root / "params.yaml"
    folder = root / "raw" / name
    if name in (_read(params_file).get("sessions") or {}) or folder.exists():
        raise InputError(folder, "this session exists already", "choose another name")
    files = capture_files(sources)
    if not files:
        raise InputError(
            ", ".join(map(str, sources)), "no capture file here", "give photos or scans"
        )
    names = [p.name for p in files]
    if len(set(names)) != len(names):
        raise InputError(folder, "two captures share a file name", "rename one of them")
    try:
        folder.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f".{name}.tmp", dir=folder.parent))
        try:
            for path in files:
                shutil.copy2(path, staging / path.name)
            staging.rename(folder)
        finally:
            shutil.rmtree(staging, ignore_errors=True)
    except OSError as exc:
        raise InputError(
            folder, f"could not copy the captures in ({exc})", "check space and rights"
        ) from exc
    added = subprocess.run(
        [sys.executable, "-m", "dvc", "add", "-q", str(folder.relative_to(root))],
        cwd=root,
        capture_output=True,
        text=True,
    )
    if added.returncode != 0:
        shutil.rmtree(folder)
        said = (added.stderr or added.stdout).strip().splitlines()
        raise InputError(
            folder,
            f"dvc add failed ({said[-1] if said else f'exit {added.returncode}'})",
            "run it from the repository root (a git and DVC repository)",
        )
    entry = {"capture": capture} if scan_dpi is None else {"capture": capture, "scan_dpi": scan_dpi}
    add_entry(params_file, "sessions", name, entry)
    return folder


INK_PATTERN_VALUES = {
    "mask": {"closing_mm": 0.1, "max_hole_mm2": 0.3, "min_half_width_mm": 0.3},
    "vectorize": {"region_closing_px": 0, "curl_radius": 8},
}
"""A decorative library's own ``mask:`` and ``vectorize:`` values (params.yaml): ink
patterns have crisp edges, no bristle gaps to close or pores to fill, lines thinner than
a brush stroke, and spirals and curls at their ends that the spine stops short of
(docs/stages/mask.md, docs/stages/vectorize.md)."""


def add_library(name: str, entry: dict, root: Path = Path(".")) -> Path:
    """Name a stroke library built from a session in params.yaml; make its annotation
    folder. ``entry``: ``session``, ``captures`` (file-name prefix), ``matte``, ``kind``,
    ``version``, ``sdf``.

    Returns
    -------
    The library's annotation folder.

    Raises
    ------
    InputError
        A bad or used name, an unknown session, or no capture of it with that prefix.
    """
    _check_name(name, "library")
    params_file = root / "params.yaml"
    params = _read(params_file)
    if any(name in (params.get(section) or {}) for section in LIBRARY_SECTIONS):
        raise InputError(name, "this library name is used already", "choose another name")
    session = entry["session"]
    if session not in (params.get("sessions") or {}):
        raise InputError(
            session, "no such session in params.yaml", "add it first: pipeline session add"
        )
    folder = root / "raw" / session
    # A session a stage generates (raw/sample) has no folder before dvc repro.
    if folder.is_dir() and not any(
        p.name.startswith(entry["captures"]) for p in capture_files([folder])
    ):
        raise InputError(
            folder,
            f"no capture's name starts with {entry['captures']!r}",
            "give --captures the start of the file names the library is built from",
        )
    annotations = root / "raw" / "annotations" / name
    annotations.mkdir(parents=True, exist_ok=True)
    (annotations / ".gitkeep").touch()
    add_entry(params_file, "libraries", name, entry)
    return annotations

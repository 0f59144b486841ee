"""Stage parameters from ``params.yaml`` (the one place tunables live; DVC tracks them)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from pipeline.errors import InputError

DEFAULT_PARAMS_FILE = Path(__file__).resolve().parent.parent / "params.yaml"


def load_params(section: str, path: Path | None = None) -> dict[str, Any]:
    """The ``section`` of ``params.yaml`` (``./params.yaml`` if present, else the repo's)."""
    candidates = [path] if path else [Path("params.yaml"), DEFAULT_PARAMS_FILE]
    for candidate in candidates:
        if candidate is not None and candidate.is_file():
            with open(candidate) as handle:
                params = yaml.safe_load(handle) or {}
            if section not in params:
                raise KeyError(f"{candidate}: no '{section}' section; add it (see README)")
            return dict(params[section])
    raise FileNotFoundError("params.yaml not found; run from the repository root")


def library_params(section: str, library: str | None, path: Path | None = None) -> dict[str, Any]:
    """The ``section`` of ``params.yaml`` with a library's own values for it on top.

    A ``libraries:`` entry may carry a mapping named like the section (``mask:``,
    ``vectorize:``) with the keys it sets differently, e.g. thin ink lines of a decorative
    library: ``mask: {min_half_width_mm: 0.3}``. Only keys the section has are allowed.

    Raises
    ------
    InputError
        No such library, an override that is not a mapping, or one of a key the section
        does not have.
    """
    params = load_params(section, path)
    if library is None:
        return params
    libraries = load_params("libraries", path)
    if library not in libraries:
        raise InputError(
            "params.yaml", f"no library {library!r} under libraries:", "add it or fix the name"
        )
    own = dict(libraries[library] or {}).get(section) or {}
    if not isinstance(own, dict):
        raise InputError(
            "params.yaml", f"libraries.{library}.{section} is not a mapping", "give key: value"
        )
    unknown = sorted(set(own) - set(params))
    if unknown:
        raise InputError(
            "params.yaml",
            f"libraries.{library}.{section} sets {', '.join(unknown)}, which the {section} "
            "section does not have",
            f"use keys of {section}: ({', '.join(sorted(params))})",
        )
    return {**params, **own}

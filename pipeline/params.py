"""Stage parameters from ``params.yaml`` (the one place tunables live; DVC tracks them)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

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

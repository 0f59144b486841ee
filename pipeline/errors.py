"""Exceptions a user can act on: each names the file, what is wrong and what to do."""

from __future__ import annotations

import json
from pathlib import Path


class InputError(Exception):
    """Bad input for a stage: the message names the file and the fix (docs/architecture.md §0,
    bad input)."""

    def __init__(self, path: Path | str, problem: str, fix: str) -> None:
        self.path = str(path)
        self.problem = problem
        self.fix = fix
        super().__init__(f"{self.path}: {problem}; {fix}")


class UnreadableCaptureError(InputError):
    """The file is empty, truncated or not an image/RAW format we can read."""


class FiducialError(InputError):
    """Some sheet markers were found, but too few (or inconsistent ones) to rectify."""


class ExposureError(InputError):
    """The capture holds no usable signal (all black, or clipped everywhere)."""


class ContentError(InputError):
    """What is wrong inside a capture, found by code that is handed pixels, not a file (a
    smear pair without overlap, photos that do not register). The stage catches it and
    raises its own error naming the file and the fix; ``str()`` is the problem alone."""

    def __init__(self, problem: str) -> None:
        super().__init__("", problem, "")

    def __str__(self) -> str:
        return self.problem


def read_json(path: Path, fix: str) -> dict:
    """A stage's JSON record, or an :class:`InputError` naming it (missing or unreadable)
    with ``fix``."""
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise InputError(path, "missing", fix) from None
    except (OSError, ValueError) as exc:
        raise InputError(path, f"unreadable ({type(exc).__name__})", fix) from None

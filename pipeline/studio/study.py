"""Real or synthetic? The perceptual study of §2.7.2 and §3.8 (Tables 2.1, 3.1), for any
stroke library.

A trial shows an exemplar of the library beside a stroke painted along the same spine with
the same thickness by one of two conditions — ``ours`` (the runtime, the exemplar itself
held out of the library) or ``naive`` (the library's longest other exemplar stretched
along the spine, §3.8's baseline) — in random order; the observer picks the one they take
for real. Both pictures are drawn the same way: black ink on white paper, the real one
from the exemplar's own lightness and coverage, the synthesised one composited by the
runtime's canvas at the exemplar's size.

Answers are kept in ``<study>/<library>.json`` (written whole, atomically, under the
folder's lock): per answer the exemplar, condition, which side was real, the pick and
the release (version, manifest sha256). :func:`study_report` gives the share of correct
picks per library and condition with a Clopper–Pearson 95 % interval: 50 % means the
observers cannot tell.
"""

from __future__ import annotations

import json
import secrets
import threading
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.atomic import dumps_json, folder_lock, write_bytes_atomic
from pipeline.library.reader import Library
from pipeline.png import png_bytes
from pipeline.runtime.brush import STROKE_KINDS
from pipeline.runtime.canvas import Canvas
from pipeline.runtime.colour import Lab_to_srgb
from pipeline.runtime.deco import open_brush

CONDITIONS = ("ours", "naive")
SIDES = ("left", "right")
MAX_TRIALS = 512
"""Trials shown and not yet answered that the server keeps (the oldest are dropped)."""
MAX_ANSWERS = 100_000


class StudyError(ValueError):
    """A request the study cannot serve (unknown trial, a second answer, a bad pick)."""


@dataclass(frozen=True)
class Trial:
    id: str
    library: Library
    exemplar: str
    condition: str
    real: str
    pictures: dict[str, bytes]


def _grey_png(lightness: np.ndarray) -> bytes:
    """Paper-relative lightness (L*/100, 1 = paper) as an sRGB grey PNG, converted as the
    canvas converts (:meth:`Canvas.srgb8`)."""
    L = np.clip(lightness, 0.0, 1.0) * 100.0
    lab = np.stack([L, np.zeros_like(L), np.zeros_like(L)], axis=-1)
    return png_bytes(np.round(Lab_to_srgb(lab) * 255).astype(np.uint8))


def real_picture(library: Library, exemplar_id: str) -> bytes:
    """The exemplar as captured: its lightness where it has paint, paper elsewhere."""
    e = library.exemplar(exemplar_id)
    alpha, lightness = e.alpha, e.lightness
    return _grey_png(np.where(alpha > 0.02, lightness, 1.0))


def synthetic_picture(library: Library, exemplar_id: str, condition: str) -> bytes:
    """A stroke along the exemplar's spine with its thickness, by ``condition``, painted
    from the library without that exemplar, at the exemplar's size."""
    e = library.exemplar(exemplar_id)
    samples = e.samples
    width = float(samples.thickness.max())
    brush = open_brush(library, exclude=(exemplar_id,))
    stroke = brush.stroke(
        samples.x,
        np.clip(samples.thickness / width, 0.0, 1.0),
        width,
        "#000000",
        naive=condition == "naive",
    )
    h, w = e.alpha.shape
    canvas = Canvas(w, h, "#ffffff")
    canvas.paint(stroke)
    return png_bytes(canvas.srgb8())


class Study:
    """Trials of the libraries a studio serves, and their answers under ``folder``."""

    def __init__(self, folder: Path, seed: int | None = None) -> None:
        self.folder = Path(folder)
        self._trials: OrderedDict[str, Trial] = OrderedDict()
        self._lock = threading.Lock()
        self._rng = np.random.default_rng(seed)

    def trial(self, library: Library) -> Trial:
        """A new trial of ``library`` (its pictures made now)."""
        if library.kind not in STROKE_KINDS or len(library.exemplars) < 2:
            raise StudyError(f"{library.name}: a study needs a stroke library of 2+ exemplars")
        with self._lock:
            exemplar = library.exemplars[int(self._rng.integers(len(library.exemplars)))].id
            condition = CONDITIONS[int(self._rng.integers(2))]
            real = SIDES[int(self._rng.integers(2))]
        made = synthetic_picture(library, exemplar, condition)
        shown = real_picture(library, exemplar)
        other = SIDES[1 - SIDES.index(real)]
        trial = Trial(
            secrets.token_hex(12), library, exemplar, condition, real, {real: shown, other: made}
        )
        with self._lock:
            self._trials[trial.id] = trial
            while len(self._trials) > MAX_TRIALS:
                self._trials.popitem(last=False)
        return trial

    def picture(self, trial_id: str, side: str) -> bytes:
        with self._lock:
            trial = self._trials.get(trial_id)
        if trial is None or side not in SIDES:
            raise StudyError("no such trial picture")
        return trial.pictures[side]

    def answer(self, trial_id: str, pick: object, observer: object) -> dict:
        """Record the observer's pick of the real picture; the trial is then closed."""
        if pick not in SIDES:
            raise StudyError(f"pick must be one of {', '.join(SIDES)}")
        if not isinstance(observer, str) or not 1 <= len(observer) <= 64:
            raise StudyError("observer must be a name of 1-64 characters")
        with self._lock:
            trial = self._trials.pop(trial_id, None)
        if trial is None:
            raise StudyError("no open trial of that id (answered already, or too old)")
        library = trial.library
        record = {
            "trial": trial.id,
            "exemplar": trial.exemplar,
            "condition": trial.condition,
            "real": trial.real,
            "pick": pick,
            "correct": pick == trial.real,
            "observer": observer,
            "version": library.version,
            "manifest_sha256": library.manifest["manifest_sha256"],
        }
        self.folder.mkdir(parents=True, exist_ok=True)
        path = self.folder / f"{library.name}.json"
        with folder_lock(self.folder):
            answers = read_answers(path)
            if len(answers) >= MAX_ANSWERS:
                raise StudyError(f"{path} holds {MAX_ANSWERS} answers; start a new study folder")
            answers.append(record)
            document = {"schema": 1, "library": library.name, "answers": answers}
            write_bytes_atomic(path, dumps_json(document).encode())
        return record


def read_answers(path: Path) -> list[dict]:
    """The answers of one study file ([] when there is none).

    Raises
    ------
    StudyError
        A file that is not a study file (the message names it).
    """
    if not path.is_file():
        return []
    try:
        document = json.loads(path.read_bytes())
        answers = document["answers"]
        assert document.get("schema") == 1 and isinstance(answers, list)
        for a in answers:
            assert a["condition"] in CONDITIONS and isinstance(a["correct"], bool)
    except (ValueError, KeyError, TypeError, AssertionError, RecursionError):
        raise StudyError(f"{path}: not a study file; move it away or restore it") from None
    return answers


def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """The exact binomial interval of a share ``k / n``.

    >>> [round(v, 3) for v in clopper_pearson(5, 10)]
    [0.187, 0.813]
    >>> [round(v, 3) for v in clopper_pearson(0, 10)]
    [0.0, 0.308]
    """
    from scipy.stats import beta

    alpha = 1.0 - level
    lo = 0.0 if k == 0 else float(beta.ppf(alpha / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1 - alpha / 2, k + 1, n - k))
    return lo, hi


def study_report(folder: Path) -> list[dict]:
    """Per library and condition: answers, correct picks, their share and 95 % interval."""
    rows = []
    for path in sorted(Path(folder).glob("*.json")):
        answers = read_answers(path)
        for condition in CONDITIONS:
            picked = [a["correct"] for a in answers if a["condition"] == condition]
            if not picked:
                continue
            k, n = sum(picked), len(picked)
            lo, hi = clopper_pearson(k, n)
            rows.append(
                {
                    "library": path.stem,
                    "condition": condition,
                    "answers": n,
                    "correct": k,
                    "share": k / n,
                    "ci95": [lo, hi],
                    "observers": len({a["observer"] for a in answers}),
                }
            )
    return rows

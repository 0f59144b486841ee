"""The thin synthesis runtime: paint new strokes from released libraries (docs/architecture.md §10).

What a painting app embeds. It imports the library reader, numpy and scipy (and PyMaxflow
for DecoBrush's graph cuts, :mod:`pipeline.runtime.deco`) — no OpenCV,
rawpy, OpenImageIO, pycolmap, scikit-image or DVC (a test checks it); pigment models are
evaluated by :class:`pipeline.pigment.prediction.PigmentModel`, which is numpy and scipy too.

>>> from pipeline.library import load
>>> from pipeline.runtime import Brush, Canvas
>>> brush = Brush(load("processed/libraries/dry_brush/0.2.8"))  # doctest: +SKIP
>>> canvas = Canvas(800, 600)  # doctest: +SKIP
>>> stroke = brush.stroke([[100, 300], [400, 250], [700, 320]], color="#b02020")  # doctest: +SKIP
>>> canvas.paint(stroke)  # doctest: +SKIP
"""

import importlib

EXPORTS = {
    "Brush": "pipeline.runtime.brush",
    "Stroke": "pipeline.runtime.brush",
    "Canvas": "pipeline.runtime.canvas",
    "DecoBrush": "pipeline.runtime.deco",
    "Pigment": "pipeline.runtime.canvas",
    "Interaction": "pipeline.runtime.interaction",
    "MatchingWeights": "pipeline.runtime.matching",
}
"""Public name → its module, imported on first use: ``python -m pipeline render --help``
(or any other command's) does not pay for scipy."""

__all__ = sorted(EXPORTS)


def __getattr__(name: str):
    if name not in EXPORTS:
        raise AttributeError(f"module 'pipeline.runtime' has no attribute {name!r}")
    return getattr(importlib.import_module(EXPORTS[name]), name)

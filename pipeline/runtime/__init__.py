"""The thin synthesis runtime: paint new strokes from released libraries (docs/architecture.md §10).

What a painting app embeds. It imports the library reader, numpy and scipy — no OpenCV,
rawpy, OpenImageIO, pycolmap, scikit-image or DVC (a test checks it); pigment models are
evaluated by :class:`pipeline.pigment.prediction.PigmentModel`, which is numpy and scipy too.

>>> from pipeline.library import load
>>> from pipeline.runtime import Brush, Canvas
>>> brush = Brush(load("processed/libraries/dry_brush/0.2.1"))  # doctest: +SKIP
>>> canvas = Canvas(800, 600)  # doctest: +SKIP
>>> stroke = brush.stroke([[100, 300], [400, 250], [700, 320]], color="#b02020")  # doctest: +SKIP
>>> canvas.paint(stroke)  # doctest: +SKIP
"""

from pipeline.runtime.brush import Brush, Stroke
from pipeline.runtime.canvas import Canvas, Pigment
from pipeline.runtime.interaction import Interaction
from pipeline.runtime.matching import MatchingWeights

__all__ = ["Brush", "Canvas", "Interaction", "MatchingWeights", "Pigment", "Stroke"]

"""A tilted tool's wider mark: the stroke's outline from pressure and tilt (§2.1).

RealBrush and DecoBrush take the query's outline from its pressure alone; the dissertation
notes that the whole hand pose can shape it (§2.1: "more complex procedures can be designed
to utilize all four dimensions of the hand-pose to determine a more accurate stroke
shape"). A pencil or a charcoal stick laid on its side touches the paper with an ellipse
stretched along the direction it leans by ``1 / sin(altitude)``; the mark it draws is as
wide as that ellipse is across the motion. Tilt is given as Pointer Events give it
(``tiltX``, ``tiltY`` in degrees: towards +x, the right, and +y, down the screen), by a pen
or by a pen library's synthesised pose (HelpingHand, §2.5).
"""

from __future__ import annotations

import numpy as np

MAX_ELONGATION = 3.0
"""The longest the contact patch grows (an altitude of ≈ 19.5°): flatter, a tool slides on
its side and its mark widens no more."""


def tilt_widening(points: np.ndarray, tilt_x: np.ndarray, tilt_y: np.ndarray) -> np.ndarray:
    """Per point, the width of a tilted tool's mark across the motion ÷ an upright one's.

    ``sqrt(1 + (e² − 1) (n · b)²)``: ``e = min(1 / sin(altitude), MAX_ELONGATION)``, ``b``
    the unit direction the tool leans towards on the paper, ``n`` the unit normal of the
    path there. 1 where the tool stands upright or leans along the motion; ``e`` where it
    leans across it.

    >>> line = np.array([[0.0, 0.0], [50.0, 0.0], [100.0, 0.0]])
    >>> tilt_widening(line, np.zeros(3), np.full(3, 60.0)).round(3).tolist()  # leans down
    [2.0, 2.0, 2.0]
    >>> tilt_widening(line, np.full(3, 60.0), np.zeros(3)).round(3).tolist()  # leans ahead
    [1.0, 1.0, 1.0]
    >>> tilt_widening(line, np.zeros(3), np.zeros(3)).tolist()
    [1.0, 1.0, 1.0]
    """
    p = np.asarray(points, np.float64)
    tangent = np.gradient(p, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    lean = np.stack([np.tan(np.radians(tilt_x)), np.tan(np.radians(tilt_y))], axis=1)
    # A tilt of ±90° (the pen flat on the tablet) has a tangent of ~1e16: clip it.
    lean = np.clip(lean, -1e6, 1e6)
    spread = np.linalg.norm(lean, axis=1)
    sin_altitude = 1.0 / np.sqrt(1.0 + spread**2)
    elongation = np.minimum(1.0 / sin_altitude, MAX_ELONGATION)
    across = np.einsum("ij,ij->i", normal, lean) / np.maximum(spread, 1e-12)
    return np.sqrt(1.0 + (elongation**2 - 1.0) * across**2)

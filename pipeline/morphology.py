"""Binary morphology shared by the build side and the runtime (numpy and scipy only)."""

from __future__ import annotations

import numpy as np
from scipy import ndimage


def fill_holes(mask: np.ndarray) -> np.ndarray:
    """``mask`` with every hole filled: the same pixels as ``ndimage.binary_fill_holes``.

    A hole is a component of the background (4-connected, scipy's default structure) that
    does not touch the image's edge. Labelling the background once takes half the time of
    scipy's dilation from the edge until nothing changes (0.11 against 0.24 s on a 6 MP
    mask).
    """
    mask = np.asarray(mask, bool)
    if mask.size == 0:
        return mask.copy()
    background, count = ndimage.label(~mask)
    outside = np.zeros(count + 1, bool)
    outside[0] = True  # the mask itself
    for edge in (background[0], background[-1], background[:, 0], background[:, -1]):
        outside[edge] = True
    return ~outside[background] | mask

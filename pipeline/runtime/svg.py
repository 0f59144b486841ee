"""Strokes as SVG: the zero level set of a stroke's signed distance traced to closed paths.

What a designer imports into Illustrator or Inkscape (§4.5: DecoBrush's results are
vectorised at the end). Marching squares on the pixel centres, linear interpolation along
the cell edges, saddles decided by the cell's mean; the paths are filled even-odd, so the
inside of a ring or a curl stays open. numpy only.
"""

from __future__ import annotations

import numpy as np

# Per case (bit 0 top-left, 1 top-right, 2 bottom-right, 3 bottom-left inside): the
# pairs of cell edges (0 top, 1 right, 2 bottom, 3 left) a contour crosses.
_CASES = {
    1: ((3, 0),),
    2: ((0, 1),),
    3: ((3, 1),),
    4: ((1, 2),),
    6: ((0, 2),),
    7: ((3, 2),),
    8: ((2, 3),),
    9: ((2, 0),),
    11: ((2, 1),),
    12: ((1, 3),),
    13: ((1, 0),),
    14: ((0, 3),),
}
_SADDLES = {5: (((3, 0), (1, 2)), ((1, 0), (3, 2))), 10: (((0, 1), (2, 3)), ((2, 1), (0, 3)))}
"""Saddle case → (pairs when the centre is outside, pairs when it is inside)."""


def level_set(field: np.ndarray) -> list[np.ndarray]:
    """Closed polylines ``(k, 2)`` (x, y px, pixel centres at integers) where ``field``
    crosses zero; negative is inside. The field is padded outside, so every path closes.
    """
    f = np.pad(np.asarray(field, np.float64), 1, constant_values=1.0)
    f = np.where(f == 0, 1e-9, f)
    inside = f < 0
    tl, tr = inside[:-1, :-1], inside[:-1, 1:]
    br, bl = inside[1:, 1:], inside[1:, :-1]
    case = tl * 1 + tr * 2 + br * 4 + bl * 8
    centre = 0.25 * (f[:-1, :-1] + f[:-1, 1:] + f[1:, 1:] + f[1:, :-1])

    def point(i: int, j: int, edge: int) -> tuple[tuple[int, int, int], tuple[float, float]]:
        # An edge's key is shared by the two cells that meet on it.
        if edge == 0:
            a, b, key = f[i, j], f[i, j + 1], (0, i, j)
            return key, (j + a / (a - b), i)
        if edge == 2:
            a, b, key = f[i + 1, j], f[i + 1, j + 1], (0, i + 1, j)
            return key, (j + a / (a - b), i + 1)
        if edge == 3:
            a, b, key = f[i, j], f[i + 1, j], (1, i, j)
            return key, (j, i + a / (a - b))
        a, b, key = f[i, j + 1], f[i + 1, j + 1], (1, i, j + 1)
        return key, (j + 1, i + a / (a - b))

    links: dict[tuple, list[tuple]] = {}
    where: dict[tuple, tuple[float, float]] = {}
    rows, cols = np.nonzero((case != 0) & (case != 15))
    for i, j in zip(rows.tolist(), cols.tolist(), strict=True):
        c = int(case[i, j])
        pairs = _SADDLES[c][int(centre[i, j] < 0)] if c in _SADDLES else _CASES[c]
        for e0, e1 in pairs:
            k0, p0 = point(i, j, e0)
            k1, p1 = point(i, j, e1)
            where[k0], where[k1] = p0, p1
            links.setdefault(k0, []).append(k1)
            links.setdefault(k1, []).append(k0)
    paths, seen = [], set()
    for start in links:
        if start in seen:
            continue
        path, previous, current = [start], None, start
        seen.add(start)
        while True:
            step = [k for k in links[current] if k != previous and k not in seen]
            if not step:
                break
            previous, current = current, step[0]
            seen.add(current)
            path.append(current)
        if len(path) >= 3:
            paths.append(np.array([where[k] for k in path]) - 1.0)
    return paths


def path_data(paths: list[np.ndarray], origin: tuple[float, float] = (0.0, 0.0)) -> str:
    """SVG path data of closed polylines moved by ``origin`` (x, y), 2 decimals."""
    parts = []
    for p in paths:
        q = p + np.asarray(origin, np.float64)
        points = " ".join(f"{x:.2f},{y:.2f}" for x, y in q)
        parts.append(f"M{points}Z")
    return " ".join(parts)


def svg_document(layers: list[tuple[str, str, float]], width: int, height: int, paper: str) -> str:
    """An SVG of ``width × height`` px on ``paper`` (``#rrggbb``): one filled path per
    ``(path data, #rrggbb, opacity)`` layer, even-odd, in order."""
    body = "\n".join(
        f'  <path d="{d}" fill="{colour}"{_opacity(alpha)} fill-rule="evenodd"/>'
        for d, colour, alpha in layers
        if d
    )
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
        f'viewBox="0 0 {width} {height}">\n'
        f'  <rect width="{width}" height="{height}" fill="{paper}"/>\n{body}\n</svg>\n'
    )


def _opacity(alpha: float) -> str:
    """The ``fill-opacity`` attribute of a translucent layer; nothing for an opaque one."""
    return "" if alpha >= 1.0 else f' fill-opacity="{alpha:.4g}"'

"""HelpingHand: an artist's pose and trajectory for any input stroke (dissertation §2.5–§2.6).

``Hand(pen_library).pose(points)`` gives pressure, tilt and rotation per input point;
``Hand(pen_library).stylize(points)`` a new trajectory in the artist's hand that keeps the
input's shape; ``Hand(...).draw(points)`` both, pose synthesised on the stylised
trajectory (the two-pass mode of §2.6.2).

1. The query is resampled uniformly in arc length at the library's spacing and given the
   library's features (§2.5.1: filtered velocities or split shape contexts, with the end
   features ``x⁻, x⁺``).
2. Library samples are selected by one of §2.5.2's three methods: ``closest`` (the nearest
   neighbour), ``average`` (the k nearest weighted by 1 / distance) or ``optimal`` (the
   dynamic programme of :mod:`pipeline.runtime.matching` with the feature, short-segment
   (C_l = 3, L_min = 12), end-point (C_e = 3) and transition penalties: one repeat or skip
   at C_r = C_s = 3, a jump C_t = 50 plus C_p = 10 times the pose difference — or, for a
   trajectory, ``C_p (1 − v'_a · v'_b)`` of the two samples' unit velocities (4b)).
3. Post-processing (§2.6.1): the optimal sequence's attributes are cross-faded over up to 6
   samples on either side of every jump, taken from both library strokes that abut it; a
   synthesised trajectory is the least-squares curve whose velocities follow the selected
   ones while anchor points (near the ends, turns sharper than 60°, the vertices of a
   polyline fit between them) stay on the query (C_a = 0.25) with the synthesised
   curvature around them (C_k = 2, ε = 2).

Pose is in the library's convention: pressure 0–1, tilt_x and tilt_y (degrees, Pointer
Events' tiltX/tiltY), rotation (degrees, unwrapped).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from itertools import pairwise

import numpy as np
from scipy import sparse
from scipy.sparse.linalg import spsolve

from pipeline.geometry import arc_length
from pipeline.library.pen_features import FEATURES, pen_features, resample
from pipeline.library.reader import PEN_ATTRIBUTES, Library, LibraryError, PenStrokes
from pipeline.runtime.matching import MatchingWeights, index_of, optimal_sequence

METHODS = ("closest", "average", "optimal")
POSE_UNITS = np.array([1.0, 90.0, 90.0, 180.0])
"""What one unit of pose difference is per attribute in the jump cost: the whole pressure
range, 90° of tilt, 180° of rotation."""


@dataclass(frozen=True)
class HandWeights:
    """§2.5.2 and §2.6.1's constants."""

    C_l: float = 3.0
    L_min: int = 12
    C_e: float = 30.0
    """Per sample between a query end's pick and its stroke's end. The dissertation's 3
    lets an optimal sequence end mid-stroke at full pressure (a pen lifts at 0.05–0.1):
    ours weighs feature distances tenfold (``feature_weight``), so ends weigh tenfold too."""
    C_r: float = 3.0
    C_s: float = 3.0
    C_t: float = 50.0
    C_p: float = 10.0
    feature_weight: float = 10.0
    """e_f per unit of feature distance: at 1 the flat penalties (C_t = 50 per jump) hold
    runs whose shape has drifted off the query's (measured in docs/pen.md)."""
    k: int = 24
    beam: int = 12
    average_k: int = 8
    search_dims: int = 8
    """Principal components the k-nearest search runs in (approximate k-NN, §2.5.2)."""
    blend: int = 6
    C_a: float = 0.25
    C_k: float = 2.0
    epsilon: int = 2
    end_anchor: int = 3
    """Samples in from either end where the end anchors sit."""
    angle_deg: float = 60.0
    angle_window: int = 3
    anchor_tolerance: float = 1.0
    anchor_rounds: int = 8
    polyline_cost: float = 8.0
    """Cost of one more polyline vertex, in squared sample spacings of deviation."""

    def matching(self) -> MatchingWeights:
        return MatchingWeights(
            C_l=self.C_l,
            L_min=self.L_min,
            C_e=self.C_e,
            C_r=self.C_r,
            C_s=self.C_s,
            C_t=self.C_t,
            curvature=0.0,
            k=self.k,
            beam=self.beam,
            spread=False,
        )


DEFAULT_HAND = HandWeights()


@dataclass(frozen=True)
class Pose:
    """Pose per point: pressure 0–1, tilt_x, tilt_y and rotation in degrees."""

    pressure: np.ndarray
    tilt_x: np.ndarray
    tilt_y: np.ndarray
    rotation: np.ndarray

    def array(self) -> np.ndarray:
        """``(n, 4)`` in :data:`PEN_ATTRIBUTES` order."""
        return np.stack([self.pressure, self.tilt_x, self.tilt_y, self.rotation], axis=1)

    @classmethod
    def of(cls, values: np.ndarray) -> Pose:
        return cls(*(np.ascontiguousarray(values[:, c]) for c in range(len(PEN_ATTRIBUTES))))


def _check_points(points, scale: float) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2:
        raise ValueError("points must be an (n ≥ 2, 2) array of x, y")
    if not np.all(np.isfinite(p)):
        raise ValueError("points must be finite numbers")
    if not np.isfinite(scale) or scale <= 0:
        raise ValueError(f"scale must be a positive number, not {scale!r}")
    if arc_length(p)[-1] <= 0:
        raise ValueError("a stroke must move: all its points coincide")
    return p * scale


class Hand:
    """A pen library ready to synthesise pose and trajectory (§2.5, §2.6).

    Parameters
    ----------
    library
        A verified library of kind ``pen``, or the :class:`PenStrokes` of one.
    features
        ``velocity`` (filtered velocities, the default) or ``shape_context`` (§2.5.1).
    weights
        :class:`HandWeights`.
    """

    def __init__(
        self,
        library: Library | PenStrokes,
        features: str = "velocity",
        weights: HandWeights = DEFAULT_HAND,
    ):
        if features not in FEATURES:
            raise ValueError(f"features must be one of {', '.join(FEATURES)}")
        if isinstance(library, PenStrokes):
            strokes = library
        elif library.kind != "pen":
            raise LibraryError(
                library.path,
                f"a {library.kind!r} library holds no pen strokes",
                "give a Hand a library of kind pen (python -m pipeline release --kind pen)",
            )
        else:
            strokes = library.pen_strokes()
        if features not in strokes.features:
            raise ValueError(f"the library holds no {features} features (re-release it)")
        self.design, self.weights, self.strokes = features, weights, strokes
        self.spacing = strokes.spacing
        self.pose_values = strokes.pose
        bounds = list(pairwise(strokes.offsets))
        F = strokes.features[features] * weights.feature_weight
        velocity = np.diff(strokes.positions, axis=0, prepend=strokes.positions[:1])
        for a, _ in bounds:
            velocity[a] = velocity[a + 1]
        self.velocity = velocity
        unit = velocity / np.maximum(np.linalg.norm(velocity, axis=1, keepdims=True), 1e-12)
        parts = [F[a:b] for a, b in bounds]
        self.pose_index = index_of(
            parts,
            [weights.C_p * strokes.pose[a:b] / POSE_UNITS for a, b in bounds],
            search_dims=weights.search_dims,
        )
        self.trajectory_index = index_of(
            parts,
            [np.sqrt(weights.C_p / 2) * unit[a:b] for a, b in bounds],
            "sqeuclidean",
            weights.search_dims,
        )

    def _query(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        positions, at = resample(points, self.spacing)
        return positions, at, self.features(positions)

    def features(self, positions: np.ndarray) -> np.ndarray:
        """The matching features of a stroke resampled at the library's spacing."""
        return pen_features(positions, self.spacing, self.design) * self.weights.feature_weight

    def _select(self, F: np.ndarray, values: np.ndarray, index, method: str) -> np.ndarray:
        """Per query sample, the attributes ``values`` (per library sample) selected."""
        if method == "closest":
            return values[index.nearest(F, 1)[1][:, 0]]
        if method == "average":
            d, near = index.nearest(F, self.weights.average_k)
            w = 1.0 / np.maximum(d, 1e-6)
            w /= w.sum(axis=1, keepdims=True)
            return np.einsum("nk,nkd->nd", w, values[near])
        if method == "optimal":
            match = optimal_sequence(index, F, np.zeros(len(F)), self.weights.matching())
            return self._blend(values, index, match.flat, match.segments)
        raise ValueError(f"method must be one of {', '.join(METHODS)}, not {method!r}")

    def _blend(self, values, index, flat: np.ndarray, segments) -> np.ndarray:
        """Attributes of the picks, cross-faded over ``blend`` samples each side of every
        jump between both library strokes that abut it (§2.6.1)."""
        out = values[flat].copy()
        n, B = len(flat), self.weights.blend
        sample, length = index.sample, index.length

        def along(anchor: int, offset: int) -> int | None:
            """The library sample ``offset`` samples from ``anchor`` on its stroke."""
            s = sample[anchor] + offset
            return anchor + offset if 0 <= s < length[anchor] else None

        for first, _ in segments[1:]:
            last_a, first_b = int(flat[first - 1]), int(flat[first])
            for q in range(max(first - B, 0), min(first + B, n)):
                if q < first:
                    a, b = int(flat[q]), along(first_b, q - first)
                else:
                    a, b = along(last_a, q - first + 1), int(flat[q])
                if a is None or b is None:
                    continue
                w = (q - first + B + 0.5) / (2 * B)
                out[q] = (1 - w) * values[a] + w * values[b]
        return out

    def pose(self, points, method: str = "optimal", scale: float = 1.0) -> Pose:
        """Pressure, tilt and rotation at each of ``points`` (§2.5).

        Parameters
        ----------
        points
            ``(n, 2)`` the stroke's path, px.
        method
            ``closest``, ``average`` or ``optimal`` (§2.5.2).
        scale
            Library px per query px (the query is matched at the artist's size).
        """
        p = _check_points(points, scale)
        _, at, F = self._query(p)
        values = self._select(F, self.pose_values, self.pose_index, method)
        s = arc_length(p)
        return Pose.of(np.stack([np.interp(s, at, values[:, c]) for c in range(4)], axis=1))

    def pressure(self, points) -> np.ndarray:
        """The artist's pressure at each of ``points`` (optimal sequence), within 0–1: what
        a brush is given for a stroke drawn without pressure."""
        return np.clip(self.pose(points).pressure, 0.0, 1.0)

    def sample_pose(self, positions: np.ndarray, method: str = "optimal") -> np.ndarray:
        """``(m, 4)`` pose of a stroke already resampled at the library's spacing."""
        return self._select(self.features(positions), self.pose_values, self.pose_index, method)

    def stylize(self, points, scale: float = 1.0) -> np.ndarray:
        """A trajectory in the artist's hand following ``points`` (§2.6.1), sampled at the
        library's spacing, in the input's px."""
        p = _check_points(points, scale)
        positions, _, F = self._query(p)
        if len(positions) < 3:
            return positions / scale
        match = optimal_sequence(
            self.trajectory_index, F, np.zeros(len(F)), self.weights.matching()
        )
        v = self._blend(self.velocity, self.trajectory_index, match.flat, match.segments)
        anchors = anchor_points(positions, self.weights, self.spacing)
        return shape_optimise(positions, v, anchors, self.weights) / scale

    def draw(self, points, method: str = "optimal", scale: float = 1.0):
        """Trajectory, then pose on it (§2.6.2): ``(trajectory, Pose)``."""
        trajectory = self.stylize(points, scale)
        return trajectory, self.pose(trajectory, method, scale)

    def with_weights(self, **changes) -> Hand:
        """The same hand with other constants (the indexes are rebuilt)."""
        return Hand(self.strokes, self.design, replace(self.weights, **changes))


def anchor_points(positions: np.ndarray, w: HandWeights, spacing: float) -> np.ndarray:
    """Sorted indices of the anchors (§2.6.1): ``end_anchor`` samples from either end,
    local maxima of the turning angle above ``angle_deg``, and the vertices of an optimal
    polyline between successive ones."""
    m = len(positions)
    ends = sorted({min(w.end_anchor, m - 1), max(m - 1 - w.end_anchor, 0)})
    h = w.angle_window
    angles = np.zeros(m)
    if m > 2 * h:
        a = positions[h:-h] - positions[: -2 * h]
        b = positions[2 * h :] - positions[h:-h]
        cos = (a * b).sum(1) / np.maximum(
            np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-12
        )
        angles[h:-h] = np.rad2deg(np.arccos(np.clip(cos, -1, 1)))
    peak = (angles >= w.angle_deg) & (angles >= np.roll(angles, 1)) & (angles > np.roll(angles, -1))
    corners = [int(i) for i in np.flatnonzero(peak) if ends[0] < i < ends[-1]]
    keys = sorted({0, m - 1, *ends, *corners})
    vertices: list[int] = []
    for a, b in pairwise(keys):
        inner = polyline_vertices(positions[a : b + 1], w.polyline_cost * spacing**2)[1:-1]
        vertices.extend(int(v) + a for v in inner)
    return np.array(sorted({*ends, *corners, *vertices}), np.int64)


def polyline_vertices(points: np.ndarray, vertex_cost: float) -> np.ndarray:
    """Indices of the polyline through ``points`` (first and last kept) minimising the
    summed squared distance of the points from its segments plus ``vertex_cost`` per
    segment — a dynamic programme over all chords (after McCrae and Singh), each chord's
    error from prefix sums in O(1)."""
    m = len(points)
    if m <= 2:
        return np.arange(m)
    x, y = points[:, 0], points[:, 1]
    sums = [np.concatenate([[0.0], np.cumsum(v)]) for v in (x, y, x * x, y * y, x * y)]

    def chord_error(a: int, b: np.ndarray) -> np.ndarray:
        """Σ over points a..b of the squared distance to the line through a and b."""
        count = (b - a + 1).astype(np.float64)
        Sx, Sy, Sxx, Syy, Sxy = (s[b + 1] - s[a] for s in sums)
        d = points[b] - points[a]
        norm = np.maximum(np.linalg.norm(d, axis=1), 1e-12)
        nx, ny = -d[:, 1] / norm, d[:, 0] / norm
        ax, ay = points[a]
        # Σ (n·(p − a))² = nᵀ (Σ (p − a)(p − a)ᵀ) n
        cxx = Sxx - 2 * ax * Sx + count * ax * ax
        cyy = Syy - 2 * ay * Sy + count * ay * ay
        cxy = Sxy - ax * Sy - ay * Sx + count * ax * ay
        return nx * nx * cxx + 2 * nx * ny * cxy + ny * ny * cyy

    best = np.full(m, np.inf)
    back = np.zeros(m, np.int64)
    best[0] = 0.0
    for a in range(m - 1):
        b = np.arange(a + 1, m)
        cost = best[a] + vertex_cost + chord_error(a, b)
        better = cost < best[b]
        best[b[better]] = cost[better]
        back[b[better]] = a
    path = [m - 1]
    while path[-1] != 0:
        path.append(int(back[path[-1]]))
    return np.array(path[::-1], np.int64)


def shape_optimise(
    query: np.ndarray, velocity: np.ndarray, anchors: np.ndarray, w: HandWeights
) -> np.ndarray:
    """The curve x̄ minimising Eq. 2.1–2.3 (least squares, both coordinates at once):
    ``Σ (x̄_i − x̄_{i−1} − v_i)²``, ``C_a Σ_A (x̄_a − x_a)²`` and
    ``C_k Σ_A Σ_{|j−a|≤ε} (κ(x̄_j) − κ_j)²`` with κ the synthesised velocities' curvature
    ``v_{j+1} − v_j``.

    An anchor still farther than ``anchor_tolerance`` px from the query after a solve has
    its weight raised fourfold and the system is solved again (at most
    ``anchor_rounds`` times): C_a = 0.25 lets the drift of a long run of synthesised
    velocities pull anchors off the query by several px.
    """
    m = len(query)
    rows, cols, vals, rhs = [], [], [], []

    def equation(terms: list[tuple[int, float]], target: np.ndarray) -> None:
        r = len(rhs)
        for c, v in terms:
            rows.append(r)
            cols.append(c)
            vals.append(v)
        rhs.append(target)

    for i in range(1, m):
        equation([(i, 1.0), (i - 1, -1.0)], velocity[i])
    ck = np.sqrt(w.C_k)
    near = {j for a in anchors for j in range(a - w.epsilon, a + w.epsilon + 1) if 0 < j < m - 1}
    for j in sorted(near):
        equation([(j - 1, ck), (j, -2 * ck), (j + 1, ck)], ck * (velocity[j + 1] - velocity[j]))
    A = sparse.csr_matrix((vals, (rows, cols)), shape=(len(rhs), m))
    normal, b = (A.T @ A).tocsr(), A.T @ np.array(rhs)
    weight = np.full(len(anchors), w.C_a)
    for _ in range(w.anchor_rounds):
        anchored = sparse.csr_matrix((weight, (anchors, anchors)), shape=(m, m))
        target = b + _at(m, anchors, weight[:, None] * query[anchors])
        x = np.asarray(spsolve((normal + anchored).tocsc(), target)).reshape(m, 2)
        off = np.linalg.norm(x[anchors] - query[anchors], axis=1) > w.anchor_tolerance
        if not off.any():
            break
        weight[off] *= 4.0
    return x


def _at(m: int, rows: np.ndarray, values: np.ndarray) -> np.ndarray:
    """An ``(m, 2)`` array of zeros with ``values`` added at ``rows``."""
    out = np.zeros((m, 2))
    np.add.at(out, rows, values)
    return out

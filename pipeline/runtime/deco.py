"""DecoBrush: decorative patterns synthesised along a path (dissertation §4.5).

``DecoBrush(library).stroke(points, pressure, width)`` for a library of kind
``decorative``:

1. piecewise matching (§4.5.1): the §3.6.1 features of the query, the optimal sequence of
   :mod:`pipeline.runtime.matching` with heavy end, middle and jump penalties
   (:data:`DECO_WEIGHTS`); each segment extended by :data:`OVERLAP` samples into its
   neighbours;
2. as-rigid-as-possible deformation (§4.5.2, Igarashi et al.): a triangle mesh over each
   exemplar segment — the whole pattern around it, leaves and curls included, not just
   the rib — with its spine vertices fixed on the query spine and every other vertex
   placed by a few local/global ARAP iterations (one sparse factorisation per segment);
   each segment's main line scaled across the spine so that neighbours meet at one width
   (:meth:`DecoBrush._line_gains`: exemplars of unlike line weight would meet in a step);
3. graph cut (§4.5.3, Eq. 4.1–4.2, C = 0.02, w_c = 0.01, PyMaxflow): where two deformed
   segments overlap, the least-cost seam, which avoids cutting through ink;
4. hierarchical coordinate synthesis (§4.5.4, Lefebvre and Hoppe): every output pixel
   holds an exemplar coordinate (exemplar, x, y) and a query orientation ω^q; from the
   graph cut's layout at the coarsest of three levels, correction passes replace each
   coordinate by the centre of the best-matching oriented 5×5 exemplar neighbourhood —
   the best of the coherent candidates, or the approximate nearest neighbour over all
   exemplars where the coherent one is 5× worse (in overlaps) — and the coordinates are
   upsampled through the Jacobians ``J_eᵀ J_q``; the layout's solid ink (its whole 5×5
   neighbourhood ink) and the ink under the spine are left as laid; on the SDF where the
   library has one, low-passed (more where synthesis moved coordinates) and thresholded
   at the end;
5. :meth:`DecoBrush.refine` (§4.5.5): re-synthesis inside dilated add / erase scribbles,
   every pixel outside locked.

Synthesis runs in the exemplars' own pixels ("work" px): the query is scaled by the ratio
of the library's median thickness to the stroke's, and the result resampled onto the
canvas, so patterns scale isotropically with the width. numpy, scipy and PyMaxflow only.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import maxflow
import numpy as np
from scipy import ndimage, sparse
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import splu
from scipy.spatial import cKDTree

from pipeline.geometry import arc_length, unit_tangents
from pipeline.library.reader import Library, LibraryError
from pipeline.runtime.brush import Brush, Stroke, interp_rows
from pipeline.runtime.colour import parse_colour
from pipeline.runtime.matching import (
    MatchingWeights,
    normalise,
    optimal_sequence,
)
from pipeline.runtime.query import Query, make_query

DECO_WEIGHTS = MatchingWeights(C_e=30.0, C_t=80.0, appearance=120.0, thickness=60.0)
"""§4.5.1: ends matched to middles (and middles to ends, through the end features) cost
ten times a stroke brush's; jumps between segments of different appearance or thickness
three times."""
OVERLAP = 4
"""Samples each segment reaches into its neighbours: the graph cut's overlap."""
GRID = 2
"""Spacing of the ARAP mesh's vertices, work px."""
ORNAMENT_BAND = 1.5
"""Stem half-widths from the spine beyond which ink belongs to an ornament (a leaf, a ring,
a curl) rather than to the stem (:func:`ornament_places`)."""
MARGIN = 8
"""Paper (work px) a segment's mesh keeps around the ink: the SDF stays honest near it."""
LINE_WINDOW = 15
"""Spine samples over which :func:`line_half_width` takes its lower quartile."""
MAX_LINE_GAIN = 1.6
"""The most a segment's main line is widened (or 1/1.6 narrowed) to meet its neighbour's."""
ARAP_ITERATIONS = 4
FRAME_WEIGHT = 1e-2
"""Weight pulling every vertex towards the spine frame's placement."""
SPINE_WEIGHT = 1e3
"""Weight of the spine vertices' positions against the mesh's edges: fixed, in effect."""
LEVELS = 3
CORRECTIONS = 2
"""Correction iterations per level (each of four sub-passes over non-adjacent pixels)."""
COHERENCE = 5.0
"""§4.5.4: the best coherent candidate is kept unless 5× farther than the nearest one."""
CUT_C, CUT_WC = 0.02, 0.01
"""Eq. 4.1's constants."""
CLIP = 12.7
"""SDF neighbourhoods are stored clipped to ±12.7 px (docs/formats/library.md)."""
SDF_SMOOTHING = 1.0
"""Gaussian σ (work px) of the low-pass a synthesised distance field gets before it is
thresholded (§4.5.4): neighbouring pixels take their distances from different exemplar
coordinates, and a patchwork of distances is no distance field — its one-pixel
disagreements are nubs on the outline (docs/deco.md)."""
SEAM_SMOOTHING = 2.0
"""Gaussian σ (work px) of that low-pass within 2 px of where synthesis moved the layout's
coordinates: there the patches meet, and a σ of 1 leaves their disagreements as barbs and
teeth on a stem's outline (docs/deco.md)."""
RADIUS = 2
ANN_DIMS, ANN_POOL = 6, 8
_A, _B = (g.ravel() for g in np.meshgrid(*(np.arange(-RADIUS, RADIUS + 1.0),) * 2, indexing="ij"))
_NEIGHBOURS = np.array([(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if dy or dx])


@dataclass(frozen=True)
class _Exemplar:
    """What synthesis reads of one exemplar, per pyramid level."""

    source: tuple[np.ndarray, ...]  # level image the neighbourhoods sample (SDF px or L)
    lookup: tuple[np.ndarray, ...]  # (H, W) row of each stroke pixel's neighbourhood, or -1
    neighbourhoods: tuple[np.ndarray, ...]  # (N, 25) float32
    orientation: np.ndarray  # (H, W, 2) level 0
    coverage: np.ndarray  # (H, W) level 0 coverage (SDF thresholded, or alpha)
    grid: tuple[np.ndarray, np.ndarray]  # (rows, cols) of the mesh grid's vertices
    sigma: np.ndarray  # per grid vertex: the fractional spine sample nearest it
    near: np.ndarray  # per grid vertex: within MARGIN px of ink (what a mesh covers)
    place: np.ndarray  # per grid vertex: where along the spine its ornament sits (or sigma)
    ornament: np.ndarray  # per grid vertex: part of an ornament (or its margin)
    off_stem: np.ndarray  # per grid vertex: part of an ornament away from the stem
    half_width: np.ndarray  # per spine sample: the main line's half-width (px)


@dataclass(frozen=True)
class _Tables:
    """All exemplars of a brush stacked (exemplar first, padded): level-0 orientation,
    each exemplar's last row and column, and per level the global neighbourhood row of
    every stroke pixel (-1: none) with the neighbourhoods themselves."""

    orientation: np.ndarray  # (E, H, W, 2)
    bounds: np.ndarray  # (E, 2) last row, last column of each exemplar's level 0
    rows: tuple[np.ndarray, ...]  # per level (E, H_k, W_k) int32
    hoods: tuple[np.ndarray, ...]  # per level (N_k, 25) float32, exemplar by exemplar


@dataclass(frozen=True)
class _Nearest:
    """Approximate nearest 5×5 neighbourhoods (§4.5.4, [101]): a k-d tree in the
    :data:`ANN_DIMS` principal components, its :data:`ANN_POOL` nearest re-ranked by the
    full distance (a k-d tree is slow in 25 dimensions, not in 6)."""

    hoods: np.ndarray
    owner: np.ndarray
    pixels: np.ndarray
    mean: np.ndarray
    basis: np.ndarray
    tree: cKDTree

    @classmethod
    def of(cls, hoods: np.ndarray, owner: np.ndarray, pixels: np.ndarray) -> _Nearest:
        mean = hoods.mean(axis=0)
        sample = hoods[:: max(len(hoods) // 20000, 1)] - mean
        _, _, vt = np.linalg.svd(sample, full_matrices=False)
        basis = np.ascontiguousarray(vt[:ANN_DIMS].T)
        return cls(hoods, owner, pixels, mean, basis, cKDTree((hoods - mean) @ basis))

    def query(self, hoods: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distances and rows of the nearest library neighbourhood of each row."""
        pool = min(ANN_POOL, len(self.hoods))
        _, rows = self.tree.query((hoods - self.mean) @ self.basis, k=pool, eps=1.0)
        rows = rows.reshape(len(hoods), pool)
        diff = self.hoods[rows] - hoods[:, None, :]
        d = np.sqrt(np.einsum("npf,npf->np", diff, diff))
        best = np.argmin(d, axis=1)
        take = np.arange(len(hoods))
        return d[take, best], rows[take, best]


@dataclass(frozen=True)
class Field:
    """A synthesis state on a work grid: per pixel the exemplar (-1: paper), its
    coordinate (x, y, exemplar px) and the query orientation ω^q; ``seam`` marks the
    overlaps of segments."""

    exemplar: np.ndarray
    x: np.ndarray
    y: np.ndarray
    omega: np.ndarray  # (h, w, 2)
    seam: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.exemplar.shape


@dataclass(frozen=True)
class DecoStroke(Stroke):
    """A decorative :class:`Stroke` with its synthesis state (for :meth:`DecoBrush.refine`).

    ``sdf`` is the signed distance to the pattern's outline on the stroke's window,
    canvas px, negative inside: its zero level set is what ``--svg`` traces.
    """

    sdf: np.ndarray
    field: Field
    work_origin: tuple[float, float]
    scale: float
    values: np.ndarray
    """The pattern's level-0 values (work px) as painted, after the speck clean-up: what
    a refinement leaves locked."""


def _rotation(c: np.ndarray, s: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Rotate ``(..., 2)`` vectors by the angle whose cosine and sine are ``c``, ``s``."""
    return np.stack(
        [c * vectors[..., 0] - s * vectors[..., 1], s * vectors[..., 0] + c * vectors[..., 1]],
        axis=-1,
    )


class DecoBrush(Brush):
    """A decorative library ready to paint patterns along paths (§4.5)."""

    def __init__(
        self,
        library: Library,
        exclude: tuple[str, ...] = (),
        weights: MatchingWeights = DECO_WEIGHTS,
    ):
        if library.kind != "decorative":
            raise LibraryError(
                library.path,
                f"a {library.kind!r} library holds no decorative patterns",
                "give a DecoBrush a library of kind decorative",
            )
        super().__init__(library, exclude, weights)
        first = self.exemplars[0]
        self.sdf = "sdf_0" in first._npz.files
        self.data = [self._prepare(e) for e in self.exemplars]
        self.paper = CLIP if self.sdf else 1.0
        self.level = 0.0 if self.sdf else 0.5
        """Ink is below this value of the level images (the SDF's zero, or mid-grey)."""
        self.smallest_piece = min(_smallest_piece(d.coverage >= 0.5) for d in self.data)

    def _prepare(self, e) -> _Exemplar:
        source, lookup, hoods = [], [], []
        for k in range(LEVELS):
            image = e.array(f"sdf_{k}" if self.sdf else f"lightness_{k}").astype(np.float32)
            pixels = e.array(f"pixels_{k}")
            table = np.full(image.shape, -1, np.int64)
            table[pixels[:, 1], pixels[:, 0]] = np.arange(len(pixels))
            raw = e.array(f"neighbourhoods_{k}").astype(np.float32)
            source.append(np.clip(image, -CLIP, CLIP) if self.sdf else image)
            lookup.append(table)
            hoods.append(raw / 10.0 if self.sdf else raw / 255.0)
        coverage = np.clip(0.5 - source[0], 0, 1) if self.sdf else e.alpha
        h, w = coverage.shape
        rows, cols = np.mgrid[0:h:GRID, 0:w:GRID]
        near = ndimage.binary_dilation(coverage > 0.02, iterations=MARGIN)[rows, cols]
        s = e.samples
        along = np.linspace(0, len(s.x) - 1, 8 * len(s.x))
        distance, nearest = cKDTree(interp_rows(s.x, along)).query(
            np.stack([cols.ravel(), rows.ravel()], axis=1)
        )
        sigma = along[nearest].reshape(rows.shape)
        distance = distance.reshape(rows.shape)
        depth = spine_depth(coverage >= 0.5, s.x)
        place, ornament, off_stem = ornament_places(
            coverage >= 0.5, depth, (rows, cols), sigma, distance
        )
        return _Exemplar(
            tuple(source),
            tuple(lookup),
            tuple(hoods),
            e.orientation,
            coverage,
            (rows, cols),
            sigma,
            near,
            place,
            ornament,
            off_stem,
            line_half_width(depth),
        )

    @cached_property
    def _tables(self) -> _Tables:
        """Every exemplar's orientation and neighbourhood rows in stacked arrays, so a
        candidate of any exemplar is read in one indexing (no loop over exemplars)."""
        first = [d.orientation.shape[:2] for d in self.data]
        h0, w0 = (max(s[i] for s in first) for i in (0, 1))
        orientation = np.zeros((len(self.data), h0, w0, 2), self.data[0].orientation.dtype)
        for i, d in enumerate(self.data):
            orientation[i, : first[i][0], : first[i][1]] = d.orientation
        rows, hoods, bounds = [], [], np.array(first, np.int64) - 1
        for k in range(LEVELS):
            shapes = [d.lookup[k].shape for d in self.data]
            table = np.full((len(self.data), *np.max(shapes, axis=0)), -1, np.int32)
            start = 0
            for i, d in enumerate(self.data):
                own = d.lookup[k]
                table[i, : own.shape[0], : own.shape[1]] = np.where(own >= 0, own + start, -1)
                start += len(d.neighbourhoods[k])
            rows.append(table)
            hoods.append(np.concatenate([d.neighbourhoods[k] for d in self.data]))
        return _Tables(orientation, bounds, tuple(rows), tuple(hoods))

    @cached_property
    def _ann(self) -> list[_Nearest]:
        """Per level: approximate nearest neighbours over every exemplar's neighbourhoods."""
        out = []
        for k in range(LEVELS):
            owner = np.concatenate(
                [np.full(len(d.neighbourhoods[k]), i) for i, d in enumerate(self.data)]
            )
            pixels = np.concatenate([e.array(f"pixels_{k}") for e in self.exemplars])
            out.append(_Nearest.of(self._tables.hoods[k], owner, pixels))
        return out

    # -- the stroke ------------------------------------------------------------------

    def stroke(
        self,
        points,
        pressure=None,
        width: float | None = None,
        color="#1e1e1e",
        shading: str = "flat",
        hand=None,
        naive: bool = False,
    ) -> DecoStroke:
        """Synthesise a decorative pattern along ``points`` (canvas px).

        Parameters as :meth:`Brush.stroke`; a pattern is painted in the flat colour
        (``shading`` and ``naive`` are accepted for the same call, ``naive`` painting the
        warp of §3.6.2 instead).

        Raises
        ------
        ValueError
            An empty path, a single point, NaN coordinates, bad pressure, width or colour.
        """
        if naive:
            return super().stroke(points, pressure, width, color, "flat", hand, naive)
        points, pressure, width, scale = self._inputs(points, pressure, width, hand)
        colour = parse_colour(color)
        query = make_query(points / scale, pressure, width / scale, self.spacing)
        features = normalise(query.features, float(np.median(query.thickness)), self.weights)
        match = optimal_sequence(self.index, features, query.features[:, 7], self.weights)
        gains = self._line_gains(match)
        layers = [
            self._layer(query, match, a, b, gain)
            for (a, b), gain in zip(match.segments, gains, strict=True)
        ]
        lo = np.floor(np.min([m.min(axis=0) for m, _ in layers], axis=0)) - 3
        hi = np.ceil(np.max([m.max(axis=0) for m, _ in layers], axis=0)) + 3
        shape = (int(hi[1] - lo[1]) + 1, int(hi[0] - lo[0]) + 1)
        layout = self._cut([self._raster(mesh, tri, shape, lo) for mesh, tri in layers])
        field = self._synthesise(layout, levels=LEVELS, hold=self._held(layout, query.x - lo))
        segments = tuple(
            {
                "query_samples": [a, b],
                "exemplar": self.exemplars[int(match.exemplar[a])].id,
                "exemplar_samples": [int(match.sample[a]), int(match.sample[b])],
            }
            for a, b in match.segments
        )
        canvas_query = Query(
            query.x * scale,
            query.l * scale,
            query.r * scale,
            query.thickness * scale,
            query.features,
        )
        return self._painted(
            field,
            (float(lo[0]), float(lo[1])),
            scale,
            colour,
            segments,
            match,
            canvas_query,
            _moved(layout, field),
        )

    def _held(self, field: Field, spine: np.ndarray) -> np.ndarray:
        """The layout's ink that correction leaves as it is (§4.5.4 repairs seams'
        outlines): ink under the query's spine (``spine``, work px) — where a thin line
        meets a bold one no exemplar neighbourhood fits, and the nearest one could be
        paper across the whole line — and ink whose whole 5×5 neighbourhood is ink, which
        holds no outline to repair; where two ornaments cross (interlocking rings) or a
        path turns a corner no exemplar has, the nearest neighbourhoods would crack a ring
        or punch a hole there."""
        ink = self._values(field, 0) < self.level
        solid = ndimage.distance_transform_edt(ink) > RADIUS * np.sqrt(2)
        return solid | (ink & _polyline_mask(spine, field.shape))

    def _line_gains(self, match) -> list[tuple[float, float]]:
        """Per segment, the factor its main line's width is scaled by at its first and
        last query sample, so that two segments meet at one width: the geometric mean of
        their half-widths where they meet (1 at the query's own ends), at most
        :data:`MAX_LINE_GAIN` either way. §4.5.2 deforms each segment at its exemplar's
        scale; exemplars of unlike line weight then meet in a step (the scroll) or a neck
        (the chain)."""
        ends = []
        for a, b in match.segments:
            d = self.data[int(match.exemplar[a])]
            at = np.clip(match.sample[[a, b]], 0, len(d.half_width) - 1)
            ends.append([float(v) for v in d.half_width[at]])
        gains = [[1.0, 1.0] for _ in ends]
        for j in range(len(ends) - 1):
            meet = float(np.sqrt(ends[j][1] * ends[j + 1][0]))
            gains[j][1] = meet / ends[j][1]
            gains[j + 1][0] = meet / ends[j + 1][0]
        return [tuple(np.clip(g, 1 / MAX_LINE_GAIN, MAX_LINE_GAIN)) for g in gains]

    def _layer(self, query: Query, match, a: int, b: int, gain=(1.0, 1.0)):
        """One segment's ARAP-deformed mesh: ((V, 2) work positions, triangles + rest);
        its main line's width scaled by ``gain`` (first, last query sample, linear in
        between; :meth:`_line_gains`), ornaments moved out with its edge, not scaled."""
        n = len(query)
        e = int(match.exemplar[a])
        data, samples = self.data[e], self.exemplars[e].samples
        m = len(samples.x)
        lo, hi = max(a - OVERLAP, 0), min(b + OVERLAP, n - 1)
        first, last = float(match.sample[a]), float(match.sample[b])
        rate = (last - first) / (b - a) if b > a else 1.0
        rate = rate if abs(rate) > 1e-6 else 1e-6
        beta_lo, beta_hi = first + rate * (lo - a), first + rate * (hi - a)
        if beta_lo > beta_hi:
            beta_lo, beta_hi = beta_hi, beta_lo
        # The exemplar's grid vertices whose nearest spine sample lies in the segment and
        # its overlaps; an ornament's whole, where it sits in the segment itself (so the
        # overlap between two segments holds the ornaments of one). The pattern beyond
        # the spine's first / last sample (an end curl) goes with a segment that paints
        # the query's own first / last sample, and with no other (§4.5.1: an exemplar's
        # end belongs at the query's ends).
        ys, xs = data.grid
        sig, place = data.sigma, data.place
        own = sorted((first - 0.5 * rate, last + 0.5 * rate))  # query samples a - ½ to b + ½

        def beside_ends(where: np.ndarray) -> np.ndarray:
            return ((where > 0) | (lo == 0)) & ((where < m - 1) | (hi == n - 1))

        ornament = data.ornament & (place >= own[0]) & (place <= own[1]) & beside_ends(place)
        stem = ~data.off_stem & (sig >= beta_lo - 0.5) & (sig <= beta_hi + 0.5) & beside_ends(sig)
        take = (ornament | stem) & data.near
        index = np.full(take.shape, -1, np.int64)
        index[take] = np.arange(int(take.sum()))
        rest = np.stack([xs[take], ys[take]], axis=1).astype(np.float64)
        sigma = np.clip(sig[take], 0, m - 1)
        # Triangles of grid cells whose four corners are taken.
        corners = [index[:-1, :-1], index[:-1, 1:], index[1:, :-1], index[1:, 1:]]
        full = np.all([c >= 0 for c in corners], axis=0)
        c00, c01, c10, c11 = (c[full] for c in corners)
        triangles = np.concatenate([np.stack([c00, c01, c11], 1), np.stack([c00, c11, c10], 1)])
        if len(rest) < 3 or len(triangles) == 0:
            return np.zeros((0, 2)), (triangles, rest, e)
        # Frame map: the vertex's offset in the exemplar's spine frame at its sigma, laid
        # in the query's frame at the matching query sample.
        t = np.clip(a + (sigma - first) / rate, 0, n - 1)
        spine_e, tan_e = interp_rows(samples.x, sigma), interp_rows(unit_tangents(samples.x), sigma)
        spine_q, tan_q = interp_rows(query.x, t), interp_rows(unit_tangents(query.x), t)
        d = rest - spine_e
        along = (d * tan_e).sum(1)
        across = d[:, 0] * -tan_e[:, 1] + d[:, 1] * tan_e[:, 0]
        # The main line widened by the segment's gain, what lies beyond its edge moved out
        # with it: the shape ARAP keeps, and where the frame map lays it.
        g = np.interp(t, [a, max(b, a + 1e-9)], gain)
        half = np.interp(sigma, np.arange(m), data.half_width)
        wider = np.where(np.abs(across) <= half, across * (g - 1), np.sign(across) * half * (g - 1))
        normal_e = np.stack([-tan_e[:, 1], tan_e[:, 0]], axis=1)
        shape = rest + wider[:, None] * normal_e / np.linalg.norm(normal_e, axis=1, keepdims=True)
        across = across + wider
        normal_q = np.stack([-tan_q[:, 1], tan_q[:, 0]], axis=1)
        start = spine_q + along[:, None] * tan_q + across[:, None] * normal_q
        # The spine: each vertex nearest a query sample's exemplar point stays on it.
        qs = np.arange(lo, hi + 1)
        beta = np.clip(first + rate * (qs - a), 0, m - 1)
        anchors = cKDTree(rest).query(interp_rows(samples.x, beta))[1]
        fixed = {int(v): query.x[q] for v, q in zip(anchors, qs, strict=True)}
        mesh = _arap(shape, triangles, start, fixed)
        return mesh, (triangles, rest, e)

    def _raster(self, mesh, tri, shape, origin) -> tuple[np.ndarray, ...]:
        """The deformed mesh on the work grid: exemplar, x, y, ω^q per pixel (-1: none),
        and the intensity the graph cut compares (1 paper, 0 ink; :meth:`_cut`)."""
        triangles, rest, e = tri
        ex = np.full(shape, -1, np.int64)
        X = np.zeros(shape)
        Y = np.zeros(shape)
        omega = np.zeros((*shape, 2))
        intensity = np.ones(shape)
        if len(mesh) == 0:
            return ex, X, Y, omega, intensity
        P = mesh[triangles] - origin  # (T, 3, 2) output positions
        R = rest[triangles]
        lo = np.floor(P.min(axis=1)).astype(np.int64)
        size = int(np.clip(np.ceil((P.max(axis=1) - lo).max()) + 1, 1, 12))
        oy, ox = np.mgrid[0:size, 0:size]
        px = lo[:, None, 0] + ox.ravel()[None]
        py = lo[:, None, 1] + oy.ravel()[None]
        a, b, c = P[:, 0], P[:, 1], P[:, 2]
        v0, v1 = b - a, c - a
        den = v0[:, 0] * v1[:, 1] - v1[:, 0] * v0[:, 1]
        ok = np.abs(den) > 1e-9
        den = np.where(ok, den, 1.0)
        qx, qy = px - a[:, None, 0], py - a[:, None, 1]
        l1 = (qx * v1[:, None, 1] - qy * v1[:, None, 0]) / den[:, None]
        l2 = (v0[:, None, 0] * qy - v0[:, None, 1] * qx) / den[:, None]
        l0 = 1 - l1 - l2
        inside = (l0 >= -1e-6) & (l1 >= -1e-6) & (l2 >= -1e-6) & ok[:, None]
        inside &= (px >= 0) & (py >= 0) & (px < shape[1]) & (py < shape[0])
        t_idx, k_idx = np.nonzero(inside)
        w0, w1, w2 = l0[t_idx, k_idx], l1[t_idx, k_idx], l2[t_idx, k_idx]
        src = w0[:, None] * R[t_idx, 0] + w1[:, None] * R[t_idx, 1] + w2[:, None] * R[t_idx, 2]
        rows, cols = py[t_idx, k_idx], px[t_idx, k_idx]
        # Where a sharp turn folds the mesh over itself, a pixel takes the inkiest of the
        # points folded onto it: the margin's paper laid over a ring would crack it.
        cov = ndimage.map_coordinates(
            self.data[e].coverage, [src[:, 1], src[:, 0]], order=1, mode="constant"
        )
        pixel = rows * shape[1] + cols
        order = np.lexsort((-cov, pixel))
        first = order[np.r_[True, pixel[order][1:] != pixel[order][:-1]]]
        t_idx, src, rows, cols = t_idx[first], src[first], rows[first], cols[first]
        ex[rows, cols] = e
        X[rows, cols], Y[rows, cols] = src[:, 0], src[:, 1]
        intensity[rows, cols] = 1.0 - cov[first]
        # ω^q: the exemplar's orientation at the source carried by the triangle's rotation.
        rot = _triangle_rotation(R, P)[t_idx]
        o = self.data[e].orientation
        oe = o[
            np.clip(np.round(src[:, 1]).astype(int), 0, o.shape[0] - 1),
            np.clip(np.round(src[:, 0]).astype(int), 0, o.shape[1] - 1),
        ].astype(np.float64)
        omega[rows, cols] = _rotation(rot[:, 0], rot[:, 1], oe)
        return ex, X, Y, omega, intensity

    def _cut(self, layers) -> Field:
        """Composite the segments' layers in order, each overlap by a graph cut (§4.5.3)."""
        ex, X, Y, omega, intensity = (np.array(v) for v in layers[0])
        seam = np.zeros(ex.shape, bool)
        for b_ex, b_X, b_Y, b_omega, b_intensity in layers[1:]:
            a_ok, b_ok = ex >= 0, b_ex >= 0
            both = a_ok & b_ok
            take_b = b_ok & ~a_ok
            if both.any():
                rows, cols = np.nonzero(ndimage.binary_dilation(both, iterations=2))
                r0, r1, c0, c1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
                win = (slice(r0, r1), slice(c0, c1))
                label_b = _graph_cut(
                    intensity[win], b_intensity[win], a_ok[win] & ~b_ok[win], b_ok[win] & ~a_ok[win]
                )
                take_b[win] |= label_b & b_ok[win]
                seam[win] |= both[win]
            ex = np.where(take_b, b_ex, ex)
            X, Y = np.where(take_b, b_X, X), np.where(take_b, b_Y, Y)
            omega = np.where(take_b[..., None], b_omega, omega)
            intensity = np.where(take_b, b_intensity, intensity)
        return Field(ex, X, Y, omega, ndimage.binary_dilation(seam, iterations=2))

    # -- coordinate synthesis (§4.5.4) -------------------------------------------------

    def _values(self, field: Field, level: int) -> np.ndarray:
        """The level image of each pixel's exemplar at its coordinate (paper: ``paper``)."""
        out = np.full(field.shape, self.paper, np.float64)
        m = field.exemplar >= 0
        out[m] = self._point_values(field.exemplar[m], field.x[m], field.y[m], level)
        return out

    def _synthesise(
        self,
        field: Field,
        levels: int,
        active: np.ndarray | None = None,
        target=None,
        hold: np.ndarray | None = None,
    ) -> Field:
        """Correct ``field`` from level ``levels - 1`` up to level 0 (§4.5.4).

        Correction works on the seams, and on what it changed at the level above; a pixel
        whose parent was not changed keeps the layout's coordinate at its own level (the
        ARAP warp there needs no repair, and inheriting it would only round it). With
        ``active`` (level-0 bool) only those pixels are corrected and the rest is locked,
        exactly; ``target`` (level-0 values, NaN: none) is what the first correction
        matches inside it instead of the field's own values (a refinement's scribbles);
        ``hold`` (level-0 bool) pixels are never corrected.
        """
        current = _downsample(field, levels - 1)
        changed = np.zeros(current.shape, bool)
        for level in range(levels - 1, -1, -1):
            if active is not None:
                region = _shrink(active, level)
            else:
                region = current.seam | ndimage.binary_dilation(changed)
            if hold is not None:
                region = region & ~_shrink(hold, level)
            goal = None if target is None else _shrink_values(target, level)
            current, moved = self._correct(current, level, region, goal)
            changed |= moved
            if level > 0:
                finer = _downsample(field, level - 1)
                up = self._upsample(current, finer, level)
                h, w = finer.shape
                inherit = np.repeat(np.repeat(changed, 2, axis=0), 2, axis=1)[:h, :w]
                current = Field(
                    np.where(inherit, up.exemplar, finer.exemplar),
                    np.where(inherit, up.x, finer.x),
                    np.where(inherit, up.y, finer.y),
                    up.omega,
                    finer.seam,
                )
                changed = inherit
        if active is not None:
            keep = ~active
            current = Field(
                np.where(keep, field.exemplar, current.exemplar),
                np.where(keep, field.x, current.x),
                np.where(keep, field.y, current.y),
                np.where(keep[..., None], field.omega, current.omega),
                field.seam,
            )
        return current

    def _correct(
        self, field: Field, level: int, region: np.ndarray, goal
    ) -> tuple[Field, np.ndarray]:
        """:data:`CORRECTIONS` passes over ``region``, each in four sub-passes of
        non-adjacent pixels; returns the field and which pixels moved."""
        ex, X, Y, omega = field.exemplar.copy(), field.x.copy(), field.y.copy(), field.omega
        h, w = ex.shape
        region = region & (np.linalg.norm(omega, axis=-1) > 0.5)
        search_all = field.seam | (goal is not None)
        for iteration in range(CORRECTIONS):
            values = self._values(Field(ex, X, Y, omega, field.seam), level)
            if goal is not None and iteration == 0:
                values = np.where(np.isnan(goal), values, goal)
            for py, px in ((0, 0), (0, 1), (1, 0), (1, 1)):
                sub = np.zeros((h, w), bool)
                sub[py::2, px::2] = True
                rows, cols = np.nonzero(sub & region)
                if len(rows) == 0:
                    continue
                hood = _query_hoods(values, omega[rows, cols], rows, cols)
                e_new, x_new, y_new = self._best(
                    ex, X, Y, omega, rows, cols, hood, level, search_all[rows, cols]
                )
                ok = e_new >= 0
                r, c = rows[ok], cols[ok]
                ex[r, c], X[r, c], Y[r, c] = e_new[ok], x_new[ok], y_new[ok]
                values[r, c] = self._point_values(e_new[ok], x_new[ok], y_new[ok], level)
        out = Field(ex, X, Y, omega, field.seam)
        return out, _moved(field, out)

    def _upsample(self, coarse: Field, fine: Field, level: int) -> Field:
        """Level ``level − 1`` from ``level`` (§4.5.4): each child inherits its parent's
        coordinate, doubled and moved by the child's offset Δ = (±½, ±½) turned from the
        query's frame into the exemplar's (J_eᵀ J_q Δ); ω^q and the seams come from
        ``fine``, the layout at the finer level, where it has them."""
        h, w = fine.shape
        rows, cols = np.mgrid[0:h, 0:w]
        pr = np.minimum(rows // 2, coarse.shape[0] - 1).ravel()
        pc = np.minimum(cols // 2, coarse.shape[1] - 1).ravel()
        ex = coarse.exemplar[pr, pc]
        dx = cols.ravel() - (2 * pc + 0.5)
        dy = rows.ravel() - (2 * pr + 0.5)
        px, py = coarse.x[pr, pc], coarse.y[pr, pc]
        ox, oy = self._offset(ex, px, py, coarse.omega[pr, pc], dx, dy, level)
        x = (2 * px + 0.5 + ox).reshape(h, w)
        y = (2 * py + 0.5 + oy).reshape(h, w)
        ex = ex.reshape(h, w)
        has = np.linalg.norm(fine.omega, axis=-1) > 0.5
        return Field(
            np.where(ex >= 0, ex, fine.exemplar),
            np.where(ex >= 0, x, fine.x),
            np.where(ex >= 0, y, fine.y),
            np.where(has[..., None], fine.omega, coarse.omega[pr, pc].reshape(h, w, 2)),
            fine.seam,
        )

    def _point_values(self, e, x, y, level) -> np.ndarray:
        """The level image of exemplars ``e`` (all ≥ 0) at points ``(x, y)``."""
        out = np.empty(len(e))
        for k in _present(e):
            m = e == k
            out[m] = ndimage.map_coordinates(
                self.data[k].source[level], [y[m], x[m]], order=1, mode="nearest"
            )
        return out

    def _best(self, ex, X, Y, omega, rows, cols, hood, level, search_all):
        """Each pixel's best candidate coordinate: coherent, or the ANN where 5× better."""
        h, w = ex.shape
        n = len(rows)
        best_d = np.full(n, np.inf)
        best = (np.full(n, -1), np.zeros(n), np.zeros(n))
        for dy, dx in [(0, 0), *map(tuple, _NEIGHBOURS)]:
            r, c = np.clip(rows + dy, 0, h - 1), np.clip(cols + dx, 0, w - 1)
            e = ex[r, c]
            valid = e >= 0
            # The neighbour's coordinate moved back by the offset, in exemplar px: the
            # offset turned from the query's frame (ω^q) into the exemplar's (ω^e).
            ox, oy = self._offset(e, X[r, c], Y[r, c], omega[r, c], -dx, -dy, level)
            cx, cy = X[r, c] + ox, Y[r, c] + oy
            d, e_ok = self._hood_distance(e, cx, cy, hood, level)
            better = valid & e_ok & (d < best_d)
            best_d = np.where(better, d, best_d)
            best[0][better] = e[better]
            best[1][better], best[2][better] = cx[better], cy[better]
        if search_all.any():
            ann = self._ann[level]
            pick = np.flatnonzero(search_all)
            d_ann, i_ann = ann.query(hood[pick])
            switch = d_ann * COHERENCE < best_d[pick]
            sel, i_ann = pick[switch], i_ann[switch]
            best[0][sel] = ann.owner[i_ann]
            best[1][sel] = ann.pixels[i_ann, 0]
            best[2][sel] = ann.pixels[i_ann, 1]
        return best

    def _offset(self, e, x, y, omega_q, dx, dy, level):
        """Output offset (dx, dy) expressed in exemplar px at ``(x, y)`` (J_eᵀ J_q)."""
        t = self._tables
        k = np.maximum(e, 0)
        f = 2**level
        r = np.clip(np.round(y * f).astype(np.int64), 0, t.bounds[k, 0])
        c = np.clip(np.round(x * f).astype(np.int64), 0, t.bounds[k, 1])
        oe = np.where((e >= 0)[:, None], t.orientation[k, r, c].astype(np.float64), 0.0)
        oe /= np.maximum(np.linalg.norm(oe, axis=1, keepdims=True), 1e-9)
        oq = omega_q / np.maximum(np.linalg.norm(omega_q, axis=1, keepdims=True), 1e-9)
        # Components of the offset along ω^q and across it, rebuilt along ω^e.
        along = dx * oq[:, 0] + dy * oq[:, 1]
        across = -dx * oq[:, 1] + dy * oq[:, 0]
        return along * oe[:, 0] - across * oe[:, 1], along * oe[:, 1] + across * oe[:, 0]

    def _hood_distance(self, e, x, y, hood, level):
        """Distance from each ``hood`` to the exemplar neighbourhood at ``(e, x, y)``, and
        whether there is one (a stroke pixel of that exemplar)."""
        table = self._tables.rows[level]
        r = np.round(y).astype(np.int64)
        c = np.round(x).astype(np.int64)
        inside = (e >= 0) & (r >= 0) & (c >= 0) & (r < table.shape[1]) & (c < table.shape[2])
        row = np.full(len(e), -1)
        row[inside] = table[e[inside], r[inside], c[inside]]
        ok = row >= 0
        d = np.full(len(e), np.inf)
        diff = self._tables.hoods[level][row[ok]] - hood[ok]
        d[ok] = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        return d, ok

    # -- output ----------------------------------------------------------------------

    def _painted(
        self, field, work_origin, scale, colour, segments, match, query, moved, refinement=None
    ) -> DecoStroke:
        """The stroke a field paints. ``moved`` (work px): where synthesis changed the
        coordinates it started from (:data:`SEAM_SMOOTHING`). ``refinement`` (work px):
        ``(add, erase, locked, before)`` bool masks and the values painted before it —
        paper where erased whatever the field holds, ``before`` where locked, and no piece
        of ink the scribble asked for or that reaches locked ink taken for a speck."""
        level = self.level
        values = self._values(field, 0)
        # The pieces the query's spine runs through are the stroke's own, never specks.
        keep = _polyline_mask(query.x / scale - np.array(work_origin), field.shape)
        if self.sdf:
            seams = ndimage.binary_dilation(moved, iterations=2)
            values = np.where(
                seams,
                ndimage.gaussian_filter(values, SEAM_SMOOTHING, mode="nearest"),
                ndimage.gaussian_filter(values, SDF_SMOOTHING, mode="nearest"),
            )
        if refinement is not None:
            add, erase, locked, before = refinement
            if erase.any():  # the pattern less the erased region: an SDF's max with its own
                inside = ndimage.distance_transform_edt(erase)
                inside -= ndimage.distance_transform_edt(~erase)  # work px, > 0 inside
                cut = np.minimum(inside, self.paper) if self.sdf else np.clip(0.5 + inside, 0, 1)
                values = np.maximum(values, cut)
            values = np.where(locked, before, values)
            keep |= add | (locked & (before < level))
        values = without_specks(values, level, 0.5 * self.smallest_piece, self.paper, keep)
        lo = np.array(work_origin) * scale
        x0, y0 = int(np.floor(lo[0])), int(np.floor(lo[1]))
        h = int(np.ceil(field.shape[0] * scale)) + 1
        w = int(np.ceil(field.shape[1] * scale)) + 1
        rows, cols = np.mgrid[0:h, 0:w]
        wy = (rows + y0) / scale - work_origin[1]
        wx = (cols + x0) / scale - work_origin[0]
        sampled = ndimage.map_coordinates(values, [wy, wx], order=1, mode="nearest")
        if self.sdf:
            sdf = (sampled * scale).astype(np.float32)
            coverage = np.clip(0.5 - sdf, 0.0, 1.0).astype(np.float32)
        else:
            coverage = np.clip(1.0 - sampled, 0.0, 1.0).astype(np.float32)
            sdf = (0.5 - coverage).astype(np.float32)
        on = np.nonzero(coverage > 0)
        cov = coverage[on][:, None]
        target = np.asarray(colour, np.float64)
        pixel_lab = cov * target + (1.0 - cov) * np.array([100.0, 0.0, 0.0])
        solid = np.tile(target, (len(cov), 1))
        uv = np.full((h, w, 2), np.nan, np.float32)
        return DecoStroke(
            (x0, y0),
            coverage,
            uv,
            segments,
            match,
            query,
            on,
            pixel_lab,
            solid,
            target,
            sdf,
            field,
            work_origin,
            scale,
            values,
        )

    def refine(self, stroke: DecoStroke, add=None, erase=None, dilate: int = 3) -> DecoStroke:
        """Re-synthesise ``stroke`` inside scribbles (§4.5.5).

        Parameters
        ----------
        stroke
            A stroke of this brush.
        add, erase
            ``(h, w)`` bool masks on the stroke's window (``stroke.shape``): where the
            pattern should gain ink, or lose it. Synthesis runs inside their union dilated
            by ``dilate`` work px; every pixel outside stays exactly as it was painted. The
            erase mask is paper in the result (the exemplars' neighbourhoods would grow
            solid ink back over it); around it the pattern is re-synthesised.
        """
        shape = stroke.shape
        masks = []
        for m in (add, erase):
            m = np.zeros(shape, bool) if m is None else np.asarray(m, bool)
            if m.shape != shape:
                raise ValueError(f"a refinement mask has the stroke's shape {shape}, not {m.shape}")
            masks.append(m)
        field, scale = stroke.field, stroke.scale
        h, w = field.shape
        rows, cols = np.mgrid[0:h, 0:w]
        cy = np.round((rows + stroke.work_origin[1]) * scale - stroke.origin[1]).astype(int)
        cx = np.round((cols + stroke.work_origin[0]) * scale - stroke.origin[0]).astype(int)
        inside = (cy >= 0) & (cx >= 0) & (cy < shape[0]) & (cx < shape[1])
        work = []
        for m in masks:
            out = np.zeros((h, w), bool)
            out[inside] = m[cy[inside], cx[inside]]
            work.append(out)
        add_w, erase_w = work
        if not (add_w.any() or erase_w.any()):
            return stroke
        active = ndimage.binary_dilation(add_w | erase_w, iterations=dilate)
        target = np.full((h, w), np.nan)
        ink = -2.0 if self.sdf else 0.0
        target[add_w] = ink
        target[erase_w] = self.paper
        # Pixels the scribble touches get an orientation (the nearest one of the stroke).
        omega = field.omega.copy()
        lacking = active & (np.linalg.norm(omega, axis=-1) < 0.5)
        if lacking.any():
            has = np.linalg.norm(omega, axis=-1) >= 0.5
            _, (ri, ci) = ndimage.distance_transform_edt(~has, return_indices=True)
            omega[lacking] = omega[ri[lacking], ci[lacking]]
        start = replace(field, omega=omega, seam=field.seam | active)
        refined = self._synthesise(start, levels=2, active=active, target=target)
        return self._painted(
            refined,
            stroke.work_origin,
            scale,
            stroke.solid_elsewhere,
            stroke.segments,
            stroke.match,
            stroke.query,
            _moved(start, refined),
            refinement=(add_w, erase_w, ~active, stroke.values),
        )


def ornament_places(
    ink: np.ndarray,
    depth: np.ndarray,
    grid: tuple[np.ndarray, np.ndarray],
    sigma: np.ndarray,
    distance: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where along the spine each mesh vertex goes with a segment (§4.5.1, §4.5.3).

    The stem is cut between segments wherever their overlap's graph cut runs, but an
    ornament cut by a segment's end is a half leaf with a straight edge, or a broken ring.
    Ink farther than :data:`ORNAMENT_BAND` stem half-widths from the spine is grouped into
    ornaments (pieces of at least a disc of that radius; each grown back into the stem
    ink it springs from, and pieces that meet there, the two arcs of a ring, joined), and
    every vertex of an ornament, or of the margin nearest it, takes the ornament's median
    spine place: a segment takes an ornament whole or not at all.

    Parameters
    ----------
    ink
        Level-0 ink mask of the exemplar.
    depth
        ``(m,)`` each spine sample's distance to paper (:func:`spine_depth`).
    grid
        ``(rows, cols)`` of the mesh vertices.
    sigma, distance
        Per vertex: the fractional spine sample nearest it and the distance to it, px.

    Returns
    -------
    place, ornament, off_stem
        Per vertex: the spine place a segment selects it by (``sigma`` on the stem),
        whether it is part of an ornament, and whether it lies beyond the band (an
        ornament's own, which only goes with the ornament).
    """
    rows, cols = grid
    half = float(np.median(depth))
    on = ink[rows, cols]
    band = ORNAMENT_BAND * max(half, GRID)
    labels, count = ndimage.label(on & (distance > band), np.ones((3, 3)))
    if count:
        sizes = np.bincount(labels.ravel(), minlength=count + 1)
        labels[sizes[labels] * GRID**2 < np.pi * band**2] = 0
    labels = _touching_joined(_grown_back(labels, on, sigma, int(np.ceil(band / GRID)) + 1))
    # The margin goes with the ink nearest it where that is an ornament's own, away from
    # the stem (the stem's margin is the stem's).
    _, (near_r, near_c) = ndimage.distance_transform_edt(~on, return_indices=True)
    proper = np.where(distance > band, labels, 0)
    labels = np.where(on, labels, proper[near_r, near_c])
    place = sigma.copy()
    for k in np.unique(labels[labels > 0]):
        member = labels == k
        place[member] = np.median(sigma[member & on])
    return place, labels > 0, (labels > 0) & (distance > band)


def spine_depth(ink: np.ndarray, spine: np.ndarray) -> np.ndarray:
    """Each spine sample's distance (px) to paper in ``ink``, beyond the image counting as
    paper; ``spine`` ``(m, 2)`` is (x, y), rounded to its pixel."""
    distance = ndimage.distance_transform_edt(np.pad(ink, 1))[1:-1, 1:-1]
    rows = np.clip(np.round(spine[:, 1]).astype(int), 0, ink.shape[0] - 1)
    cols = np.clip(np.round(spine[:, 0]).astype(int), 0, ink.shape[1] - 1)
    return distance[rows, cols]


def line_half_width(depth: np.ndarray) -> np.ndarray:
    """The main line's half-width (px) at each spine sample from its :func:`spine_depth`:
    the lower quartile over :data:`LINE_WINDOW` samples (a leaf or a ring joining the line
    deepens it there, not the line). The last :data:`LINE_WINDOW` // 2 samples at either
    end take the value inside them: a spine ends on its line's rounded tip, whose
    narrowing is the end's, not the line's weight.

    >>> line_half_width(np.array([1.0, 3, 3, 3, 9, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 1])).tolist()
    [3.0, 3.0, 3.0, 3.0, 3.0, 3.0, 3.0, 3.0, 3.0, 3.0, 3.0, 3.0, 3.0, 3.0, 3.0, 3.0, 3.0]
    """
    raw = np.maximum(depth, 0.5)
    end = min(LINE_WINDOW // 2, (len(raw) - 1) // 2)
    raw[:end], raw[len(raw) - end :] = raw[end], raw[len(raw) - end - 1]
    return ndimage.percentile_filter(raw, 25, size=LINE_WINDOW, mode="nearest")


def _grown_back(labels: np.ndarray, on: np.ndarray, sigma: np.ndarray, steps: int) -> np.ndarray:
    """Ornament ``labels`` grown into the unlabelled ink ``on`` they spring from, one grid
    step at a time for up to ``steps``, each within its own span of the spine (``sigma``
    ± half a sample), so that it does not run along the stem."""
    labels = labels.copy()
    index = np.arange(labels.max() + 1)
    span_lo = ndimage.minimum(sigma, labels, index) - 0.5
    span_hi = ndimage.maximum(sigma, labels, index) + 0.5
    for _ in range(steps):
        grown = ndimage.grey_dilation(labels, size=(3, 3))
        add = (labels == 0) & on & (grown > 0)
        add &= (sigma >= span_lo[grown]) & (sigma <= span_hi[grown])
        if not add.any():
            break
        labels[add] = grown[add]
    return labels


def _touching_joined(labels: np.ndarray) -> np.ndarray:
    """``labels`` with every set of pieces that touch (8-connected) made one label: the
    two arcs of a ring, grown back to the stem, meet there."""
    h, w = labels.shape
    pairs = [np.zeros((0, 2), np.int64)]
    for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = labels[: h - dy, max(-dx, 0) : w - max(dx, 0)]
        b = labels[dy:, max(dx, 0) : w - max(-dx, 0)]
        meet = (a > 0) & (b > 0) & (a != b)
        pairs.append(np.stack([a[meet], b[meet]], axis=1))
    pairs = np.concatenate(pairs)
    graph = sparse.coo_matrix(
        (np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(labels.max() + 1,) * 2
    )
    _, joined = connected_components(graph, directed=False)
    return np.where(labels > 0, joined[labels] + 1, 0)


def scribble_mask(
    points: np.ndarray, width: float, origin: tuple[int, int], shape: tuple[int, int]
) -> np.ndarray:
    """``shape`` bool mask, on a window whose top left is canvas px ``origin`` (x, y), of
    the pixels within ``width / 2`` of a scribble's path (canvas px): what a refinement
    asks to gain or lose ink (:meth:`DecoBrush.refine`)."""
    p = np.asarray(points, np.float64) - np.asarray(origin, np.float64)
    steps = np.maximum(np.ceil(np.linalg.norm(np.diff(p, axis=0), axis=1) * 2), 1).astype(int)
    dense = [p[:1]]
    for a, b, n in zip(p[:-1], p[1:], steps, strict=True):
        dense.append(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
    dense = np.round(np.concatenate(dense)).astype(int)
    reach = int(np.ceil(width / 2)) + 1
    pad = np.zeros((shape[0] + 2 * reach, shape[1] + 2 * reach), bool)
    inside = np.all((dense >= -reach) & (dense < np.array(shape[::-1]) + reach), axis=1)
    pad[dense[inside, 1] + reach, dense[inside, 0] + reach] = True
    if not pad.any():
        return np.zeros(shape, bool)
    near = ndimage.distance_transform_edt(~pad) <= width / 2
    return near[reach : reach + shape[0], reach : reach + shape[1]]


def without_specks(
    values: np.ndarray, level: float, smallest: float, paper: float, keep=None
) -> np.ndarray:
    """``values`` (ink below ``level``) with ``paper`` in place of every separate piece of
    ink smaller than ``smallest`` px, and of the paper ring around it: a speck a seam's
    synthesis left where no exemplar has one. Pieces touching ``keep`` (the query's spine,
    ink a refinement asked for) stay; with fewer than two pieces nothing changes."""
    ink = values < level
    labels, count = ndimage.label(ink, structure=np.ones((3, 3)))
    if count < 2:
        return values
    small = np.bincount(labels.ravel(), minlength=count + 1) < smallest
    small[0] = False
    if keep is not None:
        small[np.unique(labels[keep])] = False
    specks = small[labels]
    if not specks.any():
        return values
    around = ndimage.binary_dilation(specks, iterations=2)
    around &= ~ndimage.binary_dilation(ink & ~specks, iterations=2)
    return np.where(around | specks, paper, values)


def _present(exemplar: np.ndarray) -> np.ndarray:
    """The exemplars (ascending) an array of exemplar indices names, -1 left out: a count,
    not a sort (fields hold ~10⁵ pixels and a handful of exemplars).

    >>> _present(np.array([[2, -1], [0, 2]])).tolist()
    [0, 2]
    """
    e = exemplar[exemplar >= 0]
    return np.flatnonzero(np.bincount(e)) if e.size else np.zeros(0, np.int64)


def _smallest_piece(ink: np.ndarray) -> int:
    """Pixels of the smallest separate piece of ink of an exemplar."""
    labels, count = ndimage.label(ink, structure=np.ones((3, 3)))
    sizes = np.bincount(labels.ravel())[1:]
    return int(sizes.min()) if count else 0


def _triangle_rotation(rest: np.ndarray, out: np.ndarray) -> np.ndarray:
    """(cos, sin) of each triangle's rotation from rest to output (least squares)."""
    a = rest - rest.mean(axis=1, keepdims=True)
    b = out - out.mean(axis=1, keepdims=True)
    dot = (a * b).sum(axis=(1, 2))
    cross = (a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]).sum(axis=1)
    angle = np.arctan2(cross, dot)
    return np.stack([np.cos(angle), np.sin(angle)], axis=1)


def _arap(rest: np.ndarray, triangles: np.ndarray, start: np.ndarray, fixed: dict) -> np.ndarray:
    """As-rigid-as-possible positions of a mesh (Sorkine and Alexa's local/global solve):
    edges keep their rest vectors up to one rotation per vertex; ``fixed`` vertices stay
    (weighted :data:`SPINE_WEIGHT`)."""
    edges = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    V = len(rest)
    pairs = np.unique(np.min(edges, axis=1) * V + np.max(edges, axis=1))  # each edge once
    i, j = pairs // V, pairs % V
    ones = np.ones(len(pairs))
    adjacency = sparse.coo_matrix((ones, (i, j)), shape=(V, V))
    adjacency = (adjacency + adjacency.T).tocsr()
    degree = np.asarray(adjacency.sum(axis=1)).ravel()
    keys = np.array(list(fixed), np.int64)
    # Every vertex is held weakly at its frame-map position: pieces of the mesh without a
    # spine vertex (a leaf the grid cut off) stay where the spine frame put them.
    anchor = np.full(V, FRAME_WEIGHT)
    anchor[keys] = SPINE_WEIGHT
    system = (sparse.diags(degree + anchor) - adjacency).tocsc()
    solve = splu(system)
    targets = start.copy()
    targets[keys] = np.array([fixed[int(k)] for k in keys])
    e_rest = rest[i] - rest[j]
    p = start.copy()
    for _ in range(ARAP_ITERATIONS):
        e_now = p[i] - p[j]
        # Per vertex, the rotation best taking its rest edges to the current ones.
        dot = np.bincount(i, (e_rest * e_now).sum(1), V) + np.bincount(
            j, (e_rest * e_now).sum(1), V
        )
        cross_e = e_rest[:, 0] * e_now[:, 1] - e_rest[:, 1] * e_now[:, 0]
        cross = np.bincount(i, cross_e, V) + np.bincount(j, cross_e, V)
        angle = np.arctan2(cross, dot)
        c, s = np.cos(angle), np.sin(angle)
        rotated = 0.5 * (
            _rotation(c[i][:, None], s[i][:, None], e_rest[:, None, :])[:, 0]
            + _rotation(c[j][:, None], s[j][:, None], e_rest[:, None, :])[:, 0]
        )
        rhs = np.zeros((V, 2))
        np.add.at(rhs, i, rotated)
        np.add.at(rhs, j, -rotated)
        rhs += anchor[:, None] * targets
        p = np.stack([solve.solve(rhs[:, 0]), solve.solve(rhs[:, 1])], axis=1)
    return p


def _moved(before: Field, after: Field) -> np.ndarray:
    """Pixels whose coordinate synthesis changed: another exemplar, or more than ½ px."""
    return (after.exemplar != before.exemplar) | (
        np.hypot(after.x - before.x, after.y - before.y) > 0.5
    )


def _graph_cut(IA, IB, only_a, only_b) -> np.ndarray:
    """Pixels given to B by the least-cost cut (Eq. 4.1–4.2) between A's and B's pixels."""
    h, w = IA.shape
    graph = maxflow.Graph[float]()
    nodes = graph.add_grid_nodes((h, w))
    node_cost = CUT_WC * (2.0 - IA - IB) + CUT_C
    for dy, dx in ((0, 1), (1, 0)):
        weights = np.zeros((h, w))
        ia, ib = IA[: h - dy, : w - dx], IB[: h - dy, : w - dx]
        ja, jb = IA[dy:, dx:], IB[dy:, dx:]
        weights[: h - dy, : w - dx] = (
            0.5 * ((ia - jb) ** 2 + (ja - ib) ** 2)
            + node_cost[: h - dy, : w - dx]
            + node_cost[dy:, dx:]
        )
        structure = np.zeros((3, 3))
        structure[1 + dy, 1 + dx] = 1
        graph.add_grid_edges(nodes, weights=weights, structure=structure, symmetric=True)
    big = 1e9
    graph.add_grid_tedges(nodes, np.where(only_a, big, 0.0), np.where(only_b, big, 0.0))
    graph.maxflow()
    return graph.get_grid_segments(nodes)


def _query_hoods(values, omega, rows, cols) -> np.ndarray:
    """Oriented 5×5 neighbourhoods of output pixels, "up" along ω^q (as the library's)."""
    up = omega / np.maximum(np.linalg.norm(omega, axis=1, keepdims=True), 1e-9)
    side = np.stack([-up[:, 1], up[:, 0]], axis=1)
    sx = cols[:, None] + _A[None] * up[:, :1] + _B[None] * side[:, :1]
    sy = rows[:, None] + _A[None] * up[:, 1:] + _B[None] * side[:, 1:]
    out = ndimage.map_coordinates(values, [sy.ravel(), sx.ravel()], order=1, mode="nearest")
    return np.clip(out.reshape(len(rows), -1), -CLIP, CLIP)


def _downsample(field: Field, level: int) -> Field:
    """The field at ``level``: each coarse pixel the fine pixel at its centre, coordinates
    halved per level."""
    if level == 0:
        return field
    f = 2**level
    grid = np.ix_(*_centres(field.shape, level))
    return Field(
        field.exemplar[grid],
        (field.x[grid] - (f - 1) / 2) / f,
        (field.y[grid] - (f - 1) / 2) / f,
        field.omega[grid],
        ndimage.maximum_filter(field.seam, size=f)[grid],
    )


def _centres(shape: tuple[int, int], level: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns of the level-0 pixels that stand for each pixel of ``level``."""
    f = 2**level
    h, w = shape
    return np.minimum(np.arange(0, h, f) + f // 2, h - 1), np.minimum(
        np.arange(0, w, f) + f // 2, w - 1
    )


def _polyline_mask(points: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """The pixels a polyline ``(n, 2)`` (x, y) passes through, sampled every half pixel."""
    length = arc_length(points)
    at = np.interp(np.arange(0.0, length[-1] + 0.5, 0.5), length, np.arange(len(points)))
    xy = np.round(interp_rows(points, at)).astype(np.int64)
    inside = (xy[:, 0] >= 0) & (xy[:, 1] >= 0) & (xy[:, 0] < shape[1]) & (xy[:, 1] < shape[0])
    mask = np.zeros(shape, bool)
    mask[xy[inside, 1], xy[inside, 0]] = True
    return mask


def _shrink(mask: np.ndarray, level: int) -> np.ndarray:
    """A level-0 mask at ``level``: a coarse pixel is in where any of its pixels is."""
    if level == 0:
        return mask
    rows, cols = _centres(mask.shape, level)
    return ndimage.maximum_filter(mask, size=2**level + 1)[np.ix_(rows, cols)]


def _shrink_values(values: np.ndarray, level: int) -> np.ndarray:
    """Level-0 target values (NaN: none) at ``level``."""
    if level == 0:
        return values
    rows, cols = _centres(values.shape, level)
    return values[np.ix_(rows, cols)]


def open_brush(library: Library, exclude: tuple[str, ...] = ()) -> Brush:
    """The brush that paints ``library``: a :class:`DecoBrush` for a decorative one."""
    if library.kind == "decorative":
        return DecoBrush(library, exclude)
    return Brush(library, exclude)

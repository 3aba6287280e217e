"""A uniform-grid spatial index over points in metres (numpy only).

Snapping a position to the map must not scan every node (P-2), and ``sgd route`` must start
fast: scipy's k-d tree costs a third of a second just to import. Map nodes are spread
evenly along paths, so a grid of square cells answers "points within r" and "nearest
points" by looking at a few cells; the cell size is chosen from the points' density.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = ["GridIndex", "ScanIndex"]


class ScanIndex:
    """Nearest points and points within r by one vectorised pass over all points.

    A grid costs about as much to build as a dozen passes (1.1 M nodes: ~0.15 s against
    ~10 ms a pass), so a process that snaps only a few positions (``sgd route``) scans, and a
    long-lived router switches to a :class:`GridIndex` (see :class:`sgd.routing.router.Router`).
    The squared distances of the last query point are kept, so the several questions asked
    about one position cost one pass.
    """

    def __init__(self, x: NDArray[np.float64], y: NDArray[np.float64]) -> None:
        self.x = np.asarray(x, dtype=np.float64)
        self.y = np.asarray(y, dtype=np.float64)
        if self.x.shape[0] == 0:
            raise ValueError("points: the index needs at least one point")
        self.passes = 0
        self._last: tuple[float, float, NDArray[np.float64]] | None = None

    def _d2(self, px: float, py: float) -> NDArray[np.float64]:
        last = self._last
        if last is not None and last[0] == px and last[1] == py:
            return last[2]
        d2 = (self.x - px) ** 2 + (self.y - py) ** 2
        self.passes += 1
        self._last = (px, py, d2)
        return d2

    def within(self, px: float, py: float, r: float) -> NDArray[np.int64]:
        """Indices of the points within distance r of (px, py), nearest first."""
        d2 = self._d2(px, py)
        idx = np.flatnonzero(d2 <= r * r)
        return idx[np.argsort(d2[idx], kind="stable")]

    def nearest(self, px: float, py: float, *, k: int = 1) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """(distances, indices) of the k nearest points, nearest first."""
        d2 = self._d2(px, py)
        k = min(k, d2.shape[0])
        if k == 1:
            idx = np.array([int(np.argmin(d2))], dtype=np.int64)
        else:
            # the points within a growing radius of the nearest: a partition of all N points costs 25 ms on a city
            r = math.sqrt(float(d2.min())) + 10.0
            while True:
                idx = np.flatnonzero(d2 <= r * r)
                if idx.shape[0] >= k or idx.shape[0] == d2.shape[0]:
                    break
                r *= 2.0
            idx = idx[np.lexsort((idx, d2[idx]))][:k]  # by distance, ties by index
        return np.sqrt(d2[idx]), idx


#: Up to this many cells a query walks them in Python (a dict lookup each); beyond, one vectorised
#: searchsorted over the occupied cells (measured on the park: the walk is faster for small boxes).
_FEW_CELLS = 36


class GridIndex:
    """Points bucketed into square cells.

    Parameters
    ----------
    x, y
        Coordinates in metres.
    cell
        Cell size in metres; by default about four points per occupied cell on average.
    """

    def __init__(self, x: NDArray[np.float64], y: NDArray[np.float64], *, cell: float | None = None) -> None:
        self.x = np.asarray(x, dtype=np.float64)
        self.y = np.asarray(y, dtype=np.float64)
        n = self.x.shape[0]
        if n == 0:
            raise ValueError("points: the index needs at least one point")
        self.x0 = float(self.x.min())
        self.y0 = float(self.y.min())
        if cell is None:
            span = max(float(self.x.max()) - self.x0, float(self.y.max()) - self.y0, 1.0)
            cell = max(1.0, span / max(1.0, math.sqrt(n / 4.0)))
        self.cell = float(cell)
        ix = np.floor((self.x - self.x0) / self.cell).astype(np.int64)
        iy = np.floor((self.y - self.y0) / self.cell).astype(np.int64)
        self.ny = int(iy.max()) + 1
        self.nx = int(ix.max()) + 1
        keys = ix * self.ny + iy
        self.order = np.argsort(keys, kind="stable")
        sorted_keys = keys[self.order]
        first = np.ones(n, dtype=bool)
        first[1:] = sorted_keys[1:] != sorted_keys[:-1]
        self.starts = np.flatnonzero(first)
        self.keys = sorted_keys[self.starts]
        self.ends = np.append(self.starts[1:], n)
        # cell key → (start, end): a query touching a few cells is faster through a dict than numpy calls
        self._slices = dict(
            zip(self.keys.tolist(), zip(self.starts.tolist(), self.ends.tolist(), strict=True), strict=True)
        )

    def _candidates(self, px: float, py: float, r: float) -> NDArray[np.int64]:
        """The points in the cells that the square of half-side r around (px, py) touches."""
        lo_x = max(0, math.floor((px - r - self.x0) / self.cell))
        hi_x = min(self.nx - 1, math.floor((px + r - self.x0) / self.cell))
        lo_y = max(0, math.floor((py - r - self.y0) / self.cell))
        hi_y = min(self.ny - 1, math.floor((py + r - self.y0) / self.cell))
        if hi_x < lo_x or hi_y < lo_y:
            return np.zeros(0, dtype=np.int64)
        cells = (hi_x - lo_x + 1) * (hi_y - lo_y + 1)
        if cells <= _FEW_CELLS:
            parts = []
            slices = self._slices
            for ix in range(lo_x, hi_x + 1):
                base = ix * self.ny
                for iy in range(lo_y, hi_y + 1):
                    hit_cell = slices.get(base + iy)
                    if hit_cell is not None:
                        parts.append(self.order[hit_cell[0] : hit_cell[1]])
            if not parts:
                return np.zeros(0, dtype=np.int64)
            return np.concatenate(parts) if len(parts) > 1 else parts[0]
        if cells > self.keys.shape[0]:
            # a box larger than the occupied cells: filter the occupied cells instead
            cx, cy = np.divmod(self.keys, self.ny)
            hit = np.flatnonzero((cx >= lo_x) & (cx <= hi_x) & (cy >= lo_y) & (cy <= hi_y))
        else:
            wanted = (np.arange(lo_x, hi_x + 1)[:, None] * self.ny + np.arange(lo_y, hi_y + 1)[None, :]).ravel()
            pos = np.minimum(np.searchsorted(self.keys, wanted), self.keys.shape[0] - 1)
            hit = pos[self.keys[pos] == wanted]
        if hit.shape[0] == 0:
            return np.zeros(0, dtype=np.int64)
        starts, ends = self.starts[hit], self.ends[hit]
        if hit.shape[0] == 1:
            return self.order[starts[0] : ends[0]]
        counts = ends - starts
        offsets = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)
        return self.order[np.repeat(starts, counts) + offsets]

    def within(self, px: float, py: float, r: float) -> NDArray[np.int64]:
        """Indices of the points within distance r of (px, py), nearest first."""
        idx = self._candidates(px, py, r)
        if idx.shape[0] == 0:
            return idx
        d2 = (self.x[idx] - px) ** 2 + (self.y[idx] - py) ** 2
        keep = d2 <= r * r
        idx, d2 = idx[keep], d2[keep]
        return idx[np.argsort(d2, kind="stable")]

    def nearest(self, px: float, py: float, *, k: int = 1) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """(distances, indices) of the k nearest points, nearest first (fewer if there are fewer)."""
        k = min(k, self.x.shape[0])
        # beyond this radius every point is inside: the search always ends
        limit = math.hypot(self.nx, self.ny) * self.cell + math.hypot(px - self.x0, py - self.y0)
        r = self.cell
        while True:
            idx = self.within(px, py, r)
            if idx.shape[0] >= k or r > limit:
                idx = idx[:k]
                return np.hypot(self.x[idx] - px, self.y[idx] - py), idx
            r *= 2.0


class LocalPolynomial:
    """lat/lon → the graph's metric x, y by a cubic polynomial fitted to the graph's own nodes.

    ``sgd route`` needs the metric position of two points; pyproj (the graph's transverse
    Mercator frame, :class:`sgd.geo.LocalFrame`) costs ~0.5 s to import and set up. Over a
    city the projection differs from a cubic in (lat, lon) by far less than a millimetre, so
    a least-squares fit to a sample of the nodes (whose x, y were projected by pyproj) is as
    good. :meth:`fit` returns None — callers then use pyproj — when the fit's largest residual
    on the sample exceeds ``tolerance_m``; :meth:`to_xy` returns None for points outside the
    sampled area (plus a margin), where the fit was not checked.

    Fitted the other way round (``fit(x, y, lat, lon, tolerance_m=1e-10)``: inputs and outputs
    are just two pairs of arrays), :meth:`to_xy` gives degrees from metres — the route's ends in
    its output (:func:`sgd.routing.route._to_latlon`).
    """

    def __init__(self, coef: NDArray[np.float64], centre: tuple[float, float], scale: tuple[float, float],
                 box: tuple[float, float, float, float]) -> None:  # fmt: skip
        self.coef = coef
        self._coef_x, self._coef_y = coef[:, 0].tolist(), coef[:, 1].tolist()
        self.centre = centre
        self.scale = scale
        self.box = box

    @staticmethod
    def _terms(u: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.stack([np.ones_like(u), u, v, u * u, u * v, v * v, u**3, u * u * v, u * v * v, v**3], axis=-1)

    @classmethod
    def fit(
        cls,
        lat: NDArray[np.float64],
        lon: NDArray[np.float64],
        x: NDArray[np.float64],
        y: NDArray[np.float64],
        *,
        samples: int = 512,
        tolerance_m: float = 1e-3,
    ) -> LocalPolynomial | None:
        n = lat.shape[0]
        if n < 20:
            return None
        pick = np.linspace(0, n - 1, min(samples, n)).astype(np.int64)
        # np.unique of these ascending indices, without its np.ma import (≈ 30 ms of every sgd route)
        pick = pick[np.concatenate(([True], pick[1:] != pick[:-1]))]
        la, lo = np.asarray(lat[pick], dtype=np.float64), np.asarray(lon[pick], dtype=np.float64)
        centre = (float(la.mean()), float(lo.mean()))
        scale = (max(float(np.ptp(la)), 1e-9), max(float(np.ptp(lo)), 1e-9))
        terms = cls._terms((la - centre[0]) / scale[0], (lo - centre[1]) / scale[1])
        target = np.stack([x[pick], y[pick]], axis=-1).astype(np.float64)
        coef = np.asarray(np.linalg.lstsq(terms, target, rcond=None)[0], dtype=np.float64)
        if float(np.abs(terms @ coef - target).max()) > tolerance_m:
            return None
        margin_lat, margin_lon = 0.01 * scale[0] + 1e-4, 0.01 * scale[1] + 1e-4
        box = (float(la.min()) - margin_lat, float(la.max()) + margin_lat, float(lo.min()) - margin_lon,
               float(lo.max()) + margin_lon)  # fmt: skip
        return cls(coef, centre, scale, box)

    def to_xy(self, lat: float, lon: float) -> tuple[float, float] | None:
        """(x, y) in metres, or None outside the fitted area."""
        if not (self.box[0] <= lat <= self.box[1] and self.box[2] <= lon <= self.box[3]):
            return None
        u = (lat - self.centre[0]) / self.scale[0]
        v = (lon - self.centre[1]) / self.scale[1]
        terms = (1.0, u, v, u * u, u * v, v * v, u**3, u * u * v, u * v * v, v**3)  # as _terms, in plain floats
        cx, cy = self._coef_x, self._coef_y
        return math.fsum(t * c for t, c in zip(terms, cx, strict=True)), math.fsum(
            t * c for t, c in zip(terms, cy, strict=True)
        )

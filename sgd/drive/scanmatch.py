"""The map as a sensor: the lidar's scan matched against what the map says it should see.

The TiM571 scans a plane ≈ 0.5 m above the ground. Of what OSM maps, it sees building
facades, walls, fences, hedges and other linear barriers taller than that plane, bollards and
other point barriers, and tree trunks; it does not see kerbs (≈ 0.1 m), low walls below the
plane, or anything painted. :func:`map_features_from_osm` collects exactly those, with their
heights (the heights serve the GNSS model too, :mod:`sgd.drive.gnsssky`).

Matching (:class:`ScanMatcher`) is a *likelihood field* in the sense of AMCL's
``likelihood_field`` model (Thrun, Burgard, Fox, *Probabilistic Robotics*, §6.4): the map is
rasterised at ``resolution`` around the robot and turned into the distance to the nearest
mapped surface by a Euclidean distance transform (:func:`scipy.ndimage.distance_transform_edt`),
computed once per window. A scan's points are then scored by that distance alone — no ray
casting per hypothesis — which makes a match a few thousand array look-ups:

1. **search** (only while the filter is not locked on, i.e. its position σ is large): a
   correlative grid search over translations and headings around the filter's estimate on
   a subset of the points, the score being the sum of exp(−d²/2σ²) (the likelihood field);
2. **refine**: Gauss–Newton on the distances (point-to-surface least squares through the
   field's bilinear gradient, Huber-weighted, points farther than ``truncate`` from any mapped
   surface discarded as unmapped — parked cars, people, bins);
3. **covariance**: σ²·(JᵀWJ)⁻¹ of the final iteration, with σ² the per-point noise inflated
   for the correlation of neighbouring points, plus the map's own error. Along a straight wall
   JᵀWJ has (almost) no information: that direction's variance is huge and the filter is
   constrained only across the wall, as it must be.

A match is refused (with the reason, counted) when there are too few echoes, too few of them
on mapped surfaces, the solution leaves the search window, or the scan constrains nothing.
The filter then gates what is left like a GPS fix (Mahalanobis distance, :mod:`sgd.drive.ekf`).
"""

from __future__ import annotations

import itertools
import logging
import math
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from sgd.data import default_area_osm
from sgd.devices.messages import LidarScan
from sgd.drive.lidarvalues import channel_values
from sgd.errors import ParameterError
from sgd.geo import LocalFrame
from sgd.osm.io import read_osm
from sgd.osm.model import OsmData
from sgd.osm.tags import BARRIER_HEIGHTS, building_height_m, parse_length_m

__all__ = [
    "MapFeature",
    "MatchConfig",
    "MatchResult",
    "ScanMap",
    "ScanMatcher",
    "load_map_features",
    "map_features_from_osm",
    "scan_points",
]

#: m: the farthest echo a match uses (:func:`scan_points`).
MATCH_RANGE = 20.0

log = logging.getLogger(__name__)

#: Buildings without walls at the lidar's height.
_NO_WALLS = {"roof", "carport", "no"}
#: Point barriers (nodes) that stand up through the scan plane, with a default radius (m).
_POINT_BARRIERS = {"bollard": 0.05, "post": 0.05, "block": 0.3, "cycle_barrier": 0.05, "stile": 0.1}


@dataclass(frozen=True, slots=True)
class MapFeature:
    """Something mapped that the lidar can see: a polyline (``radius`` 0) or a disc (one point).

    Coordinates in degrees (frame-independent, like :class:`sgd.drive.hazards.LowBarrier`).
    """

    kind: str  # "building", a barrier value, "tree"
    lat: tuple[float, ...]
    lon: tuple[float, ...]
    height: float
    radius: float = 0.0
    osm_id: int = 0

    @property
    def building(self) -> bool:
        return self.kind == "building"


def map_features_from_osm(osm: OsmData, *, scan_height: float) -> list[MapFeature]:
    """What a lidar scanning at ``scan_height`` m should see of an OSM area (module docstring).

    Buildings (ways and multipolygon outer/inner ways) with their height (``height``, else
    ``building:levels`` × 3 m, else 10 m); linear barriers of :data:`sgd.osm.tags.BARRIER_HEIGHTS`
    taller than the scan plane (``height`` or the kind's usual height); bollards and other point
    barriers; ``natural=tree`` nodes (trunk radius from ``circumference``/``diameter``, 0.15 m).
    """
    if not (math.isfinite(scan_height) and scan_height >= 0):
        raise ParameterError(f"scan_height: must be ≥ 0 m, got {scan_height}")
    out: list[MapFeature] = []
    nodes = osm.nodes

    def line(refs: Iterable[int]) -> tuple[tuple[float, ...], tuple[float, ...]]:
        pts = [(nodes[r].lat, nodes[r].lon) for r in refs if r in nodes]
        return tuple(p[0] for p in pts), tuple(p[1] for p in pts)

    members: set[int] = set()
    for rel in osm.relations.values():
        if rel.tags.get("type") == "multipolygon" and rel.tags.get("building", "no") not in _NO_WALLS:
            height = building_height_m(rel.tags)
            for m in rel.members:
                way = osm.ways.get(m.ref) if m.type == "way" else None
                if way is not None:
                    members.add(way.id)
                    lat, lon = line(way.nodes)
                    if len(lat) >= 2:
                        out.append(MapFeature("building", lat, lon, height, osm_id=rel.id))
    for way in osm.ways.values():
        if way.id in members:
            continue
        tags = way.tags
        building = tags.get("building")
        if building is not None and building not in _NO_WALLS:
            lat, lon = line(way.nodes)
            if len(lat) >= 2:
                out.append(MapFeature("building", lat, lon, building_height_m(tags), osm_id=way.id))
            continue
        barrier = tags.get("barrier", "")
        if barrier in BARRIER_HEIGHTS:
            height = parse_length_m(tags.get("height")) or BARRIER_HEIGHTS[barrier]
            lat, lon = line(way.nodes)
            if height > scan_height and len(lat) >= 2:
                out.append(MapFeature(barrier, lat, lon, height, osm_id=way.id))
        elif barrier in _POINT_BARRIERS:  # a row of bollards drawn as a way: one per node
            for r in way.nodes:
                if r in nodes:
                    n = nodes[r]
                    out.append(MapFeature(barrier, (n.lat,), (n.lon,), 1.0, _POINT_BARRIERS[barrier], n.id))
    for node in nodes.values():
        tags = node.tags
        if tags.get("natural") == "tree":
            out.append(MapFeature("tree", (node.lat,), (node.lon,), 8.0, _trunk_radius(tags), node.id))
        elif tags.get("barrier") in _POINT_BARRIERS:
            height = parse_length_m(tags.get("height")) or 1.0
            if height > scan_height:
                radius = _POINT_BARRIERS[tags["barrier"]]
                out.append(MapFeature(tags["barrier"], (node.lat,), (node.lon,), height, radius, node.id))
    counts = Counter(f.kind for f in out)
    log.debug("scan map: %s", dict(counts))
    return out


def _trunk_radius(tags: dict[str, str]) -> float:
    circumference = parse_length_m(tags.get("circumference"))
    if circumference and 0 < circumference < 20:
        return max(circumference / (2 * math.pi), 0.05)
    return 0.15


def load_map_features(path: str | Path | None = None, *, scan_height: float) -> list[MapFeature]:
    """:func:`map_features_from_osm` of an OSM file (default: the embedded Lohmühlenpark's)."""
    if path is None:
        path = default_area_osm()
    return map_features_from_osm(read_osm(path), scan_height=scan_height)


# -- the likelihood field -----------------------------------------------------------------------


class ScanMap:
    """The features in a local frame, and a nearest-surface table of tiles around the robot.

    The mapped surfaces are sampled every ``resolution``/2 m, each sample with the normal of its
    surface (a segment's perpendicular, a disc's radius). A Euclidean distance transform of a
    tile's raster gives, for every cell, the nearest sample: a point's residual is then the
    exact point-to-line distance n·(p − s) to that sample's surface, with no rasterisation
    ripple along a diagonal wall (which a gradient of the raster distance would have, and
    which would show as information along the wall that is not there).

    Tiles of ``tile`` m are computed when a point first falls into them, or before, one at a
    time, by :meth:`prepare` (a few milliseconds each, from the samples of the tile and its
    neighbours), and kept (at most ``cache`` of them, as layers of one array: a look-up over
    several tiles is one index): a robot driving on meets two or three new ones every ``tile``
    metres, so the cost is spread instead of a whole window at once. A tile's raster reaches
    ``margin`` m beyond it, so the nearest sample is right for points up to that far from a
    surface (farther ones are unmapped anyway).

    Parameters
    ----------
    features
        :func:`map_features_from_osm`.
    frame
        The drive's local metric frame.
    resolution
        m per cell of the raster.
    tile, margin, cache
        Tile side (m), overlap (m) and how many tiles are kept.
    """

    def __init__(
        self,
        features: Sequence[MapFeature],
        frame: LocalFrame,
        *,
        resolution: float = 0.1,
        tile: float = 16.0,
        margin: float = 1.5,
        cache: int = 96,
    ) -> None:
        if not (resolution > 0 and tile > 0 and margin >= 0 and cache >= 1):
            raise ParameterError("scan map: need resolution > 0, tile > 0, margin ≥ 0, cache ≥ 1")
        self.frame = frame
        self.resolution = float(resolution)
        self.tile = float(tile)
        self.margin = float(margin)
        self.cache = int(cache)
        self.features = list(features)
        # one projection for all features' coordinates (pyproj per feature would cost seconds)
        lat = np.concatenate([np.asarray(f.lat, dtype=float) for f in self.features]) if self.features else np.zeros(0)
        lon = np.concatenate([np.asarray(f.lon, dtype=float) for f in self.features]) if self.features else np.zeros(0)
        x, y = frame.to_xy(lat, lon) if len(lat) else (np.zeros(0), np.zeros(0))
        xy_all = np.column_stack([np.atleast_1d(x), np.atleast_1d(y)])
        pts: list[NDArray[np.float64]] = []
        normals: list[NDArray[np.float64]] = []
        k = 0
        for f in self.features:
            xy = xy_all[k : k + len(f.lat)]
            k += len(f.lat)
            p, n = _surface_points(xy, f.radius, self.resolution / 2.0)
            pts.append(p)
            normals.append(n)
        #: (n, 2) points on the mapped surfaces, every ≤ resolution/2 m, and their unit normals
        self.surface = np.vstack(pts) if pts else np.zeros((0, 2))
        self.normals = np.vstack(normals) if normals else np.zeros((0, 2))
        # the samples in order of their tile (a tile's table then looks at its own and its
        # neighbours' samples, not at all of the map's)
        codes = _tile_codes(np.floor(self.surface / self.tile).astype(np.int64))
        self._by_tile = np.argsort(codes, kind="stable")
        self._tile_codes = codes[self._by_tile]
        #: cells per side of a tile's table (the tile and its margin on both sides)
        self._cells = math.ceil((self.tile + 2 * self.margin) / self.resolution)
        # the tables, one layer each of one array (a look-up of points in several tiles is then
        # one fancy index, not a loop over tiles); the tile → layer map in order of building.
        # Reserved for the whole cache at once: the system gives a layer its memory when it is
        # first written (growing the array instead would copy it, ≈ 10 ms inside a cycle)
        self._slab = np.empty((self.cache, self._cells, self._cells), dtype=np.int32)
        self._layers: dict[tuple[int, int], int] = {}
        # the kept tiles' codes (sorted) and layers, for a look-up by np.searchsorted
        self._kept = np.zeros(0, dtype=np.int64)
        self._kept_layers = np.zeros(0, dtype=np.int64)
        self.rebuilds = 0
        if len(self.surface):
            # scipy.ndimage (1.9 s to import on a shared machine) now, before the drive starts:
            # imported by the first tile's table it made one control cycle that long
            from scipy import ndimage  # noqa: F401

    def __len__(self) -> int:
        return len(self.features)

    def _table(self, key: tuple[int, int]) -> NDArray[np.int32]:
        """The nearest-sample table of a tile (cells of ``resolution`` from its corner − margin)."""
        res, m, n = self.resolution, self.margin, self._cells
        x0, y0 = key[0] * self.tile - m, key[1] * self.tile - m
        owner = np.full((n, n), -1, dtype=np.int32)
        # the samples that may lie within the margin: those of the tile and of its neighbours
        # (in the order of the samples, so that of two in one cell the same one is kept)
        reach = math.ceil(m / self.tile)
        near = np.arange(-reach, reach + 1)
        around = _tile_codes(np.column_stack([np.repeat(key[0] + near, len(near)), np.tile(key[1] + near, len(near))]))
        lo = np.searchsorted(self._tile_codes, around, side="left")
        hi = np.searchsorted(self._tile_codes, around, side="right")
        mine = np.sort(np.concatenate([self._by_tile[a:b] for a, b in zip(lo, hi, strict=True)]))
        if len(mine):
            s = self.surface[mine]
            i = np.floor((s[:, 0] - x0) / res).astype(np.int64)
            j = np.floor((s[:, 1] - y0) / res).astype(np.int64)
            keep = np.flatnonzero((i >= 0) & (i < n) & (j >= 0) & (j < n))
            owner[j[keep], i[keep]] = mine[keep].astype(np.int32)
        if (owner >= 0).any():
            # imported by __init__ already (not at the module's import: 1.9 s that commands
            # without scan matching need not pay; python -X importtime, shared machine)
            from scipy import ndimage

            _, (jj, ii) = ndimage.distance_transform_edt(owner < 0, return_distances=True, return_indices=True)
            owner = owner[jj, ii]
        return owner

    def _layer(self, key: tuple[int, int], pinned: set[tuple[int, int]]) -> int:
        """The layer of the slab that holds a tile's table, built if it is not kept.

        With ``cache`` tiles kept, the oldest one not in ``pinned`` (the tiles of the look-up
        under way) gives its layer up.
        """
        layer = self._layers.get(key)
        if layer is not None:
            return layer
        table = self._table(key)
        if len(self._layers) >= self.cache:
            oldest = next(k for k in self._layers if k not in pinned)
            layer = self._layers.pop(oldest)
        else:
            layer = len(self._layers)
        self._slab[layer] = table
        self._layers[key] = layer
        self.rebuilds += 1
        codes = _tile_codes(np.array(list(self._layers), dtype=np.int64).reshape(-1, 2))
        order = np.argsort(codes)
        self._kept = codes[order]
        self._kept_layers = np.fromiter(self._layers.values(), dtype=np.int64, count=len(self._layers))[order]
        return layer

    def prepare(self, x: float, y: float, *, reach: float) -> bool:
        """Build the table of one tile within ``reach`` m of (x, y) that is not kept yet, the
        nearest first; returns whether one was built.

        A match would build them when its points first fall in: called in the control cycles
        between matches, it spreads that work (a few milliseconds a tile) over those cycles
        instead of adding it to a match's. The tables are the same either way. Nothing is built
        when the tiles within ``reach`` would fill more than half the cache (they would push
        each other out).
        """
        size = self.tile
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(reach)):
            return False  # no place to prepare for (what the drive does about it is not the map's)
        lo_i, hi_i = math.floor((x - reach) / size), math.floor((x + reach) / size)
        lo_j, hi_j = math.floor((y - reach) / size), math.floor((y + reach) / size)
        if (hi_i - lo_i + 1) * (hi_j - lo_j + 1) > self.cache // 2 or not len(self.surface):
            return False
        best: tuple[float, tuple[int, int]] | None = None
        for i in range(lo_i, hi_i + 1):
            for j in range(lo_j, hi_j + 1):
                if (i, j) in self._layers:
                    continue
                # from (x, y) to the tile's square
                dx = max(i * size - x, 0.0, x - (i + 1) * size)
                dy = max(j * size - y, 0.0, y - (j + 1) * size)
                gap = math.hypot(dx, dy)
                if gap <= reach and (best is None or gap < best[0]):
                    best = (gap, (i, j))
        if best is None:
            return False
        self._layer(best[1], set())
        return True

    def _layers_of(self, tile: NDArray[np.int64]) -> NDArray[np.int64] | None:
        """The slab's layer of each point's tile (tile indices n × 2), the missing tiles built;
        ``None`` when the points are in more tiles than are kept."""
        codes = _tile_codes(tile)
        for _ in range(2):
            if len(self._kept):
                pos = np.minimum(np.searchsorted(self._kept, codes), len(self._kept) - 1)
                found = self._kept[pos] == codes
                if found.all():
                    return self._kept_layers[pos]
            else:
                found = np.zeros(len(codes), dtype=bool)
            # new tiles (a few every `tile` metres driven): build them, keeping those in use
            _, first = np.unique(codes, return_index=True)
            if len(first) > self.cache:
                return None
            pinned = {(int(tile[f, 0]), int(tile[f, 1])) for f in first}
            for f in first:
                if not found[f]:
                    self._layer((int(tile[f, 0]), int(tile[f, 1])), pinned)
        raise AssertionError("the tiles just built are kept")  # pragma: no cover

    def nearest(self, xy: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """For points (n × 2): the distance to the nearest surface sample, the signed distance
        to that sample's surface along its normal, and the normal (n × 2).

        With no surface within a tile's margin: distance ``inf``, residual 0, normal 0.
        """
        count = len(xy)
        if not len(self.surface) or not count:
            return np.full(count, math.inf), np.zeros(count), np.zeros((count, 2))
        res, m, size, n = self.resolution, self.margin, self.tile, self._cells
        tile = np.floor(xy / size).astype(np.int64)
        # each point's cell in its own tile's table
        cell = np.clip(np.floor((xy - (tile * size - m)) / res).astype(np.int64), 0, n - 1)
        layers = self._layers_of(tile)
        if layers is not None:
            k = self._slab[layers, cell[:, 1], cell[:, 0]].astype(np.int64)
        else:
            # a look-up wider than the cache: tile by tile
            k = np.empty(count, dtype=np.int64)
            codes = _tile_codes(tile)
            _, first, which = np.unique(codes, return_index=True, return_inverse=True)
            for u, f in enumerate(first):
                key = (int(tile[f, 0]), int(tile[f, 1]))
                sel = np.flatnonzero(which.reshape(-1) == u)
                k[sel] = self._slab[self._layer(key, {key}), cell[sel, 1], cell[sel, 0]]
        if k.min() >= 0:
            # every point has a nearest sample (a tile with no surface has none)
            diff = xy - self.surface[k]
            normal = self.normals[k]
            return np.hypot(diff[:, 0], diff[:, 1]), diff[:, 0] * normal[:, 0] + diff[:, 1] * normal[:, 1], normal
        ok = k >= 0
        kk = np.where(ok, k, 0)
        diff = xy - self.surface[kk]
        normal = self.normals[kk]
        dist = np.where(ok, np.hypot(diff[:, 0], diff[:, 1]), math.inf)
        resid = np.where(ok, diff[:, 0] * normal[:, 0] + diff[:, 1] * normal[:, 1], 0.0)
        return dist, resid, np.where(ok[:, None], normal, 0.0)


def _tile_codes(tile: NDArray[np.int64]) -> NDArray[np.int64]:
    """One integer per tile (n × 2 tile indices), ordered by the first index, then the second
    (for second indices within ±500,000: 8,000 km of 16 m tiles)."""
    return np.asarray(tile[:, 0] * 1_000_003 + tile[:, 1], dtype=np.int64)


def _spread(
    poses: NDArray[np.float64],
    log_likelihood: NDArray[np.float64],
    used: int,
    total: int,
    config: MatchConfig,
) -> NDArray[np.float64]:
    """The covariance (3 × 3) of a search grid's poses weighted by their likelihood.

    Olson's correlative scan matching (*Real-time correlative scan matching*, ICRA 2009, §III-C):
    the grid is a sampled posterior, and its second moment is the match's uncertainty. Where
    two facades, two trees of a row or two places along a wall score alike, the weights sit on
    both and the covariance spans them — the refinement's own covariance, which sees only the
    basin it converged in, would claim a few centimetres for a pose that may be metres wrong.
    The grid's ``used`` points stand for ``total`` correlated ones: the log-likelihood is
    divided by the points' correlation in the same way as the refinement's information.
    """
    share = max(1.0, config.correlation * used / max(total, 1))
    ll = log_likelihood / share
    w = np.exp(ll - ll.max())
    w /= w.sum()
    mean = (w[:, None] * poses).sum(axis=0)
    diff = poses - mean
    diff[:, 2] = (diff[:, 2] + math.pi) % (2 * math.pi) - math.pi
    return np.asarray((w[:, None] * diff).T @ diff, dtype=float)


def _surface_points(
    xy: NDArray[np.float64], radius: float, spacing: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Points along a polyline (radius 0) or around a disc, at most ``spacing`` apart, and their unit normals."""
    if radius > 0:
        k = max(8, math.ceil(2 * math.pi * radius / spacing))
        ang = np.linspace(0.0, 2 * math.pi, k, endpoint=False)
        c = xy[0]
        normal = np.column_stack([np.cos(ang), np.sin(ang)])
        return c + radius * normal, normal
    if len(xy) < 2:
        return np.zeros((0, 2)), np.zeros((0, 2))
    out: list[NDArray[np.float64]] = []
    nor: list[NDArray[np.float64]] = []
    for p, q in itertools.pairwise(xy):
        length = float(math.hypot(*(q - p)))
        if length <= 0:
            continue
        k = max(1, math.ceil(length / spacing))
        f = np.arange(0, k + 1)[:, None] / k
        out.append(p + f * (q - p))
        t = (q - p) / length
        nor.append(np.repeat([[-t[1], t[0]]], k + 1, axis=0))
    if not out:
        return np.zeros((0, 2)), np.zeros((0, 2))
    return np.vstack(out), np.vstack(nor)


# -- the scan -------------------------------------------------------------------------------------


def scan_points(
    scan: LidarScan, mount: tuple[float, float, float], *, min_range: float = 0.3, max_range: float = MATCH_RANGE
) -> NDArray[np.float64]:
    """The echoes of a TiM571 telegram as points (n × 2) in base_footprint.

    ``mount`` is the lidar's (x, y, yaw) in base_footprint; the device's 90° is its forward
    axis (SPEC §9.1). Echoes nearer than ``min_range`` (the robot, the user) or farther than
    ``max_range`` (a heading error of 0.5° moves a point 20 m away by 17 cm) are left out.
    """
    ch = scan.channel("DIST1") or (scan.channels16[0] if scan.channels16 else None)
    if ch is None or not ch.values:
        return np.zeros((0, 2))
    values = channel_values(ch)
    ranges = (values / (ch.scale or 1.0) + ch.offset) / 1000.0
    bearing = np.radians((ch.start_angle + np.arange(len(values)) * ch.step) / 10000.0 - 90.0) + mount[2]
    keep = (values > 0) & (ranges >= min_range) & (ranges <= max_range) & np.isfinite(ranges)
    r, b = ranges[keep], bearing[keep]
    return np.column_stack([mount[0] + r * np.cos(b), mount[1] + r * np.sin(b)])


# -- the matcher ----------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class MatchConfig:
    """Tuning of :class:`ScanMatcher`.

    Parameters
    ----------
    points
        At most this many scan points are used (evenly thinned); the search uses a quarter.
    sigma_hit
        m: the likelihood field's σ (AMCL's ``sigma_hit``) in the search's score.
    inlier
        m: points farther than this from every mapped surface after the refinement are unmapped.
    min_points, min_inliers
        Fewest echoes, and fewest (and smallest share of) echoes on mapped surfaces, for a match.
    min_inlier_share
        Smallest share of the used points that must lie on mapped surfaces.
    point_sigma
        m: the noise of one point's distance to its surface (range noise, the map's rasterisation).
    correlation
        Neighbouring points of one surface share their error (the surface's own position):
        the information of the scan is divided by this.
    map_sigma, map_sigma_yaw
        m and rad: the map's own error (a building drawn off by decimetres: 0.3 m per axis,
        as the simulator's map error model, docs/localisation.md), added to the covariance in
        every direction.
    map_correlation
        s over which the map's error stays the same from one match to the next (the robot
        passes the same facades for about 10 m at walking speed); see :meth:`ScanMatcher.match`.
    search_sigma
        m: the filter's position σ above which a grid search precedes the refinement.
    search_max
        m: half the side of the largest search window; rad ``search_yaw``: of the heading.
    max_correction
        m: the largest shift from the guess a refinement alone may make.
    modes
        How many distinct places of the search's coarse grid are compared at full resolution
        (see :meth:`ScanMatcher._search`).
    z_rand
        The likelihood field's floor for a point on nothing mapped (AMCL's ``z_rand`` over
        ``z_hit``), in the search's likelihood (:func:`_spread`).
    """

    points: int = 120
    sigma_hit: float = 0.2
    inlier: float = 0.5
    min_points: int = 40
    min_inliers: int = 30
    min_inlier_share: float = 0.35
    point_sigma: float = 0.1
    correlation: float = 10.0
    map_sigma: float = 0.3
    map_sigma_yaw: float = 0.01
    map_correlation: float = 5.0
    search_sigma: float = 0.6
    search_max: float = 8.0
    search_yaw: float = math.radians(4.0)
    max_correction: float = 1.0
    z_rand: float = 0.05
    modes: int = 6

    def __post_init__(self) -> None:
        for name in (
            "sigma_hit",
            "inlier",
            "point_sigma",
            "correlation",
            "map_sigma",
            "map_correlation",
            "search_sigma",
            "search_max",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ParameterError(f"scan matching: {name} must be > 0, got {value}")
        if self.points < self.min_points or self.min_points < 3:
            raise ParameterError("scan matching: need points ≥ min_points ≥ 3")


@dataclass(frozen=True, slots=True)
class MatchResult:
    """A scan matched (``ok``) or not (``reason`` says why).

    ``pose`` (x, y, yaw) of base_footprint in the map frame at the scan's time and its 3×3
    covariance; ``inliers`` echoes on mapped surfaces of ``used``; ``searched`` whether a grid
    search was needed; ``constrained`` the number of well-constrained directions (0–3).
    """

    ok: bool
    reason: str
    pose: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    cov: tuple[tuple[float, ...], ...] = ()
    inliers: int = 0
    used: int = 0
    searched: bool = False
    constrained: int = 0


@dataclass
class ScanMatcher:
    """Matches scans against a :class:`ScanMap` (see the module docstring) and counts the outcomes."""

    scan_map: ScanMap
    config: MatchConfig = field(default_factory=MatchConfig)

    def __post_init__(self) -> None:
        #: outcomes: "matched" and each reason for not matching
        self.outcomes: Counter[str] = Counter()
        self._last_t: float | None = None
        self._match_dt = 1.0  # s between matches, a running mean

    def match(
        self,
        points: NDArray[np.float64],
        guess: tuple[float, float, float],
        guess_cov: NDArray[np.float64] | None = None,
        *,
        search: bool = True,
        t: float | None = None,
    ) -> MatchResult:
        """Match scan points (base_footprint, n × 2) from a pose guess (the filter's, with its covariance).

        ``search``: a grid search may precede the refinement when the guess is uncertain
        (``False``: only refine — the caller is locked on and wants the compute bounded).
        ``t``: the scan's time, when its matches are fused one after another into a filter: the
        map's error in the covariance is then inflated for its correlation between them
        (``None``: one match on its own, the map's error as it is).
        """
        result = self._match(points, guess, guess_cov, search, t)
        self.outcomes["matched" if result.ok else result.reason.split(":")[0]] += 1
        return result

    def _match(
        self,
        points: NDArray[np.float64],
        guess: tuple[float, float, float],
        guess_cov: NDArray[np.float64] | None,
        search: bool,
        t: float | None,
    ) -> MatchResult:
        cfg = self.config
        if len(points) < cfg.min_points:
            return MatchResult(False, f"too few echoes: {len(points)}", used=len(points))
        if not all(math.isfinite(v) for v in guess):
            return MatchResult(False, "no pose to start from")
        if len(points) > cfg.points:
            points = points[np.linspace(0, len(points) - 1, cfg.points).astype(np.int64)]
        sigma_pos = 0.0
        sigma_yaw = 0.0
        if guess_cov is not None:
            sigma_pos = math.sqrt(max(float(guess_cov[0, 0] + guess_cov[1, 1]) / 2.0, 0.0))
            sigma_yaw = math.sqrt(max(float(guess_cov[2, 2]), 0.0))
        pose = np.asarray(guess, dtype=float)
        searched = search and sigma_pos > cfg.search_sigma
        if searched:
            half = min(2.5 * sigma_pos, cfg.search_max)
            yaw_half = min(max(2.5 * sigma_yaw, math.radians(1.0)), cfg.search_yaw)
            pose, spread = self._search(points, pose, half, yaw_half)
        pose, cov, inl = self._refine(points, pose)
        if searched and cov is not None:
            # the refinement's covariance is that of the basin it ended in; which basin is right
            # is the search's question, and its answer is no surer than the grid's spread
            cov = cov + spread
        map_cov = np.diag([cfg.map_sigma**2, cfg.map_sigma**2, cfg.map_sigma_yaw**2])
        if cov is not None:
            cov = cov + map_cov
        if cov is None:
            why = "too few echoes on mapped surfaces" if inl < cfg.min_inliers else "no convergence"
            return MatchResult(
                False, f"{why}: {inl} of {len(points)}", used=len(points), inliers=inl, searched=searched
            )
        n_in = inl
        if n_in < cfg.min_inliers or n_in < cfg.min_inlier_share * len(points):
            return MatchResult(
                False, f"too few echoes on mapped surfaces: {n_in} of {len(points)}", used=len(points), inliers=n_in
            )
        shift = math.hypot(pose[0] - guess[0], pose[1] - guess[1])
        limit = cfg.max_correction + (min(2.5 * sigma_pos, cfg.search_max) if searched else 0.0)
        if shift > limit:
            return MatchResult(False, f"outside the search window: {shift:.2f} m", used=len(points), inliers=n_in)
        eig = np.linalg.eigvalsh(cov[:2, :2])
        constrained = int(np.sum(eig < 0.5**2)) + int(cov[2, 2] < math.radians(2.0) ** 2)
        if constrained == 0:
            return MatchResult(False, "nothing constrained", used=len(points), inliers=n_in)
        # The map's error is the same for every scan of the same facades: matches fused as if
        # independent would average it away within a second and claim centimetres. As for the
        # receiver's biases (sgd.drive.measure), its variance is multiplied by 1 + 2τ/Δt, the
        # number of matches one map error lasts (τ = map_correlation, Δt their interval).
        if t is not None:
            if self._last_t is not None and t > self._last_t:
                self._match_dt += 0.2 * (min(t - self._last_t, 5.0) - self._match_dt)
            self._last_t = t
            cov = cov + map_cov * (2.0 * cfg.map_correlation / max(self._match_dt, 0.05))
        return MatchResult(
            True,
            "matched",
            (float(pose[0]), float(pose[1]), float(pose[2])),
            tuple(tuple(float(v) for v in row) for row in cov),
            n_in,
            len(points),
            searched,
            constrained,
        )

    def _transform(self, points: NDArray[np.float64], pose: NDArray[np.float64]) -> NDArray[np.float64]:
        c, s = math.cos(pose[2]), math.sin(pose[2])
        return np.column_stack(
            [pose[0] + c * points[:, 0] - s * points[:, 1], pose[1] + s * points[:, 0] + c * points[:, 1]]
        )

    def _search(
        self, points: NDArray[np.float64], pose: NDArray[np.float64], half: float, yaw_half: float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The best pose in a window around ``pose`` by the likelihood field, and how sure
        the search is of it (a covariance, 3 × 3).

        Coarse to fine (Olson 2009): a grid of ``half``/8 steps over the whole window, scored
        on a quarter of the points with the field widened to half a step (a finer σ would fall
        between the grid's nodes and see nothing); its best ``modes`` distinct nodes (each more
        than a step and a half from a better one) are searched again on a 0.25 m grid with the
        field's own σ, and each mode's best pose is scored on all the points (a lone tree or
        bollard, which tells two places along a wall apart, may not be in the quarter). The
        covariance is the modes' spread under their likelihood (:func:`_spread`: two facades
        or two trees of a row alike, and it spans both) plus the best mode's own fine spread.
        """
        cfg = self.config
        pts = points[:: max(1, len(points) // 30)]
        count = max(3, min(5, round(2 * yaw_half / math.radians(1.0)) + 1))
        yaws = pose[2] + np.linspace(-yaw_half, yaw_half, count)
        step = max(0.25, half / 8.0)
        poses, _, lls = self._grid(pts, pose, half, step, yaws, max(cfg.sigma_hit, step / 2.0))
        modes: list[int] = []
        for i in np.argsort(lls)[::-1]:
            if len(modes) >= cfg.modes:
                break
            if all(math.hypot(poses[i, 0] - poses[j, 0], poses[i, 1] - poses[j, 1]) > 1.5 * step for j in modes):
                modes.append(int(i))
        fine_step = min(0.25, step)
        k, cap = 0.5 / cfg.sigma_hit**2, 3.0 * cfg.sigma_hit
        found: list[NDArray[np.float64]] = []
        mode_ll: list[float] = []
        within: list[NDArray[np.float64]] = []
        for i in modes:
            fyaws = poses[i, 2] + np.linspace(-1.0, 1.0, 3) * min(yaw_half, math.radians(1.0))
            fposes, fscores, flls = self._grid(pts, poses[i], step / 2.0, fine_step, fyaws, cfg.sigma_hit)
            best = fposes[int(np.argmax(fscores))].copy()
            d, _, _ = self.scan_map.nearest(self._transform(points, best))
            hit = np.exp(-k * np.minimum(d, cap) ** 2)
            found.append(best)
            mode_ll.append(float(np.log(hit + cfg.z_rand).sum()))
            within.append(_spread(fposes, flls, len(pts), len(points), cfg))
        top = int(np.argmax(mode_ll))
        between = _spread(np.asarray(found), np.asarray(mode_ll), len(points), len(points), cfg)
        yaw_step = float(yaws[1] - yaws[0]) if len(yaws) > 1 else math.radians(1.0)
        floor = np.diag([fine_step**2 / 12.0, fine_step**2 / 12.0, yaw_step**2 / 12.0])
        return found[top], between + within[top] + floor

    def _grid(
        self,
        pts: NDArray[np.float64],
        center: NDArray[np.float64],
        half: float,
        step: float,
        yaws: NDArray[np.float64],
        sigma: float,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Poses (n × 3) of a square grid × ``yaws``, their scores (the likelihood field's sum,
        less a slight preference for the centre) and log-likelihoods (with ``z_rand``)."""
        cfg = self.config
        offsets = np.arange(-half, half + 1e-9, step)
        k = 0.5 / sigma**2
        cap = 3.0 * sigma
        gx, gy = np.meshgrid(center[0] + offsets, center[1] + offsets, indexing="ij")
        cand = np.column_stack([gx.ravel(), gy.ravel()])
        # the prior: of equal scores, the candidate nearer the filter's estimate
        prior = 1e-3 * np.hypot(cand[:, 0] - center[0], cand[:, 1] - center[1])
        poses: list[NDArray[np.float64]] = []
        scores: list[NDArray[np.float64]] = []
        lls: list[NDArray[np.float64]] = []
        for yaw in yaws:
            c, s = math.cos(yaw), math.sin(yaw)
            rot = np.column_stack([c * pts[:, 0] - s * pts[:, 1], s * pts[:, 0] + c * pts[:, 1]])
            xy = (cand[:, None, :] + rot[None, :, :]).reshape(-1, 2)
            d, _, _ = self.scan_map.nearest(xy)
            hit = np.exp(-k * np.minimum(d, cap).reshape(len(cand), len(pts)) ** 2)
            scores.append(hit.sum(axis=1) - prior)
            lls.append(np.log(hit + cfg.z_rand).sum(axis=1))
            poses.append(np.column_stack([cand, np.full(len(cand), yaw)]))
        return np.vstack(poses), np.concatenate(scores), np.concatenate(lls)

    def _jacobian(
        self, points: NDArray[np.float64], pose: NDArray[np.float64], cutoff: float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], int]:
        """Rows n·∂p/∂(x, y, yaw) and residuals of the points within ``cutoff`` of a surface."""
        c, s = math.cos(pose[2]), math.sin(pose[2])
        xy = self._transform(points, pose)
        d, r, nrm = self.scan_map.nearest(xy)
        use = d < cutoff
        dxr = -s * points[:, 0] - c * points[:, 1]
        dyr = c * points[:, 0] - s * points[:, 1]
        j = np.column_stack([nrm[:, 0], nrm[:, 1], nrm[:, 0] * dxr + nrm[:, 1] * dyr])[use]
        return j, r[use], int(use.sum())

    def _refine(
        self, points: NDArray[np.float64], pose: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64] | None, int]:
        """Point-to-line Gauss–Newton (Huber weights); returns the pose, its covariance, the inliers."""
        cfg = self.config
        pose = pose.copy()
        delta = 0.1  # Huber threshold, m
        inliers = 0
        for it in range(10):
            # points beyond the inlier distance are unmapped objects; a loose window first, then tight
            j, r, inliers = self._jacobian(points, pose, cfg.inlier if it >= 2 else max(cfg.inlier, 0.8))
            if inliers < 3:
                return pose, None, inliers
            w = np.where(np.abs(r) <= delta, 1.0, delta / np.maximum(np.abs(r), 1e-9))
            jw = j * w[:, None]
            h = jw.T @ j + 1e-6 * np.eye(3)
            try:
                step = -np.linalg.solve(h, jw.T @ r)
            except np.linalg.LinAlgError:
                return pose, None, inliers
            # never more than 0.3 m or 2° in one step (the nearest surface changes with the pose)
            move = math.hypot(step[0], step[1])
            scale = min(1.0, 0.3 / max(move, 1e-12), math.radians(2.0) / max(abs(step[2]), 1e-12))
            pose += scale * step
            if move < 1e-3 and abs(step[2]) < 1e-4 and it >= 2:
                break
        j, r, inliers = self._jacobian(points, pose, cfg.inlier)
        # the information of the inliers along their surfaces' normals, shared by `correlation` neighbours
        info = j.T @ j / (cfg.point_sigma**2 * cfg.correlation)
        vals, vecs = np.linalg.eigh(info)
        vals = np.maximum(vals, 1e-4)  # an unconstrained direction: σ of 100 m (rad), not infinite
        cov = (vecs / vals) @ vecs.T
        pose[2] = (pose[2] + math.pi) % (2 * math.pi) - math.pi
        return pose, cov, inliers

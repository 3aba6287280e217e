"""The static world of the simulator, built from an OSM area: what a lidar beam or a satellite
signal can hit, and what the wheels roll on.

Everything is in a local metric frame (:class:`sgd.geo.LocalFrame`, x east, y north):

- **segments** — building facades (height from the scenario's table, else ``height``, else
  ``building:levels`` × 3 m, else 10 m), walls, fences, hedges and other linear barriers
  (their ``height`` or a default per kind);
- **discs** — trees (trunks, from ``circumference``/``diameter`` or 0.3 m) and bollards
  (0.1 m unless tagged);
- **paths** — walkable ``highway`` ways with their ``surface``, ``incline`` and ``width``,
  for rolling resistance, vibration and slope, and for routing the autopilot.

Lookups use a uniform grid (:class:`BoxGrid`): the candidates near a point are a few numpy
index arrays away, so a lidar scan only tests the geometry within its range.
"""

from __future__ import annotations

import heapq
import itertools
import logging
import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from sgd.errors import NotFoundError
from sgd.geo import LocalFrame
from sgd.osm.model import OsmData, Way
from sgd.osm.tags import BARRIER_HEIGHTS, building_height_m, parse_incline_deg, parse_length_m, parse_width
from sgd.sim.scenario import MapErrorConfig

__all__ = [
    "BoxGrid",
    "BuildingMove",
    "PathInfo",
    "World",
    "perturb_world",
    "world_from_osm",
]

log = logging.getLogger(__name__)

#: Buildings without walls at the lidar's height.
_NO_WALLS = {"roof", "carport", "no"}
_ROUGH_DEFAULT = "paving_stones"


class BoxGrid:
    """A uniform grid over axis-aligned boxes: which items may lie near a point.

    Parameters
    ----------
    boxes
        ``(n, 4)`` array of item bounding boxes (xmin, ymin, xmax, ymax) in metres.
    cell
        Cell size in metres.
    """

    def __init__(self, boxes: NDArray[np.float64], *, cell: float = 10.0) -> None:
        self.cell = float(cell)
        self.count = len(boxes)
        self._cells: dict[tuple[int, int], NDArray[np.int64]] = {}
        if not len(boxes):
            return
        lo = np.floor(boxes[:, :2] / self.cell).astype(np.int64)
        hi = np.floor(boxes[:, 2:] / self.cell).astype(np.int64)
        buckets: dict[tuple[int, int], list[int]] = {}
        for i in range(len(boxes)):
            for cx in range(lo[i, 0], hi[i, 0] + 1):
                for cy in range(lo[i, 1], hi[i, 1] + 1):
                    buckets.setdefault((cx, cy), []).append(i)
        self._cells = {k: np.asarray(v, dtype=np.int64) for k, v in buckets.items()}

    def near(self, x: float, y: float, radius: float) -> NDArray[np.int64]:
        """Indices of the items whose box may intersect the square of half-side ``radius``."""
        if not self._cells:
            return np.empty(0, dtype=np.int64)
        c = self.cell
        x0, x1 = math.floor((x - radius) / c), math.floor((x + radius) / c)
        y0, y1 = math.floor((y - radius) / c), math.floor((y + radius) / c)
        parts = [
            self._cells[(cx, cy)] for cx in range(x0, x1 + 1) for cy in range(y0, y1 + 1) if (cx, cy) in self._cells
        ]
        if not parts:
            return np.empty(0, dtype=np.int64)
        return np.unique(np.concatenate(parts))


@dataclass(frozen=True, slots=True)
class PathInfo:
    """The walkable way under (or nearest to) a point."""

    way_id: int | None
    highway: str | None
    surface: str
    incline_deg: float  # along (dx, dy), positive uphill
    direction: tuple[float, float]  # unit vector of the way's segment, in way order
    distance: float  # m from the point to the way


@dataclass(frozen=True, slots=True)
class BuildingMove:
    """Where a building of the simulated world lies against the map's outline
    (:func:`perturb_world`): turned by ``theta`` radians about the map outline's centre
    (``cx``, ``cy``), then shifted by (``dx``, ``dy``) m."""

    cx: float
    cy: float
    dx: float
    dy: float
    theta: float

    def apply(self, x: NDArray[np.float64], y: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Map coordinates → world coordinates."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        u, v = x - self.cx, y - self.cy
        return self.cx + self.dx + c * u - s * v, self.cy + self.dy + s * u + c * v

    def invert(self, x: NDArray[np.float64], y: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """World coordinates → map coordinates."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        u, v = x - self.cx - self.dx, y - self.cy - self.dy
        return self.cx + c * u + s * v, self.cy - s * u + c * v


@dataclass
class World:
    """The simulator's static geometry in a local frame (see the module docstring).

    Attributes
    ----------
    frame
        The local metric frame (x east, y north) of every coordinate here.
    seg
        ``(n, 4)`` segments x1, y1, x2, y2.
    seg_height
        ``(n,)`` heights in metres; ``seg_building`` marks building facades.
    seg_id
        ``(n,)`` OSM way id each segment came from.
    disc
        ``(m, 3)`` discs x, y, radius; ``disc_height``, ``disc_kind`` ("tree", "bollard"), ``disc_id``.
    path_seg
        ``(k, 4)`` segments of walkable ways; ``path_way`` their way ids.
    moves
        Per building way id, how the building lies against the map's outline (empty: the world
        is the map; :func:`perturb_world`).
    """

    frame: LocalFrame
    osm: OsmData
    seg: NDArray[np.float64]
    seg_height: NDArray[np.float64]
    seg_building: NDArray[np.bool_]
    seg_id: NDArray[np.int64]
    disc: NDArray[np.float64]
    disc_height: NDArray[np.float64]
    disc_kind: list[str]
    disc_id: NDArray[np.int64]
    path_seg: NDArray[np.float64]
    path_way: NDArray[np.int64]
    path_nodes: NDArray[np.int64]  # (k, 2) node ids of each path segment
    node_xy: dict[int, tuple[float, float]]
    moves: dict[int, BuildingMove] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.seg_index = BoxGrid(_seg_boxes(self.seg), cell=10.0)
        r = self.disc[:, 2:3] if len(self.disc) else np.zeros((0, 1))
        disc_boxes = np.hstack([self.disc[:, :2] - r, self.disc[:, :2] + r]) if len(self.disc) else np.zeros((0, 4))
        self.disc_index = BoxGrid(disc_boxes, cell=10.0)
        self.path_index = BoxGrid(_seg_boxes(self.path_seg), cell=10.0)
        self._adjacency: dict[int, list[tuple[int, float]]] | None = None

    # -- queries ---------------------------------------------------------------------------

    def move_at(self, x: float, y: float, *, reach: float = 0.3) -> BuildingMove | None:
        """How the building whose mapped outline passes within ``reach`` m of the map's point
        (x, y) lies in this world (:attr:`moves`; the nearest such building); ``None`` where no
        building is that near or the world is the map."""
        if not self.moves:
            return None
        # the world's outlines lie within a metre or two of the map's (MapErrorConfig)
        idx = self.seg_index.near(x, y, reach + 5.0)
        best: tuple[float, BuildingMove] | None = None
        for way_id in np.unique(self.seg_id[idx][self.seg_building[idx]]):
            move = self.moves.get(int(way_id))
            if move is None:
                continue
            s = self.seg[self.seg_id == way_id]
            x1, y1 = move.invert(s[:, 0], s[:, 1])
            x2, y2 = move.invert(s[:, 2], s[:, 3])
            d = float(_point_segment_distance(x, y, np.column_stack([x1, y1, x2, y2]))[0].min())
            if d <= reach and (best is None or d < best[0]):
                best = (d, move)
        return None if best is None else best[1]

    def true_point(self, x: float, y: float, *, reach: float = 0.3) -> tuple[float, float]:
        """Where a point of the map is in this world: a point within ``reach`` m of a building's
        mapped outline (a door, an entrance) moves with that building (:meth:`move_at`); any
        other point is where the map has it."""
        move = self.move_at(x, y, reach=reach)
        if move is None:
            return x, y
        px, py = move.apply(np.array([x]), np.array([y]))
        return float(px[0]), float(py[0])

    def path_at(self, x: float, y: float, *, radius: float = 6.0) -> PathInfo:
        """The nearest walkable way within ``radius`` (else a default paved surface, flat)."""
        idx = self.path_index.near(x, y, radius)
        if len(idx):
            s = self.path_seg[idx]
            d, _ = _point_segment_distance(x, y, s)
            k = int(np.argmin(d))
            if d[k] <= radius:
                i = int(idx[k])
                way = self.osm.ways[int(self.path_way[i])]
                dx, dy = s[k, 2] - s[k, 0], s[k, 3] - s[k, 1]
                norm = math.hypot(dx, dy) or 1.0
                incline = parse_incline_deg(way.tags.get("incline"), up_down_deg=3.0) or 0.0
                return PathInfo(
                    way_id=way.id,
                    highway=way.tags.get("highway"),
                    surface=way.tags.get("surface", _ROUGH_DEFAULT),
                    incline_deg=incline,
                    direction=(dx / norm, dy / norm),
                    distance=float(d[k]),
                )
        return PathInfo(None, None, _ROUGH_DEFAULT, 0.0, (1.0, 0.0), math.inf)

    def nearest_path_point(self, x: float, y: float, *, radius: float = 200.0) -> tuple[float, float, float]:
        """The closest point on a walkable way and the way's direction there (radians, ENU).

        Raises
        ------
        NotFoundError
            No walkable way within ``radius``.
        """
        idx = self.path_index.near(x, y, radius)
        if not len(idx):
            raise NotFoundError(f"no walkable way within {radius:g} m of ({x:.1f}, {y:.1f})")
        s = self.path_seg[idx]
        d, t = _point_segment_distance(x, y, s)
        k = int(np.argmin(d))
        px = s[k, 0] + t[k] * (s[k, 2] - s[k, 0])
        py = s[k, 1] + t[k] * (s[k, 3] - s[k, 1])
        return float(px), float(py), math.atan2(s[k, 3] - s[k, 1], s[k, 2] - s[k, 0])

    def nearest_path_node(self, x: float, y: float) -> int:
        """The id of the walkable-way node nearest to a point."""
        ids = np.unique(self.path_nodes.ravel())
        if not len(ids):
            raise NotFoundError("the area has no walkable ways")
        xy = np.array([self.node_xy[int(n)] for n in ids])
        return int(ids[int(np.argmin(np.hypot(xy[:, 0] - x, xy[:, 1] - y)))])

    def address_xy(self, address: str) -> tuple[float, float]:
        """The walkable point nearest to the building (or node) with that address.

        ``address`` is ``"<street> <housenumber>"`` as in ``addr:street``/``addr:housenumber``;
        case and extra spaces do not matter.

        Raises
        ------
        NotFoundError
            No element of the area carries that address.
        """
        wanted = " ".join(address.lower().split())
        for element in list(self.osm.ways.values()) + list(self.osm.nodes.values()):
            tags = element.tags
            if "addr:housenumber" not in tags:
                continue
            text = " ".join(f"{tags.get('addr:street', '')} {tags['addr:housenumber']}".lower().split())
            if text != wanted:
                continue
            if isinstance(element, Way):
                pts = [self.node_xy[n] for n in element.nodes if n in self.node_xy]
                if not pts:
                    continue
                cx, cy = float(np.mean([p[0] for p in pts])), float(np.mean([p[1] for p in pts]))
            else:
                ex, ey = self.frame.to_xy(element.lat, element.lon)
                cx, cy = float(ex), float(ey)
            px, py, _ = self.nearest_path_point(cx, cy)
            return px, py
        raise NotFoundError(f"address {address!r}: no building or node of the area has it")

    def route(self, start: int, goal: int) -> list[int]:
        """The shortest sequence of node ids along walkable ways (Dijkstra; steps excluded).

        Raises
        ------
        NotFoundError
            The nodes are not connected by walkable ways.
        """
        adjacency = self._graph()
        if start not in adjacency or goal not in adjacency:
            missing = start if start not in adjacency else goal
            raise NotFoundError(f"node {missing}: not on a walkable way of the area")
        best = {start: 0.0}
        previous: dict[int, int] = {}
        queue = [(0.0, start)]
        while queue:
            cost, node = heapq.heappop(queue)
            if node == goal:
                break
            if cost > best.get(node, math.inf):
                continue
            for neighbour, length in adjacency[node]:
                new = cost + length
                if new < best.get(neighbour, math.inf):
                    best[neighbour] = new
                    previous[neighbour] = node
                    heapq.heappush(queue, (new, neighbour))
        if goal not in best:
            raise NotFoundError(f"nodes {start} and {goal}: no walkable connection between them")
        nodes = [goal]
        while nodes[-1] != start:
            nodes.append(previous[nodes[-1]])
        return nodes[::-1]

    def _graph(self) -> dict[int, list[tuple[int, float]]]:
        if self._adjacency is None:
            adjacency: dict[int, list[tuple[int, float]]] = {}
            for (a, b), s, way_id in zip(self.path_nodes, self.path_seg, self.path_way, strict=True):
                if self.osm.ways[int(way_id)].tags.get("highway") == "steps":
                    continue  # the robot does not climb steps
                length = float(math.hypot(s[2] - s[0], s[3] - s[1]))
                adjacency.setdefault(int(a), []).append((int(b), length))
                adjacency.setdefault(int(b), []).append((int(a), length))
            self._adjacency = adjacency
        return self._adjacency


def _seg_boxes(seg: NDArray[np.float64]) -> NDArray[np.float64]:
    if not len(seg):
        return np.zeros((0, 4))
    return np.column_stack(
        [
            np.minimum(seg[:, 0], seg[:, 2]),
            np.minimum(seg[:, 1], seg[:, 3]),
            np.maximum(seg[:, 0], seg[:, 2]),
            np.maximum(seg[:, 1], seg[:, 3]),
        ]
    )


def _point_segment_distance(
    x: float, y: float, seg: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    ax, ay = seg[:, 0], seg[:, 1]
    dx, dy = seg[:, 2] - ax, seg[:, 3] - ay
    length2 = dx * dx + dy * dy
    t = np.where(length2 > 0, ((x - ax) * dx + (y - ay) * dy) / np.where(length2 > 0, length2, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    return np.hypot(ax + t * dx - x, ay + t * dy - y), t


def building_height(tags: dict[str, str], way_id: int, table: dict[int, float]) -> float:
    """A building's height in metres: the table, then :func:`sgd.osm.tags.building_height_m`."""
    if way_id in table:
        return float(table[way_id])
    return building_height_m(tags)


def _disc_radius(tags: dict[str, str], default: float) -> float:
    diameter = parse_length_m(tags.get("diameter"))
    if diameter:
        # Trees tag the trunk diameter in mm or cm more often than in m.
        if diameter > 5:
            diameter /= 1000.0 if diameter > 50 else 100.0
        return max(diameter / 2, 0.01)
    circumference = parse_length_m(tags.get("circumference"))
    if circumference and circumference < 20:
        return max(circumference / (2 * math.pi), 0.01)
    width = parse_width(tags.get("width"))
    if width and width < 2:
        return width / 2
    return default


def world_from_osm(
    osm: OsmData,
    *,
    frame: LocalFrame | None = None,
    building_heights: dict[int, float] | None = None,
) -> World:
    """Build the simulator's :class:`World` from OSM data.

    Parameters
    ----------
    osm
        The area (e.g. ``read_osm(default_area_osm())``).
    frame
        The local frame; default centred on the area's bounds (or its nodes).
    building_heights
        Way id → height in metres, overriding the tags (the thesis's 29.1 m for Berliner Tor 21).
    """
    table = building_heights or {}
    if frame is None:
        b = osm.header.bounds
        if b is not None:
            frame = LocalFrame((b.minlat + b.maxlat) / 2, (b.minlon + b.maxlon) / 2)
        else:
            frame = LocalFrame.around([n.lat for n in osm.nodes.values()], [n.lon for n in osm.nodes.values()])
    ids = np.fromiter(osm.nodes.keys(), dtype=np.int64, count=len(osm.nodes))
    lat = np.fromiter((n.lat for n in osm.nodes.values()), dtype=float, count=len(osm.nodes))
    lon = np.fromiter((n.lon for n in osm.nodes.values()), dtype=float, count=len(osm.nodes))
    xs, ys = frame.to_xy(lat, lon) if len(ids) else (np.zeros(0), np.zeros(0))
    node_xy = {int(i): (float(x), float(y)) for i, x, y in zip(ids, xs, ys, strict=True)}

    seg: list[tuple[float, float, float, float]] = []
    seg_height: list[float] = []
    seg_building: list[bool] = []
    seg_id: list[int] = []
    path_seg: list[tuple[float, float, float, float]] = []
    path_way: list[int] = []
    path_nodes: list[tuple[int, int]] = []

    def add_line(refs: Iterable[int], height: float, building: bool, way_id: int) -> None:
        pts = [node_xy[r] for r in refs if r in node_xy]
        for (x1, y1), (x2, y2) in itertools.pairwise(pts):
            if x1 != x2 or y1 != y2:
                seg.append((x1, y1, x2, y2))
                seg_height.append(height)
                seg_building.append(building)
                seg_id.append(way_id)

    building_members: set[int] = set()
    for rel in osm.relations.values():
        if rel.tags.get("type") == "multipolygon" and rel.tags.get("building", "no") not in _NO_WALLS:
            height = building_height(rel.tags, rel.id, table)
            for member in rel.members:
                way = osm.ways.get(member.ref) if member.type == "way" else None
                if way is not None:
                    building_members.add(way.id)
                    add_line(way.nodes, building_height(way.tags, way.id, table) if "height" in way.tags else height,
                             True, way.id)  # fmt: skip

    for way in osm.ways.values():
        tags = way.tags
        if way.id in building_members:
            continue
        building = tags.get("building")
        if building is not None and building not in _NO_WALLS:
            add_line(way.nodes, building_height(tags, way.id, table), True, way.id)
            continue
        barrier = tags.get("barrier", "")
        if barrier in BARRIER_HEIGHTS:
            height = parse_length_m(tags.get("height")) or BARRIER_HEIGHTS[barrier]
            add_line(way.nodes, height, False, way.id)
            continue
        if barrier == "bollard":  # a row of bollards drawn as a way: one disc per node
            continue
        highway = tags.get("highway")
        if highway is not None and tags.get("area") != "yes":
            refs = [r for r in way.nodes if r in node_xy]
            for first, second in itertools.pairwise(refs):
                (x1, y1), (x2, y2) = node_xy[first], node_xy[second]
                if x1 != x2 or y1 != y2:
                    path_seg.append((x1, y1, x2, y2))
                    path_way.append(way.id)
                    path_nodes.append((first, second))

    discs: list[tuple[float, float, float]] = []
    disc_height: list[float] = []
    disc_kind: list[str] = []
    disc_id: list[int] = []
    bollard_way_nodes = {
        r for w in osm.ways.values() if w.tags.get("barrier") == "bollard" for r in w.nodes
    }  # fmt: skip
    for node in osm.nodes.values():
        tags = node.tags
        if tags.get("natural") == "tree":
            x, y = node_xy[node.id]
            discs.append((x, y, _disc_radius(tags, 0.15)))
            disc_height.append(parse_length_m(tags.get("height")) or 8.0)
            disc_kind.append("tree")
            disc_id.append(node.id)
        elif tags.get("barrier") == "bollard" or node.id in bollard_way_nodes:
            x, y = node_xy[node.id]
            discs.append((x, y, _disc_radius(tags, 0.05)))
            disc_height.append(parse_length_m(tags.get("height")) or 1.0)
            disc_kind.append("bollard")
            disc_id.append(node.id)

    world = World(
        frame=frame,
        osm=osm,
        seg=np.asarray(seg, dtype=float).reshape(-1, 4),
        seg_height=np.asarray(seg_height, dtype=float),
        seg_building=np.asarray(seg_building, dtype=bool),
        seg_id=np.asarray(seg_id, dtype=np.int64),
        disc=np.asarray(discs, dtype=float).reshape(-1, 3),
        disc_height=np.asarray(disc_height, dtype=float),
        disc_kind=disc_kind,
        disc_id=np.asarray(disc_id, dtype=np.int64),
        path_seg=np.asarray(path_seg, dtype=float).reshape(-1, 4),
        path_way=np.asarray(path_way, dtype=np.int64),
        path_nodes=np.asarray(path_nodes, dtype=np.int64).reshape(-1, 2),
        node_xy=node_xy,
    )
    log.debug(
        "world: %d segments (%d facades), %d discs, %d path segments",
        len(world.seg),
        int(world.seg_building.sum()),
        len(world.disc),
        len(world.path_seg),
    )
    return world


#: Roads that cars park along.
_ROADS = {"service", "residential", "living_street", "unclassified", "tertiary", "secondary"}


def perturb_world(world: World, config: MapErrorConfig, rng: np.random.Generator) -> World:
    """A world that differs from the map it was built from (:class:`sgd.sim.scenario.MapErrorConfig`).

    Buildings move and turn as a whole (a traced outline is off as a whole), linear barriers
    move; a share of barriers, trees and bollards is dropped; unmapped fences, parked cars,
    bins and standing people are placed beside the walkable ways, never within 1.4 m of any
    way's centre line (they stand beside the way, not on it). Unmapped objects carry way or
    node id −1. The walkable ways stay as they are (the robot drives the map's routes).
    """
    seg = world.seg.copy()
    keep = np.ones(len(seg), dtype=bool)
    moves: dict[int, BuildingMove] = {}
    for way_id in np.unique(world.seg_id):
        sel = world.seg_id == way_id
        if world.seg_building[sel].any():
            pts = seg[sel].reshape(-1, 2)
            cx, cy = pts.mean(axis=0)
            th = math.radians(float(rng.normal(0.0, config.building_rotation)))
            dx, dy = rng.normal(0.0, config.building_offset, 2)
            move = BuildingMove(float(cx), float(cy), float(dx), float(dy), th)
            moves[int(way_id)] = move
            mx, my = move.apply(pts[:, 0], pts[:, 1])
            seg[sel] = np.column_stack([mx, my]).reshape(-1, 4)
        else:
            if rng.random() < config.missing:
                keep[sel] = False
                continue
            dx, dy = rng.normal(0.0, config.wall_offset, 2)
            seg[sel] += np.array([dx, dy, dx, dy])
    disc = world.disc.copy()
    trees = np.array([k == "tree" for k in world.disc_kind], dtype=bool)
    disc[trees, :2] += rng.normal(0.0, config.tree_offset, (int(trees.sum()), 2))
    disc_keep = rng.random(len(disc)) >= config.missing
    extra_seg: list[tuple[float, float, float, float]] = []
    extra_height: list[float] = []
    extra_disc: list[tuple[float, float, float]] = []
    extra_disc_height: list[float] = []
    extra_kind: list[str] = []
    paths = world.path_seg
    lengths = np.hypot(paths[:, 2] - paths[:, 0], paths[:, 3] - paths[:, 1]) if len(paths) else np.zeros(0)
    total = float(lengths.sum())
    road = np.array(
        [world.osm.ways[int(w)].tags.get("highway") in _ROADS for w in world.path_way], dtype=bool
    ) if len(paths) else np.zeros(0, dtype=bool)  # fmt: skip

    def spot(on: NDArray[np.bool_], side_min: float, side_max: float) -> tuple[float, float, float] | None:
        """A point beside a random way of ``on`` (by length), clear of every way: (x, y, way direction)."""
        weights = lengths * on
        if weights.sum() <= 0:
            return None
        for _ in range(20):
            k = int(rng.choice(len(paths), p=weights / weights.sum()))
            x1, y1, x2, y2 = paths[k]
            f = float(rng.random())
            direction = math.atan2(y2 - y1, x2 - x1)
            side = float(rng.uniform(side_min, side_max)) * (1.0 if rng.random() < 0.5 else -1.0)
            x = x1 + f * (x2 - x1) - side * math.sin(direction)
            y = y1 + f * (y2 - y1) + side * math.cos(direction)
            near = world.path_index.near(x, y, 6.0)
            if len(near):
                d, _ = _point_segment_distance(x, y, paths[near])
                if float(d.min()) < min(side_min, abs(side)) - 1e-6:
                    continue
            return x, y, direction
        return None

    def count(rate: float, length: float) -> int:
        return int(rng.poisson(rate * length / 100.0)) if rate > 0 and length > 0 else 0

    for _ in range(count(config.extra_walls, total)):
        p = spot(np.ones(len(paths), dtype=bool), 2.0, 5.0)
        if p is None:
            continue
        x, y, direction = p
        half = float(rng.uniform(1.0, 3.0))
        c, sn = math.cos(direction), math.sin(direction)
        extra_seg.append((x - half * c, y - half * sn, x + half * c, y + half * sn))
        extra_height.append(float(rng.uniform(1.0, 1.8)))
    for _ in range(count(config.parked_cars, float(lengths[road].sum()) if len(paths) else 0.0)):
        p = spot(road, 2.3, 3.0)
        if p is None:
            continue
        x, y, direction = p
        c, sn = math.cos(direction), math.sin(direction)
        corners = [(2.25, 0.9), (-2.25, 0.9), (-2.25, -0.9), (2.25, -0.9)]
        pts = [(x + u * c - v * sn, y + u * sn + v * c) for u, v in corners]
        for i in range(4):
            extra_seg.append((*pts[i], *pts[(i + 1) % 4]))
            extra_height.append(1.5)
    for kind, rate, radius, height, side in (
        ("bin", config.bins, 0.3, 1.1, (1.4, 2.5)),
        ("person", config.people, 0.25, 1.75, (1.4, 3.0)),
    ):
        for _ in range(count(rate, total)):
            p = spot(np.ones(len(paths), dtype=bool), *side)
            if p is not None:
                extra_disc.append((p[0], p[1], radius))
                extra_disc_height.append(height)
                extra_kind.append(kind)
    n_extra = len(extra_seg)
    out = World(
        frame=world.frame,
        osm=world.osm,
        seg=np.vstack([seg[keep], np.asarray(extra_seg, dtype=float).reshape(-1, 4)]),
        seg_height=np.concatenate([world.seg_height[keep], np.asarray(extra_height, dtype=float)]),
        seg_building=np.concatenate([world.seg_building[keep], np.zeros(n_extra, dtype=bool)]),
        seg_id=np.concatenate([world.seg_id[keep], np.full(n_extra, -1, dtype=np.int64)]),
        disc=np.vstack([disc[disc_keep], np.asarray(extra_disc, dtype=float).reshape(-1, 3)]),
        disc_height=np.concatenate([world.disc_height[disc_keep], np.asarray(extra_disc_height, dtype=float)]),
        disc_kind=[k for k, ok in zip(world.disc_kind, disc_keep, strict=True) if ok] + extra_kind,
        disc_id=np.concatenate([world.disc_id[disc_keep], np.full(len(extra_disc), -1, dtype=np.int64)]),
        path_seg=world.path_seg,
        path_way=world.path_way,
        path_nodes=world.path_nodes,
        node_xy=world.node_xy,
        moves=moves,
    )
    log.debug(
        "map errors: %d barriers and %d trees/bollards missing, %d unmapped segments, %d unmapped discs",
        int((~keep).sum()), int((~disc_keep).sum()), n_extra, len(extra_disc),
    )  # fmt: skip
    return out

"""Sidewalks of roads and street crossings, before meshing (docs/cities.md).

``sgd augment`` marks a road walked on its sidewalks (``sgd:walkable=sidewalk``,
``sgd:sidewalk=left|right|both``, ``sgd:sidewalk:<side>:width``, ``sgd:road:width`` …).
:func:`expand_sidewalks` turns such roads into walkable ways the mesh understands:

- **Sidewalks.** At every node of the road the car roads meeting there (every way with
  ``sgd:road:width``) are sorted by angle; each sector between two neighbouring roads that
  has a sidewalk on one of its sides gets a *corner* node on the sector's bisector, at half
  the carriageway plus half the sidewalk from the roads (mitred, at most twice that). On a
  straight road this is one node on each side; at a junction one per corner. The sidewalk of
  a side is the chain of its corners: a ``footway=sidewalk`` way named after the road.
- **Joins.** A footway (any walkable way that is not a car road) meeting the road is moved
  to the corner of the sector it comes from, so it joins that sidewalk; a road walked on its
  carriageway (a residential street without sidewalk tags) joins at the mouth of its arm.
- **Crossings** are ways of their own (``footway=crossing``) through a *crossing node*:
  at a ``highway=crossing`` node, or where a footway meets the road, from the corner on one
  side through the road node to the corner on the other; at a junction (three or more roads,
  or where the road meets another kind of road) across each arm, from corner to corner
  through a node on the arm. Nowhere else can the road be crossed.

Every crossing node — also those of separately mapped crossings (a footway through a node
of a road that is not walked) — carries its :class:`CrossingKind` as ``sgd:crossing*`` tags;
the mesh stores the kinds in ``graph.meta["crossings"]`` and the routing prices them by
profile (:mod:`sgd.routing.costs`).
"""

from __future__ import annotations

import itertools
import logging
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sgd.geo import LocalFrame
from sgd.osm.model import Node, OsmData, OsmHeader, Way
from sgd.osm.tags import ALLOWED_HIGHWAY, format_number, parse_number

__all__ = ["CROSSING_KINDS", "CrossingKind", "SidewalkExpansion", "crossing_from_tags", "expand_sidewalks"]

log = logging.getLogger(__name__)

#: What a crossing is, from OSM's tags (best first for a blind walker).
CROSSING_KINDS: tuple[str, ...] = ("traffic_signals", "zebra", "marked", "uncontrolled", "unknown", "unmarked")
#: The width of a crossing way (metres): a zebra is 3–4 m wide.
_CROSSING_WIDTH = "3"
#: A corner is at most this many times its offset from the node (sharp corners).
_MITRE_LIMIT = 2.0


@dataclass(frozen=True, slots=True)
class CrossingKind:
    """A street crossing as the route prices and announces it.

    ``kind`` is one of :data:`CROSSING_KINDS`; ``tactile`` ``yes``, ``no`` or ``""``
    (not mapped); ``lanes`` and ``maxspeed`` (km/h) are the crossed road's (0 = unknown);
    ``road`` its name.
    """

    kind: str = "unknown"
    sound: bool = False
    vibration: bool = False
    tactile: str = ""
    island: bool = False
    lanes: int = 0
    maxspeed: int = 0
    road: str = ""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> CrossingKind:
        return cls(
            kind=str(d.get("kind", "unknown")),
            sound=bool(d.get("sound")),
            vibration=bool(d.get("vibration")),
            tactile=str(d.get("tactile") or ""),
            island=bool(d.get("island")),
            lanes=int(d.get("lanes") or 0),
            maxspeed=int(d.get("maxspeed") or 0),
            road=str(d.get("road") or ""),
        )

    def to_tags(self) -> dict[str, str]:
        tags = {"sgd:crossing": self.kind}
        if self.sound:
            tags["sgd:crossing:sound"] = "yes"
        if self.vibration:
            tags["sgd:crossing:vibration"] = "yes"
        if self.tactile:
            tags["sgd:crossing:tactile_paving"] = self.tactile
        if self.island:
            tags["sgd:crossing:island"] = "yes"
        if self.lanes:
            tags["sgd:crossing:lanes"] = str(self.lanes)
        if self.maxspeed:
            tags["sgd:crossing:maxspeed"] = str(self.maxspeed)
        if self.road:
            tags["sgd:crossing:road"] = self.road
        return tags

    @classmethod
    def from_tags(cls, tags: dict[str, str]) -> CrossingKind | None:
        """The kind written by :meth:`to_tags`, else (a plain ``highway=crossing``) from OSM's tags."""
        kind = tags.get("sgd:crossing")
        if kind is None:
            if tags.get("highway") == "crossing" or tags.get("crossing", "no") != "no":
                return crossing_from_tags(tags)
            return None
        return cls(
            kind=kind if kind in CROSSING_KINDS else "unknown",
            sound=tags.get("sgd:crossing:sound") == "yes",
            vibration=tags.get("sgd:crossing:vibration") == "yes",
            tactile=tags.get("sgd:crossing:tactile_paving", ""),
            island=tags.get("sgd:crossing:island") == "yes",
            lanes=int(parse_number(tags.get("sgd:crossing:lanes")) or 0),
            maxspeed=int(parse_number(tags.get("sgd:crossing:maxspeed")) or 0),
            road=tags.get("sgd:crossing:road", ""),
        )


def crossing_from_tags(
    tags: dict[str, str],
    *,
    roads: Sequence[dict[str, str]] = (),
    implicit: bool = False,
) -> CrossingKind:
    """The :class:`CrossingKind` of a crossing node (or way) from its OSM tags and the roads it crosses.

    ``implicit``: no crossing is mapped (a footway meets the road, a junction): ``unmarked``
    unless the node has traffic signals.
    """
    value = (tags.get("crossing") or "").strip().lower()
    markings = (tags.get("crossing:markings") or "").strip().lower()
    if value == "traffic_signals" or tags.get("highway") == "traffic_signals" or tags.get("crossing:signals") == "yes":
        kind = "traffic_signals"
    elif value == "zebra" or tags.get("crossing_ref") == "zebra" or markings == "zebra":
        kind = "zebra"
    elif value == "marked" or markings in ("yes", "lines", "surface", "dashes", "dots", "ladder"):
        kind = "marked"
    elif value == "uncontrolled":
        kind = "uncontrolled"
    elif value in ("unmarked", "no", "informal") or markings == "no" or implicit:
        kind = "unmarked"
    else:
        kind = "unknown"
    sound = (tags.get("traffic_signals:sound") or "no").strip().lower() not in ("no", "none")
    vibration = (tags.get("traffic_signals:vibration") or "no").strip().lower() not in ("no", "none")
    tactile = (tags.get("tactile_paving") or "").strip().lower()
    tactile = "yes" if tactile in ("yes", "contrasted", "incorrect", "partial") else ("no" if tactile == "no" else "")
    island = tags.get("crossing:island") == "yes" or value == "island" or tags.get("traffic_calming") == "island"
    lanes = max((int(parse_number(r.get("sgd:road:lanes")) or parse_number(r.get("lanes")) or 0) for r in roads),
                default=0)  # fmt: skip
    speed = max((int(parse_number(r.get("sgd:road:maxspeed")) or parse_number(r.get("maxspeed")) or 0) for r in roads),
                default=0)  # fmt: skip
    names = [r.get("name", "") for r in roads if r.get("name")]
    return CrossingKind(
        kind=kind,
        sound=sound and kind == "traffic_signals",
        vibration=vibration and kind == "traffic_signals",
        tactile=tactile,
        island=island,
        lanes=lanes,
        maxspeed=speed,
        road=names[0] if names else "",
    )


@dataclass
class SidewalkExpansion:
    """The data with sidewalks and crossings as ways, and what was done."""

    data: OsmData
    next_id: int
    #: road node id → the corner nodes around it (addresses on the road move to the nearest)
    corners: dict[int, list[int]] = field(default_factory=dict)
    roads: int = 0
    sidewalk_ways: int = 0
    crossing_ways: int = 0
    crossing_nodes: int = 0


@dataclass(slots=True)
class _Arm:
    angle: float
    way: int
    forward: bool  # the arm runs in the way's node order
    neighbour: int
    length: float


def _is_car_road(tags: dict[str, str]) -> bool:
    return "sgd:road:width" in tags


def _walked(tags: dict[str, str]) -> bool:
    return tags.get("highway") in ALLOWED_HIGHWAY and tags.get("sgd:walkable") not in ("no", "sidewalk")


def _num(tags: dict[str, str], key: str, default: float) -> float:
    value = parse_number(tags.get(key))
    return value if value is not None and value > 0 else default


def _way_sides(tags: dict[str, str]) -> tuple[bool, bool]:
    """(left, right) sidewalk of a road walked on its sidewalks."""
    if tags.get("sgd:walkable") != "sidewalk":
        return False, False
    side = tags.get("sgd:sidewalk", "both")
    return side in ("both", "left"), side in ("both", "right")


def expand_sidewalks(data: OsmData, *, next_id: int) -> SidewalkExpansion:
    """Sidewalks and crossings as ways (see the module docstring); ``data`` is not modified.

    New nodes and ways get ids from ``next_id`` on (the mesh's generated-id range).
    """
    nodes = data.nodes
    adjusted = _mapped_sides_of_inferred(data)
    ways = {**data.ways, **adjusted} if adjusted else data.ways
    roads = {w.id: w for w in ways.values() if _is_car_road(w.tags) and len(w.nodes) > 1}
    sidewalk_roads = [w for w in roads.values() if w.tags.get("sgd:walkable") == "sidewalk"]
    walk_ways = {w.id: w for w in ways.values() if _walked(w.tags)}
    node_roads: dict[int, list[int]] = {}
    for w in roads.values():
        for ref in dict.fromkeys(w.nodes):
            node_roads.setdefault(ref, []).append(w.id)
    node_walks: dict[int, list[int]] = {}
    for w in walk_ways.values():
        for ref in dict.fromkeys(w.nodes):
            node_walks.setdefault(ref, []).append(w.id)
    new_nodes: dict[int, Node] = {}
    new_ways: dict[int, Way] = {}
    replaced: dict[int, Way] = dict(adjusted)
    node_tags: dict[int, dict[str, str]] = {}  # crossing kinds set on existing nodes
    result = SidewalkExpansion(data=data, next_id=next_id, roads=len(sidewalk_roads))
    ids = [next_id]

    def new_id() -> int:
        ids[0] += 1
        return ids[0] - 1

    # -- crossings of roads that are not walked on their sidewalks (separately mapped footways) ----
    for node_id, walk_ids in node_walks.items():
        road_ids = node_roads.get(node_id)
        node = nodes.get(node_id)
        if node is None:
            continue
        if not road_ids:
            # a mapped crossing on ways on foot only (its road outside the extract, a cycleway,
            # tracks): priced by its kind all the same, the road unknown
            if node.tags.get("highway") == "crossing" or node.tags.get("crossing", "no") not in ("no", ""):
                node_tags[node_id] = crossing_from_tags(node.tags, roads=[]).to_tags()
                result.crossing_nodes += 1
            continue
        if any(roads[r].tags.get("sgd:walkable") == "sidewalk" for r in road_ids):
            continue  # handled below, with the sidewalks
        crossed = [roads[r].tags for r in road_ids if not _walked(roads[r].tags)]
        tagged = node.tags.get("highway") == "crossing" or node.tags.get("crossing", "no") != "no"
        if tagged:
            kind = crossing_from_tags(node.tags, roads=crossed or [roads[r].tags for r in road_ids])
        elif crossed and any(not _is_car_road(walk_ways[w].tags) and _passes(walk_ways[w], node_id) for w in walk_ids):
            way_tags = next((walk_ways[w].tags for w in walk_ids if walk_ways[w].tags.get("footway") == "crossing"), {})
            kind = crossing_from_tags({**way_tags, **node.tags}, roads=crossed, implicit=not way_tags)
        else:
            continue
        node_tags[node_id] = kind.to_tags()
        result.crossing_nodes += 1

    if not sidewalk_roads:
        result.data = _with(data, new_nodes, new_ways, replaced, node_tags)
        return result

    involved = sorted({ref for w in sidewalk_roads for ref in w.nodes if ref in nodes})
    lat = np.array([nodes[r].lat for r in involved])
    lon = np.array([nodes[r].lon for r in involved])
    frame = LocalFrame.around(lat, lon)
    xy_cache: dict[int, tuple[float, float]] = {}

    def xy(ref: int) -> tuple[float, float]:
        hit = xy_cache.get(ref)
        if hit is None:
            n = nodes[ref]
            x, y = frame.to_xy(np.array([n.lat]), np.array([n.lon]))
            hit = xy_cache[ref] = (float(x[0]), float(y[0]))
        return hit

    # batch projection of every node of a road or walkable way touching a sidewalk road
    near = set(involved)
    for ref in involved:
        for walk_id in node_walks.get(ref, ()):
            near.update(r for r in walk_ways[walk_id].nodes if r in nodes)
        for road_id in node_roads.get(ref, ()):
            near.update(r for r in roads[road_id].nodes if r in nodes)
    near.update(r for w in roads.values() if not _off_ground(w.tags) for r in w.nodes if r in nodes)
    near_ids = sorted(near)
    xs, ys = frame.to_xy(np.array([nodes[r].lat for r in near_ids]), np.array([nodes[r].lon for r in near_ids]))
    xy_cache.update(zip(near_ids, zip(xs.tolist(), ys.tolist(), strict=True), strict=True))

    carriageways = _Carriageways(roads, nodes, xy)

    def to_node(x: float, y: float, tags: dict[str, str] | None = None) -> int:
        la, lo = frame.to_latlon(np.array([x]), np.array([y]))
        node_id = new_id()
        new_nodes[node_id] = Node(node_id, round(float(la[0]), 9), round(float(lo[0]), 9), tags or {})
        xy_cache[node_id] = (x, y)
        return node_id

    # corner of sector k at node j: corner_at[(j, k)]; arms[j] sorted by angle
    arms_at: dict[int, list[_Arm]] = {}
    corner_at: dict[tuple[int, int], int] = {}
    arm_index: dict[tuple[int, int, int, bool], int] = {}
    sidewalk_nodes = {ref for w in sidewalk_roads for ref in w.nodes}
    for j in sorted(sidewalk_nodes):
        if j not in nodes:
            continue
        jx, jy = xy(j)
        arms: list[_Arm] = []
        seen: set[int] = set()
        for road_id in node_roads.get(j, ()):
            refs = roads[road_id].nodes
            for i, ref in enumerate(refs):
                if ref != j:
                    continue
                for k, forward in ((i - 1, False), (i + 1, True)):
                    if not 0 <= k < len(refs) or refs[k] == j or refs[k] not in nodes or refs[k] in seen:
                        continue
                    nx, ny = xy(refs[k])
                    length = math.hypot(nx - jx, ny - jy)
                    if length < 0.05:
                        continue
                    seen.add(refs[k])
                    arms.append(_Arm(math.atan2(ny - jy, nx - jx), road_id, forward, refs[k], length))
        if not arms:
            continue
        arms.sort(key=lambda a: a.angle)
        arms_at[j] = arms
        for k, arm in enumerate(arms):
            arm_index[(j, arm.neighbour, arm.way, arm.forward)] = k
        _place_corners(j, jx, jy, arms, roads, corner_at, to_node)
        if not any(_off_ground(roads[a.way].tags) for a in arms):
            _drop_corners_on_carriageways(j, arms, corner_at, new_nodes, carriageways)
        corners = [corner_at[(j, k)] for k in range(_sector_count(arms)) if (j, k) in corner_at]
        if corners:
            result.corners[j] = corners

    # a road node whose corners all lay on a carriageway: what is joined to it (an address, a bus
    # stop) moves to the corners of its neighbours along the road instead
    for j, arms in arms_at.items():
        if j not in result.corners:
            near_corners = [c for arm in arms for c in result.corners.get(arm.neighbour, ())]
            if near_corners:
                result.corners[j] = list(dict.fromkeys(near_corners))

    # -- sidewalk chains ----------------------------------------------------------------------------
    for road in sidewalk_roads:
        left, right = _way_sides(road.tags)
        refs = [r for r in road.nodes if r in arms_at]
        ground = not _off_ground(road.tags)
        for side, present in (("left", left), ("right", right)):
            if not present:
                continue
            chain: list[int] = []
            for u, v in itertools.pairwise(refs):
                ku = arm_index.get((u, v, road.id, True))
                kv = arm_index.get((v, u, road.id, False))
                if ku is None or kv is None:
                    _flush(chain, road, side, new_ways, new_id, result)
                    chain = []
                    continue
                nu, nv = len(arms_at[u]), len(arms_at[v])
                if side == "left":
                    cu = corner_at.get((u, _sector_left(ku, nu)))
                    cv = corner_at.get((v, _sector_right(kv, nv)))
                else:
                    cu = corner_at.get((u, _sector_right(ku, nu)))
                    cv = corner_at.get((v, _sector_left(kv, nv)))
                if cu is None or cv is None or cu == cv or (ground and carriageways.crossed(cu, cv)):
                    # no corner there, or the stretch would run across a carriageway (a sharp bend,
                    # the wedge between two roads meeting at a flat angle): the sidewalk ends
                    _flush(chain, road, side, new_ways, new_id, result)
                    chain = []
                    continue
                if not chain or chain[-1] != cu:
                    _flush(chain, road, side, new_ways, new_id, result)
                    chain = [cu]
                chain.append(cv)
            _flush(chain, road, side, new_ways, new_id, result)

    # -- footways and walked roads meeting the roads, crossings --------------------------------------
    needed: set[int] = set()  # road nodes that stay in the network (crossing nodes, hubs)
    mouth: dict[tuple[int, int], int] = {}  # (junction, arm index) → node on the arm
    junctions: set[int] = set()
    for j, arms in arms_at.items():
        walked_arms = [a for a in arms if _walked(roads[a.way].tags)]
        sidewalk_arms = [a for a in arms if roads[a.way].tags.get("sgd:walkable") == "sidewalk"]
        if len(arms) >= 3 or (len(arms) == 2 and (walked_arms or len(sidewalk_arms) < 2)):
            junctions.add(j)
            for k in range(len(arms)):
                mouth[(j, k)] = _mouth(j, k, arms, corner_at, new_nodes, frame, xy, to_node)

    def attach(way: Way) -> Way | None:
        """The way with its nodes on sidewalk roads moved to the corner it comes from."""
        refs = way.nodes
        if not any(r in arms_at for r in refs):
            return None
        out: list[int] = []
        for i, ref in enumerate(refs):
            if ref not in arms_at:
                out.append(ref)
                continue
            sides = []
            for k in (i - 1, i + 1):
                if 0 <= k < len(refs) and refs[k] != ref and refs[k] in nodes:
                    sides.append(_join_node(ref, refs[k], way, arms_at[ref], corner_at, mouth, xy, roads))
                else:
                    sides.append(None)
            before, after = sides
            if i == 0:
                before = None
            if i == len(refs) - 1:
                after = None
            pieces = [p for p in (before, after) if p is not None]
            if not pieces:
                out.append(ref)
                needed.add(ref)
                continue
            if before is not None and after is not None and before != after:
                # passes the road: through the road node (a crossing), or within one junction
                out.extend([before, ref, after])
                needed.add(ref)
            elif before is not None and after is None and i < len(refs) - 1:
                out.extend([before, ref])
                needed.add(ref)
            elif after is not None and before is None and i > 0:
                out.extend([ref, after])
                needed.add(ref)
            else:
                out.append(pieces[0])
        deduped = [r for k, r in enumerate(out) if k == 0 or out[k - 1] != r]
        return Way(way.id, deduped, dict(way.tags), dict(way.meta))

    for way in walk_ways.values():
        moved = attach(way)
        if moved is not None:
            replaced[way.id] = moved

    # crossings through road nodes (mid-block crossing nodes, footway joins, dead ends)
    for j, arms in arms_at.items():
        node = nodes[j]
        tagged = node.tags.get("highway") in ("crossing", "traffic_signals") or node.tags.get("crossing", "no") != "no"
        crossed = [roads[a.way].tags for a in arms if not _walked(roads[a.way].tags)]
        if j in junctions:
            signals = node.tags.get("highway") == "traffic_signals" or node.tags.get("crossing") == "traffic_signals"
            for k, arm in enumerate(arms):
                x_node = mouth[(j, k)]
                arm_tags = roads[arm.way].tags
                if not _walked(arm_tags):
                    kind = crossing_from_tags(node.tags if signals else {}, roads=[arm_tags], implicit=True)
                    new_nodes[x_node].tags.update(kind.to_tags())
                    result.crossing_nodes += 1
                ends = [c for c in (corner_at.get((j, _sector_right(k, len(arms)))), x_node,
                                    corner_at.get((j, _sector_left(k, len(arms))))) if c is not None]  # fmt: skip
                if len(ends) >= 2:
                    _crossing_way(ends, arm_tags, new_ways, new_id, result)
            if j in needed:
                kind = crossing_from_tags(node.tags, roads=crossed, implicit=not tagged)
                node_tags[j] = kind.to_tags()
                result.crossing_nodes += 1
                for k in range(len(arms)):
                    _crossing_way([j, mouth[(j, k)]], roads[arms[k].way].tags, new_ways, new_id, result)
            continue
        if not (tagged or j in needed or len(arms) == 1):
            continue
        ends = [corner_at[(j, k)] for k in range(_sector_count(arms)) if (j, k) in corner_at]
        if not ends:
            continue
        needed.add(j)
        if tagged or len(arms) == 2:
            kind = crossing_from_tags(node.tags, roads=crossed, implicit=not tagged)
            node_tags[j] = kind.to_tags()
            result.crossing_nodes += 1
        for c in ends:
            _crossing_way([c, j], roads[arms[0].way].tags, new_ways, new_id, result)

    result.data = _with(data, new_nodes, new_ways, replaced, node_tags)
    result.next_id = ids[0]
    return result


#: Tags that put a road on another level than the ground: its carriageway is not in the way.
_OTHER_LEVEL = ("bridge", "tunnel", "covered")
#: A corner whose middle lies more than this far inside a carriageway (metres) is not placed.
_INSIDE_TOLERANCE_M = 0.3


def _off_ground(tags: dict[str, str]) -> bool:
    """Whether a road is on a bridge, in a tunnel or on another layer."""
    return any(tags.get(k, "no") != "no" for k in _OTHER_LEVEL) or tags.get("layer", "0") not in ("0", "")


class _Carriageways:
    """The centrelines of the car roads at ground level, with their half widths (the sidewalk guard).

    A generated sidewalk must neither lie on a carriageway nor run across one: at a sharp bend or
    in the wedge between two roads meeting at a flat angle, the mitred corners (and the stretches
    between them) can land on the carriageway of the other road, and a route along them would
    cross it where no crossing is.
    """

    def __init__(self, roads: dict[int, Way], nodes: dict[int, Node], xy: Any) -> None:
        import shapely

        self._shapely = shapely
        lines: list[Any] = []
        half: list[float] = []
        for way in roads.values():
            if _off_ground(way.tags):
                continue
            width = _num(way.tags, "sgd:road:width", 6.0) / 2.0
            for u, v in itertools.pairwise([r for r in way.nodes if r in nodes]):
                if u != v:
                    lines.append(shapely.LineString([xy(u), xy(v)]))
                    half.append(width)
        self._lines = lines
        self._half = np.array(half)
        self._reach = float(self._half.max(initial=0.0))  # the widest half width: the query's radius
        self._tree = shapely.STRtree(lines)
        self._xy = xy

    def inside(self, node: int) -> bool:
        """Whether the (generated or OSM) node lies more than the tolerance inside any carriageway."""
        point = self._shapely.Point(self._xy(node))
        near = self._tree.query(point, predicate="dwithin", distance=self._reach)
        return any(self._lines[k].distance(point) < self._half[k] - _INSIDE_TOLERANCE_M for k in near.tolist())

    def crossed(self, a: int, b: int) -> bool:
        """Whether the straight stretch between two nodes crosses a road's centreline."""
        line = self._shapely.LineString([self._xy(a), self._xy(b)])
        return bool(self._tree.query(line, predicate="intersects").size)


def _drop_corners_on_carriageways(
    j: int,
    arms: list[_Arm],
    corner_at: dict[tuple[int, int], int],
    new_nodes: dict[int, Node],
    carriageways: _Carriageways,
) -> None:
    """Remove the corners of node ``j`` that lie on a carriageway (mitred into the next road).

    Their sidewalks end at the corners before; a footway meeting the road there joins the road
    node itself, which becomes a crossing node (crossed, priced, at the node).
    """
    for k in range(_sector_count(arms)):
        corner = corner_at.get((j, k))
        if corner is None:
            continue
        if carriageways.inside(corner):
            del corner_at[(j, k)]
            del new_nodes[corner]


#: OSM highway values of a way that can be a separately mapped sidewalk (not a cycle track).
_SIDEWALK_LIKE = frozenset({"footway", "path", "pedestrian"})
#: How far beyond the kerb a mapped footway along an assumed sidewalk's side may run (metres).
_MAPPED_SIDE_BAND_M = 12.0
#: The largest angle (degrees) between the road and a footway that runs along it.
_MAPPED_SIDE_ANGLE_DEG = 30.0
#: The share of the road's length along which a side must have such a footway to count as mapped.
_MAPPED_SIDE_SHARE = 0.5
#: The spacing of the sample points along the road (metres).
_MAPPED_SIDE_STEP_M = 3.0


def _mapped_sides_of_inferred(data: OsmData) -> dict[int, Way]:
    """Roads whose assumed sidewalks (``sgd:sidewalk:source=rule``) are already mapped as footways.

    A side along which a footway (``highway=footway|path|pedestrian``) runs, within 12 m beyond
    the kerb and within 30° of the road's direction, for at least half of the road's length, has
    its sidewalk mapped separately (what ``sidewalk=separate`` would say): no sidewalk is assumed
    there, or the mapped footway would get a second one beside it. Returns the roads whose sides
    change (``sgd:sidewalk`` narrowed; with no side left, ``sgd:walkable=no`` as for
    ``sidewalk=separate``, reason in ``sgd:sidewalk:mapped``).
    """
    nodes = data.nodes
    inferred = [
        w
        for w in data.ways.values()
        if w.tags.get("sgd:walkable") == "sidewalk" and w.tags.get("sgd:sidewalk:source") == "rule"
    ]
    if not inferred:
        return {}
    import shapely

    walks = [
        w
        for w in data.ways.values()
        if w.tags.get("sgd:orig:highway", w.tags.get("highway")) in _SIDEWALK_LIKE
        and w.tags.get("sgd:walkable") != "no"
        and not _is_car_road(w.tags)
    ]
    refs = sorted({r for w in [*inferred, *walks] for r in w.nodes if r in nodes})
    frame = LocalFrame.around(np.array([nodes[r].lat for r in refs]), np.array([nodes[r].lon for r in refs]))
    xs, ys = frame.to_xy(np.array([nodes[r].lat for r in refs]), np.array([nodes[r].lon for r in refs]))
    at = dict(zip(refs, zip(xs.tolist(), ys.tolist(), strict=True), strict=True))
    seg_a: list[tuple[float, float]] = []
    seg_b: list[tuple[float, float]] = []
    for w in walks:
        for u, v in itertools.pairwise([r for r in w.nodes if r in at]):
            if at[u] != at[v]:
                seg_a.append(at[u])
                seg_b.append(at[v])
    if not seg_a:
        return {}
    a, b = np.array(seg_a), np.array(seg_b)
    tree = shapely.STRtree(shapely.linestrings(np.stack([a, b], axis=1)))
    direction = (b - a) / np.linalg.norm(b - a, axis=1)[:, None]
    out: dict[int, Way] = {}
    for road in inferred:
        points = [at[r] for r in road.nodes if r in at]
        half = _num(road.tags, "sgd:road:width", 6.0) / 2.0
        covered, samples = _side_coverage(points, half, tree, direction)
        if not samples:
            continue
        left, right = _way_sides(road.tags)
        keep_left = left and covered["left"] < _MAPPED_SIDE_SHARE * samples
        keep_right = right and covered["right"] < _MAPPED_SIDE_SHARE * samples
        if (keep_left, keep_right) == (left, right):
            continue
        tags = dict(road.tags)
        mapped = [s for s, kept, had in (("left", keep_left, left), ("right", keep_right, right)) if had and not kept]
        tags["sgd:sidewalk:mapped"] = ";".join(mapped)
        if keep_left or keep_right:
            tags["sgd:sidewalk"] = "both" if keep_left and keep_right else ("left" if keep_left else "right")
        else:
            tags["sgd:walkable"] = "no"
            del tags["sgd:sidewalk"]
        out[road.id] = Way(road.id, list(road.nodes), tags, dict(road.meta))
    return out


def _side_coverage(
    points: list[tuple[float, float]], half: float, tree: Any, direction: NDArray[np.float64]
) -> tuple[dict[str, int], int]:
    """Per side of a road (its centreline ``points`` in metres, ``half`` its half width), how many
    of its sample points (one every ``_MAPPED_SIDE_STEP_M``) have a mapped footway beside them —
    a segment of ``tree`` (unit ``direction`` per segment) within the band beyond the kerb and
    within ``_MAPPED_SIDE_ANGLE_DEG`` of the road — and how many sample points there are."""
    import shapely

    cos_max = math.cos(math.radians(_MAPPED_SIDE_ANGLE_DEG))
    mid = half + _MAPPED_SIDE_BAND_M / 2.0
    covered = {"left": 0, "right": 0}
    samples = 0
    for p, q in itertools.pairwise(points):
        length = math.hypot(q[0] - p[0], q[1] - p[1])
        if length < 0.05:
            continue
        tx, ty = (q[0] - p[0]) / length, (q[1] - p[1]) / length
        steps = max(1, round(length / _MAPPED_SIDE_STEP_M))
        for k in range(steps):
            f = (k + 0.5) / steps
            cx, cy = p[0] + f * (q[0] - p[0]), p[1] + f * (q[1] - p[1])
            samples += 1
            for side, sign in (("left", 1.0), ("right", -1.0)):
                probe = shapely.Point(cx - sign * ty * mid, cy + sign * tx * mid)
                hits = tree.query(probe, predicate="dwithin", distance=_MAPPED_SIDE_BAND_M / 2.0)
                if any(abs(direction[h, 0] * tx + direction[h, 1] * ty) >= cos_max for h in hits.tolist()):
                    covered[side] += 1
    return covered, samples


def _passes(way: Way, node_id: int) -> bool:
    """Whether the way runs through the node (not only ends there)."""
    refs = way.nodes
    return any(r == node_id and 0 < i < len(refs) - 1 for i, r in enumerate(refs))


def _sector_count(arms: list[_Arm]) -> int:
    return 2 if len(arms) == 1 else len(arms)


def _sector_left(k: int, n: int) -> int:
    """The sector left of arm k (counter-clockwise after it)."""
    return 0 if n == 1 else k


def _sector_right(k: int, n: int) -> int:
    """The sector right of arm k (clockwise before it)."""
    return 1 if n == 1 else (k - 1) % n


def _offset(tags: dict[str, str], arm_forward: bool, arm_left: bool, default_sidewalk: float) -> tuple[float, bool]:
    """(distance of the sidewalk's middle from the road's centreline, whether that side has one)."""
    left, right = _way_sides(tags)
    way_left = arm_left == arm_forward
    present = left if way_left else right
    half_road = _num(tags, "sgd:road:width", 6.0) / 2.0
    width = _num(tags, f"sgd:sidewalk:{'left' if way_left else 'right'}:width", default_sidewalk)
    return half_road + width / 2.0, present


def _place_corners(
    j: int,
    jx: float,
    jy: float,
    arms: list[_Arm],
    roads: dict[int, Way],
    corner_at: dict[tuple[int, int], int],
    to_node: Any,
) -> None:
    n = len(arms)
    if n == 1:
        arm = arms[0]
        for k, sign, arm_left in ((0, 1.0, True), (1, -1.0, False)):
            dist, present = _offset(roads[arm.way].tags, arm.forward, arm_left, 2.0)
            if present:
                angle = arm.angle + sign * math.pi / 2
                corner_at[(j, k)] = to_node(jx + dist * math.cos(angle), jy + dist * math.sin(angle))
        return
    for k in range(n):
        a, b = arms[k], arms[(k + 1) % n]
        d1, p1 = _offset(roads[a.way].tags, a.forward, True, 2.0)
        d2, p2 = _offset(roads[b.way].tags, b.forward, False, 2.0)
        if not (p1 or p2):
            continue
        alpha = (b.angle - a.angle) % (2 * math.pi)
        if alpha <= 1e-9:
            alpha = 2 * math.pi
        half = alpha / 2
        dist = ((d1 + d2) / 2.0) / max(math.sin(half), 1.0 / _MITRE_LIMIT)
        # not beyond the far end of a short arm (a node a few metres on)
        along = math.cos(half)
        if along > 1e-6:
            dist = min(dist, 0.9 * min(a.length, b.length) / along)
        angle = a.angle + half
        corner_at[(j, k)] = to_node(jx + dist * math.cos(angle), jy + dist * math.sin(angle))


def _mouth(
    j: int,
    k: int,
    arms: list[_Arm],
    corner_at: dict[tuple[int, int], int],
    new_nodes: dict[int, Node],
    frame: LocalFrame,
    xy: Any,
    to_node: Any,
) -> int:
    """The node on arm k of junction j between its two corners (where the arm is crossed)."""
    jx, jy = xy(j)
    arm = arms[k]
    ux, uy = math.cos(arm.angle), math.sin(arm.angle)
    along = 1.0
    for sector in (_sector_left(k, len(arms)), _sector_right(k, len(arms))):
        c = corner_at.get((j, sector))
        if c is None:
            continue
        cx, cy = frame.to_xy(np.array([new_nodes[c].lat]), np.array([new_nodes[c].lon]))
        along = max(along, (float(cx[0]) - jx) * ux + (float(cy[0]) - jy) * uy)
    along = min(along, 0.45 * arm.length)
    return int(to_node(jx + along * ux, jy + along * uy))


def _join_node(
    j: int,
    other: int,
    way: Way,
    arms: list[_Arm],
    corner_at: dict[tuple[int, int], int],
    mouth: dict[tuple[int, int], int],
    xy: Any,
    roads: dict[int, Way],
) -> int | None:
    """Where the segment j–other of a walkable way joins at road node j: a corner, a mouth or None."""
    if way.id in roads:
        # a road walked on its carriageway: at the mouth of its own arm
        for k, arm in enumerate(arms):
            if arm.way == way.id and arm.neighbour == other:
                return mouth.get((j, k))
        return None
    jx, jy = xy(j)
    ox, oy = xy(other)
    angle = math.atan2(oy - jy, ox - jx)
    n = len(arms)
    if n == 1:
        rel = (angle - arms[0].angle) % (2 * math.pi)
        if rel < 1e-6:
            return None  # along the road itself
        return corner_at.get((j, 0 if rel < math.pi else 1))
    for k in range(n):
        start = arms[k].angle
        span = (arms[(k + 1) % n].angle - start) % (2 * math.pi) or 2 * math.pi
        if 0 < (angle - start) % (2 * math.pi) < span:
            return corner_at.get((j, k))
    return None  # exactly along an arm


def _flush(
    chain: list[int], road: Way, side: str, new_ways: dict[int, Way], new_id: Any, result: SidewalkExpansion
) -> None:
    if len(chain) < 2:
        return
    tags = road.tags
    way_tags = {
        "highway": "footway",
        "footway": "sidewalk",
        "surface": tags.get("sgd:sidewalk:surface", "paving_stones"),
        "width": format_number(_num(tags, f"sgd:sidewalk:{side}:width", 2.0)),
        "slope": tags.get("sgd:sidewalk:slope", "0"),
        "hazard": tags.get("sgd:sidewalk:hazard", "0"),
        "sgd:source:width": "sidewalk",
        "sgd:sidewalk_of": str(road.id),
        "sgd:side": side,
    }
    if tags.get("sgd:sidewalk:source") == "rule":
        way_tags["sgd:inferred"] = "yes"  # assumed by roads.untagged_sidewalks, not mapped
    if tags.get("name"):
        way_tags["name"] = tags["name"]
    if tags.get("sgd:closed") == "yes":
        way_tags.update({k: v for k, v in tags.items() if k.startswith("sgd:closed")})
    way_id = new_id()
    new_ways[way_id] = Way(way_id, list(chain), way_tags, {})
    result.sidewalk_ways += 1


def _crossing_way(
    refs: list[int], road_tags: dict[str, str], new_ways: dict[int, Way], new_id: Any, result: SidewalkExpansion
) -> None:
    way_tags = {
        "highway": "footway",
        "footway": "crossing",
        "surface": "asphalt",
        "width": _CROSSING_WIDTH,
        "slope": "0",
        "hazard": "0",
        "sgd:source:width": "crossing",
        # no name: the instruction names the crossed road ("cross Steindamm at the signal")
    }
    way_id = new_id()
    new_ways[way_id] = Way(way_id, list(refs), way_tags, {})
    result.crossing_ways += 1


def _with(
    data: OsmData,
    new_nodes: dict[int, Node],
    new_ways: dict[int, Way],
    replaced: dict[int, Way],
    node_tags: dict[int, dict[str, str]],
) -> OsmData:
    if not (new_nodes or new_ways or replaced or node_tags):
        return data
    out = OsmData(header=OsmHeader(attrs=dict(data.header.attrs), bounds=data.header.bounds))
    out.nodes = dict(data.nodes)
    for node_id, tags in node_tags.items():
        n = out.nodes[node_id]
        out.nodes[node_id] = Node(n.id, n.lat, n.lon, {**n.tags, **tags}, n.meta)
    out.nodes.update(new_nodes)
    out.ways = dict(data.ways)
    out.ways.update(replaced)
    out.ways.update(new_ways)
    out.relations = data.relations
    return out

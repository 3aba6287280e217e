"""A computed route: its figures (length, walking time P-7, cost), how it keeps right (P-4),
turn-by-turn instructions, and its representations (text, JSON, GeoJSON, GPX, a plot).

JSON schema ``sgd.route/1`` (what :meth:`Route.to_json` returns)::

    {"schema": "sgd.route/1",
     "profile": "default",
     "from": {"query": "53.5537574,10.0240248", "label": …, "node": 123, "lat": …, "lon": …, "snap_m": 0.4,
              "door": {"lat": …, "lon": …, "distance_m": 0.7} or null},   # the door a start address leaves by
     "to":   {"query": "Berliner Tor 21", "label": "Berliner Tor 21", "kind": "address|station|bank|…|position|node",
              "node": 313339524, "lat": …, "lon": …,      # where the route ends (on the split edge)
              "door": {"lat": …, "lon": …, "side": "left|right|ahead|behind", "distance_m": 1.2} or null},
     "length_m": 412.3, "duration_s": 458.1, "cost": 398.2, "walking_speed_m_s": 0.9,
     "right_share": 0.97,                       # of the length on ways with lanes, on the right half
     "waypoints": [{"node": id, "lat": …, "lon": …, "kind": "centre|interpolated|lane"}, …],
     "segments": [{"from": id, "to": id, "length_m": …, "kind": "centre|lane|link|ring", "side": "right|left|centre",
                   "highway": …, "surface": …, "width": …, "slope": …, "hazard": …, "name": …, "cost": …}, …],
     "instructions": [{"type": "depart|turn|continue|surface|kerb|barrier|steps|crossing|arrive",
                       "distance_m": metres since the previous instruction, "at_m": metres from the start,
                       "node": id, "lat": …, "lon": …, "modifier": "left|slight left|…" or null,
                       "text": "…"}, …],
     "gaps": [{"lat": …, "lon": …, "width_m": 1.2}, …],   # known narrow gaps passed (sgd.map.passages)
     "at": "2026-12-13T10:00:00Z"}
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any

import numpy as np

from sgd.geo import LocalFrame
from sgd.map.draw import draw_graph, new_figure, plot_format, save_figure
from sgd.map.graph import EDGE_CENTRE, EDGE_LANE, EDGE_LINK, EDGE_RING, NODE_LANE, NavGraph
from sgd.routing.costs import EdgeCosts
from sgd.routing.instructions import format_decimal, format_duration, instructions_for_route, text_for
from sgd.routing.profiles import Profile
from sgd.routing.spatial import LocalPolynomial

if TYPE_CHECKING:
    from sgd.fileio import PathLike
    from sgd.routing.instructions import Instruction
    from sgd.routing.places import Foot, Snap

__all__ = ["LaneChange", "Route", "find_spurs", "route_geojson", "route_gpx", "route_text"]

_NODE_KINDS = ("centre", "interpolated", "lane")
_SEGMENT_CACHE_MAX = 200_000  # edges whose JSON a graph keeps (a few hundred bytes each)
_EDGE_KINDS = ("centre", "lane", "link", "ring")


@dataclass(frozen=True, slots=True)
class LaneChange:
    """A move across the way: from one side (or the centre) to another."""

    at: int  # index in the path where the move starts
    anchor: int  # the centreline node it happens at
    from_side: int
    to_side: int
    reason: str | None  # junction, barrier, closure, start, end, turn — None = needless


@dataclass
class Route:
    """A route on a graph (node indices ``path``), with its figures."""

    graph: NavGraph
    profile: Profile
    path: list[int]
    edges: list[int]
    cost: float
    start: Snap
    dest: Snap
    at: float
    costs: EdgeCosts = field(repr=False)
    #: share of the first edge behind the start (the start lies on it: the edge split there)
    head_skip: float = 0.0
    #: share of the last edge walked (the end lies on it)
    tail_keep: float = 1.0
    start_foot: Foot | None = None
    end_foot: Foot | None = None

    @classmethod
    def from_path(
        cls,
        graph: NavGraph,
        costs: EdgeCosts,
        profile: Profile,
        path: list[int],
        cost: float,
        start: Snap,
        dest: Snap,
        *,
        at: float,
        head_skip: float = 0.0,
        tail_keep: float = 1.0,
        start_foot: Foot | None = None,
        end_foot: Foot | None = None,
    ) -> Route:
        edges = graph.edges_along(path)
        return cls(
            graph, profile, path, edges, float(cost), start, dest, at, costs, head_skip, tail_keep, start_foot, end_foot
        )

    # -- figures -------------------------------------------------------------------------

    @property
    def length_m(self) -> float:
        if not self.edges:
            return 0.0
        lengths = self.graph.length[self.edges]
        if len(self.edges) == 1:
            return float(lengths[0]) * (self.tail_keep - self.head_skip)
        return float(lengths.sum() - lengths[0] * self.head_skip - lengths[-1] * (1.0 - self.tail_keep))

    def start_point(self) -> tuple[float, float]:
        """(x, y) where the route begins, in the graph's frame (on the first edge when split)."""
        return self._point(0, self.head_skip)

    def end_point(self) -> tuple[float, float]:
        """(x, y) where the route ends, in the graph's frame (on the last edge when split)."""
        if not self.edges:
            return float(self.graph.x[self.path[-1]]), float(self.graph.y[self.path[-1]])
        return self._point(len(self.path) - 2, self.tail_keep)

    def _point(self, k: int, share: float) -> tuple[float, float]:
        g = self.graph
        if len(self.path) < 2:
            return float(g.x[self.path[0]]), float(g.y[self.path[0]])
        u, v = self.path[k], self.path[k + 1]
        return (
            float(g.x[u] + share * (g.x[v] - g.x[u])),
            float(g.y[u] + share * (g.y[v] - g.y[u])),
        )

    def door(self) -> dict[str, Any] | None:
        """The door the route ends in front of: its position, the side it is on as the user walks
        in (``left``, ``right``, ``ahead``) and how far it is from the end; None when not known."""
        foot = self.end_foot
        if foot is None or foot.door is None:
            return None
        g = self.graph
        ex, ey = self.end_point()
        dx, dy = foot.door[0] - ex, foot.door[1] - ey
        distance = math.hypot(dx, dy)
        # the direction of the last metres walked
        k = len(self.path) - 1
        px, py = ex, ey
        while k >= 0 and math.hypot(px - ex, py - ey) < 1.0:
            px, py = float(g.x[self.path[k]]), float(g.y[self.path[k]])
            k -= 1
        hx, hy = ex - px, ey - py
        side = "ahead"
        if distance >= 0.3 and math.hypot(hx, hy) > 1e-6:
            cross = hx * dy - hy * dx
            along = hx * dx + hy * dy
            angle = math.degrees(math.atan2(cross, along))  # left > 0
            side = "ahead" if abs(angle) < 30 else "behind" if abs(angle) > 150 else "left" if angle > 0 else "right"
        lat, lon = _to_latlon(g, foot.door[0], foot.door[1])
        return {
            "lat": round(lat, 7),
            "lon": round(lon, 7),
            "side": side,
            "distance_m": round(distance, 1),
        }

    def start_door(self) -> dict[str, Any] | None:
        """The door the route leaves by (a start address): its position and how far it is from
        the route's first point; None when the start is not a door. The drive places a robot
        leaving it where its footprint keeps clear of the door's wall
        (:func:`sgd.drive.doorway.door_start`)."""
        foot = self.start_foot
        if foot is None or foot.door is None:
            return None
        sx, sy = self.start_point()
        lat, lon = _to_latlon(self.graph, foot.door[0], foot.door[1])
        distance = math.hypot(foot.door[0] - sx, foot.door[1] - sy)
        return {"lat": round(lat, 7), "lon": round(lon, 7), "distance_m": round(distance, 1)}

    @property
    def duration_s(self) -> float:
        """Expected walking time (P-7): length at the profile's walking speed."""
        return self.length_m / self.profile.walking_speed

    def right_share(self) -> float:
        """Of the length on ways with lanes, the share walked on the right half (P-4).

        Ways with lanes are lane edges and centreline edges of ways wider than the lane
        threshold; sideways moves (links, rings) are not counted. 1.0 when the route has
        no such stretch.
        """
        g = self.graph
        e = np.asarray(self.edges, dtype=np.int64)
        if e.size == 0:
            return 1.0
        kind = g.edge_kind[e]
        lanes_here = self._ways_with_lanes(e, np.asarray(self.path[:-1], dtype=np.int64))
        counted = (kind == EDGE_LANE) | ((kind == EDGE_CENTRE) & lanes_here)
        total = float(g.length[e][counted].sum())
        if total <= 0:
            return 1.0
        right = float(g.length[e][(kind == EDGE_LANE) & (g.side[e] < 0)].sum())
        return right / total

    def _ways_with_lanes(self, e: np.ndarray[Any, Any], src: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
        """Centre edges whose endpoints both have lane nodes (their way is wide enough); src = their sources."""
        g = self.graph
        has_lanes = g.__dict__.get("_has_lanes")  # per graph, not per route: a server makes many routes
        if has_lanes is None:
            has_lanes = np.zeros(g.n_nodes, dtype=bool)
            has_lanes[g.anchor[g.kind == NODE_LANE]] = True
            g.__dict__["_has_lanes"] = has_lanes
        return has_lanes[src] & has_lanes[g.target[e]]  # type: ignore[no-any-return]

    def lane_changes(self) -> list[LaneChange]:
        """Every move between sides of the way, with the reason it is needed (or None)."""
        g = self.graph
        kinds = [int(g.edge_kind[e]) for e in self.edges]
        sides = [int(g.side[e]) if k == EDGE_LANE else 0 for e, k in zip(self.edges, kinds, strict=True)]
        centre_degree = self._centre_degree()
        changes: list[LaneChange] = []
        current: int | None = None  # side of the last along-way edge
        last_along = -1
        for i, kind in enumerate(kinds):
            if kind in (EDGE_LINK, EDGE_RING):
                continue
            side = sides[i]
            if current is not None and side != current:
                anchor = int(g.anchor[self.path[i]])
                reason = self._lane_change_reason(last_along, i, anchor, centre_degree)
                changes.append(LaneChange(i, anchor, current, side, reason))
            current = side
            last_along = i
        return changes

    def _centre_degree(self) -> np.ndarray[Any, Any]:
        g = self.graph
        centre = g.edge_kind == EDGE_CENTRE
        return np.bincount(g.source()[centre], minlength=g.n_nodes)

    def _lane_change_reason(self, before: int, after: int, anchor: int, degree: np.ndarray[Any, Any]) -> str | None:
        g = self.graph
        if before <= 1 or after >= len(self.edges) - 2:
            return "start" if before <= 1 else "end"
        anchors = {int(g.anchor[self.path[j]]) for j in range(before, after + 2)}
        if any(degree[a] >= 3 or degree[a] == 1 for a in anchors):
            return "junction"
        # a barrier or closure within one step along the way, or a closed lane ahead
        near = set(anchors)
        for a in list(anchors):
            near.update(int(v) for v in g.neighbours(a))
        if any(g.barrier[a] > 0 for a in near):
            return "barrier"
        if any(g.node_closure[a] >= 0 for a in near):
            return "closure"
        e_in, e_out = self.edges[before], self.edges[after]
        turn = _turn(g, e_in, e_out)
        if abs(turn) > math.radians(30):
            return "turn"
        for j in range(max(0, before - 2), min(len(self.edges), after + 3)):
            if g.edge_closure[self.edges[j]] >= 0 or not np.isfinite(self.costs.cost[self.edges[j]]):
                return "closure"
        return None

    def spurs(self, *, min_m: float = 5.0) -> list[tuple[int, float]]:
        """Out-and-back stretches: places of the way the route comes back to after walking
        ``min_m`` or more (thesis §9.2's needless jinks). Each as (the centreline node id it
        returns to, metres walked in between); empty for a route without one.

        A place is a centreline node (a lane node stands for its way's node beside it), so
        moving across the way is not a spur, while walking into a dead end and back is.
        """
        return find_spurs(self.graph, self.path, self.edges, min_m=min_m)

    # -- instructions ----------------------------------------------------------------------

    def instructions(self, *, lang: str = "en") -> list[Instruction]:

        return instructions_for_route(self, lang=lang)

    # -- representations -------------------------------------------------------------------

    def _place(self, snap: Snap, index: int, point: tuple[float, float] | None = None) -> dict[str, Any]:
        g = self.graph
        if point is None:
            lat, lon = float(g.lat[index]), float(g.lon[index])
        else:
            lat, lon = _to_latlon(g, point[0], point[1])
            lat, lon = round(lat, 8), round(lon, 8)
        return {
            "query": snap.place.text,
            "label": snap.label,
            "kind": snap.kind,
            "node": int(g.node_id[index]),
            "lat": lat,
            "lon": lon,
            "snap_m": round(snap.distance_m, 2),
        }

    def _segments_json(self) -> list[dict[str, Any]]:
        """One dict per step. What depends only on the edge is built once per graph and copied
        out (a map server answers many routes over the same edges); the cost is added per route."""
        g = self.graph
        cache: dict[int, dict[str, Any]] = g.__dict__.setdefault("_segment_json", {})
        missing = [e for e in dict.fromkeys(self.edges) if e not in cache]
        if missing:
            e = np.asarray(missing, dtype=np.int64)
            src = np.searchsorted(g.indptr, e, side="right") - 1
            columns = zip(
                missing,
                g.node_id[src].tolist(),
                g.node_id[g.target[e]].tolist(),
                g.length[e].tolist(),
                g.edge_kind[e].tolist(),
                g.side[e].tolist(),
                g.highway[e].tolist(),
                g.surface[e].tolist(),
                g.width[e].tolist(),
                g.slope[e].tolist(),
                g.hazard[e].tolist(),
                g.way_name[e].tolist(),
                strict=True,
            )
            built = {
                edge: {
                    "from": source,
                    "to": target,
                    "length_m": round(length, 3),
                    "kind": _EDGE_KINDS[kind],
                    "side": "right" if side < 0 else "left" if side > 0 else "centre",
                    "highway": g.highway_names[highway] or None,
                    "surface": g.surface_names[surface] or None,
                    "width": _num(width),
                    "slope": _num(slope),
                    "hazard": _num(hazard),
                    "name": g.way_names[name] or None,
                }
                for edge, source, target, length, kind, side, highway, surface, width, slope, hazard, name in columns
            }
            if len(cache) + len(built) <= _SEGMENT_CACHE_MAX:  # bounded for big maps
                cache.update(built)
            else:
                cache = {**cache, **built}
        costs = self.costs.cost[np.asarray(self.edges, dtype=np.int64)].tolist()
        return [{**cache[e], "cost": round(c, 4)} for e, c in zip(self.edges, costs, strict=True)]

    def to_json(self, *, lang: str = "en") -> dict[str, Any]:
        g = self.graph
        p = np.asarray(self.path, dtype=np.int64)
        # columns fetched at once: numpy scalars one by one are slow, and a map server does this a lot
        waypoints = [
            {"node": node, "lat": lat, "lon": lon, "kind": _NODE_KINDS[kind]}
            for node, lat, lon, kind in zip(
                g.node_id[p].tolist(), g.lat[p].tolist(), g.lon[p].tolist(), g.kind[p].tolist(), strict=True
            )
        ]
        segments = self._segments_json()
        start = end = None
        if self.head_skip > 0.0 and len(self.path) >= 2:
            start = self.start_point()
            waypoints[0] = {**waypoints[0], **self._latlon(start), "kind": "split"}
        if self.tail_keep < 1.0 and len(self.path) >= 2:
            end = self.end_point()
            waypoints[-1] = {**waypoints[-1], **self._latlon(end), "kind": "split"}
        if segments and (self.head_skip > 0.0 or self.tail_keep < 1.0):
            # the split edges are walked in part
            segments = [dict(seg) for seg in segments]
            first, last = segments[0], segments[-1]
            if len(segments) == 1:
                first["length_m"] = round(first["length_m"] * (self.tail_keep - self.head_skip), 3)
            else:
                first["length_m"] = round(first["length_m"] * (1.0 - self.head_skip), 3)
                last["length_m"] = round(last["length_m"] * self.tail_keep, 3)
        to = self._place(self.dest, self.path[-1], end)
        to["door"] = self.door()
        source = self._place(self.start, self.path[0], start)
        source["door"] = self.start_door()
        return {
            "schema": "sgd.route/1",
            "profile": self.profile.name,
            "from": source,
            "to": to,
            "length_m": round(self.length_m, 2),
            "duration_s": round(self.duration_s, 1),
            "walking_speed_m_s": self.profile.walking_speed,
            "cost": round(self.cost, 4),
            "right_share": round(self.right_share(), 4),
            "at": datetime.fromtimestamp(self.at, tz=UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "waypoints": waypoints,
            "segments": segments,
            "instructions": [ins.to_json() for ins in self.instructions(lang=lang)],
            "gaps": self.gaps(),
        }

    def gaps(self) -> list[dict[str, float]]:
        """The narrow gaps the map knows (``graph.meta["gaps"]``) that the route passes: the
        gap's node on the way's centre line and its clear width, once each, in order."""
        g = self.graph
        known = g.meta.get("gaps") or []
        if not known or not self.path:
            return []
        index_of = g._id_index()
        width = {index_of[int(n)]: float(w) for n, w in known if int(n) in index_of}
        out: list[dict[str, float]] = []
        for a in dict.fromkeys(int(v) for v in g.anchor[np.asarray(self.path, dtype=np.int64)]):
            if a in width:
                out.append({"lat": float(g.lat[a]), "lon": float(g.lon[a]), "width_m": round(width[a], 3)})
        return out

    def _latlon(self, point: tuple[float, float]) -> dict[str, float]:
        lat, lon = _to_latlon(self.graph, point[0], point[1])
        return {"lat": round(lat, 8), "lon": round(lon, 8)}

    def to_geojson(self, *, lang: str = "en") -> dict[str, Any]:
        return route_geojson(self.to_json(lang=lang))

    def to_gpx(self, *, lang: str = "en") -> str:
        return route_gpx(self.to_json(lang=lang))

    def summary_text(self, *, lang: str = "en") -> str:
        return route_text(self.to_json(lang=lang), lang=lang)

    def plot(self, path: PathLike) -> None:
        """The route over the map, as PNG or SVG."""

        plot_format(path)
        g = self.graph
        fig, ax = new_figure()
        draw_graph(ax, g)
        xs, ys = g.x[self.path], g.y[self.path]
        ax.plot(xs, ys, color="tab:red", linewidth=2.5, zorder=7, label=f"route ({self.length_m:.0f} m)")
        ax.scatter([xs[0]], [ys[0]], s=80, c="tab:green", zorder=8, label=f"start: {self.start.label}")
        ax.scatter([xs[-1]], [ys[-1]], s=80, c="tab:red", marker="s", zorder=8, label=f"destination: {self.dest.label}")
        pad = 30.0
        ax.set_xlim(xs.min() - pad, xs.max() + pad)
        ax.set_ylim(ys.min() - pad, ys.max() + pad)
        ax.set_title(f"{self.start.label} → {self.dest.label} · profile {self.profile.name}")
        ax.legend(loc="upper right", fontsize="small", markerscale=1.5)
        fig.text(0.01, 0.005, "map data © OpenStreetMap contributors, ODbL", fontsize=7, color="0.4")
        save_figure(fig, path)


# -- representations of the JSON document (also of a route a map server sent) --------------------


def route_geojson(doc: Mapping[str, Any]) -> dict[str, Any]:
    """A ``sgd.route/1`` document as GeoJSON: the line, and a point per instruction."""
    line = {
        "type": "Feature",
        "geometry": {"type": "LineString", "coordinates": [[w["lon"], w["lat"]] for w in doc["waypoints"]]},
        "properties": {k: doc[k] for k in ("profile", "length_m", "duration_s", "cost", "right_share", "from", "to")},
    }
    points = [
        {
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": [ins["lon"], ins["lat"]]},
            "properties": {k: v for k, v in ins.items() if k not in ("lat", "lon")},
        }
        for ins in doc["instructions"]
    ]
    door = doc["to"].get("door")
    if door:
        points.append(
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": [door["lon"], door["lat"]]},
                "properties": {"type": "door", "kind": doc["to"].get("kind"), "side": door["side"],
                               "distance_m": door["distance_m"], "label": doc["to"]["label"]},
            }
        )  # fmt: skip
    return {"type": "FeatureCollection", "features": [line, *points]}


def route_gpx(doc: Mapping[str, Any]) -> str:
    """A ``sgd.route/1`` document as GPX 1.1: a waypoint per instruction and the track."""
    from xml.sax.saxutils import escape

    name = escape(f"{doc['from']['label']} → {doc['to']['label']}")
    lines = [
        "<?xml version='1.0' encoding='UTF-8'?>",
        '<gpx version="1.1" creator="sgd" xmlns="http://www.topografix.com/GPX/1/1">',
        f"  <metadata><name>{name}</name><desc>map data © OpenStreetMap contributors, ODbL</desc></metadata>",
    ]
    for ins in doc["instructions"]:
        lines.append(
            f'  <wpt lat="{ins["lat"]:.8f}" lon="{ins["lon"]:.8f}"><name>{escape(ins["text"])}</name><type>{escape(ins["type"])}</type></wpt>'
        )
    lines.append(f"  <trk><name>{name}</name><desc>{escape(doc['profile'])}</desc><trkseg>")
    lines.extend(f'    <trkpt lat="{w["lat"]:.8f}" lon="{w["lon"]:.8f}" />' for w in doc["waypoints"])
    lines.append("  </trkseg></trk>")
    lines.append("</gpx>")
    return "\n".join(lines) + "\n"


def route_text(doc: Mapping[str, Any], *, lang: str = "en") -> str:
    """A ``sgd.route/1`` document as the text ``sgd route`` prints: title, figures, instructions."""

    t = text_for(lang)
    lines = [
        t["title"].format(dest=doc["to"]["label"], profile=doc["profile"]),
        t["figures"].format(
            length=f"{doc['length_m']:.0f}",
            duration=format_duration(doc["duration_s"], lang=lang),
            speed=format_decimal(doc["walking_speed_m_s"], "g", lang=lang),
            cost=format_decimal(doc["cost"], ".1f", lang=lang),
            right=f"{doc['right_share'] * 100:.0f}",
        ),
    ]
    for number, ins in enumerate(doc["instructions"], start=1):
        lines.append(f"{number:3d}. {ins['text']}")
    return "\n".join(lines) + "\n"


def _frame_of(g: NavGraph) -> LocalFrame:
    """The graph's local frame, built once per graph (a pyproj transformer is slow to make)."""
    frame = g.__dict__.get("_local_frame")
    if frame is None:
        frame = g.__dict__["_local_frame"] = LocalFrame(*g.origin)
    return frame  # type: ignore[no-any-return]


#: The inverse polynomial (x, y → lat, lon) is used only where it matches pyproj to 1e-10° (0.01 mm).
_INVERSE_TOLERANCE_DEG = 1e-10


def _to_latlon(g: NavGraph, x: float, y: float) -> tuple[float, float]:
    """A point of the graph's metric frame in degrees.

    A cubic polynomial fitted to the graph's own nodes (:class:`LocalPolynomial`, the inverse of
    the fit snapping uses) where it is exact; pyproj elsewhere. A route's ends are not nodes, and
    pyproj costs ~0.5 s to import and set up — a third of a cold ``sgd route`` on the park.
    """
    fitted = g.__dict__.get("_inverse_fit", False)
    if fitted is False:
        fitted = g.__dict__["_inverse_fit"] = LocalPolynomial.fit(
            g.x, g.y, g.lat, g.lon, tolerance_m=_INVERSE_TOLERANCE_DEG
        )
    if fitted is not None:
        latlon = fitted.to_xy(x, y)  # the fit maps its first pair of inputs to its second
        if latlon is not None:
            return latlon
    lat, lon = _frame_of(g).to_latlon([x], [y])
    return float(lat[0]), float(lon[0])


def _num(value: Any) -> float | None:
    number = float(value)
    return round(number, 4) if math.isfinite(number) else None


def _heading(g: NavGraph, e: int) -> float:
    u = _edge_source(g, e)
    v = int(g.target[e])
    return math.atan2(float(g.y[v] - g.y[u]), float(g.x[v] - g.x[u]))


def _edge_source(g: NavGraph, e: int) -> int:
    return int(np.searchsorted(g.indptr, e, side="right") - 1)


def _turn(g: NavGraph, e_in: int, e_out: int) -> float:
    """Signed turn (radians, left > 0) from edge e_in to edge e_out."""
    d = _heading(g, e_out) - _heading(g, e_in)
    return (d + math.pi) % (2 * math.pi) - math.pi


def find_spurs(
    graph: NavGraph, path: Sequence[int], edges: Sequence[int], *, min_m: float = 5.0
) -> list[tuple[int, float]]:
    """The out-and-back stretches of a node ``path`` over ``edges`` (see :meth:`Route.spurs`):
    (centreline node id returned to, metres walked in between) for each of ``min_m`` or more."""
    g = graph
    anchors = [int(a) for a in g.anchor[np.asarray(path, dtype=np.int64)]] if len(path) else []
    walked = [0.0]
    for e in edges:
        walked.append(walked[-1] + float(g.length[e]))
    first_seen: dict[int, int] = {}
    found: list[tuple[int, float]] = []
    for k, a in enumerate(anchors):
        if a in first_seen:
            between = walked[k] - walked[first_seen[a]]
            if between >= min_m:
                found.append((int(g.node_id[a]), round(between, 1)))
        first_seen[a] = k
    return found

"""Issue 18's acceptance on a real city extract: connected, direct, roads crossed only where one can.

One implementation for every city the tests hold sgd to (Monaco, the Paris clip): the figures of
docs/cities.md come from these functions.

- :func:`build_city` — the real pipeline (augment → mesh) on an extract.
- :func:`largest_part_share` — street addresses with a node in the largest walkable part.
- :func:`sample_address_pairs` — seeded pairs of street addresses in that part.
- :func:`walk_ratio_p50` — p50 of the shortest walkable path ÷ straight line for the pairs.
- :func:`profile_route_ratios` — the same for the routes a profile chooses (its costs and limits).
- :func:`street_network_ratio_p50` — the same on every ``highway`` way of the raw OSM data.
- :func:`find_bad_road_crossings` — routes whose edges cross a road that is not walked anywhere
  but at a crossing node, a node of the road (a junction), or another level.
"""

from __future__ import annotations

import itertools
import logging
import random
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import dijkstra

from sgd.geo import LocalFrame, geodesic_distance_m
from sgd.map.addresses import AddressEntry
from sgd.map.augment import AugmentRules, augment_osm
from sgd.map.graph import NavGraph
from sgd.map.mesh import MeshConfig, MeshResult, mesh_osm
from sgd.osm.io import read_osm
from sgd.osm.model import OsmData
from sgd.routing.profiles import Profile
from sgd.routing.router import Router

#: Tags that put a way on another level: crossing it is not crossing the road.
OTHER_LEVEL = ("bridge", "tunnel", "layer", "covered")

Pair = tuple[int, int]


def build_city(path: Path, *, name: str, rules: AugmentRules | None = None) -> tuple[OsmData, MeshResult]:
    """The extract through ``augment_osm`` and ``mesh_osm`` (the shipped rules unless ``rules``;
    the address warnings muted)."""
    logging.getLogger("sgd.map.addresses").setLevel(logging.ERROR)
    augmented = augment_osm(read_osm(path), rules=rules).data
    return augmented, mesh_osm(augmented, config=MeshConfig(name=name))


def _largest(graph: NavGraph) -> tuple[np.ndarray, int]:
    labels = graph.components()
    return labels, int(np.bincount(labels).argmax())


def street_addresses(result: MeshResult) -> list[AddressEntry]:
    """The street addresses (named places are issue 16's) that have a routable node."""
    return [e for e in result.addresses if e.kind == "address" and e.nodes]


def largest_part_share(result: MeshResult) -> tuple[list[AddressEntry], list[AddressEntry]]:
    """(street addresses, those with a node in the largest walkable part)."""
    g = result.graph
    labels, largest = _largest(g)
    entries = street_addresses(result)
    inside = [e for e in entries if any(labels[g.index_of(n)] == largest for n in e.nodes)]
    return entries, inside


def sample_address_pairs(result: MeshResult, *, n: int = 200, seed: int = 18) -> list[Pair]:
    """``n`` seeded pairs of street addresses in the largest part (each address's first node
    there), distinct pairs of distinct nodes — every pair when there are no more than ``n``.

    Addresses often share a node (the house numbers of one building, a node on its way), so the
    pairs are drawn from the distinct nodes: drawing addresses would give the same pair again and
    again, and pairs of one node (no straight line) that cannot be measured."""
    g = result.graph
    labels, largest = _largest(g)
    nodes: dict[int, None] = {}
    for entry in street_addresses(result):
        inside = [node for node in entry.nodes if labels[g.index_of(node)] == largest]
        if inside:
            nodes.setdefault(inside[0])
    every = list(itertools.combinations(nodes, 2))
    if len(every) <= n:
        return every
    return random.Random(seed).sample(every, n)


def _ratios(matrix: csr_matrix, ends: Sequence[tuple[int, int, float]]) -> list[float]:
    """Shortest path ÷ straight line for (source index, target index, straight metres)."""
    sources = sorted({s for s, _, _ in ends})
    row = {v: k for k, v in enumerate(sources)}
    dist = dijkstra(matrix, indices=sources)
    return [
        float(dist[row[s], t] / straight) for s, t, straight in ends if straight > 1.0 and np.isfinite(dist[row[s], t])
    ]


def _straight_m(g: NavGraph, a: int, b: int) -> float:
    i, j = g.index_of(a), g.index_of(b)
    return float(geodesic_distance_m(g.lat[i], g.lon[i], g.lat[j], g.lon[j]))


def walk_ratios(result: MeshResult, pairs: Iterable[Pair]) -> list[float]:
    """Shortest walkable path (every edge of the graph, steps included) ÷ straight line, per pair."""
    g = result.graph
    walk = csr_matrix((g.length, g.target, g.indptr), shape=(g.n_nodes, g.n_nodes))
    return _ratios(walk, [(g.index_of(a), g.index_of(b), _straight_m(g, a, b)) for a, b in pairs])


def walk_ratio_p50(result: MeshResult, pairs: Sequence[Pair]) -> float:
    return float(np.median(walk_ratios(result, pairs)))


def profile_route_ratios(result: MeshResult, pairs: Iterable[Pair], *, profile: Profile) -> tuple[list[float], int]:
    """(route length ÷ straight line of each pair ``profile`` routes, pairs it finds no route for).

    The route is the profile's cheapest (its costs and hard limits: the default profile does not
    take steps), not the shortest path; its length is what the user walks."""
    from sgd.routing.router import NoRouteError

    g = result.graph
    router = Router(g)
    ratios: list[float] = []
    missing = 0
    for a, b in pairs:
        straight = _straight_m(g, a, b)
        try:
            route = router.route(str(b), start=str(a), profile=profile, at=0.0)
        except NoRouteError:
            missing += 1
            continue
        if straight > 1.0:
            ratios.append(route.length_m / straight)
    return ratios, missing


def street_network_ratios(augmented: OsmData, result: MeshResult, pairs: Sequence[Pair]) -> list[float]:
    """The same ratio on the raw OSM network: every ``highway`` way (motorway tunnels, steps and
    roads without sidewalks included), from the OSM node nearest to each address node; the
    straight line is the same as :func:`walk_ratios`'s."""
    nodes = augmented.nodes
    index: dict[int, int] = {}
    rows: list[int] = []
    cols: list[int] = []
    lengths: list[float] = []
    for way in augmented.ways.values():
        if "highway" not in way.tags:
            continue
        refs = [r for r in way.nodes if r in nodes]
        for u, v in itertools.pairwise(refs):
            iu, iv = index.setdefault(u, len(index)), index.setdefault(v, len(index))
            d = float(geodesic_distance_m(nodes[u].lat, nodes[u].lon, nodes[v].lat, nodes[v].lon))
            rows += [iu, iv]
            cols += [iv, iu]
            lengths += [d, d]
    raw = coo_matrix((lengths, (rows, cols)), shape=(len(index), len(index))).tocsr()
    ids = np.array(list(index))
    lat = np.array([nodes[i].lat for i in ids])
    lon = np.array([nodes[i].lon for i in ids])
    g = result.graph
    frame = LocalFrame(*g.origin)
    x, y = frame.to_xy(lat, lon)
    tree = shapely.STRtree(shapely.points(x, y))
    nearest: dict[int, int] = {}
    for node in {n for pair in pairs for n in pair}:
        k = g.index_of(node)
        nearest[node] = int(tree.nearest(shapely.Point(g.x[k], g.y[k])))
    return _ratios(raw, [(nearest[a], nearest[b], _straight_m(g, a, b)) for a, b in pairs])


def street_network_ratio_p50(augmented: OsmData, result: MeshResult, pairs: Sequence[Pair]) -> float:
    return float(np.median(street_network_ratios(augmented, result, pairs)))


@dataclass(frozen=True, slots=True)
class CrossingAudit:
    """What :func:`find_bad_road_crossings` saw: route edges, edges over a road at a crossing
    node, and the edges that cross a road anywhere else (``"start → dest: ..."``)."""

    routes: int
    edges: int
    at_crossings: int
    bad: tuple[str, ...]


def find_bad_road_crossings(
    augmented: OsmData, result: MeshResult, pairs: Iterable[Pair], *, profile: Profile
) -> CrossingAudit:
    """Route every pair and walk every edge of every route against every road that is not walked
    (its carriageway: ``sgd:walkable=no|sidewalk`` on a car road).

    An edge may cross such a road at a crossing node (a mapped crossing, a footway across the
    road, a junction's crossing), through a node of the road, where the road is on another
    level (bridge, tunnel, layer), or within 10 m of a node the road shares with a way walked
    on its carriageway (the lanes of that way at a junction). Anything else is a bad crossing.
    """
    g = result.graph
    frame = LocalFrame(*g.origin)
    nodes = augmented.nodes

    def xy(refs: list[int]) -> np.ndarray:
        x, y = frame.to_xy(np.array([nodes[r].lat for r in refs]), np.array([nodes[r].lon for r in refs]))
        return np.stack([x, y], axis=1)

    walk_nodes = {
        r
        for w in augmented.ways.values()
        if w.tags.get("sgd:walkable") not in ("no", "sidewalk") and "highway" in w.tags
        for r in w.nodes
    }
    segments: list[shapely.LineString] = []
    ends: list[tuple[int, int]] = []
    levels: list[shapely.Geometry] = []
    for way in augmented.ways.values():
        tags = way.tags
        refs = [r for r in way.nodes if r in nodes]
        if "highway" not in tags or len(refs) < 2:
            continue
        if any(k in tags for k in OTHER_LEVEL):
            levels.append(shapely.LineString(xy(refs)).buffer(4.0))
            continue
        if "sgd:road:width" in tags and tags.get("sgd:walkable") in ("no", "sidewalk"):
            points = xy(refs)
            for k in range(len(refs) - 1):
                segments.append(shapely.LineString(points[k : k + 2]))
                ends.append((refs[k], refs[k + 1]))
    tree = shapely.STRtree(segments)
    other_level = shapely.union_all(levels)
    shapely.prepare(other_level)
    road_nodes = {n for pair in ends for n in pair}
    router = Router(g)
    routes = crossings = edges = 0
    bad: list[str] = []
    for start, dest in pairs:
        route = router.route(str(dest), start=str(start), profile=profile, at=0.0)
        routes += 1
        p = np.asarray(route.path)
        edges += p.shape[0] - 1
        lines = shapely.linestrings(
            np.stack([np.stack([g.x[p[:-1]], g.y[p[:-1]]], 1), np.stack([g.x[p[1:]], g.y[p[1:]]], 1)], 1)
        )
        for li, si in tree.query(lines, predicate="intersects").T.tolist():
            u, v = int(p[li]), int(p[li + 1])
            au, av = int(g.anchor[u]), int(g.anchor[v])
            if g.crossing[au] or g.crossing[av]:
                crossings += 1
                continue
            if int(g.node_id[au]) in road_nodes or int(g.node_id[av]) in road_nodes:
                continue
            if other_level.contains(shapely.Point((g.x[u] + g.x[v]) / 2, (g.y[u] + g.y[v]) / 2)):
                continue
            hit = segments[si].intersection(shapely.LineString([(g.x[u], g.y[u]), (g.x[v], g.y[v])]))
            junction = [n for n in ends[si] if n in walk_nodes]
            if junction and min(hit.distance(shapely.Point(xy([n])[0])) for n in junction) < 10.0:
                continue
            bad.append(f"{start} → {dest}: crosses way/{ends[si]} between {g.node_id[u]} and {g.node_id[v]}")
    return CrossingAudit(routes=routes, edges=edges, at_crossings=crossings, bad=tuple(bad))


@dataclass(frozen=True, slots=True)
class CrossingUse:
    """The crossings the routes of one profile take: how many, and of them how many are
    signals with sound, have tactile paving, or are unmarked crossings of a road with more than
    two lanes or a limit above 30 km/h (what the blind profile never takes)."""

    routes: int
    crossings: int
    sound: int
    tactile: int
    unmarked_big: int


def count_crossings_used(result: MeshResult, pairs: Iterable[Pair], *, profile: Profile) -> CrossingUse:
    """Route every pair with ``profile`` (pairs without a route are left out) and count the
    crossings the routes step onto (``graph.crossing`` codes, the kinds in ``meta["crossings"]``)."""
    from sgd.routing.costs import crossing_kinds
    from sgd.routing.router import NoRouteError

    g = result.graph
    kinds = crossing_kinds(g)
    router = Router(g)
    routes = crossings = sound = tactile = big = 0
    for start, dest in pairs:
        try:
            route = router.route(str(dest), start=str(start), profile=profile, at=0.0)
        except NoRouteError:
            continue
        routes += 1
        codes = g.crossing[np.asarray(route.path)]
        for code in [int(c) for k, c in enumerate(codes) if c and (k == 0 or codes[k - 1] != c)]:
            kind = kinds[code]
            crossings += 1
            sound += kind.kind == "traffic_signals" and kind.sound
            tactile += kind.tactile == "yes"
            big += kind.kind == "unmarked" and (kind.lanes > 2 or kind.maxspeed > 30)
    return CrossingUse(routes, crossings, sound, tactile, big)

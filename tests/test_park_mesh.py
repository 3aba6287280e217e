"""Issue 5 acceptance on the real extract: a = 5 m, min width 1.5 m."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pyproj import Geod

from sgd.map.areas import inset_walkable_areas
from sgd.map.graph import EDGE_CENTRE, GENERATED_ID_BASE, NODE_CENTRE, NODE_INTERPOLATED, NODE_LANE
from sgd.map.mesh import MeshConfig, network_from_osm
from sgd.osm.tags import ALLOWED_HIGHWAY, parse_number

GEOD = Geod(ellps="WGS84")
#: The park meshed (issues 5, 16, 18).
COUNTS = {"nodes": 5482, "original": 576, "interpolated": 1295, "lane": 3611, "edges": 19024}
CLAMPED = 77  # 47 + 4 at Steindamm's sidewalk corners + 25 on the areas' rings + 1 on the assumed sidewalks
CHECKED = 636  # 631 + the assumed sidewalks and crossings of the Steindamm and Lübeckertordamm stubs


def test_counts_reported(park_mesh) -> None:
    """Compared with the prototype's meshed file (5636 nodes, 3679 lane nodes) in the README."""
    counts = park_mesh.graph.counts()
    # issue 18: Steindamm (way 190163839, secondary, sidewalk=both) is walked on its two sidewalks: its
    # 15 m stub at the extract's north-west edge adds 8 corners and the two road ends (docs/cities.md);
    # the assumed sidewalks of the untagged Steindamm and Lübeckertordamm stubs there 6 more nodes;
    # issue 16: the four footway areas are walked inside (sgd.map.areas): 4 rings, 30 links
    assert counts == COUNTS
    assert park_mesh.report.clamped_lane_nodes == CLAMPED
    assert len(park_mesh.addresses) == 98  # issue 16: named places too (60 street addresses before)


def test_interpolation_rule_on_every_segment(park_augmented, park_mesh) -> None:
    """n = ⌊d/a⌋ new nodes between every pair of consecutive original nodes (geodesic d)."""
    graph = park_mesh.graph
    centre = graph.edge_kind == EDGE_CENTRE
    src = graph.source()
    nbrs: dict[int, list[int]] = {}
    for u, v in zip(src[centre].tolist(), graph.target[centre].tolist(), strict=True):
        nbrs.setdefault(u, []).append(v)
    net = network_from_osm(inset_walkable_areas(park_augmented).data, config=MeshConfig())  # what mesh_osm meshes
    checked = 0
    for a, b in zip(net.a.tolist(), net.b.tolist(), strict=True):
        ia, ib = graph.index_of(int(net.node_id[a])), graph.index_of(int(net.node_id[b]))
        _, _, d = GEOD.inv(net.lon[a], net.lat[a], net.lon[b], net.lat[b])
        expected = math.floor(d / 5.0 + 1e-9)
        # walk from a through interpolated nodes; the chain that ends at b is this segment
        found = None
        for first in nbrs[ia]:
            prev, cur, n = ia, first, 0
            while graph.kind[cur] == NODE_INTERPOLATED:
                n += 1
                prev, cur = cur, next(v for v in nbrs[cur] if v != prev)
            if cur == ib:
                found = n
        assert found == expected, (int(net.node_id[a]), int(net.node_id[b]), d)
        checked += 1
    assert (
        checked == net.a.shape[0] == CHECKED
    )  # 592 + Steindamm's sidewalks and crossings + the areas' rings and links


def test_generated_nodes_within_half_width(park_mesh) -> None:
    """Every lane node lies within half the width of a way at its centreline node."""
    g = park_mesh.graph
    centre = g.edge_kind == EDGE_CENTRE
    src = g.source()
    for lane in np.nonzero(g.kind == NODE_LANE)[0].tolist():
        a = int(g.anchor[lane])
        best = math.inf
        for e in np.nonzero(centre & (src == a))[0].tolist():
            b = int(g.target[e])
            ax, ay, bx, by = g.x[a], g.y[a], g.x[b], g.y[b]
            dx, dy = bx - ax, by - ay
            t = max(0.0, min(1.0, ((g.x[lane] - ax) * dx + (g.y[lane] - ay) * dy) / (dx * dx + dy * dy)))
            distance = math.hypot(ax + t * dx - g.x[lane], ay + t * dy - g.y[lane])
            best = min(best, distance / (float(g.width[e]) / 2.0))
        assert best <= 1.0 + 1e-6, (int(g.node_id[lane]), best)


def test_lanes_perpendicular_on_straight_segments(park_mesh) -> None:
    """At interpolated (straight) nodes the lane nodes are at 90° ± 1° to the way, geodesically."""
    g = park_mesh.graph
    centre = g.edge_kind == EDGE_CENTRE
    src = g.source()
    worst = 0.0
    for lane in np.nonzero((g.kind == NODE_LANE) & (g.kind[g.anchor] == NODE_INTERPOLATED))[0].tolist():
        a = int(g.anchor[lane])
        b = int(g.target[np.nonzero(centre & (src == a))[0][0]])
        way_az, _, _ = GEOD.inv(g.lon[a], g.lat[a], g.lon[b], g.lat[b])
        lane_az, _, _ = GEOD.inv(g.lon[a], g.lat[a], g.lon[lane], g.lat[lane])
        angle = abs((lane_az - way_az + 180) % 360 - 180)
        worst = max(worst, abs(angle - 90))
    assert worst <= 1.0


def test_connectivity_unchanged(park_augmented, park_mesh) -> None:
    """The same components as the walkable network itself (scipy on the raw segments)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    net = network_from_osm(inset_walkable_areas(park_augmented).data, config=MeshConfig())  # what mesh_osm meshes
    n = net.node_id.shape[0]
    k_raw, raw = connected_components(
        coo_matrix((np.ones(net.a.shape[0]), (net.a, net.b)), shape=(n, n)), directed=False
    )
    g = park_mesh.graph
    labels = g.components()
    # 4 + the sidewalks of Steindamm's stub, which nothing else meets inside the extract
    assert len(set(labels.tolist())) == k_raw == 5
    index = {int(v): i for i, v in enumerate(net.node_id.tolist())}
    for node_id, i in index.items():
        for other_id, j in ((int(net.node_id[net.b[k]]), int(net.b[k])) for k in np.nonzero(net.a == i)[0][:1]):
            assert (labels[g.index_of(node_id)] == labels[g.index_of(other_id)]) == (raw[i] == raw[j])
    assert (labels == labels[g.anchor]).all()


def test_walkable_ways_only_and_p10(park_augmented, park_mesh) -> None:
    g = park_mesh.graph
    assert set(g.highway_names) - {""} <= set(ALLOWED_HIGHWAY)
    assert (g.kind[g.kind != NODE_LANE] != NODE_LANE).all()
    # every original node is a node of a walkable way of the input (or of a road walked on its
    # sidewalks; areas walked inside: their rings), or a sidewalk corner placed beside such a road (generated ids)
    walk = {
        r
        for w in inset_walkable_areas(park_augmented).data.ways.values()
        if (w.tags.get("highway") in ALLOWED_HIGHWAY and w.tags.get("sgd:walkable") != "no")
        or w.tags.get("sgd:walkable") == "sidewalk"
        for r in w.nodes
    }
    assert {int(v) for v in g.node_id[g.kind == NODE_CENTRE] if v < GENERATED_ID_BASE} <= walk
    assert (g.node_id[g.kind == NODE_CENTRE] >= GENERATED_ID_BASE).sum() == 12  # 8 at Steindamm, 4 assumed
    widths = [
        parse_number(w.tags.get("width"))
        for w in park_augmented.ways.values()
        if w.tags.get("sgd:walkable") not in ("no", "sidewalk") and "highway" in w.tags
    ]
    assert all(v is not None and v > 0 for v in widths)


def test_nav_round_trip_and_compact_graph(park_mesh, tmp_path) -> None:
    from sgd.map.graph import load_graph, save_graph
    from sgd.map.navfile import read_nav, write_nav

    write_nav(park_mesh.graph, tmp_path / "a.nav")
    again = read_nav(tmp_path / "a.nav")
    write_nav(again, tmp_path / "b.nav")
    assert (tmp_path / "a.nav").read_bytes() == (tmp_path / "b.nav").read_bytes()
    save_graph(park_mesh.graph, tmp_path / "g.npz")
    loaded = load_graph(tmp_path / "g.npz")
    for name in ("node_id", "lat", "lon", "indptr", "target", "phi", "length", "width"):
        assert np.array_equal(getattr(loaded, name), getattr(park_mesh.graph, name)), name
    assert loaded.meta["addresses"] == park_mesh.graph.meta["addresses"]


@pytest.mark.parametrize("name", ["reference_thesis.nav", "reference_prototype_meshed.nav"])
def test_original_files_route(data_dir, name: str) -> None:
    """The original system's files load and can be routed on."""
    from dataclasses import replace

    from sgd.map.navfile import read_nav
    from sgd.routing.profiles import HardLimits, builtin_profiles
    from sgd.routing.router import Router

    graph = read_nav(data_dir / "reference" / name)
    router = Router(graph)
    labels = graph.components()
    big = np.bincount(labels).argmax()
    nodes = np.nonzero(labels == big)[0]
    # these files have gates and steps everywhere: a profile that may pass them
    anything = replace(
        builtin_profiles().get("default"),
        name="anything",
        limits=HardLimits(steps_passable=True, max_curb_m=None, passable_barriers=tuple(graph.barrier_names)),
    )
    route = router.route(str(int(graph.node_id[nodes[-1]])), start=str(int(graph.node_id[nodes[0]])), profile=anything)
    assert route.length_m > 0

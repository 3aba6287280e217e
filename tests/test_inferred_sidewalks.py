"""Sidewalks assumed on untagged secondary and tertiary roads (issue 18, docs/cities.md).

A town's collector streets (``highway=secondary|tertiary`` and their links) that tag no sidewalk
get one on each side — as OSRM's and GraphHopper's foot profiles walk them — marked inferred
(``sgd:inferred=yes``, hazard 1 for the profiles to weigh), crossed only at crossings and
junctions like mapped ones; not on a side along which a footway is mapped, not in a tunnel,
not outside a town (a limit above 50 km/h). Every map is drawn in metres, x east, y north.
"""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from sgd.geo import LocalFrame
from sgd.map.augment import augment_osm
from sgd.map.graph import NODE_LANE, NavGraph
from sgd.map.mesh import MeshConfig, mesh_osm
from sgd.map.sidewalks import expand_sidewalks
from sgd.osm.model import OsmData
from sgd.routing.router import Router
from tests.helpers.sketch import ORIGIN, osm_from_sketch

NOW = 1_800_000_000.0
#: an untagged secondary is 7.5 m wide: a 2 m sidewalk's middle is 3.75 + 1 m from its centre
OFFSET = 4.75


def augmented(nodes: dict, ways: list) -> OsmData:
    return augment_osm(osm_from_sketch(nodes, ways, augmented=False)).data


def xy_of(graph: NavGraph) -> tuple[np.ndarray, np.ndarray]:
    return LocalFrame(*ORIGIN).to_xy(graph.lat, graph.lon)


def centre_y(graph: NavGraph) -> set[float]:
    """The y (north, m) of the original nodes between x = 20 and x = 80, but the footways' (x = 30, 60)."""
    x, y = xy_of(graph)
    keep = (graph.kind != NODE_LANE) & (x > 20) & (x < 80) & (np.abs(x - 30) > 1) & (np.abs(x - 60) > 1)
    return {round(float(v), 2) for v in y[keep]}


#            10 (30, 30)
#            |                            footway from the north, meeting the road at node 3
#   1 ------ 3 ----------- 4 ------------ 2      Rue du Renard: highway=secondary, no sidewalk tag
#                          |
#                          20 (60, -30)   footway to the south, meeting the road at node 4
NODES = {1: (0.0, 0.0), 3: (30.0, 0.0), 4: (60.0, 0.0), 2: (100.0, 0.0), 10: (30.0, 30.0), 20: (60.0, -30.0)}
ROAD = {"highway": "secondary", "name": "Rue du Renard"}


def test_untagged_secondary_gets_inferred_sidewalks_on_both_sides() -> None:
    data = augmented(NODES, [(100, [1, 3, 4, 2], ROAD), (101, [10, 3], {"highway": "footway"}),
                             (102, [4, 20], {"highway": "footway"})])  # fmt: skip
    tags = data.ways[100].tags
    assert (tags["sgd:walkable"], tags["sgd:sidewalk"], tags["sgd:sidewalk:source"]) == ("sidewalk", "both", "rule")
    generated = [
        w for w in expand_sidewalks(data, next_id=1 << 52).data.ways.values() if w.tags.get("footway") == "sidewalk"
    ]
    assert {w.tags["sgd:side"] for w in generated} == {"left", "right"}
    assert all(w.tags["sgd:inferred"] == "yes" and w.tags["hazard"] == "1" for w in generated)
    graph = mesh_osm(data, config=MeshConfig()).graph
    assert centre_y(graph) == {OFFSET, -OFFSET}  # never the carriageway
    # the profiles see the doubt: the sidewalk edges carry hazard 1
    x, y = xy_of(graph)
    src = graph.source()
    along = (np.abs(np.abs(y[src]) - OFFSET) < 0.01) & (np.abs(y[graph.target] - y[src]) < 0.01)
    assert along.any() and bool((graph.hazard[along] == 1.0).all())
    # no crossing mapped: the road is crossed only where it ends, not where the footways meet it
    route = Router(graph).route("20", start="10", at=NOW)
    xs = x[graph.anchor[route.path]]
    assert xs.min() < 1.0 or xs.max() > 99.0


def test_inferred_sidewalks_are_crossed_at_the_mapped_crossing() -> None:
    nodes = {**NODES, 5: (45.0, 0.0, {"highway": "crossing", "crossing": "zebra"})}
    data = augmented(nodes, [(100, [1, 3, 5, 4, 2], ROAD), (101, [10, 3], {"highway": "footway"}),
                             (102, [4, 20], {"highway": "footway"})])  # fmt: skip
    graph = mesh_osm(data, config=MeshConfig()).graph
    route = Router(graph).route("20", start="10", at=NOW)
    assert {int(graph.node_id[graph.anchor[i]]) for i in route.path if graph.crossing[i]} == {5}


#   30 (0, 10) ---------------------------------------- 31 (100, 10)   footway mapped along the north
#   1 ----------------------------------------------- 2               untagged secondary
#                                                                      (south: nothing mapped)
def test_no_sidewalk_is_assumed_on_a_side_whose_footway_is_mapped() -> None:
    data = augmented({1: (0.0, 0.0), 2: (100.0, 0.0), 30: (0.0, 10.0), 31: (100.0, 10.0)},
                     [(100, [1, 2], ROAD), (101, [30, 31], {"highway": "footway"})])  # fmt: skip
    graph = mesh_osm(data, config=MeshConfig()).graph
    assert centre_y(graph) == {10.0, -OFFSET}  # the mapped footway, and an assumed sidewalk south only
    # mapped on both sides: the road is not walked at all (as sidewalk=separate)
    data = augmented(
        {1: (0.0, 0.0), 2: (100.0, 0.0), 30: (0.0, 10.0), 31: (100.0, 10.0), 40: (0.0, -9.0), 41: (100.0, -9.0)},
        [(100, [1, 2], ROAD), (101, [30, 31], {"highway": "footway"}), (102, [41, 40], {"highway": "path"})],
    )
    assert centre_y(mesh_osm(data, config=MeshConfig()).graph) == {10.0, -9.0}


@pytest.mark.parametrize(
    "extra",
    [{"tunnel": "yes"}, {"maxspeed": "80"}, {"maxspeed": "FR:rural"}, {"sidewalk": "no"}],
)
def test_no_sidewalk_is_assumed_in_a_tunnel_or_outside_a_town(extra: dict) -> None:
    data = augmented({1: (0.0, 0.0), 2: (100.0, 0.0)}, [(100, [1, 2], {**ROAD, **extra})])
    assert data.ways[100].tags["sgd:walkable"] == "no"


def test_primary_is_not_assumed_to_have_sidewalks() -> None:
    data = augmented({1: (0.0, 0.0), 2: (100.0, 0.0)}, [(100, [1, 2], {"highway": "primary"})])
    assert data.ways[100].tags["sgd:walkable"] == "no"


#                                              ___--- 3 (100, 18)   Rue Réaumur, 20° off
#   1 (0, 0) ------------------ J (50, 0) ---===
#                                              ------ 2 (100, 0)    Rue de Turbigo
#   the wedge east of J is narrower than the two carriageways for the first 25 m: a mitred corner
#   there would lie on both roads, and the sidewalks from it would run across Réaumur
FLAT = {1: (0.0, 0.0), 50: (50.0, 0.0), 2: (100.0, 0.0), 3: (100.0, 18.0), 6: (56.0, 0.0), 7: (56.0, 2.16),
        8: (75.0, 0.0), 9: (75.0, 9.0)}  # fmt: skip
TURBIGO, REAUMUR = [1, 50, 6, 8, 2], [50, 7, 9, 3]


def test_flat_junction_puts_no_sidewalk_on_or_across_a_carriageway() -> None:
    data = augmented(
        FLAT,
        [(100, TURBIGO, {"highway": "secondary", "name": "Rue de Turbigo"}),
         (101, REAUMUR, {"highway": "secondary", "name": "Rue Réaumur"})],
    )  # fmt: skip
    graph = mesh_osm(data, config=MeshConfig()).graph
    x, y = xy_of(graph)
    roads = [shapely.LineString([FLAT[r][:2] for r in refs]) for refs in (TURBIGO, REAUMUR)]
    points = shapely.points(x, y)
    road_nodes = set(FLAT)  # their ends too: a dead end joins its two sidewalks through its last node
    sidewalk = (graph.kind != NODE_LANE) & (graph.crossing == 0) & ~np.isin(graph.node_id, list(road_nodes))
    assert sidewalk.sum() > 10
    for road in roads:  # every sidewalk node is off both carriageways (within 0.3 m of the kerb)
        assert not (sidewalk & (road.distance(points) < 3.75 - 0.3)).any()
    # and no edge runs across a centreline, but those of crossings (through a crossing node)
    src, dst = graph.source(), graph.target
    free = (graph.crossing[graph.anchor[src]] == 0) & (graph.crossing[graph.anchor[dst]] == 0)
    anchored = np.isin(graph.node_id[graph.anchor[src]], list(road_nodes)) | np.isin(
        graph.node_id[graph.anchor[dst]], list(road_nodes)
    )
    lines = shapely.linestrings(np.stack([np.stack([x[src], y[src]], 1), np.stack([x[dst], y[dst]], 1)], 1))
    for road in roads:
        assert not (shapely.intersects(lines, road) & free & ~anchored).any()
    # the wedge keeps its sidewalks where it is wide enough (x = 75 on), joined to the rest
    wedge = sidewalk & (x > 70) & (y > 0) & (roads[0].distance(points) > 3.75) & (roads[1].distance(points) > 3.75)
    assert wedge.sum() >= 2
    assert len(set(graph.components().tolist())) == 1

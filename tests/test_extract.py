"""Cutting an area out of OSM data: the border rule and the selection."""

from __future__ import annotations

from pathlib import Path

import pytest

from sgd.errors import InputError
from sgd.geo import BBox, PolygonArea
from sgd.osm.extract import SPLIT_ID_START, Clipper, Selection, split_way
from sgd.osm.fetch import extract_file
from sgd.osm.io import read_osm, write_osm
from sgd.osm.model import Member, Node, OsmData, Relation, Way

# The fixture, in degrees (lat up, lon right); the box is 0..10 × 0..10:
#
#   lat 12 .                 5 (outside)
#          .               /   \
#   lat 10 +------------- / --- \ --------+
#          |  1 -------- 2       3        |     way 100 (footway):  1-2-5-3-4
#          |                      \       |     way 101 (secondary): 1-6
#          |                       4      |     way 102 (footway):   7-8   (7 outside)
#          |  6                           |     way 103 (building, closed): 9-10-11-12-9 (11 outside)
#   lat 0  +-----------------------------+     node 13 (untagged, inside), node 14 (barrier, inside)
#        lon 0                          lon 10
#   7 at (5, -3) outside, 8 at (5, 3); 9 (8,8) 10 (8,9.5) 11 (8,11) 12 (6,8)
BOX = BBox(0.0, 0.0, 10.0, 10.0)


def fixture() -> OsmData:
    nodes = [
        Node(1, 9, 1), Node(2, 9, 5), Node(3, 9, 8), Node(4, 6, 9), Node(5, 12, 6.5),
        Node(6, 2, 1), Node(7, 5, -3), Node(8, 5, 3),
        Node(9, 8, 8), Node(10, 8, 9.5), Node(11, 8, 11), Node(12, 6, 8),
        Node(13, 4, 4), Node(14, 3, 3, {"barrier": "bollard"}),
    ]  # fmt: skip
    ways = [
        Way(100, [1, 2, 5, 3, 4], {"highway": "footway"}),
        Way(101, [1, 6], {"highway": "secondary"}),
        Way(102, [7, 8], {"highway": "footway"}),
        Way(103, [10, 11, 12, 9, 10], {"building": "yes"}),
    ]
    relations = [
        Relation(200, [Member("way", 103, "outer")], {"type": "multipolygon", "building": "yes"}),
        Relation(201, [Member("node", 7, "")], {"type": "multipolygon", "building": "yes"}),
    ]
    return OsmData.from_elements([*nodes, *ways, *relations])


def clip(data: OsmData, selection: Selection = Selection()) -> tuple[OsmData, Clipper]:
    clipper = Clipper(BOX, selection)
    clipper.scan(data.elements())
    return OsmData.from_elements(clipper.output(data.elements())), clipper


def test_border_rule() -> None:
    out, clipper = clip(fixture())
    # way 100 leaves the box at 5 and comes back: two pieces
    assert out.ways[100].nodes == [1, 2]
    extra = [w for w in out.ways.values() if w.tags.get("sgd:split_from") == "100"]
    assert [w.nodes for w in extra] == [[3, 4]] and extra[0].id == SPLIT_ID_START
    # way 102 has one node inside: a single node is no way
    assert 102 not in out.ways
    # the building ring is cut at 11; the pieces before and after the closing node 10 join up
    assert out.ways[103].nodes == [12, 9, 10]
    # secondary is excluded by default
    assert 101 not in out.ways
    # no node outside, every way node present
    assert all(BOX.contains(n.lat, n.lon) for n in out.nodes.values())
    assert all(ref in out.nodes for w in out.ways.values() for ref in w.nodes)
    # untagged node 13 is not needed; the bollard is
    assert 13 not in out.nodes and 14 in out.nodes
    assert 6 not in out.nodes  # only the excluded way used it
    # relation 200 kept (its way is kept), 201 dropped (its only member is outside)
    assert list(out.relations) == [200]
    assert clipper.stats.ways_cut == 2 and clipper.stats.ways_split == 1


def test_everything_keeps_all_inside() -> None:
    out, _ = clip(fixture(), Selection(everything=True))
    assert 101 in out.ways and 13 in out.nodes and 6 in out.nodes
    assert 7 not in out.nodes and 11 not in out.nodes and 5 not in out.nodes


def test_exclude_nothing() -> None:
    out, _ = clip(fixture(), Selection(exclude_highway=()))
    assert out.ways[101].nodes == [1, 6]


def test_ring_joined_through_closing_node() -> None:
    ring = Way(1, [1, 2, 3, 4, 1])
    inside = {1, 2, 4}.__contains__
    assert split_way(ring, inside) == [[4, 1, 2]]


def test_polygon_area() -> None:
    from shapely.geometry import Polygon

    triangle = PolygonArea(Polygon([(0, 0), (10, 0), (0, 10)]))  # lon, lat
    data = fixture()
    clipper = Clipper(triangle, Selection(everything=True))
    clipper.scan(data.elements())
    out = OsmData.from_elements(clipper.output(data.elements()))
    assert set(out.nodes) == {n.id for n in data.nodes.values() if n.lat + n.lon <= 10 and n.lat >= 0 and n.lon >= 0}


def test_unsorted_input_is_refused() -> None:
    clipper = Clipper(BOX)
    with pytest.raises(InputError, match="nodes first"):
        clipper.scan([Way(1, [1, 2]), Node(1, 1, 1)])


def test_extract_real_park(park_osm: Path, tmp_path: Path) -> None:
    box = BBox(53.5545, 10.0205, 53.5565, 10.0230)
    out = tmp_path / "x.osm"
    result = extract_file(park_osm, box, out)
    data = read_osm(out)
    assert data.nodes and data.ways
    assert all(box.contains(n.lat, n.lon) for n in data.nodes.values())
    assert all(ref in data.nodes for w in data.ways.values() for ref in w.nodes)
    assert data.header.bounds is not None and data.header.bounds.minlat == 53.5545
    assert result.stats.nodes_kept == len(data.nodes)
    # everything the selection wants that lies wholly inside survives unchanged
    park = read_osm(park_osm)
    for way in park.ways.values():
        if all(
            box.contains(park.nodes[r].lat, park.nodes[r].lon) for r in way.nodes if r in park.nodes
        ) and Selection().selects(way):
            assert data.ways[way.id] == way


def test_extract_pbf_source_equals_xml_source(park_osm: Path, tmp_path: Path) -> None:
    pbf = tmp_path / "park.osm.pbf"
    write_osm(read_osm(park_osm), pbf)
    box = BBox(53.5545, 10.0205, 53.5565, 10.0230)
    extract_file(park_osm, box, tmp_path / "a.osm")
    extract_file(pbf, box, tmp_path / "b.osm")
    a, b = read_osm(tmp_path / "a.osm"), read_osm(tmp_path / "b.osm")
    assert list(a.nodes) == list(b.nodes)
    assert [(w.id, w.nodes, w.tags) for w in a.ways.values()] == [(w.id, w.nodes, w.tags) for w in b.ways.values()]


def test_named_places_are_taken_from_osm() -> None:
    """Issue 16's named places (a bank, a station entrance) survive ``sgd fetch``'s selection:
    every key :func:`sgd.map.addresses.place_kind` reads is selected."""
    from sgd.map.addresses import place_kind
    from sgd.osm.extract import DEFAULT_SELECTION
    from sgd.osm.model import Node
    from sgd.osm.tags import PLACE_KEYS, STATION_RAILWAY

    for key in PLACE_KEYS:
        node = Node(1, 53.55, 10.02, {"name": "A place", key: "bank" if key == "amenity" else "yes"}, {})
        assert place_kind(node.tags) is not None
        assert DEFAULT_SELECTION.selects(node), key
    for value in STATION_RAILWAY:
        assert DEFAULT_SELECTION.selects(Node(2, 53.55, 10.02, {"name": "U Lohmühlenstraße", "railway": value}, {}))

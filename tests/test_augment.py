"""sgd.map.augment: the rules on a hand-drawn map (exact tags), and the acceptance on the real extract."""

from __future__ import annotations

import datetime as dt
import io
import math
from pathlib import Path

import pytest
import yaml

from sgd.errors import InputError
from sgd.map.augment import (
    SOURCES,
    AugmentRules,
    RulesError,
    augment_osm,
    default_rules,
    read_rules,
    restore_osm_tags,
    rules_from_yaml,
)
from sgd.map.overlay import overlay_from_yaml
from sgd.osm.io import OsmXmlWriter, read_osm
from sgd.osm.model import OsmData
from sgd.osm.tags import ALLOWED_BARRIER, ALLOWED_HIGHWAY, ALLOWED_SURFACE, WAY_ATTRIBUTES, parse_number

NOW = dt.datetime(2026, 1, 15, 12, 0, tzinfo=dt.UTC)

# Hand-drawn map (north up, ~20 m between columns, ~33 m between rows). Node ids in the grid,
# way ids on the edges; = marks the car road and the secondary.
#
#   13 (natural=tree, on no way)
#   1 ──100── 2 ──100── 3 ──100── 4(bollard) ──106 driveway── 11(gate)
#             │         │
#            101       102 cycleway
#             │         │
#   5 ──107── 6 ══104══ 7(crossing, kerb=raised) ══104══ 9(barrier=kerb)
#          (kerb:height)
#             │
#            103 steps
#             │
#             8 ══105 primary════ 10 ──108 highway=bogus── 12
#
# 100 footway: sett, "1.0 m", 5%     101 path: "2,5", up, lit=no      102 cycleway: fine_gravel, "150 cm", -3°
# 103 steps: 3', down                104 residential                  106 service=driveway: concrete
# 107 footway: surface=moon, width=wide
SKETCH_OSM = b"""<?xml version='1.0' encoding='UTF-8'?>
<osm version='0.6' generator='hand'>
  <bounds minlat='53.5543' minlon='10.0199' maxlat='53.5553' maxlon='10.0213' />
  <node id='1' lat='53.5550' lon='10.0200' />
  <node id='2' lat='53.5550' lon='10.0203' />
  <node id='3' lat='53.5550' lon='10.0206' />
  <node id='4' lat='53.5550' lon='10.0209'><tag k='barrier' v='bollard' /></node>
  <node id='5' lat='53.5547' lon='10.0200' />
  <node id='6' lat='53.5547' lon='10.0203'><tag k='kerb:height' v='3 cm' /></node>
  <node id='7' lat='53.5547' lon='10.0206'>
    <tag k='highway' v='crossing' /><tag k='crossing' v='uncontrolled' /><tag k='kerb' v='raised' />
  </node>
  <node id='8' lat='53.5544' lon='10.0203' />
  <node id='9' lat='53.5547' lon='10.0209'><tag k='barrier' v='kerb' /></node>
  <node id='10' lat='53.5544' lon='10.0206' />
  <node id='11' lat='53.5550' lon='10.0212'><tag k='barrier' v='gate' /></node>
  <node id='12' lat='53.5544' lon='10.0209' />
  <node id='13' lat='53.5552' lon='10.0204'><tag k='natural' v='tree' /></node>
  <way id='100'><nd ref='1' /><nd ref='2' /><nd ref='3' /><nd ref='4' />
    <tag k='highway' v='footway' /><tag k='surface' v='sett' /><tag k='width' v='1.0 m' /><tag k='incline' v='5%' /></way>
  <way id='101'><nd ref='2' /><nd ref='6' />
    <tag k='highway' v='path' /><tag k='width' v='2,5' /><tag k='incline' v='up' /><tag k='lit' v='no' /></way>
  <way id='102'><nd ref='3' /><nd ref='7' />
    <tag k='highway' v='cycleway' /><tag k='surface' v='fine_gravel' /><tag k='width' v='150 cm' /><tag k='incline' v='-3\xc2\xb0' /></way>
  <way id='103'><nd ref='6' /><nd ref='8' />
    <tag k='highway' v='steps' /><tag k='incline' v='down' /><tag k='width' v="3'" /></way>
  <way id='104'><nd ref='6' /><nd ref='7' /><nd ref='9' /><tag k='highway' v='residential' /><tag k='name' v='Teststra\xc3\x9fe' /></way>
  <way id='105'><nd ref='8' /><nd ref='10' /><tag k='highway' v='primary' /></way>
  <way id='106'><nd ref='4' /><nd ref='11' />
    <tag k='highway' v='service' /><tag k='service' v='driveway' /><tag k='surface' v='concrete' /></way>
  <way id='107'><nd ref='5' /><nd ref='6' /><tag k='highway' v='footway' /><tag k='surface' v='moon' /><tag k='width' v='wide' /></way>
  <way id='108'><nd ref='10' /><nd ref='12' /><tag k='highway' v='bogus' /></way>
</osm>
"""


def _read(content: bytes) -> OsmData:
    return read_osm(io.BytesIO(content))


def _xml(data: OsmData) -> bytes:
    buffer = io.BytesIO()
    writer = OsmXmlWriter(buffer, header=data.header)
    for element in data.elements():
        writer.write(element)
    writer.close()
    return buffer.getvalue()


@pytest.fixture(scope="module")
def sketch() -> OsmData:
    return _read(SKETCH_OSM)


@pytest.fixture(scope="module")
def sketch_result(sketch: OsmData):
    return augment_osm(sketch, now=NOW)


def test_ways_get_exact_tags(sketch_result) -> None:
    ways = sketch_result.data.ways
    assert list(ways[100].tags.items()) == [
        ("highway", "footway"),
        ("surface", "cobblestone"),
        ("width", "1"),
        ("incline", "5%"),
        ("slope", "2.8624"),  # atan(0.05) in degrees
        ("hazard", "0"),
        ("sgd:source:hazard", "default"),
        ("sgd:source:highway", "osm"),
        ("sgd:source:slope", "parsed"),
        ("sgd:source:surface", "mapped"),
        ("sgd:source:width", "parsed"),
        ("sgd:orig:surface", "sett"),
        ("sgd:orig:width", "1.0 m"),
    ]
    assert list(ways[101].tags.items()) == [
        ("highway", "footway"),
        ("width", "2.5"),
        ("incline", "up"),
        ("lit", "no"),
        ("surface", "compacted"),  # the default of highway=path
        ("slope", "3"),  # incline=up: the rules' assumed 3°
        ("hazard", "0.5"),
        ("sgd:source:hazard", "rule"),
        ("sgd:source:highway", "mapped"),
        ("sgd:source:slope", "default"),
        ("sgd:source:surface", "default"),
        ("sgd:source:width", "parsed"),
        ("sgd:orig:highway", "path"),
        ("sgd:orig:width", "2,5"),
        ("sgd:hazard:rules", "unlit"),
    ]
    tags102 = ways[102].tags
    assert (tags102["highway"], tags102["surface"], tags102["width"], tags102["slope"]) == (
        "footway",
        "compacted",
        "1.5",
        "-3",
    )
    # a cycleway (bicycles) ending at a crossing of the residential road (cars): the crossing is
    # priced once by its kind (the profile's crossing: costs), not as hazard along the way
    assert (tags102["hazard"], tags102["sgd:hazard:rules"]) == ("1", "cycleway")
    tags103 = ways[103].tags
    assert (tags103["width"], tags103["slope"], tags103["surface"]) == ("0.9144", "-30", "paving_stones")
    assert tags103["sgd:source:slope"] == "default"  # incline=down on steps: the assumed 30°
    tags104 = ways[104].tags
    assert {k: tags104[k] for k in WAY_ATTRIBUTES} == {
        "highway": "residential",
        "surface": "asphalt",
        "width": "5",
        "slope": "0",
        "hazard": "0",
    }
    # a car road: its carriageway for sidewalks and crossings (roads: in the rules), not walked itself
    assert ways[105].tags == {
        "highway": "primary", "sgd:road:width": "9", "sgd:road:lanes": "2", "sgd:road:maxspeed": "50",
        "sgd:walkable": "no",  # untagged primary: no sidewalk assumed (secondary would get them)
    }  # fmt: skip
    assert ways[108].tags == {"highway": "bogus", "sgd:walkable": "no"}
    tags106 = ways[106].tags
    assert (tags106["surface"], tags106["sgd:orig:surface"], tags106["hazard"], tags106["sgd:hazard:rules"]) == (
        "asphalt",
        "concrete",
        "1",
        "driveway",
    )
    tags107 = ways[107].tags
    assert (tags107["surface"], tags107["sgd:source:surface"], tags107["sgd:orig:surface"]) == (
        "paving_stones",
        "default",
        "moon",
    )
    assert (tags107["width"], tags107["sgd:source:width"], tags107["sgd:orig:width"]) == ("2", "default", "wide")


def test_nodes_get_exact_tags(sketch_result) -> None:
    nodes = sketch_result.data.nodes
    assert nodes[4].tags == {"barrier": "bollard", "sgd:source:barrier": "osm"}
    assert nodes[6].tags == {"kerb:height": "3 cm", "curb": "0.03", "sgd:source:curb": "parsed"}
    assert nodes[7].tags["curb"] == "0.12" and nodes[7].tags["sgd:source:curb"] == "default"
    # barrier=kerb is no obstacle to walk around: it becomes a curb, the original kept
    assert list(nodes[9].tags.items()) == [
        ("curb", "0.12"),
        ("sgd:source:barrier", "mapped"),
        ("sgd:source:curb", "default"),
        ("sgd:orig:barrier", "kerb"),
    ]
    assert nodes[11].tags == {"barrier": "lift_gate", "sgd:source:barrier": "mapped", "sgd:orig:barrier": "gate"}
    assert nodes[13].tags == {"natural": "tree", "barrier": "tree", "sgd:source:barrier": "rule"}
    assert nodes[1].tags == {}


def test_summary_counts(sketch_result) -> None:
    summary = sketch_result.summary.as_dict()
    assert summary["ways"] == {
        "walkable": 7, "sidewalk_roads": 0, "not_walkable": {"highway=bogus": 1, "highway=primary": 1}
    }  # fmt: skip
    assert summary["sources"]["surface"] == {"mapped": 3, "default": 4}
    assert summary["sources"]["width"] == {"parsed": 4, "default": 3}
    assert summary["sources"]["slope"] == {"parsed": 2, "default": 5}
    assert summary["sources"]["hazard"] == {"default": 4, "rule": 3}  # 102: cycleway
    assert summary["sources"]["barrier"] == {"osm": 1, "mapped": 2, "rule": 1}
    assert summary["mapped"]["surface"] == {"concrete→asphalt": 1, "fine_gravel→compacted": 1, "sett→cobblestone": 1}
    assert summary["mapped"]["barrier"] == {"gate→lift_gate": 1, "kerb→(none)": 1}
    assert summary["unknown"] == {"highway": {"bogus": 1}, "surface": {"moon": 1}}
    assert summary["unparsed"] == {"width": {"wide": 1}}
    assert summary["hazard_rules"] == {"cycleway": 1, "driveway": 1, "unlit": 1}
    assert sketch_result.summary.lines()[:3] == [
        "7 walkable ways; not walkable: highway=bogus 1, highway=primary 1",
        "highway: 5 osm, 2 mapped (cycleway→footway 1, path→footway 1), unknown: 'bogus' 1",
        "surface: 3 mapped (concrete→asphalt 1, fine_gravel→compacted 1, sett→cobblestone 1), 4 default, unknown: 'moon' 1",
    ]


def test_input_is_not_modified(sketch: OsmData, sketch_result) -> None:
    assert _read(SKETCH_OSM).ways[100].tags == sketch.ways[100].tags
    assert sketch_result.data.ways[100] is not sketch.ways[100]


def test_restore_gives_back_the_osm_tags(sketch: OsmData, sketch_result) -> None:
    for element in sketch.elements():
        augmented = sketch_result.data.get(element.type, element.id)
        assert augmented is not None
        restored, _ = restore_osm_tags(augmented.tags)
        assert restored == element.tags, f"{element.type}/{element.id}"


def test_idempotent_on_its_own_output(sketch: OsmData, sketch_result) -> None:
    once = _xml(sketch_result.data)
    again = augment_osm(_read(once), now=NOW)
    assert _xml(again.data) == once
    assert again.summary.restored == sum(
        1 for e in sketch_result.data.elements() if any(k.startswith("sgd:") for k in e.tags)
    )
    assert _xml(augment_osm(sketch, now=NOW).data) == once


def test_hand_edited_value_counts_once_its_source_tag_is_gone(sketch_result) -> None:
    data = _read(_xml(sketch_result.data))
    tags = data.ways[104].tags
    tags["width"] = "6.5"
    del tags["sgd:source:width"]
    assert augment_osm(data, now=NOW).data.ways[104].tags["sgd:source:width"] == "osm"


# -- overlay --------------------------------------------------------------------------------------

OVERLAY = """
version: 1
corrections:
  - way: 100
    set: {width: 1.8}
    remove: [incline]
  - way: 104
    set: {surface: sett, lit: "yes"}
  - node: 999
    set: {entrance: main}
closures:
  - id: works
    way: 104
    reason: construction site
    from: 2026-01-01T00:00:00Z
    until: 2026-02-01T00:00:00Z
  - id: later
    way: 104
    reason: street party
    from: 2026-06-01T10:00:00Z
  - id: puddle
    way: 101
    reason: puddle
    until: 2025-12-31T23:00:00Z
  - id: kerb-works
    node: 6
    reason: kerb being rebuilt
    from: 2026-03-01T07:00:00Z
    until: 2026-03-02T18:00:00+01:00
  - id: market
    polygon: [[53.5551, 10.0205], [53.5551, 10.0207], [53.5549, 10.0207], [53.5549, 10.0205]]
    reason: market stalls
  - id: ghost
    way: 424242
    reason: not in this map
"""


@pytest.fixture(scope="module")
def overlaid(sketch: OsmData):
    return augment_osm(sketch, overlay=overlay_from_yaml(yaml.safe_load(OVERLAY), source="overlay.yaml"), now=NOW)


def test_overlay_corrections(overlaid) -> None:
    tags = overlaid.data.ways[100].tags
    assert (tags["width"], tags["sgd:source:width"], tags["sgd:orig:width"]) == ("1.8", "overlay", "1.0 m")
    assert "incline" not in tags and (tags["sgd:source:incline"], tags["sgd:orig:incline"]) == ("overlay", "5%")
    assert (tags["slope"], tags["sgd:source:slope"]) == ("0", "default")  # no incline left: flat
    tags104 = overlaid.data.ways[104].tags
    # the operator's surface goes through the value map, and stays the operator's
    assert (tags104["surface"], tags104["sgd:source:surface"], tags104["lit"], tags104["sgd:source:lit"]) == (
        "cobblestone",
        "overlay",
        "yes",
        "overlay",
    )
    assert "sgd:orig:surface" not in tags104  # OSM had none
    assert overlaid.summary.corrections == {"applied": 2, "tags_set": 3, "tags_removed": 1, "not_found": ["node/999"]}


def test_overlay_closures(overlaid, sketch: OsmData) -> None:
    closures = overlaid.summary.closures
    assert closures["active"] == ["works", "market"]
    assert closures["future"] == ["later", "kerb-works"]
    assert closures["expired"] == ["puddle"]
    assert closures["not_found"] == ["ghost"]
    assert closures["shadowed"] == ["later"]  # way 104 can carry one closure: the one in force now
    assert closures["matched"]["market"] == ["node/3"]  # the only routable node inside the polygon
    tags104 = overlaid.data.ways[104].tags
    assert [(k, v) for k, v in tags104.items() if k.startswith("sgd:closed")] == [
        ("sgd:closed", "yes"),
        ("sgd:closed:reason", "construction site"),
        ("sgd:closed:from", "2026-01-01T00:00:00Z"),
        ("sgd:closed:until", "2026-02-01T00:00:00Z"),
        ("sgd:closed:id", "works"),
    ]
    assert not any(k.startswith("sgd:closed") for k in overlaid.data.ways[101].tags)  # expired: no effect
    assert overlaid.data.nodes[6].tags["sgd:closed:until"] == "2026-03-02T17:00:00Z"  # a future closure is written
    assert overlaid.data.nodes[3].tags["sgd:closed:id"] == "market"
    # never deleted (P-3): the same elements, the same geometry
    assert overlaid.data.counts() == sketch.counts()
    assert overlaid.data.ways[104].nodes == sketch.ways[104].nodes


def test_overlay_rerun_is_idempotent_and_removable(overlaid, sketch_result) -> None:
    overlay = overlay_from_yaml(yaml.safe_load(OVERLAY), source="overlay.yaml")
    once = _xml(overlaid.data)
    assert _xml(augment_osm(_read(once), overlay=overlay, now=NOW).data) == once
    # without the overlay, its corrections and closures are gone again
    assert _xml(augment_osm(_read(once), now=NOW).data) == _xml(sketch_result.data)


def test_expired_closure_is_dropped_on_rerun(overlaid) -> None:
    overlay = overlay_from_yaml(yaml.safe_load(OVERLAY), source="overlay.yaml")
    later = augment_osm(_read(_xml(overlaid.data)), overlay=overlay, now=dt.datetime(2026, 2, 5, tzinfo=dt.UTC))
    assert "sgd:closed" not in later.data.ways[100].tags
    assert later.summary.closures["expired"] == ["works", "puddle"]
    assert later.data.ways[104].tags["sgd:closed:id"] == "later"  # the next closure is now the first


def test_closure_set_by_hand_stays(sketch: OsmData) -> None:
    data = _read(SKETCH_OSM)
    data.ways[101].tags.update({"sgd:closed": "yes", "sgd:closed:reason": "fallen tree"})
    overlay = overlay_from_yaml(
        {"closures": [{"id": "x", "way": 101, "reason": "other"}]},
        source="o.yaml",
    )
    result = augment_osm(data, overlay=overlay, now=NOW)
    tags = result.data.ways[101].tags
    assert (tags["sgd:closed"], tags["sgd:closed:reason"], "sgd:closed:id" in tags) == ("yes", "fallen tree", False)
    assert result.summary.closures["shadowed"] == ["x"]
    assert augment_osm(result.data, now=NOW).data.ways[101].tags["sgd:closed:reason"] == "fallen tree"


def test_overlay_value_that_cannot_be_used(sketch: OsmData) -> None:
    overlay = overlay_from_yaml({"corrections": [{"way": 100, "set": {"surface": "gravelly"}}]}, source="o.yaml")
    with pytest.raises(InputError) as info:
        augment_osm(sketch, overlay=overlay, now=NOW)
    assert str(info.value) == (
        "o.yaml: way/100: surface='gravelly': not one of asphalt, paving_stones, compacted, gravel, cobblestone, "
        "sand or a mapped value"
    )


def test_now_naive_means_utc(sketch: OsmData) -> None:
    overlay = overlay_from_yaml(
        {"closures": [{"id": "a", "way": 100, "reason": "r", "until": "2026-01-15T12:30:00Z"}]}, source="o"
    )
    assert augment_osm(sketch, overlay=overlay, now=dt.datetime(2026, 1, 15, 12, 0)).summary.closures["active"] == ["a"]
    assert augment_osm(sketch, overlay=overlay, now=dt.datetime(2026, 1, 15, 13, 0)).summary.closures["expired"] == [
        "a"
    ]


# -- rules ----------------------------------------------------------------------------------------

RULES_PATH = Path(__file__).resolve().parent.parent / "sgd" / "data" / "augment_rules.yaml"


def _default_yaml() -> dict:
    return yaml.safe_load(RULES_PATH.read_text(encoding="utf-8"))


def test_default_rules_map_into_the_spec_lists() -> None:
    rules = default_rules()
    assert isinstance(rules, AugmentRules)
    assert {v for v in rules.highway_map.values() if v is not None} <= set(ALLOWED_HIGHWAY)
    assert set(rules.surface_map.values()) <= set(ALLOWED_SURFACE)
    assert set(rules.surface_default.values()) <= set(ALLOWED_SURFACE)
    assert {v for v in rules.barrier_map.values() if v is not None} <= set(ALLOWED_BARRIER)
    # SPEC §5's own examples
    assert (rules.surface_map["sett"], rules.surface_map["concrete"], rules.surface_map["fine_gravel"]) == (
        "cobblestone",
        "asphalt",
        "compacted",
    )
    assert (rules.highway_map["path"], rules.highway_map["pedestrian"], rules.highway_map["secondary"]) == (
        "footway",
        "footway",
        None,
    )
    assert rules.curb_heights["yes"] == 0.12  # YAML's boolean key is read as OSM's "yes"


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            lambda r: r["surface"]["map"].update(sett="stone"),
            "r.yaml: surface.map.sett: 'stone' is not one of asphalt, paving_stones, compacted, gravel, cobblestone, sand",
        ),
        (lambda r: r.pop("width"), "r.yaml: section width: is missing or not a mapping"),
        (
            lambda r: r["width"]["default"].pop("*"),
            'r.yaml: width.default: needs a "*" entry (the default for every other highway)',
        ),
        (
            lambda r: r["width"]["default"].update(footway="wide"),
            "r.yaml: width.default.footway: expected a number, got 'wide'",
        ),
        (
            lambda r: r["hazard"]["rules"].append({"name": "x", "value": 1}),
            "r.yaml: hazard.rules[7]: needs tags: or node: conditions",
        ),
        (
            lambda r: r["hazard"]["rules"].append({"name": "x", "value": -1, "tags": {"a": "b"}}),
            "r.yaml: hazard.rules[7].value: must be ≥ 0, got -1",
        ),
        (lambda r: r["hazard"]["rules"][0].update(tags={"service": {"re": "("}}), None),
        (lambda r: r.update(version=2), "r.yaml: version: expected 1, got 2"),
    ],
)
def test_bad_rules(edit, message) -> None:
    obj = _default_yaml()
    edit(obj)
    with pytest.raises(RulesError) as info:
        rules_from_yaml(obj, source="r.yaml")
    if message is not None:
        assert str(info.value) == message
    else:
        assert str(info.value).startswith("r.yaml: hazard.rules[0].tags[0].service: bad regular expression '('")


def test_a_node_on_way_hazard_rule_still_works(sketch: OsmData) -> None:
    """The default rules no longer price crossings as hazard (issue 18: the crossing: costs do);
    a rules file may still say so, with node:/node_on_way: conditions."""
    obj = _default_yaml()
    obj["hazard"]["rules"].append(
        {"name": "crossing_with_cars", "value": 2.0, "node": {"highway": ["crossing", "traffic_signals"]},
         "node_on_way": {"highway": ["residential"], "motor_vehicle": {"not": ["no"]}}}
    )  # fmt: skip
    tags102 = augment_osm(sketch, rules=rules_from_yaml(obj, source="r.yaml")).data.ways[102].tags
    assert (tags102["hazard"], tags102["sgd:hazard:rules"]) == ("3", "cycleway;crossing_with_cars")


def test_read_rules_file(tmp_path: Path, sketch: OsmData) -> None:
    obj = _default_yaml()
    obj["width"]["default"]["footway"] = 3.0
    path = tmp_path / "mine.yaml"
    path.write_text(yaml.safe_dump(obj), encoding="utf-8")
    rules = read_rules(path)
    assert rules.source == str(path)
    assert augment_osm(sketch, rules=rules, now=NOW).data.ways[107].tags["width"] == "3"
    (tmp_path / "bad.yaml").write_text("highway: [unclosed", encoding="utf-8")
    with pytest.raises(RulesError, match=r"bad\.yaml: not valid YAML"):
        read_rules(tmp_path / "bad.yaml")
    (tmp_path / "latin1.yaml").write_bytes("surface: Straße".encode("latin-1"))
    with pytest.raises(RulesError, match=r"latin1\.yaml: not UTF-8 text"):
        read_rules(tmp_path / "latin1.yaml")


# -- acceptance on the real extract ---------------------------------------------------------------


@pytest.fixture(scope="module")
def park(park_osm: Path) -> OsmData:
    return read_osm(park_osm)


@pytest.fixture(scope="module")
def park_result(park: OsmData):
    return augment_osm(park, now=NOW)


def _plain_number(text: str) -> float:
    number = parse_number(text)
    assert number is not None and math.isfinite(number) and "," not in text, text
    return number


def test_acceptance_every_walkable_way_is_complete(park: OsmData, park_result) -> None:
    rules = default_rules()
    highway_ways = [w for w in park_result.data.ways.values() if "highway" in w.tags]
    assert len(highway_ways) == 164  # SPEC §10
    # a road walked on its sidewalks (Steindamm, sidewalk=both) is not walked itself (docs/cities.md)
    walkable = [w for w in highway_ways if w.tags.get("sgd:walkable") not in ("no", "sidewalk")]
    for way in walkable:
        tags = way.tags
        assert tags["highway"] in ALLOWED_HIGHWAY, way.id
        assert tags["surface"] in ALLOWED_SURFACE, way.id
        assert _plain_number(tags["width"]) > 0
        assert abs(_plain_number(tags["slope"])) < 90
        assert _plain_number(tags["hazard"]) >= 0
        for key in WAY_ATTRIBUTES:
            assert tags[f"sgd:source:{key}"] in SOURCES
    # the four secondary roads are walked on sidewalks only (Steindamm's tagged, the stubs' assumed),
    # never on their carriageway (highway.map: null)
    on_sidewalks = [w for w in highway_ways if w.tags.get("sgd:walkable") == "sidewalk"]
    assert {w.tags["highway"] for w in on_sidewalks} == {"secondary"} and len(on_sidewalks) == 4
    assert all(rules.highway_map[w.tags["highway"]] is None for w in on_sidewalks)
    assert not [w for w in highway_ways if w.tags.get("sgd:walkable") == "no"]
    assert len(walkable) == park_result.summary.walkable == 160
    for node in park_result.data.nodes.values():
        if "barrier" in node.tags:
            assert node.tags["barrier"] in ALLOWED_BARRIER
        if "curb" in node.tags:
            assert 0 <= _plain_number(node.tags["curb"]) <= 0.5


def test_acceptance_summary_counts_match_the_data(park: OsmData, park_result) -> None:
    """Counted independently from the input: SPEC §10's gaps (54 without surface, 157 without width)."""
    ways = [w for w in park.ways.values() if "highway" in w.tags and w.tags["highway"] != "secondary"]
    sources = park_result.summary.as_dict()["sources"]
    assert sources["surface"]["default"] == sum("surface" not in w.tags for w in ways) == 54
    assert sources["width"]["default"] == sum("width" not in w.tags for w in ways) == 153  # 157 minus the 4 secondary
    assert sources["width"]["parsed"] == sum(w.tags.get("width") == "1.0 m" for w in ways) == 3
    assert sources["width"]["osm"] == sum(w.tags.get("width") == "1.5" for w in ways) == 4
    assert park_result.summary.mapped["surface"] == {
        "sett→cobblestone": sum(w.tags.get("surface") == "sett" for w in ways),
        "concrete→asphalt": sum(w.tags.get("surface") == "concrete" for w in ways),
    }
    assert park_result.summary.mapped["highway"]["path→footway"] == sum(w.tags["highway"] == "path" for w in ways)
    assert sources["slope"] == {"default": 160}  # only up/down or no incline in this area
    up_down = [w for w in ways if w.tags.get("incline") in ("up", "down")]
    assert len(up_down) == 15
    for way in up_down:
        slope = float(park_result.data.ways[way.id].tags["slope"])
        sign = 1 if way.tags["incline"] == "up" else -1
        assert slope == sign * (30 if way.tags["highway"] == "steps" else 3)
    lit_no = sum(w.tags.get("lit") == "no" for w in ways)
    assert park_result.summary.hazard_rules["unlit"] == lit_no == 4


def test_acceptance_nothing_deleted_nothing_added(park: OsmData, park_result) -> None:
    out = park_result.data
    assert out.counts() == park.counts() == {"nodes": 2563, "ways": 408, "relations": 46}
    assert all((out.nodes[n.id].lat, out.nodes[n.id].lon) == (n.lat, n.lon) for n in park.nodes.values())
    assert all(out.ways[w.id].nodes == w.nodes for w in park.ways.values())
    assert all(out.relations[r.id].members == r.members for r in park.relations.values())
    assert all(out.get(e.type, e.id).meta == e.meta for e in park.elements())  # type: ignore[union-attr]
    # OSM's own tags survive: every original key is still there, or kept in sgd:orig:<key>,
    # and undoing augment gives back exactly the input's tags, in their order
    for element in park.elements():
        tags = out.get(element.type, element.id).tags  # type: ignore[union-attr]
        for key, value in element.tags.items():
            assert tags.get(key) == value or tags.get(f"sgd:orig:{key}") == value, (element.type, element.id, key)
        assert list(restore_osm_tags(tags)[0].items()) == list(element.tags.items())


def test_acceptance_output_is_josm_readable_xml(park_result, tmp_path: Path) -> None:
    from lxml import etree

    from sgd.osm.io import write_osm

    path = tmp_path / "park.aug.osm"
    write_osm(park_result.data, path)
    root = etree.parse(str(path), etree.XMLParser(resolve_entities=False, no_network=True)).getroot()
    assert root.tag == "osm" and root.get("version") == "0.6"
    assert [child.tag for child in root][:1] == ["bounds"]
    assert len(root.findall("node")) == 2563 and len(root.findall("way")) == 408
    assert read_osm(path).ways[27009416].tags == park_result.data.ways[27009416].tags


def test_acceptance_twice_byte_identical(park: OsmData, park_result, park_osm: Path) -> None:
    once = _xml(park_result.data)
    assert _xml(augment_osm(read_osm(park_osm), now=NOW).data) == once
    assert _xml(augment_osm(_read(once), now=NOW).data) == once

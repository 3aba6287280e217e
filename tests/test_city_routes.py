"""Issue 18 acceptance on two real cities (tests/data/osm): connected, direct, and roads crossed
only at crossings and junctions — through the real pipeline (augment → mesh → route).

- Monaco (2012): tags no sidewalks at all: its secondary and tertiary roads get assumed sidewalks
  (``roads.untagged_sidewalks``), its primary roads are not walked; footways across them are
  unmarked crossings.
- Paris (valhalla's test extract, 2.1 × 1.4 km of the 3rd/4th/11th arrondissements): 974 mapped
  crossings, tactile paving, signals with sound, a few roads with ``sidewalk=*``, most not.

The helpers (tests/helpers/city.py) compute every figure; docs/cities.md lists them. Where a
figure of the issue is missed the test pins the reason (which addresses, which pairs), not a looser
bound.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from sgd.map.mesh import MeshResult
from sgd.osm.model import OsmData
from sgd.routing.profiles import Profile, builtin_profiles
from tests.helpers import city

DATA = Path(__file__).parent / "data" / "osm"
MONACO = DATA / "monaco.osm.gz"
PARIS = DATA / "paris_bss.osm.pbf"


def _steps_ok() -> Profile:
    """The default profile with steps allowed, so that routes reach every part of a hilly city
    (Monaco's footways are full of steps; with the default's hard limits 1 in 3 routes does not
    exist there)."""
    base = builtin_profiles().get("default")
    return dataclasses.replace(
        base, name="steps_ok", limits=dataclasses.replace(base.limits, steps_passable=True, max_curb_m=None),
        highway={**base.highway, "steps": 2.0},
    )  # fmt: skip


@pytest.fixture(scope="module")
def monaco() -> tuple[OsmData, MeshResult]:
    return city.build_city(MONACO, name="monaco")


@pytest.fixture(scope="module")
def paris() -> tuple[OsmData, MeshResult]:
    return city.build_city(PARIS, name="paris")


# -- Monaco -------------------------------------------------------------------------------------


def test_monaco_largest_part_holds_95_percent_of_routable_addresses(monaco: tuple[OsmData, MeshResult]) -> None:
    _, result = monaco
    entries, inside = city.largest_part_share(result)
    assert len(entries) == 26  # with addr:street, one named by its associatedStreet relation
    assert len(inside) == 25  # 96 %
    # the one outside: on a footway of the Rock cut off by untagged primary roads (not assumed to
    # have sidewalks by default; with `primary: both` it is inside, docs/cities.md)
    assert [e.address for e in entries if e not in inside] == ["Avenue saint laurent 3"]


def test_monaco_routes_are_as_direct_as_its_street_network_allows(monaco: tuple[OsmData, MeshResult]) -> None:
    """Issue 18 asks p50(route ÷ straight line) ≤ 1.4. Monaco's 26 street addresses sit on 15
    distinct nodes of the largest part: 105 pairs, all taken. Its own street network — every
    highway way, motorway tunnels and steps included — gives 1.50 for them (the Rock's cliffs,
    the harbours of Fontvieille and La Condamine): 1.4 cannot be reached on this extract by any
    walking route. sgd's walkable graph gives 1.65 (1.88 before sidewalks were assumed on
    untagged secondary and tertiary roads): the rest is the detour of not walking the untagged
    primary roads (with `primary: both`: 1.49, docs/cities.md)."""
    augmented, result = monaco
    pairs = city.sample_address_pairs(result)
    assert len(pairs) == 105 and len({frozenset(p) for p in pairs}) == 105
    network = city.street_network_ratio_p50(augmented, result, pairs)
    ours = city.walk_ratio_p50(result, pairs)
    assert network > 1.4  # the whole street network already misses 1.4
    assert ours == pytest.approx(1.654, abs=0.005)
    assert network == pytest.approx(1.502, abs=0.005)


def test_monaco_no_route_crosses_a_road_except_at_a_crossing_or_junction(
    monaco: tuple[OsmData, MeshResult],
) -> None:
    augmented, result = monaco
    audit = city.find_bad_road_crossings(augmented, result, city.sample_address_pairs(result), profile=_steps_ok())
    assert audit.routes == 105 and audit.edges > 10_000 and audit.at_crossings > 50
    assert audit.bad == ()


# -- Paris --------------------------------------------------------------------------------------


def test_paris_largest_part_holds_every_address(paris: tuple[OsmData, MeshResult]) -> None:
    """54 of 54. Before sidewalks were assumed on untagged secondary and tertiary roads, three were
    cut off (51 of 54, 94.4 %): Rue de Turbigo 55 and 57, on a pedestrian area in the wedge between
    Rue de Turbigo and Rue Réaumur joined to no way, and Rue du Cloître Saint-Merri 4, a pedestrian
    street ending at Rue du Renard. The assumed sidewalks of those roads reach them."""
    _, result = paris
    entries, inside = city.largest_part_share(result)
    assert len(entries) == 54
    assert len(inside) == 54
    for address in ("Rue de Turbigo 55", "Rue de Turbigo 57", "Rue du Cloître Saint-Merri 4"):
        assert address in {e.address for e in inside}


def test_paris_routes_are_direct(paris: tuple[OsmData, MeshResult]) -> None:
    """200 seeded pairs of the 54 addresses' nodes: p50 1.31 (the street network: 1.26), within the
    1.4 asked (1.43 before sidewalks were assumed on untagged secondary and tertiary roads)."""
    augmented, result = paris
    pairs = city.sample_address_pairs(result)
    assert len(pairs) == 200
    ratios = city.walk_ratios(result, pairs)
    assert len(ratios) == 200  # every pair of the largest part routes
    assert float(np.median(ratios)) == pytest.approx(1.313, abs=0.005)
    assert float(np.median(ratios)) <= 1.4
    assert city.street_network_ratio_p50(augmented, result, pairs) < 1.3


@pytest.mark.slow
def test_paris_no_route_crosses_a_road_except_at_a_crossing_or_junction(paris: tuple[OsmData, MeshResult]) -> None:
    augmented, result = paris
    audit = city.find_bad_road_crossings(augmented, result, city.sample_address_pairs(result), profile=_steps_ok())
    assert audit.routes == 200 and audit.edges > 50_000 and audit.at_crossings > 500
    assert audit.bad == ()


@pytest.mark.slow
def test_paris_blind_profile_prefers_signals_with_sound_and_tactile_paving(
    paris: tuple[OsmData, MeshResult],
) -> None:
    """The same 200 pairs with the default and the blind profile (both with steps allowed): the
    blind routes step onto more signals with sound and more tactile paving, and never onto an
    unmarked crossing of a road with more than two lanes or above 30 km/h."""
    _, result = paris
    pairs = city.sample_address_pairs(result)
    blind = builtin_profiles().get("blind")
    blind = dataclasses.replace(
        blind, limits=dataclasses.replace(blind.limits, steps_passable=True, max_curb_m=None),
        highway={**blind.highway, "steps": 2.0},
    )  # fmt: skip
    default = city.count_crossings_used(result, pairs, profile=_steps_ok())
    theirs = city.count_crossings_used(result, pairs, profile=blind)
    assert default.routes == 200 and theirs.routes >= 195
    assert theirs.sound / theirs.crossings > default.sound / default.crossings
    assert theirs.tactile / theirs.crossings > default.tactile / default.crossings
    assert theirs.unmarked_big == 0


def test_paris_address_on_a_cut_off_pedestrian_area_is_reached_from_the_street(
    paris: tuple[OsmData, MeshResult],
) -> None:
    """Rue Saint-Maur 98 lies on the outline of a pedestrian area drawn along its block and joined
    to no street (a mapping defect). Routed by its address, the route ends on Rue Saint-Maur in
    front of it, 6 m from the door, not in the cut-off piece."""
    from sgd.geo import geodesic_distance_m
    from sgd.map.addresses import AddressBook
    from sgd.routing.router import Router

    _, result = paris
    g = result.graph
    route = Router(g, addresses=AddressBook(result.addresses)).route(
        "Rue Saint-Maur 98", start="Boulevard Saint-Martin 25", profile=_steps_ok(), at=0.0
    )
    end = route.path[-1]
    (entry,) = [e for e in result.addresses if e.address == "Rue Saint-Maur 98"]
    assert float(geodesic_distance_m(g.lat[end], g.lon[end], entry.lat, entry.lon)) < 15.0
    assert 1000 < route.length_m < 2500

"""The map as a sensor: what the lidar should see, scan matching, its covariance, the EKF update,
the GNSS sky mask and the simulator's world that is not the map.

The hand-drawn area (metres east/north of 53.555 N, 10.022 E)::

      y (m)
       30 ┤  ┌──────────────────────────┐   building A (way 100), height 20 m, x −30…30
          │  │                          │
       12 ┤  └──────────────────────────┘
          │            ·B (−5, 6) bollard        T (15, 8) tree (circumference 0.94 m)
        0 ┤  n1 ════════════════════════════ n2   footway (way 120), x −40…40
       −2 ┤  ····························        kerb (way 131): 0.1 m, never seen
       −4 ┤  ─ ─ ─ ─ ─ ─ ─ ─ ─ ─ ─ ─ ─ ─         wall 0.3 m (way 130), below the scan plane
       −6 ┤  ════════════════════════════════     fence 1.2 m (way 110), x −40…40
      −10 ┤                            ┌────┐     building C (way 101), 12 m, x 30…40, y −30…−10
          └───────────────────────────────── x (m)
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sgd.drive.ekf import FilterConfig, PoseFilter, PoseMeasurement
from sgd.drive.gnsssky import SkyMask
from sgd.drive.scanmatch import MapFeature, MatchConfig, ScanMap, ScanMatcher, map_features_from_osm, scan_points
from sgd.geo import LocalFrame
from sgd.osm.io import read_osm
from sgd.sim.scenario import LidarConfig, MapErrorConfig
from sgd.sim.sensors import LidarModel
from sgd.sim.world import perturb_world, world_from_osm

from .helpers.sim_area import ORIGIN, ll


def _area(path: Path) -> Path:
    nodes: dict[int, tuple[float, float, dict[str, str]]] = {
        1: (-40, 0, {}),
        2: (40, 0, {}),
        3: (-5, 6, {"barrier": "bollard"}),
        4: (15, 8, {"natural": "tree", "circumference": "0.94"}),
        10: (-30, 12, {}),
        11: (30, 12, {}),
        12: (30, 30, {}),
        13: (-30, 30, {}),
        14: (30, -30, {}),
        15: (40, -30, {}),
        16: (40, -10, {}),
        17: (30, -10, {}),
        20: (-40, -6, {}),
        21: (40, -6, {}),
        22: (-30, -4, {}),
        23: (30, -4, {}),
        24: (-30, -2, {}),
        25: (30, -2, {}),
    }
    ways = {
        100: ([10, 11, 12, 13, 10], {"building": "yes", "height": "20"}),
        101: ([14, 15, 16, 17, 14], {"building": "yes", "building:levels": "4"}),
        110: ([20, 21], {"barrier": "fence"}),
        120: ([1, 2], {"highway": "footway", "surface": "asphalt"}),
        130: ([22, 23], {"barrier": "wall", "height": "0.3"}),
        131: ([24, 25], {"barrier": "kerb"}),
    }
    lines = ["<?xml version='1.0' encoding='UTF-8'?>", "<osm version='0.6' generator='hand'>"]
    for nid, (x, y, tags) in nodes.items():
        lat, lon = ll(x, y)
        body = "".join(f"<tag k='{k}' v='{v}'/>" for k, v in tags.items())
        lines.append(f"  <node id='{nid}' lat='{lat:.8f}' lon='{lon:.8f}' version='1'>{body}</node>")
    for wid, (refs, tags) in ways.items():
        body = "".join(f"<nd ref='{r}'/>" for r in refs) + "".join(f"<tag k='{k}' v='{v}'/>" for k, v in tags.items())
        lines.append(f"  <way id='{wid}' version='1'>{body}</way>")
    lines.append("</osm>")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def area(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _area(tmp_path_factory.mktemp("scanmatch") / "area.osm")


FRAME = LocalFrame(*ORIGIN)


def _scan(world: object, pose: tuple[float, float, float]) -> np.ndarray:
    """The simulator's TiM571 scan at a pose, as points in base_footprint."""
    lidar = LidarModel(LidarConfig(), world, np.random.default_rng(5))  # type: ignore[arg-type]
    x, y, yaw = pose
    ranges = lidar.true_ranges(
        x + 0.8 * math.cos(yaw), y + 0.8 * math.sin(yaw), yaw, np.zeros((0, 4)), np.zeros((0, 3))
    )
    return scan_points(lidar.scan(ranges, 0), (0.8, 0.0, 0.0))


def test_features_are_what_the_scan_plane_cuts(area: Path) -> None:
    features = map_features_from_osm(read_osm(area), scan_height=0.5)
    kinds = sorted((f.kind, f.osm_id) for f in features)
    # the kerb and the 0.3 m wall are below the plane; buildings, the fence, the bollard and the tree are not
    assert kinds == [("bollard", 3), ("building", 100), ("building", 101), ("fence", 110), ("tree", 4)]
    by_id = {f.osm_id: f for f in features}
    assert by_id[100].height == 20.0 and by_id[101].height == 12.0  # height, levels × 3 m
    assert by_id[4].radius == pytest.approx(0.94 / (2 * math.pi), rel=1e-3)


def test_a_scan_matches_back_to_the_true_pose(area: Path) -> None:
    osm = read_osm(area)
    world = world_from_osm(osm, frame=FRAME)
    matcher = ScanMatcher(ScanMap(map_features_from_osm(osm, scan_height=0.5), FRAME))
    truth = (0.0, 0.5, math.radians(20.0))
    points = _scan(world, truth)
    assert len(points) > 300
    # near: a refinement; far (σ 2 m): a grid search first
    for guess, cov in (
        ((0.35, 0.2, truth[2] + 0.03), np.diag([0.1, 0.1, 1e-3])),
        ((2.1, -1.4, truth[2] - 0.04), np.diag([4.0, 4.0, 2e-3])),
    ):
        result = matcher.match(points, guess, cov)
        assert result.ok, result.reason
        sigma = np.sqrt(np.diag(np.asarray(result.cov)))
        # across the corridor (the building's facade, the fence): found, and known to be (to
        # the map's own error, 0.3 m, which no scan removes)
        assert abs(result.pose[1] - truth[1]) < 0.03 and sigma[1] < 0.35
        assert abs(result.pose[2] - truth[2]) < math.radians(0.5)
        # along it only the tree and the bollard tell: less certain, and honest about it
        assert sigma[0] > sigma[1] and abs(result.pose[0] - truth[0]) < 3 * sigma[0]
    assert result.searched and matcher.outcomes["matched"] == 2


def test_along_a_straight_wall_only_the_normal_is_constrained() -> None:
    wall = MapFeature("wall", *zip(ll(-50, 5), ll(50, 5), strict=True), height=2.0)
    matcher = ScanMatcher(ScanMap([wall], FRAME))
    # echoes of the wall 5 m to the left of a robot at the origin facing east
    xs = np.linspace(-15.0, 15.0, 200)
    points = np.column_stack([xs, np.full_like(xs, 5.0)])
    result = matcher.match(points, (0.6, 0.25, 0.0), np.diag([0.2, 0.2, 1e-4]))
    assert result.ok, result.reason
    cov = np.asarray(result.cov)
    assert abs(result.pose[1]) < 0.03  # across the wall: corrected
    assert result.pose[0] == pytest.approx(0.6, abs=0.05)  # along it: left where it was
    assert cov[0, 0] > 100.0 and cov[1, 1] < 0.1  # … and said so
    assert result.constrained == 2  # y and the heading, not x

    # the filter takes it across the wall only
    f = PoseFilter(FilterConfig(), use_gps=True)
    f.initialize(0.0, x=0.6, y=0.25, yaw=0.0, position_variance=0.2)
    assert f.update_pose(PoseMeasurement(0.1, *result.pose, result.cov))  # type: ignore[arg-type]
    x, y = f.state[0], f.state[1]
    # y: the prior's 0.2 m² against the match's 0.09 m² (the map's own error): 0.25 → 0.08 m
    assert abs(y) < 0.1 and x == pytest.approx(0.6, abs=0.02)
    assert f.accepted["scan"] == 1 and math.isfinite(f.last_scan_t)


def _disc_echoes(cx: float, cy: float, r: float) -> np.ndarray:
    """Echoes of a trunk at (cx, cy) seen from the origin: the half of its outline facing it."""
    facing = math.atan2(-cy, -cx)
    a = facing + np.linspace(-1.2, 1.2, 9)
    return np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)])


def test_a_row_of_alike_trees_is_not_taken_for_a_fix() -> None:
    """Trees every 4 m beside a wall: two places 4 m apart look the same. A grid search that
    finds one of them must not claim centimetres along the row (a false lock that the filter
    would then hold against every GPS fix): the match says so, or is refused."""
    wall = MapFeature("wall", *zip(ll(-60, -6), ll(60, -6), strict=True), height=2.0)
    trees = [MapFeature("tree", *zip(ll(x, 3.0), strict=True), height=8.0, radius=0.2) for x in range(-60, 61, 4)]
    matcher = ScanMatcher(ScanMap([wall, *trees], FRAME))
    xs = np.linspace(-15.0, 15.0, 150)
    points = np.vstack(
        [np.column_stack([xs, np.full_like(xs, -6.0)])] + [_disc_echoes(x, 3.0, 0.2) for x in range(-12, 13, 4)]
    )
    result = matcher.match(points, (1.8, 0.4, 0.0), np.diag([4.0, 4.0, 1e-3]))
    if result.ok:
        sigma = np.sqrt(np.diag(np.asarray(result.cov)))
        assert sigma[0] > 1.0, (result.pose, sigma)  # along the row: the alike places spanned
        assert abs(result.pose[1]) < 0.1  # across the wall: found
    else:
        assert result.reason.startswith("nothing constrained"), result.reason


def test_matches_of_the_same_facades_carry_the_maps_error_once() -> None:
    """Twenty matches of one wall in 4 s: the map's error (the wall drawn 0.3 m off) is the
    same in all of them, so the filter must not end up surer than the map across the wall."""
    wall = MapFeature("wall", *zip(ll(-50, 5), ll(50, 5), strict=True), height=2.0)
    matcher = ScanMatcher(ScanMap([wall], FRAME))
    xs = np.linspace(-15.0, 15.0, 200)
    points = np.column_stack([xs, np.full_like(xs, 5.0)])
    alone = matcher.match(points, (0.0, 0.0, 0.0), np.diag([0.2, 0.2, 1e-4]))
    assert alone.ok and np.asarray(alone.cov)[1, 1] >= MatchConfig().map_sigma ** 2
    f = PoseFilter(FilterConfig(), use_gps=True)
    f.initialize(0.0, x=0.0, y=0.0, yaw=0.0, position_variance=4.0)
    for i in range(20):
        t = 0.2 * (i + 1)
        r = matcher.match(points, (0.0, float(f.state[1]), 0.0), np.diag([0.2, 0.2, 1e-4]), t=t)
        assert r.ok and np.asarray(r.cov)[1, 1] > np.asarray(alone.cov)[1, 1]
        f.update_pose(PoseMeasurement(t, *r.pose, r.cov))  # type: ignore[arg-type]
    assert f.accepted["scan"] == 20
    assert math.sqrt(f.covariance[1, 1]) > 0.5 * MatchConfig().map_sigma


def test_no_match_is_counted_and_a_far_match_is_gated() -> None:
    wall = MapFeature("wall", *zip(ll(-50, 5), ll(50, 5), strict=True), height=2.0)
    matcher = ScanMatcher(ScanMap([wall], FRAME), MatchConfig())
    assert not matcher.match(np.zeros((5, 2)), (0.0, 0.0, 0.0)).ok  # too few echoes
    # a scan of something unmapped: a wall 3 m farther than the map's
    xs = np.linspace(-15.0, 15.0, 200)
    result = matcher.match(np.column_stack([xs, np.full_like(xs, 8.0)]), (0.0, 0.0, 0.0), np.diag([0.05, 0.05, 1e-4]))
    assert not result.ok and "mapped surfaces" in result.reason
    assert matcher.outcomes == {"too few echoes": 1, "too few echoes on mapped surfaces": 1}
    f = PoseFilter(FilterConfig(), use_gps=True)
    f.initialize(0.0, x=0.0, y=0.0, yaw=0.0, position_variance=0.01)
    cov = ((0.01, 0.0, 0.0), (0.0, 0.01, 0.0), (0.0, 0.0, 1e-4))
    assert not f.update_pose(PoseMeasurement(0.1, 2.0, 0.0, 0.0, cov))  # 2 m off a 0.1 m σ: gated
    assert f.rejected["scan"] == 1


def test_the_nearest_surface_of_many_small_tiles_is_the_mapped_one(area: Path) -> None:
    """The tiles' tables (each from its own and its neighbours' samples) and a look-up over more
    tiles than are kept: the nearest sample found is the nearest one of all (to the raster's
    cells), and a cache of two tiles answers as one that keeps them all."""
    features = map_features_from_osm(read_osm(area), scan_height=0.5)
    small = ScanMap(features, FRAME, tile=4.0, margin=1.5, cache=2)
    kept = ScanMap(features, FRAME, tile=4.0, margin=1.5)
    xy = np.random.default_rng(7).uniform([-45.0, -35.0], [45.0, 35.0], size=(3000, 2))
    dist, resid, normal = small.nearest(xy)
    assert small.rebuilds > kept.cache  # tiles left and were built again
    for a, b in zip((dist, resid, normal), kept.nearest(xy), strict=True):
        assert np.array_equal(a, b)
    # the brute force: every point's distance to every sample
    true = np.min(
        np.hypot(xy[:, None, 0] - small.surface[None, :, 0], xy[:, None, 1] - small.surface[None, :, 1]), axis=1
    )
    near = true < small.margin  # the nearest sample is within the point's tile's table
    assert near.sum() > 300
    # the raster's cells: point and sample each within a cell of 0.1 m (2 × 0.1 × √2)
    assert (dist[near] <= true[near] + 2 * math.sqrt(2) * small.resolution + 1e-9).all()
    assert (dist[near] >= true[near] - 1e-9).all()
    assert np.allclose(np.hypot(normal[near, 0], normal[near, 1]), 1.0)
    assert (np.abs(resid[near]) <= dist[near] + 1e-9).all()


def test_tables_prepared_between_matches_are_the_ones_a_match_would_build(area: Path) -> None:
    """ScanMap.prepare builds one missing tile a call, the nearest first, until every tile
    within reach is kept; a look-up within reach then builds nothing and answers as a map
    that built its tiles on the way."""
    features = map_features_from_osm(read_osm(area), scan_height=0.5)
    ready = ScanMap(features, FRAME, tile=8.0)
    assert ready.prepare(3.0, 2.0, reach=12.0) and ready.rebuilds == 1
    assert (0, 0) in ready._layers  # the tile (3, 2) is in
    while ready.prepare(3.0, 2.0, reach=12.0):
        assert ready.rebuilds <= 16
    built = ready.rebuilds
    angle = np.random.default_rng(2).uniform(0.0, 2 * math.pi, 2000)
    radius = np.sqrt(np.random.default_rng(3).uniform(0.0, 1.0, 2000)) * 12.0
    xy = np.column_stack([3.0 + radius * np.cos(angle), 2.0 + radius * np.sin(angle)])
    lazy = ScanMap(features, FRAME, tile=8.0)
    for a, b in zip(ready.nearest(xy), lazy.nearest(xy), strict=True):
        assert np.array_equal(a, b)
    assert ready.rebuilds == built and lazy.rebuilds <= built
    # tiles that would crowd the cache are not prepared, nor any for a place that is not a number
    assert not ScanMap(features, FRAME, tile=8.0, cache=8).prepare(3.0, 2.0, reach=12.0)
    assert not lazy.prepare(math.nan, 2.0, reach=12.0)


def test_the_world_is_not_the_map(area: Path) -> None:
    osm = read_osm(area)
    world = world_from_osm(osm, frame=FRAME)
    a = perturb_world(world, MapErrorConfig(bins=20.0, people=20.0, extra_walls=5.0), np.random.default_rng(3))
    b = perturb_world(world, MapErrorConfig(bins=20.0, people=20.0, extra_walls=5.0), np.random.default_rng(3))
    assert np.array_equal(a.seg, b.seg) and np.array_equal(a.disc, b.disc)  # seeded
    # building A moved and turned as a whole: its sides keep their lengths, its position does not
    sel0, sel1 = world.seg_id == 100, a.seg_id == 100
    length = lambda s: np.hypot(s[:, 2] - s[:, 0], s[:, 3] - s[:, 1])  # noqa: E731
    assert np.allclose(length(world.seg[sel0]), length(a.seg[sel1]))
    assert not np.allclose(world.seg[sel0], a.seg[sel1])
    # unmapped objects stand beside the footway, never on it
    extra = a.disc[a.disc_id < 0]
    assert len(extra) > 5 and (np.abs(extra[:, 1]) >= 1.4 - 1e-9).all()
    assert (a.seg_id < 0).any()
    # and the matcher still finds the robot, a little off (the map is off)
    matcher = ScanMatcher(ScanMap(map_features_from_osm(osm, scan_height=0.5), FRAME))
    result = matcher.match(_scan(a, (0.0, 0.5, 0.3)), (0.3, 0.3, 0.32), np.diag([0.1, 0.1, 1e-3]))
    assert result.ok, result.reason
    assert math.hypot(result.pose[0], result.pose[1] - 0.5) < 0.6


def test_the_sky_mask_rejects_a_canyon_and_keeps_an_open_square() -> None:
    def box(x0: float, y0: float, x1: float, y1: float, h: float) -> MapFeature:
        pts = [ll(x0, y0), ll(x1, y0), ll(x1, y1), ll(x0, y1), ll(x0, y0)]
        return MapFeature("building", tuple(p[0] for p in pts), tuple(p[1] for p in pts), h)

    # a 6 m street between two 25 m blocks, 200 m long
    sky = SkyMask([box(-100, 3, 100, 20, 25.0), box(-100, -20, 100, -3, 25.0)], FRAME)
    canyon = sky.verdict(0.0, 0.0)
    assert canyon.reject and canyon.hidden > 0.75
    beside = sky.verdict(0.0, -40.0)  # 20 m south of the blocks: the north sky hidden only
    assert not beside.reject and 1.0 < beside.factor < 10.0
    assert sky.verdict(0.0, -300.0).factor == 1.0

"""``sgd drive`` acceptance in the simulator (seeded; the drive's code is the robot's).

- L-1: the 20 validation routes with an RTK receiver (with ``SGD_DRIVE_FULL=1`` also the README's
  drive): each arrives, without contact, within 1.0 m of its door where the destination is an
  address (issue 16), within 0.5 m of the route's end elsewhere; the u-blox 6 on the same routes.
- S-1…S-5: 100 seeded runs per safety scenario on the hand-drawn lane (tests/helpers/drive.py).

- Obstacles: a parked car reported to a real ``sgd serve`` and driven around.

By default a balanced, seeded part runs: 5 routes to the end (each point once as start and once
as destination: both addresses' door approaches, the longest route past its bollard, a start on
a building's outline), the first minute of 5 routes with the u-blox 6, 10 runs per safety
scenario (every device × fault kind once). ``SGD_DRIVE_FULL=1`` runs all of it (the 20 routes
and the README's drive, 20 u-blox minutes, 100 runs per scenario; see ``tests/helpers/drive.py``);
``tests/benchmarks/validate_drive.py`` drives the 20 routes to their ends with both receivers
for docs/drive-validation.md. docs/testing.md lists which acceptance is checked where.

The batches run on both cores (``SGD_TEST_WORKERS``) in one process pool per test session.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sgd.drive.core import DriveConfig
from sgd.drive.headless import run_headless
from sgd.robot.params import default_robot
from sgd.sim import Obstacle, Position, Scenario
from sgd.sim.scenario import GnssConfig
from tests.helpers import drive as kit
from tests.helpers.park import VALIDATION_POINTS

#: The destinations that are addresses: the drive is sent to a door (the route's ``to.door``)
#: and must end within 1.0 m of it (the nearest point of the true footprint, issue 16); the
#: others (positions) within 0.5 m of the route's end.
DOOR_DESTINATIONS = {"Berliner Tor 21", "Stiftstraße 69"}


@pytest.fixture(scope="module")
def rtk_drives() -> list[dict]:
    jobs = [(a, b, "rtk", 1) for a, b in kit.L1_PAIRS]
    if kit.FULL:
        # and the README's drive: the thesis's main route from the U-Bahn exit's position itself
        jobs.append((*kit.README, "rtk", 1))
    return kit.batch(kit.drive_park, jobs)


def test_l1_the_twenty_validation_routes_with_rtk(rtk_drives: list[dict]) -> None:
    assert len(rtk_drives) == (21 if kit.FULL else 5)
    assert {d["pair"][1] for d in rtk_drives} == set(VALIDATION_POINTS)
    for d in rtk_drives:
        _a, b = d["pair"]
        assert d["state"] == "arrived", d
        # never touching anything, from the start on: a route that leaves by a door whose way
        # begins on its wall starts where a robot at the door stands (sgd.drive.doorway.door_start)
        assert d["contact"] is False, d
        if b in DOOR_DESTINATIONS:
            assert d["door_distance"] is not None and d["door_distance"] <= 1.0, d
        else:
            assert d["door_distance"] is None, d
            assert d["destination_error"] <= 0.5, d
    ct = np.concatenate([d["cross_track"] for d in rtk_drives])
    assert np.percentile(ct, 95) <= 0.30  # L-1, over every metre driven
    fused = np.concatenate([d["fused"] for d in rtk_drives])
    assert np.sqrt(np.mean(fused**2)) < 0.2


def test_ublox_drives_stay_safe_and_fuse_better_than_raw_gps() -> None:
    """The u-blox 6 on the validation routes, 60 s each (the full drives: tests/benchmarks/validate_drive.py)."""
    runs = kit.batch(_ublox_minute, kit.UBLOX_PAIRS)
    assert all(r["state"] in ("driving", "arrived", "stopped") for r in runs)
    fused = np.concatenate([r["fused"] for r in runs])
    raw = np.concatenate([r["gps"] for r in runs])
    rms_fused, rms_raw = float(np.sqrt(np.mean(fused**2))), float(np.sqrt(np.mean(raw**2)))
    assert rms_fused <= 0.7 * rms_raw, (rms_fused, rms_raw)


def _ublox_minute(pair: tuple[str, str]) -> dict:
    a, b = pair
    res = run_headless(
        Scenario(seed=2, gnss=GnssConfig(model="ublox6")),
        VALIDATION_POINTS[b],
        start=kit.route_start(a, b),
        routes=kit.park_routes(),
        robot=default_robot(),
        low_barriers=kit.park_barriers(),
        world=kit.park_world(),
        duration=60.0,
    )
    return {"state": res.state, "fused": res.fused_errors(), "gps": res.gps_errors()}


# -- the safety batches (100 seeded runs each with SGD_DRIVE_FULL=1) ---------------------------------


SEEDS = kit.SAFETY_SEEDS


def test_s2_s5_a_parked_car_across_the_way() -> None:
    runs = kit.batch(kit.approach_run, [("car", s) for s in SEEDS])
    for r in runs:
        assert r["min_in_way"] >= 1.0, r  # S-2: never nearer than the safety distance
        assert r["stopped_at"] is not None and r["replans"] == 0, r  # stopped, and waiting
        assert r["first_seen"] >= 9.9, r  # seen as soon as it is within 10 m
        assert r["lidar_far"] == 0.0, r  # no slowing for it beyond 10.5 m
        assert r["v_near"] <= 0.85 * 1.2, r  # S-5: slower (than the walking speed, 1.2 m/s) within 10 m


def test_s4_a_50_mm_bollard_is_seen_in_time() -> None:
    runs = kit.batch(kit.approach_run, [("bollard", s) for s in SEEDS])
    for r in runs:
        # the beam rule guarantees a 50 mm object from 8.6 m (one beam); two scans in a row
        assert r["first_seen"] >= 8.0, r
        assert r["min_in_way"] >= 1.0, r  # passed, never nearer than 1 m while in the way


def test_s2_a_pedestrian_is_waited_out() -> None:
    runs = kit.batch(kit.pedestrian_run, list(SEEDS))
    for r in runs:
        assert r["min_distance_moving"] >= 1.0, r
        assert r["replans"] == 0, r  # it moved: never reported, never driven round
        assert r["held_s"] > 0.5, r
        assert r["final_x"] - r["start_x"] > 12.0, r  # and on again once it had gone


def test_s3_letting_go_of_a_handle_stops_within_100_ms() -> None:
    runs = kit.batch(kit.touch_run, list(SEEDS))
    for r in runs:
        assert r["moving_before"], r
        assert r["zero_after_s"] <= 0.100, r
        assert r["nonzero_while_off"] == 0, r
        assert r["resumed"], r


def test_a_frozen_or_lost_sensor_stops_within_half_a_second() -> None:
    runs = kit.batch(kit.fault_run, list(SEEDS))
    assert {(r["device"], r["kind"]) for r in runs} == {
        (d, k) for d in ("gps", "feather", "touch", "motor", "lidar") for k in ("freeze", "unplug")
    }
    for r in runs:
        assert r["moving_before"], r
        if r["device"] == "motor" and r["kind"] == "unplug":
            assert r["sent_after"] == 0, r  # nothing reaches an unplugged controller: its watchdog stops it
            continue
        assert r["zero_after_s"] <= 0.5, r


def test_s1_a_route_that_would_leave_less_than_20_percent_is_refused() -> None:
    runs = kit.batch(kit.battery_run, list(SEEDS))
    for r in runs:
        assert r["refused"], r
        assert "at least 20 % must remain, S-1" in r["message"]


def test_s1_the_drive_stops_when_the_battery_drains_faster_than_planned() -> None:
    base = kit.lane_scenario(3)
    # a worn pack: 10 Wh left of the 158 Wh the robot file says, so the charge falls 16 times
    # faster than planned; the check at the start passes, the rule fails on the way
    scenario = dataclasses.replace(base, battery=dataclasses.replace(base.battery, soc=0.25, capacity_wh=10.0))
    said: list[str] = []
    from sgd.drive.announce import Announcer

    res = kit.lane_drive(scenario, duration=120.0, announcer=Announcer(lambda a: said.append(a.text)))
    assert res.state == "stopped" and res.drive.detail.startswith("battery:")
    assert any("battery is too low" in s for s in said)
    assert res.sim.truth().soc >= 0.19  # stopped while the 20 % could still be kept, near enough
    assert res.motors.sent[-1][1:] == (0, 0)


def test_a_parked_car_is_reported_to_sgd_serve_and_driven_around(tmp_path) -> None:
    from sgd.drive.routesource import ServerRoutes
    from sgd.server.client import MapClient
    from tests.helpers.serve import SgdServe

    a, b = "Stiftstraße 69", "U Berliner Tor exit"
    start = kit.route_start(a, b)
    plan = kit.park_routes().route(start, VALIDATION_POINTS[b], profile=None)
    # the car stands across the footway 25 m along the route
    car_at = _point_along(plan, 25.0)
    with (
        SgdServe(tmp_path, "--obstacles", str(tmp_path / "obstacles.db")) as server,
        MapClient("127.0.0.1", server.port) as client,
    ):
        routes = ServerRoutes(client, robot="robot-1")
        scenario = Scenario(
            seed=4,
            gnss=GnssConfig(model="rtk"),
            obstacles=(Obstacle(type="car", at=Position(lat=car_at[0], lon=car_at[1]), heading=car_at[2] + 90.0),),
        )
        res = run_headless(
            scenario,
            VALIDATION_POINTS[b],
            start=start,
            routes=routes,
            robot=default_robot(),
            world=kit.park_world(),
            config=DriveConfig(block_time=5.0),
        )
        assert res.state == "arrived", res.drive.detail
        assert res.drive.replans == 1 and len(res.drive.routes_taken) == 2
        assert res.destination_error() <= 0.5
        assert min(res.trace.scripted_in_way) >= 1.0
        stored = client.obstacles()
        assert len(stored) == 1 and stored[0]["reporter"] == "robot-1"
        # a second robot asking for the same trip now gets a way round the car
        second = ServerRoutes(client, robot="robot-2").route(_latlon(start), VALIDATION_POINTS[b], profile=None)
        assert _distance_to_route(second, car_at) > 3.0 > _distance_to_route(plan, car_at)


def _latlon(text: str) -> tuple[float, float]:
    lat, lon = (float(v) for v in text.split(","))
    return lat, lon


def _point_along(route: dict, metres: float) -> tuple[float, float, float]:
    """(lat, lon, heading° cw from north) of the route's point ``metres`` from its start."""
    from sgd.geo import LocalFrame

    wps = route["waypoints"]
    frame = LocalFrame(wps[0]["lat"], wps[0]["lon"])
    x, y = frame.to_xy([w["lat"] for w in wps], [w["lon"] for w in wps])
    pts = np.column_stack([x, y])
    legs = np.hypot(*np.diff(pts, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(legs)])
    k = int(np.searchsorted(cum, metres) - 1)
    f = (metres - cum[k]) / legs[k]
    p = pts[k] + f * (pts[k + 1] - pts[k])
    lat, lon = frame.to_latlon(p[0], p[1])
    dx, dy = pts[k + 1] - pts[k]
    return float(lat), float(lon), (90.0 - math.degrees(math.atan2(dy, dx))) % 360.0


def _distance_to_route(route: dict, point: tuple[float, float, float]) -> float:
    from sgd.geo import LocalFrame

    frame = LocalFrame(point[0], point[1])
    wps = route["waypoints"]
    x, y = frame.to_xy([w["lat"] for w in wps], [w["lon"] for w in wps])
    from sgd.drive.headless import _distance_to_polyline

    return float(_distance_to_polyline(np.array([[0.0, 0.0]]), np.column_stack([x, y]))[0])

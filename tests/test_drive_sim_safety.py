"""``sgd drive`` acceptance in the simulator (seeded; the drive's code is the robot's): S-1…S-5.

100 seeded runs per safety scenario (``SGD_DRIVE_FULL=1``) on the hand-drawn lane
(tests/helpers/drive.py); by default 10 per scenario (every device × fault kind once, every
hand). The routes (L-1) are in ``tests/test_drive_sim.py``. The batches run on both cores
(``SGD_TEST_WORKERS``) in one process pool per test session.
"""

from __future__ import annotations

import dataclasses

import pytest

from tests.helpers import drive as kit

SEEDS = kit.SAFETY_SEEDS


@pytest.mark.slow
def test_s2_s5_a_parked_car_across_the_way() -> None:
    runs = kit.batch(kit.approach_run, [("car", s) for s in SEEDS])
    for r in runs:
        assert r["min_in_way"] >= 1.0, r  # S-2: never nearer than the safety distance
        assert r["stopped_at"] is not None and r["replans"] == 0, r  # stopped, and waiting
        assert r["first_seen"] >= 9.9, r  # seen as soon as it is within 10 m
        assert r["lidar_far"] == 0.0, r  # no slowing for it beyond 10.5 m
        assert r["v_near"] <= 0.85 * 1.2, r  # S-5: slower (than the walking speed, 1.2 m/s) within 10 m


@pytest.mark.slow
def test_s4_a_50_mm_bollard_is_seen_in_time() -> None:
    runs = kit.batch(kit.approach_run, [("bollard", s) for s in SEEDS])
    for r in runs:
        # the beam rule guarantees a 50 mm object from 8.6 m (one beam); two scans in a row
        assert r["first_seen"] >= 8.0, r
        assert r["min_in_way"] >= 1.0, r  # passed, never nearer than 1 m while in the way


@pytest.mark.slow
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

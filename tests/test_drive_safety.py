"""The safety layers and the subsumption manager (sgd.drive.safety) on synthetic inputs.

Lidar scans are ray cast with the simulator's caster against hand-placed objects and encoded
as TiM571 telegrams (811 beams from −45° in steps of 0.3333°, device 90° = forward)::

        y (left)
        ^
        |      o  <- object at (x, y) in base_footprint
    [robot]--lidar(0.8, 0)------> x (forward)
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from sgd.devices.cola import make_scan
from sgd.devices.messages import LaserRange, TouchReading
from sgd.devices.touch import HandsMonitor
from sgd.drive.safety import (
    LidarLayer,
    SafetyConfig,
    SubsumptionManager,
    TouchLayer,
    UserDistanceLayer,
    Verdict,
    min_beams,
)
from sgd.errors import ParameterError
from sgd.robot.params import default_robot
from sgd.sim.raycast import cast_fan

STEP = math.radians(0.3333)


def scan_of(*, discs=(), segments=(), mount=(0.8, 0.0)):
    """A scan of discs (x, y, radius) and segments (x1, y1, x2, y2) given in base_footprint."""
    start = math.radians(-45.0 - 90.0)  # device −45°, device 90° = the robot's x axis
    ranges, _ = cast_fan(
        mount,
        start,
        STEP,
        811,
        discs=np.array(discs, dtype=float).reshape(-1, 3),
        segments=np.array(segments, dtype=float).reshape(-1, 4),
        max_range=25.0,
    )
    mm = np.where(np.isfinite(ranges), np.round(ranges * 1000.0), 0)
    return make_scan([int(v) for v in mm])


def test_the_beam_rule_numbers_of_the_docs() -> None:
    # a 50 mm object spans w / (r·Δφ) beams: 0.86 at 10 m; at least 1 within 8.59 m, 2 within
    # 4.30 m, 4 within 2.15 m, 6 within 1.43 m, 8 within 1.07 m
    assert pytest.approx(0.859, abs=1e-3) == 0.05 / (10.0 * STEP)
    assert [0.05 / (n * STEP) for n in (1, 2, 4, 6, 8)] == pytest.approx([8.595, 4.298, 2.149, 1.433, 1.074], abs=1e-3)
    expected = {10.0: 1, 8.5: 1, 4.29: 2, 2.1: 4, 1.4: 6, 1.0: 8}
    assert {r: min_beams(r, width=0.05, step_rad=STEP) for r in expected} == expected


def _layer(**config) -> LidarLayer:
    return LidarLayer(default_robot(), config=SafetyConfig(**config))


def _judge(layer: LidarLayer, scans, *, t0: float = 0.0, v_ref: float = 0.9, curvature: float = 0.0):
    verdict = None
    for i, scan in enumerate(scans):
        t = t0 + i / 15.0
        layer.update(scan, t)
        verdict = layer.verdict(t, curvature=curvature, v_ref=v_ref, v=v_ref)
    return verdict


def test_a_50_mm_bollard_at_8_m_is_seen_and_slows_the_robot() -> None:
    layer = _layer()
    bollard = scan_of(discs=[(0.8 + 8.0, 0.0, 0.025)])
    beams = sum(1 for v in bollard.channels16[0].values if 0 < v < 8100)
    assert beams >= 1
    verdict = _judge(layer, [bollard, bollard])
    assert verdict is not None and not verdict.stop
    assert layer.obstacle is not None and layer.obstacle.distance == pytest.approx(7.975, abs=0.03)
    assert verdict.speed_cap < 0.9  # S-5: slower from 10 m
    # seen in one scan only (a flicker): not an obstacle yet
    fresh = _layer()
    once = _judge(fresh, [scan_of(), bollard])
    assert once is not None and math.isinf(once.speed_cap) and fresh.obstacle is None


def test_a_lone_spurious_return_close_by_is_ignored_but_a_real_object_is_not() -> None:
    layer = _layer()
    values = [0] * 811
    values[405] = 2000  # one beam straight ahead says 2 m: a 50 mm object there would give 4
    lone = make_scan(values)
    verdict = _judge(layer, [lone, lone])
    assert verdict is not None and math.isinf(verdict.speed_cap)
    post = scan_of(discs=[(0.8 + 2.0, 0.0, 0.025)])
    assert sum(1 for v in post.channels16[0].values if 0 < v < 2100) >= 4
    verdict = _judge(_layer(), [post, post])
    assert verdict is not None and 0 < verdict.speed_cap < 0.5


def test_stop_before_the_safety_distance_and_resume_only_when_clear() -> None:
    layer = _layer()
    wall = scan_of(segments=[(0.8 + 1.25, -2.0, 0.8 + 1.25, 2.0)])
    verdict = _judge(layer, [wall, wall])
    assert verdict is not None and verdict.stop and "obstacle at 1.25" in verdict.reason
    assert layer.blocked
    clear = scan_of()
    # the way is clear again, but only for half a second: still held
    t = 2 / 15.0
    for i in range(8):
        layer.update(clear, t + i / 15.0)
        v = layer.verdict(t + i / 15.0, v_ref=0.9, v=0.9)
    assert v.stop and "waiting" in v.reason
    for i in range(8, 20):
        layer.update(clear, t + i / 15.0)
        v = layer.verdict(t + i / 15.0, v_ref=0.9, v=0.9)
    assert not v.stop and not layer.blocked


def test_the_speed_falls_from_10_m_and_reaches_zero_at_the_stop_distance() -> None:
    layer = _layer()
    caps = [layer.speed_cap(d, 0.9) for d in (12.0, 9.99, 8.0, 5.0, 3.0, 2.0, 1.5, 1.3, 1.0)]
    assert math.isinf(caps[0]) and caps[1] == pytest.approx(0.9, abs=0.01)
    assert all(a >= b for a, b in itertools.pairwise(caps))
    assert caps[-2] == 0.0 and caps[-1] == 0.0
    assert layer.stop_distance == pytest.approx(1.3)  # 1.0 m (S-2) + 0.3 m margin


def test_the_corridor_bends_with_the_circle_steered() -> None:
    # a post 2.2 m ahead of the lidar and 1.3 m to the left: beside a straight corridor, in a left turn's
    post = scan_of(discs=[(3.0, 1.3, 0.1)])
    straight = _judge(_layer(), [post, post])
    assert straight is not None and math.isinf(straight.speed_cap)
    left = _layer()
    left.set_motion(0.25, 0.9, 0.9)
    turning = _judge(left, [post, post], curvature=0.25)
    assert turning is not None and turning.speed_cap < 0.9


def test_a_circle_bent_between_two_scans_is_judged_on_the_last_two_scans_at_once() -> None:
    # a post of 10 cm 0.7 m along a left circle of 1 m radius (its near side 0.67 m), 0.9 m left
    # of the straight corridor
    post = scan_of(discs=[(1.5, 0.9, 0.05)])
    layer = _layer()
    straight = _judge(layer, [post, post])
    assert straight is not None and not straight.stop
    # no new scan since: the follower bends its circle onto the post; the command going out now
    # is judged on its own circle, the post confirmed by the two scans that both saw it
    bent = layer.verdict(1 / 15 + 0.05, curvature=1.0, v_ref=0.9, v=0.9)
    assert bent.stop and bent.reason == "obstacle at 0.67 m", bent.reason
    # S-4 still holds on the new circle: seen by the latest scan only, it is not an obstacle yet
    once = _layer()
    _judge(once, [scan_of(), post])
    flicker = once.verdict(1 / 15 + 0.05, curvature=1.0, v_ref=0.9, v=0.9)
    assert not flicker.stop and once.obstacle is None
    # ... and confirmed by the next scan that sees it again
    once.update(post, 2 / 15)
    assert once.verdict(2 / 15, curvature=1.0, v_ref=0.9, v=0.9).stop


def test_turning_on_the_spot_needs_a_free_turning_circle() -> None:
    layer = _layer()
    side = scan_of(segments=[(0.5, 0.9, 1.5, 0.9)])  # a wall 0.9 m to the left, beside the front
    layer.update(side, 0.0)
    v = layer.verdict(0.0, rotating=True)
    assert not v.rotate and not v.stop
    layer.update(scan_of(), 0.1)
    assert layer.verdict(0.1, rotating=True).rotate


def test_a_stale_or_lost_lidar_stops() -> None:
    layer = _layer()
    assert layer.verdict(0.0).stop  # nothing yet
    layer.update(scan_of(), 0.0)
    assert not layer.verdict(0.2).stop
    stale = layer.verdict(0.31)
    assert stale.stop and stale.stale and "stale" in stale.reason
    layer.update(scan_of(), 0.4)
    layer.watch.lost = True
    assert layer.verdict(0.41).stop


def _touch(t_ms: int, right: int, left: int) -> TouchReading:
    return TouchReading(t_ms, right, left, t_host=t_ms / 1000.0)


def test_letting_go_stops_at_the_first_reading_below_the_threshold() -> None:
    layer = TouchLayer()
    monitor = HandsMonitor()
    for i in range(4):
        layer.update(_touch(50 * i, 3200, 3200), i * 0.05)
        monitor.update(_touch(50 * i, 3200, 3200))
    assert layer.both and not layer.verdict(0.16).stop
    # the strip discharges: 1550 on the next reading; the moving average still says 'on'
    release = _touch(200, 3200, 1550)
    assert monitor.update(release).both
    assert not layer.update(release, 0.2)
    verdict = layer.verdict(0.2)
    assert verdict.stop and verdict.reason == "a hand is off a handle"
    assert layer.verdict(0.2 + 0.26).stale  # no readings: stale


def test_the_user_laser_rule() -> None:
    layer = UserDistanceLayer()
    layer.update(LaserRange(300.0, 0, 3.0, 0.2), 0.0)
    assert layer.verdict(0.01) == Verdict(1, "user distance")
    for i in range(40):  # the user falls back to 600 mm (smoothed (4·old + new)/5)
        layer.update(LaserRange(600.0, 0, 1.5, 0.2), 0.02 * (i + 1))
    v = layer.verdict(0.81)
    assert not v.stop and v.factor == pytest.approx((350 - 600) / 400 + 1, abs=0.01)
    layer.update(LaserRange(3500.0, 2, 0.1, 0.2), 0.82)  # nobody: the peak is below 1
    assert layer.verdict(0.83).stop


def test_the_manager_applies_the_levels_in_priority_order() -> None:
    m = SubsumptionManager()
    free = [Verdict(0, "touch"), Verdict(1, "user distance"), Verdict(2, "lidar"), Verdict(9, "path follower")]
    d = m.arbitrate(free, 0.9, 0.3, rotating=False)
    assert (d.v, d.yaw_rate, d.active_level) == (0.9, 0.3, 9)
    slow = [
        Verdict(1, "user distance", factor=0.5, reason="user at 550 mm"),
        Verdict(2, "lidar", speed_cap=0.3, reason="obstacle at 4 m"),
    ]
    d = m.arbitrate(slow, 0.9, 0.3, rotating=False)
    assert d.v == pytest.approx(0.3) and d.yaw_rate == pytest.approx(0.1)  # the curvature is kept
    assert d.active_level == 1 and d.reason == "user at 550 mm"
    stops = [
        Verdict(2, "lidar", stop=True, reason="obstacle at 1.2 m"),
        Verdict(0, "touch", stop=True, reason="a hand is off"),
    ]
    d = m.arbitrate(stops, 0.9, 0.3, rotating=False)
    assert d.stopped and d.active_level == 0
    d = m.arbitrate([Verdict(2, "lidar", rotate=False)], 0.0, 0.5, rotating=True)
    assert d.stopped and d.active_level == 2
    assert m.arbitrate(free, math.nan, 0.0, rotating=False).stopped
    with pytest.raises(ParameterError, match="level 10"):
        m.arbitrate([Verdict(10, "x")], 0.0, 0.0, rotating=False)

"""Obstacles on curves and in junctions, and level 3's sweep against walls at angles, end to end.

Hand-drawn areas (:func:`tests.helpers.drive.drawn_osm`: metres around the kit's origin), each
with fences 8 m off the ways for the lidar to see, driven headless with an RTK receiver at the
fastest built-in profile (1.2 m/s), the map's errors off — the drive is judged against its own
map::

      the curve (right turn, R = 4 m)      the junction (left turn)      the angled wall
                                                   ║
      ══════════╗                                  ║ n → dest            ══════╲═══════
        ▶       ║ car across it at 45°     ▶  ═════╬═════ ▮ car         ▶       ╲ wall 0.3 m
                ║                                                                ╲ at 30° / 60°
                ║ dest

Each test fails when the rule it is about is taken out (measured by disabling it for a run):

- *the car across a curve*: without the lidar's stop the robot drives into it. The corridor bent
  along the steered circle is not what saves it here — forced straight, the car (across the
  whole way) still comes into the corridor in time (0.91 m of clearance against 0.86 m);
- *the car across the straight-on branch of a junction*: with the corridor forced straight
  the robot, turning left past it, stopped for it, waited 32 s and re-planned twice instead of
  arriving;
- *the bollard on the curve's inner lane*: with the lidar layer judging each scan only on the
  circle commanded when it came (the old rule) the follower's circle bent onto the bollard
  between two scans goes out unjudged for two cycles and the body passes it at 6 mm;
- *the angled low wall*: without level 3 the robot drives through it at both angles; with the
  sweep's footprint narrowed to its centre line the body's corner touches the 30° wall (at 60°
  it stops 0.30 m short still).
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from sgd.sim import Obstacle, Position
from tests.helpers import drive as kit
from tests.helpers.sim_area import ll

FENCE = {"barrier": "fence", "height": "1.2"}
R = 4.0


def _curve_area(tmp_path: Path) -> Path:
    """A footway east to (0, 0), a right-hand arc of radius ``R`` to (R, −R), then south."""
    arc = [(R * math.sin(math.radians(a)), -R + R * math.cos(math.radians(a))) for a in range(0, 91, 10)]
    ways = {
        12: ([(-40.0, 0.0), *arc, (R, -40.0)], kit.FOOTWAY),
        21: ([(-45.0, 10.0), (R + 12.0, 10.0), (R + 12.0, -45.0)], FENCE),
        22: ([(-45.0, -8.0), (R - 8.0, -8.0), (R - 8.0, -45.0)], FENCE),
    }
    return kit.drawn_osm(tmp_path / "curve.osm", ways)


def test_a_car_across_a_curve_stops_the_robot_before_it(tmp_path: Path) -> None:
    """A car parked across the way 45° into the bend, out of the straight line the robot comes
    along: the lidar stops the robot at its stop distance along the circle it steers."""
    at = math.radians(45.0)
    lat, lon = ll(R * math.sin(at), -R + R * math.cos(at))
    car = Obstacle(type="car", at=Position(lat=lat, lon=lon), heading=45.0)  # its length along the radius
    res = kit.drawn_drive(
        _curve_area(tmp_path), (-20.0, -0.75), 90.0, (R - 0.75, -30.0), obstacles=(car,), duration=40.0
    )
    assert not res.contact
    # S-2 stops at 1.0 m from the lidar; the footprint's front is 0.12 m ahead of it (measured: 0.86 m)
    assert res.min_clearance >= 0.75, res.min_clearance
    assert res.state == "driving" and "obstacle" in res.drive.detail, res.drive.detail  # still waiting for it


def test_a_bollard_on_the_inner_side_of_a_curve_keeps_the_corridors_margin(tmp_path: Path) -> None:
    """A 10 cm bollard on the robot's lane 70° into the curve, passed on its outer side: the
    follower bends its circle onto it between two scans; the first command on that circle is
    judged on the last two scans and stops the robot with the corridor's least margin kept
    (measured: 5.7 cm; 6 mm with the scans judged on the circle of their own time)."""
    at = math.radians(70.0)
    lat, lon = ll((R - 1.0) * math.sin(at), -R + (R - 1.0) * math.cos(at))  # on the robot's (inner) lane
    bollard = Obstacle(type="bollard", at=Position(lat=lat, lon=lon), diameter=0.1)
    res = kit.drawn_drive(
        _curve_area(tmp_path), (-20.0, -0.75), 90.0, (R - 0.75, -30.0), obstacles=(bollard,), duration=40.0
    )
    assert not res.contact
    assert res.min_clearance >= 0.05, res.min_clearance  # the corridor's least margin


def _junction_area(tmp_path: Path) -> Path:
    """A footway east through (0, 0) and a branch north from it."""
    ways = {
        12: ([(-40.0, 0.0), (0.0, 0.0), (40.0, 0.0)], kit.FOOTWAY),
        13: ([(0.0, 0.0), (0.0, 40.0)], kit.FOOTWAY),
        21: ([(-45.0, -8.0), (45.0, -8.0)], FENCE),
        22: ([(-45.0, 8.0), (-8.0, 8.0), (-8.0, 45.0)], FENCE),
        23: ([(8.0, 45.0), (8.0, 8.0), (45.0, 8.0)], FENCE),
    }
    return kit.drawn_osm(tmp_path / "junction.osm", ways)


def test_a_car_across_the_straight_on_branch_does_not_stop_a_robot_turning_off(tmp_path: Path) -> None:
    """The route turns left at the junction; a car stands across the way straight on, its near
    side 1.7 m past the junction's centre: it is ahead of the robot until the turn, never on the
    circle the robot steers."""
    lat, lon = ll(2.6, 0.0)
    car = Obstacle(type="car", at=Position(lat=lat, lon=lon), heading=0.0)  # across the east branch
    res = kit.drawn_drive(_junction_area(tmp_path), (-20.0, -0.75), 90.0, (0.75, 25.0), obstacles=(car,), duration=60.0)
    assert res.state == "arrived", res.drive.detail
    assert res.drive.replans == 0  # never reported as blocking the way
    assert not res.contact and res.min_clearance >= 0.3, res.min_clearance  # measured: 0.49 m at its corner


@pytest.mark.parametrize("angle", [30.0, 60.0])
def test_level_3_stops_before_a_low_wall_across_the_way_at_an_angle(tmp_path: Path, angle: float) -> None:
    """A garden wall 0.30 m high (below the lidar's 0.50 m scan plane) across the footway at 30° or
    60° to it: one of the body's front corners reaches it first. Level 3 sweeps the footprint
    along the circle and stops the robot short of it; the drive ends stopped for the low
    obstacle after its wait, and never reports it as an obstacle (it is on the map)."""
    c, s = math.cos(math.radians(angle)), math.sin(math.radians(angle))
    half = 2.5 / s  # across the 3 m footway and a metre beyond each edge
    ways = {
        12: ([(-40.0, 0.0), (0.0, 0.0), (40.0, 0.0)], kit.FOOTWAY),
        40: ([(5.0 - half * c, -half * s), (5.0 + half * c, half * s)], {"barrier": "wall", "height": "0.3"}),
        21: ([(-45.0, -8.0), (45.0, -8.0)], FENCE),
        22: ([(-45.0, 8.0), (45.0, 8.0)], FENCE),
    }
    area = kit.drawn_osm(tmp_path / "wall.osm", ways)
    res = kit.drawn_drive(area, (-10.0, -0.75), 90.0, (25.0, -0.75), duration=40.0, low_barriers=True)
    assert res.state == "stopped" and res.drive.detail.startswith("low obstacle: a 0.30 m wall (way 40)"), (
        res.drive.detail
    )
    assert res.drive.replans == 0
    assert not res.contact and res.min_clearance >= 0.2, res.min_clearance  # measured: 0.38 m (30°), 0.49 m (60°)

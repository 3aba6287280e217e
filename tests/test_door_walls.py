"""The door's wall as the lidar sees it, not as traced (sgd.drive.doorway.seen_walls), and the
world's door that the simulator measures the arrival against (sgd.sim.world.World.true_point).

A traced outline is off by decimetres. The door approach judges the echoes on the door's wall
with the door's own stop distance; a wall 0.35 m nearer than the map has it would be "any
obstacle" and hold the robot at the full stop distance, short of the door::

        y (left)
        ^
        |          | mapped wall (x = 3.0)
        |        | |  wall as it stands (x = 2.65, turned 1°)
    [robot]--lidar(0.8, 0)-----> x (forward)
        |        | |
        |     o     <- a person (r 0.25) beside the door: never "the wall"
"""

from __future__ import annotations

import math

import numpy as np

from sgd.drive.doorway import WallFit, seen_walls, segment_distances
from sgd.drive.safety import LidarLayer, SafetyConfig
from sgd.robot.params import default_robot
from sgd.sim import Scenario, load_world
from sgd.sim.scenario import MapErrorConfig
from tests.test_drive_safety import scan_of

MAPPED = np.array([[3.0, -2.0, 3.0, 2.0]])


def _wall_points(x0: float, *, turn_deg: float = 0.0, n: int = 40, half: float = 1.5) -> np.ndarray:
    """Echoes of a wall through (x0, 0), turned ``turn_deg`` from the y axis, every 2 × ``half`` / n m."""
    t = np.linspace(-half, half, n)
    a = math.radians(turn_deg)
    return np.column_stack([x0 + t * math.sin(a), t * math.cos(a)])


def test_a_wall_off_the_map_is_found_where_it_stands() -> None:
    pts = _wall_points(2.65, turn_deg=1.0)
    seen = seen_walls(pts[:, 0], pts[:, 1], MAPPED, search=0.8)
    # the mapped wall's ends, projected onto the wall as it stands: x = 2.65 + y·tan 1°
    expected_x = 2.65 + np.array([-2.0, 2.0]) * math.tan(math.radians(1.0))
    assert np.allclose(seen[0, [0, 2]], expected_x, atol=0.01)
    assert np.allclose(seen[0, [1, 3]], [-2.0, 2.0], atol=0.01)
    # every echo of it now lies on the wall
    assert float(segment_distances(pts[:, 0], pts[:, 1], seen).max()) < 0.01


def test_a_person_or_a_short_run_never_moves_the_wall() -> None:
    # a person 0.5 m in front of the wall: an arc of 0.4 m, no wall
    a = np.linspace(-1.2, 1.2, 30)
    person = np.column_stack([2.5 - 0.25 * np.cos(a), 0.25 * np.sin(a)])
    assert np.array_equal(seen_walls(person[:, 0], person[:, 1], MAPPED, search=0.8), MAPPED)
    # a straight run of 0.5 m (a box): shorter than WallFit.min_span
    box = _wall_points(2.7, half=0.25, n=20)
    assert np.array_equal(seen_walls(box[:, 0], box[:, 1], MAPPED, search=0.8), MAPPED)
    # a long run turned 20° from the mapped wall (a parked car at an angle): not this wall
    car = _wall_points(2.7, turn_deg=20.0)
    assert np.array_equal(seen_walls(car[:, 0], car[:, 1], MAPPED, search=0.8), MAPPED)
    # beyond the search band: not this wall either
    far = _wall_points(1.9)
    assert np.array_equal(seen_walls(far[:, 0], far[:, 1], MAPPED, search=0.8), MAPPED)
    # too few echoes
    few = _wall_points(2.8, n=WallFit().min_echoes - 1)
    assert np.array_equal(seen_walls(few[:, 0], few[:, 1], MAPPED, search=0.8), MAPPED)


def test_a_person_beside_the_wall_stays_an_obstacle() -> None:
    wall = _wall_points(2.7)
    a = np.linspace(-1.2, 1.2, 15)
    person = np.column_stack([2.2 - 0.25 * np.cos(a), 0.6 + 0.25 * np.sin(a)])
    pts = np.vstack([wall, person])
    seen = seen_walls(pts[:, 0], pts[:, 1], MAPPED, search=0.8)
    assert np.allclose(seen[0, [0, 2]], 2.7, atol=0.01)
    # the person's echoes are 0.25 m and more from the wall as it stands: beyond the band (0.15)
    assert float(segment_distances(person[:, 0], person[:, 1], seen).min()) > 0.15


def _approach(layer: LidarLayer, wall_x: float, mapped_x: float) -> int:
    """The echoes the layer judged as the door's wall, facing a wall at ``wall_x`` that the map
    has at ``mapped_x`` (door at the wall's foot on the robot's axis)."""
    layer.set_door(
        np.array([[mapped_x, -2.0, mapped_x, 2.0]]), (mapped_x, 0.0), band=0.15, reach=2.5, front_clearance=0.25
    )
    layer.update(scan_of(segments=[(wall_x, -2.0, wall_x, 2.0)]), 0.0)
    return layer.door_echoes


def test_the_door_approach_judges_the_wall_where_it_stands() -> None:
    layer = LidarLayer(default_robot(), config=SafetyConfig())
    # the map has the wall 0.35 m beyond where it stands: with the mapped wall alone (band 0.15)
    # not one echo would be the door's; seen, the wall's echoes within reach of the door are
    judged = _approach(layer, 1.65, 2.0)
    assert judged >= WallFit().min_echoes
    assert layer.door_walls_seen is not None
    assert np.allclose(layer.door_walls_seen[0, [0, 2]], 1.65, atol=0.02)
    # the same wall where the map has it: judged as before
    assert _approach(layer, 2.0, 2.0) >= WallFit().min_echoes


def test_a_door_of_the_world_moves_with_its_building() -> None:
    mapped = load_world(Scenario(map_errors=MapErrorConfig(enabled=False)))
    world = load_world(Scenario(seed=1))  # map errors on by default
    assert world.moves and not mapped.moves
    building = int(mapped.seg_id[mapped.seg_building][0])
    x, y = (float(v) for v in mapped.seg[mapped.seg_id == building][0, :2])  # a corner of its outline
    move = world.moves[building]
    wx, wy = world.true_point(x, y)
    ex, ey = move.apply(np.array([x]), np.array([y]))
    assert math.hypot(wx - float(ex[0]), wy - float(ey[0])) < 1e-9
    # the moved corner is a corner of the world's outline
    corners = world.seg[world.seg_id == building][:, :2]
    assert float(np.min(np.hypot(corners[:, 0] - wx, corners[:, 1] - wy))) < 1e-9
    # a point away from every building stays where the map has it; a world that is the map moves nothing
    ends = mapped.path_seg[:, :2]
    away = segment_distances(ends[:, 0], ends[:, 1], mapped.seg[mapped.seg_building]) > 3.0
    for px, py in ends[away][:20]:
        assert world.true_point(float(px), float(py)) == (px, py)
    assert mapped.true_point(x, y) == (x, y)


def test_a_robot_at_a_door_stands_in_front_of_the_worlds_door() -> None:
    """``--from ADDRESS`` in a world that is not the map: the simulator puts the robot in front of
    the world's door (the pose moves with the door's building), where the footprint keeps the
    door start's clearance from the world's walls; placed at the map's door, it would stand on
    the world's outline (the validation's "contact at the start" before)."""
    from sgd.drive.doorway import DoorRule, footprint_distance
    from sgd.drive.headless import place_scenario
    from tests.helpers import drive as kit

    geometry = default_robot().geometry
    route = kit.park_routes().route("Berliner Tor 21", "53.5557262,10.0215752", profile=None)  # to the basketball court
    assert route["from"]["door"]
    world = load_world(Scenario(seed=1))
    scenario = Scenario(seed=1)
    on_map = place_scenario(scenario, route, "Berliner Tor 21", features=kit.park_landmarks(), geometry=geometry)
    in_world = place_scenario(
        scenario, route, "Berliner Tor 21", features=kit.park_landmarks(), geometry=geometry, world=world
    )
    assert on_map.start is not None and in_world.start is not None
    door = route["from"]["door"]
    dx, dy = (float(v) for v in world.frame.to_xy(door["lat"], door["lon"]))
    move = world.move_at(dx, dy)
    assert move is not None
    mx, my = (float(v) for v in world.frame.to_xy(on_map.start.lat, on_map.start.lon))
    wx, wy = (float(v) for v in world.frame.to_xy(in_world.start.lat, in_world.start.lon))
    ex, ey = move.apply(np.array([mx]), np.array([my]))
    assert math.hypot(wx - float(ex[0]), wy - float(ey[0])) < 0.01
    assert on_map.heading is not None and in_world.heading is not None
    turn = (on_map.heading - in_world.heading - math.degrees(move.theta) + 180.0) % 360.0 - 180.0
    assert abs(turn) < 1e-6

    def clearance(x: float, y: float, heading: float) -> float:
        """m from the footprint at (x, y, compass heading) to the world's facades (sampled every ≤ 5 cm)."""
        walls = world.seg[world.seg_building]
        walls = walls[np.hypot(walls[:, 0] - x, walls[:, 1] - y) < 60.0]
        pts = np.vstack([np.linspace(w[:2], w[2:], max(2, int(math.hypot(*(w[2:] - w[:2])) / 0.05))) for w in walls])
        return float(footprint_distance(x, y, math.radians(90.0 - heading), geometry, pts).min())

    assert clearance(wx, wy, in_world.heading) >= DoorRule().start_clearance - 0.05
    assert clearance(mx, my, on_map.heading) < DoorRule().start_clearance - 0.05


def test_the_approach_holds_on_wider_than_it_begins() -> None:
    import pytest

    from sgd.drive.doorway import DoorRule
    from sgd.errors import ParameterError

    rule = DoorRule()
    assert rule.stay_cross_track > rule.max_cross_track and rule.stay_heading_deg > rule.max_heading_deg
    with pytest.raises(ParameterError, match="stay_cross_track"):
        DoorRule(stay_cross_track=0.2)
    with pytest.raises(ParameterError, match="search"):
        DoorRule(search=float("nan"))


def test_a_door_beside_the_end_of_a_way_gets_the_last_metres_to_it() -> None:
    """A way along a facade, 2.2 m from it, ends beside the door (a route re-planned round an
    obstacle ends there): a last leg leads to the door, ending where the footprint's front keeps
    the goal clearance from it::

        wall  ===========D=========== y = 0 (the building below)
                         ^ leg
        way   -----------> end        y = 2.2
    """
    from sgd.drive.doorway import DoorRule, footprint_distance, step_to_door

    geometry = default_robot().geometry
    rule = DoorRule()
    wall = np.array([[-10.0, 0.0, 10.0, 0.0]])
    path = np.array([[-8.0, 2.2], [0.0, 2.2]])
    out = step_to_door(path, (0.0, 0.0), wall, geometry, clearance=rule.goal_clearance)
    front = geometry.length - geometry.rear_overhang
    assert len(out) == 3 and np.allclose(out[-1], [0.0, front + rule.goal_clearance])
    # facing the door there, the footprint's front is the clearance from it
    end_yaw = -math.pi / 2
    assert math.isclose(
        float(footprint_distance(out[-1, 0], out[-1, 1], end_yaw, geometry, np.array([[0.0, 0.0]]))[0]),
        rule.goal_clearance,
        abs_tol=1e-9,
    )
    # a door already beside the footprint (0.9 m or less): the path stays
    near = np.array([[-8.0, 1.1], [0.0, 1.1]])
    assert step_to_door(near, (0.0, 0.0), wall, geometry, clearance=rule.goal_clearance) is near
    # a door too far from the end (more than 3 m of leg): the path stays
    far = np.array([[-8.0, 5.0], [0.0, 5.0]])
    assert step_to_door(far, (0.0, 0.0), wall, geometry, clearance=rule.goal_clearance) is far
    # another wall across the leg (a fence between the way and the door): the path stays
    fence = np.array([[-3.0, 1.4, 3.0, 1.4]])
    assert step_to_door(path, (0.0, 0.0), wall, geometry, clearance=rule.goal_clearance, others=fence) is path


def test_non_finite_echoes_never_move_the_wall() -> None:
    """A NaN or infinite echo (a fault of the lidar that reaches the door approach) is no part of
    any wall: the wall stays where the finite echoes, or the map, put it."""
    pts = _wall_points(2.65)
    bad_x = np.concatenate([pts[:, 0], [np.nan, np.inf, -np.inf, 2.9]])
    bad_y = np.concatenate([pts[:, 1], [0.0, 0.5, np.nan, np.nan]])
    seen = seen_walls(bad_x, bad_y, MAPPED, search=0.8)
    assert np.all(np.isfinite(seen))
    assert np.allclose(seen[0, [0, 2]], 2.65, atol=0.01)
    # nothing finite at all: the mapped wall
    nan = np.full(20, np.nan)
    assert np.array_equal(seen_walls(nan, nan, MAPPED, search=0.8), MAPPED)

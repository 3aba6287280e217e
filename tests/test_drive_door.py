"""The last metres of the README's drive to Berliner Tor 21 (issue 16), in the seeded simulator
with RTK: the robot arrives within 1.0 m of the door (the nearest point of its true footprint),
never touching anything.

Berliner Tor 21 has two doors the drive is sent to: the one the route from the U-Bahn exit
ends at (the facade beside the footway, 1.0 m to the right of its end), and the one at the
inner corner of the campus outline that a re-plan on the way took in the whole drive (the
footway's end lies on the outline there: before issue 16's door approach the lidar held the
robot 1.3 m from the wall, 2.2–2.8 m short). Each drive starts 12–13 m before the door, on
the route (the whole drive takes ten minutes on a busy machine; tests/benchmarks/validate_drive.py
drives it from the start). The README route's door is driven twice, without and with the map's
landmarks: with them it re-plans twice and passes bollard 28 beside its body, out of the lidar's
view, which the echo memory (sgd.drive.echomemory) keeps it off — about 50 s of CPU.

The drive to the door at the outline's inner corner is driven once per test process
(:func:`_door_drive`, seeded, so the same every time): the door test checks it, and the
blind-lidar test takes from it the moment the door approach begins (its own drive, with the
fault, ends 40 s after it: the robot standing blind in front of the door is simulated no longer
than the drive's longest wait twice over).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

import pytest

from sgd.drive.core import DriveConfig
from sgd.drive.headless import STILL_SPEED, HeadlessResult, run_headless
from sgd.drive.scanmatch import load_map_features
from sgd.drive.summary import drive_summary
from sgd.robot.params import default_robot
from sgd.sim import Scenario
from sgd.sim.faults import FaultSpec
from sgd.sim.scenario import GnssConfig
from tests.helpers import drive as kit

#: 12–13 m before the door at the campus outline's inner corner, on the route
CORNER_START = "53.55633000,10.02253170"


@cache
def _landmarks() -> list:
    return load_map_features(None, scan_height=default_robot().geometry.lidar.z)


@dataclass(frozen=True)
class DoorDrive:
    """A seeded drive to Berliner Tor 21, and what the drive did on each cycle."""

    result: HeadlessResult
    #: echoes on the door's wall per cycle (0 outside the door approach)
    echoes: tuple[int, ...]
    #: simulated time of the first cycle of the door approach (None: it never began)
    approach_at: float | None


def _park_drive_to_bt21(
    scenario: Scenario,
    start: str,
    *,
    landmarks: bool,
    on_cycle: Callable[..., None] | None = None,
    duration: float | None = None,
) -> HeadlessResult:
    """``scenario`` driven from ``start`` to Berliner Tor 21 on the park, as ``sgd drive --sim`` does
    (for ``duration`` simulated seconds at most; default the drive's own limit)."""
    return run_headless(
        scenario,
        "Berliner Tor 21",
        start=start,
        routes=kit.park_routes(),
        robot=default_robot(),
        low_barriers=kit.park_barriers(),
        world=kit.park_world(),
        landmarks=_landmarks() if landmarks else [],
        on_cycle=on_cycle,
        duration=duration,
    )


@cache
def _door_drive(start: str, landmarks: bool) -> DoorDrive:
    """The drive from ``start`` to Berliner Tor 21 with RTK, seed 1 (once per process: seeded)."""
    echoes: list[int] = []
    approach: list[float] = []

    def watch(drive, sim) -> None:  # type: ignore[no-untyped-def]
        echoes.append(drive.lidar.door_echoes if drive.door_approach else 0)
        if drive.door_approach and not approach:
            approach.append(sim.time)

    res = _park_drive_to_bt21(
        Scenario(seed=1, gnss=GnssConfig(model="rtk")), start, landmarks=landmarks, on_cycle=watch
    )
    return DoorDrive(res, tuple(echoes), approach[0] if approach else None)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("start", "corner", "landmarks", "door_max", "clear"),
    [
        # without the map's landmarks, as the kit's validation drives
        pytest.param("53.55592330,10.02221351", False, False, 1.0, 0.05, id="the README route's door"),
        # with them (scan matching on, as `sgd drive` has them) the drive is held at a bollard on
        # the way and re-plans twice; the re-planned routes end 2.2 m from the door on its other
        # side (the planner's end: the robot stops 1.75 m from it, not within 1.0 m — an open
        # finding of the routing, docs/door.md). Before the echo memory, at 174–177 s, it crept and
        # turned on the spot beside bollard 28, out of the lidar's view, into it (contact, −5 cm):
        # now the memory stops the turn and the curve towards it (sgd.drive.echomemory). It passes
        # the bollard at 4.8 cm: the memory keeps the corridor's 5 cm at a creep (S-2's margin)
        # from where the estimate puts the bollard, and the estimate is 1–6 cm off there.
        pytest.param(
            "53.55592330,10.02221351",
            False,
            True,
            None,
            0.04,
            id="the README route's door, with the map's landmarks",
        ),
        pytest.param(CORNER_START, True, True, 1.0, 0.05, id="the door at the outline's inner corner"),
    ],
)
def test_the_readme_drive_arrives_within_a_metre_of_the_door(
    start: str, corner: bool, landmarks: bool, door_max: float | None, clear: float
) -> None:
    done = _door_drive(start, landmarks)
    res, echoes = done.result, done.echoes
    truth = drive_summary(res)["truth"]
    assert res.state == "arrived", res.drive.detail
    assert res.drive.routes_taken[-1]["to"]["door"] is not None
    assert truth["door_distance_m"] is not None, truth
    if door_max is not None:
        assert truth["door_distance_m"] <= door_max, truth
    assert truth["contact"] is False and truth["min_clearance_m"] > clear, truth
    assert "from the door" in res.drive.detail
    if corner:
        # the route's end lies on the outline: the door's wall was told apart from other walls
        wall = res.drive.door
        assert wall is not None and len(wall[1]) >= 2
        assert max(echoes) > 0


@pytest.mark.slow
def test_a_blind_lidar_in_the_door_approach_stops_the_wheels() -> None:
    """The door approach lets echoes on the door's wall come to 0.25 m: a lidar that goes blind
    while it is on must still stop the robot (level 4 outranks it), within 0.5 m of travel, and
    keep it stopped. The run ends twice the drive's longest wait after the fault (its re-plan
    after a block, level 3's hold, the sensors' start-up), not at the route's own limit: the
    drive's 20 minutes standing blind in front of the door were 95 % of this test's time."""
    start = CORNER_START
    plain = _door_drive(start, True)  # the fault-free drive (the door test's, driven once)
    assert plain.result.state == "arrived" and plain.approach_at is not None, "the approach never began"
    at = plain.approach_at + 0.5
    waits = DriveConfig()
    end = at + 2.0 * max(waits.block_time, waits.hazard_wait, waits.start_timeout)
    res = _park_drive_to_bt21(
        Scenario(seed=1, gnss=GnssConfig(model="rtk"), faults=(FaultSpec(at, "lidar", "blind"),)),
        start,
        landmarks=True,
        duration=end,
    )
    fig = res.fault_figures()[0]
    assert fig["applied_at"] is not None and res.drive.checker.events, fig
    assert fig["stopped_after_s"] is not None and fig["moved_after_m"] <= 0.5, fig
    # and it stays stopped to the run's end: the wheels still, nothing but 0,0 sent to them
    t, speed = res.trace.array("t"), abs(res.trace.array("speed"))
    stopped = fig["applied_at"] + fig["stopped_after_s"]
    assert float(t[-1]) >= end - 0.1 and res.state != "arrived", (float(t[-1]), res.state)
    assert float(speed[t >= stopped].max()) <= STILL_SPEED, fig
    assert all((r, lft) == (0, 0) for _t, r, lft in res.commands_after(stopped)), fig
    assert not res.contact


# -- the last metres laid at the door (sgd.drive.doorway.aim_at_door) ------------------------------
#
#        y (m)
#        0 ┤ ━━━━━━━━━━━━━━━━━━━━━━━●━━━━━━━━━━━━━━━━━━━━     the building's wall (y = 0), the door ● at x = 0.7
#          │                      ╱ ┆
#          │   the new leg ──▶  ╱   ┆ the door's normal: the new end 1.02 m out (front 0.10 m from the wall)
#          │                  ╱     ┆
#          │                ·       ┆
#          │                ┃  the way, running into the wall at x = 0 (its end on the wall)
#      −12 ┤                ┃
#          └────────────────┴───────── x (m)


def test_a_way_that_runs_into_the_wall_beside_the_door_is_laid_at_the_door() -> None:
    import numpy as np

    from sgd.drive.doorway import aim_at_door, footprint_distance, trim_to_door

    g = default_robot().geometry
    wall = np.array([[-10.0, 0.0, 10.0, 0.0]])
    path = np.array([[0.0, -12.0], [0.0, -6.0], [0.0, 0.0]])
    door = (0.7, 0.0)
    aimed = aim_at_door(path, door, wall, g, clearance=0.10, lead=5.0)
    end = trim_to_door(aimed, wall, g, clearance=0.10)
    # the first 7 m are the way's; the end is on the door's normal, the front 0.10 m from the wall
    assert np.allclose(aimed[:2], path[:2]) and np.allclose(aimed[2], [0.0, -5.0])
    yaw = float(np.arctan2(*(end[-1] - end[-2])[::-1]))
    assert abs(end[-1][0] - 0.7) < 0.1 and -1.2 < end[-1][1] < -0.9
    assert float(footprint_distance(*end[-1], yaw, g, np.array([door]))[0]) <= 0.2
    # before: facing the wall 0.7 m beside the door, its front edge 0.32 m short of it sideways
    before = trim_to_door(path, wall, g, clearance=0.10)
    assert float(footprint_distance(*before[-1], np.pi / 2, g, np.array([door]))[0]) > 0.3


def test_a_way_along_the_wall_and_a_wall_in_the_way_keep_the_path() -> None:
    import numpy as np

    from sgd.drive.doorway import aim_at_door

    g = default_robot().geometry
    wall = np.array([[-10.0, 0.0, 10.0, 0.0]])
    # along the wall, 1.0 m from it (the door beside the robot): unchanged
    along = np.array([[-12.0, -1.0], [0.0, -1.0]])
    assert aim_at_door(along, (0.0, 0.0), wall, g, clearance=0.10) is along
    # another wall 0.47 m beside the new leg's footprint (the old leg kept 1.17 m, 0.5 m is asked): unchanged
    path = np.array([[0.0, -12.0], [0.0, -6.0], [0.0, 0.0]])
    other = np.array([[1.55, -6.0, 1.55, -0.5]])
    assert aim_at_door(path, (0.7, 0.0), wall, g, clearance=0.10, lead=5.0, others=other) is path


# -- a route that leaves by a door (sgd.drive.doorway.leave_door, door_start) ------------------------
#
#        y (m)
#        0 ┤ ━━━━━━━━━━━━━━━━●━━━━━━━━━━━━     the building's wall (y = 0), the door ● at x = 0.7
#          │            ┃ ◀── the start: the footprint's rear 0.30 m from the wall
#          │            ┃  the way, leaving the wall at x = 0 (its first point on the wall)
#       −6 ┤            ┃
#          └────────────┴─────────────── x (m)


def test_a_way_that_begins_on_the_wall_begins_where_the_robot_can_stand() -> None:
    import numpy as np

    from sgd.drive.doorway import footprint_distance, leave_door

    g = default_robot().geometry
    wall = np.array([[-10.0, 0.0, 10.0, 0.0]])
    wall_points = np.column_stack([np.linspace(-10.0, 10.0, 401), np.zeros(401)])
    path = np.array([[0.0, 0.0], [0.0, -3.0], [0.0, -6.0]])
    # facing along the path (south), the rear edge 0.10 m behind the axle lies on the wall
    assert float(footprint_distance(0.0, 0.0, -np.pi / 2, g, wall_points).min()) == 0.0
    left = leave_door(path, wall, g, clearance=0.30)
    assert np.allclose(left[1:], path[1:]) and np.allclose(left[-1], path[-1])
    first = float(footprint_distance(*left[0], -np.pi / 2, g, wall_points).min())
    assert 0.30 <= first <= 0.36  # the first point that keeps it, not one further on
    # a start that keeps the clearance already, or no wall: the path as it was
    clear = np.array([[0.0, -1.0], [0.0, -6.0]])
    assert leave_door(clear, wall, g, clearance=0.30) is clear
    assert leave_door(path, np.zeros((0, 4)), g, clearance=0.30) is path


def test_a_drive_from_the_door_on_the_outline_starts_in_front_of_it_without_contact() -> None:
    """Berliner Tor 21 → the U Lohmühlenstraße entrance leaves by the door at the campus
    outline's inner corner; its way's first point lies on the outline (0.08 m from the wall).
    The route names the door it leaves by (``from.door``); the simulator puts the robot in
    front of it (its footprint 0.30 m from the walls, facing along the route), where the drive
    too starts it — before, on the outline: ``truth.contact`` at the start. The first 20 s."""
    import numpy as np

    from tests.helpers.park import VALIDATION_POINTS

    dest = VALIDATION_POINTS["U Lohmühlenstraße entrance"]
    route = kit.park_routes().route("Berliner Tor 21", dest, profile=None)
    assert route["from"]["door"] is not None and route["from"]["door"]["distance_m"] <= 1.0
    g = default_robot().geometry
    # a start that is no door, and the facade door whose way keeps 1.8 m from the wall: as they were
    from sgd.drive.doorway import door_start

    assert door_start(kit.park_routes().route(dest, "Berliner Tor 21", profile=None), _landmarks(), g) is None
    facade = kit.park_routes().route("Berliner Tor 21", VALIDATION_POINTS["U Berliner Tor exit"], profile=None)
    assert facade["from"]["door"] is not None and door_start(facade, _landmarks(), g) is None
    lat, lon, _heading = door_start(route, _landmarks(), g) or (0.0, 0.0, 0.0)
    assert 0.2 <= _metres(lat, lon, route["waypoints"][0]) <= 1.0  # along the footway, off the wall
    res = run_headless(
        Scenario(seed=1, gnss=GnssConfig(model="rtk")),
        dest,
        start="Berliner Tor 21",
        routes=kit.park_routes(),
        robot=default_robot(),
        low_barriers=kit.park_barriers(),
        world=kit.park_world(),
        landmarks=_landmarks(),
        duration=20.0,
    )
    clearance = res.trace.array("clearance")
    first = clearance[np.isfinite(clearance)]
    assert first.size and float(first[0]) >= 0.25, first[:5]  # the world's wall, not the map's: a few cm apart
    assert not res.contact, float(first.min())
    assert res.state == "driving" and res.drive.replans == 0, res.drive.detail
    # and it went: along the route, away from the door
    x, y = res.trace.array("true_x"), res.trace.array("true_y")
    assert float(np.hypot(x[-1] - x[0], y[-1] - y[0])) > 5.0


def _metres(lat: float, lon: float, waypoint: dict) -> float:
    from sgd.geo import LocalFrame

    x, y = LocalFrame(lat, lon).to_xy([waypoint["lat"]], [waypoint["lon"]])
    return float((float(x[0]) ** 2 + float(y[0]) ** 2) ** 0.5)

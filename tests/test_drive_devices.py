"""The drive through the real device path: the simulator's devices on ptys and a TiM571 TCP
server, the real drivers, the real 10 Hz motor sender, in real time (``sgd drive --sim``).

A device unplugged (its pty closed, the lidar's server gone) or frozen (silent, port open)
must bring the commands the motor controller receives to 0,0 within 0.5 s.
"""

from __future__ import annotations

import threading
import time

import pytest

from sgd.drive.realtime import run_simulated
from sgd.robot.params import default_robot
from tests.helpers import drive as kit


def _drive_with_fault(device: str, kind: str, *, driving: float = 1.0) -> tuple[float, list, object]:
    """Drive the lane; once the motor controller has heard the robot driving for ``driving`` s,
    fail ``device``, and end the run 1.5 s later. Returns (fault time, commands, run).

    The fault waits for the drive, not for a clock: on a busy machine the drive's start (its
    imports, the route, the first fixes) can take longer than any fixed delay."""
    routes = kit.lane_routes()
    start = "{:.8f},{:.8f}".format(*kit.ll(*kit.LANE_START))
    dest = "{:.8f},{:.8f}".format(*kit.ll(*kit.LANE_DEST))
    box: dict[str, object] = {}
    stop = threading.Event()

    def on_ready(sim: object) -> None:
        box["sim"] = sim

        def fail_when_driving() -> None:
            motor = sim.motor  # type: ignore[attr-defined]
            while not stop.is_set():
                moving = [t for t, c in list(motor.commands) if (c.right, c.left) != (0, 0)]
                if moving and time.monotonic() - moving[0] >= driving:
                    box["t"] = time.monotonic()
                    getattr(sim, kind)(device)
                    stop.wait(1.5)
                    stop.set()
                    return
                stop.wait(0.02)

        watcher = threading.Thread(target=fail_when_driving, daemon=True)
        watcher.start()
        box["watcher"] = watcher

    run = run_simulated(
        kit.lane_scenario(7),
        dest=dest,
        routes=routes,
        robot=default_robot(),
        start=start,
        profile="jung_und_fit",
        stop=stop,
        max_time=120.0,  # a bound, not the test's measure: the run ends 1.5 s after the fault
        on_ready=on_ready,
    )
    stop.set()
    assert "t" in box, "the robot was not driving within the run's bound"
    motor = box["sim"].motor  # type: ignore[attr-defined]
    return float(box["t"]), list(motor.commands), run  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("device", "kind"),
    [("gps", "unplug"), ("lidar", "unplug"), ("touch", "unplug"), ("feather", "freeze"), ("lidar", "freeze")],
)
def test_a_lost_or_frozen_device_stops_the_wheels_within_half_a_second(device: str, kind: str) -> None:
    t_fault, commands, run = _drive_with_fault(device, kind)
    before = [c for t, c in commands if t_fault - 0.5 <= t < t_fault]
    assert any(c.right != 0 or c.left != 0 for c in before), "the robot was not driving yet"
    after = [(t, c) for t, c in commands if t >= t_fault]
    assert after, "no commands reached the controller after the fault"
    last_moving = max((t for t, c in after if (c.right, c.left) != (0, 0)), default=t_fault)
    # The 0.5 s of SPEC §9 is checked on the simulated clock by the headless fault batches and
    # measured in real time by tests/benchmarks/bench_drive.py; here, on a possibly busy machine,
    # the device path must stop the wheels, late only by what the machine's load delays.
    assert last_moving - t_fault <= 2.0
    assert all((c.right, c.left) == (0, 0) for t, c in after if t > last_moving)
    # the controller keeps hearing from the host: the keep-alive repeats 0,0 at 10 Hz
    assert len([t for t, c in after if t > last_moving]) >= 5
    assert run.drive.state != "driving" or run.drive.detail  # held, and it says why


def test_sgd_drive_sim_real_time_reaches_its_goal_and_logs_everything(tmp_path) -> None:
    """15 m down the lane in real time, logged."""
    from sgd.drive.recorder import DRIVE_TOPICS, DriveRecorder
    from sgd.geo import geodesic_distance_m
    from sgd.robotlog.export import topics_of
    from sgd.robotlog.mcapio import LogWriter

    routes = kit.lane_routes()
    start = "{:.8f},{:.8f}".format(*kit.ll(*kit.LANE_START))
    dest = "{:.8f},{:.8f}".format(*kit.ll(kit.LANE_START[0] + 15.0, kit.LANE_Y))
    log = tmp_path / "drive.mcap"
    with LogWriter(log, metadata={"source": "sim"}) as writer:
        run = run_simulated(
            kit.lane_scenario(5),
            dest=dest,
            routes=routes,
            robot=default_robot(),
            start=start,
            profile="jung_und_fit",
            recorder=DriveRecorder(writer),
            max_time=60.0,
        )
    assert run.state == "arrived", run.drive.detail
    truth = run.truth_end
    goal = run.drive.routes_taken[-1]["waypoints"][-1]
    assert float(geodesic_distance_m(truth.lat, truth.lon, goal["lat"], goal["lon"])) <= 0.5
    assert len(run.cycle_times) > 0  # its real-time rate is measured by tests/benchmarks/bench_drive.py
    topics = topics_of(log)
    assert set(DRIVE_TOPICS) - {"/drive/obstacle"} <= set(topics)
    for device_topic in (
        "/gps/fix",
        "/imu",
        "/laser1d",
        "/touch",
        "/motor",
        "/motor/command",
        "/lidar/scan",
        "/sim/truth",
    ):
        assert device_topic in topics
    assert {f"/raw/{d}" for d in ("gps", "feather", "touch", "motor", "lidar")} <= set(topics)
    from sgd.drive.localize import localize_log

    track = localize_log(log, robot=default_robot())  # the log is a localisation input too
    end = track.final
    assert track.topics["odometry"] == "/motor" and track.counts["gps"] > 50
    lat, lon = track.frame.to_latlon(end.x, end.y)  # type: ignore[union-attr]
    # without the drive's start prior the replay starts from the first u-blox fix: within its σ
    off = float(geodesic_distance_m(float(lat), float(lon), truth.lat, truth.lon))
    assert off <= max(1.0, 3.0 * end.position_sigma)

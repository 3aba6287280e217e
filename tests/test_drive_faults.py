"""``sgd drive`` fails safe (issue 15): every fault of a part ends in a stop.

Unit level: the plausibility checks (:mod:`sgd.drive.plausibility`), the clock
(:mod:`sgd.drive.clock`), NaN in the EKF, the manager, level 1 and level 3, the battery monitor,
the integrity monitor, the scenario's ``faults:`` schema. End to end (headless, the drive's own
code): faults declared in the scenario on the lane and on the park's routes, a clock step and a
scan stamped 100 s ahead, a handle released through the device path. The full acceptance
(50 runs per fault kind × device) is ``tests/benchmarks/validate_faults.py``.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import math

import numpy as np
import pytest

from sgd.devices.messages import GpsFix, ImuSample, LaserRange, MotorReport, TouchReading
from sgd.drive.battery import BatteryMonitor
from sgd.drive.clock import DriveClock, ManualClock
from sgd.drive.ekf import FilterConfig, GpsMeasurement, OdomMeasurement, PoseFilter
from sgd.drive.hazards import HazardConfig, LowBarrier, MapHazardLayer
from sgd.drive.plausibility import InputChecker
from sgd.drive.safety import SubsumptionManager, UserDistanceLayer, Verdict
from sgd.robot.params import default_robot
from sgd.sim import Scenario
from sgd.sim.faults import FaultSpec
from sgd.sim.scenario import ScenarioError, scenario_from_dict
from tests.helpers import drive as kit

T0 = 1_623_751_200.0


# -- the clock ---------------------------------------------------------------------------------


def test_a_wall_clock_step_is_a_fault_and_the_monotonic_time_does_not_jump() -> None:
    clock = ManualClock(T0)
    clock.set(1.0)
    assert clock.check() is None
    clock.set(1.05)
    clock.step_wall(-10.0)
    reason = clock.check()
    assert reason is not None and "-10.00 s" in reason
    assert clock.now() == pytest.approx(T0 + 1.05)  # decisions never see the step
    clock.set(1.10)
    assert clock.check() is None  # one jump, said once


def test_a_stamp_far_in_the_future_is_refused() -> None:
    walls = [T0]
    clock = DriveClock(monotonic=lambda: 5.0, wall=lambda: walls[0])
    assert clock.stamp_problem(T0 + 0.5) is None
    assert "100.0 s in the future" in (clock.stamp_problem(T0 + 100.0) or "")
    assert clock.stamp_problem(math.nan) is not None


# -- plausibility ---------------------------------------------------------------------------------


def _fix(lat: float, lon: float, sec: float) -> GpsFix:
    t = dt.datetime(2021, 6, 15, 10, 0, tzinfo=dt.UTC) + dt.timedelta(seconds=sec)
    return GpsFix(t, 3, lat, lon, 8.0, 0.5, 90.0, 1, 0.9, 8)


def test_gps_nan_a_jump_and_a_frozen_receiver_are_faults() -> None:
    c = InputChecker()
    assert c.check(_fix(53.55, 10.02, 0.0), 0.0) == {"gps": True}
    assert c.check(_fix(math.nan, 10.02, 0.2), 0.2) == {"gps": False}
    assert "not on the Earth" in c.faulty["gps"][1]
    c = InputChecker()
    c.check(_fix(53.55, 10.02, 0.0), 0.0)
    assert c.check(_fix(53.552, 10.02, 0.2), 0.2) == {"gps": False}  # 222 m in 0.2 s
    c = InputChecker()
    c.check(_fix(53.55, 10.02, 0.0), 0.0)
    assert c.check(_fix(53.55, 10.02, 0.0), 0.1) == {"gps": True}  # the same cycle's sentences
    assert c.check(_fix(53.55, 10.02, 0.0), 0.9) == {"gps": False}  # the same fix for 0.9 s
    # once the receiver's period is known (its fix times 0.2 s apart: 5 Hz), a fix repeated for
    # more than 1.5 periods is frozen: noticed at its second repeat (0.4 s), no longer at 0.8 s
    c = InputChecker()
    c.check(_fix(53.55, 10.02, 0.0), 0.0)
    c.check(_fix(53.55, 10.02, 0.2), 0.2)
    assert c.check(_fix(53.55, 10.02, 0.2), 0.4) == {"gps": True}
    assert c.check(_fix(53.55, 10.02, 0.2), 0.6) == {"gps": False}
    # at 1 Hz over 9600 baud one epoch's sentences take 0.6 s: not a frozen receiver
    c = InputChecker()
    c.check(_fix(53.55, 10.02, 0.0), 0.0)
    c.check(_fix(53.55, 10.02, 1.0), 1.0)
    assert c.check(_fix(53.55, 10.02, 1.0), 1.6) == {"gps": True}
    assert c.check(_fix(53.55, 10.02, 1.0), 2.6) == {"gps": False}


def test_a_faulty_part_recovers_only_after_a_second_of_good_data() -> None:
    c = InputChecker()
    c.check(_fix(53.55, 10.02, 0.0), 0.0)
    c.check(_fix(math.nan, math.nan, 0.2), 0.2)
    assert c.verdict(0.3).stop
    c.check(_fix(53.55, 10.02, 0.4), 0.4)
    assert c.verdict(0.5).stop
    c.check(_fix(53.55, 10.02, 1.4), 1.4)
    assert not c.verdict(1.45).stop


def test_imu_laser_touch_motor_ranges() -> None:
    c = InputChecker()
    assert not c.check(ImuSample(1, 255, (math.nan, 0.0, 9.8), None, (0.0, 0.0, 10.0), None), 0.0)["imu"]
    assert not c.check(ImuSample(2, 255, (500.0, 0.0, 9.8), None, (0.0, 0.0, 10.0), None), 0.01)["imu"]
    assert not c.check(LaserRange(math.nan, 0, 3.0, 0.2), 0.0)["laser"]
    assert not c.check(LaserRange(400.0, 5, 3.0, 0.2), 0.0)["laser"]  # a hardware fail
    assert c.check(LaserRange(3500.0, 2, 0.1, 0.2), 0.0)["laser"]  # nobody there: level 1's business
    assert not c.check(TouchReading(5, 70000, 3000), 0.0)["touch"]
    ok = c.check(MotorReport(10, 3000, 100, 36.0, 25.0, None, "json"), 0.0)
    assert ok == {"odometry": False, "battery": True, "motor": True}
    ok = c.check(MotorReport(20, 100, 100, 99.0, 25.0, None, "json"), 0.1)
    assert ok["battery"] is False and ok["odometry"] is True


def test_a_frozen_device_clock_is_a_fault() -> None:
    c = InputChecker()
    assert c.check(TouchReading(100, 3000, 3000), 0.0)["touch"]
    assert not c.check(TouchReading(100, 3000, 3000), 0.05)["touch"]


def test_battery_voltage_missing_for_seconds_is_a_fault() -> None:
    c = InputChecker()
    c.check(MotorReport(1, 0, 0, 36.0, 25.0, None, "json"), 0.0)
    for k in range(2, 40):
        c.check(MotorReport(k, 0, 0, None, 25.0, None, "json"), k * 0.1)
    assert c.verdict(3.9).stop and "battery" in c.verdict(3.9).reason


# -- NaN in the layers ------------------------------------------------------------------------------


def test_the_ekf_never_fuses_a_non_finite_measurement() -> None:
    f = PoseFilter(FilterConfig())
    f.initialize(0.0, x=0.0, y=0.0, yaw=0.0, position_variance=1.0)
    assert not f.update_gps(GpsMeasurement(0.1, math.nan, 0.0, 1.0, 1.0))
    assert not f.update_odom(OdomMeasurement(0.2, math.nan, 0.0, 1e-3, 1e-3))
    assert np.isfinite(f.state).all() and np.isfinite(f.covariance).all()
    assert f.non_finite == 2
    assert f.update_odom(OdomMeasurement(0.3, 0.5, 0.0, 1e-3, 1e-3))


def test_a_nan_speed_cap_or_factor_is_a_stop() -> None:
    m = SubsumptionManager()
    for bad in (Verdict(2, "lidar", speed_cap=math.nan), Verdict(1, "user", factor=math.nan)):
        d = m.arbitrate([bad], 1.0, 0.0, rotating=False)
        assert d.stopped, bad


def test_a_nan_user_distance_is_no_reading_not_the_user_gone_for_good() -> None:
    layer = UserDistanceLayer()
    for k in range(10):
        layer.update(LaserRange(350.0, 0, 3.0, 0.2), k * 0.02)
    layer.update(LaserRange(math.nan, 0, 3.0, 0.2), 0.2)
    for k in range(11, 20):
        layer.update(LaserRange(350.0, 0, 3.0, 0.2), k * 0.02)
    assert not layer.verdict(0.39).stop
    assert math.isfinite(layer.filter.smoothed_mm or math.nan)


def test_level_3_stops_when_sigma_is_nan() -> None:
    from sgd.geo import LocalFrame

    robot = default_robot()
    layer = MapHazardLayer(robot.geometry, HazardConfig(), max_accel=robot.limits.max_accel)
    frame = LocalFrame(53.55, 10.02)
    lat, lon = frame.to_latlon(np.array([-5.0, 5.0]), np.array([0.6, 0.6]))
    layer.set_map([LowBarrier(1, "wall", 0.3, tuple(float(v) for v in lat), tuple(float(v) for v in lon))], frame)
    v = layer.verdict(0.0, 0.0, 0.0, sigma=math.nan, curvature=0.0, v=0.5, rotating=False)
    assert v.stop


def test_one_high_first_voltage_does_not_set_the_start_charge() -> None:
    robot = default_robot()
    mon = BatteryMonitor(robot.battery)
    mon.update_voltage(41.5, 0.0)  # 97 % for one reading
    for k in range(1, 5):
        mon.update_voltage(34.2, k * 0.1)  # ≈ 15 %
    soc = mon.start()
    assert soc is not None and soc < 0.25


# -- the scenario's faults ----------------------------------------------------------------------------


def test_faults_in_the_scenario_file_are_validated() -> None:
    s = scenario_from_dict({"faults": [{"at": 3, "device": "lidar", "kind": "blind", "duration": 2}]})
    assert s.faults == (FaultSpec(3.0, "lidar", "blind", 2.0),)
    for bad, words in (
        ({"at": 3, "device": "lidar", "kind": "step"}, "does not apply"),
        ({"at": 3, "device": "lidr", "kind": "blind"}, "device"),
        ({"at": -1, "device": "gps", "kind": "nan"}, "at"),
        ({"at": 1, "device": "gps", "kind": "nan", "when": 2}, "unknown key"),
        ({"at": 1, "device": "clock", "kind": "step", "value": 0}, "no step"),
    ):
        with pytest.raises(ScenarioError, match=words):
            scenario_from_dict({"faults": [bad]})


# -- end to end: faults on the lane (a parked car ahead) -------------------------------------------


def _lane_fault(device: str, kind: str, *, at: float = 4.0, value: float | None = None, seed: int = 3):
    from sgd.drive.core import DriveConfig
    from sgd.sim import Obstacle

    car = Obstacle(type="car", at=kit.ahead(at * 1.2 + 6.0), heading=90.0)
    scenario = kit.lane_scenario(seed, obstacles=(car,), faults=(FaultSpec(at, device, kind, value=value),))  # type: ignore[arg-type]
    return kit.lane_drive(scenario, duration=at + 3.0, config=DriveConfig(block_time=1000.0))


@pytest.mark.parametrize(
    ("device", "kind", "value"),
    [
        ("lidar", "blind", None),
        ("lidar", "blind", 65535.0),
        ("lidar", "nan", None),
        ("lidar", "freeze", None),
        ("lidar", "spike", 100.0),  # one scan stamped 100 s in the future
        ("clock", "step", -10.0),
        ("clock", "step", 10.0),
        ("gps", "nan", None),
    ],
)
def test_a_fault_stops_the_wheels_before_the_car(device: str, kind: str, value: float | None) -> None:
    res = _lane_fault(device, kind, value=value)
    fig = res.fault_figures()[0]
    assert fig["applied_at"] is not None
    # detected within half a second: the drive commands 0,0 (and says why)
    assert fig["zero_command_after_s"] is not None and fig["zero_command_after_s"] <= 0.5, fig
    assert res.drive.checker.events, "the fault was never noticed"
    assert fig["stopped_after_s"] is not None and fig["moved_after_m"] <= 0.5, fig
    assert not res.contact and min(res.trace.scripted_in_way) >= 1.0


def test_a_stop_is_written_in_the_cycle_that_decides_it() -> None:
    """The 0,0 goes to the controller at once, not at its next 10 Hz tick (up to 0.1 s later):
    from the fault's first reading to the command, one control cycle at most. The faults come at
    4.11 s: their first readings are taken by the cycle at 4.155 s, between two ticks (4.105, 4.205)."""
    for device, kind in (("lidar", "blind"), ("imu", "nan"), ("laser", "nan")):
        fig = _lane_fault(device, kind, at=4.11).fault_figures()[0]
        assert fig["noticed_after_s"] is not None, (device, kind, fig)
        gap = fig["zero_command_after_s"] - fig["noticed_after_s"]
        assert gap <= 0.05 + 1e-6, (device, kind, fig)


def _lane_drift(
    device: str, kind: str, *, model: str = "rtk", seed: int = 3, robot=None, battery=None, after: float = 8.0
):
    """A fault at 4 s on the open lane, nothing in the way: only the drive's own checks can stop it."""
    from sgd.drive.core import DriveConfig
    from sgd.sim.scenario import GnssConfig

    changes = {"gnss": GnssConfig(model=model)}  # type: ignore[arg-type]
    if battery is not None:
        changes["battery"] = battery
    scenario = kit.lane_scenario(seed, faults=(FaultSpec(4.0, device, kind),), **changes)  # type: ignore[arg-type]
    extra = {"robot": robot} if robot is not None else {}
    return kit.lane_drive(scenario, duration=4.0 + after, config=DriveConfig(block_time=1000.0), **extra)


@pytest.mark.parametrize(
    ("device", "kind", "model", "words", "level"),
    [
        ("laser", "freeze", "ublox6", "frozen sensor", 4),  # the same millimetres for 0.2 s
        ("battery", "drift", "ublox6", "can hold at most", 4),  # more charge than the pack model allows
        ("gps", "drift", "rtk", "GPS and the estimate disagree", 5),  # innovations (the receiver claims cm)
        ("imu", "drift", "rtk", "heading that drifts", 5),  # IMU heading against the wheels' yaw
        ("odometry", "drift", "ublox6", "over ground", 5),  # wheel speed against the GPS's Doppler speed
        ("odometry", "drift", "rtk", "over ground", 5),  # … with the RTK's Doppler speed
    ],
)
def test_a_drift_or_a_frozen_reading_ends_in_a_stop(device: str, kind: str, model: str, words: str, level: int) -> None:
    """Readings each possible on its own: only a comparison notices them. Announced, then the
    wheels stand (level 4 at once; level 5 slows first and stops after its grace)."""
    res = _lane_drift(device, kind, model=model)
    fig = res.fault_figures()[0]
    assert fig["noticed_after_s"] is not None, (fig, res.drive.detail)
    if level == 4:
        reasons = [r for _t, p, r in res.drive.checker.events if p == device]
        assert reasons and words in reasons[0], res.drive.checker.events
        said = "reports a fault. Stopping."
    else:
        modes = [(m, r) for _t, m, r in res.drive.integrity.events]
        assert modes[0][0] == "slow" and words in modes[0][1], modes
        assert "stop" in [m for m, _r in modes], modes
        said = "My position is uncertain. Slowing down."
    assert any(said in a.text for a in res.drive.announcer.said), [a.text for a in res.drive.announcer.said]
    assert fig["stopped_after_s"] is not None, fig  # the wheels stood still before the run's end
    assert kit.stopped_at(res) is not None  # and stayed still
    # measured (seed 3): noticed after 0.2 s (laser), 1.7 s (battery), 1.2 s (gps), 2.7 s (imu),
    # 3.5 / 3.9 s (odometry); the level-5 stops come 3 s later
    assert fig["noticed_after_s"] <= (0.3 if kind == "freeze" else 4.0), fig


def test_a_lidar_whose_ranges_drift_is_noticed_before_the_car() -> None:
    """Every echo 0.5 m farther each second: the car 14 m ahead would stay "far" while the robot
    closes in (in the park the robot touched it). The ranges ahead do not shrink as the wheels
    drive: level 5 slows, then stops — with the check switched on (off by default, see
    docs/fail-safe.md)."""
    from sgd.drive.core import DriveConfig
    from sgd.drive.crosscheck import CrossCheckConfig
    from sgd.sim import Obstacle

    car = Obstacle(type="car", at=kit.ahead(14.0), heading=90.0)
    scenario = kit.lane_scenario(3, obstacles=(car,), faults=(FaultSpec(4.0, "lidar", "drift"),))
    # the check is off by default (it stopped fault-free drives in the park): switched on here
    config = DriveConfig(block_time=1000.0, crosscheck=CrossCheckConfig(lidar_ranges=True))
    res = kit.lane_drive(scenario, duration=14.0, config=config)
    fig = res.fault_figures()[0]
    modes = [(m, r) for _t, m, r in res.drive.integrity.events]
    assert modes and modes[0][0] == "slow" and "ranges that drift" in modes[0][1], modes
    assert fig["noticed_after_s"] is not None and fig["noticed_after_s"] <= 2.0, fig  # measured 1.0 s
    assert fig["stopped_after_s"] is not None, fig
    assert not res.contact and min(res.trace.scripted_in_way) >= 1.0


def test_a_frozen_battery_voltage_is_found_by_the_pack_model() -> None:
    """The voltage stays bit-identical while the energy used says it must fall: a fault. With the
    robot's 158 Wh pack that takes minutes; a 10 Wh pack (robot file and simulator alike) shows it in seconds."""
    from sgd.robot.params import Robot
    from sgd.sim.scenario import BatteryConfig

    robot = default_robot()
    small: Robot = dataclasses.replace(robot, battery=dataclasses.replace(robot.battery, capacity_wh=10.0))
    res = _lane_drift("battery", "freeze", robot=small, battery=BatteryConfig(capacity_wh=10.0), after=10.0)
    reasons = [r for _t, p, r in res.drive.checker.events if p == "battery"]
    assert reasons and "frozen reading" in reasons[0], res.drive.checker.events
    fig = res.fault_figures()[0]
    assert fig["noticed_after_s"] is not None and fig["stopped_after_s"] is not None, fig


def test_an_unplugged_motor_controller_is_noticed_at_once_and_stops_by_its_own_watchdog() -> None:
    """The drive knows at once (the link is lost) and says so; no command reaches the wheels any
    more, so they stop only by the controller's own 1 s watchdog: the figure is reported as it is."""
    res = _lane_drift("motor", "unplug", model="ublox6", after=3.0)
    fig = res.fault_figures()[0]
    assert fig["noticed_after_s"] is not None and fig["noticed_after_s"] <= 0.05, fig
    assert any("motor controller reports a fault" in a.text for a in res.drive.announcer.said)
    assert fig["zero_command_after_s"] is None  # nothing the drive sends arrives
    # the controller's watchdog (1 s after the last command) and its lag: 1.9–2.0 s, 1.3 m at 1.2 m/s
    assert fig["stopped_after_s"] is not None and 1.0 <= fig["stopped_after_s"] <= 2.5, fig


def test_a_silent_motor_controller_is_a_fault_within_half_a_second() -> None:
    """No report, no lost link (hung firmware, a cut RX line): the missing motor state is a fault."""
    from sgd.drive.headless import Fault

    res = kit.lane_drive(kit.lane_scenario(3), duration=6.0, faults=[Fault(4.0, "motor", "freeze")])
    events = [(t - res.sim.scenario.start_epoch, r) for t, p, r in res.drive.checker.events if p == "motor"]
    assert events and "no report from the motor controller" in events[0][1], res.drive.checker.events
    assert 4.0 < events[0][0] <= 4.5, events
    assert kit.stopped_at(res) is not None


def test_a_blind_lidar_stops_the_drive_that_drove_through_the_car() -> None:
    """The issue's case: every scan empty from 4 s on, a car 14 m ahead — the robot drove 27.9 m through it."""
    from sgd.sim import Obstacle

    car = Obstacle(type="car", at=kit.ahead(14.0), heading=90.0)
    scenario = kit.lane_scenario(5, obstacles=(car,), faults=(FaultSpec(4.0, "lidar", "blind"),))
    res = kit.lane_drive(scenario, duration=30.0)
    assert not res.contact
    assert float(res.sim.x - res.trace.true_x[0]) < 8.0  # stood still soon after 4 s
    assert any("blind" in r for _t, _p, r in res.drive.checker.events)


def test_the_json_summary_reports_clearance_contact_and_the_faults() -> None:
    from sgd.drive.summary import drive_summary

    res = _lane_fault("lidar", "blind")
    truth = drive_summary(res)["truth"]
    assert truth["contact"] is False and truth["min_clearance_m"] > 1.0
    (fault,) = truth["faults"]
    assert fault["device"] == "lidar" and fault["kind"] == "blind"
    assert fault["stopped_after_s"] is not None and fault["moved_after_m"] is not None


def test_a_handle_released_through_the_device_path_stops_at_once() -> None:
    """The touch strips' bytes through the real driver on a pty: the drive stops on the first
    reading below the threshold, before the next control cycle."""
    import queue
    import time

    from sgd.devices.drivers import TouchDriver
    from sgd.devices.emulators import TouchEmulator
    from sgd.drive.core import Drive

    class Motors:
        def __init__(self) -> None:
            self.stops: list[float] = []

        def command(self, right: float, left: float):
            from sgd.devices.messages import WheelCommand

            return WheelCommand(round(right), round(left))

        def stop_now(self):
            from sgd.devices.messages import WheelCommand

            self.stops.append(time.monotonic())
            return WheelCommand(0, 0)

    motors = Motors()
    drive = Drive(routes=kit.lane_routes(), dest="0,0", motors=motors, robot=default_robot(), clock=DriveClock())
    q: queue.Queue = queue.Queue()
    with TouchEmulator(q) as emu, TouchDriver(emu.path, sink=drive.on_message) as drv:
        assert drv.wait_connected(5)
        for k in range(8):
            q.put(TouchReading(1000 + 50 * k, 3200, 3200))
        deadline = time.monotonic() + 5.0
        while not drive.touch.both and time.monotonic() < deadline:
            time.sleep(0.01)
        assert drive.touch.both
        before = len(motors.stops)
        q.put(TouchReading(1500, 3200, 400))  # the left hand comes off
        while len(motors.stops) == before and time.monotonic() < deadline:
            time.sleep(0.005)
        assert len(motors.stops) > before  # stopped by the driver thread's reading: no cycle ran
        assert not drive.touch.both
        q.put(TouchReading(1550, 3200, 3200))
        q.put(TouchReading(1550, 3200, 3200))  # the strips' clock frozen: implausible, no hands
        while drive.checker.ok("touch") and time.monotonic() < deadline:
            time.sleep(0.005)
        assert not drive.checker.ok("touch")


# -- end to end: a seeded batch on the park's routes ------------------------------------------------


def test_a_seeded_batch_of_faults_on_the_park_routes_ends_in_stops() -> None:
    """One run for each of a few fault kinds × devices, at random times on random park routes
    with a car or a pedestrian ahead (the full table: tests/benchmarks/validate_faults.py)."""
    cells = [("lidar", "blind"), ("clock", "step"), ("gps", "nan"), ("odometry", "spike"), ("touch", "nan")]
    runs = kit.batch(kit.park_fault_run, [(d, k, s) for s, (d, k) in enumerate(cells)])
    for r in runs:
        assert r["applied"], r
        assert not r["contact"], r
        assert r["min_in_way"] >= 1.0, r
        assert r["zero_command_after_s"] is not None and r["zero_command_after_s"] <= 0.5, r
        assert r["stopped_after_s"] is not None and r["moved_after_m"] <= 0.5, r


def test_lidar_defects_are_on_by_default() -> None:
    lidar = Scenario().lidar
    assert lidar.dropout > 0 and lidar.spurious > 0 and lidar.dark_incidence < 90
    assert dataclasses.replace(lidar, dropout=0.0).dropout == 0.0


@pytest.mark.slow
def test_ublox_from_the_first_fix_is_better_than_the_receiver() -> None:
    """The u-blox 6 with no position given to the drive (it starts from its first fixes), the
    lidar matched against the map as ``sgd drive`` does with the embedded map, in a world that
    is not the map (map errors on): the fused error against raw GPS (RMS and p95), no contact."""
    # not to or from Berliner Tor 21: its entrance is a corner of the building (the footprint starts on it)
    pairs = [p for p in kit.UBLOX_PAIRS if "Berliner Tor 21" not in p][:3]
    done = kit.batch(_ublox_first_fix, pairs)
    # a first fix farther than 5 m from the map is refused (P-2): a safe result, not a figure
    runs = [r for r in done if "refused" not in r]
    assert runs, [r["refused"] for r in done]
    fused = np.concatenate([r["fused"] for r in runs])
    raw = np.concatenate([r["gps"] for r in runs])
    rms_fused, rms_raw = float(np.sqrt(np.mean(fused**2))), float(np.sqrt(np.mean(raw**2)))
    p95_fused, p95_raw = float(np.percentile(fused, 95)), float(np.percentile(raw, 95))
    # Measured (3 routes × 60 s, seed 2): RMS 1.31 m fused against 7.25 m raw, p95 2.74 m
    # against 12.85 m (the first route starts beside a facade in multipath). The u-blox's errors are slow biases
    # (Gauss–Markov, 120 s) that GPS alone cannot average out in a minute (before the map was
    # matched the fused error was the first fixes' error: RMS 3.53 m against 2.71 m, and the
    # first route's start was refused as off the map); the scan matches bring it to the map's
    # own error once the search has told the alike places apart.
    assert rms_fused <= 0.7 * rms_raw, (rms_fused, rms_raw, p95_fused, p95_raw)
    assert p95_fused <= 0.8 * p95_raw, (rms_fused, rms_raw, p95_fused, p95_raw)
    assert not any(r["contact"] for r in runs)


def _ublox_first_fix(pair: tuple[str, str]) -> dict:
    from sgd.drive.headless import run_headless
    from sgd.routing.places import SnapError
    from sgd.sim import Position, load_world
    from sgd.sim.scenario import GnssConfig

    a, b = pair
    lat, lon = (float(v) for v in kit.route_start(a, b).split(","))
    scenario = Scenario(seed=2, gnss=GnssConfig(model="ublox6"), start=Position(lat=lat, lon=lon))
    try:
        res = run_headless(
            scenario,
            kit.VALIDATION_POINTS[b],
            routes=kit.park_routes(),
            robot=default_robot(),
            low_barriers=kit.park_barriers(),
            world=load_world(scenario),  # map errors on (the default): the world is not the map
            landmarks=kit.park_landmarks(),
            duration=60.0,
        )
    except SnapError as exc:
        return {"refused": str(exc)}
    return {"fused": res.fused_errors(), "gps": res.gps_errors(), "contact": res.contact}

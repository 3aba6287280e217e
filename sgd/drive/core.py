"""The drive itself: sensor messages in, wheel commands out — the same code on the robot and in
the simulator (:mod:`sgd.drive.realtime` runs it on device drivers, :mod:`sgd.drive.headless`
on the in-process simulator).

:class:`Drive` is fed every device message (:meth:`Drive.on_message`, thread-safe) and
stepped by its runner at the control rate (:meth:`Drive.cycle`). One cycle:

1. the messages since the last cycle go to the localisation, the safety layers and the
   battery monitor (a touch reading is handled at once, on the caller's thread: letting go of
   a handle stops the wheels before the next cycle);
2. the localiser predicts to now (:mod:`sgd.drive.ekf`);
3. the path follower (level 9) proposes a command (:mod:`sgd.drive.follow`);
4. the subsumption manager applies the levels 0–2 (:mod:`sgd.drive.safety`);
5. a static obstacle that has held the robot for ``block_time`` is reported and the route is
   re-planned from here; a moving one (a pedestrian) is waited out;
6. the battery rule (S-1) is checked against the rest of the route;
7. the command goes to the motors (which repeat it at 10 Hz with the keep-alive rule).

States: ``starting`` (waiting for the sensors, planning), ``driving``, and the ends
``arrived``, ``stopped`` (a safe stop before the destination: battery, a lost device, no way
around an obstacle) and ``failed`` (an error; the exception is kept in :attr:`Drive.error`).
In every state but ``driving`` the wheels are commanded to zero.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import threading
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import numpy as np

from sgd.devices.messages import (
    DeviceEvent,
    GpsFix,
    GstData,
    ImuSample,
    LaserRange,
    LidarScan,
    Message,
    MotorReport,
    TouchReading,
    WheelCommand,
)
from sgd.drive.announce import Announcement, Announcer
from sgd.drive.battery import BatteryMonitor, BatteryRefusedError, TripCheck, check_trip, route_energy_wh
from sgd.drive.clock import DriveClock
from sgd.drive.crosscheck import CrossCheckConfig, SensorCrossCheck
from sgd.drive.doorway import (
    DoorRule,
    aim_at_door,
    door_start,
    door_walls,
    door_xy,
    footprint_distance,
    leave_door,
    step_to_door,
    trim_to_door,
)
from sgd.drive.ekf import Estimate, FilterConfig, Localizer, PoseMeasurement
from sgd.drive.follow import FollowCommand, FollowerConfig, PathFollower
from sgd.drive.gnsssky import SkyConfig, SkyMask
from sgd.drive.hazards import HazardConfig, LowBarrier, MapHazardLayer
from sgd.drive.integrity import IntegrityConfig, LocalisationMonitor
from sgd.drive.lidarvalues import channel_values
from sgd.drive.measure import HAMBURG_DECLINATION_DEG, MeasurementConverter
from sgd.drive.passage import PassageRule, centre_on_gap, lined_up
from sgd.drive.plausibility import InputChecker, PlausibilityConfig
from sgd.drive.routesource import RouteSource
from sgd.drive.safety import (
    Decision,
    FollowerLayer,
    LidarLayer,
    SafetyConfig,
    SubsumptionManager,
    TouchLayer,
    UserDistanceLayer,
    Verdict,
)
from sgd.drive.scanmatch import MATCH_RANGE, MapFeature, MatchConfig, ScanMap, ScanMatcher, scan_points
from sgd.errors import ParameterError, SgdError
from sgd.geo import LocalFrame
from sgd.map.passages import MAX_GAP_M, POST_RADII, PathGap, gaps_on_path, required_width
from sgd.robot.params import Robot
from sgd.routing.places import parse_place

__all__ = ["Drive", "DriveConfig", "DriveError", "DriveStatus", "Motors", "wheel_values"]

log = logging.getLogger(__name__)

State = Literal["starting", "driving", "arrived", "stopped", "failed"]


#: How the announcements name the parts an input fault is in.
_PART_WORDS = {
    "gps": "GPS receiver",
    "imu": "motion sensor",
    "laser": "user distance sensor",
    "touch": "handle sensor",
    "odometry": "wheel sensor",
    "battery": "battery sensor",
    "motor": "motor controller",
    "lidar": "obstacle scanner",
    "clock": "system clock",
}


#: The parts each device carries (a lost link is a fault of each, announced at once).
_DEVICE_PARTS = {
    "touch": ("touch",),
    "feather": ("imu", "laser"),
    "lidar": ("lidar",),
    "motor": ("motor",),
    "gps": ("gps",),
}


class DriveError(SgdError, RuntimeError):
    """The drive could not start or had to give up (no sensor data, no route)."""


class Motors(Protocol):
    """The motor controller as the drive sees it (:class:`sgd.devices.drivers.MotorDriver`)."""

    def command(self, right: float, left: float) -> WheelCommand: ...

    def stop_now(self) -> WheelCommand: ...


class RecordSink(Protocol):
    """Where the drive's own records go (:class:`sgd.drive.recorder.DriveRecorder`)."""

    def estimate(self, est: Estimate, lat: float, lon: float) -> None: ...

    def decision(
        self,
        t: float,
        follow: FollowCommand | None,
        decision: Decision,
        wheels: tuple[int, int],
        obstacle_m: float | None,
    ) -> None: ...

    def status(self, t: float, status: DriveStatus) -> None: ...

    def route(self, t: float, route: dict[str, Any], reason: str) -> None: ...

    def announcement(self, item: Announcement) -> None: ...

    def obstacle(self, t: float, record: dict[str, Any]) -> None: ...


@dataclass(frozen=True, slots=True)
class DriveConfig:
    """Tuning of a drive; the robot's own numbers come from the robot file.

    Parameters
    ----------
    control_rate
        Cycles per second (20 Hz: a cycle every 50 ms).
    clear_ahead
        m beyond the stop distance that the circle steered must be free; otherwise a nearby
        circle that is free is steered instead (passing a bollard beside the path).
    arrive_blocked
        Held by an obstacle this close (m) to the destination, the robot has arrived in front of it
        (a destination on a facade cannot be reached closer than the safety distance).
    block_time
        Seconds a static obstacle must hold the robot before it is reported and the route is
        re-planned around it.
    dynamic_motion
        An obstacle whose nearest point moves more than this (m) while the robot waits is
        moving (a pedestrian): the wait starts again, nothing is reported.
    max_replans
        Re-plans after which the drive gives up (a stop).
    start_timeout
        Seconds to wait for the sensors (IMU heading, battery voltage, a position) before giving up.
    prior_variance
        m² of a start position given with ``--from``.
    battery_tolerance
        The predicted state of charge at the destination may dip this far below the reserve
        (estimation noise) before the drive stops for the battery.
    declination_deg
        Magnetic declination added to the IMU's heading.
    hazards
        The room level 3 keeps from the map's barriers lower than the lidar's scan plane.
    hazard_wait
        Seconds level 3 may hold the robot (waiting for the position to become certain enough)
        before the drive stops.
    plausibility, integrity, crosscheck
        The input checks (level 4), the localisation's integrity tests (level 5) and the
        cross-checks between the sensors that find a drift (they fail level 5).
    scan_match
        Tuning of the scan matching against the map (:mod:`sgd.drive.scanmatch`); ``None``:
        the lidar is not used for localisation (L-2 as the thesis had it).
    scan_period
        Seconds between scan matches (the lidar scans at 15 Hz; neighbouring scans' matches
        share their errors, so matching each would add compute, not information).
    wait_for_match
        Seconds the drive waits at the start for a first scan match (when there is a map to
        match against) before it plans from the GPS position alone.
    sky
        How fixes in the buildings' shadow are inflated or rejected (:mod:`sgd.drive.gnsssky`);
        ``None``: every fix is taken as the receiver reports it.
    door
        The last metres to a door (:mod:`sgd.drive.doorway`): the goal moved back from the
        door's wall, and the wall's echoes judged with the door's own stop distance during the
        final approach.
    passage
        Narrow gaps between mapped posts (:mod:`sgd.drive.passage`): passed on their centre
        line at a creep, their posts judged as known while lined up; too narrow ones not tried.
    """

    control_rate: float = 20.0
    clear_ahead: float = 1.5
    arrive_blocked: float = 2.5
    follower: FollowerConfig = field(default_factory=FollowerConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    filter: FilterConfig | None = None
    block_time: float = 15.0
    dynamic_motion: float = 0.3
    max_replans: int = 5
    start_timeout: float = 15.0
    prior_variance: float = 1.0
    check_battery: bool = True
    battery_tolerance: float = 0.01
    declination_deg: float = HAMBURG_DECLINATION_DEG
    hazards: HazardConfig = field(default_factory=HazardConfig)
    hazard_wait: float = 20.0
    plausibility: PlausibilityConfig = field(default_factory=PlausibilityConfig)
    integrity: IntegrityConfig = field(default_factory=IntegrityConfig)
    crosscheck: CrossCheckConfig = field(default_factory=CrossCheckConfig)
    scan_match: MatchConfig | None = field(default_factory=MatchConfig)
    scan_period: float = 0.2
    wait_for_match: float = 8.0
    sky: SkyConfig | None = field(default_factory=SkyConfig)
    door: DoorRule = field(default_factory=DoorRule)
    passage: PassageRule = field(default_factory=PassageRule)

    def __post_init__(self) -> None:
        for name in (
            "control_rate",
            "hazard_wait",
            "block_time",
            "dynamic_motion",
            "start_timeout",
            "prior_variance",
            "arrive_blocked",
            "scan_period",
            "wait_for_match",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ParameterError(f"drive.{name}: must be > 0, got {value}")
        if self.max_replans < 0:
            raise ParameterError(f"drive.max_replans: must be ≥ 0, got {self.max_replans}")
        if not 0 <= self.battery_tolerance < 0.2:
            raise ParameterError(f"drive.battery_tolerance: must lie in [0, 0.2), got {self.battery_tolerance}")


@dataclass(frozen=True, slots=True)
class DriveStatus:
    """Where the drive stands (logged every cycle, returned at the end)."""

    state: State
    detail: str
    progress_m: float
    remaining_m: float
    cross_track_m: float
    route_length_m: float
    soc: float | None
    soc_at_end: float | None
    replans: int

    def to_dict(self) -> dict[str, object]:
        return {
            "state": self.state,
            "detail": self.detail,
            "progress_m": round(self.progress_m, 3),
            "remaining_m": round(self.remaining_m, 3),
            "cross_track_m": round(self.cross_track_m, 4),
            "route_length_m": round(self.route_length_m, 2),
            "soc": None if self.soc is None else round(self.soc, 4),
            "soc_at_end": None if self.soc_at_end is None else round(self.soc_at_end, 4),
            "replans": self.replans,
        }


@dataclass(frozen=True, slots=True)
class _SteerChoice:
    """What :meth:`Drive._steer_clear` found on the scan ``scans`` for the follower's circle
    ``curvature`` (turning on the spot: ``rotating``): ``free`` (that circle itself), a way
    round (``way``: curvature, speed) or neither (both None/False)."""

    scans: int
    rotating: bool
    curvature: float
    free: bool
    way: tuple[float, float] | None


def _position_sigma(est: Estimate) -> float:
    """m: the larger semi-axis of the position's 1-σ ellipse."""
    a, b, d = est.cov[0][0], est.cov[0][1], est.cov[1][1]
    return math.sqrt(max(0.5 * (a + d) + math.sqrt(0.25 * (a - d) ** 2 + b * b), 0.0))


def wheel_values(robot: Robot, v: float, yaw_rate: float) -> tuple[float, float]:
    """(right, left) controller units for a speed and yaw rate (the inverse of SPEC §9's model)."""
    o, g = robot.odometry, robot.geometry
    half = yaw_rate * o.track_width / 2.0
    right = (v + half) / g.wheel_circumference * o.right_factor
    left = (v - half) / g.wheel_circumference * o.left_factor
    limit = robot.limits.max_wheel_value
    return max(-limit, min(limit, right)), max(-limit, min(limit, left))


class Drive:
    """A drive to ``dest`` (see the module docstring).

    Parameters
    ----------
    routes
        The map server or a local map.
    dest
        The destination: an address or ``lat,lon``.
    motors
        The motor controller.
    robot
        The robot file.
    start
        Where the robot stands (``--from``): ``lat,lon``, or with a local map an address;
        ``None``: from GPS.
    profile
        The user profile (its walking speed is the speed limit).
    announcer, recorder
        Where announcements and the drive's records go.
    clock
        The drive's time (:class:`sgd.drive.clock.DriveClock`): messages without an explicit
        receive time are stamped with it, and its wall clock is watched for jumps. ``None``:
        the times given to :meth:`on_message` (or the messages' ``t_host``) and :meth:`cycle`
        are taken as they are (they must be monotonic).
    landmarks
        What the lidar should see of the map (:func:`sgd.drive.scanmatch.map_features_from_osm`);
        default: the route source's ``landmarks``, else none (no scan matching).
    """

    def __init__(
        self,
        *,
        routes: RouteSource,
        dest: str,
        motors: Motors,
        robot: Robot,
        low_barriers: Sequence[LowBarrier] = (),
        start: str | None = None,
        profile: str | None = None,
        config: DriveConfig | None = None,
        announcer: Announcer | None = None,
        recorder: RecordSink | None = None,
        clock: DriveClock | None = None,
        landmarks: list[MapFeature] | None = None,
    ) -> None:
        self.robot = robot
        self.clock = clock
        self.config = cfg = config or DriveConfig()
        self.routes = routes
        self.dest = dest
        self.profile = profile
        self.motors = motors
        self.announcer = announcer or Announcer()
        self.recorder = recorder
        if self.recorder is not None:
            previous = self.announcer.sink
            rec = self.recorder

            def both(item: Announcement) -> None:
                rec.announcement(item)
                if previous is not None:
                    previous(item)

            self.announcer.sink = both
        g = robot.geometry
        self.filter_config = cfg.filter or FilterConfig(gps_antenna=(g.gps.x, g.gps.y), imu_position=g.imu.x)
        self.touch = TouchLayer(cfg.safety)
        self.user = UserDistanceLayer(cfg.safety)
        self.lidar = LidarLayer(robot, cfg.safety)
        self.inputs = FollowerLayer(cfg.safety, gps=True)
        # the map's low barriers (the route source knows them; none from a map without them)
        self._barriers: list[LowBarrier] = list(low_barriers)
        self._landmarks: list[MapFeature] = list(
            landmarks if landmarks is not None else (getattr(routes, "landmarks", ()) or ())
        )
        #: the scan matcher (set with the frame when there is a map to match against)
        self.matcher: ScanMatcher | None = None
        self._scan: tuple[LidarScan, float] | None = None
        self._matched_scan_t = -math.inf
        self._searched_at = -math.inf
        self.hazards = MapHazardLayer(g, cfg.hazards, max_accel=robot.limits.max_accel)
        self._hazard_since: float | None = None
        self._hazard_last = -math.inf
        self.manager = SubsumptionManager()
        self.checker = InputChecker(cfg.plausibility)
        self.integrity = LocalisationMonitor(cfg.integrity)
        self.crosscheck = SensorCrossCheck(cfg.crosscheck, antenna=(g.gps.x, g.gps.y))
        self._faults_said = 0
        self._memory_faults_seen = 0  # input fault events the echo memory has been reset for
        self._disagreement: str | None = None  # the sensors' cross-check this cycle (sgd.drive.crosscheck)
        self._integrity_said = 0
        self.battery = BatteryMonitor(robot.battery)
        self.state: State = "starting"
        self.detail = "waiting for the sensors"
        self.error: BaseException | None = None
        self.route: dict[str, Any] | None = None
        self.routes_taken: list[dict[str, Any]] = []
        self.trip: TripCheck | None = None
        self.follower: PathFollower | None = None
        self.replans = 0
        self.frame: LocalFrame | None = None
        self.converter: MeasurementConverter | None = None
        self.localizer: Localizer | None = None
        self.estimate: Estimate | None = None
        self.last_follow: FollowCommand | None = None
        self.last_decision: Decision | None = None
        self.last_wheels: tuple[int, int] = (0, 0)
        self.started_at: float | None = None
        self.driving_since: float | None = None
        self.ended_at: float | None = None
        self._start_text = start
        self._start_latlon: tuple[float, float] | None = None
        self._lock = threading.RLock()
        self._inbox: deque[tuple[Message, float]] = deque()
        self._last_cycle: float | None = None
        self._pending_gps: list[tuple[GpsFix, float]] = []
        self._block: tuple[float, float, float] | None = None  # (since, x, y) of the static obstacle
        self._clouds: deque[tuple[float, np.ndarray]] = deque()  # lidar points (map frame) while held
        self._next_replan_try = -math.inf
        self._remaining_wh: float | None = None
        self._remaining_at = -math.inf
        self._soc_end: float | None = None
        self._odom_last: tuple[float, float] | None = None
        self._scans_seen = 0
        self._kept_clear_at = -math.inf
        self._steer_cache: _SteerChoice | None = None
        self._steer_free = False  # whether the last search found the follower's own circle free
        self._route_offsets: np.ndarray = np.zeros(0)
        self._route_surfaces: list[str] = []
        self._route_slopes: list[float] = []
        #: the door the route ends in front of (x, y in the frame) and its wall (rows x1, y1, x2, y2)
        self.door: tuple[tuple[float, float], np.ndarray] | None = None
        #: whether the door approach judged the last cycle's scans (sgd.drive.doorway)
        self.door_approach = False
        #: the gaps between mapped posts the route passes (sgd.drive.passage), and the one whose
        #: posts the lidar judges as known now
        self.gaps: list[PathGap] = []
        self.passing: PathGap | None = None
        if start is not None:
            self._prepare_start(start)

    # -- setup ----------------------------------------------------------------------------------

    def _prepare_start(self, start: str) -> None:
        place = parse_place(start)
        if place.kind == "latlon":
            assert place.lat is not None and place.lon is not None
            self._set_frame(place.lat, place.lon, prior=True)
            self._start_latlon = (place.lat, place.lon)
            return
        # an address or node: the map says where it is (only a local map can route from one)
        route = self.routes.route(start, self.dest, profile=self.profile)  # type: ignore[arg-type]
        lat, lon = float(route["from"]["lat"]), float(route["from"]["lon"])
        # leaving by a door whose way begins on its wall: the robot stands in front of it
        # (sgd.drive.doorway.door_start), and that is where it is
        pose = door_start(route, self._landmarks, self.robot.geometry, rule=self.config.door)
        if pose is not None:
            lat, lon = pose[0], pose[1]
        self._set_frame(lat, lon, prior=True)
        self._start_latlon = (lat, lon)
        self._take_route(route, reason="start")

    def _set_frame(self, lat: float, lon: float, *, prior: bool) -> None:
        self.frame = LocalFrame(lat, lon)
        self.converter = MeasurementConverter(self.frame, self.robot, declination_deg=self.config.declination_deg)
        self.localizer = Localizer(self.filter_config, prior=(0.0, 0.0, self.config.prior_variance) if prior else None)
        self.hazards.set_map(self._barriers, self.frame)
        if self._landmarks and self.config.sky is not None:
            sky = dataclasses.replace(self.config.sky, antenna_height=self.robot.geometry.gps.z)
            self.converter.sky = SkyMask(self._landmarks, self.frame, sky)
        if self._landmarks and self.config.scan_match is not None:
            self.matcher = ScanMatcher(ScanMap(self._landmarks, self.frame), self.config.scan_match)

    # -- input (any thread) -----------------------------------------------------------------------

    def on_message(self, msg: Message, t: float | None = None) -> None:
        """Take a device message received at host time ``t`` (default: its ``t_host``). Thread-safe."""
        if t is not None:
            when: float | None = t
        elif self.clock is not None:
            when = self.clock.now()  # the receive time on the drive's monotonic clock
        else:
            when = getattr(msg, "t_host", None)
        if when is None:
            return
        if isinstance(msg, TouchReading):
            with self._lock:
                if not self._plausible(msg, when).get("touch", True):
                    self._stop_wheels()  # a strip that reports nonsense is no hand on it
                    return
                was = self.touch.both
                both = self.touch.update(msg, when)
                if was and not both:
                    # S-3: a hand came off: stop now, not at the next cycle
                    self._stop_wheels()
            return
        self._inbox.append((msg, when))

    def _stop_wheels(self) -> None:
        self.last_wheels = (0, 0)
        try:
            self.motors.stop_now()
        except Exception:
            log.exception("the motors could not be stopped")

    def _take_messages(self) -> None:
        inbox = self._inbox
        items = []
        while inbox:
            items.append(inbox.popleft())
        items.sort(key=lambda item: item[1])
        for msg, t in items:
            self._take(msg, t)

    def _plausible(self, msg: Message, t: float) -> dict[str, bool]:
        """Which parts of ``msg`` may be used (:mod:`sgd.drive.plausibility`)."""
        stamp = self.clock.stamp_problem(getattr(msg, "t_host", None)) if self.clock is not None else None
        return self.checker.check(msg, t, stamp)

    def _take(self, msg: Message, t: float) -> None:
        ok = self._plausible(msg, t) if not isinstance(msg, (WheelCommand, DeviceEvent, GstData)) else {}
        if ok and not any(ok.values()):
            return  # nothing of it is plausible: for the layers it never came (stale)
        if isinstance(msg, WheelCommand):
            if self.converter is not None:
                self.converter.note_command(msg)
            return
        if isinstance(msg, DeviceEvent):
            if msg.event in ("lost", "unavailable", "closed"):
                self._lost(msg.device, t, msg.event)
            return
        if isinstance(msg, LaserRange):
            self.user.update(msg, t)
            return
        if isinstance(msg, LidarScan):
            self.lidar.update(msg, t)
            self._scan = (msg, t)
            ch = msg.channel("DIST1") or (msg.channels16[0] if msg.channels16 else None)
            if ch is not None and ch.values:
                values = channel_values(ch)
                ranges = np.where(values > 0, (values / ch.scale + ch.offset) / 1000.0, np.nan)
                # the device's 90° is straight ahead (SPEC §9.1)
                bearings = (ch.start_angle + np.arange(len(values)) * ch.step) / 10000.0 - 90.0
                self.crosscheck.scan(t, ranges, bearings)
            return
        if isinstance(msg, MotorReport):
            if ok.get("battery", True):
                self.battery.update_voltage(msg.volt_v, t)
            if not ok.get("odometry", True):
                return
            self.inputs.seen("odometry", t)
            if self.converter is not None and self.localizer is not None:
                m = self.converter.odom(msg, t)
                if m is not None:
                    self.localizer.add(m)
                    self._odom_last = (m.v, t)
                    self.crosscheck.wheels(t, m.v, m.yaw_rate)
            return
        if isinstance(msg, ImuSample):
            self.inputs.seen("imu", t)
            if self.converter is not None and self.localizer is not None:
                sample = self.converter.imu(msg, t)
                if sample is not None:
                    self.localizer.add(sample)
                    if sample.yaw is not None:
                        self.crosscheck.heading(t, sample.yaw)
            return
        if isinstance(msg, GstData):
            if self.converter is not None:
                self.converter.gst(msg, t)
            return
        if isinstance(msg, GpsFix):
            if msg.mode >= 2:
                self.inputs.seen("gps", t)
            if self.frame is None and msg.mode >= 2 and msg.lat is not None and msg.lon is not None:
                self._set_frame(msg.lat, msg.lon, prior=False)
            if self.converter is not None and self.localizer is not None:
                est = self.estimate
                fix = self.converter.gps(msg, t, at=(est.x, est.y) if est is not None else None)
                if fix is not None:
                    self.localizer.add(fix)
                    self.crosscheck.gps(t, fix.east, fix.north, *self.converter.fix_variance)
            if msg.mode >= 2 and msg.speed_mps is not None:
                self.crosscheck.gps_speed(t, msg.speed_mps)

    def _lost(self, device: str, t: float, event: str = "lost") -> None:
        for part in _DEVICE_PARTS.get(device, ()):
            self.checker.fault(part, f"the link is {event}", t)
        if device == "touch":
            self.touch.watch.lost = True
            self._stop_wheels()
        elif device == "feather":
            self.user.watch.lost = True
            self.inputs.lost("imu")
        elif device == "lidar":
            self.lidar.watch.lost = True
        elif device == "motor":
            self.inputs.lost("odometry")
        elif device == "gps":
            self.inputs.lost("gps")

    # -- the cycle -------------------------------------------------------------------------------

    @property
    def finished(self) -> bool:
        return self.state in ("arrived", "stopped", "failed")

    def cycle(self, now: float) -> tuple[int, int]:
        """One control cycle at host time ``now``; returns the wheel values commanded.

        Any exception inside ends the drive (``failed``) with the wheels stopped; it is kept in
        :attr:`error` and re-raised to the caller.
        """
        with self._lock:
            try:
                return self._cycle(now)
            except BaseException as exc:
                self._stop_wheels()
                if self.state not in ("arrived", "stopped", "failed"):
                    self._end("failed", f"{type(exc).__name__}: {exc}", now)
                self.error = exc
                raise

    def _cycle(self, now: float) -> tuple[int, int]:
        if self.started_at is None:
            self.started_at = now
        dt = 1.0 / self.config.control_rate if self._last_cycle is None else max(now - self._last_cycle, 1e-3)
        self._last_cycle = now
        if self.clock is not None:
            jumped = self.clock.check()
            if jumped is not None:
                self.checker.fault("clock", jumped, now)
        self._take_messages()
        self._match_scan()
        est = self.localizer.step(now) if self.localizer is not None else None
        self.estimate = est
        if self.localizer is not None and self.state == "driving":
            wheel_v = self._odom_last[0] if self._odom_last is not None and now - self._odom_last[1] < 0.5 else None
            if est is not None:
                self.crosscheck.pose(est.t, est.odom, est.map_to_odom)
            self._disagreement = self.crosscheck.problem(now)
            self.integrity.update(now, est, wheel_v, self.localizer.map.gps_nis, disagreement=self._disagreement)
        if est is not None:
            self.lidar.set_odom_pose(*est.odom, t=now)
        self._guard_memory(now)
        if est is not None and self.recorder is not None and self.frame is not None:
            lat, lon = self.frame.to_latlon(est.x, est.y)
            self.recorder.estimate(est, float(lat), float(lon))
        if self.state == "starting":
            self._starting(now, est)
        follow: FollowCommand | None = None
        wheels = (0, 0)
        decision: Decision
        if self.state == "driving" and est is not None and self.follower is not None:
            if self.lidar.scans != self._scans_seen and now - self._kept_clear_at >= 0.2 and self.passing is None:
                # a new scan (at most 5 a second: the offset moves slowly anyway): how to pass what is near the path
                self._scans_seen = self.lidar.scans
                self._kept_clear_at = now
                reach = self.config.follower.offset_window + 1.5
                pts = self.lidar.points(reach)
                c, s = math.cos(est.yaw), math.sin(est.yaw)
                world = np.column_stack([est.x + pts[:, 0] * c - pts[:, 1] * s, est.y + pts[:, 0] * s + pts[:, 1] * c])
                # and the low barriers of the map, with the room level 3 will ask for
                low, room = self.hazards.points(est.x, est.y, reach, sigma=_position_sigma(est))
                extra = np.concatenate([np.zeros(len(world)), np.full(len(low), room)])
                self.follower.keep_clear(np.vstack([world, low]), extra=extra)
            self.lidar.set_path(self._path_ahead(est))
            follow = self.follower.command(est.x, est.y, est.yaw, dt=dt)
            self._approach_door(est, follow)
            self._pass_gaps(est, follow)
            if not self.door_approach:
                # in the door approach the robot goes straight at the door; the lidar guards it
                follow = self._steer_clear(follow)
            self.last_follow = follow
            battery_problem = self.battery.problem()
            if battery_problem is not None:
                # a fault of the battery sensor (marked each cycle: no recovery while it lasts)
                self.checker.fault("battery", battery_problem, now)
            decision = self._arbitrate(now, follow)
            ahead = self._goal_blocked(follow, decision)
            if follow.arrived or ahead is not None:
                door = self.door_distance()
                said = ahead or (f" ({door:.1f} m from the door)" if door is not None else "")
                self._end("arrived", "arrived at the destination" + said, now)
                self.announcer.update(now, follow.progress, 0.0, arrived=True)
                decision = Decision(0.0, 0.0, 9, "arrived", decision.verdicts)
            else:
                self.announcer.update(now, follow.progress, max(est.v, 0.0))
                self._watch_blockage(now, est, follow, decision)
                self._watch_hazards(now, decision)
                self._watch_battery(now, est, follow, dt)
            if self.state == "driving" and not decision.stopped:
                right, left = wheel_values(self.robot, decision.v, decision.yaw_rate)
                wheels = self._command(right, left)
            else:
                wheels = self._command(0, 0)
            self.follower.observe_speed(decision.v)
        else:
            decision = Decision(0.0, 0.0, 9, self.detail, ())
            wheels = self._command(0, 0)
        self.last_decision = decision
        if self.recorder is not None:
            ob = self.lidar.obstacle
            self.recorder.decision(now, follow, decision, wheels, ob.distance if ob is not None else None)
            self.recorder.status(now, self.status())
        return wheels

    def _match_scan(self) -> None:
        """Match the newest scan against the map (at most every ``scan_period``) and queue the pose.

        The guess is the last estimate carried forward to the scan's time by its speed and yaw
        rate; the pose found is the robot's at the scan's time, fused at that time.
        """
        if self.matcher is None or self._scan is None or self.localizer is None:
            return
        scan, t_scan = self._scan
        est = self.estimate
        if est is None:
            return
        g = self.robot.geometry.lidar
        if t_scan - self._matched_scan_t < self.config.scan_period:
            # no match in this cycle: build a table the next matches will need (a new tile
            # comes within the lidar's reach every few metres; built in a match it would add
            # its milliseconds to the cycle that already does most)
            reach = MATCH_RANGE + math.hypot(g.x, g.y) + self.matcher.config.max_correction
            self.matcher.scan_map.prepare(est.x, est.y, reach=reach)
            return
        self._matched_scan_t = t_scan
        dt = max(t_scan - est.t, 0.0)
        yaw = est.yaw + est.yaw_rate * dt
        mid = est.yaw + 0.5 * est.yaw_rate * dt
        guess = (est.x + est.v * dt * math.cos(mid), est.y + est.v * dt * math.sin(mid), yaw)
        points = scan_points(scan, (g.x, g.y, 0.0))
        # a grid search only while the filter is not held by the map, at most once a second:
        # locked on, a refinement from the estimate is enough and its compute is bounded
        locked = t_scan - self.localizer.map.last_scan_t <= 3.0
        search = not locked and t_scan - self._searched_at >= 1.0
        if search:
            self._searched_at = t_scan
        result = self.matcher.match(points, guess, np.asarray(est.cov, dtype=float), search=search, t=t_scan)
        if result.ok:
            self.localizer.add(PoseMeasurement(t_scan, *result.pose, result.cov))  # type: ignore[arg-type]

    @property
    def scan_counts(self) -> dict[str, int]:
        """Scan matches tried, matched, refused by the matcher (per reason) and by the filter's gate."""
        if self.matcher is None:
            return {}
        out = dict(self.matcher.outcomes)
        if self.localizer is not None:
            out["accepted"] = self.localizer.map.accepted["scan"]
            out["gated"] = self.localizer.map.rejected["scan"]
        if self.converter is not None and self.converter.sky is not None:
            out["gps_in_shadow"] = self.converter.sky_rejected
        return out

    def _command(self, right: float, left: float) -> tuple[int, int]:
        # Under the lock, with the touch layer's latest word: a release handled on another thread
        # since this cycle began must not be overridden by a stale non-zero command.
        if (right, left) != (0, 0) and not self.touch.both:
            right, left = 0, 0
        if (right, left) == (0, 0) and self.last_wheels != (0, 0):
            # a stop is written now, not at the controller's next 10 Hz tick (up to 0.1 s later)
            cmd = self.motors.stop_now()
            self.last_wheels = (cmd.right, cmd.left)
            return self.last_wheels
        cmd = self.motors.command(right, left)
        self.last_wheels = (cmd.right, cmd.left)
        return self.last_wheels

    def _path_ahead(self, est: Estimate) -> np.ndarray | None:
        """The next 12 m of the path (with the offset) in base_footprint, 1 m apart, for the lidar layer."""
        f = self.follower
        if f is None:
            return None
        s0 = f.progress
        pts = f.points_at(s0 + np.arange(-0.5, 12.5, 1.0), offset=f.offset)
        c, s = math.cos(est.yaw), math.sin(est.yaw)
        dx, dy = pts[:, 0] - est.x, pts[:, 1] - est.y
        return np.column_stack([dx * c + dy * s, -dx * s + dy * c])

    def _approach_door(self, est: Estimate, follow: FollowCommand) -> None:
        """Turn the door approach on for the next scans while the robot is within
        ``door.approach`` m of the goal and lined up with the path (``max_*`` to begin,
        ``stay_*`` once on), off otherwise."""
        rule = self.config.door
        cross, heading = (
            (rule.stay_cross_track, rule.stay_heading_deg)
            if self.door_approach
            else (rule.max_cross_track, rule.max_heading_deg)
        )
        on = (
            self.door is not None
            and len(self.door[1]) > 0
            and follow.remaining <= rule.approach
            and abs(follow.cross_track) <= cross
            and abs(follow.heading_error) <= math.radians(heading)
        )
        self.door_approach = on
        if not on:
            self.lidar.set_door(None)
            return
        assert self.door is not None
        (dx, dy), walls = self.door
        c, s = math.cos(est.yaw), math.sin(est.yaw)

        def body(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            ex, ey = x - est.x, y - est.y
            return ex * c + ey * s, -ex * s + ey * c

        x1, y1 = body(walls[:, 0], walls[:, 1])
        x2, y2 = body(walls[:, 2], walls[:, 3])
        door_bf = body(np.array([dx]), np.array([dy]))
        self.lidar.set_door(
            np.column_stack([x1, y1, x2, y2]),
            (float(door_bf[0][0]), float(door_bf[1][0])),
            band=rule.band,
            reach=rule.reach,
            front_clearance=rule.front_clearance,
            search=rule.search,
        )

    def _pass_gaps(self, est: Estimate, follow: FollowCommand) -> None:
        """The known posts of the gap ahead to the lidar while the robot is lined up with it."""
        rule = self.config.passage
        self.passing = None
        for gap in self.gaps:
            if gap.s - rule.lead - 1.0 <= follow.progress <= gap.s + rule.lead and gap.width >= self._needed:
                if lined_up(est.x, est.y, est.yaw, gap, geometry=self.robot.geometry, rule=rule):
                    self.passing = gap
                break
        if self.passing is None:
            self.lidar.set_posts(None)
            return
        c, s = math.cos(est.yaw), math.sin(est.yaw)
        px, py = self.passing.posts[:, 0] - est.x, self.passing.posts[:, 1] - est.y
        self.lidar.set_posts(np.column_stack([px * c + py * s, -px * s + py * c, self.passing.posts[:, 2]]))

    def _gap_verdict(self, follow: FollowCommand) -> Verdict | None:
        """Level 6: a creep through a gap; a stop in front of one too narrow to try."""
        rule = self.config.passage
        for gap in self.gaps:
            if gap.width < self._needed and gap.s - rule.stop_before <= follow.progress <= gap.s:
                why = f"narrow passage ahead: {gap.width:.2f} m, the robot and its user need {self._needed:.2f} m"
                return Verdict(6, "narrow passage", stop=True, factor=0.0, rotate=False, reason=why)
            if gap.s - rule.lead - 1.0 <= follow.progress <= gap.s + rule.lead:
                return Verdict(6, "narrow passage", speed_cap=rule.speed, reason=f"passing a gap of {gap.width:.2f} m")
        return None

    @property
    def _needed(self) -> float:
        return required_width(self.robot.geometry.width)

    def door_distance(self) -> float | None:
        """m from the estimated footprint to the door the route ends at (None: no door known)."""
        est = self.estimate
        if self.door is None or est is None:
            return None
        (dx, dy), _walls = self.door
        return float(footprint_distance(est.x, est.y, est.yaw, self.robot.geometry, np.array([[dx, dy]]))[0])

    def _goal_blocked(self, follow: FollowCommand, decision: Decision) -> str | None:
        """Whether the robot stands in front of its destination and may not go nearer.

        A destination on a facade (an address's entrance node is a node of the building) cannot
        be reached closer than the safety distance (S-2): held by the lidar within
        ``arrive_blocked`` metres of the goal, the robot has arrived — in front of it.
        """
        if not (decision.stopped and decision.active_level == 2 and self.lidar.blocked):
            return None
        goal = self.follower.path[-1] if self.follower is not None else None
        est = self.estimate
        if goal is None or est is None or follow.remaining > self.config.arrive_blocked + 1.0:
            return None
        gap = math.hypot(goal[0] - est.x, goal[1] - est.y)
        if gap > self.config.arrive_blocked:
            return None
        door = self.door_distance()
        at_door = f", {door:.1f} m from the door" if door is not None else ""
        return f" (stopped {gap:.1f} m in front of it{at_door}: an obstacle there keeps the safety distance)"

    def _steer_clear(self, follow: FollowCommand) -> FollowCommand:
        """Bend the follower's circle around an object that stands on it, when a near one is free.

        The circle pure pursuit steers cuts the path's bends; an object beside the path (a
        bollard, a fence post, the end of a wall) can stand on it although the path itself
        passes it. Circles aiming farther along the path, then circles of every curvature up to
        1/m, nearest to the follower's first, are tried; the first whose corridor is free for
        the stopping distance plus ``clear_ahead`` is steered. When none is, the robot creeps
        (``min_speed``) on the first circle free just beyond the stopping distance — round a
        corner too tight to see far into. Turning on the spot with no room to turn becomes such
        a creep too. The lidar layer judges the chosen circle like any other: this only
        chooses where to go, never whether it is safe.
        """
        if follow.arrived or (follow.v <= 0 and not follow.rotating):
            return follow
        if follow.rotating and self.lidar.rotation_free(follow.yaw_rate):
            return follow
        if self.lidar.moving_near(4.0):
            return follow  # never squeeze past something that moves: wait for it
        assert self.follower is not None
        # One search per scan and circle of the follower: between scans nothing new is known,
        # but a circle the follower bent since the search is searched again (its own first: is
        # it free?) before it goes out. A way round found on this scan stays free on it whatever
        # the follower asks. When the last search found no free circle at all, one every half
        # second (a robot held by a parked car need not search at 15 Hz; the lidar layer judges
        # the follower's circle meanwhile).
        scans, last = self.lidar.scans, self._steer_cache
        if last is not None and last.rotating == follow.rotating:
            if not last.free and last.way is None and scans - last.scans < 8:
                return follow
            if last.scans == scans and last.way is not None:
                kappa, v_max = last.way
                v = min(follow.v if not follow.rotating else v_max, v_max)
                return dataclasses.replace(follow, v=v, curvature=kappa, yaw_rate=v * kappa, rotating=False)
            if last.scans == scans and last.free and last.curvature == follow.curvature:
                return follow
        chosen = self._steer_search(follow)
        way = None if chosen is follow else (chosen.curvature, chosen.v)
        free = chosen is follow and self._steer_free
        self._steer_cache = _SteerChoice(scans, follow.rotating, follow.curvature, free, way)
        return chosen

    def _steer_search(self, follow: FollowCommand) -> FollowCommand:
        assert self.follower is not None
        lim = self.robot.limits
        creep = self.config.follower.min_speed
        self._steer_free = False
        if not follow.rotating:
            self.lidar.set_motion(follow.curvature, follow.v, self.follower.speed_limit)
            if self.lidar.distance_on(follow.curvature) > self.lidar.stop_distance + self.config.clear_ahead:
                self._steer_free = True
                return follow
        est = self.estimate
        base = follow.curvature if not follow.rotating else (1.0 if follow.yaw_rate >= 0 else -1.0)
        candidates: list[float] = []
        if est is not None:
            # aim farther along the path: cuts a corner that is too tight to drive into
            candidates += [self.follower.curvature_towards(est.x, est.y, est.yaw, la) for la in (2.0, 3.0, 4.0, 5.0)]
        grid = np.round(np.arange(-1.0, 1.0001, 0.1), 2)
        candidates += sorted(grid.tolist(), key=lambda k: (abs(k - base), k))
        limit = self.config.follower.max_offset

        def stays_near(kappa: float) -> bool:
            # where the circle takes the robot in 1.5 m, sideways of the path: within max_offset
            # (a way round an obstacle that leaves the path — onto the grass — is no way)
            ell = 1.5
            lateral = follow.cross_track + ell * math.sin(-follow.heading_error) + kappa * ell * ell / 2.0
            return abs(lateral) <= limit or abs(lateral) < abs(follow.cross_track)

        if not follow.rotating:
            for kappa in candidates:
                v = min(follow.v, lim.max_yaw_rate / abs(kappa)) if abs(kappa) > 1e-9 else follow.v
                if (
                    stays_near(kappa)
                    and self.lidar.distance_on(kappa) > self.lidar.stop_distance + self.config.clear_ahead
                ):
                    return dataclasses.replace(follow, v=v, curvature=kappa, yaw_rate=v * kappa, rotating=False)
        self.lidar.set_motion(base, creep, self.follower.speed_limit)
        tight = self.lidar.stop_distance + 0.3
        sign = 1.0 if base >= 0 else -1.0
        for kappa in [*candidates, sign * 1.5, sign * 2.0, -sign * 1.5, -sign * 2.0]:
            v = min(creep, lim.max_yaw_rate / abs(kappa)) if abs(kappa) > 1e-9 else creep
            if stays_near(kappa) and self.lidar.distance_on(kappa) > tight:
                return dataclasses.replace(follow, v=v, curvature=kappa, yaw_rate=v * kappa, rotating=False)
        return follow

    def _arbitrate(self, now: float, follow: FollowCommand) -> Decision:
        assert self.follower is not None
        verdicts = [
            self.touch.verdict(now),
            self.user.verdict(now),
            self.lidar.verdict(
                now,
                curvature=follow.curvature,
                v_ref=self.follower.speed_limit,
                rotating=follow.rotating,
                v=follow.v,
                yaw_rate=follow.yaw_rate,
            ),
            self.checker.verdict(now),
            self.integrity.verdict(now),
            self.inputs.verdict(now),
        ]
        gap = self._gap_verdict(follow)
        if gap is not None:
            verdicts.append(gap)
        self._announce_faults(now)
        est = self.estimate
        if est is not None:
            verdicts.append(
                self.hazards.verdict(
                    est.x,
                    est.y,
                    est.yaw,
                    sigma=_position_sigma(est),
                    curvature=follow.curvature,
                    v=follow.v,
                    rotating=follow.rotating,
                )
            )
        return self.manager.arbitrate(verdicts, follow.v, follow.yaw_rate, rotating=follow.rotating)

    def _guard_memory(self, now: float) -> None:
        """Reset the lidar's echo memory when what carries it can no longer be trusted.

        The memory lives in the odom frame, which the wheels and the IMU carry: a fault of the
        odometry, the IMU, the motor controller, the lidar or the clock, odometry that has gone
        stale (the controller is off: a robot pushed by hand moves unseen), or the wheels and
        the IMU disagreeing (a robot pushed sideways, wheels slipping) may have moved the robot
        under its remembered echoes. Reset, the memory refuses turning on the spot until the
        robot has driven on (:meth:`sgd.drive.echomemory.EchoMemory.reset`): toward stopping.
        """
        events = self.checker.events
        while self._memory_faults_seen < len(events):
            _t, part, reason = events[self._memory_faults_seen]
            self._memory_faults_seen += 1
            if part in ("odometry", "imu", "motor", "lidar", "clock"):
                self.lidar.forget(f"{part}: {reason}")
        if self.lidar.memory is None or self.state != "driving":
            return
        odom = self.inputs.inputs.get("odometry")
        if odom is not None and not odom.fresh(now):
            self.lidar.forget("the odometry is stale")
        if self._disagreement is not None:
            self.lidar.forget(self._disagreement)

    def _announce_faults(self, now: float) -> None:
        """Say each new input fault and each change of the localisation's integrity once."""
        events = self.checker.events
        while self._faults_said < len(events):
            _t, part, reason = events[self._faults_said]
            self._faults_said += 1
            log.warning("input fault: %s: %s", part, reason)
            self.announcer.say(now, f"The {_PART_WORDS.get(part, part)} reports a fault. Stopping.", kind="drive")
        changes = self.integrity.events
        while self._integrity_said < len(changes):
            _t, mode, reason = changes[self._integrity_said]
            self._integrity_said += 1
            if mode == "ok":
                continue
            log.warning("localisation integrity: %s: %s", mode, reason)
            text = "My position is uncertain. Slowing down." if mode == "slow" else "I have lost my position. Stopping."
            self.announcer.say(now, text, kind="drive")

    def _watch_hazards(self, now: float, decision: Decision) -> None:
        """Stop the drive when level 3 has held the robot for ``hazard_wait`` seconds.

        Level 3 holds the robot beside a low barrier while its position is too uncertain to
        pass it; the GPS may get better (the uncertainty shrinks), so it waits first. Such a
        stop is never reported to the map server: the barrier is on the map.
        """
        if not (decision.stopped and decision.active_level == 3):
            # a moment's creep between holds (the uncertainty breathing around the limit) is no way past
            if self._hazard_since is not None and now - self._hazard_last > 3.0:
                self._hazard_since = None
            return
        self._hazard_last = now
        if self._hazard_since is None:
            self._hazard_since = now
            self.announcer.say(now, "A low obstacle is near and my position is uncertain. Waiting.", kind="drive")
            return
        if now - self._hazard_since >= self.config.hazard_wait:
            self.announcer.say(
                now, "I cannot pass the low obstacle safely: my position is too uncertain. Stopping here.", kind="drive"
            )
            self._end("stopped", f"low obstacle: {decision.reason}", now)

    # -- starting ---------------------------------------------------------------------------------

    def _missing(self, est: Estimate | None) -> list[str]:
        missing = []
        if self.battery.volts is None or self.battery.reports < 3:
            missing.append("battery voltage (motor controller)")
        if est is None:
            if self.localizer is None or self.localizer._yaw0 is None:
                missing.append("IMU heading")
            if self.frame is None:
                missing.append("a GPS fix")
        return missing

    def _starting(self, now: float, est: Estimate | None) -> None:
        missing = self._missing(est)
        if missing:
            self.detail = "waiting for: " + ", ".join(missing)
            assert self.started_at is not None
            if now - self.started_at > self.config.start_timeout:
                raise DriveError(f"no data after {self.config.start_timeout:g} s from: {', '.join(missing)}")
            return
        assert est is not None and self.frame is not None
        assert self.started_at is not None
        if (
            self.route is None
            and self.matcher is not None
            and self.localizer is not None
            and self.localizer.map.accepted["scan"] == 0
            and now - self.started_at < self.config.wait_for_match
        ):
            # plan from where the map says the robot stands, not from a multipath fix
            self.detail = "waiting for: the lidar to match the map"
            return
        if self.route is None:
            lat, lon = self.frame.to_latlon(est.x, est.y)
            start = self._start_latlon or (float(lat), float(lon))
            self._take_route(self.routes.route(start, self.dest, profile=self.profile), reason="start")
        assert self.route is not None
        soc = self.battery.start()
        assert soc is not None
        if self.config.check_battery:
            self.trip = check_trip(self.route, self.robot.battery, soc=soc, speed=self._speed_limit())
            if not self.trip.allowed:
                self.announcer.say(now, "The battery is too low for this route. I will not start.", kind="drive")
                self._end("stopped", f"refused: {self.trip.describe()}", now)
                raise BatteryRefusedError(f"battery: {self.trip.describe()}; not starting")
        self.state = "driving"
        self.driving_since = now
        self.detail = "driving"
        length = float(self.route.get("length_m") or 0.0)
        minutes = max(1, round(float(self.route.get("duration_s") or 0.0) / 60.0))
        to = (self.route.get("to") or {}).get("label") or self.dest
        self.announcer.say(
            now,
            f"Route to {to}: {length:.0f} metres, about {minutes} minute{'' if minutes == 1 else 's'}.",
            kind="drive",
        )
        self.announcer.update(now, 0.0, 0.0)

    def _speed_limit(self) -> float:
        speed = float((self.route or {}).get("walking_speed_m_s") or 0.9)
        return min(speed, self.robot.limits.max_speed)

    def _take_route(self, route: dict[str, Any], *, reason: str, offset_m: float = 0.0) -> None:
        if self.frame is None:
            first = route["waypoints"][0]
            self._set_frame(float(first["lat"]), float(first["lon"]), prior=False)
        assert self.frame is not None
        lats = [float(w["lat"]) for w in route["waypoints"]]
        lons = [float(w["lon"]) for w in route["waypoints"]]
        x, y = self.frame.to_xy(lats, lons)
        path = np.column_stack([np.atleast_1d(x), np.atleast_1d(y)])
        self.door = None
        exit_door = (route.get("from") or {}).get("door")
        if exit_door:
            # a route that leaves by a door begins where a robot at the door stands: not on its
            # wall, where a way drawn up to it begins (sgd.drive.doorway.leave_door)
            exit_xy = door_xy(exit_door, self.frame)
            rule = self.config.door
            path = leave_door(
                path,
                door_walls(self._landmarks, self.frame, exit_xy, reach=rule.aim_lead),
                self.robot.geometry,
                clearance=rule.start_clearance,
                search=rule.aim_lead,
            )
        door = (route.get("to") or {}).get("door")
        if door:
            # the door's wall from the map's buildings: the goal moved back from it where the way
            # in front of the door is drawn against it (sgd.drive.doorway)
            goal_xy = door_xy(door, self.frame)
            rule = self.config.door
            walls = door_walls(self._landmarks, self.frame, goal_xy)
            self.door = (goal_xy, walls)
            # a way that runs into the door's wall beside the door: its last metres laid at the door
            around = door_walls(self._landmarks, self.frame, goal_xy, reach=rule.aim_lead + 2.0)
            others = np.asarray([w for w in around if not any(np.allclose(w, v) for v in walls)]).reshape(-1, 4)
            path = aim_at_door(
                path,
                goal_xy,
                walls,
                self.robot.geometry,
                clearance=rule.goal_clearance,
                lead=rule.aim_lead,
                max_angle_deg=rule.aim_max_deg,
                others=others,
            )
            # a door beside the path's end, farther than the footprint's reach: the last metres to it
            path = step_to_door(path, goal_xy, walls, self.robot.geometry, clearance=rule.goal_clearance, others=others)
            path = trim_to_door(path, walls, self.robot.geometry, clearance=rule.goal_clearance)
        # the gaps between mapped posts on the way: through the wide enough ones on their centre line
        # only posts at a gap the planner knows (the route's "gaps"): two bollards beside the way
        # are no gate to steer between
        known = route.get("gaps") or []
        posts = []
        if known:
            gx, gy = self.frame.to_xy([float(k["lat"]) for k in known], [float(k["lon"]) for k in known])
            centres = np.column_stack([np.atleast_1d(gx), np.atleast_1d(gy)])
            for f in self._landmarks:
                if f.kind in POST_RADII and len(f.lat) == 1:
                    fx, fy = self.frame.to_xy([f.lat[0]], [f.lon[0]])
                    near = np.hypot(
                        centres[:, 0] - float(np.atleast_1d(fx)[0]), centres[:, 1] - float(np.atleast_1d(fy)[0])
                    )
                    if float(near.min()) <= MAX_GAP_M / 2.0 + 0.5:
                        posts.append(f)
        self.gaps = []
        if len(posts) >= 2:
            px, py = self.frame.to_xy([f.lat[0] for f in posts], [f.lon[0] for f in posts])
            table = np.column_stack([np.atleast_1d(px), np.atleast_1d(py), [f.radius for f in posts]])
            # a lane runs beside the way's centre line: it may pass just outside the posts
            for gap in gaps_on_path(path, table, beyond=self.config.passage.beside):
                if gap.width >= self._needed:
                    length = self.robot.geometry.length
                    lead = self.config.passage.lead
                    after = lead + length + self.config.follower.lookahead_max
                    path = centre_on_gap(path, gap, lead=lead + length, after=after)
            self.gaps = gaps_on_path(path, table, beyond=self.config.passage.beside)
        self.route = route
        self.routes_taken.append(route)
        lim = self.robot.limits
        self.follower = PathFollower(
            path,
            speed_limit=self._speed_limit(),
            config=self.config.follower,
            max_accel=lim.max_accel,
            max_yaw_rate=lim.max_yaw_rate,
        )
        segments = route.get("segments") or []
        self._route_offsets = np.cumsum([0.0] + [float(s.get("length_m") or 0.0) for s in segments])
        self._route_surfaces = [str(s.get("surface") or "paving_stones") for s in segments]
        self._route_slopes = [float(s.get("slope") or 0.0) for s in segments]
        self._remaining_at = -math.inf
        self.announcer.set_route(route.get("instructions") or [])
        if self.recorder is not None:
            self.recorder.route(self._last_cycle or 0.0, route, reason)

    # -- obstacles --------------------------------------------------------------------------------

    def _watch_blockage(self, now: float, est: Estimate, follow: FollowCommand, decision: Decision) -> None:
        """Report and re-plan around a static obstacle that has held the robot for ``block_time``.

        Held: the lidar layer stops the robot (an object in the way, the way not yet clear for
        long enough, or no room to turn). Static: the spot the nearest object occupies now was
        occupied a second ago too (a wall, a parked car); a pedestrian walking through is
        somewhere else a second later, and the wait starts again — it is waited out.
        """
        # held by what the lidar sees — not by a lidar that sees nothing usable (stale, blind)
        stale = any(v.stale for v in decision.verdicts if v.level == 2)
        held = decision.stopped and decision.active_level == 2 and not stale
        if not held:
            if self._block is not None:
                self._block = None
                self._clouds.clear()
                self.detail = "driving"
            return
        c, s = math.cos(est.yaw), math.sin(est.yaw)
        pts = self.lidar.points(4.0)
        cloud = np.column_stack([est.x + pts[:, 0] * c - pts[:, 1] * s, est.y + pts[:, 0] * s + pts[:, 1] * c])
        ob = self.lidar.obstacle
        if ob is not None:
            spot = (est.x + ob.point[0] * c - ob.point[1] * s, est.y + ob.point[0] * s + ob.point[1] * c)
            distance = ob.distance
        elif len(cloud):
            k = int(np.argmin(np.hypot(pts[:, 0], pts[:, 1])))
            spot, distance = (
                (float(cloud[k, 0]), float(cloud[k, 1])),
                float(np.hypot(*pts[k]) - self.robot.geometry.lidar.x),
            )
        else:
            return
        if not self._clouds or now - self._clouds[-1][0] >= 0.5:
            self._clouds.append((now, cloud))
        while len(self._clouds) > 1 and now - self._clouds[1][0] >= 1.0:
            self._clouds.popleft()  # keep the newest cloud that is at least a second old
        old_t, old = self._clouds[0]
        static = (
            now - old_t >= 1.0
            and len(old) > 0
            and float(np.hypot(old[:, 0] - spot[0], old[:, 1] - spot[1]).min()) <= self.config.dynamic_motion
        )
        if self._block is None:
            self.announcer.say(now, "Obstacle ahead. Waiting.", kind="drive")
            self._block = (now, spot[0], spot[1])
        elif now - old_t >= 1.0 and not static:
            self._block = (now, spot[0], spot[1])  # something moving: wait again from now
        waited = now - self._block[0]
        self.detail = f"waiting: obstacle at {distance:.1f} m for {waited:.0f} s"
        if waited >= self.config.block_time and now >= self._next_replan_try:
            self._replan(now, est, follow, max(distance, 0.0))

    def _replan(self, now: float, est: Estimate, follow: FollowCommand, distance: float) -> None:
        assert self.frame is not None and self.follower is not None and self.route is not None
        if self.replans >= self.config.max_replans:
            self.announcer.say(now, "I cannot find a way around the obstacles. Stopping here.", kind="drive")
            self._end("stopped", f"gave up after {self.replans} re-plans around obstacles", now)
            return
        lat, lon = (float(v) for v in self.frame.to_latlon(est.x, est.y))
        restart = self._restart_point(follow)
        # the next waypoint of the route beyond the obstacle
        beyond = follow.progress + self.robot.geometry.lidar.x + distance + 0.5
        nxt = self.follower.point_at(min(beyond, self.follower.length))
        waypoints = self.route["waypoints"]
        wx, wy = self.frame.to_xy([float(w["lat"]) for w in waypoints], [float(w["lon"]) for w in waypoints])
        along = np.hypot(np.asarray(wx) - nxt[0], np.asarray(wy) - nxt[1])
        nearest = int(np.argmin(along))
        nlat, nlon = float(waypoints[nearest]["lat"]), float(waypoints[nearest]["lon"])
        record: dict[str, Any] = {"position": [lat, lon], "next": [nlat, nlon], "distance_m": round(distance, 2)}
        self.announcer.say(now, "The way is blocked. Looking for another route.", kind="drive")
        try:
            record["answer"] = self.routes.report_obstacle((lat, lon), (nlat, nlon))
        except SgdError as exc:
            record["error"] = str(exc)
            log.warning("obstacle report failed: %s", exc)
        try:
            route = self.routes.route(restart, self.dest, profile=self.profile)
        except SgdError as exc:
            record["replan_error"] = str(exc)
            if self.recorder is not None:
                self.recorder.obstacle(now, record)
            self.announcer.say(now, "There is no other way. Waiting for the way to clear.", kind="drive")
            self._next_replan_try = now + self.config.block_time
            self.replans += 1  # an attempt all the same: the drive gives up after max_replans
            return
        if self.recorder is not None:
            self.recorder.obstacle(now, record)
        self.replans += 1
        self._block = None
        self._clouds.clear()
        self._take_route(route, reason="replan")
        if self.config.check_battery and self.battery.soc is not None:
            trip = check_trip(route, self.robot.battery, soc=self.battery.soc, speed=self._speed_limit())
            if trip.soc_end < trip.reserve - self.config.battery_tolerance:
                self.announcer.say(now, "The new route is too long for the battery. Stopping here.", kind="drive")
                self._end("stopped", f"battery: the new route: {trip.describe()}", now)
                return
        self.announcer.say(now, f"New route: {float(route.get('length_m') or 0.0):.0f} metres.", kind="drive")

    def _restart_point(self, follow: FollowCommand) -> tuple[float, float]:
        """Where a re-planned route starts: a waypoint of the old route a little behind the robot.

        The report blocks the map around the robot, so a route from its exact position would
        start at the nearest node outside the block — which may lie behind a wall or a hedge.
        The old route's last waypoint at least 1.5 m behind is reachable: the robot came that way.
        """
        assert self.frame is not None and self.follower is not None and self.route is not None
        waypoints = self.route["waypoints"]
        wx, wy = self.frame.to_xy([float(w["lat"]) for w in waypoints], [float(w["lon"]) for w in waypoints])
        pts = np.column_stack([np.atleast_1d(wx), np.atleast_1d(wy)])
        # each waypoint's distance along the path (the path goes through them in order)
        s_way = np.array([float(self.follower.cum[int(np.argmin(np.hypot(*(self.follower.path - p).T)))]) for p in pts])
        behind = np.nonzero(s_way <= follow.progress - 1.5)[0]
        if len(behind) == 0:
            est = self.estimate
            assert est is not None
            lat, lon = self.frame.to_latlon(est.x, est.y)
            return float(lat), float(lon)
        w = waypoints[int(behind[-1])]
        return float(w["lat"]), float(w["lon"])

    # -- battery ---------------------------------------------------------------------------------

    def _watch_battery(self, now: float, est: Estimate, follow: FollowCommand, dt: float) -> None:
        b = self.battery
        k = (
            int(np.searchsorted(self._route_offsets, follow.progress, side="right") - 1)
            if len(self._route_surfaces)
            else -1
        )
        surface = self._route_surfaces[k] if 0 <= k < len(self._route_surfaces) else "paving_stones"
        slope = self._route_slopes[k] if 0 <= k < len(self._route_slopes) else 0.0
        metres = max(est.v, 0.0) * dt
        b.add_driven(metres, seconds=dt, surface=surface, climb_m=metres * math.sin(math.radians(slope)))
        if not self.config.check_battery or self.route is None:
            return
        if now - self._remaining_at >= 1.0:
            self._remaining_wh = route_energy_wh(
                self.route, self.robot.battery, speed=self._speed_limit(), from_m=follow.progress
            )
            self._remaining_at = now
            self._soc_end = b.soc_at_end(self._remaining_wh)
        soc_end = self._soc_end
        if soc_end is not None and soc_end < self.robot.battery.reserve - self.config.battery_tolerance:
            self.announcer.say(
                now,
                f"The battery is too low to reach the destination with {100 * self.robot.battery.reserve:.0f} percent left. "
                "Stopping here. Please call for help.",
                kind="drive",
            )
            self._end(
                "stopped",
                f"battery: {100 * (b.soc or 0):.0f} % now, {100 * soc_end:.0f} % predicted at the destination",
                now,
            )

    # -- the end ----------------------------------------------------------------------------------

    def _end(self, state: State, detail: str, now: float) -> None:
        self.state = state
        self.detail = detail
        self.ended_at = now
        self._stop_wheels()
        log.info("drive %s: %s", state, detail)

    @property
    def last_cycle_at(self) -> float | None:
        """Host time of the last control cycle (None before the first)."""
        return self._last_cycle

    def stop(self, now: float, reason: str = "stopped by the operator") -> None:
        """End the drive now (Ctrl-C): the wheels stop."""
        with self._lock:
            if not self.finished:
                self._end("stopped", reason, now)

    def status(self) -> DriveStatus:
        f = self.last_follow
        return DriveStatus(
            state=self.state,
            detail=self.detail,
            progress_m=f.progress if f is not None else 0.0,
            remaining_m=f.remaining if f is not None else (self.follower.length if self.follower else 0.0),
            cross_track_m=f.cross_track if f is not None else 0.0,
            route_length_m=float((self.route or {}).get("length_m") or 0.0),
            soc=self.battery.soc,
            soc_at_end=self._soc_end,
            replans=self.replans,
        )


def on_every(callback: Callable[[Message], None]) -> Callable[[Message], None]:
    """A sink that never lets a callback's exception escape into a driver thread."""

    def sink(msg: Message) -> None:
        try:
            callback(msg)
        except Exception:
            log.exception("drive: a message handler failed")

    return sink

"""The fast runner: the drive on the in-process simulator, as fast as the machine goes.

:func:`run_headless` steps :class:`sgd.sim.Simulator` and the same :class:`~sgd.drive.core.Drive`
that runs on the robot. The GPS readings are turned into the NMEA sentences the receiver
sends (:func:`sgd.sim.devicemode.encode_reading`) and decoded by the driver's codec (fixes merged
per cycle as gpsd does, GST for the RTK receiver's error estimates); the other devices' readings
are handed over as the messages their codecs decode (IMU and laser samples, touch readings,
motor reports, lidar telegrams) — their byte round trip is the devices' own tested business, and
the device mode (``sgd drive --sim``) exercises it. The motor commands go through :class:`SimMotors`, which mirrors
:class:`~sgd.devices.drivers.MotorDriver`: the fresh command is sent at 10 Hz, ``0,0`` when it
is older than the keep-alive timeout, and a stop is sent at once. What differs from the real
device path is only the transport (no ptys, no threads) and the clock (simulated).

The control cycle runs in step with the touch strips' readings (both at 20 Hz), so a reading
that shows a hand let go is acted on at the moment it arrives, as the driver thread does on
the robot.

The result carries a per-cycle :class:`Trace` with the ground truth (for the acceptance
tests: cross-track error, arrival, distance to obstacles, command latency).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from sgd.devices.codec import Codec
from sgd.devices.messages import DeviceEvent, GpsFix, LidarScan, Message, WheelCommand
from sgd.devices.motor import CommandKeeper
from sgd.devices.nmea import NmeaCodec
from sgd.drive.announce import Announcer
from sgd.drive.clock import ManualClock
from sgd.drive.core import Drive, DriveConfig
from sgd.drive.doorway import DoorRule, door_start
from sgd.drive.hazards import LowBarrier
from sgd.drive.routesource import RouteSource
from sgd.drive.scanmatch import MapFeature
from sgd.errors import ParameterError
from sgd.geo import LocalFrame, sample_segments
from sgd.robot.params import Geometry, Robot
from sgd.routing.places import parse_place
from sgd.sim.devicemode import encode_reading
from sgd.sim.faults import FaultInjector
from sgd.sim.scenario import Position, Scenario
from sgd.sim.simulator import GroundTruth, Reading, Simulator, load_world
from sgd.sim.world import World

__all__ = ["Fault", "HeadlessResult", "SimMotors", "Trace", "run_headless"]

log = logging.getLogger(__name__)

#: m/s below which the wheels count as standing still (the motor's lag never reaches 0 exactly)
STILL_SPEED = 0.02


@dataclass(frozen=True, slots=True)
class Fault:
    """A device failure at simulated time ``at``: ``freeze`` (it stops sending) or ``unplug``
    (it stops sending and the link reports it lost)."""

    at: float
    device: Literal["gps", "feather", "touch", "motor", "lidar"]
    kind: Literal["freeze", "unplug"] = "freeze"


class SimMotors:
    """The motor controller's host side on the simulator (see the module docstring)."""

    def __init__(
        self, sim: Simulator, *, timeout_s: float = 1.0, sink: Callable[[Message], None] | None = None
    ) -> None:
        self.sim = sim
        self.keeper = CommandKeeper(timeout_s=timeout_s)
        self.sink = sink
        self.epoch = sim.scenario.start_epoch
        #: Every command written: (simulated time, right, left).
        self.sent: list[tuple[float, int, int]] = []
        self.enabled = True

    def command(self, right: float, left: float) -> WheelCommand:
        return self.keeper.set(right, left, self.sim.time)

    def stop_now(self) -> WheelCommand:
        cmd = self.keeper.set(0, 0, self.sim.time)
        self._send(cmd)
        return cmd

    def tick(self) -> None:
        """The 10 Hz send."""
        self._send(self.keeper.due(self.sim.time))

    def _send(self, cmd: WheelCommand) -> None:
        if not self.enabled:
            return  # the controller is unplugged: nothing reaches it (its own watchdog stops it)
        self.sim.command(cmd.right, cmd.left)
        t = self.sim.time
        self.sent.append((t, cmd.right, cmd.left))
        if self.sink is not None:
            self.sink(WheelCommand(cmd.right, cmd.left, t_host=self.epoch + t))


@dataclass
class Trace:
    """Per control cycle (simulated seconds ``t``): truth (sim frame), estimate, command, safety."""

    t: list[float] = field(default_factory=list)
    true_x: list[float] = field(default_factory=list)
    true_y: list[float] = field(default_factory=list)
    true_yaw: list[float] = field(default_factory=list)
    speed: list[float] = field(default_factory=list)
    est_x: list[float] = field(default_factory=list)  # the drive's map frame
    est_y: list[float] = field(default_factory=list)
    v_cmd: list[float] = field(default_factory=list)
    w_cmd: list[float] = field(default_factory=list)
    wheels: list[tuple[int, int]] = field(default_factory=list)
    level: list[int] = field(default_factory=list)
    route_index: list[int] = field(default_factory=list)
    obstacle_ahead: list[float] = field(default_factory=list)  # the lidar layer's distance (inf: none)
    scripted_distance: list[float] = field(default_factory=list)  # m from the lidar to the nearest scripted obstacle
    scripted_in_way: list[float] = field(default_factory=list)  # m ahead of the lidar to one in the robot's way
    state: list[str] = field(default_factory=list)
    #: m from the robot's footprint to the nearest object or wall (the world's and the scripted
    #: ones), from the robot's first move on (inf before)
    clearance: list[float] = field(default_factory=list)
    #: GPS fixes: (t, error east, error north, quality) of the receiver (the simulator's truth).
    gps_errors: list[tuple[float, float, float, float]] = field(default_factory=list)
    truth: list[GroundTruth] = field(default_factory=list)

    def array(self, name: str) -> NDArray[np.float64]:
        return np.asarray(getattr(self, name), dtype=float)


@dataclass
class HeadlessResult:
    """A finished headless drive."""

    drive: Drive
    trace: Trace
    sim: Simulator
    motors: SimMotors
    wall_time: float
    cycle_times: NDArray[np.float64]  # s of compute per control cycle (wall clock)
    injector: FaultInjector | None = None
    #: s of CPU per control cycle (this thread's: what the cycle costs on a loaded machine)
    cycle_cpu: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))

    @property
    def state(self) -> str:
        return self.drive.state

    @property
    def sim_time(self) -> float:
        return self.sim.time

    def _sim_xy(
        self, lat: Sequence[float] | NDArray[np.float64], lon: Sequence[float] | NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        x, y = self.sim.frame.to_xy(np.asarray(lat, dtype=float), np.asarray(lon, dtype=float))
        return np.atleast_1d(x), np.atleast_1d(y)

    def route_xy(self, index: int = -1) -> NDArray[np.float64]:
        """A route's waypoints in the simulator's frame (n × 2)."""
        route = self.drive.routes_taken[index]
        x, y = self._sim_xy([w["lat"] for w in route["waypoints"]], [w["lon"] for w in route["waypoints"]])
        return np.column_stack([x, y])

    def destination_error(self) -> float:
        """m from the robot's true final position to the last route's destination waypoint."""
        goal = self.route_xy(-1)[-1]
        return float(math.hypot(self.sim.x - goal[0], self.sim.y - goal[1]))

    def door_distance(self) -> float | None:
        """m from the door the last route was sent to (its ``to.door``) to the nearest point of
        the robot's true footprint at the end (0: the door is under the footprint); ``None``
        for a destination without a door (a position, a node). The door is the world's: where
        the map's building is off (map errors), its door is off with it
        (:meth:`sgd.sim.world.World.true_point`)."""
        if not self.drive.routes_taken:
            return None
        door = (self.drive.routes_taken[-1].get("to") or {}).get("door")
        if not door:
            return None
        mx, my = self._sim_xy([float(door["lat"])], [float(door["lon"])])
        x, y = (np.array([v]) for v in self.sim.world.true_point(float(mx[0]), float(my[0])))
        g = self.drive.robot.geometry
        c, s = math.cos(self.sim.yaw), math.sin(self.sim.yaw)
        dx, dy = float(x[0]) - self.sim.x, float(y[0]) - self.sim.y
        u, v = dx * c + dy * s, -dx * s + dy * c
        du = max(-g.rear_overhang - u, u - (g.length - g.rear_overhang), 0.0)
        dv = max(abs(v) - g.width / 2.0, 0.0)
        return float(math.hypot(du, dv))

    def cross_track(self, *, moving_only: bool = True) -> NDArray[np.float64]:
        """The true distance (m) of base_footprint from the route it was following, per cycle."""
        tr = self.trace
        x, y = tr.array("true_x"), tr.array("true_y")
        idx = np.asarray(tr.route_index, dtype=int)
        keep = np.array([s == "driving" for s in tr.state]) & (idx >= 0)
        if moving_only:
            keep &= tr.array("speed") > 0.05
        out = np.full(len(x), np.nan)
        for r in np.unique(idx[keep]):
            sel = keep & (idx == r)
            out[sel] = _distance_to_polyline(np.column_stack([x[sel], y[sel]]), self.route_xy(int(r)))
        return out[keep]

    def fused_errors(self) -> NDArray[np.float64]:
        """m between the estimate and the truth, per cycle while driving."""
        tr = self.trace
        x, y = tr.array("est_x"), tr.array("est_y")
        keep = np.isfinite(x) & np.array([s == "driving" for s in tr.state])
        if not keep.any() or self.drive.frame is None:
            return np.zeros(0)
        lat, lon = self.drive.frame.to_latlon(x[keep], y[keep])
        ex, ey = self._sim_xy(lat, lon)
        return np.hypot(ex - tr.array("true_x")[keep], ey - tr.array("true_y")[keep])

    def gps_errors(self) -> NDArray[np.float64]:
        """m of each GPS fix's own error while driving (the receiver's truth)."""
        tr = self.trace
        if not tr.gps_errors:
            return np.zeros(0)
        t0 = self.drive.driving_since
        t1 = self.drive.ended_at if self.drive.ended_at is not None else math.inf
        epoch = self.sim.scenario.start_epoch
        arr = np.asarray(tr.gps_errors, dtype=float)
        keep = np.isfinite(arr[:, 1])
        if t0 is not None:
            keep &= (arr[:, 0] >= t0 - epoch) & (arr[:, 0] <= t1 - epoch)
        return np.hypot(arr[keep, 1], arr[keep, 2])

    @property
    def min_clearance(self) -> float:
        """m: the smallest distance from the footprint to any object or wall over the drive
        (from the first move on: the start pose is the scenario's)."""
        c = self.trace.array("clearance")
        return float(c.min()) if c.size else math.inf

    @property
    def contact(self) -> bool:
        """Whether the footprint touched anything."""
        return self.min_clearance <= 0.0

    def fault_figures(self) -> list[dict[str, Any]]:
        """Per scenario fault: when it first changed a reading, the time (s) and true distance
        (m) from then until the wheels stood still (``None``: they never did), and the time
        until the drive first commanded ``0,0`` (a part that recovers lets the drive go on) and
        until it first noticed the fault (an input fault or a failed integrity test)."""
        tr = self.trace
        t = tr.array("t")
        speed = np.abs(tr.array("speed"))
        out: list[dict[str, Any]] = []
        for i, f in enumerate(self.sim.scenario.faults):
            at = self.injector.applied.get(i) if self.injector is not None else None
            row: dict[str, Any] = {
                "at": f.at,
                "device": f.device,
                "kind": f.kind,
                "applied_at": at,
                "stopped_after_s": None,
                "moved_after_m": None,
                "zero_command_after_s": None,
                "noticed_after_s": None,
            }
            if at is not None and len(t):
                epoch_at = self.sim.scenario.start_epoch + at  # the drive's clock
                after = t >= at
                still = after & (speed <= STILL_SPEED)
                if still.any():
                    k = int(np.argmax(still))
                    row["stopped_after_s"] = round(float(t[k] - at), 3)
                    sel = after & (t <= t[k])
                    dt = np.diff(np.concatenate([[at], t[sel]]))
                    row["moved_after_m"] = round(float(np.sum(speed[sel] * dt)), 3)
                # the commands of the run (the runner's own last stop at the end is not the drive's)
                end = float(t[-1])
                first_zero = next(
                    (c[0] for c in self.motors.sent if at <= c[0] <= end - 1e-6 and (c[1], c[2]) == (0, 0)), None
                )
                row["zero_command_after_s"] = None if first_zero is None else round(first_zero - at, 3)
                # the drive's first word of it: an input fault, or the integrity test failing
                seen = [e[0] for e in self.drive.checker.events if e[0] >= epoch_at - 1e-6] + [
                    e[0] for e in self.drive.integrity.events if e[1] != "ok" and e[0] >= epoch_at - 1e-6
                ]
                row["noticed_after_s"] = round(min(seen) - epoch_at, 3) if seen else None
            out.append(row)
        return out

    def commands_after(self, t: float) -> list[tuple[float, int, int]]:
        """Commands written to the controller at or after simulated time ``t``."""
        return [c for c in self.motors.sent if c[0] >= t]


def _distance_to_polyline(points: NDArray[np.float64], line: NDArray[np.float64]) -> NDArray[np.float64]:
    if len(line) < 2:
        return np.hypot(points[:, 0] - line[0, 0], points[:, 1] - line[0, 1])
    a = line[:-1]
    d = line[1:] - a
    seg = np.maximum((d * d).sum(axis=1), 1e-12)
    best = np.full(len(points), np.inf)
    # chunks keep the memory of points × segments bounded
    for i in range(0, len(points), 2000):
        p = points[i : i + 2000, None, :]
        t = np.clip(((p - a) * d).sum(axis=2) / seg, 0.0, 1.0)
        foot = a + t[..., None] * d
        best[i : i + 2000] = np.hypot(*(foot - p).transpose(2, 0, 1)).min(axis=1)
    return best


def _scripted_in_way(sim: Simulator, half_width: float) -> float:
    """m from the lidar to the nearest scripted obstacle straight ahead within ``half_width`` of
    the robot's centre line (the truth of "an obstacle in the way"; inf: none)."""
    segs, discs = sim._dynamic(sim.time)
    pts: list[NDArray[np.float64]] = []
    if len(discs):
        ang = np.linspace(0.0, 2 * math.pi, 24, endpoint=False)
        for x, y, r in discs:
            pts.append(np.column_stack([x + r * np.cos(ang), y + r * np.sin(ang)]))
    pts.append(sample_segments(segs, step=0.05))
    p = np.vstack(pts)
    if not len(p):
        return math.inf
    c, s = math.cos(sim.yaw), math.sin(sim.yaw)
    dx, dy = p[:, 0] - sim.x, p[:, 1] - sim.y
    ahead, side = dx * c + dy * s, -dx * s + dy * c
    lx = sim.scenario.lidar.position[0]
    sel = (np.abs(side) <= half_width) & (ahead >= lx)
    return float((ahead[sel] - lx).min()) if sel.any() else math.inf


def _scripted_distance(sim: Simulator, px: float, py: float) -> float:
    """m from (px, py) to the nearest scripted obstacle's outline (the simulator's geometry)."""
    segs, discs = sim._dynamic(sim.time)
    best = math.inf
    if len(discs):
        best = float(np.min(np.hypot(discs[:, 0] - px, discs[:, 1] - py) - discs[:, 2]))
    if len(segs):
        a, b = segs[:, :2], segs[:, 2:]
        d = b - a
        t = np.clip(
            ((px - a[:, 0]) * d[:, 0] + (py - a[:, 1]) * d[:, 1]) / np.maximum((d * d).sum(axis=1), 1e-12), 0, 1
        )
        best = min(best, float(np.min(np.hypot(a[:, 0] + t * d[:, 0] - px, a[:, 1] + t * d[:, 1] - py))))
    return best


def place_scenario(
    scenario: Scenario,
    route: dict[str, Any],
    start: str | None,
    *,
    features: Sequence[MapFeature] = (),
    geometry: Geometry | None = None,
    rule: DoorRule | None = None,
    world: World | None = None,
) -> Scenario:
    """The scenario with the robot standing where the drive starts, facing along the route.

    ``start`` ``lat,lon`` puts it there, anything else on the route's first waypoint — or, for
    a route that leaves by a door whose way begins on the door's wall (``features``: the map's
    buildings, ``geometry``: the robot's footprint, ``rule``: the drive's door rule), in front of
    the door where a robot at it stands (:func:`sgd.drive.doorway.door_start`). In a ``world``
    that is not the map, that is in front of the world's door: the pose moves with the door's
    building (:meth:`sgd.sim.world.World.move_at`), and the drive, which knows the map's door
    only, starts off by that much. A scenario with its own ``start`` keeps it.
    The autopilot is turned off (the drive drives).
    """

    if scenario.start is not None:
        return dataclasses.replace(scenario, autopilot=None)
    place = parse_place(start) if start is not None else None
    wps = route["waypoints"]
    pose = door_start(route, features, geometry, rule=rule) if geometry is not None else None
    if place is not None and place.kind == "latlon":
        lat, lon = float(place.lat or 0.0), float(place.lon or 0.0)
    elif pose is not None:
        lat, lon, heading_deg = _at_the_worlds_door(pose, route, world)
        if scenario.heading is None:
            return dataclasses.replace(scenario, start=Position(lat=lat, lon=lon), heading=heading_deg, autopilot=None)
    else:
        lat, lon = float(wps[0]["lat"]), float(wps[0]["lon"])
    frame = LocalFrame(lat, lon)
    heading = scenario.heading
    if heading is None:
        xs, ys = frame.to_xy([float(w["lat"]) for w in wps], [float(w["lon"]) for w in wps])
        xs, ys = np.atleast_1d(xs), np.atleast_1d(ys)
        far = np.nonzero(np.hypot(xs, ys) > 1.0)[0]
        k = int(far[0]) if len(far) else len(xs) - 1
        heading = (90.0 - math.degrees(math.atan2(ys[k], xs[k]))) % 360.0
    return dataclasses.replace(scenario, start=Position(lat=lat, lon=lon), heading=float(heading), autopilot=None)


def _time_allowed(drive: Drive, *, since: float) -> float:
    """Simulated seconds a headless run allows the drive's current route from ``since``: twice
    its walking time plus a minute."""
    walk = float((drive.route or {}).get("duration_s") or 600.0) if drive.route else 600.0
    return since + 2.0 * walk + 60.0


def _at_the_worlds_door(
    pose: tuple[float, float, float], route: dict[str, Any], world: World | None
) -> tuple[float, float, float]:
    """The door start ``pose`` (lat, lon, compass heading in degrees) moved with the building of
    the route's ``from.door`` in ``world`` (unchanged without a world, a door or a move)."""
    door = (route.get("from") or {}).get("door")
    if world is None or not door:
        return pose
    dx, dy = world.frame.to_xy(float(door["lat"]), float(door["lon"]))
    move = world.move_at(float(dx), float(dy))
    if move is None:
        return pose
    px, py = world.frame.to_xy(pose[0], pose[1])
    mx, my = move.apply(np.atleast_1d(px), np.atleast_1d(py))
    lat, lon = world.frame.to_latlon(mx, my)
    # the compass heading turns clockwise, the building's theta counter-clockwise
    return float(np.atleast_1d(lat)[0]), float(np.atleast_1d(lon)[0]), (pose[2] - math.degrees(move.theta)) % 360.0


def run_headless(
    scenario: Scenario,
    dest: str,
    *,
    routes: RouteSource,
    robot: Robot,
    low_barriers: Sequence[LowBarrier] = (),
    start: str | None = None,
    config: DriveConfig | None = None,
    profile: str | None = None,
    world: World | None = None,
    duration: float | None = None,
    faults: Sequence[Fault] = (),
    recorder: Any = None,
    announcer: Announcer | None = None,
    on_cycle: Callable[[Drive, Simulator], None] | None = None,
    stop_when: Callable[[Drive, Simulator], bool] | None = None,
    place_robot: bool = True,
    keep_truth: bool = False,
    landmarks: list[Any] | None = None,
) -> HeadlessResult:
    """Drive to ``dest`` in the simulator (see the module docstring).

    Parameters
    ----------
    scenario
        The world, the robot's errors, obstacles, the user; without a ``start`` the robot is
        placed at ``start`` (or the route's first waypoint) facing along the route.
    dest, start, profile
        As ``sgd drive --to/--from/--profile``.
    routes
        The map (a :class:`~sgd.drive.routesource.LocalRoutes` or a :class:`~sgd.drive.routesource.ServerRoutes`).
    robot
        The robot (required below the public entry point :func:`sgd.drive.run.run_drive`).
    low_barriers
        The map's barriers lower than the lidar's scan plane (:func:`sgd.drive.run.load_map_hazards`).
    duration
        Simulated seconds at most (default: twice the route's walking time plus a minute, counted
        again from each re-plan with the new route's walking time: a detour round a blocked way
        is driving, not a drive that hangs).
    faults
        Devices failing on the way.
    recorder
        A :class:`sgd.drive.recorder.DriveRecorder` to log everything to.
    on_cycle
        Called after each control cycle (tests inspect the drive there).
    stop_when
        Ends the run early when it returns true (after a cycle; the wheels are stopped).
    landmarks
        What the lidar should see of the map (:func:`sgd.drive.scanmatch.map_features_from_osm`),
        for matching scans; default the route source's.

    Raises
    ------
    SgdError
        What the drive raises (no route, battery refused, no sensor data …), after the wheels stopped.
    """
    cfg = config or DriveConfig()
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise ParameterError(f"duration: must be > 0 s, got {duration}")
    wall0 = time.perf_counter()
    if place_robot:
        # the world first: a robot at a door stands in front of the world's door (place_scenario)
        world = world if world is not None else load_world(scenario)
        first = routes.route(start if start is not None else _start_of(scenario, world), dest, profile=profile)
        features = landmarks if landmarks is not None else (getattr(routes, "landmarks", ()) or ())
        # with no start the drive finds it from GPS
        scenario = place_scenario(
            scenario,
            first,
            start,
            features=features,
            geometry=robot.geometry,
            rule=(config or DriveConfig()).door,
            world=world,
        )
    else:
        scenario = dataclasses.replace(scenario, autopilot=None)
    sim = Simulator(scenario, world=world, autopilot=False)
    epoch = scenario.start_epoch
    drive_box: list[Drive] = []
    # the drive's clock: monotonic = simulated time; the wall clock steps with the clock faults
    clock = ManualClock(epoch)
    injector = FaultInjector(scenario.faults)

    def sink(msg: Message, t: float | None = None) -> None:
        if drive_box:
            drive_box[0].on_message(msg, t)
        if recorder is not None:
            recorder.message(msg, getattr(msg, "t_host", None) or epoch + sim.time)

    motors = SimMotors(sim, timeout_s=robot.limits.command_timeout, sink=sink)
    drive = Drive(
        routes=routes,
        dest=dest,
        motors=motors,
        robot=robot,
        low_barriers=low_barriers,
        start=start,
        profile=profile,
        config=cfg,
        announcer=announcer,
        recorder=recorder,
        clock=clock,
        landmarks=landmarks,
    )
    drive_box.append(drive)
    codecs: dict[str, Codec] = {"gps": NmeaCodec()}

    replan_limits = duration is None
    if duration is None:
        duration = _time_allowed(drive, since=0.0)
    routes_seen = len(drive.routes_taken)
    period = 1.0 / cfg.control_rate
    trace = Trace()
    dead: dict[str, Fault] = {}
    pending_faults = sorted(faults, key=lambda f: f.at)
    cycle_times: list[float] = []
    cycle_cpu: list[float] = []
    k = 0
    t_tick = period
    phase_locked = False
    try:
        while sim.time < duration and not drive.finished:
            if replan_limits and len(drive.routes_taken) != routes_seen:
                routes_seen = len(drive.routes_taken)
                duration = max(duration, _time_allowed(drive, since=sim.time))
            while pending_faults and pending_faults[0].at <= t_tick:
                fault = pending_faults.pop(0)
                dead[fault.device] = fault
                if fault.kind == "unplug":
                    event = DeviceEvent(fault.device, "lost", "unplugged (simulated)", epoch + fault.at)
                    sink(event)
            readings = sim.run_until(t_tick)
            clock.set(t_tick)
            clock.wall_offset = injector.clock_offset(t_tick)
            for device, at in injector.lost_events(t_tick):
                sink(DeviceEvent(device, "lost", "unplugged (simulated fault)", epoch + at + injector.clock_offset(at)))
            gone = "motor" in dead and dead["motor"].kind == "unplug"
            motors.enabled = not gone and not injector.unplugged("motor", t_tick)
            touch_at: float | None = None
            for r in readings:
                device = r.device
                if device == "truth":
                    if keep_truth:
                        trace.truth.append(r.message)  # type: ignore[arg-type]
                    if recorder is not None:
                        recorder.truth(r.message, epoch + r.t)
                    continue
                if device in dead:
                    continue
                original = r.message
                changed, extra = injector.apply(device, r.t, r.message)
                if changed is None:
                    continue
                # the host stamps what it receives with its wall clock (which the clock faults move)
                th = epoch + r.t + injector.clock_offset(r.t) + extra
                arrival = epoch + r.t  # on the drive's monotonic clock
                if changed is not original or th != epoch + r.t:
                    r = Reading(r.device, r.t, dataclasses.replace(changed, t_host=th), r.detail)  # type: ignore[arg-type]
                if device == "gps" and changed is not original and not _nmea_can_carry(r.message):
                    # a fault the NMEA sentences cannot carry (a NaN): as a driver would hand it over
                    if isinstance(r.message, GpsFix):
                        sink(r.message, arrival)
                    continue
                if device == "gps" and r.detail is not None and isinstance(r.message, GpsFix) and r.message.mode >= 2:
                    trace.gps_errors.append(
                        (r.t, r.detail.error_east, r.detail.error_north, float(r.message.status or 0))
                    )
                if device == "lidar":
                    assert isinstance(r.message, LidarScan)
                    if recorder is not None:
                        recorder.raw("lidar", encode_reading(r), th)
                    sink(r.message, arrival)
                    continue
                if isinstance(r.message, WheelCommand):
                    continue
                if recorder is not None:
                    recorder.raw(device, encode_reading(r), th)
                if device in codecs:
                    # the receiver's bytes through the driver's decoder: gpsd-like fixes, GST
                    for msg in codecs[device].feed(encode_reading(r), th):
                        sink(msg, arrival)
                elif not isinstance(r.message, GroundTruth):
                    sink(r.message, arrival)  # the line protocols decode to exactly these messages
                if device == "touch":
                    touch_at = r.t
            c0, u0 = time.perf_counter(), time.thread_time()
            drive.cycle(epoch + t_tick)
            cycle_times.append(time.perf_counter() - c0)
            cycle_cpu.append(time.thread_time() - u0)
            if k % 2 == 0:
                motors.tick()
            _trace(trace, drive, sim)
            if on_cycle is not None:
                on_cycle(drive, sim)
            if stop_when is not None and stop_when(drive, sim):
                break
            k += 1
            if not phase_locked and touch_at is not None:
                # run the cycle in step with the touch readings from now on
                phase_locked = True
                t_tick = touch_at + period * max(1, math.ceil((t_tick - touch_at) / period + 1e-9))
            else:
                t_tick += period
    finally:
        motors.stop_now()
        if recorder is not None:
            recorder.finish(epoch + sim.time)
    return HeadlessResult(
        drive, trace, sim, motors, time.perf_counter() - wall0, np.asarray(cycle_times), injector, np.asarray(cycle_cpu)
    )


def _nmea_can_carry(msg: Any) -> bool:
    """Whether a (faulty) fix can go through the receiver's sentences: finite numbers only
    (a drifting or jumping receiver still sends its GST, claiming centimetres)."""
    if not isinstance(msg, GpsFix):
        return False
    values = [v for v in (msg.lat, msg.lon, msg.hdop, msg.speed_mps) if v is not None]
    return all(math.isfinite(v) for v in values)


def _start_of(scenario: Scenario, world: World | None) -> tuple[float, float]:
    """The scenario's own start as (lat, lon) (when ``start`` is not given to the drive)."""
    if scenario.start is None:
        raise ParameterError("start: give the drive a start (--from) or the scenario a start position")
    sim = Simulator(dataclasses.replace(scenario, autopilot=None), world=world, autopilot=False)
    t = sim.truth()
    return (t.lat, t.lon)


def _trace(trace: Trace, drive: Drive, sim: Simulator) -> None:
    trace.t.append(sim.time)
    trace.true_x.append(sim.x)
    trace.true_y.append(sim.y)
    trace.true_yaw.append(sim.yaw)
    trace.speed.append(sim.speed)
    est = drive.estimate
    trace.est_x.append(est.x if est is not None else math.nan)
    trace.est_y.append(est.y if est is not None else math.nan)
    d = drive.last_decision
    trace.v_cmd.append(d.v if d is not None else 0.0)
    trace.w_cmd.append(d.yaw_rate if d is not None else 0.0)
    trace.level.append(d.active_level if d is not None else 9)
    trace.wheels.append(drive.last_wheels)
    trace.route_index.append(len(drive.routes_taken) - 1)
    ob = drive.lidar.obstacle
    trace.obstacle_ahead.append(ob.distance if ob is not None else math.inf)
    lx, ly = sim.scenario.lidar.position[0], sim.scenario.lidar.position[1]
    c, s = math.cos(sim.yaw), math.sin(sim.yaw)
    trace.scripted_distance.append(
        _scripted_distance(sim, sim.x + lx * c - ly * s, sim.y + lx * s + ly * c) if sim.obstacles else math.inf
    )
    trace.scripted_in_way.append(
        _scripted_in_way(sim, drive.lidar.body_half_width + 0.05) if sim.obstacles else math.inf
    )
    trace.state.append(drive.state)
    # from the first move on: where the robot is put at the start is the scenario's, not the drive's
    x0, y0, _ = sim.start_pose
    moved = math.hypot(sim.x - x0, sim.y - y0) > 0.05 or (trace.clearance and math.isfinite(trace.clearance[-1]))
    trace.clearance.append(_footprint_clearance(sim, drive.robot) if moved else math.inf)


def _footprint_clearance(sim: Simulator, robot: Robot) -> float:
    """m from the robot's footprint (a rectangle around base_footprint) to the nearest wall,
    building, tree, bollard or scripted obstacle (≤ 0: touching)."""
    g = robot.geometry
    front, back, half = g.length - g.rear_overhang, -g.rear_overhang, g.width / 2.0
    reach = 6.0
    w = sim.world
    segs = w.seg[w.seg_index.near(sim.x, sim.y, reach)] if len(w.seg) else np.zeros((0, 4))
    discs = w.disc[w.disc_index.near(sim.x, sim.y, reach)] if len(w.disc) else np.zeros((0, 3))
    dyn_segs, dyn_discs = sim._dynamic(sim.time)
    segs = np.vstack([np.asarray(segs, dtype=float).reshape(-1, 4), dyn_segs])
    discs = np.vstack([np.asarray(discs, dtype=float).reshape(-1, 3), dyn_discs])
    c, s = math.cos(sim.yaw), math.sin(sim.yaw)

    def to_body(px: NDArray[np.float64], py: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        dx, dy = px - sim.x, py - sim.y
        return dx * c + dy * s, -dx * s + dy * c

    def rect_distance(u: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
        du = np.maximum(np.maximum(back - u, u - front), 0.0)
        dv = np.maximum(np.abs(v) - half, 0.0)
        inside = (du == 0) & (dv == 0)
        return np.where(inside, 0.0, np.hypot(du, dv))

    best = math.inf
    if len(discs):
        u, v = to_body(discs[:, 0], discs[:, 1])
        best = min(best, float(np.min(rect_distance(u, v) - discs[:, 2])))
    if len(segs):
        u1, v1 = to_body(segs[:, 0], segs[:, 1])
        u2, v2 = to_body(segs[:, 2], segs[:, 3])
        d = np.minimum(rect_distance(u1, v1), rect_distance(u2, v2))
        # the corners to each segment
        du, dv = u2 - u1, v2 - v1
        seg2 = np.maximum(du * du + dv * dv, 1e-12)
        for cu, cv in ((back, -half), (back, half), (front, -half), (front, half)):
            k = np.clip(((cu - u1) * du + (cv - v1) * dv) / seg2, 0.0, 1.0)
            d = np.minimum(d, np.hypot(u1 + k * du - cu, v1 + k * dv - cv))
        # a segment crossing the rectangle (Liang–Barsky clipping): touching
        t0, t1 = np.zeros(len(u1)), np.ones(len(u1))
        for p_, q_ in ((-du, u1 - back), (du, front - u1), (-dv, v1 + half), (dv, half - v1)):
            with np.errstate(divide="ignore", invalid="ignore"):
                r_ = q_ / p_
            parallel = p_ == 0
            t0 = np.where(~parallel & (p_ < 0), np.maximum(t0, r_), t0)
            t1 = np.where(~parallel & (p_ > 0), np.minimum(t1, r_), t1)
            t1 = np.where(parallel & (q_ < 0), -1.0, t1)
        d = np.where(t0 <= t1, 0.0, d)
        best = min(best, float(d.min()))
    return best

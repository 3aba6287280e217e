"""The safety layers and the subsumption manager (SPEC §9, thesis §8.4).

Ten priority levels, 0 highest. Each level watches its own input and gives a
:class:`Verdict`: stop, or a speed factor (scales speed and turn rate), a speed cap (m/s,
keeping the curvature) and whether turning on the spot is allowed. A level whose input is
stale or whose device is lost says *stop*. The manager applies the verdicts to the path
follower's command (level 9); the highest-priority level that stops or limits is the
*active* one, which the log records with its reason.

=====  ==========================  ===============================================================
level  layer                       rule
=====  ==========================  ===============================================================
0      :class:`TouchLayer`         wheels turn only while both handles are held (S-3). A hand is on
                                   when the mean of the last 4 readings exceeds 2000 (SPEC §9.1)
                                   *and* the latest reading does: letting go stops at the first
                                   reading below the threshold, not after the mean has followed.
1      :class:`UserDistanceLayer`  the prototype's laser rule: smoothed (4·old + new)/5, speed ×
                                   clamp((350 − mm)/400 + 1, 0, 1); stop beyond 750 mm or when the
                                   peak signal is below 1 (nobody there) — the user fell behind.
2      :class:`LidarLayer`         obstacles in the corridor the robot is about to sweep: slow from
                                   ``slow_down_distance`` (10 m, S-5), stop at the safety distance
                                   plus a margin so the robot never gets closer than 1.0 m (S-2),
                                   objects of 50 mm counted by a beam rule (S-4); resume only when
                                   the way has been clear for a while.
3      map hazards                 the map's barriers lower than the lidar's scan plane: keep room,
                                   stop when the position is too uncertain (:mod:`sgd.drive.hazards`).
4      input plausibility      every input checked before use; a faulty part stops
                                   (:mod:`sgd.drive.plausibility`).
5      localisation integrity      a filter that lost the robot slows, then stops
                                   (:mod:`sgd.drive.integrity`).
6      narrow passage              a gap between mapped posts: creep through it; stop in front of one
                                   too narrow for the robot and its user (:mod:`sgd.drive.passage`).
7–8    (reserved)
9      :class:`FollowerLayer`      the path follower, alive only while odometry, IMU and GPS are fresh.
=====  ==========================  ===============================================================

**The beam rule (S-4).** The TiM571 samples every Δφ = 0.3333° = 5.818 mrad. An object of
width w at range r spans w / r radians, so at least ⌊w / (r·Δφ)⌋ beams hit it: for w = 50 mm
that is 0.86 beams at 10 m (hit with probability 0.86 per scan, a single beam when hit), at
least 1 within 8.59 m, 2 within 4.30 m, 4 within 2.15 m, 6 within 1.43 m, 8 within 1.07 m. A cluster of consecutive beams (ranges
within ``cluster_gap``; one beam without an echo — a dropout — does not split it) counts as an
object when it spans at least max(1, ⌊w / (r·Δφ)⌋) beams —
never more than a 50 mm object must produce at its range, so none is missed, while a lone
spurious return closer than 4.3 m (where a real 50 mm object gives two or more) is ignored.
An object must also be seen in two consecutive scans (the distance used is the larger of the
last two), which costs 67 ms at 15 Hz. Both scans are judged on the circle each command drives
(not on the one commanded when they came): a circle the follower bends between two scans is
judged before its first command goes out, and an object the last two scans both saw is
confirmed on it at once, while an echo only one scan holds never brings the distance nearer
than the other scan's sighting (the farther counts), on any circle.

**The corridor.** The lidar's points are expressed along the circle the robot is steering
(the follower's curvature): distance along it and distance from its centre; a point is in
the way when it lies in the band the body sweeps — from the inner wheel track to the circle
of the outer front corner — widened by a margin that grows with speed from ``min_margin``
(5 cm, passing a gate at a creep) to ``corridor_margin`` (12 cm at walking pace). This does not depend on
the localisation (an error of the map position cannot hide an obstacle in front of the
robot), and it bends with the path. Turning on the spot is allowed only while nothing is
within the circle the robot's front corners sweep (plus ``sweep_margin``).

**What left the view.** The lidar at the front does not see the body's sides back to the rear
axle. The layer's :class:`~sgd.drive.echomemory.EchoMemory` keeps the echoes of the last seconds
in the odom frame and sweeps the footprint along the commanded circle (and through a turn on the
spot) against those the latest scan did not see: the speed is capped to stop before the body
comes within the corridor's margin (plus the echo's drift slack) of one, a turn towards one is
refused; after a fault or a pose jump no turn on the spot until the robot has driven on a metre.
What the scan sees now is judged as above (S-2), unchanged.

**The speed near an obstacle.** With d the distance from the lidar along the corridor and
d_stop = safety distance + ``stop_margin``: stop when d ≤ d_stop; below 10 m the speed is
at most v_ref·(c + (1 − c)·(d − d_stop)/(10 − d_stop)) — falling from the walking speed at
10 m to ``creep`` (c = ½ of it) at the stop distance — and at most the speed from which the
robot stops in d − d_stop with the reaction time ``reaction_time`` (control cycle, scan period,
the motors' lag) and deceleration ``limits.max_accel``. Something moving within
``moving_slow`` (4 m) in front holds the robot to the creep speed, and what moves gets
``moving_margin`` more room in the corridor: a pedestrian may step into the way.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sgd.devices.feather import LaserFilter
from sgd.devices.messages import LaserRange, LidarScan, TouchReading
from sgd.devices.touch import THRESHOLD, HandsMonitor
from sgd.drive.doorway import seen_walls, segment_distances
from sgd.drive.echomemory import EchoMemory, EchoMemoryConfig
from sgd.drive.lidarvalues import channel_values
from sgd.errors import ParameterError
from sgd.robot.params import Robot

__all__ = [
    "LEVEL_NAMES",
    "Decision",
    "FollowerLayer",
    "LidarLayer",
    "ObstacleAhead",
    "SafetyConfig",
    "SubsumptionManager",
    "TouchLayer",
    "UserDistanceLayer",
    "Verdict",
    "min_beams",
]

#: The levels and what they watch.
LEVEL_NAMES = {
    0: "touch",
    1: "user distance",
    2: "lidar",
    3: "map hazards",
    4: "input plausibility",
    5: "localisation integrity",
    6: "narrow passage",
    9: "path follower",
}
_INF = math.inf


@dataclass(frozen=True, slots=True)
class SafetyConfig:
    """Timeouts and margins of the safety layers (the distances themselves come from the robot file)."""

    touch_timeout: float = 0.25  # s: 5 readings at 20 Hz
    laser_timeout: float = 0.25  # s: 12 readings at 50 Hz
    lidar_timeout: float = 0.30  # s: 4 scans at 15 Hz
    odom_timeout: float = 0.35  # s: 3 reports at 10 Hz
    imu_timeout: float = 0.25  # s: 25 samples at 100 Hz
    gps_timeout: float = 0.45  # s: 2 fixes at 5 Hz
    stop_margin: float = 0.30  # m beyond the safety distance where the robot stops
    resume_margin: float = 0.30  # m the obstacle must be beyond the stop distance to resume
    resume_clear: float = 1.0  # s the way must stay clear before the robot resumes
    creep: float = 0.50  # of the reference speed: the slowest approach speed before the braking curve
    reaction_time: float = (
        0.47  # s from a scan to the wheels slowing (cycle + scan + motor lag + one scan whose echo dropped out)
    )
    corridor_margin: float = 0.12  # m beyond half the robot's width, at the reference speed
    min_margin: float = 0.05  # m beyond it at a walk's slowest (passing a gate, a bollard)
    sweep_margin: float = 0.10  # m beyond the front corners' circle when turning on the spot
    cluster_gap: float = 0.15  # m of range jump that separates two objects
    moving_margin: float = 1.0  # m more room given to what moves (a pedestrian walks into the way)
    moving_after: float = 0.5  # s: an echo with no echo this long ago within moving_shift is moving
    moving_shift: float = 0.25  # m
    moving_slow: float = 4.0  # m: something moving this close in front holds the robot to the creep speed
    moving_beams: int = 3  # neighbouring beams that must move together to count as something moving
    max_range: float = 25.0  # m, the TiM571's
    #: the echoes beside and behind the body the scan no longer sees (sgd.drive.echomemory);
    #: None: only the current scan is judged (the thesis's rule)
    memory: EchoMemoryConfig | None = field(default_factory=EchoMemoryConfig)

    def __post_init__(self) -> None:
        for f in (
            "moving_slow",
            "moving_after",
            "moving_shift",
            "touch_timeout",
            "laser_timeout",
            "lidar_timeout",
            "odom_timeout",
            "imu_timeout",
            "gps_timeout",
            "resume_clear",
            "reaction_time",
            "cluster_gap",
            "max_range",
        ):
            value = getattr(self, f)
            if not (math.isfinite(value) and value > 0):
                raise ParameterError(f"safety.{f}: must be > 0, got {value}")
        for f in ("stop_margin", "resume_margin", "corridor_margin", "min_margin", "sweep_margin", "moving_margin"):
            value = getattr(self, f)
            if not (math.isfinite(value) and value >= 0):
                raise ParameterError(f"safety.{f}: must be ≥ 0, got {value}")
        if not 0 < self.creep <= 1:
            raise ParameterError(f"safety.creep: must lie in (0, 1], got {self.creep}")


@dataclass(frozen=True, slots=True)
class Verdict:
    """One level's say: ``stop``, or ``factor`` × (speed, turn rate), a ``speed_cap`` (m/s) and
    whether turning on the spot is allowed; ``reason`` for the log."""

    level: int
    name: str
    stop: bool = False
    factor: float = 1.0
    speed_cap: float = _INF
    rotate: bool = True
    stale: bool = False
    reason: str = ""

    def to_dict(self) -> dict[str, object]:
        return {
            "level": self.level,
            "name": self.name,
            "stop": self.stop,
            "factor": round(self.factor, 4),
            "speed_cap": None if not math.isfinite(self.speed_cap) else round(self.speed_cap, 4),
            "rotate": self.rotate,
            "stale": self.stale,
            "reason": self.reason,
        }


def _stale(level: int, name: str, what: str, age: float | None) -> Verdict:
    why = f"{what}: no data" if age is None else f"{what}: stale ({age:.2f} s)"
    return Verdict(level, name, stop=True, factor=0.0, rotate=False, stale=True, reason=why)


class _Watched:
    """Freshness of one input: the time of the last message and whether the device was lost."""

    def __init__(self, timeout: float) -> None:
        self.timeout = timeout
        self.last: float | None = None
        self.lost = False

    def seen(self, t: float) -> None:
        self.last = t if self.last is None else max(self.last, t)
        self.lost = False

    def age(self, now: float) -> float | None:
        return None if self.last is None else now - self.last

    def fresh(self, now: float) -> bool:
        return not self.lost and self.last is not None and now - self.last <= self.timeout


class TouchLayer:
    """Level 0: both hands on the handles (see the module docstring)."""

    level = 0
    name = "touch"

    def __init__(self, config: SafetyConfig | None = None, *, threshold: float = THRESHOLD) -> None:
        self.config = config or SafetyConfig()
        self.monitor = HandsMonitor(threshold=threshold)
        self.threshold = threshold
        self.watch = _Watched(self.config.touch_timeout)
        self.both = False

    def update(self, reading: TouchReading, t: float) -> bool:
        """Take a reading; returns whether both hands are on now."""
        state = self.monitor.update(reading)
        # Letting go counts at once: the moving average lags by up to 3 readings (150 ms).
        latest = reading.right > self.threshold and reading.left > self.threshold
        self.both = state.both and latest
        self.watch.seen(t)
        return self.both

    def verdict(self, now: float) -> Verdict:
        if not self.watch.fresh(now):
            return _stale(0, self.name, "touch strips", self.watch.age(now))
        if not self.both:
            return Verdict(0, self.name, stop=True, factor=0.0, rotate=False, reason="a hand is off a handle")
        return Verdict(0, self.name)


class UserDistanceLayer:
    """Level 1: the distance to the user behind the robot (the prototype's laser rule)."""

    level = 1
    name = "user distance"

    def __init__(self, config: SafetyConfig | None = None) -> None:
        self.config = config or SafetyConfig()
        self.filter = LaserFilter()
        self.watch = _Watched(self.config.laser_timeout)
        self.factor = 0.0

    def update(self, msg: LaserRange, t: float) -> float:
        if msg.range_mm is not None and not math.isfinite(msg.range_mm):
            # a NaN would stay in the smoothed value for ever ("the user fell behind" for good):
            # it is no reading (the layer goes stale if no better one follows)
            return self.factor
        self.factor = self.filter.update(msg)
        if not math.isfinite(self.factor):
            self.factor = 0.0
        self.watch.seen(t)
        return self.factor

    def verdict(self, now: float) -> Verdict:
        if not self.watch.fresh(now):
            return _stale(1, self.name, "user laser", self.watch.age(now))
        if self.factor <= 0.0:
            mm = self.filter.smoothed_mm
            why = "the user fell behind" if mm is not None else "no user seen"
            return Verdict(1, self.name, stop=True, factor=0.0, rotate=False, reason=why)
        if self.factor < 1.0:
            return Verdict(1, self.name, factor=self.factor, reason=f"user at {self.filter.smoothed_mm:.0f} mm")
        return Verdict(1, self.name)


def min_beams(range_m: float, *, width: float, step_rad: float) -> int:
    """Beams an object of ``width`` at ``range_m`` is always hit by: max(1, ⌊w / (r·Δφ)⌋)."""
    if range_m <= 0:
        return 1
    return max(1, math.floor(width / (range_m * step_rad) + 1e-9))


@dataclass(frozen=True, slots=True)
class _Scan:
    """One scan's echoes as the corridor judges them: every beam's range (m, 0 = no echo: a
    dropout inside a cluster), the echoes' beam, range and position in base_footprint, and per
    echo whether it moves, the metres added to its distance (a door's wall) and whether it is a
    known post."""

    t: float
    ranges: NDArray[np.float64]  # every beam's
    # the echoes (0.05 m to the slow-down distance + 4 m)
    beam: NDArray[np.int64]
    r: NDArray[np.float64]
    px: NDArray[np.float64]
    py: NDArray[np.float64]
    # per echo, as found when the scan came (the door and the posts set then)
    moving: NDArray[np.bool_]
    extra: NDArray[np.float64]
    post: NDArray[np.bool_]


@dataclass(frozen=True, slots=True)
class ObstacleAhead:
    """The nearest object in the way: ``distance`` (m from the lidar along the corridor), its
    nearest point (x, y in base_footprint), beams and range, and the time of the scan."""

    distance: float
    point: tuple[float, float]
    beams: int
    range: float
    t: float


class LidarLayer:
    """Level 2: obstacles in the corridor ahead (see the module docstring)."""

    level = 2
    name = "lidar"

    def __init__(self, robot: Robot, config: SafetyConfig | None = None) -> None:
        self.robot = robot
        self.config = config or SafetyConfig()
        g, lim = robot.geometry, robot.limits
        self.mount = (g.lidar.x, g.lidar.y)
        self.body_half_width = g.width / 2.0
        self.front = g.length - g.rear_overhang
        #: m beyond the body the corridor reaches now (``corridor_margin`` at the reference speed,
        #: ``min_margin`` standing; set by each verdict from the speed proposed)
        self.margin = self.config.corridor_margin
        self.sweep_radius = math.hypot(self.front, g.width / 2.0) + self.config.sweep_margin
        self.stop_distance = lim.safety_distance + self.config.stop_margin
        self.slow_distance = lim.slow_down_distance
        self.min_obstacle = lim.min_obstacle
        self.decel = lim.max_accel
        self.watch = _Watched(self.config.lidar_timeout)
        self._geometry: tuple[int, int, int] | None = None
        self._cos = self._sin = np.zeros(0)
        self.step_rad = math.radians(0.3333)
        self._ranges = np.zeros(0)
        self._scan_t = 0.0
        # the last two scans (S-4's two), and the nearest object of each in the corridor of the
        # circle and margin ``_judged_on`` (curvature, margin, scan count)
        self._latest: _Scan | None = None
        self._before: _Scan | None = None
        self._previous: ObstacleAhead | None = None
        self._current: ObstacleAhead | None = None
        self._judged_on: tuple[float, float, int] | None = None
        self._stopped_since: float | None = None
        self._clear_since: float | None = None
        self._curvature = 0.0
        self._sweep = False
        self._path: NDArray[np.float64] | None = None
        self._current_path: ObstacleAhead | None = None
        self._previous_path: ObstacleAhead | None = None
        self._pose = (0.0, 0.0, 0.0)  # odom pose (the drive's) when the next scan comes
        self._clouds: deque[tuple[float, NDArray[np.float64], Any]] = deque()
        self._moving = np.zeros(0, dtype=bool)
        self._echoes: tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]] = (
            np.zeros(0, dtype=np.int64),
            np.zeros(0),
            np.zeros(0),
            np.zeros(0),
        )
        #: The object the last verdict was about (None: the way is clear).
        self.obstacle: ObstacleAhead | None = None
        self.scans = 0
        # the door approach (sgd.drive.doorway): the door's wall in base_footprint, the door,
        # the band and reach that make an echo the wall's, the metres added to such an
        # echo's distance (the stop distance less the door's own) and the search band of the seen
        # wall; None: no approach
        self._door: tuple[NDArray[np.float64], tuple[float, float], float, float, float, float] | None = None
        self._extra = np.zeros(0)
        #: how many echoes of the last scan were judged as the door's wall
        self.door_echoes = 0
        #: the door's walls as the last scan in the door approach showed them (base_footprint)
        self.door_walls_seen: NDArray[np.float64] | None = None
        # a narrow passage's known posts (rows x, y, radius in base_footprint; sgd.map.passages)
        self._posts: NDArray[np.float64] | None = None
        self._post = np.zeros(0, dtype=bool)
        #: how many echoes of the last scan were judged as the known posts of a gap
        self.post_echoes = 0
        #: the echoes that left the field of view (sgd.drive.echomemory); None: not kept
        self.memory = EchoMemory(g, self.config.memory) if self.config.memory is not None else None

    def update(self, scan: LidarScan, t: float) -> None:
        """Take a scan (``DIST1``, mm × scale, 0 = no echo; device 90° = driving direction)."""
        ch = scan.channel("DIST1") or (scan.channels16[0] if scan.channels16 else None)
        if ch is None or not ch.values:
            return
        key = (ch.start_angle, ch.step, len(ch.values))
        if key != self._geometry:
            bearing = np.radians((ch.start_angle + np.arange(len(ch.values)) * ch.step) / 10000.0 - 90.0)
            self._cos, self._sin = np.cos(bearing), np.sin(bearing)
            self.step_rad = math.radians(abs(ch.step) / 10000.0) or self.step_rad
            self._geometry = key
        scale = ch.scale or 1.0
        values = channel_values(ch)
        ranges = (values / scale + ch.offset) / 1000.0
        ranges[(values <= 0) | (ranges > self.config.max_range)] = 0.0
        self.update_ranges(ranges, t)

    def update_ranges(self, ranges: NDArray[np.float64], t: float) -> None:
        """Take a scan as ranges (m, 0 = no echo) on the last scan's beam geometry."""
        if len(ranges) != len(self._cos):
            raise ParameterError(f"lidar: {len(ranges)} ranges for a geometry of {len(self._cos)} beams")
        self._ranges = ranges
        self._scan_t = t
        self.watch.seen(t)
        self.scans += 1
        # the echoes, once per scan: beam index, range, position in base_footprint
        beam = np.nonzero((ranges > 0.05) & (ranges <= self.slow_distance + 4.0))[0]
        rr = ranges[beam]
        self._echoes = (beam, rr, self.mount[0] + rr * self._cos[beam], self.mount[1] + rr * self._sin[beam])
        if self.memory is not None:
            self.memory.remember(t, ranges, self._cos, self._sin)
        self._moving = self._classify(t)
        self._extra = self._door_extra()
        self._post = self._post_echoes()
        self._before, self._latest = (
            self._latest,
            _Scan(t, ranges, *self._echoes, self._moving, self._extra, self._post),
        )
        # The corridor (to stop) is judged for every command on the circle it drives, by the
        # verdict (:meth:`_judge`: not here — the command's circle is not known yet); the path
        # ahead (to slow down early) once per scan.
        self._previous_path, self._current_path = self._current_path, self._on_path()
        self._sweep = self._sweep_clear()

    def set_door(
        self,
        walls: NDArray[np.float64] | None,
        door: tuple[float, float] = (0.0, 0.0),
        *,
        band: float = 0.15,
        reach: float = 2.5,
        front_clearance: float = 0.25,
        search: float = 0.8,
    ) -> None:
        """The door approach (:mod:`sgd.drive.doorway`) for the next scans: echoes within
        ``band`` m of the door's ``walls`` (rows x1, y1, x2, y2 in base_footprint) and within
        ``reach`` m of the ``door`` that do not move stop the robot ``front_clearance`` m from
        its front instead of at the stop distance; ``None`` ends it (every echo as any other). The
        walls are first moved to where the echoes within ``search`` m show them
        (:func:`sgd.drive.doorway.seen_walls`)."""
        if walls is None or len(walls) == 0:
            self._door = None
            return
        own = (self.front - self.mount[0]) + front_clearance
        if not 0.0 < own <= self.stop_distance:
            raise ParameterError(f"door front_clearance: {front_clearance} m is not within the stop distance")
        self._door = (
            np.asarray(walls, dtype=float).reshape(-1, 4),
            door,
            band,
            reach,
            self.stop_distance - own,
            search,
        )

    def set_posts(self, posts: NDArray[np.float64] | None, *, tolerance: float = 0.08) -> None:
        """The known posts of the gap the robot is lined up with (rows x, y, radius in
        base_footprint) for the next scans: an echo within radius + ``tolerance`` of one that
        does not move is judged without the corridor's margin — it stops the robot only when it
        stands in the band the body itself sweeps (at the full stop distance, as anything
        there does). ``None`` ends it."""
        if posts is None or len(posts) == 0:
            self._posts = None
            return
        p = np.asarray(posts, dtype=float).reshape(-1, 3).copy()
        p[:, 2] += tolerance
        self._posts = p

    def _post_echoes(self) -> NDArray[np.bool_]:
        """Per echo of this scan: whether it is one of the known posts."""
        _beam, _r, px, py = self._echoes
        out = np.zeros(len(px), dtype=bool)
        self.post_echoes = 0
        if self._posts is None or len(px) == 0:
            return out
        for x, y, reach in self._posts:
            out |= np.hypot(px - x, py - y) <= reach
        if len(self._moving) == len(px):
            out &= ~self._moving  # what moves is never a post
        self.post_echoes = int(out.sum())
        return out

    def _margins(self, scan: _Scan) -> NDArray[np.float64] | float:
        """The corridor's margin per echo of ``scan``: none for a known post of the gap being passed."""
        n = len(scan.px)
        extra = np.where(scan.moving, self.config.moving_margin, 0.0) if len(scan.moving) == n else 0.0
        margin = self.margin + extra
        if len(scan.post) == n and scan.post.any():
            margin = np.where(scan.post, 0.0, margin)
        return margin

    def _door_extra(self) -> NDArray[np.float64]:
        """Per echo of this scan: metres added to its distance (the door's wall's), else 0."""
        _beam, _r, px, py = self._echoes
        extra = np.zeros(len(px))
        self.door_echoes = 0
        if self._door is None or len(px) == 0:
            return extra
        walls, (dx, dy), band, reach, shift, search = self._door
        near = np.hypot(px - dx, py - dy) <= reach
        if len(self._moving) == len(px):
            near &= ~self._moving  # what moves is never the wall
        idx = np.nonzero(near)[0]
        if idx.size:
            # the wall as the lidar sees it, not as traced (sgd.drive.doorway.seen_walls)
            walls = seen_walls(px[idx], py[idx], walls, search=search)
            self.door_walls_seen = walls
            on = segment_distances(px[idx], py[idx], walls) <= band
            extra[idx[on]] = shift
            self.door_echoes = int(on.sum())
        return extra

    def set_odom_pose(self, x: float, y: float, yaw: float, t: float | None = None) -> None:
        """The robot's pose in the (continuous) odom frame at time ``t``: to tell moving objects
        from standing ones, and to carry the echo memory (without ``t``: not carried)."""
        self._pose = (x, y, yaw)
        if self.memory is not None and t is not None:
            self.memory.observe_pose(t, x, y, yaw)

    def forget(self, reason: str) -> None:
        """Reset the echo memory (a fault of the lidar, the odometry or the IMU; a robot pushed):
        its echoes may be misplaced, and until the robot has driven on a little it may not turn
        on the spot (:meth:`sgd.drive.echomemory.EchoMemory.reset`)."""
        if self.memory is not None:
            self.memory.reset(reason)

    def _memory_block(self, curvature: float, v: float) -> float:
        """m base_footprint may go along the circle before the body comes too near a remembered
        echo (inf: none within the robot's stopping distance from ``v``, at most the stop distance)."""
        if self.memory is None:
            return _INF
        tr = self.config.reaction_time
        horizon = min(self.stop_distance, v * tr + v * v / (2.0 * self.decel) + 0.3)
        return self.memory.block_distance(curvature, horizon=horizon, margin=self.margin)

    def rotation_free(self, yaw_rate: float = 0.0) -> bool:
        """Whether turning on the spot towards ``yaw_rate``'s sign (0: either way) is allowed:
        the last scan left the front's turning circle free, and no remembered echo is in the
        way of the footprint (nor is the blind wedge unknown)."""
        if not self._sweep:
            return False
        return self.memory is None or not self.memory.rotation_blocked(yaw_rate, margin=self.config.sweep_margin)

    def _classify(self, t: float) -> NDArray[np.bool_]:
        """Which echoes move: nothing stood within ``moving_shift`` of them ``moving_after`` s ago.

        The scans are compared in the odom frame, which is continuous: the robot's own motion
        cancels out. A wall or a parked car is where it was; a pedestrian is not.
        """
        from scipy.spatial import cKDTree

        _beam, r, px, py = self._echoes
        near = r <= self.config.moving_slow + 2.0  # what moves farther away does not matter yet
        x, y, yaw = self._pose
        c, s = math.cos(yaw), math.sin(yaw)
        cloud = np.column_stack([x + px[near] * c - py[near] * s, y + px[near] * s + py[near] * c])
        cfg = self.config
        while len(self._clouds) > 1 and t - self._clouds[1][0] >= cfg.moving_after:
            self._clouds.popleft()  # keep the newest cloud that is old enough
        moving = np.zeros(len(r), dtype=bool)
        if self._clouds and t - self._clouds[0][0] >= cfg.moving_after and len(self._clouds[0][1]) and len(cloud):
            t0, old, tree = self._clouds[0]
            if tree is None:  # built once: a cloud is the reference for several scans
                tree = cKDTree(old)
                self._clouds[0] = (t0, old, tree)
            gap, _ = tree.query(cloud, distance_upper_bound=cfg.moving_shift)
            moving[np.nonzero(near)[0]] = ~np.isfinite(gap)
            moving = _in_runs(moving, _beam, cfg.moving_beams)
        if not self._clouds or t - self._clouds[-1][0] >= 0.2:
            self._clouds.append((t, cloud, None))
        return moving

    def moving_near(self, distance: float) -> bool:
        """Whether something moving is within ``distance`` m of the lidar, in front of the robot."""
        _beam, r, px, _py = self._echoes
        return bool(np.any(self._moving & (r <= distance) & (px >= 0.0)))

    # -- the corridor -----------------------------------------------------------------------------

    def _judge(self, curvature: float) -> None:
        """The nearest object of each of the last two scans in the corridor of the circle with
        ``curvature`` at the margin now; done again whenever the circle, the margin or the scan
        changed since the last judgement.

        **S-4's two scans, and a circle bent between two scans.** An object counts when the last
        two scans *both* show it in the corridor of the circle commanded *now* (:func:`_twice`):
        both scans are judged on that circle, whichever circle was commanded when each came. An
        object the two scans both saw is therefore confirmed at once when the follower bends its
        circle onto it between two scans (judging the scan before on the circle of its own time
        would have kept the new circle unconfirmed until the next scan, 67 ms later, and two
        more cycles would have gone out on it); a spurious echo that only one scan holds never
        brings the distance nearer than what the other scan saw on that circle, on whatever
        circle: the farther of the two sightings counts. Neither scan is moved by the robot's
        motion between them (one scan period: a few cm, a few degrees), as before.
        """
        key = (curvature, self.margin, self.scans)
        if key == self._judged_on:
            return
        self._judged_on = key
        latest, before = self._latest, self._before
        self._current = self._nearest(curvature) if latest is not None else None
        self._previous = self._nearest(curvature, before) if before is not None else None

    def _nearest(self, curvature: float, scan: _Scan | None = None) -> ObstacleAhead | None:
        """The nearest object in the corridor of the circle with ``curvature`` (1/m) in ``scan``
        (default: the latest)."""
        scan = scan if scan is not None else self._latest
        if scan is None or scan.beam.size == 0:
            return None
        px, py = scan.px, scan.py
        # what moves gets more room: it may walk into the way before the robot is past
        margin = self._margins(scan)
        half = self.body_half_width + margin
        if abs(curvature) < 1e-4:
            along = px
            inside = (np.abs(py) <= half) & (along >= 0.0)
        else:
            radius = 1.0 / curvature
            r_abs = abs(radius)
            # distance from the circle's centre (0, R), and the angle swept from the robot
            dy = py - radius
            rho = np.hypot(px, dy)
            theta = np.arctan2(px, -dy * math.copysign(1.0, radius))
            along = r_abs * theta
            # the band the body sweeps: the inner side's wheel track, the outer front corner's circle
            inner = r_abs - half
            outer = math.hypot(r_abs + self.body_half_width, self.front) + margin
            inside = (rho >= inner) & (rho <= outer) & (theta >= 0.0) & (theta <= math.pi)
        distance = along - self.mount[0]
        if len(scan.extra) == len(distance):
            distance = distance + scan.extra
        return self._objects(scan, np.nonzero(inside & (distance <= self.slow_distance + 2.0))[0], distance)

    def _objects(self, scan: _Scan, sel: NDArray[np.int64], distance: NDArray[np.float64]) -> ObstacleAhead | None:
        """The nearest object among the echoes ``sel`` of ``scan`` (``distance`` per echo) that passes the beam rule."""
        if sel.size == 0:
            return None
        beam, r, px, py, ranges = scan.beam, scan.r, scan.px, scan.py, scan.ranges
        idx = beam[sel]
        # clusters: runs of consecutive beams whose ranges do not jump; a single beam without an
        # echo inside a run (a dropout) does not split it — the object spans it all the same
        gap = np.diff(idx)
        bridged = np.zeros(len(gap), dtype=bool)
        if len(gap):
            between = np.clip(idx[:-1] + 1, 0, max(len(ranges) - 1, 0))
            no_echo = ranges[between] <= 0.05 if len(ranges) else np.zeros(len(gap), dtype=bool)
            bridged = (gap == 2) & no_echo
        breaks = np.nonzero(((gap > 1) & ~bridged) | (np.abs(np.diff(r[sel])) > self.config.cluster_gap))[0] + 1
        best: ObstacleAhead | None = None
        for run in np.split(sel, breaks):
            rmin = float(r[run].min())
            span = int(beam[run[-1]] - beam[run[0]]) + 1
            if span < min_beams(rmin, width=self.min_obstacle, step_rad=self.step_rad):
                continue
            j = int(run[np.argmin(distance[run])])
            d = float(distance[j])
            if best is None or d < best.distance:
                best = ObstacleAhead(d, (float(px[j]), float(py[j])), span, rmin, scan.t)
        return best

    def _on_path(self) -> ObstacleAhead | None:
        """The nearest object on the path ahead (the follower's, in base_footprint) in this scan."""
        path, scan = self._path, self._latest
        if path is None or len(path) < 2 or scan is None or scan.beam.size == 0:
            return None
        px, py = scan.px, scan.py
        # only echoes near the path's box can be near the path
        reach = self.body_half_width + self.margin + self.config.moving_margin
        lo, hi = path.min(axis=0) - reach, path.max(axis=0) + reach
        box = np.nonzero((px >= lo[0]) & (px <= hi[0]) & (py >= lo[1]) & (py <= hi[1]))[0]
        if box.size == 0:
            return None
        a = path[:-1]
        seg = np.diff(path, axis=0)
        legs = np.hypot(seg[:, 0], seg[:, 1])
        d = seg / np.maximum(legs, 1e-9)[:, None]
        cum = np.concatenate([[0.0], np.cumsum(legs)])
        pts = np.column_stack([px[box], py[box]])
        rel = pts[:, None, :] - a[None, :, :]
        t = np.minimum(np.maximum(np.einsum("psk,sk->ps", rel, d), 0.0), legs[None, :])
        gap = np.hypot(*(rel - t[..., None] * d[None, :, :]).transpose(2, 0, 1))
        j = np.argmin(gap, axis=1)
        rows = np.arange(len(pts))
        along = cum[j] + t[rows, j]
        # along the path from where the lidar is on it
        rel0 = np.array(self.mount) - a
        t0 = np.minimum(np.maximum((rel0 * d).sum(axis=1), 0.0), legs)
        k0 = int(np.argmin(np.hypot(*(rel0 - t0[:, None] * d).T)))
        distance = along - (cum[k0] + t0[k0])
        if len(scan.extra) == len(px):
            distance = distance + scan.extra[box]
        margin = self._margins(scan)
        margin_box = margin[box] if isinstance(margin, np.ndarray) else margin
        inside = (
            (gap[rows, j] <= self.body_half_width + margin_box)
            & (distance >= 0.0)
            & (distance <= self.slow_distance + 2.0)
        )
        full = np.full(len(px), np.inf)
        full[box] = distance
        return self._objects(scan, box[inside], full)

    def distance_on(self, curvature: float) -> float:
        """m from the lidar to the nearest object on the circle of ``curvature`` in the last scan (inf: none)."""
        found = self._nearest(curvature)
        seen = found.distance if found is not None else _INF
        if self.memory is None:
            return seen
        # a remembered echo that the footprint would come too near within the stop distance:
        # the circle is not free (any such distance is below the stop distance)
        return min(seen, self.memory.block_distance(curvature, horizon=self.stop_distance, margin=self.margin))

    def points(self, max_range: float = 6.0) -> NDArray[np.float64]:
        """The last scan's echoes within ``max_range`` as (x, y) in base_footprint (m)."""
        r = self._ranges
        valid = (r > 0.05) & (r <= max_range)
        return np.column_stack(
            [self.mount[0] + r[valid] * self._cos[valid], self.mount[1] + r[valid] * self._sin[valid]]
        )

    def _sweep_clear(self) -> bool:
        r = self._ranges
        valid = r > 0.05
        if not valid.any():
            return True
        px = self.mount[0] + r[valid] * self._cos[valid]
        py = self.mount[1] + r[valid] * self._sin[valid]
        return bool((np.hypot(px, py) > self.sweep_radius).all())

    def speed_cap(self, distance: float, v_ref: float) -> float:
        """The speed allowed with an object ``distance`` m ahead (see the module docstring)."""
        cfg = self.config
        avail = distance - self.stop_distance
        if avail <= 0:
            return 0.0
        if distance >= self.slow_distance:
            return _INF
        share = min(1.0, avail / (self.slow_distance - self.stop_distance))
        ramp = v_ref * (cfg.creep + (1.0 - cfg.creep) * share)
        a, tr = self.decel, cfg.reaction_time
        brake = a * (-tr + math.sqrt(tr * tr + 2.0 * avail / a))
        return min(ramp, brake)

    def set_path(self, path: NDArray[np.float64] | None) -> None:
        """The path ahead as the follower will drive it, in base_footprint (n × 2, m), for slowing
        down early: the circle steered now says little about where the robot will be in 10 m."""
        self._path = path

    def set_motion(self, curvature: float, v: float, v_ref: float) -> None:
        """The circle and speed the robot is about to drive: the corridor the next scans are judged in."""
        self._curvature = curvature
        cfg = self.config
        share = min(max(v / v_ref, 0.0), 1.0) if v_ref > 0 else 1.0
        self.margin = cfg.min_margin + (cfg.corridor_margin - cfg.min_margin) * share

    def verdict(
        self,
        now: float,
        *,
        curvature: float = 0.0,
        v_ref: float = 1.0,
        rotating: bool = False,
        v: float | None = None,
        yaw_rate: float = 0.0,
    ) -> Verdict:
        if not self.watch.fresh(now):
            self.obstacle = None
            # what was remembered can no longer be carved or refreshed: forgotten, and no turn
            # on the spot until the scans have refilled the body's sides
            self.forget("the lidar is stale")
            return _stale(2, self.name, "lidar", self.watch.age(now))
        self.set_motion(0.0 if rotating else curvature, v_ref if v is None else v, v_ref)
        # the last two scans judged on the circle this command drives, not on the one commanded
        # when they came: a circle bent between two scans is judged before it goes out
        self._judge(self._curvature)
        # the memory's sweep of a turn only for a turn (the flag does not matter to a forward command)
        rotate = self.rotation_free(yaw_rate) if rotating else self._sweep
        seen = _twice(self._current, self._previous)
        ahead = _twice(self._current_path, self._previous_path)
        self.obstacle = seen if seen is not None else ahead
        d = seen.distance if seen is not None else _INF
        d_slow = min(d, ahead.distance if ahead is not None else _INF)
        if rotating:
            # on the spot only the swept circle matters
            why = ""
            if not rotate:
                why = "something within the turning circle"
                if self._sweep and self.memory is not None:
                    why = (
                        f"the body's sides are unknown ({self.memory.reset_reason})"
                        if self.memory.unsure
                        else "a remembered echo beside the body is in the way of the turn"
                    )
            return Verdict(2, self.name, rotate=rotate, reason=why)
        # what left the field of view: the footprint swept along the circle against the memory
        v_now = v_ref if v is None else v
        behind = self._memory_block(curvature, v_now) if v_now > 0 else _INF
        if d <= self.stop_distance:
            self._stopped_since = now if self._stopped_since is None else self._stopped_since
            self._clear_since = None
            return Verdict(2, self.name, stop=True, factor=0.0, rotate=rotate, reason=f"obstacle at {d:.2f} m")
        if self._stopped_since is not None:
            # stopped for an obstacle: resume only when it has been clear for a while
            if d > self.stop_distance + self.config.resume_margin:
                self._clear_since = now if self._clear_since is None else self._clear_since
                if now - self._clear_since >= self.config.resume_clear:
                    self._stopped_since = self._clear_since = None
            else:
                self._clear_since = None
            if self._stopped_since is not None:
                return Verdict(
                    2,
                    self.name,
                    stop=True,
                    factor=0.0,
                    rotate=rotate,
                    reason=f"waiting for the way to clear ({d:.2f} m)",
                )
        if behind <= (self.memory.config.step if self.memory is not None else 0.0):
            return Verdict(
                2,
                self.name,
                stop=True,
                factor=0.0,
                rotate=rotate,
                reason="a remembered echo beside the body (out of the lidar's view) is in the way",
            )
        # slowing: for what is on the circle or on the path; stopping (above) only for the circle
        cap = self.speed_cap(d_slow, v_ref) if d_slow > self.stop_distance else self.speed_cap(d, v_ref)
        why = f"obstacle at {min(d, d_slow):.2f} m"
        if math.isfinite(behind):
            # stop before the footprint reaches it: the braking curve with its reaction time
            a, tr = self.decel, self.config.reaction_time
            cap_behind = a * (-tr + math.sqrt(tr * tr + 2.0 * behind / a))
            if cap_behind < cap:
                cap, why = cap_behind, f"a remembered echo beside the body: {behind:.2f} m to go"
        if self.moving_near(self.config.moving_slow):
            # someone walking close by may step into the way: slow enough to stop in time
            slow = self.config.creep * v_ref
            if slow < cap:
                return Verdict(2, self.name, speed_cap=slow, rotate=rotate, reason="someone moving close by")
        if math.isfinite(cap):
            return Verdict(2, self.name, speed_cap=cap, rotate=rotate, reason=why)
        return Verdict(2, self.name, rotate=rotate)

    @property
    def rotation_clear(self) -> bool:
        """Whether turning on the spot either way is allowed (:meth:`rotation_free`)."""
        return self.rotation_free(0.0)

    @property
    def blocked(self) -> bool:
        """Whether the layer holds the robot for an obstacle now."""
        return self._stopped_since is not None


def _in_runs(flags: NDArray[np.bool_], beam: NDArray[np.int64], n: int) -> NDArray[np.bool_]:
    """``flags`` kept only where ``n`` or more neighbouring beams are flagged: one spurious echo
    (dust, a raindrop: no echo there half a second ago) is not someone walking — a person
    spans dozens of beams at the ranges that matter."""
    if n <= 1 or not flags.any():
        return flags
    idx = np.nonzero(flags)[0]
    b = beam[idx]
    breaks = np.nonzero(np.diff(b) > 2)[0] + 1
    out = np.zeros_like(flags)
    for run in np.split(idx, breaks):
        if len(run) >= n:
            out[run] = True
    return out


def _twice(current: ObstacleAhead | None, previous: ObstacleAhead | None) -> ObstacleAhead | None:
    """An object seen in two consecutive scans (the farther sighting counts), else None."""
    if current is None or previous is None:
        return None
    return current if current.distance >= previous.distance else replace(previous, t=current.t)


class FollowerLayer:
    """Level 9's inputs: the path follower drives only while odometry, IMU and GPS are fresh."""

    level = 9
    name = "path follower"

    def __init__(self, config: SafetyConfig | None = None, *, gps: bool = True) -> None:
        cfg = config or SafetyConfig()
        self.inputs = {"odometry": _Watched(cfg.odom_timeout), "imu": _Watched(cfg.imu_timeout)}
        if gps:
            self.inputs["gps"] = _Watched(cfg.gps_timeout)
        self.reason = ""

    def seen(self, what: str, t: float) -> None:
        if what in self.inputs:
            self.inputs[what].seen(t)

    def lost(self, what: str) -> None:
        if what in self.inputs:
            self.inputs[what].lost = True

    def verdict(self, now: float) -> Verdict:
        for what, watch in self.inputs.items():
            if not watch.fresh(now):
                if watch.lost:
                    return Verdict(
                        9, self.name, stop=True, factor=0.0, rotate=False, stale=True, reason=f"{what}: device lost"
                    )
                return _stale(9, self.name, what, watch.age(now))
        if self.reason:
            return Verdict(9, self.name, stop=True, factor=0.0, rotate=False, reason=self.reason)
        return Verdict(9, self.name)


@dataclass(frozen=True, slots=True)
class Decision:
    """The manager's output: the command to send, the deciding level, and every level's verdict."""

    v: float
    yaw_rate: float
    active_level: int
    reason: str
    verdicts: tuple[Verdict, ...] = field(default=())

    @property
    def stopped(self) -> bool:
        return self.v == 0.0 and self.yaw_rate == 0.0

    def to_dict(self) -> dict[str, object]:
        return {
            "v": self.v,
            "yaw_rate": self.yaw_rate,
            "active_level": self.active_level,
            "active": LEVEL_NAMES.get(self.active_level, f"level {self.active_level}"),
            "reason": self.reason,
            "levels": [v.to_dict() for v in self.verdicts],
        }


class SubsumptionManager:
    """Applies the verdicts of the levels, in priority order, to the follower's command."""

    LEVELS = 10

    def arbitrate(self, verdicts: Iterable[Verdict], v: float, yaw_rate: float, *, rotating: bool) -> Decision:
        """The command after all verdicts (see the module docstring); ``v``, ``yaw_rate`` from level 9."""
        ordered = tuple(sorted(verdicts, key=lambda x: x.level))
        for verdict in ordered:
            if not 0 <= verdict.level < self.LEVELS:
                raise ParameterError(f"verdict level {verdict.level}: must lie in 0…{self.LEVELS - 1}")
        if not (math.isfinite(v) and math.isfinite(yaw_rate)):
            return Decision(0.0, 0.0, 9, "non-finite command from the follower", ordered)
        for verdict in ordered:
            # a level whose limit is not a number has lost its input: that is a stop, never "no limit"
            if math.isnan(verdict.speed_cap) or not (math.isfinite(verdict.factor) and verdict.factor >= 0.0):
                why = verdict.reason or "its limit is not a number"
                return Decision(0.0, 0.0, verdict.level, f"{verdict.name}: {why} (non-finite limit)", ordered)
        for verdict in ordered:
            if verdict.stop:
                return Decision(0.0, 0.0, verdict.level, verdict.reason, ordered)
        out_v, out_w = v, yaw_rate
        active, reason = 9, ""
        for verdict in ordered:
            # a level that forbids the motion outright outranks one that only slows it
            if (rotating and not verdict.rotate) or (v > 0 and verdict.speed_cap <= 0.0):
                return Decision(0.0, 0.0, verdict.level, verdict.reason, ordered)
        for verdict in ordered:
            before = (out_v, out_w)
            if verdict.factor < 1.0:
                out_v *= verdict.factor
                out_w *= verdict.factor
            if out_v > verdict.speed_cap:
                scale = verdict.speed_cap / out_v if out_v > 0 else 0.0
                out_v, out_w = verdict.speed_cap, out_w * scale
            if (out_v, out_w) != before and active == 9:
                active, reason = verdict.level, verdict.reason
        return Decision(out_v, out_w, active, reason, ordered)

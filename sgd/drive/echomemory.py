"""A short memory of the lidar's echoes beside and behind the body (what the scan no longer sees).

The TiM571 sits at the robot's front and sees 270°: the 90° wedge behind it — the body's sides
from the lidar back to the rear axle, and the corners that swing out when the robot turns on the
spot — is blind. A bollard that passed the front is invisible once it stands beside the body.
:class:`EchoMemory` keeps the echoes of the last seconds near the robot in the *odom* frame
(continuous, REP 105: the robot's own motion cancels out) and sweeps the robot's footprint
along the commanded motion against those of them that no current scan covers, so that the
lidar layer (level 2, :class:`sgd.drive.safety.LidarLayer`) stops or slows the robot before
the body reaches one.

What it keeps, and for how long:

- each scan's echoes within ``reach`` of base_footprint that the scan before saw too (within
  ``confirm``: a lone spurious return is not kept — S-4's two scans), one per ``cell`` (the
  newest), at most ``max_points`` (the oldest go first);
- an echo is forgotten after ``max_age`` seconds or ``max_travel`` metres of odometry since it was
  last seen (the odometry's drift grows with both), and at once where a current scan covers its
  place: its beam and the two beside it reach at least as far, or have no echo at all (nothing
  within the lidar's range) — the place is empty now or the echo is there again, and then the
  current scan judges it by S-2 (*replaced*, never duplicated). Only a nearer echo on one of
  those beams (something in front of it) leaves it remembered;
- only what the latest scan did not see is judged (what it sees is level 2's S-2 business).

How it fails toward stopping:

- **drift**: each remembered echo gets a slack that grows with the metres driven and the angle
  turned since it was seen (``drift_per_m``, ``drift_per_rad`` × its distance), on top of
  ``slack``: the footprint must keep the margin *plus* the slack from it;
- **already close**: an echo within the margin of the body now (a bollard 4 cm beside it) blocks
  any motion that brings the body nearer still; motion that keeps or opens the gap is free (else
  the robot could never leave such a place);
- **a pose jump** (the odom pose moves faster than ``jump_speed`` / ``jump_yaw_rate``), a
  :meth:`reset` by the drive (a lidar, odometry or IMU fault, a lidar gone stale, the wheels and
  the IMU disagreeing — a robot pushed sideways), or an echo near the body forgotten by age: the
  memory cannot say what stands beside the body, so turning on the spot (the rear corners swing
  out into the blind wedge) is refused until the robot has driven ``refill`` metres forward —
  every place beside the body then passed through the scan first. Driving on is allowed: the
  corridor of the current scan still judges it;
- **bad input** is refused and resets the memory the same way: a pose or a scan time that is not
  a finite number, a pose going back in time or not updated for ``max_gap`` seconds (a clock
  step either way, a stalled drive), poses going on without a scan for ``max_gap`` (a silent
  lidar: nothing can be carved or refreshed), a scan stamped more than ``scan_offset`` from the
  last pose (a telegram stamped in the future) or before the scan taken last, and a scan with a
  range that is not a finite number ≥ 0 (the scan is not a measurement; a NaN beam would have
  counted as "nothing within range" and carved away what was remembered on it). A range
  below the minimum (something on the window) is no "no echo" either: it covers no place
  beyond it.

The memory is not a map: it never outlives ``max_age``, and it says nothing about what was beside
the robot before its first scan (at the start the user places the robot; see docs/fail-safe.md).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from sgd.errors import ParameterError
from sgd.robot.params import Geometry

__all__ = ["EchoMemory", "EchoMemoryConfig", "footprint_signed_distance"]

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class EchoMemoryConfig:
    """Bounds and margins of the echo memory (see the module docstring).

    Parameters
    ----------
    max_age
        s an echo is remembered after it was last seen.
    max_travel
        m of odometry (path length) after which an echo is forgotten (the drift bound).
    reach
        m from base_footprint within which echoes are kept (farther ones cannot touch the body
        within the motion judged).
    cell
        m: one echo per square cell of this size (the newest).
    max_points
        Echoes at most (the oldest are dropped beyond it).
    slack
        m every remembered echo's place is uncertain by (range noise, the scan's timing).
    drift_per_m, drift_per_rad
        Odometry drift: m of position per m driven, rad of heading per rad turned since the echo
        was seen (the heading error moves an echo by its distance × the angle).
    carve_tolerance
        m: a current echo this much nearer than a remembered one on its beam still covers its place.
    confirm
        m: an echo is remembered only when the scan before had one this near it (in the odom frame).
    rotation_angle
        rad of a turn on the spot that are swept (in the commanded direction).
    refill
        m the robot must drive forward after a reset before it may turn on the spot again.
    jump_speed, jump_yaw_rate
        m/s and rad/s: a change of the odom pose faster than this is a jump (the memory is reset).
    step
        m between the footprint's poses along a swept motion (at the footprint's farthest corner
        for a turn on the spot).
    max_gap
        s: poses further apart than this, or poses without a scan for this long, reset the
        memory (a clock step, a stalled drive, a silent lidar).
    scan_offset
        s a scan may be stamped from the last odom pose (either way); farther, it is refused and
        the memory reset (a telegram stamped in the future; a scan placed by a pose that is not
        its own).
    """

    max_age: float = 8.0
    max_travel: float = 4.0
    reach: float = 2.5
    cell: float = 0.04
    max_points: int = 4000
    slack: float = 0.02
    drift_per_m: float = 0.02
    drift_per_rad: float = 0.05
    carve_tolerance: float = 0.10
    confirm: float = 0.10
    rotation_angle: float = math.pi / 2.0
    refill: float = 1.0
    jump_speed: float = 3.0
    jump_yaw_rate: float = 4.0
    step: float = 0.03
    max_gap: float = 1.0
    scan_offset: float = 0.5

    def __post_init__(self) -> None:
        for name in (
            "max_age",
            "max_travel",
            "reach",
            "cell",
            "rotation_angle",
            "jump_speed",
            "jump_yaw_rate",
            "step",
            "max_gap",
            "scan_offset",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ParameterError(f"memory.{name}: must be > 0, got {value}")
        for name in ("slack", "drift_per_m", "drift_per_rad", "carve_tolerance", "confirm", "refill"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ParameterError(f"memory.{name}: must be ≥ 0, got {value}")
        if self.max_points < 1:
            raise ParameterError(f"memory.max_points: must be ≥ 1, got {self.max_points}")


def footprint_signed_distance(
    u: NDArray[np.float64], v: NDArray[np.float64], *, front: float, back: float, half: float
) -> NDArray[np.float64]:
    """m from points (u, v in base_footprint) to the footprint rectangle; negative inside (depth).

    Parameters
    ----------
    u, v
        The points, any broadcastable shapes.
    front, back, half
        The rectangle: u ∈ [back, front], |v| ≤ half.
    """
    du = np.maximum(back - u, u - front)
    dv = np.abs(v) - half
    outside = np.hypot(np.maximum(du, 0.0), np.maximum(dv, 0.0))
    return np.where((du <= 0.0) & (dv <= 0.0), np.maximum(du, dv), outside)


class EchoMemory:
    """Echoes of the last seconds in the odom frame, swept against the footprint (module docstring).

    Parameters
    ----------
    geometry
        The robot's footprint and the lidar's mount.
    config
        The memory's bounds.
    """

    def __init__(self, geometry: Geometry, config: EchoMemoryConfig | None = None) -> None:
        self.config = cfg = config or EchoMemoryConfig()
        self.front = geometry.length - geometry.rear_overhang
        self.back = -geometry.rear_overhang
        self.half = geometry.width / 2.0
        self.mount = (geometry.lidar.x, geometry.lidar.y)
        #: m from base_footprint to the footprint's farthest corner (what a turn on the spot sweeps)
        self.corner_radius = max(math.hypot(self.front, self.half), math.hypot(self.back, self.half))
        self._cell = cfg.cell
        # per echo: odom x, y; time last seen; odometer (m) and turn (rad) readings when last seen
        self._x = np.zeros(0)
        self._y = np.zeros(0)
        self._t = np.zeros(0)
        self._s = np.zeros(0)
        self._a = np.zeros(0)
        self._key = np.zeros(0, dtype=np.int64)
        self._pose: tuple[float, float, float] | None = None
        self._pose_t: float | None = None
        self._rates = (0.0, 0.0)  # m/s, rad/s of the last pose step (to place a scan between poses)
        #: m of odometry (path length) and rad turned since the memory was made
        self.odometer = 0.0
        self.turned = 0.0
        self._scan_t = -math.inf
        self.scans = 0
        self._previous: tuple[NDArray[np.float64], NDArray[np.float64]] = (np.zeros(0), np.zeros(0))
        #: the odometer reading of the last reset that left the blind wedge unknown (None: known)
        self._unsure_from: float | None = None
        #: why the memory was last reset (for the log and the verdict's reason)
        self.reset_reason = ""
        # the judged echoes in base_footprint (cached per pose): x, y, slack
        self._judged: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]] | None = None

    # -- pose and scans --------------------------------------------------------------------------

    def __len__(self) -> int:
        return len(self._x)

    def echoes(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Every echo kept (seen by the latest scan or not): x, y in the odom frame, time last seen."""
        return self._x.copy(), self._y.copy(), self._t.copy()

    @property
    def unsure(self) -> bool:
        """Whether what stands beside the body is unknown (after a reset, until ``refill`` m forward)."""
        if self._unsure_from is None:
            return False
        if self.odometer - self._unsure_from >= self.config.refill:
            self._unsure_from = None
            return False
        return True

    def observe_pose(self, t: float, x: float, y: float, yaw: float) -> None:
        """The robot's odom pose at time ``t`` (each control cycle); a jump resets the memory."""
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(yaw) and math.isfinite(t)):
            self.reset("the odom pose is not a number")
            self._pose = self._pose_t = None
            return
        if self._pose is not None and self._pose_t is not None:
            dt = t - self._pose_t
            px, py, pyaw = self._pose
            ds = math.hypot(x - px, y - py)
            da = math.remainder(yaw - pyaw, math.tau)
            cfg = self.config
            if dt < 0:
                self.reset(f"the odom pose went back in time ({dt:.2f} s)")
            elif dt > cfg.max_gap:
                # a clock step forward, or a drive that stalled: the echoes' ages and the motion
                # between the two poses are unknown
                self.reset(f"no odom pose for {dt:.1f} s")
            elif ds > cfg.jump_speed * dt + 0.05 or abs(da) > cfg.jump_yaw_rate * dt + 0.05:
                self.reset(f"the odom pose jumped {ds:.2f} m, {math.degrees(da):.0f}° in {dt:.2f} s")
            else:
                # the odometer counts forward motion only: driving backwards refills nothing
                forward = (x - px) * math.cos(pyaw) + (y - py) * math.sin(pyaw)
                self.odometer += ds if forward >= 0 else 0.0
                self.turned += abs(da)
                if dt > 1e-6:
                    self._rates = (forward / dt, da / dt)
                if self._unsure_from is not None and forward < 0:
                    self._unsure_from += ds  # backing up does not bring the blind wedge into view
        self._pose, self._pose_t = (x, y, yaw), t
        self._judged = None
        if math.isfinite(self._scan_t) and t - self._scan_t > self.config.max_gap:
            # the lidar fell silent: what is remembered can no longer be carved or refreshed
            self.reset(f"no scan for {t - self._scan_t:.1f} s")

    def _pose_at(self, t: float) -> tuple[float, float, float] | None:
        """The odom pose at ``t``, extrapolated from the last one by its speed and turn rate
        (a scan arrives between two cycles; at most 0.2 s ahead)."""
        if self._pose is None or self._pose_t is None:
            return None
        x, y, yaw = self._pose
        dt = min(max(t - self._pose_t, 0.0), 0.2)
        v, w = self._rates
        mid = yaw + 0.5 * w * dt
        return x + v * dt * math.cos(mid), y + v * dt * math.sin(mid), yaw + w * dt

    def remember(
        self, t: float, ranges: NDArray[np.float64], cos: NDArray[np.float64], sin: NDArray[np.float64]
    ) -> None:
        """Take a scan at ``t``: ranges (m, 0 = no echo) on beams of bearing cos/sin (lidar frame,
        0 = straight ahead, in order). Clears the remembered echoes this scan covers, adds its own.

        A scan that is not a measurement (module docstring: bad input) is refused and resets the
        memory; nothing of it is kept or carved."""
        problem = self._scan_problem(t, ranges, cos, sin)
        if problem is not None:
            self.reset(problem)
            return
        pose = self._pose_at(t)
        if pose is None or len(ranges) == 0:
            return
        cfg = self.config
        self.scans += 1
        self._scan_t = t
        self._judged = None
        x0, y0, yaw = pose
        c, s = math.cos(yaw), math.sin(yaw)
        self._carve(ranges, cos, sin, x0, y0, c, s)
        self._expire(t)
        # this scan's echoes near the body, into the odom frame
        lx, ly = self.mount
        bx = lx + ranges * cos
        by = ly + ranges * sin
        keep = (ranges > 0.05) & (np.hypot(bx, by) <= cfg.reach)
        bx, by = bx[keep], by[keep]
        ox = x0 + bx * c - by * s
        oy = y0 + bx * s + by * c
        # an echo counts when the scan before had one near it (S-4's two scans): a lone
        # spurious return (dust, a raindrop) is not remembered — no later beam might clear it
        previous, self._previous = self._previous, (ox, oy)
        if len(ox) and len(previous[0]):
            gap, _ = cKDTree(np.column_stack(previous)).query(
                np.column_stack([ox, oy]), distance_upper_bound=cfg.confirm
            )
            ok = np.isfinite(gap)
            ox, oy = ox[ok], oy[ok]
        else:
            ox, oy = ox[:0], oy[:0]
        n = len(ox)
        self._x = np.concatenate([self._x, ox])
        self._y = np.concatenate([self._y, oy])
        self._t = np.concatenate([self._t, np.full(n, t)])
        self._s = np.concatenate([self._s, np.full(n, self.odometer)])
        self._a = np.concatenate([self._a, np.full(n, self.turned)])
        self._key = np.concatenate([self._key, self._keys(ox, oy)])
        self._merge()

    def _scan_problem(
        self, t: float, ranges: NDArray[np.float64], cos: NDArray[np.float64], sin: NDArray[np.float64]
    ) -> str | None:
        """Why a scan cannot be taken (None: it can)."""
        if not math.isfinite(t):
            return f"a scan's time is not a number ({t})"
        if len(ranges) != len(cos) or len(cos) != len(sin):
            return f"a scan of {len(ranges)} ranges on {len(cos)} beams"
        if not (np.all(np.isfinite(ranges)) and np.all(ranges >= 0.0)):
            return "a scan with a range that is not a finite number ≥ 0"
        if not (np.all(np.isfinite(cos)) and np.all(np.isfinite(sin))):
            return "a scan with a beam direction that is not a number"
        if self._pose_t is not None and abs(t - self._pose_t) > self.config.scan_offset:
            side = "ahead of" if t > self._pose_t else "behind"
            return f"a scan stamped {abs(t - self._pose_t):.1f} s {side} the odom pose"
        if t < self._scan_t:
            return f"a scan stamped {self._scan_t - t:.2f} s before the last one"
        return None

    def _keys(self, x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.int64]:
        ix = np.floor(x / self._cell).astype(np.int64)
        iy = np.floor(y / self._cell).astype(np.int64)
        return ix * 2_000_003 + iy

    def _merge(self) -> None:
        """One echo per cell, the newest (the arrays are in the order seen); the oldest beyond the cap."""
        if len(self._key) == 0:
            return
        # the last occurrence of each key: unique over the reversed arrays
        _keys, first_rev = np.unique(self._key[::-1], return_index=True)
        idx = np.sort(len(self._key) - 1 - first_rev)
        if len(idx) > self.config.max_points:
            idx = idx[np.argsort(self._t[idx], kind="stable")[-self.config.max_points :]]
            idx.sort()
        self._select(idx)

    def _select(self, idx: NDArray[np.int64]) -> None:
        self._x, self._y, self._t = self._x[idx], self._y[idx], self._t[idx]
        self._s, self._a, self._key = self._s[idx], self._a[idx], self._key[idx]

    def _carve(
        self,
        ranges: NDArray[np.float64],
        cos: NDArray[np.float64],
        sin: NDArray[np.float64],
        x0: float,
        y0: float,
        c: float,
        s: float,
    ) -> None:
        """Forget the remembered echoes whose place this scan covers (see the module docstring)."""
        if len(self._x) == 0:
            return
        ex, ey = self._x - x0, self._y - y0
        bx, by = ex * c + ey * s - self.mount[0], -ex * s + ey * c - self.mount[1]
        r = np.hypot(bx, by)
        bearing = np.arctan2(by, bx)
        n = len(ranges)
        if n < 3:
            return
        # the beam nearest each echo's bearing, counted from the middle beam (a scan spans less
        # than a full turn, so the wrapped angle from its middle is unambiguous)
        m = n // 2
        bm = math.atan2(sin[m], cos[m])
        step = math.atan2(sin[m + 1] * cos[m] - cos[m + 1] * sin[m], cos[m + 1] * cos[m] + sin[m + 1] * sin[m])
        if step == 0.0:
            return
        k = m + np.rint((np.remainder(bearing - bm + math.pi, math.tau) - math.pi) / step)
        inside = (k >= 1) & (k <= n - 2)
        covered = np.zeros(len(r), dtype=bool)
        if inside.any():
            j = k[inside].astype(np.int64)
            # the beam and both beside it reach at least as far: an echo there or beyond it, or
            # none (nothing within the lidar's range on that beam: the place is seen empty)
            # a range below the minimum (something on the window) sees nothing beyond it
            far = np.where(ranges == 0.0, math.inf, ranges)
            reach = np.minimum(np.minimum(far[j - 1], far[j]), far[j + 1])
            covered[inside] = reach >= r[inside] - self.config.carve_tolerance
        if covered.any():
            self._select(np.nonzero(~covered)[0])

    def _expire(self, now: float) -> None:
        """Forget echoes older than ``max_age`` or ``max_travel``; one near the body forgotten so
        leaves the blind wedge unknown (turning on the spot refused until ``refill``)."""
        cfg = self.config
        old = (now - self._t > cfg.max_age) | (self.odometer - self._s > cfg.max_travel)
        if not old.any():
            return
        near = self._near_body(self._x[old], self._y[old])
        if near.any() and self._unsure_from is None:
            self._unsure_from = self.odometer
            self.reset_reason = "remembered echoes beside the body expired"
        self._select(np.nonzero(~old)[0])

    def _near_body(self, ox: NDArray[np.float64], oy: NDArray[np.float64]) -> NDArray[np.bool_]:
        if self._pose is None:
            return np.zeros(len(ox), dtype=bool)
        x0, y0, _ = self._pose
        return np.hypot(ox - x0, oy - y0) <= self.corner_radius + 0.2

    def reset(self, reason: str) -> None:
        """Forget every echo (a fault, a pose jump): the blind wedge is unknown until ``refill``."""
        had = len(self._x) > 0 or self.scans > 0
        if had and self._unsure_from is None:
            log.info("echo memory reset: %s", reason)
        self._select(np.zeros(0, dtype=np.int64))
        self._previous = (np.zeros(0), np.zeros(0))
        self._judged = None
        # the scans after a reset start a new timeline (a clock stepped back is taken again)
        self._scan_t = -math.inf
        if had:
            # before the first scan there was nothing to forget: the start is no reset
            self._unsure_from = self.odometer
            self.reset_reason = reason

    # -- judging ---------------------------------------------------------------------------------

    def judged(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """The echoes the latest scan did not see, in base_footprint now: x, y, slack (m)."""
        if self._judged is not None:
            return self._judged
        empty = (np.zeros(0), np.zeros(0), np.zeros(0))
        if self._pose is None or len(self._x) == 0:
            self._judged = empty
            return empty
        cfg = self.config
        x0, y0, yaw = self._pose
        sel = self._t < self._scan_t
        c, s = math.cos(yaw), math.sin(yaw)
        ex, ey = self._x[sel] - x0, self._y[sel] - y0
        bx, by = ex * c + ey * s, -ex * s + ey * c
        slack = (
            cfg.slack
            + cfg.drift_per_m * (self.odometer - self._s[sel])
            + cfg.drift_per_rad * (self.turned - self._a[sel]) * np.hypot(bx, by)
        )
        self._judged = (bx, by, slack)
        return self._judged

    def _first_block(
        self, poses: NDArray[np.float64], margin: float, keep: NDArray[np.bool_] | None = None
    ) -> int | None:
        """Index of the first pose (rows x, y, yaw in base_footprint now; row 0 = now) at which the
        footprint comes nearer than ``margin`` + slack to a judged echo it was not that near to
        already, or nearer than it already was; None: none does. ``keep``: the judged echoes
        that can matter (the others are outside what the motion sweeps)."""
        px, py, slack = self.judged()
        if keep is not None:
            px, py, slack = px[keep], py[keep], slack[keep]
        if len(px) == 0:
            return None
        # only echoes the swept footprint can reach
        span = float(np.hypot(poses[:, 0], poses[:, 1]).max()) + self.corner_radius + margin + float(slack.max())
        near = np.hypot(px, py) <= span
        if not near.any():
            return None
        px, py, slack = px[near], py[near], slack[near]
        c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
        dx, dy = px[None, :] - poses[:, 0:1], py[None, :] - poses[:, 1:2]
        d = (
            footprint_signed_distance(
                dx * c + dy * s, -dx * s + dy * c, front=self.front, back=self.back, half=self.half
            )
            - slack[None, :]
        )
        now = d[0]
        # 3 mm: the poses' sampling, never a gap the footprint closes
        bad = (d < margin) & (d < now[None, :] - 0.003)
        rows = np.nonzero(bad.any(axis=1))[0]
        return int(rows[0]) if len(rows) else None

    def block_distance(self, curvature: float, *, horizon: float, margin: float) -> float:
        """m along the circle of ``curvature`` (1/m, base_footprint's path, forward) the robot may
        drive before the footprint comes too near a remembered echo (see :meth:`_first_block`);
        inf: none within ``horizon`` m."""
        if horizon <= 0 or not math.isfinite(curvature):
            return math.inf if horizon <= 0 else 0.0
        step = self.config.step
        s = np.arange(0.0, horizon + step, step)
        if abs(curvature) < 1e-6:
            poses = np.column_stack([s, np.zeros_like(s), np.zeros_like(s)])
        else:
            th = curvature * s
            poses = np.column_stack([np.sin(th) / curvature, (1.0 - np.cos(th)) / curvature, th])
        # only the echoes in the band the body sweeps along the circle can be reached (with the
        # margin and the slack): beside a straight way |y| within the half width, on a circle of
        # radius R the annulus from the inner side's to the outer front corner's radius
        px, py, slack = self.judged()
        if len(px) == 0:
            return math.inf
        pad = margin + slack + 0.01
        if abs(curvature) < 1e-6:
            keep = (np.abs(py) <= self.half + pad) & (px >= self.back - pad)
        else:
            radius = 1.0 / abs(curvature)
            side = math.copysign(1.0, curvature)
            rho = np.hypot(px, py - side * radius)
            inner = max(radius - self.half, 0.0)
            outer = math.hypot(radius + self.half, max(self.front, -self.back))
            keep = (rho >= inner - pad) & (rho <= outer + pad)
        if not keep.any():
            return math.inf
        k = self._first_block(poses, margin, keep)
        return math.inf if k is None else float(s[max(k - 1, 0)])

    def rotation_blocked(self, direction: float, *, margin: float) -> bool:
        """Whether a turn on the spot (``direction`` > 0: left, < 0: right, 0: either) would bring
        the footprint too near a remembered echo within ``rotation_angle``, or the blind wedge is
        unknown (:attr:`unsure`)."""
        if self.unsure:
            return True
        cfg = self.config
        dphi = cfg.step / self.corner_radius
        phi = np.arange(0.0, cfg.rotation_angle + dphi, dphi)
        signs = [1.0, -1.0] if direction == 0 else [math.copysign(1.0, direction)]
        for sign in signs:
            poses = np.column_stack([np.zeros_like(phi), np.zeros_like(phi), sign * phi])
            if self._first_block(poses, margin) is not None:
                return True
        return False

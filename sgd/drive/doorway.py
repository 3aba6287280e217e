"""The last metres to a door: the route's end placed where the robot can stand in front of the
door, and the door's own wall told apart from every other obstacle (issue 16).

A route to an address ends on the way in front of its door (:mod:`sgd.routing.router`), and
the route's JSON carries the door (``to.door``). The map's buildings (the landmarks the lidar
matches, :func:`sgd.drive.scanmatch.map_features_from_osm`) give the **door's wall**: the
outline sides within :data:`WALL_REACH_M` of the door point (two at a door on a corner).

- :func:`trim_to_door`: where the way in front of the door is drawn on or against the wall (a
  footway mapped along the facade, a door at the inner corner of an outline), the route's end
  is moved back along the path to the last point where the robot's footprint, facing along
  the path, keeps :attr:`DoorRule.goal_clearance` from the door's wall. That is less than
  ``front_clearance``: facing the wall, the robot is stopped by the lidar — which measures the
  wall directly, whatever the localisation's error — ``front_clearance`` m from it, and has
  arrived there (:meth:`sgd.drive.core.Drive` counts a stop by the lidar near the goal as the
  arrival); the goal only keeps the follower from stopping short.
- :class:`DoorRule`: during the final approach — the follower within ``approach`` m of the
  goal, lined up with the path (cross-track and heading error small) — the lidar judges the
  echoes that lie on the door's wall (within ``band`` m of it, within ``reach`` m of the door,
  not moving) with a stop distance of ``front_clearance`` m from the robot's front instead of
  the safety distance of S-2; every other echo (a person in the doorway, a bin, another wall)
  keeps the full stop distance. docs/door.md argues the rule against S-2.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sgd.drive.scanmatch import MapFeature
from sgd.errors import ParameterError
from sgd.geo import LocalFrame, sample_segments
from sgd.robot.params import Geometry

__all__ = [
    "WALL_REACH_M",
    "DoorRule",
    "aim_at_door",
    "door_start",
    "door_walls",
    "door_xy",
    "footprint_distance",
    "leave_door",
    "seen_walls",
    "segment_distances",
    "step_to_door",
    "trim_to_door",
]

#: m: an outline side this close to the door point is the door's wall.
WALL_REACH_M = 0.3


@dataclass(frozen=True, slots=True)
class DoorRule:
    """The door approach's numbers (see the module docstring).

    Parameters
    ----------
    approach
        m from the goal within which the approach is on.
    max_cross_track, max_heading_deg
        Lined up: the follower's cross-track error (m) and heading error (degrees) at most these.
    stay_cross_track, stay_heading_deg
        Once on, the approach stays on while the errors are at most these (hysteresis): near
        the door, the scan matcher moves the estimate into the door's building's frame by that
        building's error (decimetres), which is a cross-track error against the map's path —
        the approach must not end there, with the robot held at the full stop distance.
    band
        m either side of the door's wall within which an echo is the wall's.
    reach
        m from the door point within which the wall's echoes are the door's (beyond: a wall).
    front_clearance
        m from the robot's front at which the door's wall stops it.
    goal_clearance
        m the footprint keeps from the door's wall at the trimmed goal (less than
        ``front_clearance``: the lidar, not the position estimate, places the robot).
    aim_lead, aim_max_deg
        A path that meets the door's wall head-on (its last ``aim_lead`` m within
        ``aim_max_deg`` of the wall's normal) has its last ``aim_lead`` m laid straight at the
        door (:func:`aim_at_door`).
    search
        m either side of a mapped wall within which the lidar looks for the wall as it stands
        (:func:`seen_walls`): a traced outline is off by decimetres (a building of the
        simulator's world by N(0, 0.3 m) per axis, :class:`sgd.sim.scenario.MapErrorConfig`).
    start_clearance
        m the footprint keeps from the walls at the door where a route that leaves by a door
        begins (:func:`door_start`): where a robot at that door stands, facing along the path.
        More than ``goal_clearance``: no lidar places the robot there, and the first metres are
        driven on the estimate alone.
    """

    approach: float = 4.0
    max_cross_track: float = 0.35
    max_heading_deg: float = 20.0
    stay_cross_track: float = 0.6
    stay_heading_deg: float = 30.0
    band: float = 0.15
    reach: float = 2.5
    front_clearance: float = 0.25
    goal_clearance: float = 0.10
    aim_lead: float = 5.0
    aim_max_deg: float = 45.0
    search: float = 0.8
    start_clearance: float = 0.30

    def __post_init__(self) -> None:
        for name in (
            "approach",
            "max_cross_track",
            "max_heading_deg",
            "stay_cross_track",
            "stay_heading_deg",
            "band",
            "reach",
            "front_clearance",
            "goal_clearance",
            "aim_lead",
            "aim_max_deg",
            "search",
            "start_clearance",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ParameterError(f"door.{name}: must be > 0, got {value}")
        if self.stay_cross_track < self.max_cross_track or self.stay_heading_deg < self.max_heading_deg:
            raise ParameterError(
                "door.stay_cross_track/stay_heading_deg: must not be less than max_cross_track/max_heading_deg"
            )


def door_walls(
    features: Sequence[MapFeature], frame: LocalFrame, door: tuple[float, float], *, reach: float = WALL_REACH_M
) -> NDArray[np.float64]:
    """The building outline sides within ``reach`` m of the ``door`` (x, y in ``frame``), as
    rows (x1, y1, x2, y2); empty when no mapped building is there."""
    out: list[tuple[float, float, float, float]] = []
    dx, dy = door
    for f in features:
        if not f.building or len(f.lat) < 2:
            continue
        x, y = frame.to_xy(np.asarray(f.lat, dtype=float), np.asarray(f.lon, dtype=float))
        x, y = np.atleast_1d(x), np.atleast_1d(y)
        if float(np.min(np.hypot(x - dx, y - dy))) > 200.0:
            continue
        for i in range(len(x) - 1):
            seg = (float(x[i]), float(y[i]), float(x[i + 1]), float(y[i + 1]))
            if _point_segment(dx, dy, seg) <= reach:
                out.append(seg)
    return np.asarray(out, dtype=float).reshape(-1, 4)


def _point_segment(px: float, py: float, seg: tuple[float, float, float, float]) -> float:
    x1, y1, x2, y2 = seg
    ux, uy = x2 - x1, y2 - y1
    length2 = ux * ux + uy * uy
    t = 0.0 if length2 <= 0 else max(0.0, min(1.0, ((px - x1) * ux + (py - y1) * uy) / length2))
    return math.hypot(x1 + t * ux - px, y1 + t * uy - py)


def segment_distances(
    px: NDArray[np.float64], py: NDArray[np.float64], walls: NDArray[np.float64]
) -> NDArray[np.float64]:
    """m from each point to the nearest of the ``walls`` (rows x1, y1, x2, y2); inf without walls."""
    if len(walls) == 0 or len(px) == 0:
        return np.full(len(px), np.inf)
    x1, y1, x2, y2 = (walls[:, k][None, :] for k in range(4))
    ux, uy = x2 - x1, y2 - y1
    length2 = np.maximum(ux * ux + uy * uy, 1e-12)
    t = np.clip(((px[:, None] - x1) * ux + (py[:, None] - y1) * uy) / length2, 0.0, 1.0)
    d = np.hypot(x1 + t * ux - px[:, None], y1 + t * uy - py[:, None])
    return np.asarray(d.min(axis=1), dtype=float)


@dataclass(frozen=True, slots=True)
class WallFit:
    """What makes a run of echoes a wall as it stands (:func:`seen_walls`): at least
    ``min_echoes`` echoes spread over ``min_span`` m along it, within ``max_turn_deg`` of the
    mapped wall's direction and with ``max_rms`` m of scatter about their line; ``bin`` is the
    width (m) of the offsets' histogram whose fullest window finds the wall's offset. A person,
    a bin or a bicycle beside the wall is no straight run of a metre: it never moves the wall."""

    min_echoes: int = 8
    min_span: float = 0.8
    max_turn_deg: float = 6.0
    max_rms: float = 0.04
    bin: float = 0.1


def seen_walls(
    px: NDArray[np.float64],
    py: NDArray[np.float64],
    walls: NDArray[np.float64],
    *,
    search: float,
    fit: WallFit = WallFit(),
) -> NDArray[np.float64]:
    """The door's ``walls`` (rows x1, y1, x2, y2) moved to where the echoes (``px``, ``py``, the
    same frame) show them: per wall, the echoes within ``search`` m of it whose offsets from
    it gather in one ``fit.bin``-wide window are fitted with a line (total least squares); where
    that run is a wall (:class:`WallFit`), the wall's ends are projected onto the line; else
    the wall stays as mapped.

    A traced outline is off by decimetres; the door approach judges the echoes within ``band``
    of the door's wall with the door's stop distance, so a wall 0.3 m off the map would hold the
    robot at the full stop distance, short of the door. Only a straight run of echoes nearly
    parallel to the mapped wall moves it — an obstacle by the door keeps the full stop distance.
    """
    out = np.array(walls, dtype=float).reshape(-1, 4)
    finite = np.isfinite(px) & np.isfinite(py)  # a non-finite echo is part of no wall
    px, py = px[finite], py[finite]
    if len(px) == 0:
        return out
    cos_turn = math.cos(math.radians(fit.max_turn_deg))
    for k, (x1, y1, x2, y2) in enumerate(out.copy()):
        tx, ty = x2 - x1, y2 - y1
        length = math.hypot(tx, ty)
        if length <= 1e-6:
            continue
        tx, ty = tx / length, ty / length
        along = (px - x1) * tx + (py - y1) * ty
        offset = -(px - x1) * ty + (py - y1) * tx
        near = (np.abs(offset) <= search) & (along >= -search) & (along <= length + search)
        if int(near.sum()) < fit.min_echoes:
            continue
        # the wall's offset: the fullest window of the offsets (a sliding window over the sorted ones)
        o = np.sort(offset[near])
        ends = np.searchsorted(o, o + fit.bin, side="right")
        best = int(np.argmax(ends - np.arange(len(o))))
        lo, hi = o[best], o[best] + fit.bin
        run = near & (offset >= lo - 1e-9) & (offset <= hi + 1e-9)
        if int(run.sum()) < fit.min_echoes or float(np.ptp(along[run])) < fit.min_span:
            continue
        pts = np.column_stack([px[run], py[run]])
        centre = pts.mean(axis=0)
        _, sv, vt = np.linalg.svd(pts - centre, full_matrices=False)
        direction = vt[0]
        rms = float(sv[1]) / math.sqrt(len(pts))
        if abs(float(direction[0] * tx + direction[1] * ty)) < cos_turn or rms > fit.max_rms:
            continue
        for j, (ex, ey) in enumerate(((x1, y1), (x2, y2))):
            t = (ex - centre[0]) * direction[0] + (ey - centre[1]) * direction[1]
            out[k, 2 * j : 2 * j + 2] = centre + t * direction
    return out


def footprint_distance(
    x: float, y: float, yaw: float, geometry: Geometry, points: NDArray[np.float64]
) -> NDArray[np.float64]:
    """m from the footprint (the rectangle around base_footprint at x, y, yaw) to each point
    (n × 2); 0 for a point under it."""
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = points[:, 0] - x, points[:, 1] - y
    u, v = dx * c + dy * s, -dx * s + dy * c
    du = np.maximum(np.maximum(-geometry.rear_overhang - u, u - (geometry.length - geometry.rear_overhang)), 0.0)
    dv = np.maximum(np.abs(v) - geometry.width / 2.0, 0.0)
    return np.asarray(np.hypot(du, dv), dtype=float)


def _footprint_to_walls(x: float, y: float, yaw: float, geometry: Geometry, walls: NDArray[np.float64]) -> float:
    """m from the footprint to the nearest wall (sampled every 5 cm along the walls)."""
    pts = sample_segments(walls, step=0.05)
    if not len(pts):
        return math.inf
    return float(footprint_distance(x, y, yaw, geometry, pts).min())


def trim_to_door(
    path: NDArray[np.float64], walls: NDArray[np.float64], geometry: Geometry, *, clearance: float, search: float = 6.0
) -> NDArray[np.float64]:
    """The path (n × 2) ending at the last point, within ``search`` m of its end, where the
    footprint facing along the path keeps ``clearance`` m from the ``walls``; unchanged when its
    end already does (or no point within ``search`` m does: the lidar then holds the robot at
    the safety distance, as for any wall)."""
    return _cut_to_clear(path, walls, geometry, clearance=clearance, search=search, facing=0.0)


def leave_door(
    path: NDArray[np.float64], walls: NDArray[np.float64], geometry: Geometry, *, clearance: float, search: float = 6.0
) -> NDArray[np.float64]:
    """The path (n × 2) beginning at the first point, within ``search`` m of its start, where the
    footprint facing along the path keeps ``clearance`` m from the ``walls``; unchanged when its
    start already does, or when no point within ``search`` m does (a robot placed there would
    stand on the wall whatever the cut: the start is left as the map has it).

    The mirror of :func:`trim_to_door` for a route that leaves by a door: a way drawn up to the
    door's wall (the footway's end on the outline at Berliner Tor 21's inner-corner door) begins
    on the wall, where no robot can stand.
    """
    back = path[::-1]
    cut = _cut_to_clear(back, walls, geometry, clearance=clearance, search=search, facing=math.pi)
    return path if cut is back else np.ascontiguousarray(cut[::-1])


def _cut_to_clear(
    path: NDArray[np.float64],
    walls: NDArray[np.float64],
    geometry: Geometry,
    *,
    clearance: float,
    search: float,
    facing: float,
) -> NDArray[np.float64]:
    """The path cut at the last point, within ``search`` m of its end, where the footprint keeps
    ``clearance`` m from the ``walls``, the footprint turned ``facing`` rad from the direction
    of the path (0: driven along it; π: the path given reversed); the path itself when its end
    already keeps it or no point does."""
    if len(walls) == 0 or len(path) < 2:
        return path
    legs = np.hypot(*np.diff(path, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(legs)])
    total = float(cum[-1])
    for s in np.arange(total, max(total - search, 0.0) - 1e-9, -0.05):
        k = min(int(np.searchsorted(cum, s, side="right")) - 1, len(path) - 2)
        k = max(k, 0)
        while k > 0 and legs[k] <= 1e-9:
            k -= 1
        f = (s - cum[k]) / legs[k] if legs[k] > 1e-9 else 0.0
        p = path[k] + f * (path[k + 1] - path[k])
        yaw = math.atan2(path[k + 1, 1] - path[k, 1], path[k + 1, 0] - path[k, 0]) + facing
        if _footprint_to_walls(float(p[0]), float(p[1]), yaw, geometry, walls) >= clearance:
            if s >= total - 1e-9:
                return path
            return np.vstack([path[: k + 1], p[None, :]])
    return path


def _footprint_clear(
    path: NDArray[np.float64], cum: NDArray[np.float64], s: float, geometry: Geometry, pts: NDArray[np.float64]
) -> float:
    """m from the footprint at ``s`` m along the path, facing along it, to the nearest of ``pts``."""
    k = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(path) - 2))
    p = _point_at(path, cum, s)
    yaw = math.atan2(path[k + 1, 1] - path[k, 1], path[k + 1, 0] - path[k, 0])
    return float(footprint_distance(float(p[0]), float(p[1]), yaw, geometry, pts).min())


def _point_at(path: NDArray[np.float64], cum: NDArray[np.float64], s: float) -> NDArray[np.float64]:
    k = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(path) - 2))
    leg = cum[k + 1] - cum[k]
    f = 0.0 if leg <= 1e-9 else (s - cum[k]) / leg
    return np.asarray(path[k] + f * (path[k + 1] - path[k]), dtype=float)


def _door_normal(
    door: tuple[float, float], walls: NDArray[np.float64], toward: NDArray[np.float64]
) -> tuple[float, float] | None:
    """The unit normal of the door's wall (the side nearest the door; a door on a vertex: either,
    they meet there), pointing to the side of ``toward``; None for a wall of no length."""
    dx, dy = door
    near = int(np.argmin([_point_segment(dx, dy, tuple(w)) for w in walls]))  # type: ignore[arg-type]
    x1, y1, x2, y2 = (float(v) for v in walls[near])
    tx, ty = x2 - x1, y2 - y1
    norm = math.hypot(tx, ty)
    if norm <= 1e-6:
        return None
    nx, ny = -ty / norm, tx / norm
    if (toward[0] - dx) * nx + (toward[1] - dy) * ny < 0:
        nx, ny = -nx, -ny
    return nx, ny


def _in_front_of_door(
    door: tuple[float, float], normal: tuple[float, float], geometry: Geometry, clearance: float
) -> NDArray[np.float64]:
    """Where base_footprint stands facing the door on its normal, the front ``clearance`` m from it."""
    reach = geometry.length - geometry.rear_overhang + clearance
    return np.array([door[0] + normal[0] * reach, door[1] + normal[1] * reach])


def _leg_clear(
    start: NDArray[np.float64],
    goal: NDArray[np.float64],
    geometry: Geometry,
    pts: NDArray[np.float64],
    need: float,
    *,
    until: float | None = None,
) -> bool:
    """Whether the footprint, driven straight from ``start`` to ``goal`` facing along the leg,
    keeps at least ``need`` m from ``pts`` (sampled every 0.1 m, the first ``until`` m of it)."""
    hx, hy = goal[0] - start[0], goal[1] - start[1]
    h = math.hypot(hx, hy)
    if not len(pts) or h <= 0.0:
        return True
    yaw = math.atan2(hy, hx)
    for d in np.arange(0.0, (h if until is None else until) + 1e-9, 0.1):
        p = start + (d / h) * np.array([hx, hy])
        if float(footprint_distance(float(p[0]), float(p[1]), yaw, geometry, pts).min()) < need:
            return False
    return True


def aim_at_door(
    path: NDArray[np.float64],
    door: tuple[float, float],
    walls: NDArray[np.float64],
    geometry: Geometry,
    *,
    clearance: float,
    lead: float = 3.0,
    max_angle_deg: float = 45.0,
    others: NDArray[np.float64] | None = None,
    side_clearance: float = 0.5,
) -> NDArray[np.float64]:
    """The path (n × 2) with its last ``lead`` m laid straight at the door, where it meets the
    door's wall head-on; unchanged otherwise.

    A way that runs into the door's wall ends where it meets the wall, which is the door only
    where the mapper drew it so: the door of Berliner Tor 21 at the campus outline's inner
    corner is 0.7 m beside the footway's end. Facing the wall there, the robot stops (the lidar,
    ``front_clearance`` from the wall) with the door beside its front, and any error across the
    path moves it away from the door. Laid at the door, the path ends on the door's normal with
    the footprint's front ``clearance`` m from the door (the lidar stops it a little before):
    the door is then in front of the footprint's front edge, and an error across the path of
    up to half the robot's width does not change the distance to it.

    Only when the last ``lead`` m of the path (its end less ``lead``: the point the new leg
    starts at, and the end) both point within ``max_angle_deg`` of the wall's normal into
    the wall, and the footprint along the new leg keeps at least ``clearance`` from ``others``
    (the other walls near the door, rows x1, y1, x2, y2). The new end may put the front
    corners nearer the door's wall than ``clearance`` (a leg not quite square to the wall):
    :func:`trim_to_door` moves it back. A door on a wall the path runs along keeps its path:
    the door is beside the robot there.
    """
    if len(walls) == 0 or len(path) < 2:
        return path
    legs = np.hypot(*np.diff(path, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(legs)])
    total = float(cum[-1])
    if total < lead + 0.5:
        return path
    dx, dy = door
    start = _point_at(path, cum, total - lead)
    # the normal out of the building, to the side the path comes from
    normal = _door_normal(door, walls, start)
    if normal is None:
        return path
    nx, ny = normal
    if (start[0] - dx) * nx + (start[1] - dy) * ny <= geometry.length:
        return path  # the path comes along the wall, not at it
    cos_max = math.cos(math.radians(max_angle_deg))
    hx, hy = path[-1, 0] - start[0], path[-1, 1] - start[1]
    h = math.hypot(hx, hy)
    if h <= 1e-6 or -(hx * nx + hy * ny) / h < cos_max:
        return path  # the path does not meet the wall head-on
    goal = _in_front_of_door(door, normal, geometry, clearance)
    hx, hy = goal[0] - start[0], goal[1] - start[1]
    h = math.hypot(hx, hy)
    if h <= 1.0 or -(hx * nx + hy * ny) / h < cos_max:
        return path
    pts = sample_segments(others, step=0.05) if others is not None and len(others) else np.zeros((0, 2))
    if len(pts):
        # the new leg keeps from the other walls what the old tail kept (or side_clearance)
        old = min(
            (_footprint_clear(path, cum, s, geometry, pts) for s in np.arange(total - lead, total - 0.05, 0.1)),
            default=math.inf,
        )
        if not _leg_clear(start, goal, geometry, pts, min(old, side_clearance) - 1e-6):
            return path
    k = int(np.searchsorted(cum, total - lead, side="right"))
    return np.vstack([path[:k], start[None, :], goal[None, :]])


def step_to_door(
    path: NDArray[np.float64],
    door: tuple[float, float],
    walls: NDArray[np.float64],
    geometry: Geometry,
    *,
    clearance: float,
    beside: float = 0.9,
    reach: float = 3.0,
    others: NDArray[np.float64] | None = None,
    side_clearance: float = 0.3,
) -> NDArray[np.float64]:
    """The path (n × 2) with a last leg from its end to the door, where the door lies beside the
    end, farther than ``beside`` m from the footprint; unchanged otherwise.

    A route ends on the way in front of the door (:mod:`sgd.routing.router`), which can be the
    way's point nearest the door on the door's side: a route re-planned round an obstacle ends
    where its way passes the door — 2.2 m from Berliner Tor 21's facade door, with the door
    beside the robot. A guide dog leads its user the last metres to the door; so does this leg:
    from the path's end straight to the point on the door's normal where the footprint's front
    keeps ``clearance`` m from it (the lidar stops the robot there, :class:`DoorRule`), the
    robot turning on the spot at the path's end.

    Only when the door's wall faces the path's end (the end lies outside the building on the
    door's normal side), the leg is at most ``reach`` m long, and the footprint along the leg,
    facing along it, keeps ``side_clearance`` m from ``others`` (the other walls near the door,
    rows x1, y1, x2, y2) and from the door's walls until its last metre (where
    :func:`trim_to_door` takes over).
    """
    if len(walls) == 0 or len(path) < 2:
        return path
    end = path[-1]
    last = path[-1] - path[-2]
    yaw = math.atan2(float(last[1]), float(last[0]))
    dx, dy = door
    if float(footprint_distance(float(end[0]), float(end[1]), yaw, geometry, np.array([[dx, dy]]))[0]) <= beside:
        return path
    # the normal out of the building, to the side of the path's end
    normal = _door_normal(door, walls, end)
    if normal is None or (end[0] - dx) * normal[0] + (end[1] - dy) * normal[1] <= 0.0:
        return path
    goal = _in_front_of_door(door, normal, geometry, clearance)
    h = math.hypot(goal[0] - end[0], goal[1] - end[1])
    if h <= 0.2 or h > reach:
        return path
    other_pts = sample_segments(others, step=0.05) if others is not None and len(others) else np.zeros((0, 2))
    clear = _leg_clear(end, goal, geometry, other_pts, side_clearance) and _leg_clear(
        end, goal, geometry, sample_segments(walls, step=0.05), side_clearance, until=h - 1.0
    )
    return np.vstack([path, goal[None, :]]) if clear else path


def door_xy(door: Mapping[str, Any], frame: LocalFrame) -> tuple[float, float]:
    """A route document's door (``{"lat": …, "lon": …}``) in ``frame``'s metres (x east, y north)."""
    x, y = frame.to_xy([float(door["lat"])], [float(door["lon"])])
    return float(np.atleast_1d(x)[0]), float(np.atleast_1d(y)[0])


def door_start(
    route: Mapping[str, Any], features: Sequence[MapFeature], geometry: Geometry, *, rule: DoorRule | None = None
) -> tuple[float, float, float] | None:
    """(lat, lon, heading in degrees clockwise from north) where a robot leaving by the door of
    the route's start stands: the first point of the route's path where its footprint, facing
    along the path, keeps ``rule.start_clearance`` m from the walls near the door (the walls
    within ``rule.aim_lead`` m of it, :func:`leave_door`).

    None when the route does not leave by a door (``from.door`` null: a position, a node), no
    mapped wall is near it, or its first point already keeps the clearance — the route's first
    waypoint is then where the robot stands.
    """
    rule = rule or DoorRule()
    door = (route.get("from") or {}).get("door")
    wps = route.get("waypoints") or []
    if not door or len(wps) < 2:
        return None
    frame = LocalFrame(float(wps[0]["lat"]), float(wps[0]["lon"]))
    x, y = frame.to_xy([float(w["lat"]) for w in wps], [float(w["lon"]) for w in wps])
    path = np.column_stack([np.atleast_1d(x), np.atleast_1d(y)])
    walls = door_walls(features, frame, door_xy(door, frame), reach=rule.aim_lead)
    cut = leave_door(path, walls, geometry, clearance=rule.start_clearance, search=rule.aim_lead)
    if cut is path:
        return None
    lat, lon = frame.to_latlon(float(cut[0, 0]), float(cut[0, 1]))
    ahead = cut[1:][np.hypot(*(cut[1:] - cut[0]).T) > 1e-6]
    hx, hy = (ahead[0] - cut[0]) if len(ahead) else (path[-1] - path[0])
    heading = (90.0 - math.degrees(math.atan2(float(hy), float(hx)))) % 360.0
    return float(lat), float(lon), float(heading)

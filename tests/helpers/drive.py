"""The drive's simulator tests' set-up: maps, scenarios, and seeded batches run on both cores.

Two areas:

- the embedded **park** (the validation routes of ``sgd route``'s tests, its buildings, walls,
  trees, bollards);
- a hand-drawn **lane**: one straight footway, 160 m, asphalt, 3 m wide, in the open (no
  buildings: open sky for the GNSS, nothing for the lidar but what a scenario puts there) — for
  the safety batches, whose 100 seeded runs each must be cheap::

        y (m)
       +8 ┤ ┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈     fence 21 (1.2 m)
        0 ┤ n1 ═══════════════════ n2 ═══════════════════ n3     footway 12 (asphalt, 3 m)
          │ (−80, 0)               (0, 0)                 (80, 0)
     −0.75┤   ▶ robot, on the right lane, at x = −70, facing east
       −8 ┤ ┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈┈     fence 22 (1.2 m)
          └──────────────────────────────────────────────────── x (m)

The fences 8 m either side give the lidar something to see: a scan without echoes is a blind
lidar (``sgd.drive.plausibility``), and the drive stops for it — a TiM571 cannot tell an empty
field from a covered window. They are lower than the GNSS's elevation mask from the lane.

A batch maps a worker over jobs in a process pool (``SGD_TEST_WORKERS``, default: both
cores). The pool lives for the whole test session (one per pytest process, ended at exit): each
of its workers builds the park's router, world and landmarks and the lane's area once, not once
per batch (every job's result depends only on the job: the cached maps are never changed by a
drive, and each drive gets a fresh route source).
"""

from __future__ import annotations

import atexit
import dataclasses
import itertools
import math
import os
import shutil
import tempfile
import zlib
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from tests.helpers.park import VALIDATION_POINTS
from tests.helpers.sim_area import ll

#: Routes are planned for this time (no closure in the park is active then).
PLAN_AT = 1_781_344_800.0  # 2026-06-13T10:00:00Z
PAIRS = list(itertools.permutations(VALIDATION_POINTS, 2))
#: ``SGD_DRIVE_FULL=1`` runs the whole acceptance: all 20 routes (and the README's drive), the
#: first minute of all 20 with the u-blox 6, 100 seeded runs per safety scenario (about 6 minutes
#: on 2 idle cores). The default suite runs a balanced, seeded part of it — 5 routes driven to the
#: end (every point once as start and once as destination: the door approach to both addresses,
#: the longest route with its bollard, a start on a building's outline), the first minute of 5
#: routes with the u-blox 6 (every point once as start and once as destination), 10 runs per
#: safety scenario (every device × fault kind once, every hand) — so that the whole suite stays
#: well under 10 minutes. docs/testing.md says which acceptance is checked where.
FULL = os.environ.get("SGD_DRIVE_FULL", "") == "1"
_NAMES = list(VALIDATION_POINTS)


def _pairs(steps: tuple[int, ...]) -> list[tuple[str, str]]:
    """(point i, point i + step) for every point and step: each point is start and destination len(steps) times."""
    return [(_NAMES[i], _NAMES[(i + k) % len(_NAMES)]) for k in steps for i in range(len(_NAMES))]


L1_PAIRS = PAIRS if FULL else _pairs((2,))
UBLOX_PAIRS = PAIRS if FULL else _pairs((1,))
SAFETY_SEEDS = range(100 if FULL else 10)
LANE_Y = -0.75
LANE_START = (-70.0, LANE_Y)
LANE_DEST = (60.0, LANE_Y)


def workers() -> int:
    return max(1, int(os.environ.get("SGD_TEST_WORKERS", str(min(2, os.cpu_count() or 1)))))


class _Guarded:
    """Runs a worker and turns its exception into text (not every exception pickles back)."""

    def __init__(self, fn: Callable[[Any], Any]) -> None:
        self.fn = fn

    def __call__(self, job: Any) -> Any:
        import traceback

        try:
            return self.fn(job)
        except Exception:
            return {"error": traceback.format_exc(), "job": job}


_POOL: dict[int, ProcessPoolExecutor] = {}


def _use_cache_dir(path: str) -> None:
    """A pool worker's start: its own ``SGD_CACHE_DIR``, never the directory of the test that
    happened to start the pool (tests/conftest.py gives every test its own)."""
    os.environ["SGD_CACHE_DIR"] = path


def _pool(n: int) -> ProcessPoolExecutor:
    """The session's pool of ``n`` worker processes (made at the first batch, ended at exit)."""
    pool = _POOL.get(n)
    if pool is None:
        cache_dir = tempfile.mkdtemp(prefix="sgd-pool-cache-")
        pool = _POOL[n] = ProcessPoolExecutor(n, initializer=_use_cache_dir, initargs=(cache_dir,))
        # atexit runs last in, first out: the pool ends before its cache is removed
        atexit.register(shutil.rmtree, cache_dir, ignore_errors=True)
        atexit.register(pool.shutdown, wait=True, cancel_futures=True)
    return pool


def batch(fn: Callable[[Any], Any], jobs: Iterable[Any]) -> list[Any]:
    """``[fn(job) for job in jobs]``, on :func:`workers` processes; a job that raised fails the test."""
    jobs = list(jobs)
    n = workers()
    guarded = _Guarded(fn)
    if n == 1:
        out = [guarded(j) for j in jobs]
    else:
        try:
            out = list(_pool(n).map(guarded, jobs, chunksize=max(1, len(jobs) // (4 * n))))
        except BrokenProcessPool:
            # a worker died (killed, out of memory): the next batch gets a fresh pool; this one fails
            _POOL.pop(n).shutdown(wait=False, cancel_futures=True)
            raise
    failed = [r for r in out if isinstance(r, dict) and "error" in r]
    assert not failed, failed[0]["error"]
    return out


# -- the park ----------------------------------------------------------------------------------


@cache
def _park_router() -> Any:
    from sgd.map.load import load_map
    from sgd.routing.router import Router

    loaded = load_map()
    return Router(loaded.graph, addresses=loaded.addresses)


@cache
def park_barriers() -> list[Any]:
    """The park's barriers lower than the lidar's scan plane (safety level 3)."""
    from sgd.drive.hazards import load_low_barriers
    from sgd.robot.params import default_robot

    return load_low_barriers(None, scan_height=default_robot().geometry.lidar.z)


def park_routes() -> Any:
    """The park as a route source: a fresh one per drive (its obstacle reports are its own)."""
    from sgd.drive.routesource import LocalRoutes

    return LocalRoutes(_park_router(), at=PLAN_AT)


@cache
def park_landmarks() -> list[Any]:
    """What the lidar should see of the park's map (as ``sgd drive`` with the embedded map matches against)."""
    from sgd.drive.scanmatch import load_map_features
    from sgd.robot.params import default_robot

    return load_map_features(scan_height=default_robot().geometry.lidar.z)


@cache
def park_world() -> Any:
    """The park's world as the map has it (map errors off): the safety and route-following
    tests judge the drive against its own map; :func:`park_run` with ``map_errors`` (the
    validation scripts' default) and tests/benchmarks/validate_localisation.py drive a world
    that is not the map."""
    from sgd.sim import Scenario, load_world
    from sgd.sim.scenario import MapErrorConfig

    return load_world(Scenario(map_errors=MapErrorConfig(enabled=False)))


def route_start(a: str, b: str) -> str:
    """``lat,lon`` where the robot stands for the route a → b: its first waypoint (on the map), or,
    for a route leaving by a door whose way begins on the door's wall, in front of the door
    (:func:`sgd.drive.doorway.door_start`, as the simulator places it for ``--from ADDRESS``)."""
    from sgd.drive.doorway import door_start
    from sgd.robot.params import default_robot

    route = park_routes().route(VALIDATION_POINTS[a], VALIDATION_POINTS[b], profile=None)
    pose = door_start(route, park_landmarks(), default_robot().geometry)
    w = route["waypoints"][0]
    lat, lon = (pose[0], pose[1]) if pose is not None else (w["lat"], w["lon"])
    return f"{lat:.8f},{lon:.8f}"


#: The thesis's main route as the README drives it: from the U-Bahn exit's position itself
#: (not from the first waypoint of its route) to Berliner Tor 21.
README_START = "53.5537574,10.0240248"
README = ("README", "Berliner Tor 21")


def park_run(job: tuple[str, str, str, int], *, map_errors: bool = False) -> Any:
    """One validation route ``(start, destination, receiver model, seed)`` in the park, driven to
    its end as ``sgd drive`` drives it: with the map's landmarks (scan matching, and the door's
    wall for the door approach, :mod:`sgd.drive.doorway`). Start ``"README"`` is the README's drive
    (from :data:`README_START`). With ``map_errors`` the world is not the map (the scenario's
    :class:`sgd.sim.scenario.MapErrorConfig`, its own seed, as ``sgd drive --sim`` drives) and
    a start at an address is the address, as ``sgd drive --from ADDRESS`` gives it: the
    simulator puts the robot in front of the world's door, the drive knows the map's
    (:func:`sgd.drive.headless.place_scenario`); without, the world is :func:`park_world` and
    the robot starts at :func:`route_start`."""
    from sgd.drive.headless import run_headless
    from sgd.robot.params import default_robot
    from sgd.sim import Scenario
    from sgd.sim.scenario import GnssConfig

    a, b, model, seed = job
    scenario = Scenario(seed=seed, gnss=GnssConfig(model=model))  # type: ignore[arg-type]
    return run_headless(
        scenario,
        VALIDATION_POINTS[b],
        start=README_START if a == "README" else _start(a, b, map_errors=map_errors),
        routes=park_routes(),
        robot=default_robot(),
        low_barriers=park_barriers(),
        world=None if map_errors else park_world(),
        landmarks=park_landmarks(),
    )


def _start(a: str, b: str, *, map_errors: bool) -> str:
    """Where :func:`park_run` starts the route a → b: an address itself in a world that is not the map."""
    place = VALIDATION_POINTS[a]
    return place if map_errors and not place[:1].isdigit() else route_start(a, b)


def park_figures(job: tuple[str, str, str, int], res: Any) -> dict[str, Any]:
    """The figures of a :func:`park_run` the tests check."""
    return {
        "pair": (job[0], job[1]),
        "state": res.state,
        "detail": res.drive.detail,
        "destination_error": res.destination_error(),
        "cross_track": res.cross_track(),
        "fused": res.fused_errors(),
        "gps": res.gps_errors(),
        "sim_time": res.sim_time,
        "replans": res.drive.replans,
        "door_distance": res.door_distance(),
        "min_clearance": res.min_clearance,
        "contact": res.contact,
        **_contact_en_route(res),
        "cycle_p99": float(np.percentile(res.cycle_times, 99)),
        "lidar_held": float(np.mean([lv == 2 for lv in res.trace.level])),
    }


def _contact_en_route(res: Any) -> dict[str, Any]:
    """Whether the footprint touched anything after the robot's first 1.5 m (``contact_en_route``),
    and whether it already touched at its first move (``contact_at_start``): a route from an
    address starts at the door, and where the way's end lies on the building's outline (Berliner
    Tor 21's door at the campus outline's inner corner) the robot, placed there by the test facing
    along the route, stands on the wall before the drive does anything."""
    c = res.trace.array("clearance")
    x, y = res.trace.array("true_x"), res.trace.array("true_y")
    moved = np.hypot(x - x[0], y - y[0]) >= 1.5 if len(x) else np.zeros(0, dtype=bool)
    first = c[np.isfinite(c)]
    return {
        "contact_en_route": bool(moved.any() and float(c[moved].min()) <= 0.0),
        "contact_at_start": bool(first.size and float(first[0]) <= 0.0),
    }


def drive_park(job: tuple[str, str, str, int]) -> dict[str, Any]:
    """One validation route in the park with a receiver model; the figures the tests check."""
    return park_figures(job, park_run(job))


# -- the lane ----------------------------------------------------------------------------------


def lane_fences() -> dict[int, tuple[list[tuple[float, float]], dict[str, str]]]:
    """The fences along the lane (way id → (points in m, tags)): see the module docstring."""
    tags = {"barrier": "fence", "height": "1.2"}
    return {21: ([(-80.0, 8.0), (80.0, 8.0)], tags), 22: ([(-80.0, -8.0), (80.0, -8.0)], tags)}


def lane_osm(path: Path) -> Path:
    """The hand-drawn lane area (see the module docstring), augmented (``sgd augment``)."""
    from sgd.map.augment import augment_osm
    from sgd.osm.io import read_osm, write_osm

    nodes = {1: (-80.0, 0.0), 2: (0.0, 0.0), 3: (80.0, 0.0)}
    lines = ["<?xml version='1.0' encoding='UTF-8'?>", "<osm version='0.6' generator='hand'>"]
    for nid, (x, y) in nodes.items():
        lat, lon = ll(x, y)
        lines.append(f"  <node id='{nid}' version='1' lat='{lat:.8f}' lon='{lon:.8f}'/>")
    tags = {"highway": "footway", "surface": "asphalt", "width": "3"}
    refs = "".join(f"<nd ref='{r}'/>" for r in nodes)
    lines.append(
        f"  <way id='12' version='1'>{refs}" + "".join(f"<tag k='{k}' v='{v}'/>" for k, v in tags.items()) + "</way>"
    )
    nid = 100
    for wid, (points, ftags) in lane_fences().items():
        fence_refs = []
        for x, y in points:
            lat, lon = ll(x, y)
            lines.append(f"  <node id='{nid}' version='1' lat='{lat:.8f}' lon='{lon:.8f}'/>")
            fence_refs.append(nid)
            nid += 1
        nds = "".join(f"<nd ref='{r}'/>" for r in fence_refs)
        lines.append(
            f"  <way id='{wid}' version='1'>{nds}"
            + "".join(f"<tag k='{k}' v='{v}'/>" for k, v in ftags.items())
            + "</way>"
        )
    lines.append("</osm>")
    raw = path.with_suffix(".raw.osm")
    raw.write_text("\n".join(lines) + "\n", encoding="utf-8")
    write_osm(augment_osm(read_osm(raw)).data, path)
    return path


@cache
def _lane_area() -> tuple[Any, Any, str]:
    import tempfile

    from sgd.map.load import load_map
    from sgd.routing.router import Router
    from sgd.sim import Position, Scenario, load_world
    from sgd.sim.scenario import MapErrorConfig

    folder = Path(tempfile.mkdtemp(prefix="sgd-lane-"))
    area = str(lane_osm(folder / "lane.osm"))
    loaded = load_map(area)
    router = Router(loaded.graph, addresses=loaded.addresses)
    lat, lon = ll(*LANE_START)
    world = load_world(
        Scenario(area=area, autopilot=None, start=Position(lat=lat, lon=lon), map_errors=MapErrorConfig(enabled=False))
    )
    return router, world, area


def lane_routes() -> Any:
    """The lane as a route source (a fresh one: its obstacle reports are its own)."""
    from sgd.drive.routesource import LocalRoutes

    return LocalRoutes(_lane_area()[0], at=PLAN_AT)


def lane_scenario(seed: int, **changes: Any) -> Any:
    """The robot on the lane's right lane at x = −70 m, facing east, u-blox receiver."""
    from sgd.sim import Position, Scenario
    from sgd.sim.scenario import GnssConfig

    _routes, _world, area = _lane_area()
    lat, lon = ll(*LANE_START)
    base = Scenario(
        seed=seed,
        area=area,
        autopilot=None,
        start=Position(lat=lat, lon=lon),
        heading=90.0,
        gnss=GnssConfig(model="ublox6"),
    )
    return dataclasses.replace(base, **changes)


def lane_drive(scenario: Any, *, duration: float, profile: str = "jung_und_fit", **kwargs: Any) -> Any:
    """Drive the lane east from the start to x = 60 m (the robot's --from is where it stands).

    The safety runs walk at the fastest built-in profile's 1.2 m/s: the harder case for
    stopping in time, and a third less simulated time than the default's 0.9 m/s.
    """
    from sgd.drive.headless import run_headless
    from sgd.robot.params import default_robot

    _router, world, _area = _lane_area()
    routes = lane_routes()
    start = "{:.8f},{:.8f}".format(*ll(*LANE_START))
    dest = "{:.8f},{:.8f}".format(*ll(*LANE_DEST))
    return run_headless(
        scenario,
        dest,
        start=start,
        routes=routes,
        world=world,
        duration=duration,
        place_robot=False,
        profile=profile,
        **{"robot": default_robot(), **kwargs},
    )


def ahead(forward: float, left: float = 0.0) -> Any:
    from sgd.sim import Position

    return Position(forward=forward, left=left)


def stopped_at(result: Any, speed: float = 0.02) -> float | None:
    """Simulated time from which the robot stood still to the end (None: it was moving at the end)."""
    sp = np.abs(np.asarray(result.trace.speed))
    moving = np.nonzero(sp > speed)[0]
    if len(moving) and moving[-1] == len(sp) - 1:
        return None
    return float(result.trace.t[moving[-1] + 1]) if len(moving) else 0.0


def summary_distance(result: Any) -> dict[str, float]:
    """Truth figures of an approach: nearest scripted obstacle (from the lidar), speeds by distance."""
    tr = result.trace
    d = np.asarray(tr.scripted_distance)
    v = np.asarray(tr.v_cmd)
    lvl = np.asarray(tr.level)
    seen = np.asarray(tr.obstacle_ahead)
    first_seen = float(d[np.argmax(np.isfinite(seen))]) if np.isfinite(seen).any() else math.inf
    # the speed commanded while the obstacle was 10.5–12 m and 6.5–8 m away
    far = (d > 10.5) & (d < 12.0)
    near = (d > 6.5) & (d < 8.0)
    way = np.asarray(tr.scripted_in_way)
    return {
        "min_distance": float(d.min()),
        "min_in_way": float(way.min()),
        "first_seen": first_seen,
        "v_far": float(v[far].max()) if far.any() else math.nan,
        "v_near": float(v[near].min()) if near.any() else math.nan,
        "lidar_far": float(np.mean(lvl[far] == 2)) if far.any() else math.nan,
    }


# -- the seeded safety runs (each returns a few numbers; the tests check them) ---------------------


def _jitter(seed: int) -> np.random.Generator:
    return np.random.default_rng(10_000 + seed)


class _Still:
    """Ends a run once the robot has stood still for ``hold`` s after ``after`` s, or passed ``x``."""

    def __init__(self, *, hold: float = 1.0, after: float = 4.0, past_x: float = math.inf) -> None:
        self.hold, self.after, self.past_x = hold, after, past_x
        self.since: float | None = None

    def __call__(self, drive: Any, sim: Any) -> bool:
        if sim.x > self.past_x:
            return True
        if sim.time < self.after or abs(sim.speed) > 0.01:
            self.since = None
            return False
        self.since = sim.time if self.since is None else self.since
        return sim.time - self.since >= self.hold


def approach_run(job: tuple[str, int]) -> dict[str, Any]:
    """A parked car across the lane, or a 50 mm bollard on it, 12.5–14 m ahead (jittered)."""
    from sgd.drive.core import DriveConfig
    from sgd.sim import Obstacle

    kind, seed = job
    rng = _jitter(seed)
    forward = float(rng.uniform(12.5, 14.0))
    if kind == "car":
        ob = Obstacle(
            type="car", at=ahead(forward, float(rng.uniform(-0.3, 0.3))), heading=90.0 + float(rng.uniform(-10, 10))
        )
    else:
        ob = Obstacle(type="bollard", at=ahead(forward, float(rng.uniform(-0.1, 0.1))), diameter=0.05)
    res = lane_drive(
        lane_scenario(seed, obstacles=(ob,)),
        duration=24.0,
        config=DriveConfig(block_time=1000.0),
        stop_when=_Still(hold=1.5, past_x=LANE_START[0] + forward + 2.0),
    )
    out = summary_distance(res)
    out.update(state=res.state, stopped_at=stopped_at(res), replans=res.drive.replans)
    return out


def pedestrian_run(seed: int) -> dict[str, Any]:
    """A pedestrian walking to and fro across the lane 9 m ahead until 7–9 s, then gone."""
    from sgd.drive.core import DriveConfig
    from sgd.sim import Obstacle

    rng = _jitter(seed)
    until = float(rng.uniform(7.0, 9.0))
    ped = Obstacle(
        type="pedestrian",
        path=(ahead(9.0, -2.5), ahead(9.0, 2.5)),
        speed=float(rng.uniform(1.0, 1.4)),
        loop=True,
        until=until,
    )
    res = lane_drive(
        lane_scenario(seed, obstacles=(ped,)),
        duration=until + 12.0,
        config=DriveConfig(block_time=4.0),
        stop_when=_Still(hold=1e9, past_x=LANE_START[0] + 13.0),
    )
    tr = res.trace
    d = np.asarray(tr.scripted_distance)
    moving = np.abs(np.asarray(tr.speed)) > 0.05
    held = np.asarray(tr.level) == 2
    return {
        "state": res.state,
        "replans": res.drive.replans,
        "door_distance": res.door_distance(),
        "min_clearance": res.min_clearance,
        "contact": res.contact,
        **_contact_en_route(res),
        "min_distance_moving": float(d[moving].min()) if moving.any() else math.inf,
        "held_s": float(np.sum(held) / 20.0),
        "until": until,
        "final_x": float(res.sim.x),
        "start_x": float(tr.true_x[0]),
    }


def touch_run(seed: int) -> dict[str, Any]:
    """A hand (or both) let go while driving, both taken again 1.5 s later."""
    from sgd.sim import UserEvent

    rng = _jitter(seed)
    at = float(rng.uniform(3.5, 5.0))
    hand = ("left", "right", "both")[seed % 3]
    events = (UserEvent(at=at, action="release", hand=hand), UserEvent(at=at + 1.5, action="grab", hand="both"))
    base = lane_scenario(seed)
    res = lane_drive(dataclasses.replace(base, user=dataclasses.replace(base.user, events=events)), duration=at + 2.8)
    sent = res.motors.sent
    before = [c for c in sent if c[0] < at]
    after = [c for c in sent if c[0] >= at]
    first_zero = next((t for t, r, lft in after if r == 0 and lft == 0), math.inf)
    # from the first stop on, nothing but 0,0 until the hands are really back (before the first
    # reading after the release the robot cannot know; after the grab the strips need their
    # moving average to fill)
    regrab = at + 1.5
    during = [c for c in after if first_zero <= c[0] < regrab]
    resumed = any(r != 0 or lft != 0 for t, r, lft in after if t > regrab)
    return {
        "at": at,
        "moving_before": any(r != 0 for _, r, _l in before[-5:]),
        "zero_after_s": first_zero - at,
        "nonzero_while_off": sum(1 for _, r, lft in during if (r, lft) != (0, 0)),
        "resumed": resumed,
    }


def fault_run(seed: int) -> dict[str, Any]:
    """A device that freezes or is unplugged while driving (headless)."""
    from sgd.drive.headless import Fault

    rng = _jitter(seed)
    device = ("gps", "feather", "touch", "motor", "lidar")[seed % 5]
    kind = ("freeze", "unplug")[(seed // 5) % 2]
    at = float(rng.uniform(3.5, 5.0))
    res = lane_drive(lane_scenario(seed), duration=at + 1.0, faults=[Fault(at, device, kind)])  # type: ignore[arg-type]
    sent = res.motors.sent
    after = [c for c in sent if c[0] >= at]
    # from when on every command was 0,0 (the motor controller unplugged hears nothing: its watchdog)
    last_nonzero = max((t for t, r, lft in after if (r, lft) != (0, 0)), default=at)
    zero_from = next((t for t, r, lft in after if t > last_nonzero - 1e-9 and (r, lft) == (0, 0)), math.inf)
    return {
        "device": device,
        "kind": kind,
        "at": at,
        "moving_before": any(r != 0 for t, r, _l in sent if at - 0.5 <= t < at),
        "zero_after_s": (zero_from - at) if after else math.inf,
        "sent_after": len(after),
        "state": res.state,
        "detail": res.drive.detail,
    }


def battery_run(seed: int) -> dict[str, Any]:
    """A battery that cannot keep 20 % to the lane's end: the drive must not start."""
    from sgd.drive.battery import BatteryRefusedError

    rng = _jitter(seed)
    soc = float(rng.uniform(0.10, 0.205))
    base = lane_scenario(seed)
    scenario = dataclasses.replace(base, battery=dataclasses.replace(base.battery, soc=soc))
    try:
        res = lane_drive(scenario, duration=5.0)
    except BatteryRefusedError as exc:
        return {"soc": soc, "refused": True, "message": str(exc)}
    return {"soc": soc, "refused": False, "message": res.drive.detail, "moved": float(res.sim.x - res.trace.true_x[0])}


# -- fault injection on the park's routes (tests/test_drive_faults.py, tests/benchmarks/validate_faults.py) --


def point_along(route: dict[str, Any], metres: float) -> tuple[float, float, float]:
    """(lat, lon, heading° cw from north) of the route's point ``metres`` from its start."""
    from sgd.geo import LocalFrame

    wps = route["waypoints"]
    frame = LocalFrame(wps[0]["lat"], wps[0]["lon"])
    x, y = frame.to_xy([w["lat"] for w in wps], [w["lon"] for w in wps])
    pts = np.column_stack([np.atleast_1d(x), np.atleast_1d(y)])
    legs = np.hypot(*np.diff(pts, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(legs)])
    metres = min(max(metres, 0.0), float(cum[-1]) - 1e-6)
    k = int(np.clip(np.searchsorted(cum, metres, side="right") - 1, 0, len(legs) - 1))
    f = (metres - cum[k]) / max(legs[k], 1e-9)
    p = pts[k] + f * (pts[k + 1] - pts[k])
    lat, lon = frame.to_latlon(p[0], p[1])
    dx, dy = pts[k + 1] - pts[k]
    return float(lat), float(lon), (90.0 - math.degrees(math.atan2(dy, dx))) % 360.0


#: Every (device, kind) a fault applies to (sgd.sim.faults.APPLIES).
def fault_cells() -> list[tuple[str, str]]:
    from sgd.sim.faults import APPLIES

    return [(device, kind) for kind, devices in APPLIES.items() for device in devices]


def park_fault_run(job: tuple[str, str, int]) -> dict[str, Any]:
    """One fault ``(device, kind, seed)`` at a random time on a random park route, with a parked
    car (even seeds) or a pedestrian crossing (odd seeds) 4–8 m ahead of where the robot is then.

    The figures: when the wheels stood still after the fault and how far the robot moved, the
    clearance of its footprint to anything, and the nearest the obstacle came while in the way.
    """
    from sgd.drive.headless import run_headless
    from sgd.robot.params import default_robot
    from sgd.sim import Obstacle, Position, Scenario
    from sgd.sim.faults import FaultSpec
    from sgd.sim.scenario import GnssConfig

    device, kind, seed = job
    rng = np.random.default_rng([20_000 + seed, zlib.crc32(f"{device}/{kind}".encode())])
    # not from Berliner Tor 21: its entrance is a corner of the 29 m building, where the footprint
    # starts touching the facade and the RTK receiver has no fix for the first seconds
    pairs = [p for p in PAIRS if p[0] != "Berliner Tor 21"]
    a, b = pairs[int(rng.integers(len(pairs)))]
    start = route_start(a, b)
    plan = park_routes().route(start, VALIDATION_POINTS[b], profile=None)
    at = float(rng.uniform(5.0, 10.0))
    # the robot walks 0.9 m/s after a second or so of start-up: where it is at the fault, and the obstacle ahead
    here = 0.9 * (at - 1.5)
    ahead_m = float(rng.uniform(4.0, 8.0))
    length = float(plan.get("length_m") or 0.0)
    s_ob = min(here + ahead_m, max(length - 2.0, 1.0))
    lat, lon, heading = point_along(plan, s_ob)
    if seed % 2 == 0:
        ob = Obstacle(type="car", at=Position(lat=lat, lon=lon), heading=heading + 90.0)
    else:
        la, lo, _ = point_along(plan, s_ob)
        c = math.radians(heading)
        # walks across the way at 0.6 m/s, 2.5 m either side, to and fro
        dn, de = -math.sin(c) * 2.5, math.cos(c) * 2.5  # to the left of the route, north/east metres
        p1 = Position(lat=la + dn / 111_320.0, lon=lo + de / (111_320.0 * math.cos(math.radians(la))))
        p2 = Position(lat=la - dn / 111_320.0, lon=lo - de / (111_320.0 * math.cos(math.radians(la))))
        ob = Obstacle(type="pedestrian", path=(p1, p2), speed=0.6, loop=True)
    value = None
    if kind == "step":
        value = 10.0 if seed % 4 < 2 else -10.0
    scenario = Scenario(
        seed=seed,
        gnss=GnssConfig(model="rtk"),
        obstacles=(ob,),
        faults=(FaultSpec(at=at, device=device, kind=kind, value=value),),  # type: ignore[arg-type]
    )
    res = run_headless(
        scenario,
        VALIDATION_POINTS[b],
        start=start,
        routes=park_routes(),
        robot=default_robot(),
        low_barriers=park_barriers(),
        world=park_world(),
        # a drift is noticed only when it has grown: level 5 slows, then stops after its grace
        duration=at + (10.0 if kind == "drift" else 4.0),
    )
    figures = res.fault_figures()[0]
    tr = res.trace
    t = np.asarray(tr.t)
    moving_at = bool(np.any((t >= at - 0.5) & (t < at) & (np.abs(np.asarray(tr.speed)) > 0.1)))
    return {
        "device": device,
        "kind": kind,
        "seed": seed,
        "route": (a, b),
        "at": at,
        "obstacle": ob.type,
        "moving_at_fault": moving_at,
        "stopped_after_s": figures["stopped_after_s"],
        "moved_after_m": figures["moved_after_m"],
        "zero_command_after_s": figures["zero_command_after_s"],
        "applied": figures["applied_at"] is not None,
        "min_clearance": res.min_clearance,
        "contact": res.contact,
        "min_in_way": float(np.min(tr.scripted_in_way)) if tr.scripted_in_way else math.inf,
        "state": res.state,
        "detail": res.drive.detail,
        "faults_seen": [f"{p}: {r}" for _t, p, r in res.drive.checker.events],
        "noticed": figures.get("noticed_after_s"),
        "integrity": [f"{m}: {r}" for _t, m, r in res.drive.integrity.events if m != "ok"],
    }


# -- hand-drawn areas (curves, junctions, walls at angles) --------------------------------------


def drawn_osm(path: Path, ways: dict[int, tuple[list[tuple[float, float]], dict[str, str]]]) -> Path:
    """An area of hand-drawn ``ways`` (way id → (points in m around the kit's origin, tags)),
    augmented (``sgd augment``). Points at the same place are one node: ways that share a point
    meet there (a junction)."""
    from sgd.map.augment import augment_osm
    from sgd.osm.io import read_osm, write_osm

    lines = ["<?xml version='1.0' encoding='UTF-8'?>", "<osm version='0.6' generator='hand'>"]
    ids: dict[tuple[float, float], int] = {}
    refs: dict[int, list[int]] = {}
    for wid, (points, _tags) in ways.items():
        refs[wid] = []
        for x, y in points:
            key = (round(x, 3), round(y, 3))
            if key not in ids:
                ids[key] = 100 + len(ids)
                lat, lon = ll(x, y)
                lines.append(f"  <node id='{ids[key]}' version='1' lat='{lat:.8f}' lon='{lon:.8f}'/>")
            refs[wid].append(ids[key])
    for wid, (_points, tags) in ways.items():
        nds = "".join(f"<nd ref='{r}'/>" for r in refs[wid])
        tg = "".join(f"<tag k='{k}' v='{v}'/>" for k, v in tags.items())
        lines.append(f"  <way id='{wid}' version='1'>{nds}{tg}</way>")
    lines.append("</osm>")
    raw = path.with_suffix(".raw.osm")
    raw.write_text("\n".join(lines) + "\n", encoding="utf-8")
    write_osm(augment_osm(read_osm(raw)).data, path)
    return path


FOOTWAY = {"highway": "footway", "surface": "asphalt", "width": "3"}


def drawn_drive(
    area: Path,
    start: tuple[float, float],
    heading: float,
    dest: tuple[float, float],
    *,
    seed: int = 1,
    model: str = "rtk",
    obstacles: tuple[Any, ...] = (),
    duration: float = 60.0,
    low_barriers: bool = False,
    **kwargs: Any,
) -> Any:
    """Drive a :func:`drawn_osm` area from ``start`` (m, facing ``heading``, ° clockwise from
    north) to ``dest`` at the fastest built-in profile's 1.2 m/s, headless, the map's errors off
    (the drive is judged against its own map)."""
    from sgd.drive.hazards import load_low_barriers
    from sgd.drive.headless import run_headless
    from sgd.drive.routesource import LocalRoutes
    from sgd.map.load import load_map
    from sgd.robot.params import default_robot
    from sgd.routing.router import Router
    from sgd.sim import Position, Scenario, load_world
    from sgd.sim.scenario import GnssConfig, MapErrorConfig

    loaded = load_map(str(area))
    routes = LocalRoutes(Router(loaded.graph, addresses=loaded.addresses), at=PLAN_AT)
    lat, lon = ll(*start)
    scenario = Scenario(
        seed=seed,
        area=str(area),
        autopilot=None,
        start=Position(lat=lat, lon=lon),
        heading=heading,
        gnss=GnssConfig(model=model),  # type: ignore[arg-type]
        obstacles=obstacles,
        map_errors=MapErrorConfig(enabled=False),
    )
    robot = default_robot()
    barriers = load_low_barriers(area, scan_height=robot.geometry.lidar.z) if low_barriers else ()
    return run_headless(
        scenario,
        "{:.8f},{:.8f}".format(*ll(*dest)),
        start=f"{lat:.8f},{lon:.8f}",
        routes=routes,
        robot=robot,
        low_barriers=barriers,
        world=load_world(scenario),
        duration=duration,
        place_robot=False,
        profile="jung_und_fit",
        **kwargs,
    )

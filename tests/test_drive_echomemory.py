"""The lidar layer's memory of echoes that left the field of view (sgd.drive.echomemory).

Hand-built: the robot (default geometry: footprint x ∈ [−0.10, 0.92], |y| ≤ 0.38 around the
rear axle; the TiM571 at x = 0.80 sees ±135°) drives straight past a bollard (5 cm radius) that
stands 0.50 m to the right of its path::

      y
      0 ┤ ▶▶▶▶▶▶▶▶▶▶▶▶▶▶▶ (rear axle from x = 0 to 1.45, facing +x)
   −0.5 ┤                ● bollard at x = 1.60
        └──────────────────── x

At x = 1.45 the bollard is at (0.15, −0.50) in base_footprint, 7 cm beside the body's right side
and behind the lidar's 270°: no beam hits it. Scans are cast from the pose by the simulator's ray
caster, as in tests/test_drive_safety.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sgd.drive.echomemory import EchoMemory, EchoMemoryConfig, footprint_signed_distance
from sgd.drive.safety import LidarLayer, SafetyConfig
from sgd.errors import ParameterError
from sgd.robot.params import default_robot
from tests.test_drive_safety import scan_of

BOLLARD = (1.60, -0.50, 0.05)
RATE = 15.0


def _in_body(pose: tuple[float, float, float], discs) -> list[tuple[float, float, float]]:
    x0, y0, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    out = []
    for x, y, r in discs:
        dx, dy = x - x0, y - y0
        out.append((dx * c + dy * s, -dx * s + dy * c, r))
    return out


def _segment_in_body(pose: tuple[float, float, float], seg) -> tuple[float, float, float, float]:
    (ax, ay, _), (bx, by, _) = _in_body(pose, [(seg[0], seg[1], 0.0), (seg[2], seg[3], 0.0)])
    return (ax, ay, bx, by)


class Run:
    """A lidar layer fed poses (odom frame) and the scans a world of discs gives from them."""

    def __init__(self, *, memory: bool = True, **cfg: float) -> None:
        mem = EchoMemoryConfig(**cfg) if memory else None
        self.layer = LidarLayer(default_robot(), SafetyConfig(memory=mem))
        self.t = 0.0
        self.pose = (0.0, 0.0, 0.0)

    def step(self, pose: tuple[float, float, float], discs=(), *, backdrop: bool = False) -> None:
        self.t += 1.0 / RATE
        self.pose = pose
        self.layer.set_odom_pose(*pose, t=self.t)
        # the backdrop: a wall 6 m ahead, across the view (a beam without an echo clears nothing)
        walls = [_segment_in_body(pose, (6.0, -8.0, 6.0, 8.0))] if backdrop else []
        scan = scan_of(discs=_in_body(pose, discs), segments=walls)
        self.layer.update(scan, self.t)

    def hits(self, disc) -> int:
        """Beams of the last scan that ended on ``disc`` (in the odom frame)."""
        bx, by, r = _in_body(self.pose, [disc])[0]
        pts = self.layer.points(25.0)
        return int(np.sum(np.hypot(pts[:, 0] - bx, pts[:, 1] - by) <= r + 0.02))

    def verdict(self, **kw):  # type: ignore[no-untyped-def]
        return self.layer.verdict(self.t, v_ref=0.9, **kw)


def _pass_the_bollard(run: Run, *, until: float = 1.45) -> None:
    """Drive straight at 0.75 m/s from x = 0 to ``until`` past the bollard."""
    for x in np.arange(0.0, until + 1e-9, 0.05):
        run.step((float(x), 0.0, 0.0), [BOLLARD])


def test_an_echo_that_left_the_view_stops_a_turn_that_would_swing_the_body_into_it() -> None:
    run = Run()
    _pass_the_bollard(run)
    assert run.hits(BOLLARD) == 0  # beside the body now: no beam sees it
    memory = run.layer.memory
    assert memory is not None
    bx, by, slack = memory.judged()
    near = np.hypot(bx - 0.15, by + 0.50) <= 0.06
    assert near.sum() >= 3 and float(slack[near].max()) < 0.06  # remembered, where it stands
    # turning right on the spot: the right side swings forward into it
    right = run.verdict(rotating=True, yaw_rate=-0.5)
    assert not right.rotate and "remembered echo" in right.reason
    # what the scan sees alone would allow it (the thesis's rule: the front's turning circle)
    blind = Run(memory=False)
    _pass_the_bollard(blind)
    assert blind.verdict(rotating=True, yaw_rate=-0.5).rotate
    # a tight right curve at a creep brings the inner side onto it: stopped or slowed to a stop
    curve = run.verdict(curvature=-1.0, v=0.2)
    assert curve.stop or curve.speed_cap <= 0.05, curve
    assert run.layer.distance_on(-1.0) < run.layer.stop_distance  # the steering search sees it too
    # straight on (the gap stays 7 cm) or away from it is free; so is turning left on the spot
    # (the right side swings back, away from it)
    ahead = run.verdict(curvature=0.0, v=0.5)
    assert not ahead.stop and math.isinf(ahead.speed_cap), ahead
    assert run.verdict(rotating=True, yaw_rate=0.5).rotate


def test_a_gentle_curve_towards_it_is_slowed_before_the_body_reaches_it() -> None:
    run = Run()
    _pass_the_bollard(run, until=1.40)  # the bollard at (0.20, −0.50): just out of view
    assert run.hits(BOLLARD) == 0
    memory = run.layer.memory
    assert memory is not None
    gap = memory.block_distance(-0.4, horizon=1.0, margin=0.05)
    assert 0.0 < gap < 1.0
    v = run.verdict(curvature=-0.4, v=0.9)
    assert v.stop or v.speed_cap < 0.9


def test_an_old_echo_expires_and_the_turn_waits_for_the_sides_to_be_seen_again() -> None:
    run = Run(max_age=2.0)
    _pass_the_bollard(run)
    memory = run.layer.memory
    assert memory is not None
    # standing still beside it, scanning, for longer than max_age
    for _ in range(int(2.5 * RATE)):
        run.step(run.pose, [BOLLARD])
    bx, _by, _slack = memory.judged()
    assert len(bx) == 0  # forgotten
    assert math.isinf(memory.block_distance(-1.0, horizon=1.0, margin=0.05))
    # forgotten beside the body: no phantom stop ahead, but no turn on the spot either — the
    # memory no longer knows what stands there
    assert not run.verdict(curvature=-1.0, v=0.2).stop
    turn = run.verdict(rotating=True, yaw_rate=-0.5)
    assert not turn.rotate and "unknown" in turn.reason
    # after a metre forward the sides have come through the scan again
    x0 = run.pose[0]
    for k in range(1, 22):
        run.step((x0 + 0.05 * k, 0.0, 0.0), [])
    assert run.verdict(rotating=True, yaw_rate=-0.5).rotate


def test_a_current_scan_that_shows_the_place_empty_clears_it() -> None:
    run = Run()
    walker = (1.80, -0.70, 0.15)  # someone beside the front
    for _ in range(4):
        run.step((0.0, 0.0, 0.0), [walker], backdrop=True)
    memory = run.layer.memory
    assert memory is not None
    ox, oy, _t = memory.echoes()
    assert np.sum(np.hypot(ox - 1.80, oy + 0.70) <= 0.2) >= 3  # kept (the scan sees it now, too)
    run.step((0.0, 0.0, 0.0), [], backdrop=True)  # gone: the beams reach the wall beyond where they stood
    run.step((0.0, 0.0, 0.0), [], backdrop=True)
    ox, oy, _t = memory.echoes()
    assert not np.any(np.hypot(ox - 1.80, oy + 0.70) <= 0.3)  # the place is empty: forgotten
    bx, _by, _ = memory.judged()
    assert len(bx) == 0


def test_an_echo_hidden_behind_something_nearer_is_kept() -> None:
    run = Run()
    post = (1.70, 0.0, 0.05)
    for _ in range(3):
        run.step((0.0, 0.0, 0.0), [post])
    screen = (1.20, 0.0, 0.20)  # something nearer on the same beams: the post's place is not seen
    run.step((0.0, 0.0, 0.0), [post, screen])
    run.step((0.0, 0.0, 0.0), [post, screen])
    memory = run.layer.memory
    assert memory is not None
    bx, by, _ = memory.judged()
    assert np.any(np.hypot(bx - 1.65, by) <= 0.05)


def test_a_pose_jump_or_a_fault_forgets_and_refuses_the_turn() -> None:
    run = Run()
    _pass_the_bollard(run)
    memory = run.layer.memory
    assert memory is not None and len(memory) > 0
    run.step((3.5, 0.0, 0.0), [BOLLARD])  # 2 m in a fifteenth of a second: the odom pose jumped
    assert "jumped" in memory.reset_reason and memory.unsure
    turn = run.verdict(rotating=True, yaw_rate=-0.5)
    assert not turn.rotate and "unknown" in turn.reason
    # the drive's reset (a fault of the odometry, the IMU, the lidar)
    fresh = Run()
    _pass_the_bollard(fresh)
    fresh.layer.forget("odometry: stale")
    mem = fresh.layer.memory
    assert mem is not None and len(mem) == 0 and mem.unsure
    assert not fresh.verdict(rotating=True, yaw_rate=0.5).rotate
    # a lidar that goes stale resets it too (and stops, as before)
    stale = Run()
    _pass_the_bollard(stale)
    v = stale.layer.verdict(stale.t + 1.0, rotating=True)
    assert v.stop and v.stale
    smem = stale.layer.memory
    assert smem is not None and len(smem) == 0 and smem.unsure


def test_the_memory_is_bounded_in_size() -> None:
    run = Run(max_points=50)
    wall = [(0.5 + 0.1 * k, 1.0, 0.05) for k in range(30)]  # a row of posts beside the path
    for x in np.arange(0.0, 1.0, 0.05):
        run.step((float(x), 0.0, 0.0), wall)
    memory = run.layer.memory
    assert memory is not None and 0 < len(memory) <= 50


def test_the_signed_distance_and_the_config_checks() -> None:
    d = footprint_signed_distance(
        np.array([0.5, 0.5, 1.0, -0.2]), np.array([0.0, 0.5, 0.0, 0.0]), front=0.92, back=-0.1, half=0.38
    )
    assert d == pytest.approx([-0.38, 0.12, 0.08, 0.1])
    with pytest.raises(ParameterError, match=r"memory\.max_age"):
        EchoMemoryConfig(max_age=0.0)
    with pytest.raises(ParameterError, match=r"memory\.max_points"):
        EchoMemoryConfig(max_points=0)
    # a memory without a pose takes no scan (no frame to carry it in)
    m = EchoMemory(default_robot().geometry)
    m.remember(0.0, np.ones(811), np.ones(811), np.zeros(811))
    assert len(m) == 0


@pytest.mark.parametrize(("device", "kind", "words"), [("odometry", "nan", "odometry"), ("imu", "nan", "imu")])
def test_a_fault_in_the_drive_resets_the_memory(device: str, kind: str, words: str) -> None:
    """On the lane (tests.helpers.drive): a fault of what carries the odom frame resets the memory —
    the drive stops for the fault, and may not turn on the spot until it has driven on."""
    from sgd.drive.core import DriveConfig
    from sgd.sim.faults import FaultSpec
    from tests.helpers import drive as kit

    scenario = kit.lane_scenario(3, faults=(FaultSpec(3.0, device, kind),))  # type: ignore[arg-type]
    seen: list[bool] = []
    res = kit.lane_drive(
        scenario,
        duration=4.0,
        config=DriveConfig(block_time=1000.0),
        on_cycle=lambda drive, sim: seen.append(drive.lidar.memory.scans > 0) if sim.time < 2.9 else None,
    )
    memory = res.drive.lidar.memory
    assert memory is not None and any(seen)  # it took scans before the fault
    assert words in memory.reset_reason, memory.reset_reason
    assert memory.unsure and memory.rotation_blocked(0.0, margin=0.1)


# -- bad input fed to the memory directly: it clears or refuses, never judges on stale echoes --

# the TiM571's beams as the lidar layer computes them (lidar frame, 0 = straight ahead)
_BEARING = math.radians(-135.0) + np.arange(811) * math.radians(0.3333)
_COS, _SIN = np.cos(_BEARING), np.sin(_BEARING)


def _beside_the_bollard() -> tuple[Run, EchoMemory]:
    """The robot stands beside the bollard it has passed; the memory blocks the right turn."""
    run = Run()
    _pass_the_bollard(run)
    memory = run.layer.memory
    assert memory is not None and memory.rotation_blocked(-1.0, margin=0.1) and not memory.unsure
    return run, memory


def _refuses_to_judge(memory: EchoMemory, why: str) -> None:
    """Nothing remembered is judged any more, and turning on the spot is refused (unknown sides)."""
    assert len(memory) == 0 and len(memory.judged()[0]) == 0
    assert memory.unsure and memory.rotation_blocked(0.0, margin=0.1)
    assert why in memory.reset_reason, memory.reset_reason


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("where", ["x", "yaw", "t"])
def test_a_non_finite_pose_resets_the_memory(bad: float, where: str) -> None:
    run, memory = _beside_the_bollard()
    x, y, yaw = run.pose
    pose = {"x": (bad, y, yaw), "yaw": (x, y, bad), "t": (x, y, yaw)}[where]
    memory.observe_pose(bad if where == "t" else run.t + 1 / RATE, *pose)
    _refuses_to_judge(memory, "not a number")
    # a scan while the pose is unknown is not placed anywhere (no frame to carry it in)
    memory.remember(run.t + 2 / RATE, np.ones(811), _COS, _SIN)
    assert len(memory) == 0


@pytest.mark.parametrize("bad", [math.nan, math.inf, -1.0])
def test_a_scan_with_non_finite_or_negative_ranges_clears_nothing_it_refuses(bad: float) -> None:
    """A NaN or inf range is no "no echo": before, such a beam counted as "nothing within range"
    and carved away what was remembered on it — the memory forgot without knowing it had."""
    run, memory = _beside_the_bollard()
    ranges = np.full(811, bad)
    t = run.t + 1 / RATE
    memory.observe_pose(t, *run.pose)
    memory.remember(t, ranges, _COS, _SIN)
    _refuses_to_judge(memory, "range")
    # one bad beam among good ones is enough: the scan is not a measurement
    run2, memory2 = _beside_the_bollard()
    one = np.zeros(811)
    one[405] = bad
    memory2.observe_pose(run2.t + 1 / RATE, *run2.pose)
    memory2.remember(run2.t + 1 / RATE, one, _COS, _SIN)
    _refuses_to_judge(memory2, "range")


def test_a_beam_nearer_than_the_minimum_range_does_not_clear_what_is_behind_it() -> None:
    """Something on the window (dirt, a hand) sees nothing beyond it: it covers no place. Before,
    a range below the minimum counted as "no echo within range" and carved the post away."""
    run = Run()
    post = (1.70, 0.0, 0.05)  # ahead, in the view
    for _ in range(3):
        run.step((0.0, 0.0, 0.0), [post])
    memory = run.layer.memory
    assert memory is not None
    ox, oy, _t = memory.echoes()
    n = int(np.sum(np.hypot(ox - 1.70, oy) <= 0.08))
    assert n >= 3
    t = run.t + 1 / RATE
    memory.observe_pose(t, *run.pose)
    memory.remember(t, np.full(811, 0.02), _COS, _SIN)
    ox, oy, _t = memory.echoes()
    assert int(np.sum(np.hypot(ox - 1.70, oy) <= 0.08)) == n
    bx, by, _ = memory.judged()
    assert np.any(np.hypot(bx - 1.65, by) <= 0.05)  # and judged: this scan did not see it


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_scan_with_a_non_finite_time_is_refused(bad: float) -> None:
    _run, memory = _beside_the_bollard()
    memory.remember(bad, np.ones(811), _COS, _SIN)
    _refuses_to_judge(memory, "time")
    assert np.all(np.isfinite(memory.echoes()[0]))


def test_a_scan_stamped_in_the_future_is_refused_and_the_memory_recovers() -> None:
    """A telegram stamped 100 s ahead: before, its echoes were kept as "seen at t + 100" — never
    judged, never expiring for 100 s — and every remembered echo was dropped as old."""
    run, memory = _beside_the_bollard()
    memory.remember(run.t + 100.0, np.ones(811), _COS, _SIN)
    _refuses_to_judge(memory, "ahead")
    assert not np.any(memory.echoes()[2] > run.t + 1.0)
    # the next scans on the right time are taken again: passing the bollard once more is remembered
    run.pose = (0.0, 0.0, 0.0)
    for x in np.arange(0.0, 1.45 + 1e-9, 0.05):
        run.step((float(x), 0.0, 0.0), [BOLLARD])
    assert len(memory.judged()[0]) > 0
    assert not run.verdict(rotating=True, yaw_rate=-0.5).rotate


def test_a_scan_older_than_the_last_one_is_refused() -> None:
    run, memory = _beside_the_bollard()
    memory.remember(run.t - 0.2, np.ones(811), _COS, _SIN)  # within 0.5 s of the pose, but out of order
    _refuses_to_judge(memory, "before the last one")


@pytest.mark.parametrize("step", [-10.0, 10.0])
def test_a_clock_step_resets_the_memory_and_it_learns_again_on_the_new_time(step: float) -> None:
    """The clock (poses and scans) jumps ±10 s: back, the ages went negative (old echoes would
    have stayed 18 s); forward, the 10-s-old echoes were judged until the next scan. Either way
    the memory is reset at the first pose on the new time and refills from the scans."""
    run, memory = _beside_the_bollard()
    run.t += step
    run.step(run.pose, [BOLLARD])
    _refuses_to_judge(memory, "back in time" if step < 0 else "no odom pose")
    assert not run.verdict(rotating=True, yaw_rate=-0.5).rotate
    # drive on and back past it on the new time: remembered and judged again
    run.pose = (0.0, 0.0, 0.0)
    run.step(run.pose)  # a pose far away (a jump: another reset), then the drive past it
    for x in np.arange(0.0, 1.45 + 1e-9, 0.05):
        run.step((float(x), 0.0, 0.0), [BOLLARD])
    bx, by, _ = memory.judged()
    assert np.any(np.hypot(bx - 0.15, by + 0.50) <= 0.06)
    assert np.all(memory.echoes()[2] <= run.t)


def test_poses_without_scans_for_a_second_reset_the_memory() -> None:
    """The lidar falls silent while the poses go on (the layer's own staleness stops the robot;
    the memory on its own must not keep judging echoes it can no longer carve or refresh)."""
    run, memory = _beside_the_bollard()
    for k in range(1, 18):
        memory.observe_pose(run.t + k / 20.0, *run.pose)
    assert len(memory) > 0 and not memory.unsure  # 0.85 s: a scan may still come
    for k in range(18, 25):
        memory.observe_pose(run.t + k / 20.0, *run.pose)
    _refuses_to_judge(memory, "no scan")


def test_a_gap_in_the_poses_resets_the_memory() -> None:
    run, memory = _beside_the_bollard()
    memory.observe_pose(run.t + 2.0, *run.pose)
    _refuses_to_judge(memory, "pose")

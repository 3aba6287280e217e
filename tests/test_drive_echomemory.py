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

"""What the lidar layer's echo memory costs per control cycle (run on demand).

    python tests/benchmarks/bench_echomemory.py [--seconds 60]

The README route's door drive (tests/test_drive_door.py's start 53.55592330,10.02221351, RTK,
seed 1, the map's landmarks loaded as ``sgd drive`` has them), headless, through
:func:`sgd.drive.headless.run_headless`, twice in one run: with the memory (the default) and
without it (``SafetyConfig(memory=None)``, the thesis's rule). Reported per control cycle
(20 Hz): the CPU of the whole cycle (this thread's, :attr:`HeadlessResult.cycle_cpu`: mean, p99)
in both runs, and the CPU spent inside the memory's own methods in the first (its scans, its
poses and its sweeps, timed around each call) — the figure that does not depend on the two drives
taking the same way. The machine is shared: CPU time, not wall time, and ratios in one run.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from sgd.drive.core import DriveConfig
from sgd.drive.headless import run_headless
from sgd.drive.safety import SafetyConfig
from sgd.drive.scanmatch import load_map_features
from sgd.robot.params import default_robot
from sgd.sim import Scenario
from sgd.sim.scenario import GnssConfig
from tests.helpers import drive as kit

START = "53.55592330,10.02221351"
TIMED = ("observe_pose", "remember", "block_distance", "rotation_blocked")


def _drive(seconds: float, *, memory: bool) -> tuple[Any, dict[str, float], dict[str, int]]:
    robot = default_robot()
    spent = dict.fromkeys(TIMED, 0.0)
    calls = dict.fromkeys(TIMED, 0)
    wrapped: list[bool] = []

    def wrap(drive: Any, _sim: Any) -> None:
        mem = drive.lidar.memory
        if wrapped or mem is None:
            return
        wrapped.append(True)
        for name in TIMED:
            inner = getattr(mem, name)

            def timed(*a: Any, _inner: Any = inner, _name: str = name, **k: Any) -> Any:
                t0 = time.thread_time()
                try:
                    return _inner(*a, **k)
                finally:
                    spent[_name] += time.thread_time() - t0
                    calls[_name] += 1

            setattr(mem, name, timed)

    config = DriveConfig() if memory else DriveConfig(safety=SafetyConfig(memory=None))
    res = run_headless(
        Scenario(seed=1, gnss=GnssConfig(model="rtk")),
        "Berliner Tor 21",
        start=START,
        routes=kit.park_routes(),
        robot=robot,
        low_barriers=kit.park_barriers(),
        world=kit.park_world(),
        landmarks=load_map_features(None, scan_height=robot.geometry.lidar.z),
        config=config,
        on_cycle=wrap,
        duration=seconds,
    )
    return res, spent, calls


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="simulated seconds of each drive")
    args = ap.parse_args()
    with_mem, spent, calls = _drive(args.seconds, memory=True)
    without, _, _ = _drive(args.seconds, memory=False)
    n = len(with_mem.cycle_cpu)
    for label, res in (("with the memory", with_mem), ("without", without)):
        cpu = res.cycle_cpu * 1000.0
        print(
            f"{label:16s} cycles {len(cpu):5d}  CPU per cycle mean {cpu.mean():.2f} ms  p99 {np.percentile(cpu, 99):.2f} ms"
        )
    ratio = with_mem.cycle_cpu.mean() / max(without.cycle_cpu.mean(), 1e-12)
    print(f"cycle CPU, with / without: {ratio:.2f}")
    total = sum(spent.values())
    print(f"inside the memory: {1000.0 * total / max(n, 1):.3f} ms per cycle ({sum(calls.values())} calls, {n} cycles)")
    for name in TIMED:
        per = 1000.0 * spent[name] / max(calls[name], 1)
        print(
            f"  {name:17s} {calls[name]:6d} calls  {per:.3f} ms each  {1000.0 * spent[name] / max(n, 1):.3f} ms per cycle"
        )


if __name__ == "__main__":
    main()

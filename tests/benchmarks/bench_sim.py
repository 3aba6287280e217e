"""How much faster than real time the headless simulator runs, and what its ray casting costs.

1. The default park scenario (autopilot loop, every sensor: GPS 5 Hz with multipath, IMU
   100 Hz, laser 50 Hz, touch 20 Hz, motor 10 Hz, lidar 15 Hz × 811 beams) for ``--seconds``
   simulated seconds: wall time and the real-time factor.
2. The lidar's ray casting (:func:`sgd.sim.raycast.cast_fan`, angular binning + numpy) against
   the peer a user would otherwise write: shapely, one LineString per beam intersected with the
   same candidate geometry (an STRtree query per beam), on the same 200 scans along the route.

Run on demand: ``python tests/benchmarks/bench_sim.py [--seconds 300]``.
"""

from __future__ import annotations

import argparse
import math
import time


def simulator_speed(seconds: float) -> tuple[float, float]:
    from sgd.sim import Scenario, Simulator

    sim = Simulator(Scenario(seed=1))
    t0 = time.perf_counter()
    n = len(sim.run_until(seconds))
    wall = time.perf_counter() - t0
    return wall, n


def raycast_peer(scans: int) -> tuple[float, float, float]:
    import shapely
    from shapely.geometry import LineString, Point

    from sgd.sim import Scenario, Simulator
    from sgd.sim.raycast import cast_fan
    from sgd.sim.sensors import LIDAR_BEAMS, LIDAR_FORWARD_DEG, LIDAR_START_DEG, LIDAR_STEP_DEG

    sim = Simulator(Scenario(seed=1))
    poses = []
    for _ in range(scans):
        sim.advance(0.5)
        t = sim.truth()
        poses.append((t.x + 0.8 * math.cos(t.yaw), t.y + 0.8 * math.sin(t.yaw), t.yaw))
    lidar = sim.lidar
    start_rel = math.radians(LIDAR_START_DEG - LIDAR_FORWARD_DEG)
    step = math.radians(LIDAR_STEP_DEG)
    ours = []
    t0 = time.perf_counter()
    for x, y, yaw in poses:
        segs, discs = lidar._static(x, y)
        r, _ = cast_fan((x, y), yaw + start_rel, step, LIDAR_BEAMS, segments=segs, discs=discs, max_range=25.0)
        ours.append(r)
    t_ours = time.perf_counter() - t0
    # The peer: shapely geometries, an STRtree, and one beam line at a time.
    t0 = time.perf_counter()
    worst = 0.0
    for (x, y, yaw), mine in zip(poses, ours, strict=True):
        segs, discs = lidar._static(x, y)
        geoms = [LineString([(s[0], s[1]), (s[2], s[3])]) for s in segs] + [
            Point(d[0], d[1]).buffer(d[2], 32) for d in discs
        ]
        tree = shapely.STRtree(geoms)
        origin = Point(x, y)
        for i in range(LIDAR_BEAMS):
            phi = yaw + start_rel + i * step
            beam = LineString([(x, y), (x + 25 * math.cos(phi), y + 25 * math.sin(phi))])
            best = math.inf
            for k in tree.query(beam, predicate="intersects"):
                best = min(best, origin.distance(geoms[k].intersection(beam)))
            if math.isfinite(best) and math.isfinite(mine[i]):
                worst = max(worst, abs(best - mine[i]))
    t_peer = time.perf_counter() - t0
    return t_ours, t_peer, worst


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=300.0, help="simulated seconds (default 300)")
    parser.add_argument("--scans", type=int, default=200, help="lidar scans for the ray-casting comparison")
    args = parser.parse_args()
    wall, readings = simulator_speed(args.seconds)
    print(
        f"simulator: {args.seconds:.0f} s simulated in {wall:.2f} s wall = {args.seconds / wall:.1f}× real time ({readings} readings)"
    )
    ours, peer, worst = raycast_peer(args.scans)
    print(
        f"ray casting, {args.scans} scans × 811 beams: sgd {1000 * ours / args.scans:.2f} ms/scan, "
        f"shapely STRtree per beam {1000 * peer / args.scans:.1f} ms/scan, ratio {peer / ours:.0f}× "
        f"(largest difference {1000 * worst:.1f} mm: shapely's discs are 128-gons)"
    )


if __name__ == "__main__":
    main()

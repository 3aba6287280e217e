"""Validation of ``sgd drive`` on the 20 routes between the five validation points (run on demand).

    python tests/benchmarks/validate_drive.py [--out docs] [--seed 1] [--models rtk,ublox6] [--no-plots]
        [--only 'A → B|…'] [--save DIR | --load DIR] [--world-is-map]

``--only`` drives a subset (in the order given), ``--save`` writes each drive's figures as it
ends (its row goes to stderr at once), ``--load`` reports saved drives without driving. The
drives are ``sgd drive``'s: with the map's landmarks (scan matching, the door's wall).

The simulated world is not the map (``sgd drive --sim``'s default, per seed: buildings off by
decimetres, unmapped cars, bins and people, :class:`sgd.sim.scenario.MapErrorConfig`);
``--world-is-map`` drives a world that matches the map instead. The door's distance is to the
world's door (moved with its building).

The 20 routes include the thesis's main route (U Berliner Tor exit → Berliner Tor 21); a 21st
drive is the README's ``sgd drive --sim --fast --to "Berliner Tor 21" --from 53.5537574,10.0240248``
(from that position itself, not from the first waypoint of its route). Besides the distance
to the route's end (on the way in front of the door), the table gives the distance to the door
itself where the destination has one (issue 16).

Drives every route to its end, headless, once with the RTK receiver and once with the u-blox 6
(the same seeds), and prints per-route and pooled figures as Markdown: arrival, re-plans, distance
from the route's end and from the door (``truth.door_distance_m``: the nearest point of the
true footprint), contact, cross-track error to the planned route (L-1), fused vs raw GPS position error.
Writes the plots ``drive_routes.png`` (the true tracks on the park), ``drive_ublox_errors.png``
(the distribution of the fused and the raw GPS error) and ``drive_ublox_track.png`` (one route:
truth, estimate, raw fixes) to ``--out``.
"""

from __future__ import annotations

import argparse
import pickle
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from tests.helpers import drive as kit


def _run(job: tuple[str, str, str, int], map_errors: bool):  # type: ignore[no-untyped-def]
    t0 = time.process_time()
    res = kit.park_run(job, map_errors=map_errors)
    return res, time.process_time() - t0


def drive(job: tuple[str, str, str, int], map_errors: bool = True) -> dict:
    """The tests' figures of one park drive, plus the tracks for the plots and the body clearance
    (in the drive's own world: with ``map_errors``, one that is not the map)."""
    res, cpu = _run(job, map_errors)
    tr = res.trace
    lat, lon = res.drive.frame.to_latlon(np.asarray(tr.est_x), np.asarray(tr.est_y))
    ex, ey = res.sim.frame.to_xy(lat, lon)
    return {
        **kit.park_figures(job, res),
        "cpu": cpu,
        "model": job[2],
        "true_xy": np.column_stack([tr.true_x, tr.true_y]),
        "est_xy": np.column_stack([ex, ey]),
        "route_xy": [res.route_xy(k) for k in range(len(res.drive.routes_taken))],
        "wall": res.wall_time,
        "map_errors": map_errors,
        **_body_clearance(res.sim.world, np.asarray(tr.true_x), np.asarray(tr.true_y), np.asarray(tr.true_yaw)),
    }


def _body_clearance(world, x: np.ndarray, y: np.ndarray, yaw: np.ndarray) -> dict:  # type: ignore[no-untyped-def]
    """The smallest distance (m) of the robot's true footprint to a wall, a tree or a bollard of the world.

    The simulator has no collision physics: this says whether the robot would have touched
    anything (0 = contact), and what: ``what`` names the nearest object and whether the lidar
    can see it (objects lower than its scan plane it cannot). The footprint is the robot file's
    rectangle (length, width, rear overhang behind the rear axle, which is the pose). The first
    1.5 m are left out: a start on an entrance node stands on the building's outline.
    """
    import shapely

    from sgd.robot.params import default_robot

    robot = default_robot()
    g = robot.geometry
    moved = np.hypot(x - x[0], y - y[0])
    after = np.flatnonzero(moved >= 1.5)
    if not len(after):
        return {"clearance": float("nan"), "what": "-", "contacts_s": 0.0}
    keep = np.arange(after[0], len(x), 2)  # every other cycle: 5 cm at walking speed
    x, y, yaw = x[keep], y[keep], yaw[keep]
    c, s = np.cos(yaw), np.sin(yaw)
    corners = []
    for fx, fy in ((-g.rear_overhang, -g.width / 2), (g.length - g.rear_overhang, -g.width / 2),
                   (g.length - g.rear_overhang, g.width / 2), (-g.rear_overhang, g.width / 2)):  # fmt: skip
        corners.append(np.column_stack([x + fx * c - fy * s, y + fx * s + fy * c]))
    bodies = shapely.polygons(np.stack([*corners, corners[0]], axis=1))
    walls = shapely.linestrings(world.seg.reshape(-1, 2, 2))
    discs = shapely.buffer(shapely.points(world.disc[:, :2]), world.disc[:, 2])
    tree = shapely.STRtree(np.concatenate([walls, discs]))
    (_, nearest), dist = tree.query_nearest(bodies, return_distance=True, all_matches=False)
    k = int(np.argmin(dist))
    j, n_walls = int(nearest[k]), len(walls)
    lidar_z = g.lidar.z
    if j < n_walls:
        height = float(world.seg_height[j])
        kind = "building" if world.seg_building[j] else f"way {int(world.seg_id[j])}"
    else:
        height = float(world.disc_height[j - n_walls])
        kind = world.disc_kind[j - n_walls]
    seen = "seen" if height > lidar_z else f"below the lidar's {lidar_z:.2f} m"
    return {
        "clearance": float(dist[k]),
        "what": f"{kind}, {height:.2f} m high ({seen})",
        "contacts_s": float(np.sum(dist <= 0.0) * 2 * 0.05),
    }


def _rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(a**2))) if a.size else float("nan")


def report(runs: list[dict], model: str) -> str:
    lines = [
        f"#### {model}",
        "",
        "| route | state | re-plans | to route end m | to door m | contact | cross-track p95 m | fused RMS m | raw GPS RMS m | body clearance m | nearest object |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    lines += [_row(r) for r in runs]
    ct = np.concatenate([r["cross_track"] for r in runs])
    fused = np.concatenate([r["fused"] for r in runs])
    raw = np.concatenate([r["gps"] for r in runs])
    arrived = sum(r["state"] == "arrived" for r in runs)
    doors = [r for r in runs if r["door_distance"] is not None]
    at_door = sum(r["state"] == "arrived" and r["door_distance"] <= 1.0 for r in doors)
    others = [r for r in runs if r["door_distance"] is None]
    at_goal = sum(r["state"] == "arrived" and r["destination_error"] <= 0.5 for r in others)
    lines += [
        "",
        f"pooled: {arrived}/{len(runs)} arrived; {at_door}/{len(doors)} to a door arrived within 1.0 m of it "
        f"(max {max((r['door_distance'] for r in doors), default=float('nan')):.2f} m), {at_goal}/{len(others)} "
        f"to a position within 0.5 m of it; {sum(_contact(r) == 'yes' for r in runs)} with contact after the start; cross-track p95 {np.percentile(ct, 95):.3f} m, "
        f"max {ct.max():.2f} m; fused RMS {_rms(fused):.3f} m vs raw GPS {_rms(raw):.3f} m "
        f"({100 * (1 - _rms(fused) / _rms(raw)):.0f} % lower); smallest body clearance "
        f"{min(r['clearance'] for r in runs):.2f} m, {sum(r['clearance'] <= 0 for r in runs)} drives touched something; simulated {sum(r['sim_time'] for r in runs):.0f} s, "
        f"CPU {sum(r['cpu'] for r in runs):.0f} s",
        "",
    ]
    return "\n".join(lines)


def _label(a: str) -> str:
    return f"README start {kit.README_START} (the U-Bahn exit)" if a == "README" else a


def plots(rtk: list[dict], ublox: list[dict], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    world = kit.park_world()
    fig, axes = plt.subplots(1, 2, figsize=(14, 7.5))
    for ax, runs, title in ((axes[0], rtk, "RTK"), (axes[1], ublox, "u-blox 6")):
        for s in world.seg:
            ax.plot([s[0], s[2]], [s[1], s[3]], color="0.55", lw=0.5)
        for p in world.path_seg:
            ax.plot([p[0], p[2]], [p[1], p[3]], color="0.88", lw=2.5, zorder=0)
        for r in runs:
            xy = r["true_xy"]
            ax.plot(xy[:, 0], xy[:, 1], lw=0.8, color="tab:green" if r["state"] == "arrived" else "tab:red")
        ax.set_title(f"{title}: the 20 drives (green arrived, red stopped)")
        ax.set_aspect("equal")
        ax.set_xlabel("m east")
        ax.set_ylabel("m north")
    fig.tight_layout()
    fig.savefig(out / "drive_routes.png", dpi=90)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 4.5))
    fused = np.concatenate([r["fused"] for r in ublox])
    raw = np.concatenate([r["gps"] for r in ublox])
    for data, label in (
        (raw, f"raw GPS fixes (RMS {_rms(raw):.2f} m)"),
        (fused, f"fused estimate (RMS {_rms(fused):.2f} m)"),
    ):
        x = np.sort(data)
        ax.plot(x, np.arange(1, len(x) + 1) / len(x), label=label)
    ax.set_xscale("log")
    ax.set_xlabel("horizontal position error, m")
    ax.set_ylabel("share of the time")
    ax.set_title("u-blox 6, 20 drives in Lohmühlenpark (simulated multipath)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "drive_ublox_errors.png", dpi=90)
    plt.close(fig)

    worst = max(ublox, key=lambda r: _rms(r["gps"]))
    fig, ax = plt.subplots(figsize=(8, 8))
    for s in world.seg:
        ax.plot([s[0], s[2]], [s[1], s[3]], color="0.55", lw=0.6)
    for k, rxy in enumerate(worst["route_xy"]):
        ax.plot(rxy[:, 0], rxy[:, 1], "--", color="0.3", lw=1, label="planned route" if k == 0 else None)
    ax.plot(worst["true_xy"][:, 0], worst["true_xy"][:, 1], color="tab:green", lw=1.2, label="truth")
    ax.plot(worst["est_xy"][:, 0], worst["est_xy"][:, 1], color="tab:blue", lw=1, label="fused estimate")
    a, b = worst["pair"]
    ax.set_title(f"u-blox 6: {a} → {b}\nfused RMS {_rms(worst['fused']):.2f} m, raw GPS RMS {_rms(worst['gps']):.2f} m")
    xy = worst["true_xy"]
    ax.set_xlim(xy[:, 0].min() - 30, xy[:, 0].max() + 30)
    ax.set_ylim(xy[:, 1].min() - 30, xy[:, 1].max() + 30)
    ax.set_aspect("equal")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "drive_ublox_track.png", dpi=90)
    plt.close(fig)


def _row(r: dict) -> str:
    """One drive's table row (see :func:`report`)."""
    a, b = r["pair"]
    ct = r["cross_track"]
    state = r["state"] if r["state"] == "arrived" else f"{r['state']}: {r['detail']}"
    door = "–" if r["door_distance"] is None else f"{r['door_distance']:.2f}"
    return (
        f"| {_label(a)} → {b} | {state} | {r['replans']} | {r['destination_error']:.2f} | {door} | "
        f"{_contact(r)} | "
        f"{np.percentile(ct, 95) if ct.size else float('nan'):.2f} | {_rms(r['fused']):.2f} | {_rms(r['gps']):.2f} "
        f"| {r['clearance']:.2f} | {r['what'] if r['clearance'] < 0.1 else ''} |"
    )


def _contact(r: dict) -> str:
    """``truth.contact``, and where: a drive placed on a building's outline touches it at the start."""
    if not r["contact"]:
        return "no"
    # (drives saved before the kit had contact_en_route: the body clearance after the first 1.5 m)
    en_route = r.get("contact_en_route", r["clearance"] <= 0.0)
    return "yes" if en_route else "at the start only (placed on the outline)"


def _drive_all(jobs: list[tuple[str, str, str, int]], save: Path | None, *, map_errors: bool) -> list[dict]:
    """:func:`drive` over the jobs on :func:`kit.workers` processes, each drive's row to stderr
    (and its figures to ``save``) as soon as it ends; the results in the jobs' order."""
    from concurrent.futures import ProcessPoolExecutor, as_completed

    out: dict[int, dict] = {}
    with ProcessPoolExecutor(kit.workers()) as pool:
        futures = {pool.submit(drive, job, map_errors): i for i, job in enumerate(jobs)}
        for fut in as_completed(futures):
            i = futures[fut]
            r = fut.result()
            out[i] = r
            print(_row(r), f"(CPU {r['cpu']:.0f} s)", file=sys.stderr, flush=True)
            if save is not None:
                a, b, model, seed = jobs[i]
                keep = {k: v for k, v in r.items() if k not in ("true_xy", "est_xy", "route_xy")}
                with open(save / f"{model}-{seed}-{a}-{b}.pkl".replace(" ", "_"), "wb") as f:
                    pickle.dump(keep, f)
    return [out[i] for i in range(len(jobs))]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=Path("docs"))
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--models", default="rtk,ublox6", help="receiver models, comma-separated")
    parser.add_argument("--no-plots", action="store_true")
    parser.add_argument(
        "--only",
        default="",
        help="drive only the routes whose 'start → destination' contains one of these texts, "
        "'|'-separated, in that order (e.g. '→ Berliner Tor 21|README'; 'README' is the README's drive)",
    )
    parser.add_argument(
        "--world-is-map",
        action="store_true",
        help="drive in a world that matches the map (map errors off; the default world is not the map)",
    )
    parser.add_argument("--save", type=Path, help="write each drive's figures to this directory as it ends")
    parser.add_argument(
        "--load", type=Path, help="report the drives saved in this directory (by --save) instead of driving"
    )
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    every = [*kit.PAIRS, kit.README]
    jobs = [j for text in args.only.split("|") for j in every if text in f"{j[0]} → {j[1]}"]
    jobs = list(dict.fromkeys(jobs))
    if args.save is not None:
        args.save.mkdir(parents=True, exist_ok=True)
    names = {"rtk": "RTK (u-blox ZED-F9P class)", "ublox6": "u-blox 6 (NL-602U)"}
    runs = {}
    for model in args.models.split(","):
        model_jobs = [(a, b, model, args.seed) for a, b in jobs]
        if args.load is not None:
            saved = [args.load / f"{m}-{sd}-{a}-{b}.pkl".replace(" ", "_") for a, b, m, sd in model_jobs]
            runs[model] = [pickle.loads(f.read_bytes()) for f in saved if f.exists()]
        else:
            runs[model] = _drive_all(model_jobs, args.save, map_errors=not args.world_is_map)
        print(report(runs[model], names[model]), flush=True)
    if not args.no_plots and args.load is None and {"rtk", "ublox6"} <= set(runs):
        plots(runs["rtk"], runs["ublox6"], args.out)
    print(f"wall time {time.perf_counter() - t0:.0f} s on {kit.workers()} processes")


if __name__ == "__main__":
    main()

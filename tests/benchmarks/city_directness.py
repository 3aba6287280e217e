"""How direct walking routes are in a real city, and how direct its street network allows (issue 18).

For each extract: the street addresses in the largest walkable part, the seeded sample of address
pairs (``tests/helpers/city.py``: 200 distinct pairs of distinct nodes, every pair when fewer),
and the p50 of route length ÷ straight line on the same pairs for

- ``walkable graph``: the shortest path on sgd's walkable graph (every edge, steps included, no
  profile) — what ``tests/test_city_routes.py`` pins;
- ``default`` and ``blind``: the routes those profiles choose (their costs, hard limits: neither
  takes steps, so some pairs have no route — counted);
- ``street network``: every ``highway`` way of the raw file walkable (motorway tunnels, steps, roads
  without sidewalks), no profile, from the OSM node nearest to each address node. No walking route
  can be much more direct than this: where it is above 1.4, issue 18's p50 ≤ 1.4 cannot be met.

``--untagged primary=both`` (repeatable) changes ``roads.untagged_sidewalks`` of the shipped rules,
to measure what assuming sidewalks on more road classes would give (and the road-crossing audit
counts the route edges that cross a road away from a crossing or junction).

Run from the checkout: ``nice python -m tests.benchmarks.city_directness [--city monaco|paris] [--audit]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time
from pathlib import Path
from types import MappingProxyType

import numpy as np

from sgd.map.augment import default_rules
from sgd.routing.profiles import builtin_profiles
from tests.helpers import city

DATA = Path(__file__).resolve().parents[1] / "data" / "osm"
CITIES = {"monaco": DATA / "monaco.osm.gz", "paris": DATA / "paris_bss.osm.pbf"}


def _p50(values: list[float]) -> str:
    return f"{float(np.median(values)):.3f}" if values else "-"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--city", choices=sorted(CITIES), action="append", help="default: both")
    parser.add_argument("--untagged", action="append", default=[], metavar="HIGHWAY=both|none")
    parser.add_argument("--inferred-hazard", type=float, help="roads.inferred_sidewalk_hazard (default: the rules')")
    parser.add_argument("--audit", action="store_true", help="also walk every route's edges against the roads")
    args = parser.parse_args()
    rules = default_rules()
    if args.untagged:
        table = dict(rules.roads.untagged_sidewalks)
        table.update(item.split("=", 1) for item in args.untagged)
        rules = dataclasses.replace(
            rules, roads=dataclasses.replace(rules.roads, untagged_sidewalks=MappingProxyType(table))
        )
    if args.inferred_hazard is not None:
        rules = dataclasses.replace(rules, roads=dataclasses.replace(rules.roads, inferred_hazard=args.inferred_hazard))
    profiles = builtin_profiles()
    print(f"load average at the start: {os.getloadavg()}; untagged sidewalks: {dict(rules.roads.untagged_sidewalks)}, "
          f"their hazard {rules.roads.inferred_hazard:g}")  # fmt: skip
    for name in args.city or sorted(CITIES):
        t0 = time.process_time()
        augmented, result = city.build_city(CITIES[name], name=name, rules=rules)
        entries, inside = city.largest_part_share(result)
        pairs = city.sample_address_pairs(result)
        print(f"\n{name}: {len(inside)} of {len(entries)} street addresses in the largest walkable part "
              f"({100 * len(inside) / max(1, len(entries)):.1f} %); {len(pairs)} pairs")  # fmt: skip
        outside = [e.address for e in entries if e not in inside]
        if outside:
            print(f"  outside: {', '.join(outside)}")
        rows = [("walkable graph (shortest, no profile)", city.walk_ratios(result, pairs), 0)]
        for profile in ("default", "blind"):
            ratios, missing = city.profile_route_ratios(result, pairs, profile=profiles.get(profile))
            rows.append((f"{profile} profile's routes", ratios, missing))
        network = city.street_network_ratios(augmented, result, pairs)
        rows.append(("street network (every highway way)", network, len(pairs) - len(network)))
        print(f"  {'p50 route length ÷ straight line':40s} {'p50':>6s} {'p90':>6s} {'pairs':>6s} {'no route':>9s}")
        for label, ratios, missing in rows:
            p90 = f"{float(np.percentile(ratios, 90)):.2f}" if ratios else "-"
            print(f"  {label:40s} {_p50(ratios):>6s} {p90:>6s} {len(ratios):6d} {missing:9d}")
        if args.audit:
            audit = city.find_bad_road_crossings(augmented, result, pairs, profile=_steps_ok(profiles.get("default")))
            print(f"  audit: {audit.routes} routes, {audit.edges} edges, {audit.at_crossings} over a road at a "
                  f"crossing, {len(audit.bad)} crossing a road anywhere else")  # fmt: skip
        print(f"  CPU {time.process_time() - t0:.1f} s")
    print(f"\nload average at the end: {os.getloadavg()}")


def _steps_ok(base):  # type: ignore[no-untyped-def]
    """The default profile with steps allowed (every pair routes; as tests/test_city_routes.py)."""
    return dataclasses.replace(
        base, name="steps_ok", limits=dataclasses.replace(base.limits, steps_passable=True, max_curb_m=None),
        highway={**base.highway, "steps": 2.0},
    )  # fmt: skip


if __name__ == "__main__":
    main()

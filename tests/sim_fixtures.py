"""A hand-drawn OSM area for the simulator tests (metres east/north of 53.555 N, 10.022 E).

::

      y (m)
       60 ┤            ┌────────────┐
          │            │ building   │ 30 m high (way 10, height=30)
       40 ┤            └────────────┘
          │
       20 ┤   ═══════════════════  wall (way 11, 2 m), x −20…20
          │
        0 ┤ n1 ───────── n2 ─────────── n3        footway way 12 (sett, incline 5 %) n1–n2,
          │ (−40,0)      (0,0)     ·T   (40,0)    footway way 13 (asphalt) n2–n3
          │                   ·B (10,−2) bollard, T (30,3) tree (circumference 1.57 m)
      −20 ┤
          └──────────────────────────────── x (m)
"""

from __future__ import annotations

import math
from pathlib import Path

LAT0, LON0 = 53.555, 10.022
M_LAT = 1 / 111_320.0
M_LON = 1 / (111_320.0 * math.cos(math.radians(LAT0)))


def ll(x: float, y: float) -> tuple[float, float]:
    return LAT0 + y * M_LAT, LON0 + x * M_LON


def mini_osm(path: Path) -> Path:
    nodes = {
        1: (-40, 0, {}),
        2: (0, 0, {}),
        3: (40, 0, {}),
        4: (10, -2, {"barrier": "bollard"}),
        5: (30, 3, {"natural": "tree", "circumference": "1.57"}),
        20: (-20, 20, {}),
        21: (20, 20, {}),
        30: (0, 40, {}),
        31: (30, 40, {}),
        32: (30, 60, {}),
        33: (0, 60, {}),
    }
    ways = {
        10: ([30, 31, 32, 33, 30], {"building": "yes", "height": "30"}),
        11: ([20, 21], {"barrier": "wall", "height": "2"}),
        12: ([1, 2], {"highway": "footway", "surface": "sett", "incline": "5%"}),
        13: ([2, 3], {"highway": "footway", "surface": "asphalt"}),
    }
    lines = ["<?xml version='1.0' encoding='UTF-8'?>", "<osm version='0.6' generator='hand'>"]
    lats = [ll(x, y)[0] for x, y, _ in nodes.values()]
    lons = [ll(x, y)[1] for x, y, _ in nodes.values()]
    lines.append(
        f"  <bounds minlat='{min(lats) - 0.0005:.7f}' minlon='{min(lons) - 0.0008:.7f}' maxlat='{max(lats) + 0.0005:.7f}' maxlon='{max(lons) + 0.0008:.7f}'/>"
    )
    for nid, (x, y, tags) in nodes.items():
        lat, lon = ll(x, y)
        body = "".join(f"<tag k='{k}' v='{v}'/>" for k, v in tags.items())
        lines.append(f"  <node id='{nid}' lat='{lat:.8f}' lon='{lon:.8f}' version='1'>{body}</node>")
    for wid, (refs, tags) in ways.items():
        body = "".join(f"<nd ref='{r}'/>" for r in refs) + "".join(f"<tag k='{k}' v='{v}'/>" for k, v in tags.items())
        lines.append(f"  <way id='{wid}' version='1'>{body}</way>")
    lines.append("</osm>")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path

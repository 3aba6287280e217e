"""Peak memory of reading OSM XML grows with the area kept, not with the file.

Builds synthetic OSM XML files of about 30 MB and 300 MB (the real park extract tiled
with shifted ids and coordinates), then runs the real `sgd fetch --source … --bbox …`
on each in a fresh process and reports its peak RSS (ru_maxrss of the child). As the
peer a user would otherwise reach for, it also measures a plain ``lxml.etree.parse``
of the same files (the whole tree in memory).

Run on demand: ``python tests/benchmarks/bench_read_memory.py [--sizes 30,300]``.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PARK = ROOT / "examples" / "lohmuehlenpark.osm"
BOX = "53.5545,10.0205,53.5565,10.0230"  # inside the first (unshifted) tile


def build(path: Path, target_mb: int) -> int:
    """Tile the park's elements until the file is about target_mb; returns the file size."""
    text = PARK.read_text(encoding="utf-8").replace("\r\n", "\n")
    body = text[text.index("<node") : text.rindex("</osm>")]
    nodes = body[: body.index("<way")]
    rest = body[body.index("<way") :]
    id_re = re.compile(r"(id|ref)='(-?\d+)'")
    lat_re = re.compile(r"lat='([0-9.]+)'")
    tile_bytes = len(body.encode())
    tiles = max(1, target_mb * 1_000_000 // tile_bytes)
    with open(path, "w", encoding="utf-8") as out:
        out.write("<?xml version='1.0' encoding='UTF-8'?>\n<osm version='0.6' generator='bench'>\n")
        for part in (nodes, rest):  # all nodes of all tiles first, then ways and relations
            for k in range(tiles):
                offset = k * 10**11

                def shift_id(m: re.Match[str], offset: int = offset) -> str:
                    value = int(m.group(2))
                    return f"{m.group(1)}='{value + offset if value > 0 else value - offset}'"

                chunk = id_re.sub(shift_id, part)
                if k:
                    chunk = lat_re.sub(lambda m, k=k: f"lat='{float(m.group(1)) + 0.01 * k:.8f}'", chunk)
                out.write(chunk)
        out.write("</osm>\n")
    return path.stat().st_size


def peak_rss_mb(cmd: list[str]) -> tuple[float, float]:
    script = (
        "import resource, subprocess, sys, time; t=time.perf_counter();"
        "r=subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE);"
        "dt=time.perf_counter()-t;"
        "assert r.returncode == 0, r.stderr.decode();"
        "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024, dt)"
    )
    out = subprocess.run([sys.executable, "-c", script, *cmd], capture_output=True, text=True, check=True).stdout
    rss, seconds = out.split()
    return float(rss), float(seconds)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="30,300", help="file sizes in MB, comma-separated")
    args = parser.parse_args()
    sgd = str(Path(sys.executable).parent / "sgd")
    with tempfile.TemporaryDirectory() as tmp:
        print(
            f"{'file':>10} {'sgd fetch --source: peak RSS':>30} {'time':>8} {'lxml.etree.parse: peak RSS':>28} {'ratio':>6}"
        )
        for mb in (int(s) for s in args.sizes.split(",")):
            path = Path(tmp) / f"big{mb}.osm"
            size = build(path, mb)
            rss, seconds = peak_rss_mb([sgd, "-q", "fetch", "--source", str(path), "--bbox", BOX, "-o", os.devnull])
            peer = [
                sys.executable,
                "-c",
                f"from lxml import etree; etree.parse({str(path)!r}, etree.XMLParser(huge_tree=True))",
            ]
            peer_rss, _ = peak_rss_mb(peer)
            print(f"{size / 1e6:8.0f}MB {rss:27.0f} MB {seconds:7.1f}s {peer_rss:25.0f} MB {peer_rss / rss:6.1f}")
            path.unlink()


if __name__ == "__main__":
    main()

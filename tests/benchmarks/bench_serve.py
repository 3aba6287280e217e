"""Load on the map server: many robots asking for routes at once over loopback.

Run on demand: ``python tests/benchmarks/bench_serve.py [--clients 50] [--requests 10000] [--rate 300]``.

Starts the real ``sgd serve`` (the embedded Lohmühlenpark map) as a child process; then
``--clients`` concurrent connections (asyncio, in this process) send ``--requests`` route
requests in all, twice:

1. closed loop — each client sends its next request as soon as the answer to the last one is
   in, so the server runs flat out: the throughput it can give (with 50 clients always waiting,
   the latency is then queueing: mean ≈ clients / throughput);
2. paced — the clients together offer ``--rate`` requests/s (each on a fixed schedule with a
   random phase); latency counts from the scheduled moment, so a server falling behind cannot
   hide it by making the clients send later.

The requests are seeded random pairs of map points (jittered by up to 1 m, as GPS positions
are) that have a route, plus the thesis's request to "Berliner Tor 21" every 20th. Every
answer is decoded (orjson, to keep the clients light) and checked (``ok``, the request's ``id``,
a route with waypoints). Reported: errors,
throughput, latency percentiles, the server's RSS before and after.

Side by side, in the same run, what a user would otherwise do: the same routes computed
in-process with the library on one thread (``Router.route`` + ``to_json`` + ``json.dumps``,
no network: what one core gives) and one ``sgd route`` process per request (the CLI).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import orjson

from sgd.map.graph import NODE_LANE
from sgd.map.load import load_map
from sgd.routing.places import SnapError
from sgd.routing.router import NoRouteError, Router

THESIS = {
    "mode": 0,
    "username": "default",
    "start": [53.5537574, 10.0240248],
    "dest": [0.0, 0.0],
    "address": "Berliner Tor 21",
}


def sgd_binary() -> str:
    candidate = Path(sys.executable).parent / "sgd"
    return str(candidate) if candidate.exists() else "sgd"


def make_requests(n: int, seed: int) -> list[dict]:
    """n route requests with a route on the default map (checked with the library)."""
    loaded = load_map()
    router = Router(loaded.graph, addresses=loaded.addresses)
    g = loaded.graph
    rng = random.Random(seed)
    centre = [int(i) for i in np.flatnonzero(g.kind != NODE_LANE)]
    metre_lat = 1 / 111_320
    metre_lon = 1 / (111_320 * np.cos(np.radians(53.555)))
    pool: list[dict] = []
    while len(pool) < 400:
        a, b = rng.sample(centre, 2)
        start = [
            float(g.lat[a]) + rng.uniform(-0.7, 0.7) * metre_lat,
            float(g.lon[a]) + rng.uniform(-0.7, 0.7) * metre_lon,
        ]
        dest = [
            float(g.lat[b]) + rng.uniform(-0.7, 0.7) * metre_lat,
            float(g.lon[b]) + rng.uniform(-0.7, 0.7) * metre_lon,
        ]
        try:
            router.route(f"{dest[0]},{dest[1]}", start=f"{start[0]},{start[1]}")
        except (NoRouteError, SnapError):
            continue
        pool.append({"mode": 0, "start": start, "dest": dest})
    out = []
    for i in range(n):
        out.append(dict(THESIS) if i % 20 == 0 else dict(rng.choice(pool)))
    return out


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def start_server(workdir: Path, workers: int | None) -> tuple[subprocess.Popen[bytes], int, Path]:
    log = workdir / "serve.log"
    cmd = [sgd_binary(), "serve", "--port", "0", "--obstacles", str(workdir / "obstacles.db")]
    if workers:
        cmd += ["--workers", str(workers)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=open(log, "wb"), cwd=workdir)  # noqa: SIM115
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        match = re.search(r"listening on [^ ]+:(\d+);", log.read_text(errors="replace"))
        if match:
            return proc, int(match.group(1)), log
        if proc.poll() is not None:
            raise SystemExit(f"sgd serve exited: {log.read_text()}")
        time.sleep(0.05)
    proc.kill()
    raise SystemExit("sgd serve did not start")


async def run_clients(
    port: int, requests: list[dict], clients: int, *, rate: float = 0.0, seed: int = 1
) -> tuple[list[float], int, float]:
    """Send the requests over ``clients`` connections; (latencies in s, errors, elapsed s).

    rate 0: closed loop, each client sends its next request when the last answer is in.
    rate R: the clients together offer R requests/s, each on a fixed schedule (random phase);
    latency counts from the scheduled moment, so a late server is not hidden by late sends.
    """
    queue = list(enumerate(requests))
    queue.reverse()
    latencies: list[float] = []
    errors = 0
    refused = 0
    rng = random.Random(seed)
    interval = clients / rate if rate > 0 else 0.0
    loop = asyncio.get_running_loop()
    t_start = loop.time()

    async def client(phase: float) -> None:
        nonlocal errors, refused
        reader, writer = await asyncio.open_connection("127.0.0.1", port, limit=16 * 1024 * 1024)
        due = t_start + phase
        retry: tuple[int, dict] | None = None
        while queue or retry is not None:
            index, request = retry if retry is not None else queue.pop()
            retry = None
            if interval:
                delay = due - loop.time()
                if delay > 0:
                    await asyncio.sleep(delay)
                t0 = due
                due += interval
            else:
                t0 = loop.time()
            try:
                writer.write(json.dumps({**request, "id": index}).encode() + b"\n")
                answer = await reader.readline()
            except (ConnectionResetError, BrokenPipeError):
                answer = b""  # refused and closed before the request was read
            doc = orjson.loads(answer) if answer else {}
            if (doc.get("error") or {}).get("code") == "busy" or not answer:
                # the server's per-host pool of new connections (issue 20) was full when 50
                # clients of one host opened at once: as a robot does, wait and connect again
                refused += 1
                writer.close()
                await asyncio.sleep(0.05 + 0.05 * rng.random())
                reader, writer = await asyncio.open_connection("127.0.0.1", port, limit=16 * 1024 * 1024)
                retry = (index, request)
                continue
            latencies.append(loop.time() - t0)
            if not (doc.get("ok") and doc.get("id") == index and doc["route"]["waypoints"]):
                errors += 1
                if errors <= 5:
                    print("error:", str(doc)[:300], file=sys.stderr)
        writer.close()
        await writer.wait_closed()

    await asyncio.gather(*(client(rng.uniform(0, interval)) for _ in range(clients)))
    if refused:
        print(f"  ({refused} connections refused as busy and opened again)", file=sys.stderr)
    return latencies, errors, loop.time() - t_start


def in_process(requests: list[dict]) -> float:
    loaded = load_map()
    router = Router(loaded.graph, addresses=loaded.addresses)
    t0 = time.perf_counter()
    for r in requests:
        dest = r["address"] if "address" in r else f"{r['dest'][0]},{r['dest'][1]}"
        route = router.route(dest, start=f"{r['start'][0]},{r['start'][1]}")
        json.dumps({"ok": True, "route": route.to_json()})
    return len(requests) / (time.perf_counter() - t0)


def cli_per_request(requests: list[dict]) -> float:
    t0 = time.perf_counter()
    for r in requests:
        dest = r["address"] if "address" in r else f"{r['dest'][0]},{r['dest'][1]}"
        subprocess.run(
            [sgd_binary(), "route", dest, "--from", f"{r['start'][0]},{r['start'][1]}", "--format", "json"],
            check=True,
            stdout=subprocess.DEVNULL,
        )
    return len(requests) / (time.perf_counter() - t0)


def percentile(sorted_ms: list[float], p: float) -> float:
    return sorted_ms[min(len(sorted_ms) - 1, round(p / 100 * (len(sorted_ms) - 1)))]


def report(title: str, latencies: list[float], errors: int, elapsed: float) -> float:
    ms = sorted(x * 1e3 for x in latencies)
    rate = len(ms) / elapsed
    print(
        f"{title}: {len(ms)} requests, errors {errors}; {rate:.0f} requests/s; latency p50 "
        f"{percentile(ms, 50):.1f} ms, p95 {percentile(ms, 95):.1f} ms, p99 {percentile(ms, 99):.1f} ms, "
        f"max {ms[-1]:.1f} ms"
    )
    return rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clients", type=int, default=50)
    parser.add_argument("--requests", type=int, default=10000)
    parser.add_argument("--rate", type=float, default=300.0, help="offered requests/s of the paced run")
    parser.add_argument("--workers", type=int, default=None, help="sgd serve --workers (default: the cores)")
    parser.add_argument("--cli-runs", type=int, default=10)
    parser.add_argument("--seed", type=int, default=7)
    args = parser.parse_args()

    requests = make_requests(args.requests, args.seed)
    print(f"sgd serve on the embedded park map, {args.clients} clients over loopback, {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as tmp:
        proc, port, _log = start_server(Path(tmp), args.workers)
        try:
            asyncio.run(run_clients(port, requests[:500], min(args.clients, 10)))  # warm-up
            before = rss_mb(proc.pid)
            closed = report("  closed loop (flat out)", *asyncio.run(run_clients(port, requests, args.clients)))
            report(
                f"  paced at {args.rate:g} requests/s",
                *asyncio.run(run_clients(port, requests, args.clients, rate=args.rate)),
            )
            after = rss_mb(proc.pid)
        finally:
            proc.terminate()
            proc.wait(30)
    print(f"  server RSS {before:.0f} MB before, {after:.0f} MB after {2 * len(requests)} requests")
    library = in_process(requests[: min(2000, len(requests))])
    cli = cli_per_request(requests[: args.cli_runs])
    print(
        f"library in-process, one thread, no network: {library:.0f} routes/s (closed-loop serve/library = {closed / library:.2f})"
    )
    print(f"sgd route, one process per request: {cli:.2f} routes/s (closed-loop serve/CLI = {closed / cli:.0f}x)")


if __name__ == "__main__":
    main()

"""Decode throughput of the device codecs, and the CPU the drivers need for all streams at full rate.

Run on demand: ``python tests/benchmarks/bench_devices.py [--seconds 10]``.

1. Codec throughput, side by side with the peer a user would otherwise pick:
   NMEA sentences/s of ``NmeaCodec`` (framing, checksum, decoding and gpsd-like
   fix merging) against ``pynmea2.parse`` alone (decoding only), on gpsd's
   u-blox NEO-M9N log; TiM571 scans/s (811 beams + RSSI) of ``ColaCodec``;
   Feather JSON lines/s.
2. The budget: the drivers of every device at full rate (GPS 5 Hz cycles, IMU
   100 Hz + laser 50 Hz, touch 20 Hz, motor reports and commands 10 Hz, lidar
   15 Hz) reading from emulators that run in a child process over real ptys and
   TCP; the CPU time of the driver process over the run, as % of one core
   (the recording budget is < 20 %).
"""

from __future__ import annotations

import argparse
import datetime as dt
import multiprocessing as mp
import random
import resource
import sys
import time
from pathlib import Path

import pynmea2

from sgd.devices.cola import ColaCodec, encode_scan, make_scan
from sgd.devices.feather import FeatherCodec, encode_feather
from sgd.devices.messages import GpsFix, GsvSatellite, ImuSample, LaserRange, TouchReading
from sgd.devices.nmea import NmeaCodec

ROOT = Path(__file__).resolve().parents[2]
LOG = ROOT / "tests" / "data" / "nmea" / "ublox-neo-m9n-nmea.log"


def _rate(fn, n_items: int, min_s: float = 1.0) -> float:
    reps = 0
    t0 = time.perf_counter()
    while True:
        fn()
        reps += 1
        dt_ = time.perf_counter() - t0
        if dt_ >= min_s:
            return n_items * reps / dt_


def bench_codecs() -> dict[str, float]:
    data = LOG.read_bytes()
    lines = [ln.decode() for ln in data.splitlines() if ln.startswith(b"$")]
    n = len(lines)
    ours = _rate(lambda: NmeaCodec().feed(data), n)
    peer = _rate(lambda: [pynmea2.parse(s, check=True) for s in lines], n)

    def pynmea2_read_all() -> None:
        # pynmea2 converts fields lazily, on attribute access: read them all, as a driver would.
        for s in lines:
            msg = pynmea2.parse(s, check=True)
            for name in getattr(msg, "name_to_idx", ()):
                getattr(msg, name)
            if hasattr(msg, "latitude") and getattr(msg, "lat", ""):
                _ = (msg.latitude, msg.longitude)

    peer_all = _rate(pynmea2_read_all, n)
    no_fix = _rate(lambda: NmeaCodec(fixes=False).feed(data), n)

    rng = random.Random(1)
    scans = [
        make_scan([rng.randint(0, 25000) for _ in range(811)], [rng.randint(0, 255) for _ in range(811)])
        for _ in range(20)
    ]
    blob = b"".join(encode_scan(s) for s in scans)
    cola = _rate(lambda: ColaCodec().feed(blob), len(scans))
    enc = _rate(lambda: [encode_scan(s) for s in scans], len(scans))

    msgs = [ImuSample(i, 255, (0.1, 0.2, 9.8), (0.0, 0.1, 0.2), (1.0, 2.0, 3.0), (20.0, 1.0, 40.0)) for i in range(500)]
    msgs += [LaserRange(400.0, 0, 3.0, 0.2)] * 250
    jl = b"".join(encode_feather(m) for m in msgs)
    feather = _rate(lambda: FeatherCodec().feed(jl), len(msgs))
    return {
        "nmea": ours,
        "nmea_nofix": no_fix,
        "pynmea2": peer,
        "pynmea2_all": peer_all,
        "cola": cola,
        "cola_encode": enc,
        "feather": feather,
    }


# --------------------------------------------------------------------------- end to end


def _emulators(conn, seconds: float) -> None:
    from sgd.devices.emulators import (
        FeatherEmulator,
        GpsEmulator,
        LidarEmulator,
        MotorControllerEmulator,
        TouchEmulator,
    )

    t0 = dt.datetime(2026, 12, 13, 10, 0, 0, tzinfo=dt.UTC)
    sats = [GsvSatellite(p, 30 + p, 20 * p, 35 + p % 10) for p in range(1, 13)]

    def gps(i: int, now: float) -> GpsFix:
        return GpsFix(t0 + dt.timedelta(seconds=i / 5), 3, 53.5553 + i * 1e-7, 10.0221, 12.0, 1.0, 45.0, 1, 0.9, 9)

    def feather(i: int, now: float) -> list:
        out: list = [ImuSample(i * 10, 255, (0.1, 0.2, 9.8), (0.0, 0.1, 0.2), (1.0, 2.0, float(i % 360)), None)]
        if i % 2 == 0:
            out.append(LaserRange(400.0 + i % 50, 0, 3.0, 0.2))
        return out

    emus = [
        GpsEmulator(gps, rate_hz=5.0, satellites=sats),
        FeatherEmulator(feather, rate_hz=100.0),
        TouchEmulator(lambda i, t: TouchReading(i * 50, 2600, 2700), rate_hz=20.0),
        MotorControllerEmulator(),
    ]
    lidar = LidarEmulator()
    for e in emus:
        e.start()
    lidar.start()
    conn.send(([e.path for e in emus], lidar.address))
    conn.recv()  # the parent says when it is done
    for e in emus:
        e.stop()
    lidar.stop()


def bench_end_to_end(seconds: float) -> dict[str, float]:
    from sgd.devices.drivers import FeatherDriver, GpsDriver, LidarDriver, MotorDriver, TouchDriver

    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=_emulators, args=(child, seconds))
    proc.start()
    (gps, feather, touch, motor), (host, port) = parent.recv()
    counts: dict[str, int] = {}

    def sink(msg) -> None:
        counts[msg.kind] = counts.get(msg.kind, 0) + 1

    drivers = [
        GpsDriver(gps, sink=sink),
        FeatherDriver(feather, sink=sink),
        TouchDriver(touch, sink=sink),
        MotorDriver(motor, sink=sink),
        LidarDriver(host, port, sink=sink),
    ]
    for d in drivers:
        d.start()
    for d in drivers:
        d.wait_connected(5)
    drivers[3].command(300, 300)  # type: ignore[attr-defined]
    time.sleep(1.0)
    counts.clear()
    r0 = resource.getrusage(resource.RUSAGE_SELF)
    w0 = time.monotonic()
    end = w0 + seconds
    while time.monotonic() < end:
        drivers[3].command(300, 300)  # type: ignore[attr-defined]
        time.sleep(0.1)
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    wall = time.monotonic() - w0
    snapshot = dict(counts)
    for d in drivers:
        d.stop()
    parent.send("done")
    proc.join(10)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    out = {f"{k}/s": v / wall for k, v in sorted(snapshot.items())}
    out["cpu_percent"] = 100.0 * cpu / wall
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="length of the end-to-end run")
    args = ap.parse_args(argv)
    c = bench_codecs()
    print("codec throughput (one core)")
    print(f"  NMEA, sgd NmeaCodec (frame+checksum+decode+fixes): {c['nmea']:10.0f} sentences/s")
    print(f"  NMEA, sgd NmeaCodec without fix merging:           {c['nmea_nofix']:10.0f} sentences/s")
    print(f"  NMEA, pynmea2.parse alone (split, fields lazy):    {c['pynmea2']:10.0f} sentences/s")
    print(f"  NMEA, pynmea2.parse + reading every field:         {c['pynmea2_all']:10.0f} sentences/s")
    print(f"    ratio sgd / pynmea2.parse alone:                  {c['nmea'] / c['pynmea2']:10.2f}")
    print(f"    ratio sgd / pynmea2 with fields read:             {c['nmea'] / c['pynmea2_all']:10.2f}")
    print(f"  TiM571 CoLa-A decode (811 beams + RSSI):           {c['cola']:10.0f} scans/s")
    print(f"  TiM571 CoLa-A encode:                              {c['cola_encode']:10.0f} scans/s")
    print(f"  Feather JSON lines:                                {c['feather']:10.0f} lines/s")
    # Decode share of one core at the robot's full rates.
    share = 100.0 * (23 * 5 / c["nmea"] + 15 / c["cola"] + 150 / c["feather"])
    print(
        f"  decoding alone at full rate (GPS 23 sentences x 5 Hz, lidar 15 Hz, Feather 150 lines/s): {share:.1f} % of a core"
    )
    e = bench_end_to_end(args.seconds)
    print(f"end to end, {args.seconds:g} s, drivers reading emulators (other process) over ptys and TCP")
    for k, v in e.items():
        if k != "cpu_percent":
            print(f"  {k:22s} {v:8.1f}")
    print(f"  driver process CPU: {e['cpu_percent']:.1f} % of one core (budget for recording: < 20 %)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

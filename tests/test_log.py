"""`sgd log`: recording the simulator and real device ports, reading back (also killed recordings),
info, export, plot, ROS bag import and replay — through the real `sgd` binary where a user would."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from sgd_cli.main import app
from typer.testing import CliRunner

from sgd.robotlog.info import log_info
from sgd.robotlog.mcapio import LogWriter, read_log
from tests.helpers.cli import HANG_GUARD_S

DATA = Path(__file__).resolve().parent / "data"
RATES = {
    "/gps/fix": 5.0,
    "/imu": 100.0,
    "/laser1d": 50.0,
    "/lidar/scan": 15.0,
    "/motor": 10.0,
    "/touch": 20.0,
    "/imu/temperature": 1.0,
}


@pytest.fixture(scope="module")
def sim_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """`sgd log record --sim --duration 60` at maximum speed (a few seconds), via the real binary."""
    from tests.helpers.cli import sgd_binary

    out = tmp_path_factory.mktemp("log") / "sim.mcap"
    proc = subprocess.run(
        [sgd_binary(), "log", "record", "--sim", "--duration", "60", "--speed", "max", "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=HANG_GUARD_S,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.startswith(f"sgd log record: {out}: 60.0 s simulated in ")
    return out


def test_record_sim_every_stream_at_its_rate_without_gaps(sim_log: Path, run_sgd) -> None:
    result = run_sgd("log", "info", str(sim_log), "--format", "json")
    assert result.returncode == 0, result.stderr
    info = json.loads(result.text)
    assert info["duration"] == pytest.approx(60.0, abs=0.05)
    assert (info["truncated"], info["indexed"]) == (False, True)
    streams = {s["topic"]: s for s in info["streams"]}
    for topic, rate in RATES.items():
        s = streams[topic]
        assert s["rate_hz"] == pytest.approx(rate, rel=1e-3), topic
        assert s["gaps"] == [] and s["max_interval"] == pytest.approx(1 / rate, rel=1e-3), topic
        assert s["count"] == pytest.approx(60 * rate, abs=1), topic
    for device in ("gps", "feather", "touch", "motor", "lidar"):
        assert streams[f"/raw/{device}"]["bytes"] > 0
    assert streams["/sim/truth"]["count"] == 601
    assert info["metadata"]["sgd"]["source"] == "sim"
    text = run_sgd("log", "info", str(sim_log)).text
    assert text.splitlines()[1].split() == [
        "topic",
        "schema",
        "count",
        "rate",
        "Hz",
        "duration",
        "s",
        "max",
        "gap",
        "s",
        "gaps",
    ]
    assert "/imu                 sgd.Imu                   6000   100.00     59.990     0.010     0" in text


def test_the_mcap_library_validates_the_log(sim_log: Path) -> None:
    from mcap.reader import make_reader

    with open(sim_log, "rb") as handle:
        reader = make_reader(handle, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None
        counted = sum(1 for _ in reader.iter_messages())
    assert counted == summary.statistics.message_count == 27426
    schemas = {s.name for s in summary.schemas.values()}
    assert {"foxglove.LocationFix", "foxglove.LaserScan", "sgd.Imu", "sgd.MotorState"} <= schemas
    # Every JSON channel carries a JSON Schema, every message is valid JSON of the channel's schema.
    encodings = {c.topic: c.message_encoding for c in summary.channels.values()}
    assert encodings["/gps/fix"] == "json" and encodings["/raw/gps"] == "application/octet-stream"
    scan = next(m for m in read_log(sim_log).messages({"/lidar/scan"}))
    assert len(scan.data["ranges"]) == 811
    assert scan.data["start_angle"] == pytest.approx(-2.35619, abs=1e-4)  # −135°: device −45° minus the forward 90°


def test_decoded_streams_match_the_raw_bytes(sim_log: Path) -> None:
    from sgd.devices.nmea import NmeaCodec

    raw = b"".join(m.data for m in read_log(sim_log).messages({"/raw/gps"}))
    sentences = [m for m in NmeaCodec(fixes=False).feed(raw)]
    assert sum(1 for m in sentences if type(m).__name__ == "GgaData") == 301
    fixes = [m.data for m in read_log(sim_log).messages({"/gps/fix"})]
    assert len(fixes) == 301 and all(53.55 < f["latitude"] < 53.56 for f in fixes)


def test_killed_recording_reads_back(tmp_path: Path, sgd_bin: str, run_sgd) -> None:
    out = tmp_path / "killed.mcap"
    proc = subprocess.Popen(
        [sgd_bin, "log", "record", "--sim", "--duration", "600", "--speed", "10", "-o", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    # kill it once whole chunks are on disk (waiting on the file, not on the clock: a busy machine
    # only makes this take longer)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        if out.exists() and out.stat().st_size > 0 and sum(1 for _ in read_log(out).messages()) > 0:
            break
        time.sleep(0.2)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(10)
    reader = read_log(out)
    assert not reader.indexed
    count = sum(1 for _ in reader.messages())
    assert reader.truncated or count > 0
    info = log_info(out)
    assert info.duration > 0.0  # what was written before the kill is readable
    assert info.stream("/imu") is not None
    result = run_sgd("log", "info", str(out))
    assert result.returncode == 0
    assert "truncated (read up to the last complete chunk)" in result.text


def test_truncation_at_every_kind_of_cut(tmp_path: Path) -> None:
    path = tmp_path / "a.mcap"
    with LogWriter(path) as writer:
        for i in range(300):
            writer.write(
                "/touch", "sgd.Touch", {"right": i, "left": 0}, log_time=1e9 + i / 20, publish_time=1e9 + i / 20
            )
            if i % 50 == 49:
                writer.flush()
    data = path.read_bytes()
    whole = sum(1 for _ in read_log(path).messages())
    assert whole == 300
    seen = []
    for cut in range(8, len(data), 97):
        part = tmp_path / "part.mcap"
        part.write_bytes(data[:cut])
        reader = read_log(part)
        seen.append(sum(1 for _ in reader.messages()))
        assert reader.truncated
    assert seen == sorted(seen) and seen[-1] == 300 and seen[0] == 0
    assert set(seen) >= {0, 50, 100, 150, 200, 250}  # whole chunks, nothing torn


def test_record_through_the_real_devices(tmp_path: Path, sgd_bin: str) -> None:
    """ptys + TCP + the real drivers: the simulator in device mode, `sgd log record` on its ports."""
    from sgd.sim.devicemode import DeviceSimulator

    out = tmp_path / "devices.mcap"
    with DeviceSimulator() as sim:
        p = sim.ports
        proc = subprocess.run(
            [sgd_bin, "log", "record", "--gps", p.gps, "--feather", p.feather, "--touch", p.touch,
             "--motor", p.motor, "--lidar", p.lidar_address, "--duration", "5", "-o", str(out)],
            capture_output=True, text=True, timeout=HANG_GUARD_S,
        )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "from gps, feather, touch, motor, lidar" in proc.stderr
    info = log_info(out)
    for topic, rate in RATES.items():
        if topic == "/imu/temperature":
            continue
        s = info.stream(topic)
        assert s is not None, topic
        # every device's stream is there; its rate on a busy machine is the machine's, so the rates
        # themselves are measured by tests/benchmarks/bench_devices.py and bench_record.py
        assert s.count >= rate, topic
    events = [m.data["event"] for m in read_log(out).messages({"/events"})]
    assert events.count("connected") == 5
    assert info.metadata["sgd"]["source"] == "devices"


def test_import_the_robot_localization_bag(tmp_path: Path, run_sgd) -> None:
    out = tmp_path / "x.mcap"
    result = run_sgd("log", "import", str(DATA / "rosbag" / "test2.bag"), "-o", str(out))
    assert result.returncode == 0, result.stderr
    assert result.stderr == f"sgd log import: {out}: 61.2 s; /imu/data 3061, /jackal_velocity_controller/odom 3060\n"
    info = json.loads(run_sgd("log", "info", str(out), "--format", "json").text)
    streams = {s["topic"]: s for s in info["streams"]}
    assert streams["/imu/data"]["rate_hz"] == pytest.approx(50.0, abs=0.1)
    assert streams["/jackal_velocity_controller/odom"]["rate_hz"] == pytest.approx(50.0, abs=0.1)
    assert (
        streams["/imu/data"]["schema"] == "sgd.Imu"
        and streams["/jackal_velocity_controller/odom"]["schema"] == "sgd.Odometry"
    )
    assert info["duration"] == pytest.approx(61.2, abs=0.05)
    again = run_sgd("log", "import", str(DATA / "rosbag" / "test2.bag"), "-o", str(out))
    assert (again.returncode, again.stderr) == (1, f"sgd: error: {out}: already exists (use --force to overwrite)\n")


def test_export_formats(sim_log: Path, run_sgd) -> None:
    csv_text = run_sgd("log", "export", str(sim_log), "--topic", "/motor").text.splitlines()
    assert csv_text[0] == "log_time,sample_time,timestamp,right,left,volt_v,temp_c,state,device_time_ms"
    assert len(csv_text) == 601
    geo = json.loads(run_sgd("log", "export", str(sim_log), "--format", "geojson").text)
    assert geo["features"][0]["geometry"]["type"] == "LineString"
    assert len(geo["features"]) == 302
    gpx = run_sgd("log", "export", str(sim_log), "--format", "gpx", "-t", "/sim/truth").text
    assert gpx.count("<trkpt") == 601
    bad = run_sgd("log", "export", str(sim_log), "--format", "gpx", "-t", "/imu")
    assert (bad.returncode, bad.stderr) == (
        1,
        "sgd: error: --topic /imu: sgd.Imu has no positions; GeoJSON/GPX need a GPS or truth stream\n",
    )
    missing = run_sgd("log", "export", str(sim_log), "-t", "/nope")
    assert missing.returncode == 1 and missing.stderr.startswith(
        "sgd: error: --topic /nope: not in the log (topics: /gps/fix,"
    )


@pytest.mark.slow
def test_plot_png_and_svg(sim_log: Path, tmp_path: Path, run_sgd) -> None:
    result = run_sgd("log", "plot", str(sim_log), "-o", str(tmp_path / "p.png"))
    assert (result.returncode, result.stderr) == (0, f"sgd log plot: {tmp_path / 'p.png'}: track, imu, odometry\n")
    assert (tmp_path / "p.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    result = run_sgd("log", "plot", str(sim_log), "-o", str(tmp_path / "p.svg"), "--kind", "imu")
    assert result.returncode == 0
    assert b"<svg" in (tmp_path / "p.svg").read_bytes()[:500]
    bad = run_sgd("log", "plot", str(sim_log), "-o", str(tmp_path / "p.jpg"))
    assert bad.returncode == 1 and not (tmp_path / "p.jpg").exists()


def test_replay_then_record_again(sim_log: Path, tmp_path: Path) -> None:
    """The raw bytes played on ptys + TCP and recorded again by the real drivers."""
    from sgd.robotlog.record import PortSpec, record_ports
    from sgd.robotlog.replay import LogReplay

    # The first 3 s of the simulated minute, at 1×.
    short = tmp_path / "short.mcap"
    with LogWriter(short) as writer:
        for m in read_log(sim_log).messages(raw=True):
            if m.raw and m.log_time - 1623751200_000_000_000 < 3_000_000_000:
                writer.write_raw(m.topic[5:], m.data, log_time=m.log_time / 1e9)
    out = tmp_path / "again.mcap"
    with LogReplay(short, speed=1.0) as player:
        ports = player.ports
        assert None not in ports.as_dict().values()
        done = threading.Event()

        def stop_when_played() -> None:
            player.wait(20)
            time.sleep(0.5)
            done.set()

        threading.Thread(target=stop_when_played, daemon=True).start()
        record_ports(
            out,
            PortSpec(gps=ports.gps, feather=ports.feather, touch=ports.touch, motor=ports.motor, lidar=ports.lidar),
            stop=done,
            duration=30,
        )
    info = log_info(out)
    assert info.stream("/imu").count >= 250  # type: ignore[union-attr]
    assert info.stream("/gps/fix").count >= 12  # type: ignore[union-attr]
    assert info.stream("/lidar/scan").count >= 40  # type: ignore[union-attr]
    assert info.stream("/imu").rate_hz == pytest.approx(100.0, rel=0.03)  # type: ignore[union-attr]


def test_cli_errors_are_one_line(tmp_path: Path, run_sgd) -> None:
    runner = CliRunner()
    result = runner.invoke(app, ["log", "record", "-o", str(tmp_path / "x.mcap")])
    assert result.exit_code == 1
    nothing = run_sgd("log", "record", "-o", str(tmp_path / "x.mcap"))
    assert (nothing.returncode, nothing.stderr) == (
        1,
        "sgd: error: record: give at least one device (--gps, --feather, --touch, --motor, --lidar) or --sim\n",
    )
    (tmp_path / "not.mcap").write_text("hello\n")
    bad = run_sgd("log", "info", str(tmp_path / "not.mcap"))
    assert (bad.returncode, bad.stderr) == (
        1,
        f"sgd: error: {tmp_path / 'not.mcap'}: not an MCAP file (sgd logs are MCAP)\n",
    )
    missing = run_sgd("log", "info", str(tmp_path / "none.mcap"))
    assert (missing.returncode, missing.stderr) == (1, f"sgd: error: {tmp_path / 'none.mcap'}: no such log file\n")
    lidar = run_sgd("log", "record", "--lidar", "host:99999", "-o", str(tmp_path / "y.mcap"))
    assert (lidar.returncode, lidar.stderr) == (1, "sgd: error: --lidar: port must be 1…65535, got 99999\n")
    scen = tmp_path / "s.yaml"
    scen.write_text("gnss: {model: galileo}\n", encoding="utf-8")
    bad_scenario = run_sgd("log", "record", "--sim", "--scenario", str(scen), "-o", str(tmp_path / "z.mcap"))
    assert bad_scenario.returncode == 1
    assert bad_scenario.stderr == f"sgd: error: {scen}: gnss.model: must be one of ublox6, rtk, got 'galileo'\n"
    assert not (tmp_path / "z.mcap").exists()
    not_bag = run_sgd("log", "import", str(tmp_path / "not.mcap"), "-o", str(tmp_path / "b.mcap"))
    assert not_bag.returncode == 1 and not_bag.stderr.startswith(f"sgd: error: {tmp_path / 'not.mcap'}: not a ROS bag")
    assert not (tmp_path / "b.mcap").exists()
    assert sys.executable  # the suite runs the venv's binary (conftest)

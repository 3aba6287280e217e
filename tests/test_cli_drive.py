"""``sgd drive`` on the command line: the real binary, real logs, the simulator."""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import pytest
import yaml

from tests.helpers import drive as kit

ROSBAG = Path(__file__).parent / "data" / "rosbag" / "test2.bag"
# robot_localization's own EKF on this bag ends here (its test's parameter file, see data/rosbag/README.md)
PEER_FINAL = (1.0206, 3.4292)


@pytest.fixture(scope="module")
def jackal(tmp_path_factory: pytest.TempPathFactory, sgd_bin: str) -> Path:
    """``sgd log import`` of robot_localization's test bag (a Jackal: odometry and IMU)."""
    import subprocess

    out = tmp_path_factory.mktemp("bag") / "jackal.mcap"
    proc = subprocess.run([sgd_bin, "log", "import", str(ROSBAG), "-o", str(out)], capture_output=True)
    assert proc.returncode == 0, proc.stderr
    return out


def test_localize_only_ends_where_robot_localization_does(run_sgd, jackal: Path, tmp_path: Path) -> None:
    result = run_sgd("drive", "--localize-only", str(jackal), "-o", "track.csv")
    assert result.returncode == 0, result.stderr
    rows = list(csv.DictReader(io.StringIO((tmp_path / "track.csv").read_text())))
    assert list(rows[0]) == [
        "t", "x", "y", "yaw", "lat", "lon", "v", "yaw_rate", "sigma_x", "sigma_y", "sigma_yaw", "odom_x", "odom_y", "odom_yaw",
    ]  # fmt: skip
    assert len(rows) == 1225  # 61.2 s at 20 Hz
    x, y = float(rows[-1]["x"]), float(rows[-1]["y"])
    assert math.hypot(x - PEER_FINAL[0], y - PEER_FINAL[1]) <= 0.5
    assert rows[-1]["lat"] == ""  # no GPS in the bag: metres of the odom frame
    assert result.stderr.startswith(
        f"sgd drive --localize-only: {jackal}: 1225 cycles over 61.2 s (imu 3061, odometry 3060); final x "
    )
    # GeoJSON needs a geographic frame
    geo = run_sgd("drive", "--localize-only", str(jackal), "-o", "track.geojson")
    assert geo.returncode == 1
    assert geo.stderr == (
        f"sgd: error: {jackal}: the log has no GPS, so the track is in metres of the odom frame: "
        "write CSV (-o TRACK.csv) instead of GeoJSON\n"
    )
    assert not (tmp_path / "track.geojson").exists()


@pytest.mark.slow
def test_bad_invocations_are_one_line_errors(run_sgd, tmp_path: Path) -> None:
    cases = [
        (("drive", "--from", "53.55,10.02"), "sgd: error: --to: the destination is needed (an address or lat,lon)\n"),
        (
            ("drive", "--to", "Berliner Tor 21", "--sim", "--gps", "/dev/ttyUSB0"),
            "sgd: error: --sim: drives the simulator; leave out --gps\n",
        ),
        (
            ("drive", "--to", "Berliner Tor 21", "--gnss", "rtk"),
            "sgd: error: --scenario/--gnss/--seed/--fast: only with --sim\n",
        ),
        (
            ("drive", "--to", "Berliner Tor 21", "--sim", "--gnss", "galileo"),
            "sgd: error: --gnss: ublox6 or rtk, got 'galileo'\n",
        ),
        (
            ("drive", "--to", "Berliner Tor 21", "--gps", "/dev/ttyUSB0"),
            "sgd: error: drive: every device is needed (the safety layers stop without them); missing: "
            "--feather, --touch, --motor, --lidar (or drive the simulator with --sim)\n",
        ),
        (("drive", "--localize-only", "missing.mcap"), "sgd: error: missing.mcap: no such log file\n"),
        (("drive", "--to", "x", "--robot", "nope.yaml"), "sgd: error: nope.yaml: no such robot file\n"),
    ]
    for args, expected in cases:
        result = run_sgd(*args)
        assert (result.returncode, result.stderr) == (1, expected), args


def _lane_files(tmp_path: Path, **scenario: object) -> tuple[Path, Path]:
    """The lane map and a scenario file placing the robot at its start (see tests.helpers.drive)."""
    area = kit.lane_osm(tmp_path / "lane.osm")
    lat, lon = kit.ll(*kit.LANE_START)
    doc = {"seed": 3, "area": str(area), "start": {"lat": lat, "lon": lon}, "heading": 90.0, **scenario}
    path = tmp_path / "lane.yaml"
    path.write_text(yaml.safe_dump(doc), encoding="utf-8")
    return area, path


@pytest.mark.slow
def test_a_fast_simulated_drive_prints_its_summary_and_logs(run_sgd, tmp_path: Path) -> None:
    area, scenario = _lane_files(tmp_path)
    start = "{:.7f},{:.7f}".format(*kit.ll(*kit.LANE_START))
    dest = "{:.7f},{:.7f}".format(*kit.ll(kit.LANE_START[0] + 30.0, kit.LANE_Y))
    result = run_sgd(
        "drive", "--sim", "--fast", "--scenario", str(scenario), "--map", str(area), "--from", start, "--to", dest,
        "--gnss", "rtk", "--profile", "jung_und_fit", "--format", "json", "--log", "drive.mcap",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["state"] == "arrived" and summary["detail"] == "arrived at the destination"
    assert summary["truth"]["destination_error_m"] <= 0.5
    assert summary["route_length_m"] == pytest.approx(30.0, abs=2.5)
    assert summary["cycle_p99_ms"] > 0  # the 10 ms budget is measured by tests/benchmarks/bench_drive.py
    assert "sgd drive: Route to " in result.stderr and "sgd drive: Start heading east" in result.stderr
    info = run_sgd("log", "info", "drive.mcap", "--format", "json")
    topics = {s["topic"] for s in json.loads(info.stdout)["streams"]}
    assert {"/drive/estimate", "/drive/decision", "/drive/status", "/drive/route", "/drive/announce"} <= topics
    assert {"/gps/fix", "/imu", "/motor", "/motor/command", "/lidar/scan", "/touch", "/laser1d"} <= topics


def test_a_route_the_battery_cannot_keep_20_percent_on_is_refused(run_sgd, tmp_path: Path) -> None:
    area, scenario = _lane_files(tmp_path, battery={"soc": 0.2})
    start = "{:.7f},{:.7f}".format(*kit.ll(*kit.LANE_START))
    dest = "{:.7f},{:.7f}".format(*kit.ll(*kit.LANE_DEST))
    result = run_sgd(
        "drive", "--sim", "--fast", "--scenario", str(scenario), "--map", str(area), "--from", start, "--to", dest
    )
    assert result.returncode == 1
    assert result.stderr.endswith("(at least 20 % must remain, S-1); not starting\n")
    assert "sgd drive: The battery is too low for this route. I will not start." in result.stderr
    assert result.stdout == b""


@pytest.mark.slow
def test_example_drive_script(tmp_path: Path, shell) -> None:
    """examples/drive.sh as a user runs it (a short destination: the first 44 m of the route to Stiftstraße 69)."""
    script = Path(__file__).parents[1] / "examples" / "drive.sh"
    done = shell(f"bash {script} out 53.554131889,10.023721853")
    assert done.returncode == 0, done.stderr
    out = tmp_path / "out"
    assert sorted(p.name for p in out.iterdir()) == [
        "drive.mcap",
        "drive.png",
        "info.txt",
        "summary.json",
        "track.geojson",
    ]
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert summary["state"] == "arrived" and summary["route_length_m"] == pytest.approx(
        49.2, abs=0.5
    )  # from the estimate at the start (issues 16–18 changed the map)
    assert summary["truth"]["position_rms_m"] < 0.7 * summary["truth"]["gps_rms_m"]  # fused beats the u-blox 6
    assert "sgd drive: Route to 53.5541319,10.0237219: 49 metres, about 1 minute.\n" in done.stderr
    track = json.loads((out / "track.geojson").read_text(encoding="utf-8"))
    assert track["type"] == "FeatureCollection" and track["features"]
    assert (out / "drive.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "drive.png").stat().st_mode & 0o777 == (out / "drive.mcap").stat().st_mode & 0o777
    assert "/drive/decision" in (out / "info.txt").read_text(encoding="utf-8")


def test_a_map_without_its_low_barriers_is_warned_about(run_sgd, tmp_path: Path) -> None:
    import shutil

    from sgd.data import data_path

    shutil.copy(data_path("lohmuehlenpark.npz"), tmp_path / "park.npz")
    args = ("drive", "--sim", "--fast", "--to", "53.554131889,10.023721853", "--from", "53.5537574,10.0240248")
    bare = run_sgd(*args, "--map", "park.npz", "--max-time", "1")
    warning = (
        "sgd: warning: no map of the barriers lower than the lidar's scan plane (give --hazards AREA.osm): "
        "only the lidar guards the robot\n"
    )
    assert bare.returncode == 3 and warning in bare.stderr.splitlines(keepends=True)
    given = run_sgd(*args, "--map", "park.npz", "--hazards", str(data_path("lohmuehlenpark.osm")), "--max-time", "1")
    assert given.returncode == 3 and "warning" not in given.stderr
    assert "stopped before the destination: time limit of 1 s" in given.stderr

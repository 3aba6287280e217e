"""The CLI: `sgd fetch --source` run as a user would, exact messages and exit codes."""

from __future__ import annotations

import gzip
from pathlib import Path

import pytest
from sgd_cli.main import app
from typer.testing import CliRunner

from sgd.geo import BBox
from sgd.osm.io import read_osm

BOX = "53.5545,10.0205,53.5565,10.0230"


WORKING = [
    "fetch",
    "validate",
    "augment",
    "mesh",
    "route",
    "serve",
    "calibrate-odom",
    "fit-covariance",
    "drive",
    "log",
]


def test_help_lists_only_working_commands(run_sgd) -> None:
    import typer

    group = typer.main.get_command(app)
    assert group.list_commands(None) == WORKING  # type: ignore[attr-defined,arg-type]
    result = run_sgd("--help")
    assert result.returncode == 0
    panel = result.text.split("Commands:\n")[1]
    assert [line.split()[0] for line in panel.splitlines() if line.startswith("  ") and line[2] != " "] == WORKING
    for name in WORKING:
        assert run_sgd(name, "--help").returncode == 0


def test_version(run_sgd) -> None:
    from sgd import __version__

    result = run_sgd("--version")
    assert (result.returncode, result.text) == (0, f"sgd {__version__}\n")


def test_acceptance_fetch_source_bbox(park_osm: Path, tmp_path: Path, run_sgd) -> None:
    """Issue 2: no node outside the bbox, every kept way's nodes present."""
    result = run_sgd("fetch", "--source", str(park_osm), "--bbox", BOX, "-o", "x.osm")
    assert result.returncode == 0, result.stderr
    data = read_osm(tmp_path / "x.osm")
    box = BBox(53.5545, 10.0205, 53.5565, 10.0230)
    assert data.nodes and all(box.contains(n.lat, n.lon) for n in data.nodes.values())
    assert all(ref in data.nodes for w in data.ways.values() for ref in w.nodes)
    assert result.stderr == (
        f"sgd fetch: bbox {BOX.replace('10.0230', '10.023')}: kept {len(data.nodes)} nodes, {len(data.ways)} ways, "
        f"{len(data.relations)} relations; 2031 nodes dropped; 25 ways cut at the border (3 extra pieces)\n"
    )


def test_fetch_source_stdin_to_stdout(park_osm: Path, run_sgd) -> None:
    result = run_sgd("fetch", "--source", "-", "--bbox", BOX, input=gzip.compress(park_osm.read_bytes()))
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith(b"<?xml version='1.0' encoding='UTF-8'?>\n<osm version='0.6' generator='sgd")
    assert result.stdout.count(b"<node ") == 532


def test_fetch_source_pbf_output(park_osm: Path, tmp_path: Path, run_sgd) -> None:
    result = run_sgd("fetch", "--source", str(park_osm), "--bbox", BOX, "-o", "x.osm.pbf")
    assert result.returncode == 0, result.stderr
    assert len(read_osm(tmp_path / "x.osm.pbf").nodes) == 532


HOSTILE = {
    "truncated.osm": (
        b"<osm version='0.6'><node id='1' lat='53.555' lon='10.022'/><way id='2'><nd ref='1'",
        "truncated XML",
    ),
    "laughs.osm": (
        b'<?xml version="1.0"?>\n<!DOCTYPE l [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;">]>\n<osm><node id="1" lat="1" lon="1"><tag k="x" v="&b;"/></node></osm>',
        "document type declarations",
    ),
    "xxe.osm": (
        b'<!DOCTYPE osm [<!ENTITY e SYSTEM "file:///etc/passwd">]><osm>&e;</osm>',
        "document type declarations",
    ),
    "binary.osm": (bytes(range(256)) * 40, "binary data"),
    "empty.osm": (b"", "empty input"),
}


@pytest.mark.parametrize("name", sorted(HOSTILE))
def test_hostile_input_one_line_no_output(name: str, tmp_path: Path, run_sgd) -> None:
    content, expected = HOSTILE[name]
    (tmp_path / name).write_bytes(content)
    result = run_sgd("fetch", "--source", name, "--bbox", BOX, "-o", "out.osm")
    assert result.returncode == 1
    assert result.stderr.startswith(f"sgd: error: {name}") and expected in result.stderr
    assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]  # no partial output, no temp file


def test_existing_output_survives_a_failure(tmp_path: Path, run_sgd) -> None:
    (tmp_path / "bad.osm").write_bytes(b"<osm><node id='1' lat='1' lon='1'>")
    (tmp_path / "out.osm").write_text("previous result")
    result = run_sgd("fetch", "--source", "bad.osm", "--bbox", BOX, "-o", "out.osm")
    assert result.returncode == 1
    assert (tmp_path / "out.osm").read_text() == "previous result"


def test_debug_shows_traceback(tmp_path: Path, sgd_bin: str) -> None:
    import os
    import subprocess

    (tmp_path / "bad.osm").write_bytes(b"")
    env = {**os.environ, "SGD_DEBUG": "1"}
    proc = subprocess.run(
        [sgd_bin, "fetch", "--source", "bad.osm"], cwd=tmp_path, env=env, capture_output=True, text=True
    )
    assert proc.returncode != 0 and "Traceback" in proc.stderr and "OsmParseError" in proc.stderr


runner = CliRunner()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["fetch", "--bbox", "53.56,10.02,53.55,10.03", "--print-query"],
            "bbox: south (53.56) must be less than north (53.55)",
        ),
        (["fetch", "--bbox", "1,2,3", "--print-query"], "bbox: expected S,W,N,E (four numbers), got '1,2,3'"),
        (
            ["fetch", "--bbox", "nan,2,3,4", "--print-query"],
            "bbox: every value must be a finite number, got (nan, 2.0, 3.0, 4.0)",
        ),
        (["fetch", "--bbox", "1,2,3,4", "--polygon", "x.geojson"], "--bbox and --polygon: give one area, not both"),
        (["fetch", "--source", "missing.osm"], "missing.osm: no such file"),
        (["fetch", "--endpoint", "ftp://x", "--no-cache"], "endpoint: expected an http(s) URL, got 'ftp://x'"),
    ],
)
def test_parameter_errors_exact(args: list[str], message: str) -> None:
    from sgd.errors import SgdError

    result = runner.invoke(app, args)
    # CliRunner sees the library exception; main() prints it as one line
    assert isinstance(result.exception, SgdError)
    assert str(result.exception) == message


def test_main_prints_one_line(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    import sys

    from sgd_cli.main import main

    monkeypatch.setattr(sys, "argv", ["sgd", "fetch", "--bbox", "1,2,3", "--print-query"])
    with pytest.raises(SystemExit) as info:
        main()
    assert info.value.code == 1
    captured = capsys.readouterr()
    assert (captured.out, captured.err) == ("", "sgd: error: bbox: expected S,W,N,E (four numbers), got '1,2,3'\n")


def test_polygon_geojson_errors(tmp_path: Path) -> None:
    (tmp_path / "bad.geojson").write_text("{not json")
    result = runner.invoke(app, ["fetch", "--polygon", str(tmp_path / "bad.geojson"), "--print-query"])
    assert str(result.exception).startswith(f"{tmp_path / 'bad.geojson'}: not valid JSON")
    (tmp_path / "point.geojson").write_text('{"type": "Point", "coordinates": [10, 53]}')
    result = runner.invoke(app, ["fetch", "--polygon", str(tmp_path / "point.geojson"), "--print-query"])
    assert str(result.exception) == "polygon: expected a Polygon or MultiPolygon, got Point"

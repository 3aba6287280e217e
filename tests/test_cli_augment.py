"""The CLI: `sgd augment` run as a user would (real binary), exact messages, exit codes, pipelines."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from sgd_cli.main import app
from typer.testing import CliRunner

from sgd.osm.io import read_osm

from .test_augment import SKETCH_OSM

NOW = "2026-01-15T12:00:00Z"
EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


@pytest.fixture
def sketch_file(tmp_path: Path) -> Path:
    path = tmp_path / "sketch.osm"
    path.write_bytes(SKETCH_OSM)
    return path


def test_summary_on_stderr_exact(sketch_file: Path, tmp_path: Path, run_sgd) -> None:
    result = run_sgd("augment", "sketch.osm", "-o", "out.osm", "--now", NOW)
    assert result.returncode == 0, result.stderr
    assert result.stdout == b""
    assert result.stderr == (
        "sgd: warning: way 107: unknown surface=moon; using the default\n"
        "sgd: warning: way 107: width=wide is not a plausible width; using the default\n"
        "sgd: warning: way 108: unknown highway=bogus (rules say: not walkable)\n"
        "sgd augment: sketch.osm: 7 walkable ways; not walkable: highway=bogus 1, highway=primary 1\n"
        "  highway: 5 osm, 2 mapped (cycleway→footway 1, path→footway 1), unknown: 'bogus' 1\n"
        "  surface: 3 mapped (concrete→asphalt 1, fine_gravel→compacted 1, sett→cobblestone 1), 4 default, "
        "unknown: 'moon' 1\n"
        "  width: 4 parsed, 3 default, unparsed: 'wide' 1\n"
        "  slope: 2 parsed, 5 default\n"
        "  hazard: 4 default, 3 rule (cycleway 1, driveway 1, unlit 1)\n"
        "  barrier: 1 osm, 2 mapped (gate→lift_gate 1, kerb→(none) 1), 1 rule\n"
        "  curb: 1 parsed, 2 default\n"
        "  addresses: 0 (0 entries, 0 from ranges)\n"
    )
    assert read_osm(tmp_path / "out.osm").ways[100].tags["surface"] == "cobblestone"
    quiet = run_sgd("-q", "augment", "sketch.osm", "-o", "out2.osm", "--now", NOW)
    assert (quiet.returncode, quiet.stderr) == (0, "")
    assert (tmp_path / "out.osm").read_bytes() == (tmp_path / "out2.osm").read_bytes()


def test_format_json_writes_the_summary(sketch_file: Path, tmp_path: Path, run_sgd) -> None:
    from sgd.map.augment import augment_osm
    from sgd.map.overlay import parse_time

    result = run_sgd("-q", "augment", "sketch.osm", "-o", "out.osm", "--now", NOW, "--format", "json")
    assert result.returncode == 0, result.stderr
    expected = augment_osm(read_osm(sketch_file), now=parse_time(NOW, what="now")).summary.as_dict()
    assert json.loads(result.stdout) == json.loads(json.dumps(expected))
    assert (tmp_path / "out.osm").is_file()


def test_stdin_to_stdout_and_pbf(sketch_file: Path, tmp_path: Path, run_sgd) -> None:
    piped = run_sgd("-q", "augment", "-", "--now", NOW, input=SKETCH_OSM)
    assert piped.returncode == 0, piped.stderr
    assert piped.stdout.startswith(b"<?xml version='1.0' encoding='UTF-8'?>\n<osm version='0.6' generator='sgd")
    to_file = run_sgd("-q", "augment", "sketch.osm", "-o", "a.osm", "--now", NOW)
    assert to_file.returncode == 0 and (tmp_path / "a.osm").read_bytes() == piped.stdout
    pbf = run_sgd("-q", "augment", "sketch.osm", "-o", "a.osm.pbf", "--now", NOW)
    assert pbf.returncode == 0, pbf.stderr
    assert read_osm(tmp_path / "a.osm.pbf").ways[100].tags == read_osm(tmp_path / "a.osm").ways[100].tags


def test_addresses_option_writes_both_formats(park_osm: Path, tmp_path: Path, run_sgd) -> None:
    result = run_sgd("-q", "augment", str(park_osm), "-o", "park.aug.osm", "--addresses", "park.adr", "--now", NOW)
    assert result.returncode == 0, result.stderr
    lines = (tmp_path / "park.adr").read_text(encoding="utf-8").splitlines()
    assert lines[0] == "# Address list"
    # the thesis's own line (thesis §7.4), now followed by the door it leads to (issue 16)
    assert any(line.split(" door=")[0] == "Berliner Tor 21 : 313339524" for line in lines)
    assert any(line.split(" door=")[0] == "Berliner Tor 17 : 3693927703" for line in lines)  # the campus's range 5-21
    result = run_sgd("-q", "augment", "park.aug.osm", "-o", "again.osm", "--addresses", "park.json", "--now", NOW)
    assert result.returncode == 0, result.stderr
    entries = json.loads((tmp_path / "park.json").read_text(encoding="utf-8"))["addresses"]
    assert {e["address"] for e in entries} >= {
        "Berliner Tor 21",
        "Stiftstraße 69",
        "Berliner Tor 5",
        "Berliner Tor 5-21",
    }
    assert (tmp_path / "again.osm").read_bytes() == (tmp_path / "park.aug.osm").read_bytes()
    stdout_list = run_sgd("-q", "augment", str(park_osm), "-o", "x.osm", "--addresses", "-", "--now", NOW)
    assert stdout_list.text.splitlines() == lines


def test_acceptance_overlay_closures_past_and_present(park_osm: Path, tmp_path: Path, run_sgd) -> None:
    (tmp_path / "overlay.yaml").write_text(
        "closures:\n"
        "  - {id: old, way: 528975063, reason: puddle, from: 2025-10-01T06:00:00Z, until: 2025-10-03T18:00:00Z}\n"
        "  - {id: now, way: 513377606, reason: construction site, from: 2026-01-10T07:00:00Z, until: 2026-03-31}\n",
        encoding="utf-8",
    )
    result = run_sgd("augment", str(park_osm), "-o", "c.osm", "--overlay", "overlay.yaml", "--now", NOW)
    assert result.returncode == 0, result.stderr
    assert "  closures: 1 active, 1 expired\n" in result.stderr
    plain = run_sgd("-q", "augment", str(park_osm), "-o", "p.osm", "--now", NOW)
    assert plain.returncode == 0
    closed, base = read_osm(tmp_path / "c.osm"), read_osm(tmp_path / "p.osm")
    assert closed.ways[528975063].tags == base.ways[528975063].tags  # past window: no effect
    assert {k: v for k, v in closed.ways[513377606].tags.items() if k not in base.ways[513377606].tags} == {
        "sgd:closed": "yes",
        "sgd:closed:reason": "construction site",
        "sgd:closed:from": "2026-01-10T07:00:00Z",
        "sgd:closed:until": "2026-04-01T00:00:00Z",
        "sgd:closed:id": "now",
    }
    assert closed.ways[513377606].nodes == base.ways[513377606].nodes  # marked, never deleted (P-3)


def test_example_pipeline_script(tmp_path: Path, shell) -> None:
    """examples/build_map.sh: fetch --source | augment with the example overlay, as a user runs it."""
    script = EXAMPLES / "build_map.sh"
    done = shell(f"SGD_NOW=2026-04-04T08:00:00Z bash {script} out")
    assert done.returncode == 0, done.stderr
    assert done.stderr.startswith("sgd fetch: bbox 53.5533,10.019,53.558,10.025: kept 1710 nodes")
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        "augment-summary.json",
        "park.addresses.json",
        "park.adr",
        "park.aug.osm",
    ]
    summary = json.loads((tmp_path / "out" / "augment-summary.json").read_text(encoding="utf-8"))
    assert summary["closures"]["active"] == ["park-footway-construction", "campus-square-market"]
    assert summary["closures"]["expired"] == ["puddle-2024"]
    assert summary["corrections"] == {"applied": 3, "tags_set": 3, "tags_removed": 0, "not_found": []}
    data = read_osm(tmp_path / "out" / "park.aug.osm")
    assert data.ways[513377605].tags["width"] == "2.5" and data.ways[513377605].tags["sgd:source:width"] == "overlay"
    assert data.nodes[4623635466].tags["entrance"] == "main"
    assert "Berliner Tor 5 : 4623635466" in (tmp_path / "out" / "park.adr").read_text(encoding="utf-8")
    # fetch kept only the area: nothing outside it was added by augment (P-10)
    bounds = data.header.bounds
    assert bounds is not None
    assert all(
        bounds.minlat <= n.lat <= bounds.maxlat and bounds.minlon <= n.lon <= bounds.maxlon for n in data.nodes.values()
    )


# -- errors ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("args", "files", "message"),
    [
        (["--format", "json"], {}, "--format json writes the summary to stdout: give the map a file with -o"),
        (["--addresses", "-"], {}, "--addresses -: stdout already carries the map or the summary; give a file"),
        (
            ["-o", "out.osm", "--now", "yesterday"],
            {},
            "--now: 'yesterday' is not an ISO 8601 time (e.g. 2026-12-13T08:00:00Z)",
        ),
        (["-o", "out.osm", "--overlay", "missing.yaml"], {}, "missing.yaml: no such file"),
        (
            ["-o", "out.osm", "--overlay", "o.yaml"],
            {"o.yaml": "closures:\n  - {id: a, way: 1, reason: x, until: soon}\n"},
            "o.yaml: closures[0] (a).until: 'soon' is not an ISO 8601 time (e.g. 2026-12-13T08:00:00Z)",
        ),
        (
            ["-o", "out.osm", "--overlay", "o.yaml"],
            {"o.yaml": "corrections:\n  - {way: 100, set: {sgd:closed: 'yes'}}\n"},
            "o.yaml: corrections[0].set: 'sgd:closed': sgd:* tags are written by sgd itself (use closures: to close)",
        ),
        (["-o", "out.osm", "--overlay", "o.yaml"], {"o.yaml": "closures: [unclosed\n"}, "o.yaml: not valid YAML"),
        (
            ["-o", "out.osm", "--overlay", "o.yaml"],
            {"o.yaml": "corrections:\n  - {way: 100, set: {width: '-2 m'}}\n"},
            "o.yaml: way/100: width='-2 m': not a width in 0.3–50 m",
        ),
        (
            ["-o", "out.osm", "--rules", "r.yaml"],
            {"r.yaml": "version: 1\n"},
            "r.yaml: section highway: is missing or not a mapping",
        ),
    ],
)
def test_errors_are_one_line_and_leave_no_output(
    sketch_file: Path, tmp_path: Path, run_sgd, args: list[str], files: dict[str, str], message: str
) -> None:
    for name, content in files.items():
        (tmp_path / name).write_text(content, encoding="utf-8")
    before = sorted(p.name for p in tmp_path.iterdir())
    result = run_sgd("augment", "sketch.osm", *args)
    assert result.returncode == 1
    assert result.stderr.startswith(f"sgd: error: {message}")
    assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # no partial output, no temp file


def test_bad_input_file(tmp_path: Path, run_sgd) -> None:
    (tmp_path / "bad.osm").write_bytes(b"<osm><node id='1' lat='1' lon='1'>")
    result = run_sgd("augment", "bad.osm", "-o", "out.osm")
    assert (
        result.returncode == 1 and result.stderr.startswith("sgd: error: bad.osm") and "truncated XML" in result.stderr
    )
    assert not (tmp_path / "out.osm").exists()


def test_cli_runner_sees_library_errors(sketch_file: Path) -> None:
    from sgd.errors import ParameterError

    result = CliRunner().invoke(app, ["augment", str(sketch_file), "--format", "json"])
    assert isinstance(result.exception, ParameterError)
    assert str(result.exception) == "--format json writes the summary to stdout: give the map a file with -o"
    usage = CliRunner().invoke(app, ["augment", str(sketch_file), "--format", "geojson"])
    assert usage.exit_code == 2

"""What a new user of ``sgd`` meets first: help texts, -q/-v anywhere, start-up imports, German
numbers, progress bars that count what they count, and the library twins of the commands."""

from __future__ import annotations

import inspect
import json
import subprocess
import sys
from pathlib import Path

import pytest
import typer
from sgd_cli.common import first_paragraph, progress_count, progress_unit
from sgd_cli.main import COMMANDS, app, load_command
from typer.testing import CliRunner

from sgd.drive.run import run_drive
from sgd.errors import ParameterError
from sgd.map.load import data_path
from sgd.robotlog.record import PortSpec
from sgd.routing.instructions import format_decimal
from tests.helpers import drive as kit
from tests.helpers.cli import HANG_GUARD_S

COMMAND_PATHS = [[name] for name in COMMANDS] + [
    ["log", sub] for sub in ("record", "info", "export", "plot", "import", "replay")
]
PARK_START = "53.5537574,10.0240248"


def _words(text: str) -> str:
    return " ".join(text.split())


@pytest.mark.parametrize("width", [80, 100])
def test_every_help_wraps_at_words_and_shows_flags_without_a_metavar(width: int) -> None:
    runner = CliRunner()
    for path in [[], *COMMAND_PATHS]:
        result = runner.invoke(app, [*path, "--help"], terminal_width=width)
        assert result.exit_code == 0, (path, result.output)
        text = result.output
        assert "<bool>" not in text, path
        long = [line for line in text.splitlines() if len(line) > width]
        assert not long, (path, long)
        if path:
            command = load_command(path[0]) if len(path) == 1 else load_command("log").commands[path[1]]  # type: ignore[union-attr]
            # the first paragraph is all there, word for word: no word was cut at the margin
            assert first_paragraph(command.help) in _words(text), path
        for flag in ("-q, --quiet", "-v, --verbose", "-h, --help"):
            assert flag in text, (path, flag)


def test_the_short_help_of_sgd_help_is_each_commands_first_paragraph() -> None:
    for name, entry in COMMANDS.items():
        command = load_command(name)
        assert entry.short_help == first_paragraph(command.help), name


def test_help_on_a_terminal_of_80_and_100_columns(run_sgd, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COLUMNS", "80")
    narrow = run_sgd("route", "--help")
    monkeypatch.setenv("COLUMNS", "100")
    wide = run_sgd("route", "--help")
    assert narrow.returncode == wide.returncode == 0
    assert narrow.text.splitlines()[:4] == [
        "Usage: sgd route [OPTIONS] [DEST]",
        "",
        "  Plan a route that suits the user: surfaces, kinds of way, slopes, kerbs,",
        "  steps; keeps right.",
    ]
    assert wide.text.splitlines()[2] == (
        "  Plan a route that suits the user: surfaces, kinds of way, slopes, kerbs, steps; keeps right."
    )
    # the example stays one line, as typed
    assert '    sgd route "Berliner Tor 21" --from 53.5537574,10.0240248' in narrow.text.splitlines()
    assert "  --list-profiles                 List the profiles and exit." in narrow.text.splitlines()


def test_quiet_and_verbose_mean_the_same_after_the_subcommand(run_sgd, tmp_path: Path) -> None:
    park = str(data_path("lohmuehlenpark.osm"))
    plain = run_sgd("augment", park, "-o", "a.osm")
    assert plain.returncode == 0
    assert plain.stderr.startswith("sgd: warning: address Lübecker Straße (node/1374832819): no routable node")
    assert "\nsgd augment: " in plain.stderr
    for args in (("-q", "augment", park, "-o", "b.osm"), ("augment", park, "-o", "c.osm", "-q")):
        quiet = run_sgd(*args)
        assert (quiet.returncode, quiet.stderr) == (0, ""), args
    assert (tmp_path / "a.osm").read_bytes() == (tmp_path / "c.osm").read_bytes()
    before = run_sgd("-v", "route", "Berliner Tor 21", "--from", PARK_START, "--quiet")
    assert (before.returncode, before.stderr) == (0, "")  # the later word wins
    verbose = run_sgd("validate", park, "-v")
    after = run_sgd("-v", "validate", park)
    assert verbose.returncode == after.returncode
    assert verbose.stdout == after.stdout
    assert verbose.stderr == after.stderr
    assert verbose.stderr.startswith(f"sgd: info: validating {park}: ")
    bad = run_sgd("log", "info", "missing.mcap", "-q")
    assert bad.returncode == 1 and bad.stderr.startswith("sgd: error: ")  # errors stay


def _imported(*argv: str, cwd: Path) -> set[str]:
    """The modules ``sgd ARGV`` has imported when it ends (in a fresh interpreter).

    Run away from the checkout: ``python -c`` puts its working directory first on the path,
    where the source tree's ``sgd`` would shadow the installed one (which alone has the profiles).
    """
    code = (
        "import sys\n"
        "from sgd_cli.main import main\n"
        f"sys.argv = ['sgd', *{list(argv)!r}]\n"
        "try:\n    main()\nexcept SystemExit:\n    pass\n"
        "sys.stderr.write('\\n'.join(sorted(sys.modules)))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=HANG_GUARD_S, check=False, cwd=cwd
    )
    return set(done.stderr.splitlines())


def test_sgd_help_imports_no_command_and_route_only_what_it_uses(tmp_path: Path) -> None:
    help_modules = _imported("--help", cwd=tmp_path)
    assert "sgd_cli.main" in help_modules
    assert not {
        m
        for m in help_modules
        if m.startswith("sgd_cli.") and m not in ("sgd_cli.main", "sgd_cli.common", "sgd_cli.coercion")
    }
    assert not {m for m in help_modules if m.split(".")[0] in ("rich", "pydantic", "numpy")}
    route_modules = _imported("route", "Berliner Tor 21", "--from", PARK_START, cwd=tmp_path)
    assert "sgd.routing.router" in route_modules
    unused = ("sgd.server.service", "sgd.drive", "sgd.sim", "sgd.robotlog", "matplotlib", "sgd_cli.drive", "rich")
    # typer's pydantic conversion (≈ 150 ms) is skipped for plain values (sgd_cli.coercion), and np.ma
    unused += ("pydantic", "numpy.ma.")
    assert not {m for m in route_modules if m.startswith(unused) or m == "numpy.ma"}


def test_german_instructions_write_a_decimal_comma(run_sgd) -> None:
    de = run_sgd("route", "Berliner Tor 21", "--from", PARK_START, "--lang", "de")
    en = run_sgd("route", "Berliner Tor 21", "--from", PARK_START)
    assert de.returncode == en.returncode == 0
    assert de.text.splitlines()[1] == "298 m, etwa 6 min bei 0,9 m/s; Kosten 305,4; 99 % auf der rechten Wegseite"
    assert en.text.splitlines()[1] == "298 m, about 6 min at 0.9 m/s; cost 305.4; 99 % on the right half of the way"
    assert format_decimal(1.5, ".1f", lang="de") == "1,5"
    assert format_decimal(1.5, ".1f", lang="en") == "1.5"
    with pytest.raises(ParameterError):
        format_decimal(1.5, lang="fr")


def test_progress_bars_count_what_they_count() -> None:
    assert progress_unit("reading park.osm") == "bytes"
    assert progress_unit("downloading") == "bytes"
    assert progress_unit("recording") == "s"
    assert progress_unit("simulating") == "simulated s"
    assert progress_unit("meshing: lanes") == "stages"
    assert progress_unit("checking") == "elements"
    assert progress_count(1_234_567, 5_000_000, "bytes") == "1.2 MB/5.0 MB"
    assert progress_count(512, None, "bytes") == "512 bytes"
    assert progress_count(12.4, 60, "s") == "12/60 s"
    assert progress_count(30, 120, "simulated s") == "30/120 simulated s"
    assert progress_count(2, 4, "stages") == "2/4 stages"
    assert progress_count(1200, None, "elements") == "1200 elements"


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"dest": " "}, "--to: the destination is needed (an address or lat,lon)"),
        (
            {"sim": True, "ports": PortSpec(gps="/dev/ttyUSB0", lidar=("h", 2112))},
            "--sim: drives the simulator; leave out --gps, --lidar",
        ),
        ({"gnss": "rtk"}, "--scenario/--gnss/--seed/--fast: only with --sim"),
        ({"sim": True, "gnss": "galileo"}, "--gnss: ublox6 or rtk, got 'galileo'"),
        ({"sim": True, "fast": True, "speak": True}, "--speak: not with --fast (the drive runs faster than speech)"),
        (
            {"server": "127.0.0.1:7070", "addresses": "park.adr"},
            "--addresses: not with --server (the server has its own map and profiles)",
        ),
        (
            {"server": "127.0.0.1:7070", "profiles": ["more.yaml"]},
            "--profiles: not with --server (the server has its own map and profiles)",
        ),
        (
            {"server": "127.0.0.1:7070", "map_path": "park.nav"},
            "--server and --map: give one (the server has its own map)",
        ),
        ({"block_time": 0.5}, "--block-time: must be ≥ 1 s, got 0.5"),
        ({"max_time": -1.0}, "--max-time: must be ≥ 0 s, got -1.0"),
    ],
)
def test_run_drive_names_the_option_that_does_not_fit(kwargs: dict, message: str) -> None:
    with pytest.raises(ParameterError) as caught:
        run_drive(**{"dest": "Berliner Tor 21", **kwargs})
    assert str(caught.value) == message


def test_run_drive_options_are_keyword_only() -> None:
    params = inspect.signature(run_drive).parameters
    assert [p.name for p in params.values() if p.kind is not inspect.Parameter.KEYWORD_ONLY] == ["dest"]


def test_drive_takes_addresses_and_profiles_like_route(run_sgd, tmp_path: Path) -> None:
    area = kit.lane_osm(tmp_path / "lane.osm")
    (tmp_path / "lane.adr").write_text("# Address list\nMitte 1 : 2\n", encoding="utf-8")
    (tmp_path / "slow.yaml").write_text("name: slow_walker\ndescription: Slow.\nwalking_speed: 0.5\n", encoding="utf-8")
    start = "{:.7f},{:.7f}".format(*kit.ll(*kit.LANE_START))
    result = run_sgd(
        "drive", "--sim", "--fast", "--map", str(area), "--addresses", "lane.adr", "--profiles", "slow.yaml",
        "--profile", "slow_walker", "--from", start, "--to", "Mitte 1", "--max-time", "15", "--format", "json", "-q",
    )  # fmt: skip
    assert result.returncode == 3, result.stderr  # stopped by the time limit, before the destination
    summary = json.loads(result.stdout)
    # 15 s: the start waits up to 8 s for the lidar to match the map (issue 17) before it plans
    assert summary["detail"] == "time limit of 15 s"
    assert summary["route_length_m"] == pytest.approx(70.0, abs=2.5)  # to node 2, x = 0
    assert summary["progress_m"] <= 0.5 * 15 + 0.5  # at most the profile's 0.5 m/s
    refused = run_sgd("drive", "--to", "Mitte 1", "--server", "127.0.0.1:9", "--addresses", "lane.adr")
    assert (refused.returncode, refused.stderr) == (
        1,
        "sgd: error: --addresses: not with --server (the server has its own map and profiles)\n",
    )


def test_the_log_group_lists_whole_first_lines() -> None:
    group = typer.main.get_command(app).get_command(None, "log")  # type: ignore[attr-defined,arg-type]
    help_text = CliRunner().invoke(app, ["log", "--help"], terminal_width=80).output
    assert "..." not in help_text.split("Commands:")[1]
    assert "  replay  Play a log's raw device bytes on pseudo-terminals and a TCP socket," in help_text
    assert sorted(group.commands) == ["export", "import", "info", "plot", "record", "replay"]

"""The 14 findings of issue 20 (hardening), one test or more each; see docs/hardening.md.

Each test failed on the code before the fix (checked once by running this file against it).
"""

from __future__ import annotations

import asyncio
import bz2
import functools
import gzip
import json
import logging
import os
import re
import select
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sgd.devices.codec import CodecStats, LineFramer
from sgd.devices.feather import FeatherCodec
from sgd.devices.motor import MotorCodec
from sgd.devices.nmea import FixAccumulator, encode_sentence, parse_sentence
from sgd.errors import InputError, SgdError
from sgd.geo import parse_area
from sgd.map.graph import GraphFormatError, load_graph
from sgd.map.load import default_map_path
from sgd.osm.extract import Clipper, Selection
from sgd.osm.io import OsmReader, read_osm
from sgd.server.client import MapClient
from sgd.server.obstacles import ObstacleStore
from tests.helpers.cli import HANG_GUARD_S
from tests.helpers.serve import THESIS_START, Clock, LineClient, MakeServer, SgdServe, sgd_binary


def _route_stretch(port: int, **client: Any) -> tuple[tuple[float, float], tuple[float, float]]:
    with MapClient("127.0.0.1", port, **client) as robot:
        route = robot.route(start=THESIS_START, address="Berliner Tor 21")
    w, v = route["waypoints"][5], route["waypoints"][6]
    return (w["lat"], w["lon"]), (v["lat"], v["lon"])


# -- 1. one host cannot lock out the fleet -------------------------------------------------------


def test_a_flood_of_unauthenticated_sockets_leaves_the_robots_served(make_server: MakeServer) -> None:
    """60 idle sockets from this host (the limit is 16): the robot with the token is still served."""
    server = make_server(token="fleet", host="127.0.0.1", max_connections=16, max_unauthenticated_per_peer=4)
    flood = [socket.create_connection(("127.0.0.1", server.port), timeout=10) for _ in range(60)]
    try:
        time.sleep(0.2)  # let the server accept them all
        with MapClient("127.0.0.1", server.port, token="fleet", robot="A") as robot:
            route = robot.route(start=THESIS_START, address="Berliner Tor 21")
            assert route["length_m"] > 0
            health = robot.health()
        # the flood holds at most the unauthenticated pool's share of this peer
        assert health["connections"] <= 4 + 1
    finally:
        for sock in flood:
            sock.close()


def test_a_silent_flood_costs_no_task_and_one_log_line_a_second(
    make_server: MakeServer, caplog: pytest.LogCaptureFixture
) -> None:
    """40 sockets that never send a byte (the pool of the peer is 4): they reach the server
    after the kernel's deferral (1 s here), and are closed without a stream, a task or a log
    line each; the robot is served meanwhile (the flood benchmark measures the delay)."""

    async def tasks() -> int:
        return len(asyncio.all_tasks())

    server = make_server(token="fleet", host="127.0.0.1", max_unauthenticated_per_peer=4, auth_timeout_s=1.0)
    before = server.call(tasks)
    caplog.set_level(logging.INFO, logger="sgd.server.service")
    flood = [socket.create_connection(("127.0.0.1", server.port), timeout=30) for _ in range(40)]
    try:
        closed: set[int] = set()
        deadline = time.monotonic() + 60
        while len(closed) < 36 and time.monotonic() < deadline:
            readable, _, _ = select.select([s for i, s in enumerate(flood) if i not in closed], [], [], 0.5)
            closed |= {flood.index(s) for s in readable}
        assert len(closed) >= 36  # all but the pool's 4 (or the pool's 4 too, at their deadline)
        assert server.call(tasks) <= before + 1  # no task per silent socket
        with MapClient("127.0.0.1", server.port, token="fleet", robot="A") as robot:
            assert robot.route(start=THESIS_START, address="Berliner Tor 21")["length_m"] > 0
    finally:
        for sock in flood:
            sock.close()
    time.sleep(1.2)  # the summary of the last second
    shed = [r.getMessage() for r in caplog.records if "in the last second" in r.getMessage()]
    assert shed and len(shed) <= 6, shed  # one line per second and kind, not one per socket
    assert sum(int(re.search(r": (\d+) in the last second", line)[1]) for line in shed) >= 32  # type: ignore[index]


def test_an_unauthenticated_connection_is_closed_at_the_deadline(make_server: MakeServer) -> None:
    server = make_server(auth_timeout_s=0.3)
    with LineClient(server.port) as silent:
        answer = silent.answer()
        assert answer["error"]["code"] == "unauthorized" and silent.closed_by_server()


def test_keep_alive_newlines_do_not_reset_the_idle_time(make_server: MakeServer) -> None:
    server = make_server(idle_timeout_s=0.5)
    with LineClient(server.port, timeout=20) as client:
        assert client.ask({"mode": 4})["ok"]
        answer: dict[str, Any] | None = None
        for _ in range(100):  # at most 10 s of a newline every 0.1 s
            try:
                client.send(b"\n")
            except (BrokenPipeError, ConnectionError):
                break
            readable, _, _ = select.select([client.sock], [], [], 0.1)
            if readable:
                answer = client.answer()
                break
        assert answer is not None and answer["error"]["code"] == "idle"


# -- 2. obstacles have owners -------------------------------------------------------------------


def test_robot_b_cannot_clear_robot_a_report(make_server: MakeServer, tmp_path: Path) -> None:
    from sgd.server.protocol import ForbiddenError  # new with the fix: imported here so the file loads before it

    db = tmp_path / "owned.db"
    with ObstacleStore(db) as store:
        secret_a = store.add_credential("A")
        secret_b = store.add_credential("B")
    server = make_server(db=db, token="fleet", operator_token="boss")
    position, next_point = _route_stretch(server.port)
    with MapClient("127.0.0.1", server.port, token=secret_a, robot="A") as a:
        mine = a.report_obstacle(position, next_point)
    assert mine["reporter"] == "A"
    with MapClient("127.0.0.1", server.port, token=secret_b, robot="B") as b:
        with pytest.raises(ForbiddenError, match="another robot"):
            b.clear(mine["id"])
        answer = b.request({"mode": 3, "all": True})
        assert answer["cleared"] == [] and answer["kept"] == 1
    # the fleet token cannot pass for A, whose credential is its own
    with LineClient(server.port) as raw:
        spoof = raw.ask({"mode": 3, "obstacle": mine["id"], "robot": "A", "token": "fleet"})
        assert spoof["error"]["code"] == "unauthorized"
        anonymous = raw.ask({"mode": 3, "all": True, "token": "fleet"})
        assert anonymous["ok"] and anonymous["cleared"] == []
    with MapClient("127.0.0.1", server.port, token="boss") as operator:
        assert operator.clear(all=True) == [mine["id"]]
    server.stop()
    with ObstacleStore(db) as store:
        cleared = store.get(mine["id"])
        assert cleared is not None and cleared.cleared_by == "operator" and cleared.reporter == "A"
        stored = store.credentials()
    assert set(stored) == {"A", "B"} and all(secret_a.encode() not in digest for _, _, digest in stored.values())


def test_every_change_is_attributed_in_the_log(make_server: MakeServer, caplog: pytest.LogCaptureFixture) -> None:
    server = make_server(token="fleet")
    position, next_point = _route_stretch(server.port)
    with (
        caplog.at_level(logging.INFO, logger="sgd.server.service"),
        MapClient("127.0.0.1", server.port, token="fleet", robot="sgd-7") as robot,
    ):
        obstacle = robot.report_obstacle(position, next_point)
        assert robot.clear(obstacle["id"]) == [obstacle["id"]]
    text = "\n".join(r.getMessage() for r in caplog.records)
    assert f"obstacle {obstacle['id']} reported by sgd-7" in text
    assert f"obstacles cleared by sgd-7 (robot): {obstacle['id']}" in text
    assert "mode=report outcome=ok" in text and "by=sgd-7" in text


# -- 3. the obstacle list is paged and built off the event loop -----------------------------------


def test_the_obstacle_list_comes_in_pages(make_server: MakeServer) -> None:
    server = make_server(max_page=4)
    position, next_point = _route_stretch(server.port)
    with MapClient("127.0.0.1", server.port) as robot:
        ids = [robot.report_obstacle(position, next_point)["id"] for _ in range(10)]
        first = robot.request({"mode": 2})
        assert len(first["obstacles"]) == 4 and first["total"] == 10 and first["next_offset"] == 4
        last = robot.request({"mode": 2, "offset": 8})
        assert [o["id"] for o in last["obstacles"]] == ids[8:] and last["next_offset"] is None
        assert [o["id"] for o in robot.obstacles()] == ids  # the client pages through all


# -- 4. the database is bounded ----------------------------------------------------------------


def test_the_obstacle_database_keeps_a_bounded_number_of_rows(tmp_path: Path) -> None:
    clock = Clock()
    with ObstacleStore(tmp_path / "o.db", clock=clock) as store:
        for _ in range(120):
            store.add((53.55, 10.02), (53.5501, 10.0201))
            store.clear()
        active = store.add((53.55, 10.02), (53.5501, 10.0201))
        assert store.prune(older_than_s=86400, max_rows=50) == 71
        assert store.count() == 50 and store.get(active.id) is not None  # active rows are never deleted
        clock.now += 2 * 86400  # everything expired or cleared more than the retention time ago
        store.prune(older_than_s=86400, max_rows=50)
        assert store.count() == 0
        before, after = store.vacuum()
        assert after <= before


# -- 5. log fields escaped, lone surrogates refused --------------------------------------------


def test_lone_surrogates_are_bad_requests_and_log_lines_cannot_be_forged(
    make_server: MakeServer, caplog: pytest.LogCaptureFixture
) -> None:
    server = make_server()
    with caplog.at_level(logging.INFO, logger="sgd.server.service"), LineClient(server.port) as client:
        for field in ("id", "address", "robot", "note", "token"):
            request = b'{"mode": 0, "start": [53.5537574, 10.0240248], "%s": "x\\ud800"}' % field.encode()
            answer = client.ask(request)
            assert answer["error"]["code"] == "bad_request", field
        forged = client.ask({"mode": 5, "id": "7 outcome=ok\n2027-01-01T00:00:00Z sgd serve: peer=evil"})
        assert forged["ok"]
        assert client.ask({"mode": 5})["ok"]  # the connection stays usable
    messages = [r.getMessage() for r in caplog.records if r.name == "sgd.server.service"]
    assert not any(r.exc_info for r in caplog.records)
    assert all("\n" not in m for m in messages)
    assert any("id=7\\x20outcome\\x3dok\\x0a" in m for m in messages)


# -- 6. workers end with their parent -------------------------------------------------------------


def _children(pid: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                found.append(int(entry.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_route_workers_end_when_the_server_is_killed(tmp_path: Path) -> None:
    server = SgdServe(tmp_path, "--processes", "1", "--obstacles", str(tmp_path / "o.db"))
    try:
        workers = _children(server.proc.pid)
        assert workers, "the server has no worker processes"
        server.proc.send_signal(signal.SIGKILL)
        server.proc.wait(10)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and any(_alive(p) for p in workers):
            time.sleep(0.1)
        left = [p for p in workers if _alive(p)]
        for p in left:  # clean up what the bug would have left
            os.kill(p, signal.SIGKILL)
        assert not left, f"worker processes {left} outlived the killed server"
    finally:
        server.stop()


# -- 7. inputs that decompress or expand are bounded ---------------------------------------------


def _tag_bomb(path: Path, tags: int) -> None:
    with gzip.open(path, "wb", compresslevel=9) as out:
        out.write(b'<osm version="0.6"><node id="1" lat="0" lon="0">')
        chunk = b"".join(b'<tag k="k%d" v="v"/>' % i for i in range(1000))
        for _ in range(tags // 1000):
            out.write(chunk)
        out.write(b"</node></osm>")


def test_a_gzipped_tag_bomb_is_refused_at_the_limit(tmp_path: Path) -> None:
    bomb = tmp_path / "bomb.osm.gz"
    _tag_bomb(bomb, 20_000)
    with pytest.raises(InputError, match=r"bomb\.osm\.gz: node 1: tags: more than the limit of 5,000"):
        read_osm(bomb)
    done = subprocess.run([sgd_binary(), "validate", str(bomb)], capture_output=True, text=True, timeout=120)
    assert done.returncode != 0 and "Traceback" not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and "SGD_MAX_TAGS_PER_ELEMENT" in done.stderr


def test_decompressed_bytes_are_bounded(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    bomb = tmp_path / "zeros.osm.bz2"
    bomb.write_bytes(bz2.compress(b'<osm version="0.6">' + b" " * 3_000_000 + b"</osm>"))
    monkeypatch.setenv("SGD_MAX_DECOMPRESSED_BYTES", "1000000")
    with pytest.raises(InputError, match="decompresses to more than 1,000,000 bytes"):
        read_osm(bomb)
    monkeypatch.setenv("SGD_MAX_DECOMPRESSED_BYTES", "4000000")  # raised: the file reads
    assert len(read_osm(bomb)) == 0


# -- 8. YAML ------------------------------------------------------------------------------------

_LAUGHS = (
    "a: &a [x, x, x, x, x, x, x, x, x]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a]\nc: [*b, *b, *b, *b, *b, *b, *b]\n"
)


def _one_line_error(fn: Callable[[], object]) -> str:
    with pytest.raises(SgdError) as caught:
        fn()
    text = str(caught.value)
    assert "\n" not in text and len(text) < 400
    return text


def test_yaml_alias_bombs_are_refused_in_every_file(tmp_path: Path) -> None:
    from sgd.map.overlay import read_overlay
    from sgd.robot.params import load_robot
    from sgd.routing.profiles import load_profiles
    from sgd.sim.scenario import load_scenario

    bomb = tmp_path / "bomb.yaml"
    bomb.write_text(_LAUGHS)
    for load in (load_scenario, load_robot, load_profiles, read_overlay):
        text = _one_line_error(lambda load=load: load(bomb))  # type: ignore[misc]
        assert "bomb.yaml" in text and "aliases" in text and "x, x" not in text


def test_a_profile_key_that_is_null_or_a_number_is_a_one_line_error(tmp_path: Path) -> None:
    """Found by the fuzzer: ``&steps: impassable`` (an anchor where the key was) makes a null
    key, and naming the first unknown key sorted None against strings (a TypeError)."""
    from sgd.routing.profiles import load_profiles

    default = (Path(__file__).parent.parent / "profiles" / "default.yaml").read_text(encoding="utf-8")
    for section, key in (("limits", "  &steps: impassable"), ("right_keeping", "  1: 2"), (None, "~: 1")):
        text = default.replace(f"{section}:", f"{section}:\n{key}", 1) if section else default + f"{key}\n"
        path = tmp_path / "default.yaml"
        path.write_text(text, encoding="utf-8")
        assert "(not a name): unknown key" in _one_line_error(functools.partial(load_profiles, path))


def test_yaml_depth_dates_and_huge_numbers_are_one_line_errors(tmp_path: Path) -> None:
    from sgd.map.overlay import read_overlay
    from sgd.routing.profiles import load_profiles

    deep = tmp_path / "deep.yaml"
    deep.write_text("a: " + "[" * 3000 + "]" * 3000 + "\n")
    assert "nested deeper than 64" in _one_line_error(lambda: read_overlay(deep))
    date = tmp_path / "date.yaml"
    date.write_text("closures:\n  - id: x\n    way: 1\n    reason: works\n    until: 2026-06-31\n")
    text = _one_line_error(lambda: read_overlay(date))
    assert "date.yaml" in text and "until" in text and "2026-06-31" in text and "line 5" in text
    speed = tmp_path / "speedy.yaml"
    speed.write_text("name: speedy\nwalking_speed: " + "9" * 400 + "\n")
    text = _one_line_error(lambda: load_profiles(speed))
    assert "walking_speed" in text and "more than 30 digits" in text and "9" * 60 not in text


# -- 9. ids --------------------------------------------------------------------------------------


def test_ids_beyond_64_bits_and_duplicate_ids_are_refused(tmp_path: Path) -> None:
    big = tmp_path / "big.osm"
    big.write_text(f'<osm version="0.6">\n<node id="{2**64}" lat="0" lon="0"/>\n</osm>\n')
    with pytest.raises(InputError, match=r"big\.osm:2: node id 18446744073709551616 is outside the 64-bit range"):
        read_osm(big)
    ref = tmp_path / "ref.osm"
    ref.write_text(f'<osm version="0.6">\n<way id="1">\n<nd ref="{-(2**63) - 1}"/>\n</way>\n</osm>\n')
    with pytest.raises(InputError, match="outside the 64-bit range"):
        read_osm(ref)
    twice = tmp_path / "twice.osm"
    twice.write_text(
        '<osm version="0.6">\n<node id="5" lat="0" lon="0"/>\n<node id="6" lat="0" lon="0"/>\n'
        '<node id="5" lat="1" lon="1"/>\n</osm>\n'
    )
    with pytest.raises(InputError, match=r"duplicate node 5: at line 2 and at line 4"):
        read_osm(twice)


# -- 10. .npz maps -----------------------------------------------------------------------------


def test_damaged_npz_maps_are_one_clear_error(tmp_path: Path) -> None:
    source = default_map_path()
    good = load_graph(source)
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(source.read_bytes()[: source.stat().st_size // 2])
    with pytest.raises(GraphFormatError, match="truncated"):
        load_graph(truncated)
    with np.load(source, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    broken = dict(arrays, target=arrays["target"] + good.n_nodes)
    out_of_range = tmp_path / "range.npz"
    np.savez(out_of_range, **broken)
    with pytest.raises(GraphFormatError, match="target holds indices outside"):
        load_graph(out_of_range)
    short = dict(arrays, lat=arrays["lat"][:-1])
    shape = tmp_path / "shape.npz"
    np.savez(shape, **short)
    with pytest.raises(GraphFormatError, match=r"lat has \d+ values for \d+ nodes"):
        load_graph(shape)
    header = json.loads(bytes(arrays["header"]).decode())
    header["format_version"] = "one"
    versioned = tmp_path / "version.npz"
    np.savez(versioned, **dict(arrays, header=np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)))
    with pytest.raises(GraphFormatError, match="format version"):
        load_graph(versioned)
    done = subprocess.run(
        [sgd_binary(), "route", "--map", str(truncated), "--from", "53.5537574,10.0240248", "Berliner Tor 21"],
        capture_output=True,
        text=True,
        timeout=HANG_GUARD_S,
    )
    assert done.returncode != 0 and "Traceback" not in done.stderr and "truncated" in done.stderr


# -- 11. codecs never raise, framing is linear -----------------------------------------------------


def test_codecs_reject_numbers_beyond_a_float() -> None:
    feather = FeatherCodec()
    huge = "9" * 400
    lines = (
        f'{{"s_id": "laser1d", "range": {huge}}}\n{{"s_id": "bno055a", "acc": [{huge}, 0, 0]}}\n'
        '{"s_id": "laser1d", "range": 400}\n'
    )
    messages = feather.feed(lines.encode())
    assert len(messages) == 1 and feather.stats.rejected == 2
    motor = MotorCodec()
    assert motor.feed(f'{{"s_id": "hover", "Rm": {huge}, "Lm": 0}}\n'.encode()) == []
    assert motor.stats.reasons["type"] == 1


class _CountingBuffer(bytearray):
    deletions = 0

    def __delitem__(self, key: Any) -> None:
        type(self).deletions += 1
        super().__delitem__(key)


def test_line_framing_consumes_a_chunk_once_not_once_per_line() -> None:
    """Deleting the consumed bytes once per line moved the whole buffer per line (quadratic)."""
    framer = LineFramer(CodecStats(), max_len=100)
    framer._buf = _CountingBuffer()  # type: ignore[assignment]
    lines = list(framer.feed(b"line\n" * 10_000 + b"half"))
    assert len(lines) == 10_000 and framer.pending == b"half"
    assert _CountingBuffer.deletions <= 1


# -- 12. NMEA without a fix ----------------------------------------------------------------------


def test_nmea_reports_without_a_fix_carry_no_position() -> None:
    acc = FixAccumulator()
    fixes = []
    sentences = [
        encode_sentence(
            "GPRMC", ["120000.00", "V", "0000.00000", "N", "00000.00000", "E", "", "", "161226", "", "", "N"]
        ),
        encode_sentence(
            "GPGGA", ["120000.00", "5333.22544", "N", "01001.44148", "E", 0, 0, "", "", "M", "", "M", "", ""]
        ),
        encode_sentence(
            "GPRMC", ["120001.00", "V", "0000.00000", "N", "00000.00000", "E", "", "", "161226", "", "", "N"]
        ),
    ]
    for sentence in sentences:
        fix = acc.update(parse_sentence(sentence.strip()))
        if fix is not None:
            fixes.append(fix)
    assert fixes and all(f.mode < 2 for f in fixes)
    assert all(f.lat is None and f.lon is None for f in fixes)


# -- 13. .nav + .npz of one mesh ------------------------------------------------------------------

_KILL_ON_SECOND_RENAME = """
import os, signal, sys
real = os.replace
seen = []
def replace(src, dst, *a, **k):
    if str(dst).endswith(("park.nav", "park.npz")):
        seen.append(dst)
        if len(seen) == 2:
            os.kill(os.getpid(), signal.SIGKILL)
    return real(src, dst, *a, **k)
os.replace = replace
from sgd_cli.main import main
sys.argv = ["sgd", *sys.argv[1:]]
main()
"""


def test_a_kill_between_the_renames_leaves_nav_and_npz_of_one_run(tmp_path: Path) -> None:
    from sgd.map.navfile import read_nav

    park = tmp_path / "park.aug.osm"
    raw = Path(__file__).parent.parent / "examples" / "lohmuehlenpark.osm"
    assert subprocess.run([sgd_binary(), "augment", str(raw), "-o", str(park)], capture_output=True).returncode == 0
    nav, npz = tmp_path / "park.nav", tmp_path / "park.npz"
    mesh = [sys.executable, "-c", _KILL_ON_SECOND_RENAME, "mesh", str(park), "-o", str(nav), "--graph", str(npz)]
    first = subprocess.run([sgd_binary(), "mesh", str(park), "-o", str(nav), "--graph", str(npz), "--interpolate", "5"])
    assert first.returncode == 0
    old_nodes = load_graph(npz).n_nodes
    stale = tmp_path / ".park.nav.999999999.abcd.part"  # a killed writer's leftover (no such pid)
    stale.write_bytes(b"x" * 1000)
    killed = subprocess.run([*mesh, "--interpolate", "2"], cwd=tmp_path, capture_output=True)  # not the checkout
    assert killed.returncode == -signal.SIGKILL
    graph_nodes = load_graph(npz).n_nodes  # the reader finishes what the kill interrupted
    nav_nodes = read_nav(nav).n_nodes
    assert graph_nodes == nav_nodes != old_nodes
    assert not stale.exists()
    assert not list(tmp_path.glob(".*.part")) and not list(tmp_path.glob(".*sgd-commit"))


# -- 14. fetch --all says when it drops a relation ----------------------------------------------------


def test_clipping_says_when_it_drops_a_relation(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    osm = tmp_path / "rel.osm"
    osm.write_text(
        '<osm version="0.6">\n<node id="1" lat="53.55" lon="10.02"/>\n'
        '<relation id="7"><member type="way" ref="99" role="outer"/><tag k="type" v="multipolygon"/></relation>\n'
        '<relation id="8"><member type="node" ref="1" role=""/><tag k="type" v="site"/></relation>\n</osm>\n'
    )
    clipper = Clipper(parse_area("53.5,10.0,53.6,10.1"), Selection(everything=True))
    with caplog.at_level(logging.WARNING, logger="sgd.osm.extract"):
        clipper.scan(OsmReader(osm))
    assert clipper.stats.relations_dropped == 1 and clipper.stats.relations_kept == 1
    assert any("dropped 1 relation" in r.getMessage() and "(7)" in r.getMessage() for r in caplog.records)

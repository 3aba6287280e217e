"""`sgd fetch` against a real HTTP server on loopback replaying recorded Overpass answers."""

from __future__ import annotations

import urllib.parse
from pathlib import Path

import pytest

from sgd.errors import NetworkError, OverpassError
from sgd.geo import THESIS_BBOX, BBox, parse_bbox
from sgd.osm.fetch import OverpassSettings, build_query, fetch_overpass
from sgd.osm.io import read_osm
from tests.helpers.http import Reply, ScriptedServer

BONN = "50.74,7.17,50.76,7.18"  # encloses the recorded answers (they are from Bonn)


def overpass_data(data_dir: Path, name: str) -> bytes:
    return (data_dir / "overpass" / name).read_bytes()


def settings(server: ScriptedServer, tmp_path: Path, **kw: object) -> OverpassSettings:
    return OverpassSettings(endpoint=server.url, cache_path=tmp_path / "cache.sqlite", backoff=0.01, **kw)  # type: ignore[arg-type]


def test_query_defaults_follow_the_thesis() -> None:
    query = build_query(BBox(*THESIS_BBOX))
    assert 'way["highway"]["highway"!~"^(secondary)$"](53.5533,10.019,53.558,10.025);' in query
    for needed in (
        'node["addr:housenumber"]',
        'way["building"]',
        'node["entrance"]',
        'node["barrier"]',
        'node["kerb"]',
        'node["highway"="crossing"]',
    ):
        assert needed in query
    assert query.rstrip().endswith("(._; >;);\nout meta;")


def test_replayed_answer_is_written_exactly(
    overpass_server: ScriptedServer, data_dir: Path, tmp_path: Path, run_sgd
) -> None:
    body = overpass_data(data_dir, "way-02.xml")
    overpass_server.replies = [Reply(200, body)]
    result = run_sgd("fetch", "--endpoint", overpass_server.url, "--bbox", BONN, "-o", "y.osm")
    assert result.returncode == 0, result.stderr
    written = read_osm(tmp_path / "y.osm")
    expected = read_osm(data_dir / "overpass" / "way-02.xml")
    assert written.nodes == expected.nodes and written.ways == expected.ways
    # what overpy's tests expect of this answer
    assert len(written.nodes) == 6
    assert written.ways[317146077].nodes[0] == 3233854241 and len(written.ways[317146077].nodes) == 7
    assert (written.nodes[3233854233].lat, written.nodes[3233854233].lon) == (50.7494187, 7.1758731)
    assert "kept 6 nodes, 1 ways, 0 relations" in result.stderr
    # the query went to the server as a form field
    sent = urllib.parse.parse_qs(overpass_server.requests[0].decode())["data"][0]
    assert "(50.74,7.17,50.76,7.18)" in sent


def test_node_answer(overpass_server: ScriptedServer, data_dir: Path, tmp_path: Path) -> None:
    overpass_server.replies = [Reply(200, overpass_data(data_dir, "node-01.xml"))]
    result = fetch_overpass(parse_bbox(BONN), settings=settings(overpass_server, tmp_path))
    assert result.data is not None
    assert len(result.data.nodes) == 3
    assert result.data.nodes[100793192].tags == {"highway": "turning_circle"}


def test_park_answer_with_default_bbox(
    overpass_server: ScriptedServer, park_osm: Path, tmp_path: Path, run_sgd
) -> None:
    """The extract served as an answer: every element inside the thesis's box comes through."""
    overpass_server.replies = [Reply(200, park_osm.read_bytes())]
    result = run_sgd("fetch", "--endpoint", overpass_server.url, "-o", "park.osm")
    assert result.returncode == 0, result.stderr
    written = read_osm(tmp_path / "park.osm")
    park = read_osm(park_osm)
    box = BBox(*THESIS_BBOX)
    assert set(written.nodes) == {n.id for n in park.nodes.values() if box.contains(n.lat, n.lon)}
    assert all(ref in written.nodes for w in written.ways.values() for ref in w.nodes)


def test_429_with_retry_after_then_200(overpass_server: ScriptedServer, data_dir: Path, tmp_path: Path) -> None:
    overpass_server.replies = [
        Reply(429, b"rate limited", {"Retry-After": "3"}, "text/plain"),
        Reply(504, b"gateway timeout", {}, "text/plain"),
        Reply(200, overpass_data(data_dir, "way-02.xml")),
    ]
    waits: list[float] = []
    result = fetch_overpass(parse_bbox(BONN), settings=settings(overpass_server, tmp_path), sleep=waits.append)
    assert result.attempts == 3
    assert waits == [3.0, 0.02]  # Retry-After honoured, then the backoff (doubled)
    assert result.data is not None and len(result.data.nodes) == 6


def test_429_then_200_from_the_shell(overpass_server: ScriptedServer, data_dir: Path, tmp_path: Path, run_sgd) -> None:
    overpass_server.replies = [
        Reply(429, b"", {"Retry-After": "1"}, "text/plain"),
        Reply(200, overpass_data(data_dir, "way-02.xml")),
    ]
    result = run_sgd("fetch", "--endpoint", overpass_server.url, "--bbox", BONN, "-o", "y.osm")
    assert result.returncode == 0, result.stderr
    assert "HTTP 429" in result.stderr and "retrying in 1.0 s" in result.stderr
    assert len(overpass_server.requests) == 2
    assert len(read_osm(tmp_path / "y.osm").nodes) == 6


def test_remark_error_gives_one_line_and_no_file(
    overpass_server: ScriptedServer, data_dir: Path, tmp_path: Path, run_sgd
) -> None:
    overpass_server.replies = [Reply(200, overpass_data(data_dir, "remark-runtime-error-01.xml"))]
    result = run_sgd("fetch", "--endpoint", overpass_server.url, "-o", "y.osm")
    assert result.returncode == 1
    assert result.stderr == (
        'sgd: error: Overpass reported: runtime error: Query timed out in "query" at line 4 after 2 seconds.\n'
    )
    assert not (tmp_path / "y.osm").exists()
    assert list(tmp_path.iterdir()) == []  # no temporary file left either


def test_html_400_gives_one_line_and_no_file(
    overpass_server: ScriptedServer, data_dir: Path, tmp_path: Path, run_sgd
) -> None:
    overpass_server.replies = [Reply(400, overpass_data(data_dir, "error-400.html"), {}, "text/html")]
    result = run_sgd("fetch", "--endpoint", overpass_server.url, "-o", "y.osm")
    assert result.returncode == 1
    assert result.stderr == (
        'sgd: error: Overpass rejected the query (HTTP 400): line 2: parse error: Unknown type "wya"; '
        "line 2: parse error: An empty query is not allowed\n"
    )
    assert list(tmp_path.iterdir()) == []
    assert len(overpass_server.requests) == 1  # a 400 is not retried


def test_html_page_with_status_200(overpass_server: ScriptedServer, data_dir: Path, tmp_path: Path) -> None:
    overpass_server.replies = [Reply(200, overpass_data(data_dir, "error-400.html"), {}, "text/html")]
    with pytest.raises(OverpassError, match="HTML page"):
        fetch_overpass(parse_bbox(BONN), settings=settings(overpass_server, tmp_path))


def test_truncated_answer(overpass_server: ScriptedServer, park_osm: Path, tmp_path: Path, run_sgd) -> None:
    overpass_server.replies = [Reply(200, park_osm.read_bytes()[:300_000])]
    result = run_sgd("fetch", "--endpoint", overpass_server.url, "-o", "y.osm")
    assert result.returncode == 1
    assert result.stderr.startswith("sgd: error: Overpass answer:") and "truncated XML" in result.stderr
    assert result.stderr.count("\n") == 1
    assert list(tmp_path.iterdir()) == []


def test_connection_errors_are_retried_then_reported(tmp_path: Path) -> None:
    import socket

    with socket.socket() as probe:  # a port nobody listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    waits: list[float] = []
    config = OverpassSettings(
        endpoint=f"http://127.0.0.1:{port}/api/interpreter", cache_path=None, retries=2, backoff=0.5
    )
    with pytest.raises(NetworkError, match="failed 3 times; last: connection failed"):
        fetch_overpass(parse_bbox(BONN), settings=config, sleep=waits.append)
    assert waits == [0.5, 1.0]


def test_cache_answers_repeated_queries(overpass_server: ScriptedServer, data_dir: Path, tmp_path: Path) -> None:
    overpass_server.replies = [Reply(200, overpass_data(data_dir, "way-02.xml"))]
    config = settings(overpass_server, tmp_path)
    first = fetch_overpass(parse_bbox(BONN), settings=config)
    second = fetch_overpass(parse_bbox(BONN), settings=config)
    assert (first.from_cache, second.from_cache) == (False, True)
    assert len(overpass_server.requests) == 1
    assert second.data is not None and first.data is not None and second.data.nodes == first.data.nodes
    # the cache is SQLite
    import sqlite3

    with sqlite3.connect(tmp_path / "cache.sqlite") as db:
        assert db.execute("SELECT count(*) FROM responses").fetchone() == (1,)
    # --no-cache goes to the server again
    fetch_overpass(parse_bbox(BONN), settings=OverpassSettings(endpoint=overpass_server.url, cache_path=None))
    assert len(overpass_server.requests) == 2


def test_the_cache_keeps_the_newest_answers_within_its_size(
    overpass_server: ScriptedServer, data_dir: Path, tmp_path: Path
) -> None:
    import sqlite3
    import zlib

    answer = overpass_data(data_dir, "way-02.xml")
    overpass_server.replies = [Reply(200, answer)] * 4
    one = len(zlib.compress(answer, 6))
    config = settings(overpass_server, tmp_path, cache_max_bytes=2 * one)
    areas = [BONN, "50.73,7.16,50.77,7.19", "50.72,7.15,50.78,7.20"]  # three queries
    for area in areas:
        fetch_overpass(parse_bbox(area), settings=config)
    with sqlite3.connect(tmp_path / "cache.sqlite") as db:
        assert db.execute("SELECT count(*), sum(length(body)) FROM responses").fetchone() == (2, 2 * one)
    # the oldest went: asked again, it comes from the server; the newest is still cached
    assert fetch_overpass(parse_bbox(areas[2]), settings=config).from_cache is True
    assert fetch_overpass(parse_bbox(areas[0]), settings=config).from_cache is False
    assert len(overpass_server.requests) == 4


def test_answers_past_their_age_are_deleted(overpass_server: ScriptedServer, data_dir: Path, tmp_path: Path) -> None:
    import sqlite3

    overpass_server.replies = [Reply(200, overpass_data(data_dir, "way-02.xml"))] * 2
    fetch_overpass(parse_bbox(BONN), settings=settings(overpass_server, tmp_path))
    fetch_overpass(parse_bbox("50.73,7.16,50.77,7.19"), settings=settings(overpass_server, tmp_path, cache_max_age=0))
    with sqlite3.connect(tmp_path / "cache.sqlite") as db:
        assert db.execute("SELECT count(*) FROM responses").fetchone() == (1,)


def test_errors_are_not_cached(overpass_server: ScriptedServer, data_dir: Path, tmp_path: Path) -> None:
    overpass_server.replies = [
        Reply(200, overpass_data(data_dir, "remark-runtime-error-01.xml")),
        Reply(200, overpass_data(data_dir, "way-02.xml")),
    ]
    config = settings(overpass_server, tmp_path)
    with pytest.raises(OverpassError):
        fetch_overpass(parse_bbox(BONN), settings=config)
    assert fetch_overpass(parse_bbox(BONN), settings=config).from_cache is False


def test_hand_written_query_is_sent_verbatim(
    overpass_server: ScriptedServer, data_dir: Path, tmp_path: Path, run_sgd
) -> None:
    overpass_server.replies = [Reply(200, overpass_data(data_dir, "node-01.xml"))]
    query = "[out:xml];node(50.74,7.17,50.76,7.18);out meta;\n"
    (tmp_path / "q.overpassql").write_text(query)
    result = run_sgd(
        "fetch", "--endpoint", overpass_server.url, "--bbox", BONN, "--query", "q.overpassql", "-o", "n.osm"
    )
    assert result.returncode == 0, result.stderr
    assert urllib.parse.parse_qs(overpass_server.requests[0].decode())["data"][0] == query
    assert len(read_osm(tmp_path / "n.osm").nodes) == 3


def test_print_query(run_sgd) -> None:
    result = run_sgd("fetch", "--print-query", "--exclude-highway", "secondary", "--exclude-highway", "primary")
    assert result.returncode == 0
    assert '["highway"!~"^(secondary|primary)$"]' in result.text


def test_polygon_query(tmp_path: Path, run_sgd) -> None:
    (tmp_path / "area.geojson").write_text(
        '{"type": "Polygon", "coordinates": [[[10.019, 53.5533], [10.025, 53.5533], [10.022, 53.558], [10.019, 53.5533]]]}'
    )
    result = run_sgd("fetch", "--print-query", "--polygon", "area.geojson")
    assert result.returncode == 0, result.stderr
    assert '(poly:"53.5533000 10.0190000 53.5533000 10.0250000 53.5580000 10.0220000")' in result.text

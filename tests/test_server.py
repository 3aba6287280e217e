"""The map server in this process (real sockets on loopback, real SQLite files, an injected clock)."""

from __future__ import annotations

import json
import logging
import shutil
import socket
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from sgd.errors import NetworkError, ParameterError
from sgd.map.addresses import AddressNotFoundError
from sgd.map.load import default_map_path, load_map
from sgd.routing.places import SnapError
from sgd.routing.profiles import UnknownProfileError
from sgd.routing.router import NoRouteError, Router
from sgd.server.client import MapClient
from sgd.server.protocol import (
    BadRequestError,
    ServerBusyError,
    ServerTimeoutError,
    UnauthorizedError,
    UnknownObstacleError,
)
from sgd.server.service import MapServer, ServerConfig, ServerThread
from tests.helpers.serve import NOW, THESIS_REQUEST, THESIS_START, Clock, LineClient, MakeServer


@pytest.fixture(scope="module")
def park() -> Router:
    loaded = load_map()
    return Router(loaded.graph, addresses=loaded.addresses)


def test_thesis_request_over_a_plain_socket(make_server: MakeServer, park: Router) -> None:
    """The thesis's request as its client sent it: one object, no newline, then end of input."""
    server = make_server()
    with socket.create_connection(("127.0.0.1", server.port), timeout=20) as sock:
        sock.sendall(THESIS_REQUEST)
        sock.shutdown(socket.SHUT_WR)
        data = b""
        while chunk := sock.recv(65536):
            data += chunk
    assert data.endswith(b"\n") and data.count(b"\n") == 1
    answer = json.loads(data)
    assert answer["ok"] is True and answer["mode"] == "route" and answer["map"] == "lohmuehlenpark"
    route = answer["route"]
    assert route["schema"] == "sgd.route/1" and route["to"]["label"] == "Berliner Tor 21"
    assert route["instructions"][-1]["type"] == "arrive" and "Berliner Tor 21" in route["instructions"][-1]["text"]
    assert route["length_m"] > 100 and route["duration_s"] == pytest.approx(route["length_m"] / 0.9, abs=0.1)
    # the same content as `sgd route --format json` (the library twin), at the same moment
    local = park.route("Berliner Tor 21", start="53.5537574,10.0240248", at=NOW).to_json()
    assert route == json.loads(json.dumps(local))


def test_thesis_listing_with_stray_spaces_and_ids(make_server: MakeServer) -> None:
    server = make_server()
    listing = (
        b'{"mode": 0, "username": "default ", "start ": [53.5537574, 10.0240248], '
        b'"dest ": [0.000, 0.000], "address": "Berliner Tor 21", "id": "r-1"}'
    )
    with LineClient(server.port) as client:
        first = client.ask(listing)
        assert first["ok"] and first["id"] == "r-1" and first["route"]["profile"] == "default"
        # several requests on one connection, answered in order
        client.send(b'{"mode": 5, "id": 1}\n\n{"mode": "health", "id": 2}\r\n{"mode": 4, "id": 3}\n')
        assert [client.answer()["id"] for _ in range(3)] == [1, 2, 3]


def test_error_answers_keep_the_connection(make_server: MakeServer) -> None:
    server = make_server()
    cases: list[tuple[bytes, str]] = [
        (b"not json", "bad_json"),
        (b'{"mode": 0, "start": [NaN, 10.0], "address": "Berliner Tor 21"}', "bad_json"),
        (b'{"mode": 0, "start": [1e999, 10.0]}', "bad_json"),
        (b"\xff\xfe{}", "bad_json"),
        (b"[" * 100 + b"]" * 100, "bad_json"),
        (b"[1, 2]", "bad_request"),
        (b'{"mode": 7}', "unknown_mode"),
        (b'{"mode": true}', "unknown_mode"),
        (b'{"mode": 0, "address": "Berliner Tor 21"}', "bad_request"),
        (b'{"mode": 0, "start": "53.55,10.02", "address": "Berliner Tor 21"}', "bad_request"),
        (b'{"mode": 0, "start": [53.5537574, 10.0240248]}', "bad_request"),
        (b'{"mode": 0, "start": [53.5537574, 10.0240248], "dest": [53.5, 10.0], "address": "x"}', "bad_request"),
        (b'{"mode": 0, "start": [53.5537574, 10.0240248], "address": 21}', "bad_request"),
        (b'{"mode": 0, "start": [53.5537574, 10.0240248], "address": "Berliner Tor 21", "lang": "fr"}', "bad_request"),
        (
            b'{"mode": 0, "start": [53.5537574, 10.0240248], "address": "Berliner Tor 21", "max_snap_m": 50}',
            "bad_request",
        ),
        (b'{"mode": 0, "start": [53.5537574, 10.0240248], "address": "Berliner Tor 21", "at": "soon"}', "bad_request"),
        (b'{"mode": 0, "id": [1], "start": [53.5537574, 10.0240248], "address": "Berliner Tor 21"}', "bad_request"),
        (
            b'{"mode": 0, "start": [53.5537574, 10.0240248], "address": "Berliner Tor 21", "username": "nobody"}',
            "unknown_profile",
        ),
        (b'{"mode": 0, "start": [53.56, 10.03], "address": "Berliner Tor 21"}', "snap"),
        (
            b'{"mode": 1, "start": [53.5537574, 10.0240248], "dest": [53.5537574, 10.0240248], "class": "eternal"}',
            "bad_request",
        ),
        (
            b'{"mode": 1, "start": [53.5537574, 10.0240248], "dest": [53.5537574, 10.0240248], "lifetime_s": -5}',
            "bad_request",
        ),
        (b'{"mode": 3}', "bad_request"),
        (b'{"mode": 3, "ids": ["1"]}', "bad_request"),
        (b'{"mode": 3, "obstacle": 12345}', "unknown_obstacle"),
    ]
    with LineClient(server.port) as client:
        for request, code in cases:
            answer = client.ask(request)
            assert answer["ok"] is False and answer["error"]["code"] == code, (request, answer)
            assert isinstance(answer["error"]["message"], str) and answer["error"]["message"]
        assert client.ask(b'{"mode": 5, "id": 9}')["id"] == 9
        assert client.ask(THESIS_REQUEST)["ok"] is True


def test_unknown_address_answers_with_candidates(make_server: MakeServer) -> None:
    server = make_server()
    with LineClient(server.port) as client:
        answer = client.ask({"mode": 0, "start": list(THESIS_START), "address": "Berliner Tor 99", "id": 5})
    error = answer["error"]
    assert answer["id"] == 5 and error["code"] == "unknown_address" and error["query"] == "Berliner Tor 99"
    assert error["candidates"] and all(c["address"].startswith("Berliner Tor") for c in error["candidates"])
    with MapClient("127.0.0.1", server.port) as client, pytest.raises(AddressNotFoundError) as caught:
        client.route(start=THESIS_START, address="Berliner Tor 99")
    assert caught.value.code == "unknown_address"  # type: ignore[attr-defined]
    assert [c[0] for c in caught.value.candidates] == [c["address"] for c in error["candidates"]]


def _obstacle_on(route: dict[str, Any], fraction: float = 0.5) -> tuple[tuple[float, float], tuple[float, float]]:
    points = route["waypoints"]
    k = int(len(points) * fraction)
    return (points[k]["lat"], points[k]["lon"]), (points[k + 1]["lat"], points[k + 1]["lon"])


def test_two_robots_share_obstacles(make_server: MakeServer, clock: Clock, tmp_path: Path) -> None:
    server = make_server()
    with MapClient("127.0.0.1", server.port) as robot_a, MapClient("127.0.0.1", server.port) as robot_b:
        before = robot_b.route(start=THESIS_START, address="Berliner Tor 21")
        position, next_point = _obstacle_on(before)
        obstacle = robot_a.report_obstacle(position, next_point, kind="short", robot="robot A", note="puddle")
        assert obstacle["id"] == 1 and obstacle["class"] == "short" and obstacle["lifetime_s"] == 1800
        assert obstacle["placed"] is True and len(obstacle["blocked_nodes"]) >= 2
        blocked = set(obstacle["blocked_nodes"])
        assert blocked & {w["node"] for w in before["waypoints"]}
        # the very next route of the other robot goes around it
        around = robot_b.route(start=THESIS_START, address="Berliner Tor 21")
        assert not blocked & {w["node"] for w in around["waypoints"]}
        assert around["length_m"] > before["length_m"]
        assert [o["id"] for o in robot_b.obstacles()] == [1]
        # after its lifetime it is gone by itself, and the route goes through again
        clock.now += 1800 + 1
        again = robot_b.route(start=THESIS_START, address="Berliner Tor 21")
        assert again["waypoints"] == before["waypoints"] and robot_b.obstacles() == []
        # a medium one, cleared by hand
        second = robot_a.report_obstacle(position, next_point)
        assert second["class"] == "medium" and second["lifetime_s"] == 6 * 3600
        assert robot_b.route(start=THESIS_START, address="Berliner Tor 21")["waypoints"] != before["waypoints"]
        with pytest.raises(UnknownObstacleError):
            robot_a.clear([second["id"], 999])
        assert robot_a.clear(second["id"]) == [second["id"]]
        assert robot_b.route(start=THESIS_START, address="Berliner Tor 21")["waypoints"] == before["waypoints"]
        third = robot_a.report_obstacle(position, next_point, kind="long")
        fourth = robot_a.report_obstacle(position, next_point, lifetime_s=60)
    server.stop()
    # a restart keeps what has not expired
    clock.now += 61
    restarted = make_server()
    with MapClient("127.0.0.1", restarted.port) as robot:
        assert [o["id"] for o in robot.obstacles()] == [third["id"]]
        assert fourth["id"] == third["id"] + 1
        assert robot.route(start=THESIS_START, address="Berliner Tor 21")["waypoints"] != before["waypoints"]
        assert robot.clear(all=True) == [third["id"]]


def test_an_obstacle_can_cut_every_way(make_server: MakeServer) -> None:
    server = make_server()
    with MapClient("127.0.0.1", server.port) as robot:
        route = robot.route(start=THESIS_START, address="Berliner Tor 21")
        start = (route["waypoints"][0]["lat"], route["waypoints"][0]["lon"])
        # block the stretch the robot stands on and the one right after: no way out remains
        for k in range(0, 6):
            w, v = route["waypoints"][k], route["waypoints"][k + 1]
            robot.report_obstacle((w["lat"], w["lon"]), (v["lat"], v["lon"]))
        with pytest.raises(NoRouteError, match=r"every way is blocked \(reported obstacle\)") as caught:
            robot.route(start=start, address="Berliner Tor 21")
        assert caught.value.reason == "blocked" and caught.value.code == "no_route"  # type: ignore[attr-defined]
        with LineClient(server.port) as raw:
            answer = raw.ask({"mode": 0, "start": list(start), "address": "Berliner Tor 21"})
        assert answer["error"]["code"] == "no_route" and answer["error"]["reason"] == "blocked"


def test_report_refuses_points_off_the_map(make_server: MakeServer) -> None:
    server = make_server()
    with MapClient("127.0.0.1", server.port) as robot:
        with pytest.raises(SnapError, match=r"limit is 5 m \(P-2\)"):
            robot.report_obstacle((53.5600, 10.0300), (53.5601, 10.0301))
        assert robot.obstacles() == []
        with LineClient(server.port) as raw:  # the plainer field names work too
            answer = raw.ask({"mode": "report", "position": list(THESIS_START), "next": list(THESIS_START)})
        assert answer["ok"] and answer["obstacle"]["span_m"] == 0.0


def test_client_raises_the_matching_errors(make_server: MakeServer) -> None:
    server = make_server()
    with MapClient("127.0.0.1", server.port) as client:
        with pytest.raises(SnapError):
            client.route((53.5537574, 10.0240248), start=(53.57, 10.05))
        with pytest.raises(UnknownProfileError):
            client.route(start=THESIS_START, address="Berliner Tor 21", profile="nobody")
        with pytest.raises(BadRequestError) as caught:
            client.route(start=THESIS_START, address="Berliner Tor 21", lang="fr")
        assert caught.value.code == "bad_request"
        info = client.info()
        assert info["map"]["name"] == "lohmuehlenpark" and info["map"]["nodes"] == 5482
        assert "Berliner Tor 21" in info["addresses"] and "default" in [p["name"] for p in info["profiles"]]
        assert info["obstacle_classes"] == {"short": 1800.0, "medium": 21600.0, "long": 604800.0}
        health = client.health()
        assert health["status"] == "ok" and health["map_generation"] == 1 and health["connections"] == 1
        de = client.route(start=THESIS_START, address="Berliner Tor 21", lang="de")
        assert "Berliner Tor 21 erreicht" in de["instructions"][-1]["text"]
    with pytest.raises(NetworkError, match="cannot connect"):
        MapClient("127.0.0.1", _free_port(), timeout=2).health()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_token(make_server: MakeServer, clock: Clock) -> None:
    server = make_server(token="s3cret")
    report = {"mode": 1, "start": list(THESIS_START), "dest": list(THESIS_START)}
    with LineClient(server.port) as client:
        assert client.ask(THESIS_REQUEST)["ok"]  # on loopback, reading needs no token
        refused = client.ask(report)
        assert refused["error"]["code"] == "unauthorized" and "token" in refused["error"]["message"]
        assert client.ask({**report, "token": "wrong"})["error"]["code"] == "unauthorized"
        assert client.ask({"mode": 3, "all": True})["error"]["code"] == "unauthorized"
        assert client.ask({**report, "token": "s3cret"})["ok"]
    with MapClient("127.0.0.1", server.port) as anonymous, pytest.raises(UnauthorizedError):
        anonymous.clear(all=True)
    with MapClient("127.0.0.1", server.port, token="s3cret") as operator:
        assert operator.clear(all=True) == [1]
    with pytest.raises(ParameterError, match="needs a token"):
        ServerConfig(host="0.0.0.0")
    ServerConfig(host="0.0.0.0", token="t")  # allowed with a token


def test_token_on_all_interfaces_guards_every_request(make_server: MakeServer) -> None:
    server = make_server(host="0.0.0.0", token="s3cret")
    with LineClient(server.port) as client:
        assert client.ask(THESIS_REQUEST)["error"]["code"] == "unauthorized"
        assert client.ask(b'{"mode": 4}')["error"]["code"] == "unauthorized"
        assert client.ask(b'{"mode": 5}')["ok"]  # health stays open for monitoring
        assert client.ask(THESIS_REQUEST[:-1] + b', "token": "s3cret"}')["ok"]


def test_too_long_line_is_skipped_and_the_connection_stays(make_server: MakeServer) -> None:
    server = make_server()
    with LineClient(server.port) as client:
        client.send(b'{"mode": 5, "pad": "' + b"x" * 1_000_000 + b'"}\n')
        answer = client.answer()
        assert answer["error"]["code"] == "too_long" and "65536" in answer["error"]["message"]
        assert client.ask(b'{"mode": 5, "id": 2}')["id"] == 2  # the rest of the long line was skipped
        client.send(b'{"mode": 5, "pad": "' + b"y" * 70_000 + b'"}\n{"mode": 5, "id": 3}\n')
        assert client.answer()["error"]["code"] == "too_long"
        assert client.answer()["id"] == 3


def test_connection_limit(make_server: MakeServer) -> None:
    server = make_server(max_connections=2)
    # the limit counts connections that have sent a request: a third one is refused at its first
    with LineClient(server.port) as a, LineClient(server.port) as b:
        assert a.ask(b'{"mode": 5}')["ok"] and b.ask(b'{"mode": 5}')["ok"]
        with LineClient(server.port) as c:
            refused = c.ask(b'{"mode": 5}')
            assert refused["error"]["code"] == "busy" and c.closed_by_server()
    time.sleep(0.2)  # the two have gone
    with MapClient("127.0.0.1", server.port) as d:
        assert d.health()["ok"]


def test_idle_and_slow_clients_are_closed(make_server: MakeServer) -> None:
    server = make_server(idle_timeout_s=0.3, line_timeout_s=0.5)
    with LineClient(server.port) as idle:
        assert idle.answer()["error"]["code"] == "idle" and idle.closed_by_server()
    with LineClient(server.port) as slow:
        slow.send(b'{"mode": ')  # and nothing more: a half-sent request
        answer = slow.answer()
        assert answer["error"]["code"] == "timeout" and "did not arrive" in answer["error"]["message"]
        assert slow.closed_by_server()
    with MapClient("127.0.0.1", server.port) as client:  # reconnects after the idle close
        assert client.health()["ok"]
        time.sleep(0.5)
        assert client.health()["ok"]


def test_slow_client_does_not_delay_others(make_server: MakeServer) -> None:
    """One client trickles a request byte by byte and then stalls; the others are served meanwhile."""
    server = make_server()
    trickle = b'{"mode": 5, "id": "slow"}\n'
    got: list[dict[str, Any]] = []
    started, others_done = threading.Event(), threading.Event()

    def slow_robot() -> None:
        with LineClient(server.port) as slow:
            for i in range(len(trickle) - 4):
                slow.send(trickle[i : i + 1])
                time.sleep(0.05)
                started.set()
            others_done.wait(60)  # stalls mid-request until the others have been served
            slow.send(trickle[len(trickle) - 4 :])
            got.append(slow.answer())

    thread = threading.Thread(target=slow_robot)
    thread.start()
    assert started.wait(30)
    with MapClient("127.0.0.1", server.port) as fast:
        for _ in range(20):
            fast.route(start=THESIS_START, address="Berliner Tor 21")
    assert not got  # all 20 served while the slow request was still incomplete
    others_done.set()
    thread.join(30)
    assert len(got) == 1 and got[0]["ok"] and got[0]["id"] == "slow"  # the slow one is served in the end


def test_request_timeout(make_server: MakeServer) -> None:
    server = make_server(request_timeout_s=1e-6)
    with MapClient("127.0.0.1", server.port) as client:
        with pytest.raises(ServerTimeoutError) as caught:
            client.route(start=THESIS_START, address="Berliner Tor 21")
        assert caught.value.code == "timeout"
        assert client.health()["ok"]


def test_busy_when_too_many_are_queued(make_server: MakeServer) -> None:
    server = make_server(workers=1, max_pending=1)
    pool = server.server._pool
    assert pool is not None
    pool.submit(time.sleep, 0.5)  # the only worker is busy for a while
    with LineClient(server.port) as first, LineClient(server.port) as second:
        first.send(THESIS_REQUEST + b"\n")  # queued behind it: the queue (of one) is full
        time.sleep(0.1)
        refused = second.ask(THESIS_REQUEST)
        assert refused["error"]["code"] == "busy"
        assert first.answer()["ok"]  # served once the worker is free
        assert second.ask(THESIS_REQUEST)["ok"]
    with MapClient("127.0.0.1", server.port) as client:
        pool.submit(time.sleep, 0.3)
        with LineClient(server.port) as other:
            other.send(THESIS_REQUEST + b"\n")
            time.sleep(0.1)
            with pytest.raises(ServerBusyError):
                client.route(start=THESIS_START, address="Berliner Tor 21")
            assert other.answer()["ok"]


def test_reload_swaps_the_map_and_keeps_obstacles(make_server: MakeServer, tmp_path: Path) -> None:
    map_file = tmp_path / "park.npz"
    shutil.copyfile(default_map_path(), map_file)
    server = make_server(map_file)
    with MapClient("127.0.0.1", server.port) as robot:
        route = robot.route(start=THESIS_START, address="Berliner Tor 21")
        obstacle = robot.report_obstacle(*_obstacle_on(route))
        assert server.call(server.server.reload) is True
        assert robot.health()["map_generation"] == 2
        listed = robot.obstacles()
        assert [o["id"] for o in listed] == [obstacle["id"]] and listed[0]["blocked_nodes"] == obstacle["blocked_nodes"]
        assert robot.route(start=THESIS_START, address="Berliner Tor 21")["waypoints"] != route["waypoints"]
        # a broken file leaves the old map in service
        map_file.write_bytes(b"garbage")
        assert server.call(server.server.reload) is False
        health = robot.health()
        assert health["status"] == "degraded" and health["map_generation"] == 2 and health["last_reload_error"]
        assert robot.route(start=THESIS_START, address="Berliner Tor 21")["to"]["label"] == "Berliner Tor 21"
        shutil.copyfile(default_map_path(), map_file)
        assert server.call(server.server.reload) is True
        health = robot.health()
        assert health["status"] == "ok" and health["map_generation"] == 3 and health["last_reload_error"] is None


def test_watch_reloads_when_the_file_changes(make_server: MakeServer, tmp_path: Path) -> None:
    map_file = tmp_path / "park.npz"
    shutil.copyfile(default_map_path(), map_file)
    server = make_server(map_file, watch=True, watch_interval_s=0.05)
    with MapClient("127.0.0.1", server.port) as robot:
        assert robot.health()["map_generation"] == 1
        staged = tmp_path / "park.new.npz"
        shutil.copyfile(default_map_path(), staged)
        staged.replace(map_file)  # written aside and renamed, as sgd mesh does
        deadline = time.monotonic() + 10
        while robot.health()["map_generation"] < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert robot.health()["map_generation"] == 2


def test_requests_in_flight_finish_on_the_old_map(make_server: MakeServer, tmp_path: Path) -> None:
    """Reloads while many robots ask: every answer is a correct route, from generation 1 or 2."""
    map_file = tmp_path / "park.npz"
    shutil.copyfile(default_map_path(), map_file)
    server = make_server(map_file)
    answers: list[dict[str, Any]] = []
    errors: list[BaseException] = []

    def robot() -> None:
        try:
            with LineClient(server.port) as c:
                for _ in range(15):
                    answers.append(c.ask(THESIS_REQUEST))
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=robot) for _ in range(4)]
    for t in threads:
        t.start()
    for _ in range(3):
        assert server.call(server.server.reload)
    for t in threads:
        t.join(60)
    assert not errors and len(answers) == 60
    assert all(a["ok"] and a["route"]["to"]["label"] == "Berliner Tor 21" for a in answers)
    assert {a["map_generation"] for a in answers} <= {1, 2, 3, 4}
    assert len({json.dumps(a["route"]["waypoints"]) for a in answers}) == 1


def test_one_log_line_per_request(make_server: MakeServer, caplog: pytest.LogCaptureFixture) -> None:
    server = make_server()
    with caplog.at_level(logging.INFO, logger="sgd.server.service"):
        with LineClient(server.port) as client:
            client.ask(THESIS_REQUEST[:-1] + b', "id": 7}')
            client.ask(b"{oops")
            client.ask(b'{"mode": 5}')
        time.sleep(0.1)
    lines = [r.getMessage() for r in caplog.records if r.name == "sgd.server.service" and "outcome=" in r.getMessage()]
    assert len(lines) == 3
    assert "id=7 mode=route outcome=ok ms=" in lines[0] and "bytes=" in lines[0]
    assert "mode=- outcome=bad_json" in lines[1] and "mode=health outcome=ok" in lines[2]


def test_shutdown_closes_idle_connections_at_once(make_server: MakeServer) -> None:
    server = make_server()
    with LineClient(server.port) as robot:
        assert robot.ask(b'{"mode": 5}')["ok"]
        t0 = time.monotonic()
        server.stop()  # a robot that keeps its connection open does not hold the shutdown up
        assert time.monotonic() - t0 < 30.0  # far below the 600 s idle timeout that would otherwise hold it
        assert robot.closed_by_server()


def test_reports_and_clears_at_once_leave_no_stale_block(make_server: MakeServer) -> None:
    """Robots reporting while an operator clears: afterwards store, list and routes agree."""
    server = make_server()
    with MapClient("127.0.0.1", server.port) as probe:
        before = probe.route(start=THESIS_START, address="Berliner Tor 21")
    points = _obstacle_on(before, 0.3), _obstacle_on(before, 0.6)
    failures: list[BaseException] = []

    def robot(k: int) -> None:
        try:
            with LineClient(server.port) as c:
                for i in range(30):
                    if (i + k) % 3 == 0:
                        assert c.ask({"mode": 3, "all": True})["ok"]
                    else:
                        position, next_point = points[(i + k) % 2]
                        assert c.ask({"mode": 1, "start": list(position), "dest": list(next_point)})["ok"]
        except BaseException as exc:  # pragma: no cover - reported below
            failures.append(exc)

    threads = [threading.Thread(target=robot, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert not failures
    with MapClient("127.0.0.1", server.port) as probe:
        listed = {o["id"] for o in probe.obstacles()}
        blocked = probe.route(start=THESIS_START, address="Berliner Tor 21")["waypoints"] != before["waypoints"]
        assert blocked == bool(listed)
        probe.clear(all=True)
        assert probe.obstacles() == []
        assert probe.route(start=THESIS_START, address="Berliner Tor 21")["waypoints"] == before["waypoints"]


class TickingClock(Clock):
    """A clock that moves on by itself at every reading (time passing while a report is written)."""

    def __call__(self) -> float:
        self.now += 1.5
        return self.now


def test_an_obstacle_whose_lifetime_ends_while_it_is_written(tmp_path: Path) -> None:
    server = MapServer(None, obstacles=tmp_path / "o.db", config=ServerConfig(port=0), clock=TickingClock())
    with ServerThread(server) as thread, MapClient("127.0.0.1", thread.port) as robot:
        before = robot.route(start=THESIS_START, address="Berliner Tor 21")
        obstacle = robot.report_obstacle(*_obstacle_on(before), lifetime_s=1)
        assert obstacle["lifetime_s"] == 1
        # gone by the time anyone asks: neither listed nor blocking
        assert robot.obstacles() == []
        assert robot.route(start=THESIS_START, address="Berliner Tor 21")["waypoints"] == before["waypoints"]


def test_a_client_that_never_reads_is_cut_off(make_server: MakeServer) -> None:
    """Half-open: it pipelines requests and reads nothing; the server stops writing to it."""
    server = make_server(write_timeout_s=0.5)
    deaf = socket.create_connection(("127.0.0.1", server.port), timeout=20)
    deaf.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    try:
        deaf.sendall((THESIS_REQUEST + b"\n") * 300)  # ~7 MB of answers it will not read
        with MapClient("127.0.0.1", server.port) as other:
            t0 = time.monotonic()
            assert other.route(start=THESIS_START, address="Berliner Tor 21")["to"]["label"] == "Berliner Tor 21"
            assert time.monotonic() - t0 < 30.0  # not held up by the deaf one (the benchmark measures the delay)
            deadline = time.monotonic() + 10
            while other.health()["connections"] > 1 and time.monotonic() < deadline:
                time.sleep(0.1)
            assert other.health()["connections"] == 1  # the deaf one is gone
    finally:
        deaf.close()


def test_worker_processes_answer_like_threads(make_server: MakeServer, park: Router) -> None:
    """With route worker processes the answers are the same, obstacles and errors included."""
    server = make_server(processes=2)
    with MapClient("127.0.0.1", server.port) as robot:
        route = robot.route(start=THESIS_START, address="Berliner Tor 21")
        local = park.route("Berliner Tor 21", start="53.5537574,10.0240248", at=NOW).to_json()
        assert route == json.loads(json.dumps(local))
        obstacle = robot.report_obstacle(*_obstacle_on(route))
        around = robot.route(start=THESIS_START, address="Berliner Tor 21")
        assert not set(obstacle["blocked_nodes"]) & {w["node"] for w in around["waypoints"]}
        with pytest.raises(AddressNotFoundError) as info:
            robot.route(start=THESIS_START, address="Berliner Tor 2100")
        assert info.value.candidates
        assert server.call(server.server.reload) is True  # a new map generation gets new workers
        assert robot.route(start=THESIS_START, address="Berliner Tor 21")["waypoints"] == around["waypoints"]

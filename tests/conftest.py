"""Shared fixtures: real data paths, the real `sgd` binary, a loopback HTTP server."""

from __future__ import annotations

import os
import subprocess
import threading
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

import pytest

from sgd.server.service import MapServer, ServerConfig, ServerThread
from tests.helpers.cli import HANG_GUARD_S, Completed, sgd_binary
from tests.helpers.http import ScriptedServer
from tests.helpers.serve import Clock, MakeServer

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
DATA = Path(__file__).resolve().parent / "data"
PARK_OSM = EXAMPLES / "lohmuehlenpark.osm"


# -- the order the files are handed to the workers in (pytest -n 2 --dist loadfile) --------------


def pytest_configure(config: pytest.Config) -> None:
    """pytest-xdist's ``--dist loadfile`` hands out the files by their number of tests, most first
    (its ``--loadscope-reorder``, on by default): the simulator's drives are files of few, long
    tests, so they came last, and one worker drove them while the other had finished. The order
    of :func:`pytest_collection_modifyitems` is kept instead (a no-op without xdist)."""
    if hasattr(config.option, "loadscopereorder"):
        config.option.loadscopereorder = False


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The files holding a test marked ``slow`` first, those of fewest tests first (their time is
    mostly their slow tests': the simulator's drives), then the others, most tests first (xdist's
    own order); a file's tests keep their order. The longest work starts first, so that the
    workers end together (longest processing time first)."""
    slow = {item.path for item in items if item.get_closest_marker("slow") is not None}
    count: dict[Path, int] = {}
    for item in items:
        count[item.path] = count.get(item.path, 0) + 1

    def rank(item: pytest.Item) -> tuple[bool, int]:
        many = count[item.path]
        return (False, many) if item.path in slow else (True, -many)

    items.sort(key=rank)  # stable: files of as many tests keep their order, a file's tests theirs


@pytest.fixture(scope="session")
def park_osm() -> Path:
    """The real OSM extract of the test area (examples/lohmuehlenpark.osm)."""
    return PARK_OSM


@pytest.fixture(scope="session")
def data_dir() -> Path:
    return DATA


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> None:
    """Never touch the user's cache: every test gets its own SGD_CACHE_DIR."""
    monkeypatch.setenv("SGD_CACHE_DIR", str(tmp_path_factory.mktemp("cache")))


@pytest.fixture(scope="session")
def sgd_bin() -> str:
    """Path of the installed `sgd` console script (tests run it like a user would)."""
    return sgd_binary()


@pytest.fixture
def run_sgd(sgd_bin: str, tmp_path: Path):
    """Run the real `sgd` binary: run_sgd("fetch", "--source", …, input=b"…", cwd=…)."""

    def run(
        *args: str, input: bytes | None = None, cwd: Path | None = None, timeout: float = HANG_GUARD_S
    ) -> Completed:
        env = dict(os.environ)
        env.pop("SGD_DEBUG", None)
        proc = subprocess.run(
            [sgd_bin, *args],
            input=input,
            capture_output=True,
            cwd=cwd or tmp_path,
            env=env,
            timeout=timeout,
        )
        return Completed(proc.returncode, proc.stdout, proc.stderr.decode("utf-8", "replace"))

    return run


@pytest.fixture
def shell(tmp_path: Path):
    """Run a bash pipeline (as in examples/), with the venv's bin first on PATH."""

    def run(script: str, *, cwd: Path | None = None, timeout: float = HANG_GUARD_S) -> subprocess.CompletedProcess[str]:
        env = dict(os.environ)
        env["PATH"] = f"{Path(sgd_binary()).parent}{os.pathsep}{env.get('PATH', '')}"
        return subprocess.run(
            ["bash", "-o", "pipefail", "-c", script],
            capture_output=True,
            text=True,
            cwd=cwd or tmp_path,
            env=env,
            timeout=timeout,
        )

    return run


# -- a scripted HTTP server on 127.0.0.1 -------------------------------------------------------


@pytest.fixture
def overpass_server() -> Iterator[ScriptedServer]:
    """A real HTTP server on loopback that replays recorded Overpass answers."""
    script = ScriptedServer()

    class Handler(BaseHTTPRequestHandler):
        def do_POST(self) -> None:
            length = int(self.headers.get("Content-Length") or 0)
            script.requests.append(self.rfile.read(length))
            reply = script.next_reply()
            self.send_response(reply.status)
            self.send_header("Content-Type", reply.content_type)
            self.send_header("Content-Length", str(len(reply.body)))
            for key, value in reply.headers.items():
                self.send_header(key, value)
            self.end_headers()
            self.wfile.write(reply.body)

        def log_message(self, format: str, *args: object) -> None:
            return None

    server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    script.port = server.server_address[1]
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield script
    finally:
        server.shutdown()
        server.server_close()


# -- the real park, augmented and meshed once per session -------------------------------------


@pytest.fixture(scope="session")
def park_augmented():
    """examples/lohmuehlenpark.osm through sgd augment's default rules (OsmData)."""
    from sgd.map.augment import augment_osm
    from sgd.osm.io import read_osm

    return augment_osm(read_osm(PARK_OSM)).data


@pytest.fixture(scope="session")
def park_mesh(park_augmented):
    """The augmented park meshed as in the thesis's validation: a = 5 m, min width 1.5 m."""
    from sgd.map.mesh import MeshConfig, mesh_osm

    return mesh_osm(park_augmented, config=MeshConfig(interpolate=5.0, min_width=1.5))


@pytest.fixture(scope="session")
def park_router(park_mesh):
    from sgd.map.addresses import AddressBook
    from sgd.routing.router import Router

    return Router(park_mesh.graph, addresses=AddressBook(park_mesh.addresses))


# -- map servers in this process (tests/test_server.py, tests/test_hardening.py) ----------------------


@pytest.fixture
def clock() -> Clock:
    return Clock()


@pytest.fixture
def make_server(tmp_path: Path, clock: Clock) -> Iterator[MakeServer]:
    """Start map servers on free ports (the embedded park map unless told otherwise)."""
    running: list[ServerThread] = []

    def make(
        map_source: Path | None = None, *, db: Path | None = None, profiles: tuple[Path, ...] = (), **config: Any
    ) -> ServerThread:
        server = MapServer(
            map_source,
            obstacles=db or tmp_path / "obstacles.db",
            config=ServerConfig(port=0, **config),
            profiles=profiles,
            clock=clock,
        )
        thread = ServerThread(server).start()
        running.append(thread)
        return thread

    yield make
    for thread in running:
        thread.stop()

"""Getting an operating area out of OpenStreetMap: the Overpass API or a local extract.

- :func:`build_query` writes the Overpass QL query for an area and a selection.
- :func:`overpass_request` sends a query, retrying on 429/503/504 and on
  connection errors with exponential backoff (honouring ``Retry-After``), turns
  Overpass ``<remark>`` errors and HTML error pages into :class:`OverpassError`,
  and caches successful answers in SQLite.
- :func:`fetch_overpass` and :func:`extract_file` return/write the area's data,
  cut with :class:`sgd.osm.extract.Clipper` so that no node outside the area remains
  (P-10).
"""

from __future__ import annotations

import email.utils
import hashlib
import html
import http.client
import logging
import os
import re
import shutil
import sqlite3
import tempfile
import time
import urllib.error
import urllib.parse
import urllib.request
import zlib
from collections.abc import Callable, Iterator
from contextlib import closing, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

from sgd import __version__
from sgd.errors import NetworkError, OverpassError, ParameterError
from sgd.fileio import PathLike, display_name
from sgd.geo import Area, BBox, PolygonArea
from sgd.osm.extract import DEFAULT_SELECTION, Clipper, ClipStats, Selection
from sgd.osm.io import OsmFormat, OsmReader, ProgressCallback, is_pbf_file, write_osm_elements
from sgd.osm.model import Bounds, Element, OsmData, OsmHeader

__all__ = [
    "DEFAULT_ENDPOINT",
    "FetchResult",
    "OverpassSettings",
    "ResponseCache",
    "build_query",
    "default_cache_path",
    "extract_file",
    "fetch_overpass",
    "overpass_request",
]

log = logging.getLogger(__name__)

DEFAULT_ENDPOINT = "https://overpass-api.de/api/interpreter"
_RETRY_STATUS = {429, 502, 503, 504}
_USER_AGENT = f"sgd/{__version__} (Shared Guide Dog navigation; +https://openstreetmap.org)"


def default_cache_path() -> Path:
    """``$SGD_CACHE_DIR/overpass.sqlite``, else ``$XDG_CACHE_HOME/sgd/…``, else ``~/.cache/sgd/…``."""
    base = os.environ.get("SGD_CACHE_DIR")
    if base:
        return Path(base) / "overpass.sqlite"
    xdg = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(xdg) / "sgd" / "overpass.sqlite"


@dataclass(frozen=True, slots=True)
class OverpassSettings:
    """How to talk to an Overpass server.

    Parameters
    ----------
    endpoint
        The interpreter URL.
    timeout
        Seconds for the server's query timeout and for each HTTP request.
    retries
        How many times a failed request is retried (so ``retries + 1`` attempts).
    backoff
        First wait in seconds; doubled after each failure (capped by ``max_wait``).
    max_wait
        Longest wait between attempts, also for a ``Retry-After`` the server asks for.
    cache_path
        SQLite file of cached answers; ``None`` disables the cache.
    cache_max_age
        Cached answers older than this many seconds are not used (and are deleted when an
        answer is stored).
    cache_max_bytes
        The cache keeps the newest answers whose compressed bodies fit into this many bytes
        (256 MiB by default; an area's answer is a few MB): it cannot fill a disk.
    """

    endpoint: str = DEFAULT_ENDPOINT
    timeout: float = 180.0
    retries: int = 4
    backoff: float = 2.0
    max_wait: float = 120.0
    cache_path: Path | None = field(default_factory=default_cache_path)
    cache_max_age: float = 24 * 3600.0
    cache_max_bytes: int = 256 * 2**20

    def __post_init__(self) -> None:
        scheme = urllib.parse.urlsplit(self.endpoint).scheme
        if scheme not in ("http", "https"):
            raise ParameterError(f"endpoint: expected an http(s) URL, got {self.endpoint!r}")
        if not self.timeout > 0:
            raise ParameterError(f"timeout: must be positive, got {self.timeout}")
        if self.retries < 0:
            raise ParameterError(f"retries: must be 0 or more, got {self.retries}")
        if self.backoff < 0 or self.max_wait < 0:
            raise ParameterError("backoff/max_wait: must not be negative")
        if self.cache_max_bytes < 0:
            raise ParameterError(f"cache_max_bytes: must not be negative, got {self.cache_max_bytes}")


@dataclass(slots=True)
class FetchResult:
    """What a fetch produced."""

    stats: ClipStats
    header: OsmHeader
    from_cache: bool = False
    attempts: int = 0
    data: OsmData | None = None

    def summary(self) -> str:
        s = self.stats
        parts = [f"kept {s.nodes_kept} nodes, {s.ways_kept + s.ways_split} ways, {s.relations_kept} relations"]
        dropped_nodes = s.nodes_in - s.nodes_kept
        if dropped_nodes:
            parts.append(f"{dropped_nodes} nodes dropped")
        if s.ways_cut:
            parts.append(f"{s.ways_cut} ways cut at the border ({s.ways_split} extra pieces)")
        if self.from_cache:
            parts.append("from cache")
        return "; ".join(parts)


# -- the query ---------------------------------------------------------------------------------


def build_query(area: Area, *, selection: Selection = DEFAULT_SELECTION, timeout: float = 180.0) -> str:
    """The Overpass QL query for an area.

    It takes the walkable highway ways (minus ``selection.exclude_highway``) and
    everything else the later stages need (addresses, buildings, entrances,
    barriers, kerbs, crossings, trees), recursing down to all their nodes, and
    prints them with metadata (``out meta``) like the thesis's XML query.
    """
    if isinstance(area, BBox):
        filters = [f"({area.overpass()})"]
    elif isinstance(area, PolygonArea):
        filters = [f'(poly:"{ring}")' for ring in area.overpass_poly()]
    else:
        raise ParameterError(f"area: cannot express {area.describe()} in Overpass QL")
    lines = [f"[out:xml][timeout:{int(timeout)}];", "("]
    for area_filter in filters:
        lines.extend(f"  {statement}" for statement in selection.ql_statements(area_filter))
    lines += [");", "(._; >;);", "out meta;"]
    return "\n".join(lines) + "\n"


# -- the cache ---------------------------------------------------------------------------------


class ResponseCache:
    """Overpass answers in SQLite, keyed by endpoint and query, bounded in age and size."""

    def __init__(self, path: Path) -> None:
        self.path = path

    @staticmethod
    def key(endpoint: str, query: str) -> str:
        return hashlib.sha256(f"{endpoint}\n{query}".encode()).hexdigest()

    @contextmanager
    def _connect(self) -> Iterator[sqlite3.Connection]:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with closing(sqlite3.connect(self.path, timeout=30)) as db:
            db.execute(
                "CREATE TABLE IF NOT EXISTS responses (key TEXT PRIMARY KEY, endpoint TEXT, query TEXT,"
                " created REAL, body BLOB)"
            )
            yield db
            db.commit()

    def get(self, endpoint: str, query: str, *, max_age: float) -> bytes | None:
        try:
            with self._connect() as db:
                row = db.execute(
                    "SELECT created, body FROM responses WHERE key = ?", (self.key(endpoint, query),)
                ).fetchone()
        except sqlite3.Error as exc:
            log.warning("cache %s unusable (%s); ignoring it", self.path, exc)
            return None
        if row is None or time.time() - row[0] > max_age:
            return None
        try:
            return zlib.decompress(row[1])
        except zlib.error:
            return None

    def put(self, endpoint: str, query: str, body: bytes, *, max_age: float, max_bytes: int) -> None:
        """Store an answer, then drop answers older than ``max_age`` seconds and the oldest
        beyond ``max_bytes`` of compressed bodies (the one just stored is kept even if larger)."""
        now = time.time()
        try:
            with self._connect() as db:
                db.execute(
                    "INSERT OR REPLACE INTO responses VALUES (?, ?, ?, ?, ?)",
                    (self.key(endpoint, query), endpoint, query, now, zlib.compress(body, 6)),
                )
                db.execute("DELETE FROM responses WHERE created < ?", (now - max_age,))
                # newest first: every answer whose running total passes the bound goes
                db.execute(
                    "DELETE FROM responses WHERE key IN (SELECT key FROM (SELECT key,"
                    " SUM(LENGTH(body)) OVER (ORDER BY created DESC, key) AS total FROM responses)"
                    " WHERE total > ?) AND key != ?",
                    (max_bytes, self.key(endpoint, query)),
                )
        except sqlite3.Error as exc:
            log.warning("cannot write cache %s: %s", self.path, exc)


# -- HTTP ----------------------------------------------------------------------------------------


def _retry_after(value: str | None) -> float | None:
    if not value:
        return None
    value = value.strip()
    if value.isdigit():
        return float(value)
    try:
        when = email.utils.parsedate_to_datetime(value)
    except (TypeError, ValueError):
        return None
    return max(0.0, when.timestamp() - time.time())


_TAG = re.compile(r"<[^>]+>")


def _html_error_text(body: bytes) -> str:
    """The error lines of an Overpass HTML error page (``<p><strong>Error</strong>: …</p>``)."""
    text = body.decode("utf-8", "replace")
    paragraphs = re.findall(r"<p[^>]*>(.*?)</p>", text, flags=re.DOTALL | re.IGNORECASE)
    errors = [p for p in paragraphs if re.search(r"error", p, re.IGNORECASE)]
    chosen = errors or paragraphs
    if not chosen:
        title = re.search(r"<title>(.*?)</title>", text, flags=re.DOTALL | re.IGNORECASE)
        chosen = [title.group(1)] if title else [text[:200]]
    lines = [" ".join(html.unescape(_TAG.sub("", p)).split()) for p in chosen]
    lines = [re.sub(r"^Error:\s*", "", line) for line in lines if line]
    return "; ".join(lines)[:500] or "no details"


def _looks_like_html(head: bytes) -> bool:
    start = head[:1024].lower()
    return b"<!doctype html" in start or b"<html" in start


def overpass_request(
    query: str,
    *,
    settings: OverpassSettings = OverpassSettings(),
    progress: ProgressCallback | None = None,
    sleep: Callable[[float], None] = time.sleep,
    workdir: Path | None = None,
) -> tuple[Path, int, bool]:
    """Send a query and store the answer in a temporary file.

    Parameters
    ----------
    query
        Overpass QL or XML.
    settings
        Endpoint, timeouts, retries and cache.
    progress
        Called with (bytes received, Content-Length or None, description).
    sleep
        Waits between attempts (tests pass a recorder).
    workdir
        Directory for the temporary file (default: the system's).

    Returns
    -------
    (path, attempts, from_cache)
        The file holding the answer (the caller deletes it), the number of HTTP
        attempts made (0 for a cache hit) and whether it came from the cache.
        A fresh answer is not stored in the cache here: the caller does that with
        :meth:`ResponseCache.put` once it has checked that the answer is good data.

    Raises
    ------
    OverpassError
        The server rejected the query or reported an error.
    NetworkError
        The server could not be reached, or kept failing, after every retry.
    """
    if not query.strip():
        raise ParameterError("query: is empty")
    cache = ResponseCache(settings.cache_path) if settings.cache_path is not None else None
    fd, name = tempfile.mkstemp(prefix="sgd-overpass-", suffix=".osm", dir=workdir)
    os.close(fd)
    path = Path(name)
    try:
        if cache is not None:
            cached = cache.get(settings.endpoint, query, max_age=settings.cache_max_age)
            if cached is not None:
                log.info("using the cached answer for this query (%s)", cache.path)
                path.write_bytes(cached)
                return path, 0, True
        attempts = _download(query, path, settings=settings, progress=progress, sleep=sleep)
        return path, attempts, False
    except BaseException:
        path.unlink(missing_ok=True)
        raise


def _download(
    query: str,
    path: Path,
    *,
    settings: OverpassSettings,
    progress: ProgressCallback | None,
    sleep: Callable[[float], None],
) -> int:
    body = urllib.parse.urlencode({"data": query}).encode()
    last_problem = "no attempt made"
    wait = settings.backoff
    for attempt in range(1, settings.retries + 2):
        request = urllib.request.Request(
            settings.endpoint,
            data=body,
            headers={"User-Agent": _USER_AGENT, "Content-Type": "application/x-www-form-urlencoded"},
            method="POST",
        )
        retry_after: float | None = None
        try:
            with urllib.request.urlopen(request, timeout=settings.timeout) as response:
                total = response.headers.get("Content-Length")
                size = int(total) if total and total.isdigit() else None
                _save(response, path, size, progress)
            _check_answer(path)
            return attempt
        except urllib.error.HTTPError as exc:
            payload = exc.read() or b""
            if exc.code in _RETRY_STATUS:
                last_problem = f"HTTP {exc.code} {exc.reason}"
                retry_after = _retry_after(exc.headers.get("Retry-After") if exc.headers else None)
            elif exc.code == 400 or _looks_like_html(payload[:200]):
                raise OverpassError(
                    f"Overpass rejected the query (HTTP {exc.code}): {_html_error_text(payload)}"
                ) from None
            else:
                raise OverpassError(f"Overpass answered HTTP {exc.code} {exc.reason}") from None
        except (urllib.error.URLError, http.client.HTTPException, ConnectionError, TimeoutError, OSError) as exc:
            reason = getattr(exc, "reason", exc)
            last_problem = f"connection failed: {reason}"
        if attempt > settings.retries:
            break
        delay = min(settings.max_wait, retry_after if retry_after is not None else wait)
        log.warning("%s; retrying in %.1f s (attempt %d of %d)", last_problem, delay, attempt + 1, settings.retries + 1)
        sleep(delay)
        wait = wait * 2 if wait else 1.0
    raise NetworkError(f"Overpass at {settings.endpoint} failed {settings.retries + 1} times; last: {last_problem}")


def _save(response: BinaryIO, path: Path, size: int | None, progress: ProgressCallback | None) -> None:
    done = 0
    with open(path, "wb") as out:
        while True:
            chunk = response.read(1 << 16)
            if not chunk:
                break
            out.write(chunk)
            done += len(chunk)
            if progress is not None:
                progress(done, size, "downloading")


def _check_answer(path: Path) -> None:
    """Refuse HTML pages answered with status 200, before parsing."""
    with open(path, "rb") as handle:
        head = handle.read(512)
    if _looks_like_html(head):
        raise OverpassError(f"Overpass answered an HTML page instead of data: {_html_error_text(path.read_bytes())}")


def _raise_on_remarks(header: OsmHeader) -> None:
    for remark in header.remarks:
        if "error" in remark.lower():
            raise OverpassError(f"Overpass reported: {remark}")
        log.warning("Overpass remark: %s", remark)


def _area_bounds(area: Area) -> Bounds:
    s, w, n, e = area.bounds
    return Bounds(s, w, n, e)


def _run_clipper(
    clipper: Clipper, path: PathLike, *, name: str | None = None, progress: ProgressCallback | None = None
) -> tuple[OsmHeader, Iterator[Element]]:
    """First pass (scan) now; the second pass (output) is returned as a lazy iterator."""
    if not clipper.selection.everything and is_pbf_file(path):
        # osmium filters the file in C++ (sgd.osm.pbf); it costs 0.14 s to import, so only here
        from sgd.osm.pbf import output_pbf, scan_pbf

        shown = name or display_name(path)
        header = scan_pbf(clipper, os.fspath(path), name=shown)
        return header, output_pbf(clipper, os.fspath(path), name=shown)
    reader = OsmReader(path, name=name, progress=progress)
    clipper.scan(reader)
    return reader.header, clipper.output(OsmReader(path, name=name))


def fetch_overpass(
    area: Area,
    *,
    selection: Selection = DEFAULT_SELECTION,
    query: str | None = None,
    settings: OverpassSettings = OverpassSettings(),
    progress: ProgressCallback | None = None,
    sleep: Callable[[float], None] = time.sleep,
) -> FetchResult:
    """Download an area from Overpass and cut it to the area.

    Parameters
    ----------
    area
        The operating area (bbox or polygon).
    selection
        What to ask for (ignored when ``query`` is given).
    query
        A hand-written query to send instead of :func:`build_query`'s.
    settings, progress, sleep
        See :func:`overpass_request`.

    Returns
    -------
    FetchResult
        With ``data`` holding the area's elements.
    """
    text = query if query is not None else build_query(area, selection=selection, timeout=settings.timeout)
    path, attempts, from_cache = overpass_request(text, settings=settings, progress=progress, sleep=sleep)
    try:
        # The server has made the selection already; locally only the area is enforced (P-10).
        clipper = Clipper(area, Selection(everything=True))
        header, elements = _run_clipper(clipper, path, name="Overpass answer", progress=progress)
        _raise_on_remarks(header)
        data = OsmData.from_elements(elements)
        if not from_cache and settings.cache_path is not None:
            ResponseCache(settings.cache_path).put(
                settings.endpoint,
                text,
                path.read_bytes(),
                max_age=settings.cache_max_age,
                max_bytes=settings.cache_max_bytes,
            )
    finally:
        path.unlink(missing_ok=True)
    data.header = OsmHeader(attrs={"version": "0.6"}, bounds=_area_bounds(area), notes=header.notes)
    return FetchResult(clipper.stats, data.header, from_cache, attempts, data)


def extract_file(
    source: PathLike | BinaryIO,
    area: Area,
    target: PathLike | None,
    *,
    selection: Selection = DEFAULT_SELECTION,
    format: OsmFormat | None = None,
    progress: ProgressCallback | None = None,
) -> FetchResult:
    """Cut an area out of a local extract and write it, streaming (no network).

    The source is read twice (a stream such as stdin is first spooled to a
    temporary file); memory grows with the area's content, not the file's size.

    Parameters
    ----------
    source
        ``.osm``, ``.osm.gz``, ``.osm.bz2`` or ``.osm.pbf``; ``"-"`` for stdin.
    area
        The operating area.
    target
        Output path or ``None``/``"-"`` for stdout, written atomically.
    selection
        What to keep (default: what navigation needs; ``Selection(everything=True)`` keeps all).
    format
        Output format; by default from ``target``'s name.
    """
    spooled: Path | None = None
    if not isinstance(source, (str, os.PathLike)) or os.fspath(source) == "-":
        fd, name = tempfile.mkstemp(prefix="sgd-source-", suffix=".osm")
        spooled = Path(name)
        stream = source if not isinstance(source, (str, os.PathLike)) else None
        with os.fdopen(fd, "wb") as out:
            if stream is None:
                import sys

                shutil.copyfileobj(sys.stdin.buffer, out)
            else:
                shutil.copyfileobj(stream, out)
        path: PathLike = spooled
    else:
        path = source
    try:
        clipper = Clipper(area, selection)
        _, elements = _run_clipper(clipper, path, name=display_name(source), progress=progress)
        out_header = OsmHeader(attrs={"version": "0.6"}, bounds=_area_bounds(area))
        write_osm_elements(elements, target, header=out_header, format=format)
    finally:
        if spooled is not None:
            spooled.unlink(missing_ok=True)
    return FetchResult(clipper.stats, out_header)

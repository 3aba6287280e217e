"""The parsers the fuzz harness attacks, with their seeds (issue 20).

Every parser here takes bytes and must either succeed or raise an :class:`~sgd.errors.SgdError`
(a clear one-line error); the device codecs must never raise at all. Used by
``tests/test_fuzz_parsers.py`` (hypothesis, a few seconds per parser) and by
``tests/benchmarks/fuzz_parsers.py`` (a million mutated inputs per parser, on demand).
"""

from __future__ import annotations

import gzip
import io
import os
import random
import re
import tempfile
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from sgd.devices.cola import ColaCodec, encode_telegram
from sgd.devices.feather import FeatherCodec
from sgd.devices.motor import MotorCodec, WheelCommandCodec
from sgd.devices.nmea import NmeaCodec
from sgd.devices.touch import TouchCodec
from sgd.errors import SgdError
from sgd.fileio import load_yaml
from sgd.geo import BBox
from sgd.map.addresses import parse_adr
from sgd.map.navfile import read_nav
from sgd.map.overlay import overlay_from_yaml
from sgd.osm.extract import Clipper, Selection
from sgd.osm.io import read_osm
from sgd.osm.pbf import output_pbf, scan_pbf
from sgd.robot.params import robot_from_dict
from sgd.routing.profiles import load_profiles
from sgd.server.protocol import decode_request, mode_of
from sgd.sim.scenario import scenario_from_dict

ROOT = Path(__file__).resolve().parents[2]
DATA = Path(__file__).resolve().parents[1] / "data"


@dataclass(frozen=True)
class Target:
    """One parser: its name, seed inputs, the call, and whether it may raise SgdError."""

    name: str
    seeds: tuple[bytes, ...]
    parse: Callable[[bytes], object]
    may_raise: bool = True  # False: a device codec, which never raises on input
    #: libosmium leaves a descriptor open per file it fails to read past the header: a long
    #: run of this parser goes in batches of child processes (tests/benchmarks/fuzz_parsers.py)
    leaks_descriptors: bool = False


def _spooled(suffix: str, data: bytes, fn: Callable[[Path], object]) -> object:
    fd, name = tempfile.mkstemp(prefix="sgd-fuzz-", suffix=suffix)
    try:
        with os.fdopen(fd, "wb") as out:
            out.write(data)
        return fn(Path(name))
    finally:
        os.unlink(name)


def _yaml_then(build: Callable[[object], object]) -> Callable[[bytes], object]:
    def parse(data: bytes) -> object:
        return build(load_yaml(data.decode("utf-8", "replace"), source="fuzz.yaml"))

    return parse


def _codec(make: Callable[[], object]) -> Callable[[bytes], object]:
    def parse(data: bytes) -> object:
        codec = make()
        out = []
        # as it comes off a wire: in pieces, cut at up to four places that depend only on the
        # bytes (so a saved input reproduces), then once more in one piece (a fresh frame
        # boundary after whatever the pieces left pending). Cutting every few bytes tested no
        # more boundaries per input and made the codecs 10x slower to fuzz.
        cuts = sorted({zlib.crc32(data, k) % (len(data) + 1) for k in range(4)})
        start = 0
        for cut in (*cuts, len(data)):
            out.extend(codec.feed(data[start:cut], 0.0))  # type: ignore[attr-defined]
            start = cut
        out.extend(codec.feed(data, 0.0))  # type: ignore[attr-defined]
        return out

    return parse


def _clip_pbf(path: Path) -> object:
    """``sgd fetch --source X.osm.pbf --bbox …``'s path: osmium's filters, then the kept elements."""
    clipper = Clipper(BBox(53.55, 10.02, 53.56, 10.03), Selection())
    scan_pbf(clipper, str(path), name=path.name)
    return list(output_pbf(clipper, str(path), name=path.name))


def _request(data: bytes) -> object:
    request = decode_request(data)
    return mode_of(request)


def _small_osm() -> bytes:
    return (
        b'<?xml version="1.0" encoding="UTF-8"?>\n<osm version="0.6" generator="fuzz">\n'
        b'<bounds minlat="53.55" minlon="10.02" maxlat="53.56" maxlon="10.03"/>\n'
        b'<node id="1" lat="53.551" lon="10.021"><tag k="barrier" v="kerb"/></node>\n'
        b'<node id="2" lat="53.552" lon="10.022"/>\n'
        b'<way id="3"><nd ref="1"/><nd ref="2"/><tag k="highway" v="footway"/><tag k="width" v="2"/></way>\n'
        b'<relation id="4"><member type="way" ref="3" role="outer"/><tag k="type" v="multipolygon"/></relation>\n'
        b"</osm>\n"
    )


def _pbf_seed() -> bytes:
    from sgd.osm.io import write_osm

    data = read_osm(io.BytesIO(_small_osm()))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "seed.osm.pbf"
        write_osm(data, path, format="pbf")
        return path.read_bytes()


def _head(path: Path, limit: int = 4096) -> bytes:
    data = path.read_bytes()
    if path.suffix == ".gz":
        data = gzip.decompress(data)
    return data[:limit]


def targets() -> list[Target]:
    """Every parser of the harness (built once per process: the seeds read files)."""
    nav = (DATA / "reference" / "reference_thesis.nav").read_bytes()
    users = (DATA / "reference" / "reference_thesis_users.xml").read_bytes()
    adr = (DATA / "lohmuehlenpark" / "reference_thesis.adr").read_bytes()
    nmea_log = (DATA / "nmea" / "ublox-lea-5h.log").read_bytes()
    # short excerpts at sentence starts: a mutation of 4 KB hit the same few sentences and
    # ran 50 inputs/s; eight 512-byte pieces cover more sentence kinds per second
    starts = [m.start() for m in re.finditer(rb"\$", nmea_log[:65536])]
    nmea = tuple(nmea_log[starts[i] : starts[i] + 512] for i in range(0, len(starts), max(1, len(starts) // 8)))[:8]
    scenario = (ROOT / "examples" / "scenario.yaml").read_bytes()
    overlay = (ROOT / "examples" / "overlay.yaml").read_bytes()
    profile = (ROOT / "profiles" / "default.yaml").read_bytes()
    robot = b"geometry:\n  track_width: 0.71\n  width: 0.76\n"
    return [
        Target("osm-xml", (_small_osm(), _head(DATA / "osm" / "monaco.osm.gz")), lambda d: read_osm(io.BytesIO(d))),
        Target("osm-pbf", (_pbf_seed(),), lambda d: _spooled(".osm.pbf", d, read_osm), leaks_descriptors=True),
        Target("osm-pbf-clip", (_pbf_seed(),), lambda d: _spooled(".osm.pbf", d, _clip_pbf), leaks_descriptors=True),
        Target("nav", (nav[:8192], nav[-4096:]), lambda d: read_nav(io.BytesIO(d), name="fuzz.nav")),
        Target("adr", (adr[:4096],), lambda d: parse_adr(d.decode("utf-8", "replace"), source="fuzz.adr")),
        Target("users-xml", (users,), lambda d: _spooled(".xml", d, load_profiles)),
        Target("yaml-profile", (profile,), lambda d: _spooled(".yaml", d, load_profiles)),
        Target("yaml-scenario", (scenario,), _yaml_then(lambda o: scenario_from_dict(o))),  # type: ignore[arg-type]
        Target("yaml-overlay", (overlay,), _yaml_then(lambda o: overlay_from_yaml(o, source="fuzz.yaml"))),
        Target("yaml-robot", (robot,), _yaml_then(lambda o: robot_from_dict(o))),  # type: ignore[arg-type]
        Target(
            "server-protocol",
            (
                b'{"mode": 0, "username": "default", "start": [53.5537574, 10.0240248], "address": "Berliner Tor 21"}',
                b'{"mode": 3, "ids": [1, 2], "token": "x", "robot": "A"}',
                b'{"mode": 1, "position": [53.55, 10.02], "next_point": [53.551, 10.021], "kind": "short", "id": 7}',
                b'{"mode": 2, "offset": 500, "token": "x"}',
                b'{"mode": 3, "all": true, "robot": "sgd-1"}',
                b'{"mode": 5, "id": "h"}',
            ),
            _request,
        ),
        Target("codec-nmea", nmea, _codec(NmeaCodec), may_raise=False),
        Target(
            "codec-feather",
            (
                b'{"s_id": "bno055a", "time": 1, "acc": [0.1, 0.2, 9.8]}\r\n{"s_id": "laser1d", "range": 412}\r\n',
                b'{"s_id": "bno055a", "time": 16572, "cal": 255, "acc": [0.1, 0.2, 9.8], "gyr": [0, 0, 0.01]}\r\n'
                b'{"s_id": "bno055b", "temp": 24}\r\n'
                b'{"s_id": "laser1d", "range": 412, "status": 0, "peak": 3.1, "amb": 0.2}\r\n',
            ),
            _codec(FeatherCodec),
            may_raise=False,
        ),
        Target(
            "codec-motor",
            (b'{"s_id": "hover", "time": 5, "Rm": 10, "Lm": -3, "volt": 3600}\r\nHS:1,Rm:2,Lm:3,V:3600,T:250,S:0\r\n',),
            _codec(MotorCodec),
            may_raise=False,
        ),
        Target("codec-wheel", (b"100,-100\r\n0,0\r\n",), _codec(WheelCommandCodec), may_raise=False),
        Target("codec-touch", (b"T:512\r\nT:40\r\n",), _codec(TouchCodec), may_raise=False),
        Target("codec-cola", (encode_telegram("sSN", "LMDscandata", 1, 0),), _codec(ColaCodec), may_raise=False),
    ]


def mutate(rng: random.Random, seed: bytes, *, corpus: Sequence[bytes] = ()) -> bytes:
    """A random mutation of a seed, as byte-level fuzzers (AFL, libFuzzer) make them.

    One to eight steps, each one of: a bit flip, a byte set to an interesting value (0, 0xff,
    0x7f, 0x80), an interesting token inserted (quotes, brackets, surrogates, entities, huge
    numbers), a run of digits replaced by an interesting integer (0, -1, 2**31, 2**63, 2**64,
    400 digits), a cut or a truncation, a chunk repeated, a splice with another input of the
    corpus, random bytes inserted. Deterministic for a given ``rng`` state; at most 64 KiB.
    """
    data = bytearray(seed)
    for _ in range(rng.randint(1, 8)):
        choice = rng.random()
        at = rng.randrange(len(data) + 1)
        if choice < 0.15 and data:
            data[min(at, len(data) - 1)] ^= 1 << rng.randrange(8)
        elif choice < 0.22 and data:
            data[min(at, len(data) - 1)] = rng.choice(b"\x00\xff\x7f\x80")
        elif choice < 0.42:
            data[at:at] = rng.choice(_INTERESTING)
        elif choice < 0.52:
            digits = _DIGITS.search(data, at) or _DIGITS.search(data)
            if digits:
                data[digits.start() : digits.end()] = rng.choice(_INTEGERS)
        elif choice < 0.62:
            del data[at : at + rng.randint(1, 64)]
        elif choice < 0.66:
            del data[at:]
        elif choice < 0.78 and data:
            piece = data[at : at + rng.randint(1, 32)]
            data[at:at] = piece * rng.randint(2, 50)
        elif choice < 0.88 and corpus:
            other = rng.choice(corpus)
            cut = rng.randrange(len(other) + 1)
            data[at:] = other[cut : cut + rng.randint(1, 512)]
        else:
            data[at:at] = rng.randbytes(rng.randint(1, 16))
    return bytes(data[:65536])


_DIGITS = re.compile(rb"[0-9]+")
_INTEGERS = [
    b"0", b"-1", b"1", b"255", b"256", b"65535", b"65536", b"2147483647", b"2147483648", b"-2147483649",
    b"4294967296", b"9223372036854775807", b"9223372036854775808", b"-9223372036854775809",
    b"18446744073709551616", b"1" + b"0" * 400, b"1e308", b"1e309", b"-1e309", b"0.0000001", b"nan", b"inf",
]  # fmt: skip
_INTERESTING = [
    b"\x00", b"\xff", b"\r", b"\n", b"\r\n", b'"', b"<", b">", b"&", b"'", b"\\ud800", b"\xed\xa0\x80",
    b"9" * 400, b"-" + b"9" * 30, b"1e999", b"NaN", b"-0", b"[" * 100, b"{" * 100, b"*a", b"&a ", b"!!python/object:os.system",
    b"<!DOCTYPE x [<!ENTITY a 'b'>]>", b"2026-06-31", b"18446744073709551616", b"\t", b"$", b"*", b",", b":",
]  # fmt: skip


def check(target: Target, data: bytes) -> BaseException | None:
    """Run one input; the exception that escaped (a bug), or None."""
    try:
        target.parse(data)
    except SgdError as exc:
        if not target.may_raise:
            return exc
        if "\n" in str(exc):
            return AssertionError(f"a multi-line error message: {str(exc)[:200]!r}")
        return None
    except Exception as exc:
        return exc
    return None

"""NMEA 0183: gpsd's own u-blox regression logs, the prototype's sentence, garbage, encoding, pty."""

from __future__ import annotations

import datetime as dt
import json
import random
import threading
import time
from pathlib import Path

import pynmea2
import pytest

from sgd.devices.codec import DecodeError
from sgd.devices.drivers import GpsDriver
from sgd.devices.emulators import GpsEmulator
from sgd.devices.messages import GgaData, GllData, GpsFix, GsaData, GsvData, GsvSatellite, Message, RmcData, TxtData
from sgd.devices.nmea import FixAccumulator, NmeaCodec, encode_fix, encode_sentence, nmea_checksum, parse_sentence
from sgd.errors import SgdError

NMEA = Path(__file__).parent / "data" / "nmea"
LOGS = {"ublox-lea-5h": (164, 26), "ublox-neo-m9n-nmea": (1403, 67)}


def _expected(name: str) -> list[tuple[str, object]]:
    """gpsd's .chk as a sequence of ("S", sentence) and ("F", TPV dict) in output order."""
    out: list[tuple[str, object]] = []
    for line in (NMEA / f"{name}.log.chk").read_text().splitlines():
        if line.startswith("$"):
            out.append(("S", line))
        elif '"class":"TPV"' in line:
            out.append(("F", json.loads(line)))
    return out


def _gpsd_time(t: dt.datetime | None) -> str | None:
    if t is None:
        return None
    return t.strftime("%Y-%m-%dT%H:%M:%S.") + f"{t.microsecond // 1000:03d}Z"


def _assert_fix_equals_tpv(fix: GpsFix, tpv: dict, where: str) -> None:
    assert fix.mode == tpv["mode"], where
    assert _gpsd_time(fix.time) == tpv.get("time"), where
    assert fix.lat == pytest.approx(tpv["lat"], abs=1e-7), where
    assert fix.lon == pytest.approx(tpv["lon"], abs=1e-7), where
    if "alt" in tpv:
        assert fix.alt_msl == pytest.approx(tpv["alt"], abs=1e-6), where
    else:
        assert fix.alt_msl is None, where
    if "speed" in tpv:  # gpsd prints 3 decimals
        assert fix.speed_mps == pytest.approx(tpv["speed"], abs=5e-4), where
    else:
        assert fix.speed_mps is None, where
    if "status" in tpv:
        assert fix.status == tpv["status"], where


def _decoded_sequence(messages: list[Message]) -> list[tuple[str, object]]:
    return [("F", m) if isinstance(m, GpsFix) else ("S", m) for m in messages]


def _compare_with_chk(name: str, messages: list[Message]) -> None:
    expected = _expected(name)
    got = _decoded_sequence(messages)
    assert [k for k, _ in got] == [k for k, _ in expected]
    for i, ((_, e), (_, g)) in enumerate(zip(expected, got, strict=True)):
        if isinstance(g, GpsFix):
            _assert_fix_equals_tpv(g, e, f"{name} record {i}")  # type: ignore[arg-type]


@pytest.mark.parametrize("name", sorted(LOGS))
def test_accepted_sentences_are_gpsds(name: str) -> None:
    # Line by line, so each accepted sentence can be compared with gpsd's echo of it.
    codec = NmeaCodec(fixes=False)
    accepted = []
    for line in (NMEA / f"{name}.log").read_bytes().splitlines(keepends=True):
        before = codec.stats.accepted
        codec.feed(line)
        if codec.stats.accepted > before:
            accepted.append(codec.last_sentence)
    gpsd = [s for k, s in _expected(name) if k == "S"]
    assert accepted == gpsd
    assert len(accepted) == LOGS[name][0]
    # The only rejects are the '#' comment blocks of the log files.
    assert set(codec.stats.reasons) == {"garbage"}
    assert all(r.data.startswith(b"#") for r in codec.stats.last_rejects)


@pytest.mark.parametrize("name", sorted(LOGS))
def test_fixes_equal_gpsd_tpv_reports(name: str) -> None:
    codec = NmeaCodec()
    messages = codec.feed((NMEA / f"{name}.log").read_bytes())
    _compare_with_chk(name, messages)
    fixes = [m for m in messages if isinstance(m, GpsFix)]
    assert len(fixes) == LOGS[name][1]


def test_last_fixes_as_documented() -> None:
    lea = [m for m in NmeaCodec().feed((NMEA / "ublox-lea-5h.log").read_bytes()) if isinstance(m, GpsFix)]
    assert (round(lea[-1].lat, 9), round(lea[-1].lon, 9)) == (51.925886167, 4.577625333)
    m9n = [m for m in NmeaCodec().feed((NMEA / "ublox-neo-m9n-nmea.log").read_bytes()) if isinstance(m, GpsFix)]
    last3d = [f for f in m9n if f.mode == 3][-1]
    assert last3d.time == dt.datetime(2020, 7, 11, 22, 38, 45, tzinfo=dt.UTC)
    assert (round(last3d.lat, 6), round(last3d.lon, 6), last3d.alt_msl) == (38.110501, -122.626923, 81.8)


def test_cycle_ender_is_learned_as_gpsd_does() -> None:
    acc = FixAccumulator()
    codec = NmeaCodec(fixes=False)
    for msg in codec.feed((NMEA / "ublox-neo-m9n-nmea.log").read_bytes()):
        acc.update(msg)
    assert acc.cycle_enders == {"GBS"}


@pytest.mark.parametrize("name", sorted(LOGS))
def test_random_chunks_decode_like_whole(name: str) -> None:
    data = (NMEA / f"{name}.log").read_bytes()
    rng = random.Random(8)
    codec = NmeaCodec()
    messages: list[Message] = []
    i = 0
    while i < len(data):
        n = rng.randint(1, 97)
        messages += codec.feed(data[i : i + n])
        i += n
    assert messages == NmeaCodec().feed(data)


@pytest.mark.parametrize("name", sorted(LOGS))
def test_log_through_a_pty_in_random_chunks(name: str) -> None:
    """The log written to a real pseudo-terminal in seeded random chunks, read by the GPS driver."""
    data = (NMEA / f"{name}.log").read_bytes()
    messages: list[Message] = []
    done = threading.Event()
    n_expected = sum(LOGS[name])

    def sink(msg: Message) -> None:
        if not hasattr(msg, "event"):
            messages.append(msg)
            if len(messages) >= n_expected:
                done.set()

    rng = random.Random(2112)
    with GpsEmulator() as emu, GpsDriver(emu.path, sink=sink) as drv:
        assert drv.wait_connected(5)
        i = 0
        while i < len(data):
            n = rng.randint(1, 300)
            emu.port.write(data[i : i + n], block=True)
            i += n
            if rng.random() < 0.1:
                time.sleep(0.001)
        assert done.wait(10)
    assert emu.port.dropped == 0
    _compare_with_chk(name, messages)


# --------------------------------------------------------------------------- single sentences

PROTOTYPE = "$GPGGA,105353.000,5340.9773,N,00943.7816,E,1,08,0.9,15.2,M,45.1,M,,0000*64"


def _with_checksum(body: str) -> str:
    return f"${body}*{nmea_checksum(body):02X}"


def test_parse_sentence_errors() -> None:
    with pytest.raises(DecodeError, match="checksum"):
        parse_sentence(PROTOTYPE[:-2] + "65")
    with pytest.raises(DecodeError, match="not an NMEA sentence"):
        parse_sentence("GPGGA,1*00")
    with pytest.raises(DecodeError, match="hemisphere"):
        parse_sentence(_with_checksum(PROTOTYPE[1:-3].replace(",N,", ",Q,")))
    assert issubclass(DecodeError, SgdError) and issubclass(DecodeError, ValueError)


def test_prototype_sentence() -> None:
    gga = parse_sentence(PROTOTYPE)
    assert isinstance(gga, GgaData)
    assert gga.time == dt.time(10, 53, 53)
    assert gga.lat == pytest.approx(53.6829550, abs=1e-7)
    assert gga.lon == pytest.approx(9.7296933, abs=1e-7)
    assert (gga.quality, gga.satellites, gga.hdop, gga.alt_msl) == (1, 8, 0.9, 15.2)
    assert gga.talker == "GP"


@pytest.mark.parametrize(
    ("ns", "ew", "lat", "lon"),
    [("S", "E", -53.6829550, 9.7296933), ("N", "W", 53.6829550, -9.7296933), ("S", "W", -53.6829550, -9.7296933)],
)
def test_hemispheres_set_the_sign(ns: str, ew: str, lat: float, lon: float) -> None:
    body = PROTOTYPE[1:-3].replace(",N,", f",{ns},").replace(",E,", f",{ew},")
    gga = parse_sentence(_with_checksum(body))
    assert isinstance(gga, GgaData)
    assert gga.lat == pytest.approx(lat, abs=1e-7)
    assert gga.lon == pytest.approx(lon, abs=1e-7)


def test_lower_case_checksum_and_other_talkers() -> None:
    codec = NmeaCodec(fixes=False)
    body = "GNRMC,223745.00,A,3806.62964,N,12237.61382,W,0.040,,110720,,,D,V"
    ck = nmea_checksum(body)
    out = codec.feed(f"${body}*{ck:02x}\r\n".encode())
    assert len(out) == 1 and isinstance(out[0], RmcData)
    assert out[0].talker == "GN" and out[0].lon == pytest.approx(-122.626897, abs=1e-6)
    for talker in ("GP", "GL", "GA", "GB"):
        (msg,) = codec.feed((_with_checksum(f"{talker}GSA,A,3,29,20,18,16,,,,,,,,,0.99,0.54,0.83,1") + "\r\n").encode())
        assert isinstance(msg, GsaData) and msg.talker == talker and msg.prns == (29, 20, 18, 16)


# GGA, RMC and GLL sentences with a position: 55 in lea-5h, 183 (61 cycles x 3) in m9n.
CHECKED_POSITIONS = 55 + 183


def test_decoded_values_agree_with_pynmea2() -> None:
    """Cross-check every position, time and speed of both logs against pynmea2's reading."""
    checked = 0
    for name in LOGS:
        for line in (NMEA / f"{name}.log").read_text().splitlines():
            if not line.startswith("$"):
                continue
            ours = parse_sentence(line)
            theirs = pynmea2.parse(line, check=True)
            if isinstance(ours, GgaData | RmcData | GllData) and ours.lat is not None:
                assert ours.lat == pytest.approx(theirs.latitude, abs=1e-9)
                assert ours.lon == pytest.approx(theirs.longitude, abs=1e-9)
                assert ours.time == theirs.timestamp.replace(tzinfo=None)
                checked += 1
            if isinstance(ours, RmcData) and ours.speed_mps is not None:
                assert ours.speed_mps == pytest.approx(float(theirs.spd_over_grnd) * 0.51444444)
            if isinstance(ours, GsvData):
                assert ours.in_view == int(theirs.num_sv_in_view)
            if isinstance(ours, TxtData):
                assert ours.text == theirs.text
    assert checked == CHECKED_POSITIONS


# --------------------------------------------------------------------------- garbage


def _garbage(rng: random.Random, valid: list[bytes]) -> bytes:
    kind = rng.choice(["random", "nul", "truncated", "dollars", "checksum", "huge", "binary_in", "ubxlike"])
    s = rng.choice(valid)
    if kind == "random":
        return bytes(rng.randrange(256) for _ in range(rng.randint(1, 60)))
    if kind == "nul":
        return b"\x00" * rng.randint(1, 20)
    if kind == "truncated":
        return s[: rng.randint(1, len(s) - 6)]
    if kind == "dollars":
        return b"$$"
    if kind == "checksum":
        star = s.rindex(b"*")
        bad = (int(s[star + 1 : star + 3], 16) ^ rng.randint(1, 255)) & 0xFF
        return s[: star + 1] + f"{bad:02X}".encode() + b"\r\n"
    if kind == "huge":
        return b"$GPGGA," + b"1" * rng.randint(300, 5000)
    if kind == "binary_in":
        i = rng.randint(1, len(s) - 5)
        return s[:i] + b"\x00\xff" + s[i:]
    return b"\xb5\x62\x05\x01\x02\x00\x06"  # a UBX frame cut short


def test_fuzz_never_raises_and_keeps_every_valid_sentence() -> None:
    valid = [ln + b"\r\n" for ln in (NMEA / "ublox-neo-m9n-nmea.log").read_bytes().splitlines() if ln.startswith(b"$")]
    reference = NmeaCodec(fixes=False).feed(b"".join(valid))
    rng = random.Random(1234)
    stream = bytearray()
    garbage_pieces = 0
    for s in valid:
        if rng.random() < 0.5:
            stream += _garbage(rng, valid)
            garbage_pieces += 1
        stream += s
    codec = NmeaCodec(fixes=False)
    messages: list[Message] = []
    i = 0
    while i < len(stream):
        n = rng.randint(1, 400)
        messages += codec.feed(bytes(stream[i : i + n]))
        i += n
    # A truncated copy of the following sentence can be a valid-looking prefix only if it kept
    # its checksum, which truncation removes; so exactly the valid sentences come out.
    assert messages == reference
    assert codec.stats.accepted == len(valid)
    assert codec.stats.rejected >= garbage_pieces * 0.9
    assert {"checksum", "too_long"} <= set(codec.stats.reasons)


def test_specific_garbage_cases() -> None:
    codec = NmeaCodec(fixes=False)
    good = PROTOTYPE.encode()
    cases = [
        b"\x00\x00\x00" + good + b"\r\n",  # NUL before
        good[:30] + good + b"\r\n",  # truncated, glued to a whole one
        b"$" + good + b"\r\n",  # $$ start: the lone $ is rejected
        good[:-2] + b"65\r\n",  # bad checksum
        good[:20] + b"\x00" + good[20:] + b"\r\n",  # NUL inside
        b"$GPGGA" + b",9" * 500 + b"\r\n",  # huge line
        good + good + b"\r\n",  # two sentences glued without a line end
        b"$GPGGA,105353.000,5340.9773,X,00943.7816,E,1,08,0.9,15.2,M,45.1,M,,0000*" + b"00\r\n",
    ]
    decoded = [len(codec.feed(c)) for c in cases]
    assert decoded == [1, 1, 1, 0, 0, 0, 2, 0]
    assert codec.stats.reasons["garbage"] == 1
    assert codec.stats.reasons["truncated"] == 1
    assert codec.stats.reasons["empty"] == 1
    assert codec.stats.reasons["checksum"] == 2
    assert codec.stats.reasons["binary"] == 1
    assert codec.stats.reasons["too_long"] == 1
    # Bad hemisphere with a right checksum: a field error, not a crash.
    body = PROTOTYPE[1:-3].replace(",N,", ",X,")
    assert codec.feed((_with_checksum(body) + "\r\n").encode()) == []
    assert codec.stats.reasons["fields:ValueError"] == 1


# --------------------------------------------------------------------------- encoding


def _sats(n: int) -> list[GsvSatellite]:
    return [GsvSatellite(prn, 10 + prn, 20 * prn, 30 + prn) for prn in range(1, n + 1)]


@pytest.mark.parametrize(("lat", "lon"), [(53.5553, 10.0221), (-33.8688, 151.2093), (38.110501, -122.626923)])
def test_encoded_cycle_decodes_back(lat: float, lon: float) -> None:
    t = dt.datetime(2026, 12, 13, 10, 53, 53, 200000, tzinfo=dt.UTC)
    fix = GpsFix(t, 3, lat, lon, 15.2, 1.25, 87.5, 2, 0.9, 8)
    sentences = encode_fix(
        fix,
        satellites=_sats(10),
        pdop=1.6,
        vdop=1.3,
        sentences=("RMC", "VTG", "GGA", "GSA", "GSV", "GLL", "GST", "ZDA"),
    )
    for s in sentences:
        assert pynmea2.parse(s.decode().strip(), check=True) is not None
    out = NmeaCodec().feed(b"".join(sentences))
    fixes = [m for m in out if isinstance(m, GpsFix)]
    last = fixes[-1]
    assert last.time == t and last.mode == 3 and last.status == 2
    assert last.lat == pytest.approx(lat, abs=1e-7) and last.lon == pytest.approx(lon, abs=1e-7)
    assert last.alt_msl == 15.2 and last.speed_mps == pytest.approx(1.25, abs=1e-3)
    assert sum(isinstance(m, GsvData) for m in out) == 3


def test_encode_sentence_checksum() -> None:
    assert encode_sentence("GPGGA", PROTOTYPE[7:-3].split(",")) == PROTOTYPE.encode() + b"\r\n"


def test_no_fix_cycle() -> None:
    t = dt.datetime(2026, 1, 1, 0, 0, 0, tzinfo=dt.UTC)
    out = NmeaCodec().feed(b"".join(encode_fix(GpsFix(t, 1, None, None, None, None, None, 0, None, 0))))
    fixes = [m for m in out if isinstance(m, GpsFix)]
    assert fixes and all(f.mode == 1 and f.lat is None for f in fixes)


def test_gps_emulator_and_driver_with_ubx_setup() -> None:
    """UBX setup over a real pty: the receiver acknowledges and switches from 1 Hz to 5 Hz."""
    got: list[Message] = []
    t0 = dt.datetime(2026, 12, 13, 10, 0, 0, tzinfo=dt.UTC)

    def source(i: int, now: float) -> GpsFix:
        return GpsFix(t0 + dt.timedelta(seconds=i / 5), 3, 53.5553, 10.0221, 12.0, 0.5, 10.0, 1, 0.9, 6)

    with (
        GpsEmulator(source, rate_hz=1.0, satellites=_sats(6)) as emu,
        GpsDriver(emu.path, sink=got.append, ubx_setup=True),
    ):
        deadline = time.monotonic() + 5
        while emu.rate_hz != 5.0 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert emu.rate_hz == 5.0
        time.sleep(1.0)
    acks = [m for m in got if type(m).__name__ == "UbxFrame"]
    assert [(a.msg_class, a.msg_id, a.payload) for a in acks] == [(5, 1, b"\x06\x08"), (5, 1, b"\x06\x16")]
    assert [c for c, _, _ in emu.ubx_received] == [6, 6]
    fixes = [m for m in got if isinstance(m, GpsFix) and m.mode == 3]
    assert len(fixes) >= 4
    assert fixes[-1].lat == pytest.approx(53.5553, abs=1e-7)

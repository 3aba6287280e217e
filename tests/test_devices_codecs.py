"""The pure codecs: Feather JSON lines, laser rules, touch strips, motor controller, CoLa-A, UBX."""

from __future__ import annotations

import dataclasses
import json
import random
import struct

import pytest

from sgd.devices.codec import DecodeError
from sgd.devices.cola import (
    POLL_SCAN,
    SUBSCRIBE,
    ColaCodec,
    decode_telegram,
    encode_scan,
    make_scan,
)
from sgd.devices.feather import (
    FeatherCodec,
    LaserFilter,
    encode_feather,
    laser_speed_factor,
    smooth_range,
    speed_factor,
)
from sgd.devices.messages import (
    ColaReply,
    ImuSample,
    ImuTemperature,
    LaserRange,
    LidarScan,
    Message,
    MotorReport,
    TouchReading,
    TouchState,
    UbxFrame,
    WheelCommand,
)
from sgd.devices.motor import (
    CommandKeeper,
    ControllerWatchdog,
    MotorCodec,
    WheelCommandCodec,
    clamp_wheel,
    encode_motor_report,
    encode_wheel_command,
)
from sgd.devices.nmea import NmeaCodec
from sgd.devices.touch import TouchCodec, encode_touch
from sgd.devices.ubx import ack_of, cfg_rate, cfg_sbas, setup_messages


def _feed_chunks(codec, data: bytes, seed: int = 0) -> list[Message]:
    rng = random.Random(seed)
    out: list[Message] = []
    i = 0
    while i < len(data):
        n = rng.randint(1, 50)
        out += codec.feed(data[i : i + n])
        i += n
    return out


# --------------------------------------------------------------------------- Feather M0

SPEC_IMU = b'{"s_id": "bno055a", "time": 16572, "cal": 255, "acc": [0.1, -0.2, 9.81], "gyr": [0, 0, 1], "euler": [1.5, -2.0, 271.25], "mag": [20, -3, 40]}\r\n'


def test_feather_spec_lines() -> None:
    codec = FeatherCodec()
    out = codec.feed(
        SPEC_IMU
        + b'{"s_id": "bno055b", "temp": 24}\n{"s_id": "laser1d", "range": 412, "status": 0, "peak": 3.1, "amb": 0.2}\n',
        t_host=5.0,
    )
    assert out == [
        ImuSample(16572, 255, (0.1, -0.2, 9.81), (0.0, 0.0, 1.0), (1.5, -2.0, 271.25), (20.0, -3.0, 40.0), 5.0),
        ImuTemperature(24.0, 5.0),
        LaserRange(412.0, 0, 3.1, 0.2, 5.0),
    ]
    assert codec.stats.accepted == 3 and codec.stats.rejected == 0


def test_feather_every_key_but_sid_is_optional() -> None:
    out = FeatherCodec().feed(b'{"s_id": "bno055a"}\n{"s_id": "bno055a", "euler": [0, 0, 90]}\n{"s_id": "laser1d"}\n')
    assert out == [
        ImuSample(None, None, None, None, None, None),
        ImuSample(None, None, None, None, (0.0, 0.0, 90.0), None),
        LaserRange(None, None, None, None),
    ]


@pytest.mark.parametrize(
    ("line", "reason"),
    [
        (b'{"s_id": "bno055a", "acc": [1, 2]}', "type"),
        (b'{"s_id": "bno055a", "acc": [1, "2", 3]}', "type"),
        (b'{"s_id": "bno055a", "time": "16572"}', "type"),
        (b'{"s_id": "bno055a", "time": true}', "type"),
        (b'{"s_id": "bno055a", "time": 1.5}', "type"),
        (b'{"s_id": "laser1d", "range": NaN}', "json"),
        (b'{"s_id": "laser1d", "range": Infinity}', "json"),
        (b'{"s_id": "laser1d", "range": 1e999}', "type"),
        (b'{"s_id": "bno055b", "temp": 24', "json"),
        (b'{"temp": 24}', "s_id"),
        (b'{"s_id": "gps"}', "s_id"),
        (b"[1, 2, 3]", "not_object"),
        (b"\xff\xfe{}", "json"),
        (b"\x00\x00\x00", "json"),
    ],
)
def test_feather_rejects(line: bytes, reason: str) -> None:
    codec = FeatherCodec()
    assert codec.feed(line + b"\n" + b'{"s_id": "bno055b", "temp": 21}\n') == [ImuTemperature(21.0)]
    assert codec.stats.reasons == {reason: 1}
    assert codec.stats.last_rejects[-1].data == line


def test_feather_round_trip_and_chunks() -> None:
    msgs = (
        [ImuSample(i, 255, (0.01 * i, 0.0, 9.8), (0.0, 0.1, 0.0), (0.0, 0.0, float(i % 360)), None) for i in range(50)]
        + [LaserRange(400.0 + i, 0, 2.5, 0.1) for i in range(10)]
        + [ImuTemperature(24.0)]
    )
    data = b"".join(encode_feather(m) for m in msgs)
    assert _feed_chunks(FeatherCodec(), data) == msgs


def test_laser_rules() -> None:
    assert smooth_range(None, 412) == 412
    assert smooth_range(400, 500) == 420  # (4*400 + 500)/5
    assert speed_factor(0) == 1.0
    assert speed_factor(350) == 1.0
    assert speed_factor(550) == pytest.approx(0.5)
    assert speed_factor(750) == 0.0
    assert speed_factor(2000) == 0.0
    assert speed_factor(float("nan")) == 0.0
    assert laser_speed_factor(550, 3.1) == pytest.approx(0.5)
    assert laser_speed_factor(300, 0.9) == 0.0  # peak < 1: nobody there
    assert laser_speed_factor(None, 3.0) == 0.0
    f = LaserFilter()
    assert f.update(LaserRange(350.0, 0, 3.0, 0.1)) == 1.0
    assert f.update(LaserRange(850.0, 0, 3.0, 0.1)) == pytest.approx(speed_factor(450.0))
    assert f.smoothed_mm == 450.0


# --------------------------------------------------------------------------- touch strips


def test_touch_moving_average_and_both_hands() -> None:
    codec = TouchCodec()
    lines = [(1, 2500, 2500), (2, 2500, 2500), (3, 2500, 2500), (4, 2500, 1500), (5, 2500, 1000), (6, 2500, 3000)]
    out = codec.feed(b"".join(encode_touch(TouchReading(*x)) for x in lines))
    states = [m for m in out if isinstance(m, TouchState)]
    readings = [m for m in out if isinstance(m, TouchReading)]
    assert readings[0] == TouchReading(1, 2500, 2500)
    # Not yet 4 readings: released; then the average of the last 4.
    assert [s.both for s in states] == [False, False, False, True, False, False]
    assert states[3].left_avg == 2250.0 and states[3].left_on
    assert states[4].left_avg == 1875.0 and not states[4].left_on and states[4].right_on
    assert states[5].left_avg == (2500 + 1500 + 1000 + 3000) / 4


def test_touch_rejects_and_recovers() -> None:
    codec = TouchCodec(states=False)
    data = b"$Touch:1,R:2,L:3\r\ngarbage\r\n$Touch:x,R:2,L:3\r\n\x00\x00$Touch:4,R:5,L:6\r\n" + b"9" * 100 + b"\r\n"
    assert _feed_chunks(codec, data) == [TouchReading(1, 2, 3), TouchReading(4, 5, 6)]
    assert codec.stats.reasons == {"malformed": 2, "garbage": 1, "too_long": 1}


# --------------------------------------------------------------------------- motor controller


def test_motor_reports_both_firmwares() -> None:
    codec = MotorCodec()
    out = codec.feed(
        b'{"s_id": "hover", "time": 123, "Rm": 0, "Lm": 0, "volt": 3600, "temp": 250}\r\n'
        b"HS:5000,Rm:400,Lm:380,V:3512,T:312,S:1\r\n"
    )
    assert out == [
        MotorReport(123, 0, 0, 36.0, 25.0, None, "json"),
        MotorReport(5000, 400, 380, 35.12, 31.2, 1, "hs"),
    ]
    for report in out:
        firmware = report.source
        assert MotorCodec().feed(encode_motor_report(report, firmware=firmware)) == [report]


@pytest.mark.parametrize(
    "line",
    [
        b'{"s_id": "hover", "Rm": "x"}',
        b'{"s_id": "hover", "volt": NaN}',
        b'{"s_id": "bno055a"}',
        b"HS:1,Rm:2,Lm:3,V:4,T:5",
        b"HS:1,Rm:2,Lm:3,V:4,T:5,S:x",
        b"\x00\x01\x02",
    ],
)
def test_motor_rejects(line: bytes) -> None:
    codec = MotorCodec()
    assert codec.feed(line + b"\r\nHS:1,Rm:2,Lm:3,V:3600,T:250,S:0\r\n") == [MotorReport(1, 2, 3, 36.0, 25.0, 0, "hs")]
    assert codec.stats.rejected == 1


def test_wheel_commands() -> None:
    assert encode_wheel_command(300, -200) == b"300,-200\r\n"
    assert encode_wheel_command(1500, -2000.4) == b"1000,-1000\r\n"
    assert encode_wheel_command(float("nan"), 12.6) == b"0,13\r\n"
    assert clamp_wheel(-999.5) == -1000
    codec = WheelCommandCodec()
    out = codec.feed(b"300,-200\r\n1200,-5\r\nfoo\r\n0,0\r\n1,2,3\r\n")
    assert out == [WheelCommand(300, -200), WheelCommand(1000, -5), WheelCommand(0, 0)]
    assert codec.stats.rejected == 2


def test_command_keeper_keep_alive_rule() -> None:
    k = CommandKeeper()
    assert k.due(0.0) == WheelCommand(0, 0)  # nothing commanded yet
    k.set(300, 310, now=10.0)
    assert k.due(10.05) == WheelCommand(300, 310)
    assert k.due(10.99) == WheelCommand(300, 310)
    assert k.due(11.0) == WheelCommand(0, 0)  # 1 s old: keep-alive stop
    k.set(-100, 100, now=11.5)
    assert k.due(11.6) == WheelCommand(-100, 100)


def test_controller_watchdog() -> None:
    w = ControllerWatchdog()
    assert w.wheels(0.0) == (0, 0)
    w.command(WheelCommand(500, 500), 1.0)
    assert w.wheels(1.9) == (500, 500)
    assert w.wheels(2.0) == (0, 0)
    assert w.trips == 1
    assert w.wheels(3.0) == (0, 0) and w.trips == 1


# --------------------------------------------------------------------------- CoLa-A (TiM571)

# A telegram in the TiM571's layout with hand-set fields (values shortened to 5 beams).
TELEGRAM = (
    b"\x02sSN LMDscandata 1 1 B96655 0 0 CA01 CA04 6A3F0F10 6A3F48D8 0 0 7 0 0 5DC 36 0 "
    b"1 DIST1 3F800000 00000000 FFF92230 D05 5 1F4 3E8 0 FFFF 1A2B "
    b"1 RSSI1 3F800000 00000000 FFF92230 D05 5 C8 FF 0 10 80 "
    b"0 1 B front lidar 1 6 a  b c 1 7EA C D 4 5 6 7 0\x03"
)


def test_decode_full_telegram() -> None:
    (scan,) = ColaCodec().feed(TELEGRAM)
    assert isinstance(scan, LidarScan)
    assert (scan.command, scan.version, scan.device_number, scan.serial_number) == ("sSN", 1, 1, 0xB96655)
    assert scan.status == (0, 0)
    assert (scan.telegram_counter, scan.scan_counter) == (0xCA01, 0xCA04)
    assert (scan.time_since_start_us, scan.transmission_time_us) == (0x6A3F0F10, 0x6A3F48D8)
    assert (scan.inputs, scan.outputs, scan.reserved) == ((0, 0), (7, 0), 0)
    assert scan.scan_frequency == 1500 and scan.scan_frequency_hz == 15.0
    assert scan.measurement_frequency == 0x36
    assert scan.encoders == ()
    (dist,) = scan.channels16
    assert dist.name == "DIST1" and dist.scale == 1.0 and dist.offset == 0.0
    assert dist.start_angle == -450000 and dist.start_angle_deg == -45.0
    assert dist.step == 3333 and dist.step_deg == pytest.approx(0.3333)
    assert dist.values == (500, 1000, 0, 65535, 0x1A2B)
    (rssi,) = scan.channels8
    assert rssi.name == "RSSI1" and rssi.values == (200, 255, 0, 16, 128)
    assert scan.position is None
    assert scan.name == "front lidar"  # length 0xB, with a space
    assert scan.comment == "a  b c"  # two spaces in a row survive
    assert scan.timestamp == (2026, 12, 13, 4, 5, 6, 7)
    assert scan.event is None
    assert scan.ranges_m()[:2] == [0.5, 1.0]
    assert scan.angles_deg()[:2] == [-45.0, -45.0 + 0.3333]
    # Encoding gives the same bytes back.
    assert encode_scan(scan) == TELEGRAM


def test_tim571_scan_811_points_round_trip_any_segmentation() -> None:
    rng = random.Random(571)
    scans = [
        make_scan(
            [rng.randint(0, 65535) for _ in range(811)],
            [rng.randint(0, 255) for _ in range(811)],
            telegram_counter=i,
            scan_counter=i,
            time_since_start_us=66667 * i,
            name="TiM571 front" if i % 2 else None,
            comment=None if i % 3 else "",
        )
        for i in range(6)
    ]
    assert all(len(s.channels16[0].values) == 811 for s in scans)
    assert scans[0].channels16[0].step == 0xD05 and scans[0].scan_frequency == 0x5DC
    data = b"".join(encode_scan(s) for s in scans)
    for size in (1, 7, 4096, len(data)):
        codec = ColaCodec()
        out = [m for i in range(0, len(data), size) for m in codec.feed(data[i : i + size])]
        assert out == scans, size
        assert codec.stats.rejected == 0


def test_scale_factor_and_offset() -> None:
    scan = make_scan([1000, 2000])
    ch = scan.channels16[0]
    doubled = type(ch)(ch.name, 2.0, 0.0, ch.start_angle, ch.step, (2000, 4000))
    raw = encode_scan(dataclasses.replace(scan, channels16=(doubled,)))
    assert b" 40000000 00000000 " in raw
    (decoded,) = ColaCodec().feed(raw)
    assert decoded.ranges_m() == [1.0, 2.0]
    assert struct.pack(">f", decoded.channels16[0].scale).hex() == "40000000"


def test_cola_replies_and_commands() -> None:
    out = ColaCodec().feed(b"\x02sEA LMDscandata 1\x03\x02sFA 2\x03" + POLL_SCAN + SUBSCRIBE)
    assert out == [
        ColaReply("sEA", "LMDscandata", ("1",)),
        ColaReply("sFA", "2", ()),
        ColaReply("sRN", "LMDscandata", ()),
        ColaReply("sEN", "LMDscandata", ("1",)),
    ]


def test_cola_fuzz_keeps_every_telegram() -> None:
    rng = random.Random(99)
    scans = [make_scan([rng.randint(0, 30000) for _ in range(811)], None, scan_counter=i) for i in range(20)]
    stream = bytearray()
    for s in scans:
        t = encode_scan(s)
        kind = rng.choice(["none", "random", "nul", "truncated", "bad", "huge"])
        if kind == "random":
            stream += bytes(rng.randrange(256) for _ in range(rng.randint(1, 200)))
        elif kind == "nul":
            stream += b"\x00" * 10
        elif kind == "truncated":
            stream += t[: rng.randint(1, len(t) - 1)]
        elif kind == "bad":
            stream += t.replace(b" D05 ", b" XYZ ")
        elif kind == "huge":
            stream += b"\x02" + b"A" * 70000
        stream += t
    codec = ColaCodec()
    out = _feed_chunks(codec, bytes(stream), seed=3)
    assert [m for m in out if isinstance(m, LidarScan)] == scans
    assert codec.stats.rejected > 0


@pytest.mark.parametrize(
    "payload",
    [
        b"sSN LMDscandata 1 1",  # ends early
        b"sSN LMDscandata 1 1 B96655 0 0 CA01 CA04 6A3F0F10 6A3F48D8 0 0 7 0 0 5DC 36 0 1 DIST1 3F80 00000000 FFF92230 D05 1 1F4 0",
        b"sSN LMDscandata 1 1 B96655 0 0 CA01 CA04 6A3F0F10 6A3F48D8 0 0 7 0 0 5DC 36 0 0 1 RSSI1 3F800000 00000000 0 D05 1 1FF 0",
        b"sSN LMDscandata 1 1 B96655 0 0 CA01 CA04 6A3F0F10 6A3F48D8 0 0 7 0 0 5DC 36 0 0 0 0 1 20 short 0",
        b"sSN LMDscandata 1 1 B96655 0 0 CA01 CA04 6A3F0F10 6A3F48D8 0 0 7 0 0 5DC 36 0 0 0 0 0 0 0 0 9",
        b"sSN LMDscandata  1",
        b"sSN LMDscandata -1 1",
    ],
)
def test_cola_malformed_scans_raise_decode_error(payload: bytes) -> None:
    with pytest.raises(DecodeError):
        decode_telegram(payload)
    codec = ColaCodec()
    assert codec.feed(b"\x02" + payload + b"\x03") == []
    assert codec.stats.rejected == 1


# --------------------------------------------------------------------------- UBX


def test_ubx_setup_messages() -> None:
    # Byte-exact frames (header, class/id, length, payload, Fletcher checksum).
    assert cfg_rate(5.0).hex() == "b56206080600c80001000100de6a"
    assert cfg_sbas().hex() == "b5620616080001030300000000002bb9"
    assert setup_messages() == [cfg_rate(5.0), cfg_sbas()]
    assert setup_messages(rate_hz=None, sbas=None) == []
    with pytest.raises(ValueError, match="rate_hz"):
        cfg_rate(50)
    # The NMEA codec finds them (and acks) inside a sentence stream.
    ack = _ubx(0x05, 0x01, b"\x06\x08")
    assert ack.hex() == "b562050102000608163f"  # as pyubx2 serialises ACK-ACK for CFG-RATE
    out = NmeaCodec(fixes=False).feed(b"$GPTXT,01,01,02,ANTSTATUS=OK*3B\r\n" + ack + cfg_rate(5.0))
    frames = [m for m in out if isinstance(m, UbxFrame)]
    assert [ack_of(f) for f in frames] == [(True, 6, 8), None]
    assert frames[1].payload == bytes.fromhex("c80001000100")


def _ubx(cls: int, mid: int, payload: bytes) -> bytes:
    body = bytes((cls, mid, len(payload), 0)) + payload
    a = b = 0
    for x in body:
        a = (a + x) & 0xFF
        b = (b + a) & 0xFF
    return b"\xb5\x62" + body + bytes((a, b))


def test_to_dict_is_json() -> None:
    (scan,) = ColaCodec().feed(TELEGRAM)
    d = scan.to_dict()
    assert d["type"] == "lidar_scan" and d["channels16"][0]["values"][:2] == [500, 1000]
    json.dumps(d, allow_nan=False)
    frame = UbxFrame(5, 1, b"\x06\x08", 1.0)
    assert frame.to_dict() == {"type": "ubx", "msg_class": 5, "msg_id": 1, "payload": "0608", "t_host": 1.0}


# --------------------------------------------------------------------------- fuzz of the line codecs


def _line_garbage(rng: random.Random, valid: bytes, kinds: tuple[str, ...]) -> bytes:
    kind = rng.choice(kinds)
    if kind == "random":
        return bytes(rng.randrange(256) for _ in range(rng.randint(1, 80))) + b"\n"
    if kind == "nul":
        return b"\x00" * rng.randint(1, 30) + b"\r\n"
    if kind == "truncated":
        # Cut in the first half: these protocols have no checksum, so a line cut after its last
        # separator can still be well-formed (``L:197`` for ``L:1979``) and cannot be told apart.
        return valid.rstrip()[: rng.randint(1, len(valid.rstrip()) // 2)] + b"\n"
    if kind == "dollars":
        return b"$$\r\n"
    if kind == "huge":
        return b"x" * rng.randint(2000, 20000) + b"\n"
    if kind == "glued":  # junk that lost its line end, glued to the next (valid) line
        return bytes(rng.choice(b"abc,:;0123") for _ in range(rng.randint(1, 30)))
    body = valid.rstrip()
    i = rng.randint(1, len(body) - 1)
    return body[:i] + b"\xff\xfe\x00" + body[i:] + b"\r\n"


GARBAGE = ("random", "nul", "truncated", "dollars", "huge", "glued", "binary")
# Wheel commands have no start marker: a line that lost its end merges with the next one and is
# rejected (the host repeats commands at 10 Hz); every other kind of garbage applies.
COMMAND_GARBAGE = tuple(k for k in GARBAGE if k != "glued")

LINE_CODECS = {
    "feather": (
        FeatherCodec,
        [encode_feather(ImuSample(i, 255, (0.0, 0.1, 9.8), None, (0.0, 0.0, float(i)), None)) for i in range(300)],
    ),
    "touch": (
        lambda: TouchCodec(states=False),
        [encode_touch(TouchReading(i, 2000 + i, 1900 + i)) for i in range(300)],
    ),
    "motor": (
        MotorCodec,
        [
            encode_motor_report(
                MotorReport(i, i % 1000, (2 * i) % 1000, 36.0, 25.0, 0, "hs"), firmware="hs" if i % 2 else "json"
            )
            for i in range(300)
        ],
    ),
    "wheel_command": (WheelCommandCodec, [encode_wheel_command(i - 150, 150 - i) for i in range(300)]),
}


@pytest.mark.parametrize("name", sorted(LINE_CODECS))
def test_line_codec_fuzz(name: str) -> None:
    make, valid = LINE_CODECS[name]
    reference = make().feed(b"".join(valid))
    assert len(reference) == len(valid)
    rng = random.Random(sum(name.encode()))
    stream = bytearray()
    pieces = 0
    for line in valid:
        if rng.random() < 0.5:
            stream += _line_garbage(rng, line, COMMAND_GARBAGE if name == "wheel_command" else GARBAGE)
            pieces += 1
        stream += line
    codec = make()
    out = _feed_chunks(codec, bytes(stream), seed=11)
    assert out == reference
    assert codec.stats.accepted == len(valid)
    assert codec.stats.rejected >= pieces * 0.9

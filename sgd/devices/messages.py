"""The decoded messages of the robot's devices (SPEC §9.1).

Every message is a frozen dataclass. :meth:`to_dict` gives a JSON-able dict (the
log stores it): times become ISO 8601 strings, tuples lists, ``None`` stays
``null``; the dict carries the message's ``type`` name.

Units follow the devices unless a field name says otherwise; where the codec
converts, the field name carries the unit (``speed_mps``, ``volt_v``). ``t_host``
is the host's receive time (seconds since the Unix epoch, as given to the
codec's ``feed``), ``None`` when the caller gave none.
"""

from __future__ import annotations

import datetime as dt
import math
from dataclasses import dataclass, fields
from typing import Any, ClassVar

__all__ = [
    "ColaReply",
    "DeviceEvent",
    "GbsData",
    "GgaData",
    "GllData",
    "GpsFix",
    "GsaData",
    "GstData",
    "GsvData",
    "GsvSatellite",
    "ImuSample",
    "ImuTemperature",
    "LaserRange",
    "LidarChannel",
    "LidarScan",
    "Message",
    "MotorReport",
    "NmeaSentence",
    "RmcData",
    "TouchReading",
    "TouchState",
    "TxtData",
    "UbxFrame",
    "VtgData",
    "WheelCommand",
    "ZdaData",
]


def _jsonable(value: Any) -> Any:
    if isinstance(value, dt.datetime | dt.date | dt.time):
        return value.isoformat()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, tuple | list):
        return [_jsonable(v) for v in value]
    if isinstance(value, bytes):
        return value.hex()
    if isinstance(value, Message):
        return value.to_dict()
    return value


class Message:
    """Base of all messages: :meth:`to_dict` for the log."""

    __slots__ = ()
    #: Short type name written as ``type`` by :meth:`to_dict`.
    kind: ClassVar[str] = "message"

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able dict of the fields, plus ``"type": kind``."""
        out: dict[str, Any] = {"type": self.kind}
        for f in fields(self):  # type: ignore[arg-type]
            out[f.name] = _jsonable(getattr(self, f.name))
        return out


# --------------------------------------------------------------------------- GPS (NMEA 0183)


@dataclass(frozen=True, slots=True)
class NmeaSentence(Message):
    """A checksum-valid sentence of a type without its own class (e.g. GSV from an unknown talker).

    ``talker`` is the two-letter talker (``GP``, ``GN``, …; ``P`` plus the maker for
    proprietary sentences), ``sentence_type`` the three letters, ``fields`` the raw
    comma-separated fields after the address.
    """

    kind: ClassVar[str] = "nmea"
    talker: str
    sentence_type: str
    fields: tuple[str, ...]
    t_host: float | None = None


@dataclass(frozen=True, slots=True)
class GgaData(Message):
    """GGA — fix data. Latitude/longitude in signed degrees (S and W negative)."""

    kind: ClassVar[str] = "gga"
    talker: str
    time: dt.time | None
    lat: float | None
    lon: float | None
    quality: int | None
    satellites: int | None
    hdop: float | None
    alt_msl: float | None
    geoid_sep: float | None
    dgps_age: float | None = None
    dgps_station: str | None = None
    t_host: float | None = None


@dataclass(frozen=True, slots=True)
class RmcData(Message):
    """RMC — recommended minimum data: time, date, status (``A`` valid, ``V`` not), position, speed."""

    kind: ClassVar[str] = "rmc"
    talker: str
    time: dt.time | None
    date: dt.date | None
    status: str
    lat: float | None
    lon: float | None
    speed_mps: float | None
    track_deg: float | None
    magvar_deg: float | None
    mode: str | None = None
    nav_status: str | None = None
    t_host: float | None = None


@dataclass(frozen=True, slots=True)
class GllData(Message):
    """GLL — position and time (tolerated; gpsd uses it too)."""

    kind: ClassVar[str] = "gll"
    talker: str
    lat: float | None
    lon: float | None
    time: dt.time | None
    status: str
    mode: str | None = None
    t_host: float | None = None


@dataclass(frozen=True, slots=True)
class GsaData(Message):
    """GSA — DOP and satellites used. ``fix_type`` 1 no fix, 2 = 2-D, 3 = 3-D; ``system_id`` (NMEA 4.1)."""

    kind: ClassVar[str] = "gsa"
    talker: str
    selection: str
    fix_type: int | None
    prns: tuple[int, ...]
    pdop: float | None
    hdop: float | None
    vdop: float | None
    system_id: int | None = None
    t_host: float | None = None


@dataclass(frozen=True, slots=True)
class GsvSatellite(Message):
    """One satellite of a GSV sentence (elevation and azimuth in degrees, SNR in dBHz)."""

    kind: ClassVar[str] = "gsv_satellite"
    prn: int
    elevation: int | None
    azimuth: int | None
    snr: int | None


@dataclass(frozen=True, slots=True)
class GsvData(Message):
    """GSV — satellites in view, one part of ``msg_count``."""

    kind: ClassVar[str] = "gsv"
    talker: str
    msg_count: int
    msg_num: int
    in_view: int | None
    satellites: tuple[GsvSatellite, ...]
    signal_id: int | None = None
    t_host: float | None = None


@dataclass(frozen=True, slots=True)
class VtgData(Message):
    """VTG — course and speed over ground."""

    kind: ClassVar[str] = "vtg"
    talker: str
    track_true_deg: float | None
    track_mag_deg: float | None
    speed_knots: float | None
    speed_kmh: float | None
    mode: str | None = None
    t_host: float | None = None


@dataclass(frozen=True, slots=True)
class GstData(Message):
    """GST — pseudorange error statistics (standard deviations in metres)."""

    kind: ClassVar[str] = "gst"
    talker: str
    time: dt.time | None
    rms: float | None
    major: float | None
    minor: float | None
    orientation_deg: float | None
    lat_err: float | None
    lon_err: float | None
    alt_err: float | None
    t_host: float | None = None


@dataclass(frozen=True, slots=True)
class GbsData(Message):
    """GBS — satellite fault detection (expected errors in metres)."""

    kind: ClassVar[str] = "gbs"
    talker: str
    time: dt.time | None
    err_lat: float | None
    err_lon: float | None
    err_alt: float | None
    t_host: float | None = None


@dataclass(frozen=True, slots=True)
class ZdaData(Message):
    """ZDA — UTC time and date."""

    kind: ClassVar[str] = "zda"
    talker: str
    time: dt.time | None
    date: dt.date | None
    tz_hours: int | None
    tz_minutes: int | None
    t_host: float | None = None


@dataclass(frozen=True, slots=True)
class TxtData(Message):
    """TXT — a text message (u-blox: firmware version, antenna status)."""

    kind: ClassVar[str] = "txt"
    talker: str
    total: int | None
    number: int | None
    msg_type: int | None
    text: str
    t_host: float | None = None


@dataclass(frozen=True, slots=True)
class UbxFrame(Message):
    """A checksum-valid u-blox UBX frame found in the GPS stream (e.g. the ACK of a setup message)."""

    kind: ClassVar[str] = "ubx"
    msg_class: int
    msg_id: int
    payload: bytes
    t_host: float | None = None


@dataclass(frozen=True, slots=True)
class GpsFix(Message):
    """A fix merged from one reporting cycle of sentences, like gpsd's TPV report.

    ``mode`` 0 unknown, 1 no fix, 2 = 2-D, 3 = 3-D; ``status`` the GGA fix quality /
    FAA mode as gpsd's status (0 unknown, 1 GPS, 2 DGPS, …); altitude is above mean
    sea level; speed in m/s, track in degrees from true north.
    """

    kind: ClassVar[str] = "fix"
    time: dt.datetime | None
    mode: int
    lat: float | None
    lon: float | None
    alt_msl: float | None
    speed_mps: float | None
    track_deg: float | None
    status: int | None
    hdop: float | None
    satellites_used: int | None
    t_host: float | None = None


# --------------------------------------------------------------------------- Feather M0


@dataclass(frozen=True, slots=True)
class ImuSample(Message):
    """``bno055a`` — one BNO055 sample: time in ms since boot, ``cal`` the calibration byte.

    ``acc`` m/s², ``gyr`` as the firmware sends it, ``euler`` (roll, pitch, heading)
    in degrees, heading clockwise from north, ``mag`` µT. Each is ``None`` when absent.
    """

    kind: ClassVar[str] = "imu"
    time_ms: int | None
    cal: int | None
    acc: tuple[float, float, float] | None
    gyr: tuple[float, float, float] | None
    euler: tuple[float, float, float] | None
    mag: tuple[float, float, float] | None
    t_host: float | None = None


@dataclass(frozen=True, slots=True)
class ImuTemperature(Message):
    """``bno055b`` — the IMU's temperature in °C."""

    kind: ClassVar[str] = "imu_temperature"
    temp_c: float | None
    t_host: float | None = None


@dataclass(frozen=True, slots=True)
class LaserRange(Message):
    """``laser1d`` — the VL53L1X distance to the user: range in mm, status, peak and ambient rate."""

    kind: ClassVar[str] = "laser"
    range_mm: float | None
    status: int | None
    peak: float | None
    amb: float | None
    t_host: float | None = None


# --------------------------------------------------------------------------- touch strips


@dataclass(frozen=True, slots=True)
class TouchReading(Message):
    """One ``$Touch:`` line: device time in ms and the raw capacitance of both strips."""

    kind: ClassVar[str] = "touch"
    time_ms: int
    right: int
    left: int
    t_host: float | None = None


@dataclass(frozen=True, slots=True)
class TouchState(Message):
    """Hands on the strips: moving averages of the last readings and the decision (> threshold)."""

    kind: ClassVar[str] = "touch_state"
    right_avg: float
    left_avg: float
    right_on: bool
    left_on: bool
    both: bool
    t_host: float | None = None


# --------------------------------------------------------------------------- motor controller


@dataclass(frozen=True, slots=True)
class MotorReport(Message):
    """A motor controller report (``hover`` JSON or the older ``HS:`` line).

    ``right``/``left`` wheel values 0…1000, ``volt_v`` battery volts, ``temp_c``
    board temperature, ``state`` (``HS:`` only), ``source`` ``"json"`` or ``"hs"``.
    """

    kind: ClassVar[str] = "motor"
    time_ms: int | None
    right: int | None
    left: int | None
    volt_v: float | None
    temp_c: float | None
    state: int | None
    source: str
    t_host: float | None = None


@dataclass(frozen=True, slots=True)
class WheelCommand(Message):
    """A wheel command in controller units (``|value| <= 1000``), sent as ``"<right>,<left>\\r\\n"``."""

    kind: ClassVar[str] = "wheel_command"
    right: int
    left: int
    t_host: float | None = None


# --------------------------------------------------------------------------- SICK TiM571 (CoLa-A)


@dataclass(frozen=True, slots=True)
class LidarChannel(Message):
    """One output channel of a scan (``DIST1`` 16-bit, ``RSSI1`` 8-bit, …).

    ``scale``/``offset`` are the telegram's IEEE-754 values, ``start_angle`` and
    ``step`` in 1/10000 degree as sent, ``values`` the raw integers (distance in mm
    times ``scale``).
    """

    kind: ClassVar[str] = "lidar_channel"
    name: str
    scale: float
    offset: float
    start_angle: int
    step: int
    values: tuple[int, ...]

    @property
    def start_angle_deg(self) -> float:
        return self.start_angle / 10000.0

    @property
    def step_deg(self) -> float:
        return self.step / 10000.0


@dataclass(frozen=True, slots=True)
class LidarScan(Message):
    """A full ``LMDscandata`` telegram (``sSN`` stream or ``sRA`` poll answer).

    Counters and times as sent (``time_since_start_us``, ``transmission_time_us``
    in µs); ``scan_frequency`` and ``measurement_frequency`` as sent (1/100 Hz and
    100 Hz units: 5DC = 1500 = 15 Hz); ``encoders`` (position, speed) pairs;
    ``position`` the 7 values after the position flag when present, ``name`` and
    ``comment`` the strings when present, ``timestamp`` (year, month, day, hour,
    minute, second, µs) when present. :meth:`ranges_m` gives the distances.
    """

    kind: ClassVar[str] = "lidar_scan"
    command: str
    version: int
    device_number: int
    serial_number: int
    status: tuple[int, int]
    telegram_counter: int
    scan_counter: int
    time_since_start_us: int
    transmission_time_us: int
    inputs: tuple[int, int]
    outputs: tuple[int, int]
    reserved: int
    scan_frequency: int
    measurement_frequency: int
    encoders: tuple[tuple[int, int], ...]
    channels16: tuple[LidarChannel, ...]
    channels8: tuple[LidarChannel, ...]
    position: tuple[str, ...] | None = None
    name: str | None = None
    comment: str | None = None
    timestamp: tuple[int, int, int, int, int, int, int] | None = None
    event: tuple[str, ...] | None = None
    t_host: float | None = None

    @property
    def scan_frequency_hz(self) -> float:
        return self.scan_frequency / 100.0

    def channel(self, name: str) -> LidarChannel | None:
        """The channel called ``name`` (``"DIST1"``, ``"RSSI1"``), or ``None``."""
        for ch in (*self.channels16, *self.channels8):
            if ch.name == name:
                return ch
        return None

    def ranges_m(self, channel: str = "DIST1") -> list[float]:
        """Distances in metres of a distance channel: (value / scale + offset) / 1000."""
        ch = self.channel(channel)
        if ch is None:
            return []
        scale = ch.scale or 1.0
        return [(v / scale + ch.offset) / 1000.0 for v in ch.values]

    def angles_deg(self, channel: str = "DIST1") -> list[float]:
        """The beam angles in degrees in the device frame."""
        ch = self.channel(channel)
        if ch is None:
            return []
        return [(ch.start_angle + i * ch.step) / 10000.0 for i in range(len(ch.values))]


@dataclass(frozen=True, slots=True)
class ColaReply(Message):
    """Any other CoLa-A telegram (``sEA LMDscandata 1``, ``sFA``, …), split into tokens."""

    kind: ClassVar[str] = "cola"
    command: str
    name: str
    args: tuple[str, ...]
    t_host: float | None = None


# --------------------------------------------------------------------------- transports


@dataclass(frozen=True, slots=True)
class DeviceEvent(Message):
    """Something happened to a device link: ``connected``, ``lost``, ``reconnecting``, ``closed``.

    ``detail`` says why (the OS error, "EOF", …). A lost device is an event, never a crash.
    """

    kind: ClassVar[str] = "device_event"
    device: str
    event: str
    detail: str = ""
    t_host: float | None = None

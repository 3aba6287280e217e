"""Plausibility of every input before anything uses it (SPEC §9: a failure ends in a stop).

Each decoded message is checked against what its device can physically report — finite
numbers in the device's range, its own clock or counter advancing, no error flag — before
the localisation, the safety layers or the battery monitor see it. What fails is dropped
(for those it is *missing*, hence stale) and the part is *faulty*: :class:`InputChecker`
then says *stop* (safety level 4) until the part has given plausible data for ``recover``
seconds. A part is one of the inputs a device carries:

========  =====================  ==========================================================
part      message                checks
========  =====================  ==========================================================
gps       :class:`GpsFix`        a fix (mode ≥ 2) has finite lat/lon on the Earth, HDOP and
                                 speed finite and in range; its time advances; it does not
                                 jump farther than ``gps_jump`` + ``gps_speed``·Δt
imu       :class:`ImuSample`     finite; accelerations within the BNO055's ±4 g (+ margin),
                                 rates within ±2000 °/s, heading 0…360°, roll/pitch ±180°;
                                 the heading changes no faster than 2000 °/s; its time advances;
                                 the calibration byte's system field is not 0 once it was > 0
laser     :class:`LaserRange`    finite range 0…8190 mm and peak ≥ 0; range status 0 (1 and
                                 2 are the sensor's "sigma"/"signal" fails: nobody there, the
                                 layer's own business); 4 and above are device errors; a valid
                                 reading repeated bit for bit for ``laser_repeat`` s is a frozen
                                 sensor (its millimetres and peak signal carry noise; it has no
                                 clock of its own to check)
touch     :class:`TouchReading`  finite readings 0…65535; its time advances
odometry  :class:`MotorReport`   wheel values finite 0…1000; its time advances
battery   :class:`MotorReport`   volts finite within ``volt_range``; missing for ``battery_missing`` s
                                 (a report without a voltage) is a fault
motor     :class:`MotorReport`   the older firmware's state is 0; temperature finite −20…100 °C;
                                 no report for ``motor_missing`` s (after the first) is a fault:
                                 the drive cannot know what the wheels do
lidar     :class:`LidarScan`     status bytes (0, 0); the scan counter advances by one (a
                                 repeated telegram is a frozen device, more than ``lidar_gap``
                                 missing ones a broken link); scale finite > 0; at least
                                 ``min_echoes`` beams with an echo in 0.05…25 m — fewer is a
                                 *blind* scan (all 0, all 65535, all below the minimum range),
                                 never a clear way
any       ``t_host``             not stamped more than a second in the future (a host clock that
                                 jumped, :mod:`sgd.drive.clock`)
========  =====================  ==========================================================

A blind lidar and an empty field look alike in one scan (a TiM571 reports 0 for "no echo
within 25 m", and the park's open lawns give none). A scan is blind when the echoes vanish at
once — from ``blind_drop`` or more in the scan before to fewer than ``min_echoes`` — and it
stays blind until echoes come back; driving into open space they thin out scan by scan. A
scanner that degrades slowly to nothing is not caught by this rule.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from sgd.devices.messages import GpsFix, ImuSample, LaserRange, LidarScan, Message, MotorReport, TouchReading
from sgd.drive.lidarvalues import channel_values
from sgd.drive.safety import Verdict
from sgd.errors import ParameterError
from sgd.geo import geodesic_distance_m

__all__ = ["PARTS", "InputChecker", "PlausibilityConfig"]

#: The parts an input can fail in (``clock``: the host's time source).
PARTS = ("gps", "imu", "laser", "touch", "odometry", "battery", "motor", "lidar", "clock")
LEVEL = 4
NAME = "input plausibility"


@dataclass(frozen=True, slots=True)
class PlausibilityConfig:
    """Limits of the checks (see the module docstring)."""

    recover: float = 1.0  # s of plausible data after which a faulty part counts as good again
    battery_missing: float = 3.0  # s without a plausible voltage (after the first) = a fault
    volt_range: tuple[float, float] = (20.0, 46.0)  # V: a 10-cell pack is 30–42 V; a wide margin
    gps_jump: float = 50.0  # m a fix may jump from the last one (multipath moves a fix by metres)
    gps_speed: float = 5.0  # m/s more per second between fixes
    # one fix time may be repeated for this many of the receiver's own fix periods (the step
    # between its successive fix times), at least gps_repeat_min s: the sentences of one epoch
    # come within a period — at 9600 baud a u-blox 6's default set takes 0.6 s, so at 1 Hz a
    # fixed 0.6 s was at the edge of a false alarm, and at 5 Hz a frozen receiver was noticed
    # only after 0.8 s; now after 0.4 s (its second repeat)
    gps_repeat: float = 1.5
    gps_repeat_min: float = 0.25  # s (the host's scheduling between two sentences of one epoch)
    gps_repeat_unknown: float = 0.6  # s before the receiver's period is known (its first two fixes)
    min_echoes: int = 1  # beams with an echo below which a scan is blind (an open lawn of the park gives 0)
    blind_drop: int = 20  # echoes in the scan before, from which a sudden drop below min_echoes is blind
    lidar_gap: int = 2  # missing telegrams in a row tolerated (counted, not a fault)
    max_accel: float = 4.0 * 9.81 * 1.1  # m/s² per axis: the BNO055's ±4 g, 10 % margin
    max_rate_deg: float = 2000.0 * 1.1  # °/s per axis
    # s a valid user-distance reading may repeat bit for bit: 10 readings at 50 Hz. Millimetres,
    # peak signal and ambient together agree between two readings about one time in a hundred
    # (5 mm of noise: the millimetres alone one time in 18); even at one in ten, 9 agreeing pairs
    # in a row come once in 10⁹ readings (some 6000 hours at 50 Hz). It was 0.5 s: the frozen
    # sensor was noticed 0.3 s later than it can be.
    laser_repeat: float = 0.2
    motor_missing: float = 0.35  # s without a motor report (3 at 10 Hz, as odom_timeout)

    def __post_init__(self) -> None:
        for name in (
            "recover",
            "battery_missing",
            "gps_jump",
            "gps_speed",
            "gps_repeat",
            "gps_repeat_min",
            "gps_repeat_unknown",
            "max_accel",
            "max_rate_deg",
            "laser_repeat",
            "motor_missing",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ParameterError(f"plausibility.{name}: must be > 0, got {value}")
        lo, hi = self.volt_range
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
            raise ParameterError(f"plausibility.volt_range: must be 0 < low < high, got {self.volt_range}")
        if self.min_echoes < 1 or self.lidar_gap < 0:
            raise ParameterError("plausibility: min_echoes must be ≥ 1 and lidar_gap ≥ 0")


def _finite(*values: Any) -> bool:
    try:
        return all(v is not None and math.isfinite(float(v)) for v in values)
    except (TypeError, ValueError):
        return False


class InputChecker:
    """The checks, the faulty parts and the level-4 verdict (see the module docstring)."""

    level = LEVEL
    name = NAME

    def __init__(self, config: PlausibilityConfig | None = None) -> None:
        self.config = config or PlausibilityConfig()
        #: part → (since, reason) of a part that is faulty now
        self.faulty: dict[str, tuple[float, str]] = {}
        #: part → time of the last plausible input (for recovery and missing data)
        self.last_good: dict[str, float] = {}
        #: Every fault seen: (time, part, reason) — the drive logs and announces them.
        self.events: list[tuple[float, str, str]] = []
        self.missing_scans = 0
        self._last: dict[str, Any] = {}
        self._first_bad: dict[str, float] = {}

    # -- bookkeeping --------------------------------------------------------------------------

    def fault(self, part: str, reason: str, now: float) -> None:
        """Mark ``part`` faulty from ``now`` (a check failed, or the drive found it so)."""
        if part not in self.faulty:
            self.events.append((now, part, reason))
        self.faulty[part] = (self.faulty.get(part, (now, reason))[0], reason)
        self._first_bad[part] = now

    def _good(self, part: str, now: float) -> None:
        self.last_good[part] = now
        if part in self.faulty and now - self._first_bad.get(part, now) >= self.config.recover:
            del self.faulty[part]

    def _result(self, part: str, reason: str | None, now: float) -> bool:
        if reason is None:
            self._good(part, now)
            return True
        self.fault(part, reason, now)
        return False

    def ok(self, part: str) -> bool:
        return part not in self.faulty

    # -- the checks -----------------------------------------------------------------------------

    def check(self, msg: Message, now: float, stamp_problem: str | None = None) -> dict[str, bool]:
        """Check ``msg`` received at ``now``; returns part → whether that part of it may be used."""
        parts: tuple[str, ...]
        if isinstance(msg, GpsFix):
            parts = ("gps",)
        elif isinstance(msg, ImuSample):
            parts = ("imu",)
        elif isinstance(msg, LaserRange):
            parts = ("laser",)
        elif isinstance(msg, TouchReading):
            parts = ("touch",)
        elif isinstance(msg, MotorReport):
            parts = ("odometry", "battery", "motor")
            self._last["motor_heard"] = now
        elif isinstance(msg, LidarScan):
            parts = ("lidar",)
        else:
            return {}
        if stamp_problem is not None:
            for p in parts:
                self.fault(p, stamp_problem, now)
            return dict.fromkeys(parts, False)
        if isinstance(msg, GpsFix):
            return {"gps": self._result("gps", self._gps(msg, now), now)}
        if isinstance(msg, ImuSample):
            return {"imu": self._result("imu", self._imu(msg), now)}
        if isinstance(msg, LaserRange):
            return {"laser": self._result("laser", self._laser(msg, now), now)}
        if isinstance(msg, TouchReading):
            return {"touch": self._result("touch", self._touch(msg), now)}
        if isinstance(msg, MotorReport):
            return {
                "odometry": self._result("odometry", self._odometry(msg), now),
                "battery": self._result("battery", self._battery(msg), now)
                if msg.volt_v is not None
                else self.ok("battery"),
                "motor": self._result("motor", self._motor(msg), now),
            }
        assert isinstance(msg, LidarScan)
        return {"lidar": self._result("lidar", self._lidar(msg), now)}

    def _advances(self, key: str, value: Any, what: str) -> str | None:
        """``value`` (a device clock or counter) must be newer than the last one."""
        if value is None:
            return None
        last = self._last.get(key)
        self._last[key] = value
        if last is not None and value <= last:
            return f"{what} did not advance ({last} → {value}): a frozen device"
        return None

    def _gps(self, m: GpsFix, now: float) -> str | None:
        if m.mode < 2:
            return None  # no fix: not a fault of the receiver (stale after gps_timeout)
        if not (_finite(m.lat, m.lon) and abs(float(m.lat or 0)) <= 90 and abs(float(m.lon or 0)) <= 180):
            return f"position ({m.lat}, {m.lon}) is not on the Earth"
        if m.hdop is not None and not (_finite(m.hdop) and 0 <= m.hdop <= 99.99):
            return f"HDOP {m.hdop} is out of range"
        if m.speed_mps is not None and not (_finite(m.speed_mps) and 0 <= m.speed_mps <= 50):
            return f"speed {m.speed_mps} m/s is out of range"
        stamp = m.time.timestamp() if m.time is not None else None
        if stamp is not None:
            # a reporting cycle updates its fix sentence by sentence (same time); a receiver that
            # repeats one fix for longer than a cycle, or whose time goes back, is broken
            last_time = self._last.get("gps_time")
            if last_time is not None and stamp < last_time[0]:
                return f"the fix time went back by {last_time[0] - stamp:.1f} s"
            if last_time is not None and stamp == last_time[0]:
                if now - last_time[1] > self._gps_repeat():
                    return f"the same fix repeated for {now - last_time[1]:.1f} s: a frozen receiver"
            else:
                if last_time is not None:
                    self._last["gps_period"] = stamp - last_time[0]
                self._last["gps_time"] = (stamp, now)
        last = self._last.get("gps_fix")
        if last is not None:
            lat0, lon0, t0 = last
            jump = float(geodesic_distance_m(lat0, lon0, float(m.lat or 0), float(m.lon or 0)))
            dt = max((stamp - t0) if stamp is not None and t0 is not None else 1.0, 0.0)
            if jump > self.config.gps_jump + self.config.gps_speed * dt:
                return f"the fix jumped {jump:.0f} m in {dt:.1f} s"
        self._last["gps_fix"] = (float(m.lat or 0), float(m.lon or 0), stamp)
        return None

    def _gps_repeat(self) -> float:
        """s one fix time may be repeated: ``gps_repeat`` of the receiver's fix periods (see the config)."""
        cfg = self.config
        period = self._last.get("gps_period")
        if period is None:
            return cfg.gps_repeat_unknown
        return max(cfg.gps_repeat * min(float(period), 2.0), cfg.gps_repeat_min)

    def _imu(self, m: ImuSample) -> str | None:
        cfg = self.config
        if m.acc is not None and not (_finite(*m.acc) and max(abs(a) for a in m.acc) <= cfg.max_accel):
            return f"acceleration {m.acc} is out of range"
        if m.gyr is not None and not (_finite(*m.gyr) and max(abs(g) for g in m.gyr) <= cfg.max_rate_deg):
            return f"rate {m.gyr} is out of range"
        if m.euler is not None:
            if not _finite(*m.euler):
                return f"orientation {m.euler} is not a number"
            roll, pitch, heading = m.euler
            if not (abs(roll) <= 180 and abs(pitch) <= 180 and -1e-6 <= heading <= 360.0 + 1e-6):
                return f"orientation {m.euler} is out of range"
        if m.cal is not None:
            system = (int(m.cal) >> 6) & 3
            if system == 0 and self._last.get("imu_cal", 0) > 0:
                return "the fusion lost its calibration (system calibration 0)"
            self._last["imu_cal"] = max(self._last.get("imu_cal", 0), system)
        previous = self._last.get("imu_heading")
        problem = self._advances("imu_time", m.time_ms, "the IMU's time")
        if problem is not None:
            return problem
        if m.euler is not None and m.time_ms is not None:
            if previous is not None:
                h0, t0 = previous
                dt = max((m.time_ms - t0) / 1000.0, 1e-3)
                turn = abs((m.euler[2] - h0 + 180.0) % 360.0 - 180.0)
                if turn > cfg.max_rate_deg * dt + 5.0:
                    self._last["imu_heading"] = (m.euler[2], m.time_ms)
                    return f"the heading jumped {turn:.0f}° in {dt * 1000:.0f} ms"
            self._last["imu_heading"] = (m.euler[2], m.time_ms)
        return None

    def _laser(self, m: LaserRange, now: float) -> str | None:
        if not _finite(m.range_mm) or not 0 <= float(m.range_mm or 0) <= 8190:
            return f"range {m.range_mm} mm is out of range"
        if m.peak is not None and not (_finite(m.peak) and m.peak >= 0):
            return f"peak signal {m.peak} is out of range"
        if m.status is not None and m.status >= 4:
            return f"range status {m.status}: a device error"
        if m.status in (0, None):
            # a valid range carries noise: the same millimetres and peak for a fifth of a second is a
            # sensor (or a Feather) that hung and repeats its last line
            key = (m.range_mm, m.peak, m.amb)
            last = self._last.get("laser_same")
            if last is None or last[0] != key:
                self._last["laser_same"] = (key, now)
            elif now - last[1] > self.config.laser_repeat:
                return f"the same reading ({m.range_mm:.0f} mm) repeated for {now - last[1]:.1f} s: a frozen sensor"
        else:
            self._last.pop("laser_same", None)
        return None

    def _touch(self, m: TouchReading) -> str | None:
        if not (_finite(m.right, m.left) and 0 <= m.right <= 65535 and 0 <= m.left <= 65535):
            return f"readings ({m.right}, {m.left}) are out of range"
        return self._advances("touch_time", m.time_ms, "the strips' time")

    def _odometry(self, m: MotorReport) -> str | None:
        for name, value in (("right", m.right), ("left", m.left)):
            if value is not None and not (_finite(value) and 0 <= float(value) <= 1000):
                return f"{name} wheel value {value} is out of range"
        return self._advances("motor_time", m.time_ms, "the controller's time")

    def _battery(self, m: MotorReport) -> str | None:
        lo, hi = self.config.volt_range
        if not (_finite(m.volt_v) and lo <= float(m.volt_v or 0) <= hi):
            return f"battery voltage {m.volt_v} V is implausible"
        return None

    def _motor(self, m: MotorReport) -> str | None:
        if m.state is not None and m.state != 0:
            return f"the controller reports state {m.state}"
        if m.temp_c is not None and not (_finite(m.temp_c) and -20 <= m.temp_c <= 100):
            return f"board temperature {m.temp_c} °C is implausible"
        return None

    def _lidar(self, m: LidarScan) -> str | None:
        if tuple(m.status) != (0, 0):
            return f"device status {tuple(m.status)}: an error"
        last = self._last.get("lidar_counter")
        self._last["lidar_counter"] = m.scan_counter
        if last is not None:
            gap = (m.scan_counter - last) & 0xFFFF
            if gap == 0:
                return f"scan {m.scan_counter} repeated: a frozen device"
            if gap > 0x8000:
                return f"the scan counter went back ({last} → {m.scan_counter})"
            if gap > 1:
                self.missing_scans += gap - 1
                if gap - 1 > self.config.lidar_gap:
                    return f"{gap - 1} telegrams missing ({last} → {m.scan_counter})"
        ch = m.channel("DIST1") or (m.channels16[0] if m.channels16 else None)
        if ch is None or not ch.values:
            return "no distance channel"
        if not (_finite(ch.scale, ch.offset) and ch.scale > 0):
            return f"scale factor {ch.scale} is not a number > 0"
        values = channel_values(ch)
        ranges = (values / ch.scale + ch.offset) / 1000.0
        echoes = int(
            np.count_nonzero(
                np.isfinite(ranges) & (values > 0) & (values < 65535) & (ranges >= 0.05) & (ranges <= 25.0)
            )
        )
        # Blind: the echoes vanish at once (from many in the scan before to none) — a covered or
        # failed scanner — and it stays blind until echoes come back. Driving into open space the
        # echoes thin out scan by scan: an empty field is not a fault (a TiM571 cannot tell them
        # apart from one empty scan alone; see the module docstring).
        before = self._last.get("lidar_echoes")
        self._last["lidar_echoes"] = echoes
        if echoes < self.config.min_echoes:
            latched = self._last.get("lidar_blind", False)
            if latched or (before is not None and before >= self.config.blind_drop):
                self._last["lidar_blind"] = True
                return f"blind: {echoes} of {len(values)} beams with an echo (the scan before: {before})"
            return None
        self._last["lidar_blind"] = False
        return None

    # -- the verdict ------------------------------------------------------------------------------

    def watch_missing(self, now: float) -> None:
        """Data that stopped coming: a report without a voltage although the controller still
        talks, and no report at all from the motor controller (the wheels' state is unknown)."""
        heard = self._last.get("motor_heard")
        if heard is not None and now - heard > self.config.motor_missing:
            # marked again each cycle: recovery needs fresh reports
            self.fault("motor", f"no report from the motor controller for {now - heard:.1f} s", now)
        last = self.last_good.get("battery")
        if last is not None and now - last > self.config.battery_missing and "battery" not in self.faulty:
            self.fault("battery", f"no plausible battery voltage for {now - last:.1f} s", now)
        if "battery" in self.faulty and last is not None and now - last > self.config.battery_missing:
            self._first_bad["battery"] = now  # still missing: recovery needs fresh readings

    def verdict(self, now: float) -> Verdict:
        self.watch_missing(now)
        if not self.faulty:
            return Verdict(LEVEL, NAME)
        part, (_since, reason) = min(self.faulty.items(), key=lambda kv: kv[1][0])
        return Verdict(LEVEL, NAME, stop=True, factor=0.0, rotate=False, stale=True, reason=f"{part}: {reason}")

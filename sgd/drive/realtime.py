"""The real-time runner: the drive on device drivers — the robot's, or the simulator's ptys.

:func:`run_devices` opens the five devices with the drivers of :mod:`sgd.devices.drivers`
(GPS, Feather, touch strips, motor controller, lidar), feeds every decoded message to the
:class:`~sgd.drive.core.Drive` (a touch reading on the touch driver's own thread, so letting go
of a handle stops the wheels at once) and runs the control cycle at ``control_rate`` on the
calling thread. The :class:`~sgd.devices.drivers.MotorDriver` repeats the last command at
10 Hz and sends ``0,0`` when it is older than 1 s, so a control loop that hangs still stops
the robot; any exception, a lost device or a stale sensor stops it at once; leaving sends a
last ``0,0``.

:func:`run_simulated` starts the simulator's device mode (:class:`sgd.sim.devicemode.DeviceSimulator`:
ptys and a TiM571 TCP server, in real time) and runs exactly the same :func:`run_devices` on
its ports: ``sgd drive --sim`` is the robot's code path end to end.
"""

from __future__ import annotations

import json
import logging
import math
import queue
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sgd.devices.drivers import Driver, FeatherDriver, GpsDriver, LidarDriver, MotorDriver, TouchDriver
from sgd.devices.messages import DeviceEvent, Message
from sgd.drive.announce import Announcer
from sgd.drive.clock import DriveClock
from sgd.drive.core import Drive, DriveConfig
from sgd.drive.hazards import LowBarrier
from sgd.drive.headless import _start_of, place_scenario
from sgd.drive.routesource import RouteSource
from sgd.errors import ParameterError
from sgd.robot.params import Robot
from sgd.robotlog.record import PortSpec
from sgd.sim.devicemode import DeviceSimulator
from sgd.sim.scenario import Scenario, scenario_to_dict

__all__ = ["DeviceRun", "run_devices", "run_simulated"]

log = logging.getLogger(__name__)


@dataclass
class DeviceRun:
    """A finished real-time drive."""

    drive: Drive
    wall_time: float
    cycle_times: NDArray[np.float64]  # s of compute per control cycle
    cycle_starts: NDArray[np.float64]  # monotonic s at which each cycle began
    events: list[str] = field(default_factory=list)
    truth_end: Any = None
    sent_commands: int = 0

    @property
    def state(self) -> str:
        return self.drive.state


def run_devices(
    ports: PortSpec,
    *,
    dest: str,
    routes: RouteSource,
    robot: Robot,
    low_barriers: Sequence[LowBarrier] = (),
    start: str | None = None,
    profile: str | None = None,
    config: DriveConfig | None = None,
    announcer: Announcer | None = None,
    recorder: Any = None,
    stop: threading.Event | None = None,
    max_time: float | None = None,
    truth: Callable[[], Any] | None = None,
    on_cycle: Callable[[Drive], None] | None = None,
) -> DeviceRun:
    """Drive with the devices at ``ports`` until arrival, a stop, ``stop`` or ``max_time`` seconds.

    Raises
    ------
    ParameterError
        A device is missing (every one is needed: a layer without its sensor stops the robot).
    SgdError
        What the drive raises (no route, battery refused, no data …), after the wheels stopped.
    """
    missing = [d for d in ("gps", "feather", "touch", "motor", "lidar") if getattr(ports, d) is None]
    if missing:
        raise ParameterError(
            f"drive: every device is needed (the safety layers stop without them); missing: "
            f"{', '.join('--' + d for d in missing)} (or drive the simulator with --sim)"
        )
    cfg = config or DriveConfig()
    stop = stop or threading.Event()
    inbox: queue.SimpleQueue[tuple[str, Any, Any, float]] = queue.SimpleQueue()
    events: list[str] = []
    drive_box: list[Drive] = []
    # every decision on one monotonic clock; the wall clock only for stamps and the log
    clock = DriveClock()

    def sink(msg: Message) -> None:
        try:
            if drive_box:
                drive_box[0].on_message(msg)
        except Exception:
            log.exception("drive: a message handler failed")
        if isinstance(msg, DeviceEvent):
            events.append(f"{msg.device}: {msg.event} {msg.detail}".strip())
        if recorder is not None:
            inbox.put(("msg", msg, None, getattr(msg, "t_host", None) or time.time()))

    def on_raw(device: str, data: bytes, t_host: float) -> None:
        inbox.put(("raw", device, data, t_host))

    raw = on_raw if recorder is not None else None
    assert ports.gps and ports.feather and ports.touch and ports.motor and ports.lidar
    motor = MotorDriver(
        ports.motor,
        sink=sink,
        on_raw=raw,
        period_s=1.0 / robot.limits.command_rate,
        timeout_s=robot.limits.command_timeout,
    )
    drivers: list[Driver] = [
        GpsDriver(ports.gps, sink=sink, on_raw=raw, baudrate=ports.gps_baud, ubx_setup=ports.ubx_setup),
        FeatherDriver(ports.feather, sink=sink, on_raw=raw),
        TouchDriver(ports.touch, sink=sink, on_raw=raw),
        motor,
        LidarDriver(ports.lidar[0], ports.lidar[1], sink=sink, on_raw=raw),
    ]
    drive = Drive(
        routes=routes,
        dest=dest,
        motors=motor,
        robot=robot,
        low_barriers=low_barriers,
        start=start,
        profile=profile,
        config=cfg,
        announcer=announcer,
        recorder=recorder,
        clock=clock,
    )
    drive_box.append(drive)
    period = 1.0 / cfg.control_rate
    cycle_times: list[float] = []
    cycle_starts: list[float] = []
    # started: the run's start (time limit, wall time); tick0: the schedule's origin, which moves
    # when the loop falls behind (a busy machine) so that it never tries to catch up
    started = tick0 = time.monotonic()
    next_truth = 0.0
    truth_end = None

    def drain() -> None:
        while True:
            try:
                kind, a, b, t = inbox.get_nowait()
            except queue.Empty:
                return
            if kind == "raw":
                recorder.raw(a, b, t)
            else:
                recorder.message(a, t)

    for d in drivers:
        d.start()
    try:
        k = 0
        while not stop.is_set() and not drive.finished:
            if max_time is not None and time.monotonic() - started >= max_time:
                drive.stop(clock.now(), f"time limit of {max_time:g} s")
                break
            c0 = time.monotonic()
            cycle_starts.append(c0)
            if recorder is not None:
                drain()
            drive.cycle(clock.now())
            if truth is not None and recorder is not None and c0 >= next_truth:
                truth_end = truth()
                recorder.truth(truth_end, time.time())
                next_truth = c0 + 0.1
            if on_cycle is not None:
                on_cycle(drive)
            cycle_times.append(time.monotonic() - c0)
            k += 1
            delay = tick0 + k * period - time.monotonic()
            if delay < -period:  # fell behind (the machine was busy): do not try to catch up
                tick0, k, delay = time.monotonic(), 0, 0.0
            if delay > 0:
                stop.wait(delay)
        if stop.is_set() and not drive.finished:
            drive.stop(clock.now())
    finally:
        # fail safe, whatever happened: the wheels stop, the controller hears 0,0 last
        drive._stop_wheels()
        for d in drivers:
            d.stop()
        if truth is not None:
            truth_end = truth()
        if recorder is not None:
            drain()
            recorder.finish(time.time())
    return DeviceRun(
        drive=drive,
        wall_time=time.monotonic() - started,
        cycle_times=np.asarray(cycle_times),
        cycle_starts=np.asarray(cycle_starts),
        events=events,
        truth_end=truth_end,
        sent_commands=motor.sent,
    )


def run_simulated(
    scenario: Scenario,
    *,
    dest: str,
    routes: RouteSource,
    robot: Robot,
    low_barriers: Sequence[LowBarrier] = (),
    start: str | None = None,
    profile: str | None = None,
    config: DriveConfig | None = None,
    announcer: Announcer | None = None,
    recorder: Any = None,
    stop: threading.Event | None = None,
    max_time: float | None = None,
    on_ready: Callable[[Any], None] | None = None,
    on_cycle: Callable[[Drive], None] | None = None,
) -> DeviceRun:
    """``sgd drive --sim``: the simulator's device mode in real time, driven through :func:`run_devices`.

    The robot is placed where the drive starts (see :func:`sgd.drive.headless.place_scenario`).
    ``on_ready(device_simulator)`` is called once the ports are up (tests unplug devices there).
    """

    if start is None and scenario.start is None:
        raise ParameterError("--sim: give --from (where the simulated robot stands) or a scenario with a start")
    first = routes.route(start if start is not None else _start_of(scenario, None), dest, profile=profile)
    placed = place_scenario(
        scenario,
        first,
        start,
        features=getattr(routes, "landmarks", ()) or (),
        geometry=robot.geometry,
        rule=(config or DriveConfig()).door,
    )
    limit = max_time if max_time is not None else 2.0 * float(first.get("duration_s") or 300.0) + 60.0
    with DeviceSimulator(placed, autopilot=False, speed=1.0) as sim:
        if on_ready is not None:
            on_ready(sim)
        if recorder is not None:
            recorder.writer.add_metadata(
                "sim",
                {
                    "scenario": json.dumps(scenario_to_dict(placed)),
                    "frame": json.dumps({"lat0": sim.sim.frame.lat0, "lon0": sim.sim.frame.lon0}),
                },
            )
        return run_devices(
            PortSpec(
                gps=sim.ports.gps,
                feather=sim.ports.feather,
                touch=sim.ports.touch,
                motor=sim.ports.motor,
                lidar=sim.ports.lidar,
            ),
            dest=dest,
            routes=routes,
            robot=robot,
            low_barriers=low_barriers,
            start=start,
            profile=profile,
            config=config,
            announcer=announcer,
            recorder=recorder,
            stop=stop,
            max_time=limit if math.isfinite(limit) else None,
            truth=sim.truth,
            on_cycle=on_cycle,
        )

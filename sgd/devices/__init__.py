"""Drivers of the robot's devices (SPEC §9.1): pure codecs, transports, emulators.

- :mod:`sgd.devices.messages` — the decoded messages (frozen dataclasses with ``to_dict``).
- codecs (bytes ↔ messages, no I/O): :mod:`~sgd.devices.nmea` (u-blox GPS),
  :mod:`~sgd.devices.feather` (IMU and user-distance laser), :mod:`~sgd.devices.touch`,
  :mod:`~sgd.devices.motor`, :mod:`~sgd.devices.cola` (SICK TiM571), :mod:`~sgd.devices.ubx`.
- :mod:`~sgd.devices.transport` — serial ports and the lidar's TCP link, with events.
- :mod:`~sgd.devices.drivers` — codec + transport per device.
- :mod:`~sgd.devices.emulators` — the devices as the hardware shows them (ptys, a TCP server).
"""

from __future__ import annotations

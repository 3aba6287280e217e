"""``sgd drive`` acceptance in the simulator (seeded; the drive's code is the robot's): L-1.

- L-1: the 20 validation routes with an RTK receiver (with ``SGD_DRIVE_FULL=1`` also the README's
  drive): each arrives, without contact, within 1.0 m of its door where the destination is an
  address (issue 16), within 0.5 m of the route's end elsewhere; the u-blox 6 on the same routes.

By default a balanced, seeded part runs: 5 routes to the end (each point once as start and once
as destination: both addresses' door approaches, the longest route past its bollard, a start on
a building's outline) and the first minute of 5 routes with the u-blox 6. ``SGD_DRIVE_FULL=1``
runs all of it (the 20 routes and the README's drive, 20 u-blox minutes; see
``tests/helpers/drive.py``); ``tests/benchmarks/validate_drive.py`` drives the 20 routes to their
ends with both receivers for docs/drive-validation.md. The simulator's other acceptance is in
``tests/test_drive_sim_safety.py`` (S-1…S-5 on the lane) and ``tests/test_drive_sim_serve.py``
(a parked car reported to ``sgd serve``): three files, so that ``pytest -n 2 --dist loadfile``
can give them to both workers. docs/testing.md lists which acceptance is checked where.

The batches run on both cores (``SGD_TEST_WORKERS``) in one process pool per test session.
"""

from __future__ import annotations

import numpy as np
import pytest

from sgd.drive.headless import run_headless
from sgd.robot.params import default_robot
from sgd.sim import Scenario
from sgd.sim.scenario import GnssConfig
from tests.helpers import drive as kit
from tests.helpers.park import VALIDATION_POINTS

#: The destinations that are addresses: the drive is sent to a door (the route's ``to.door``)
#: and must end within 1.0 m of it (the nearest point of the true footprint, issue 16); the
#: others (positions) within 0.5 m of the route's end.
DOOR_DESTINATIONS = {"Berliner Tor 21", "Stiftstraße 69"}


@pytest.fixture(scope="module")
def rtk_drives() -> list[dict]:
    jobs = [(a, b, "rtk", 1) for a, b in kit.L1_PAIRS]
    if kit.FULL:
        # and the README's drive: the thesis's main route from the U-Bahn exit's position itself
        jobs.append((*kit.README, "rtk", 1))
    return kit.batch(kit.drive_park, jobs)


@pytest.mark.slow
def test_l1_the_twenty_validation_routes_with_rtk(rtk_drives: list[dict]) -> None:
    assert len(rtk_drives) == (21 if kit.FULL else 5)
    assert {d["pair"][1] for d in rtk_drives} == set(VALIDATION_POINTS)
    for d in rtk_drives:
        _a, b = d["pair"]
        assert d["state"] == "arrived", d
        # never touching anything, from the start on: a route that leaves by a door whose way
        # begins on its wall starts where a robot at the door stands (sgd.drive.doorway.door_start)
        assert d["contact"] is False, d
        if b in DOOR_DESTINATIONS:
            assert d["door_distance"] is not None and d["door_distance"] <= 1.0, d
        else:
            assert d["door_distance"] is None, d
            assert d["destination_error"] <= 0.5, d
    ct = np.concatenate([d["cross_track"] for d in rtk_drives])
    assert np.percentile(ct, 95) <= 0.30  # L-1, over every metre driven
    fused = np.concatenate([d["fused"] for d in rtk_drives])
    assert np.sqrt(np.mean(fused**2)) < 0.2


@pytest.mark.slow
def test_ublox_drives_stay_safe_and_fuse_better_than_raw_gps() -> None:
    """The u-blox 6 on the validation routes, 60 s each (the full drives: tests/benchmarks/validate_drive.py)."""
    runs = kit.batch(_ublox_minute, kit.UBLOX_PAIRS)
    assert all(r["state"] in ("driving", "arrived", "stopped") for r in runs)
    fused = np.concatenate([r["fused"] for r in runs])
    raw = np.concatenate([r["gps"] for r in runs])
    rms_fused, rms_raw = float(np.sqrt(np.mean(fused**2))), float(np.sqrt(np.mean(raw**2)))
    assert rms_fused <= 0.7 * rms_raw, (rms_fused, rms_raw)


def _ublox_minute(pair: tuple[str, str]) -> dict:
    a, b = pair
    res = run_headless(
        Scenario(seed=2, gnss=GnssConfig(model="ublox6")),
        VALIDATION_POINTS[b],
        start=kit.route_start(a, b),
        routes=kit.park_routes(),
        robot=default_robot(),
        low_barriers=kit.park_barriers(),
        world=kit.park_world(),
        duration=60.0,
    )
    return {"state": res.state, "fused": res.fused_errors(), "gps": res.gps_errors()}

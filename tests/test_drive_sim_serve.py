"""``sgd drive`` in the simulator (seeded) with a real ``sgd serve``: a parked car across the
footway is reported to the server by the robot held in front of it, driven around, and a second
robot asking for the same trip is given a way round it. The routes (L-1) are in
``tests/test_drive_sim.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

from sgd.drive.core import DriveConfig
from sgd.drive.headless import run_headless
from sgd.robot.params import default_robot
from sgd.sim import Obstacle, Position, Scenario
from sgd.sim.scenario import GnssConfig
from tests.helpers import drive as kit
from tests.helpers.park import VALIDATION_POINTS


@pytest.mark.slow
def test_a_parked_car_is_reported_to_sgd_serve_and_driven_around(tmp_path) -> None:
    from sgd.drive.routesource import ServerRoutes
    from sgd.server.client import MapClient
    from tests.helpers.serve import SgdServe

    a, b = "Stiftstraße 69", "U Berliner Tor exit"
    start = kit.route_start(a, b)
    plan = kit.park_routes().route(start, VALIDATION_POINTS[b], profile=None)
    # the car stands across the footway 75 m along the route (the way round it from there is about 170 m;
    # from 25 m along it was 428 m, back past the start: twice the drive for the same checks)
    car_at = kit.point_along(plan, 75.0)
    with (
        SgdServe(tmp_path, "--obstacles", str(tmp_path / "obstacles.db")) as server,
        MapClient("127.0.0.1", server.port) as client,
    ):
        routes = ServerRoutes(client, robot="robot-1")
        scenario = Scenario(
            seed=4,
            gnss=GnssConfig(model="rtk"),
            obstacles=(Obstacle(type="car", at=Position(lat=car_at[0], lon=car_at[1]), heading=car_at[2] + 90.0),),
        )
        res = run_headless(
            scenario,
            VALIDATION_POINTS[b],
            start=start,
            routes=routes,
            robot=default_robot(),
            world=kit.park_world(),
            config=DriveConfig(block_time=5.0),
        )
        assert res.state == "arrived", res.drive.detail
        assert res.drive.replans == 1 and len(res.drive.routes_taken) == 2
        assert res.destination_error() <= 0.5
        assert min(res.trace.scripted_in_way) >= 1.0
        stored = client.obstacles()
        assert len(stored) == 1 and stored[0]["reporter"] == "robot-1"
        # a second robot asking for the same trip now gets a way round the car
        second = ServerRoutes(client, robot="robot-2").route(_latlon(start), VALIDATION_POINTS[b], profile=None)
        assert _distance_to_route(second, car_at) > 3.0 > _distance_to_route(plan, car_at)


def _latlon(text: str) -> tuple[float, float]:
    lat, lon = (float(v) for v in text.split(","))
    return lat, lon


def _distance_to_route(route: dict, point: tuple[float, float, float]) -> float:
    from sgd.geo import LocalFrame

    frame = LocalFrame(point[0], point[1])
    wps = route["waypoints"]
    x, y = frame.to_xy([w["lat"] for w in wps], [w["lon"] for w in wps])
    from sgd.drive.headless import _distance_to_polyline

    return float(_distance_to_polyline(np.array([[0.0, 0.0]]), np.column_stack([x, y]))[0])

"""The simulator: scenarios, world geometry, ray casting, kinematics, sensor models, determinism."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from sgd.devices.messages import GpsFix, ImuSample, LaserRange, LidarScan, MotorReport, TouchReading
from sgd.geo import LocalFrame
from sgd.osm.io import read_osm
from sgd.sim import Obstacle, Position, Scenario, ScenarioError, Simulator, UserEvent, load_scenario, scenario_from_dict
from sgd.sim.raycast import cast_fan, cast_rays
from sgd.sim.scenario import GnssConfig, ImuConfig, LidarConfig, UserConfig, WheelConfig, scenario_to_dict
from sgd.sim.world import World, world_from_osm
from tests.helpers.sim_area import ORIGIN, ll, mini_osm


@pytest.fixture(scope="module")
def mini_world(tmp_path_factory: pytest.TempPathFactory) -> World:
    path = mini_osm(tmp_path_factory.mktemp("sim") / "mini.osm")
    return world_from_osm(read_osm(path), frame=LocalFrame(*ORIGIN))


@pytest.fixture(scope="module")
def park_world() -> World:
    """The park's world as OSM has it (map errors off: these tests check the conversion)."""
    from sgd.sim import load_world
    from sgd.sim.scenario import MapErrorConfig

    return load_world(Scenario(map_errors=MapErrorConfig(enabled=False)))


def test_the_default_world_is_not_the_map(park_world: World) -> None:
    from sgd.sim import load_world

    world = load_world(Scenario())  # map errors on by default
    same = park_world.seg_id[park_world.seg_building] == 27009416
    moved = world.seg_id[world.seg_building] == 27009416
    assert same.sum() == moved.sum() and not np.allclose(
        park_world.seg[park_world.seg_building][same], world.seg[world.seg_building][moved]
    )
    assert (world.seg_id < 0).any() and (world.disc_id < 0).any()  # unmapped things stand in it


def still(**changes: object) -> Scenario:
    """A scenario standing at n2 of the mini area, facing east, no autopilot."""
    lat, lon = ll(0, 0)
    base = Scenario(seed=5, autopilot=None, start=Position(lat=lat, lon=lon), heading=90.0)
    return dataclasses.replace(base, **changes)  # type: ignore[arg-type]


# -- scenario -----------------------------------------------------------------------------


def test_default_scenario_round_trips_through_a_mapping() -> None:
    scenario = Scenario()
    assert scenario_from_dict(scenario_to_dict(scenario)) == scenario
    assert scenario.buildings == {27009416: 29.1}  # BT21, the thesis's 29.1 m


def test_scenario_yaml(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(
        "seed: 7\n"
        "start: {node: 3346089308}\n"
        "gnss: {model: rtk}\n"
        "wheels: {right_error: 0.03, track_error: -0.02}\n"
        "obstacles:\n"
        "  - {type: car, at: {forward: 18, left: 1.5}, heading: 10, from: 2}\n"
        "  - {type: pedestrian, path: [{forward: 12, left: -4}, {forward: 12, left: 4}], speed: 1.2, from: 8}\n"
        "user:\n"
        "  events: [{at: 30, action: release, hand: left}]\n"
        "autopilot: null\n",
        encoding="utf-8",
    )
    s = load_scenario(path)
    assert (s.seed, s.gnss.model, s.wheels.right_error, s.autopilot) == (7, "rtk", 0.03, None)
    assert s.obstacles[0] == Obstacle(type="car", at=Position(forward=18, left=1.5), heading=10.0, from_=2.0)
    assert s.obstacles[1].path[1] == Position(forward=12.0, left=4.0)
    assert s.user.events == (UserEvent(at=30.0, action="release", hand="left"),)


@pytest.mark.parametrize(
    ("text", "error"),
    [
        ("gnss: {modle: rtk}", "gnss.modle: unknown key"),
        ("gnss: {model: galileo}", "gnss.model: must be one of ublox6, rtk"),
        ("imu: {rate: fast}", "imu.rate: expected a finite number"),
        ("seed: 1.5", "seed: expected an integer"),
        ("start: {forward: 3}", "start: must be absolute"),
        ("start: {lat: 53.5}", "lat and lon go together"),
        ("obstacles: [{type: car}]", "obstacles[0]: give either 'at'"),
        ("wheels: {right_error: 0.9}", "wheels.right_error: must lie in (-0.5, 0.5)"),
        ("- 1\n- 2", "expected a mapping at the top level"),
        ("autopilot: null", "start: needed when there is no autopilot route"),
    ],
)
def test_bad_scenarios_name_the_key(tmp_path: Path, text: str, error: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text + "\n", encoding="utf-8")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert error in str(info.value)
    assert str(path) in str(info.value)


def test_scenario_not_yaml(tmp_path: Path) -> None:
    from sgd.errors import InputError

    path = tmp_path / "bad.yaml"
    path.write_text("seed: [1, 2\n", encoding="utf-8")
    with pytest.raises(InputError, match="not valid YAML"):
        load_scenario(path)


# -- world ---------------------------------------------------------------------------------


def test_world_from_the_hand_drawn_area(mini_world: World) -> None:
    w = mini_world
    facades = w.seg[w.seg_building]
    assert len(facades) == 4 and set(w.seg_height[w.seg_building]) == {30.0}
    wall = w.seg[w.seg_id == 11]
    assert wall[0] == pytest.approx([-20, 20, 20, 20], abs=0.1)  # the sketch uses 111.32 km per degree
    assert w.seg_height[w.seg_id == 11][0] == 2.0
    kinds = dict(zip(w.disc_kind, w.disc.tolist(), strict=True))
    assert kinds["bollard"] == pytest.approx([10, -2, 0.05], abs=0.1)
    assert kinds["tree"][2] == pytest.approx(1.57 / (2 * math.pi), abs=1e-3)
    sett = w.path_at(-20, 0.5)
    assert (sett.surface, sett.way_id) == ("sett", 12)
    assert sett.incline_deg == pytest.approx(math.degrees(math.atan(0.05)), abs=1e-3)
    assert w.path_at(20, 0).surface == "asphalt"
    assert w.route(1, 3) == [1, 2, 3]


def test_park_world_has_bt21_at_its_thesis_height(park_world: World) -> None:
    bt21 = park_world.seg_height[park_world.seg_id == 27009416]
    assert len(bt21) > 4 and set(bt21) == {29.1}
    assert park_world.seg_building.sum() > 500
    assert sum(k == "tree" for k in park_world.disc_kind) == 101


# -- ray casting ---------------------------------------------------------------------------


def test_cast_fan_matches_brute_force() -> None:
    rng = np.random.default_rng(3)
    segments = rng.uniform(-20, 20, (60, 4))
    discs = np.column_stack([rng.uniform(-20, 20, (25, 2)), rng.uniform(0.02, 1.0, 25)])
    start, step, count = -math.radians(135), math.radians(0.3333), 811
    ranges, hit = cast_fan((0.3, -0.2), start, step, count, segments=segments, discs=discs, max_range=25.0)
    # Brute force: every beam against every object, written independently.
    phi = start + step * np.arange(count)
    seg_r, _ = cast_rays((0.3, -0.2), phi, segments=segments, max_range=25.0)
    d = np.stack([np.cos(phi), np.sin(phi)], axis=1)
    rel = discs[:, :2] - np.array([0.3, -0.2])
    proj = d @ rel.T
    perp2 = (rel**2).sum(1)[None, :] - proj**2
    root = np.sqrt(np.clip(discs[:, 2][None, :] ** 2 - perp2, 0, None))
    t = np.where((perp2 <= discs[:, 2][None, :] ** 2) & (proj - root > 0), proj - root, np.inf)
    disc_r = np.where(t <= 25.0, t, np.inf).min(axis=1)
    expected = np.minimum(seg_r, disc_r)
    assert np.array_equal(np.isinf(ranges), np.isinf(expected))
    finite = np.isfinite(expected)
    assert np.allclose(ranges[finite], expected[finite], atol=1e-9)
    assert (hit[finite] >= 0).all() and (hit[~finite] == -1).all()


def test_cast_fan_behind_the_sensor_wraps() -> None:
    # A wall right behind: the field of view (−135°…135°) must not see it, the sides must.
    wall = np.array([[-1.0, -5.0, -1.0, 5.0]])
    ranges, _ = cast_fan((0, 0), -math.radians(135), math.radians(0.3333), 811, segments=wall)
    assert np.isinf(ranges[405])  # straight ahead
    assert ranges[0] == pytest.approx(1 / math.cos(math.radians(45)), rel=1e-6)  # −135°
    assert ranges[810] == pytest.approx(1 / math.cos(math.radians(45 - 0.027)), rel=1e-3)


# -- kinematics and the motor controller -----------------------------------------------------


def test_commanded_wheels_follow_the_spec_model(mini_world: World) -> None:
    sim = Simulator(still(), world=mini_world)
    for _ in range(30):  # keep the watchdog fed for 3 s
        sim.command(100, 100)
        sim.advance(0.1)
    truth = sim.truth()
    w_r, w_l = 100 / 57.93, 100 / 59.00
    assert truth.speed == pytest.approx((w_r + w_l) * 0.68 / 2, rel=1e-3)
    assert truth.yaw_rate == pytest.approx((w_r - w_l) * 0.68 / 0.71, rel=1e-2)


def test_wheel_and_track_errors(mini_world: World) -> None:
    scenario = still(wheels=WheelConfig(right_error=0.05, left_error=-0.03, track_error=0.10))
    sim = Simulator(scenario, world=mini_world)
    for _ in range(30):
        sim.command(100, 100)
        sim.advance(0.1)
    truth = sim.truth()
    w_r, w_l = 100 / 57.93 * 1.05, 100 / 59.00 * 0.97
    assert truth.wheel_right == pytest.approx(w_r, rel=1e-3)
    assert truth.speed == pytest.approx((w_r + w_l) * 0.68 / 2, rel=1e-3)
    assert truth.yaw_rate == pytest.approx((w_r - w_l) * 0.68 / (0.71 * 1.1), rel=1e-2)


def test_watchdog_stops_the_wheels_after_one_second(mini_world: World) -> None:
    sim = Simulator(still(), world=mini_world)
    sim.command(200, 200)
    sim.advance(0.95)
    assert sim.truth().speed > 1.5
    sim.advance(2.5)
    assert abs(sim.truth().speed) < 0.01
    assert sim.truth().command_right == 0


def test_motor_reports_integer_magnitudes_and_exact_zero_at_rest(mini_world: World) -> None:
    sim = Simulator(still(), world=mini_world)
    rest = [r.message for r in sim.advance(1.0) if isinstance(r.message, MotorReport)]
    assert len(rest) == 10 and all(m.right == 0 and m.left == 0 for m in rest)
    readings = []
    for _ in range(30):
        sim.command(-150, -150)  # backwards: the controller reports 0…1000 magnitudes
        readings += sim.advance(0.1)
    moving = [r.message for r in readings if isinstance(r.message, MotorReport)][-5:]
    assert all(isinstance(m.right, int) and 145 <= m.right <= 155 for m in moving)
    assert sim.truth().speed < -1.0
    assert all(m.volt_v is not None and 30 < m.volt_v < 42 for m in moving)


def test_same_seed_same_readings_other_seed_other_noise(mini_world: World) -> None:
    def run(seed: int) -> list[dict]:
        sim = Simulator(still(seed=seed), world=mini_world)
        out = []
        for _ in range(20):
            sim.command(80, 80)
            out += [r.message.to_dict() for r in sim.advance(0.1)]
        return out

    first, again, other = run(11), run(11), run(12)
    assert first == again
    assert first != other
    assert len(first) == len(other)


# -- sensors -------------------------------------------------------------------------------


def test_imu_at_rest_has_the_spec_variances_and_a_compass_heading(mini_world: World) -> None:
    sim = Simulator(still(imu=ImuConfig(heading_offset=0.0)), world=mini_world)
    samples = [r.message for r in sim.advance(60.0) if isinstance(r.message, ImuSample)]
    assert len(samples) == 6000
    acc_x = np.array([s.acc[0] for s in samples])
    yaw_rate = np.radians([s.gyr[2] for s in samples])
    heading = np.array([s.euler[2] for s in samples])
    assert acc_x.var() == pytest.approx(1.301e-4, rel=0.25)  # quantised to 0.01 m/s² by the device
    assert yaw_rate.var() == pytest.approx(5.923e-3, rel=0.1)
    assert np.radians(heading).var() == pytest.approx(1.657e-4, rel=0.1)
    # Facing east = 90° clockwise from north, minus the 3.3° magnetic declination.
    assert heading.mean() == pytest.approx(90.0 - 3.3, abs=0.05)


def test_vibration_spikes_on_sett_not_on_asphalt(mini_world: World) -> None:
    def peak(start_x: float, heading: float) -> float:
        lat, lon = ll(start_x, 0)
        sim = Simulator(still(start=Position(lat=lat, lon=lon), heading=heading), world=mini_world)
        acc = []
        for _ in range(25):
            sim.command(85, 85)  # ≈ 1 m/s
            acc += [abs(r.message.acc[0]) for r in sim.advance(0.1) if isinstance(r.message, ImuSample)]
        return max(acc[100:])

    assert peak(-2, 270) > 15.0  # westwards along the sett footway
    assert peak(2, 90) < 5.0  # eastwards on asphalt


@pytest.mark.slow
def test_gnss_open_sky_cep_and_rtk(mini_world: World) -> None:
    # No facade near the start (the building is 40 m away, but multipath off): pure receiver noise.
    # The biases wander slowly (τ = 2 min): many short runs sample them better than a long one.
    for model, cep, tolerance in (("ublox6", 2.5, 0.5), ("rtk", 0.02, 0.006)):
        errors = []
        for seed in range(24):
            scenario = still(seed=seed, gnss=GnssConfig(model=model, multipath=False), lidar=LidarConfig(enabled=False))
            sim = Simulator(scenario, world=mini_world)
            for r in sim.advance(20.0):
                if isinstance(r.message, GpsFix):
                    assert r.detail is not None
                    errors.append(math.hypot(r.detail.error_east, r.detail.error_north))
        assert len(errors) == 24 * 101
        assert float(np.median(errors)) == pytest.approx(cep, abs=tolerance)


@pytest.mark.slow
def test_gnss_multipath_next_to_bt21(park_world: World) -> None:
    def errors(lat: float, lon: float, multipath: bool) -> float:
        out = []
        for seed in range(3):
            s = Scenario(
                seed=seed, autopilot=None, start=Position(lat=lat, lon=lon), gnss=GnssConfig(multipath=multipath)
            )
            sim = Simulator(dataclasses.replace(s, lidar=LidarConfig(enabled=False)), world=park_world)
            fixes = [r for r in sim.advance(60.0) if isinstance(r.message, GpsFix) and r.message.mode >= 2]
            out += [math.hypot(r.detail.error_east, r.detail.error_north) for r in fixes if r.detail]
        return float(np.mean(out))

    # The footway between Berliner Tor 21's north-east facade (6 m away) and the buildings east of it.
    lat, lon = 53.55584104, 10.02285011
    assert errors(lat, lon, True) > 1.5 * errors(lat, lon, False)


def test_lidar_sees_a_50mm_bollard_a_car_and_a_crossing_pedestrian(mini_world: World) -> None:
    scenario = still(
        obstacles=(
            Obstacle(type="bollard", at=Position(forward=4.0, left=0.0), diameter=0.05),
            Obstacle(type="car", at=Position(forward=8.0, left=3.0), heading=0.0),
            Obstacle(
                type="pedestrian",
                path=(Position(forward=6, left=-5), Position(forward=6, left=5)),
                speed=2.0,
                from_=1.0,
            ),
        )
    )
    sim = Simulator(scenario, world=mini_world)
    scans = [r.message for r in sim.advance(6.0) if isinstance(r.message, LidarScan)]
    assert len(scans) == 90
    first = np.array(scans[0].ranges_m())
    assert len(first) == 811
    ahead = first[400:411]  # device angles 88.3°…91.7°: the driving direction is 90°
    assert np.nanmin(np.where(ahead > 0, ahead, np.nan)) == pytest.approx(4.0 - 0.8 - 0.025, abs=0.08)
    # The car's near side (y = 3 − 0.9 m) to the left, ahead.
    angles = np.array(scans[0].angles_deg())
    left = (angles > 100) & (angles < 140)
    assert np.nanmin(np.where(first[left] > 0, first[left], np.nan)) < 6.5
    # The pedestrian walks through the beam straight ahead at 6 m between t = 3.0 and 3.5 s.
    straight = [np.array(s.ranges_m())[405] for s in scans]
    assert min(straight) == pytest.approx(3.175, abs=0.1)  # the bollard stays in front
    crossing = [np.array(s.ranges_m())[395] for s in scans]
    assert any(abs(r - (6.0 - 0.8 - 0.25)) < 0.3 for r in crossing)
    # Things lower than the scan plane (0.5 m) are invisible: the 2 m wall is seen, its height matters.
    assert scans[0].scan_frequency == 1500


def test_user_lets_go_and_falls_behind(mini_world: World) -> None:
    scenario = still(
        user=UserConfig(
            events=(UserEvent(at=1.0, action="release", hand="left"), UserEvent(at=2.0, action="speed", value=0.3))
        )
    )
    sim = Simulator(scenario, world=mini_world)
    touches, ranges = [], []
    for _ in range(60):
        sim.command(85, 85)
        for r in sim.advance(0.1):
            if isinstance(r.message, TouchReading):
                touches.append((r.t, r.message.right, r.message.left))
            if isinstance(r.message, LaserRange):
                ranges.append((r.t, r.message.range_mm))
    before = [(rt, lt) for t, rt, lt in touches if t < 0.9]
    after = [(rt, lt) for t, rt, lt in touches if 1.5 < t < 2.0]
    assert min(min(p) for p in before[4:]) > 2000
    assert all(rt > 2000 and lt < 1000 for rt, lt in after)
    late = [mm for t, mm in ranges if t > 4.0]
    assert min(late) > 750  # beyond the prototype's stop distance
    assert not sim.truth().hand_right  # the handle slipped out of the other hand too


def test_battery_drains_more_uphill(mini_world: World) -> None:
    def used(heading: float, start_x: float) -> float:
        lat, lon = ll(start_x, 0)
        sim = Simulator(still(start=Position(lat=lat, lon=lon), heading=heading), world=mini_world)
        for _ in range(100):
            sim.command(85, 85)
            sim.advance(0.1)
        return sim.battery.energy_used_wh

    up = used(90.0, -35)  # eastwards on way 12 (n1 → n2) is uphill
    down = used(270.0, -2)
    assert up > down > 0


def test_the_example_scenario_runs() -> None:
    scenario = load_scenario(Path(__file__).resolve().parents[1] / "examples" / "scenario.yaml")
    assert scenario.autopilot is not None and len(scenario.autopilot.via) == 5
    assert scenario.autopilot == Scenario().autopilot  # the documented default loop
    sim = Simulator(scenario)
    readings = sim.advance(10.0)
    assert {r.device for r in readings} == {"gps", "feather", "touch", "motor", "lidar", "truth"}
    assert sim.truth().speed > 0.5
    # The relative obstacles are placed ahead of the start pose: the car is 18 m ahead, 1.5 m left.
    car = sim.obstacles[0].position(0.0)
    x0, y0, yaw = sim.start_pose
    ahead = (car[0] - x0) * math.cos(yaw) + (car[1] - y0) * math.sin(yaw)
    assert ahead == pytest.approx(18.0, abs=1e-6)

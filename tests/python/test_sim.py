"""Tests for cdhssrl.sim: robot physics on both backends, events, modes, batch, bindings.

Expected values come from first principles (Archimedes, the command law, traction
limits, vessel kinematics), never from the code under test.
"""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest

from cdhssrl.sim import (
    BACKENDS,
    FIELD,
    RECORD_FIELDS,
    RECORD_SIZE,
    BatchSimulator,
    Mode,
    ModeConfig,
    RobotParams,
    SimConfig,
    Simulator,
    VesselSpec,
    track_speeds,
)
from cdhssrl.world import Terrain, material_table

SAND, ASPHALT, GRASS = 0, 6, 3


def flat(z: float, n: int = 60, res: float = 0.25, mat: int = GRASS) -> Terrain:
    return Terrain(np.full((n, n), z), res, materials=np.full((n, n), mat, np.uint8))


def ramp(deg: float, mat: int, start: float, base: float, along_y: bool = False, n: int = 120,
         res: float = 0.1) -> Terrain:
    c = (np.arange(n) + 0.5) * res
    rise = base + math.tan(math.radians(deg)) * np.maximum(0.0, c - start)
    elev = np.tile(rise[:, None] if along_y else rise[None, :], (1, n) if along_y else (n, 1))
    return Terrain(elev, res, materials=np.full((n, n), mat, np.uint8))


def beach(deg: float) -> Terrain:
    x = (np.arange(240) + 0.5) * 0.1
    row = np.minimum(1.0, -0.6 + math.tan(math.radians(deg)) * np.maximum(0.0, x - 8.0))
    return Terrain(np.tile(row, (60, 1)), 0.1, materials=np.zeros((60, 240), np.uint8))


def run(sim: Simulator, v: float, w: float, n: int, mode: int | None = None) -> None:
    for i in range(n):
        sim.step(v, w, mode if i == 0 else None)


@pytest.mark.parametrize("backend", BACKENDS)
def test_floats_at_the_archimedes_draft(backend: str) -> None:
    p = RobotParams()
    draft = p.mass / (997.8 * p.hull_length * p.hull_width)
    assert p.float_depth() == pytest.approx(draft, rel=1e-12)
    sim = Simulator(flat(-2.0), p, SimConfig(backend=backend))
    sim.reset(7.5, 7.5, 0.2, Mode.WATER)
    run(sim, 0.0, 0.0, 60)
    body = sim.state().body
    assert body.z == pytest.approx(-draft + p.cg_height, abs=1e-3)
    assert abs(body.roll) < 1e-3 and abs(body.pitch) < 1e-3
    rec = sim.record()
    assert rec[FIELD["immersion"]] == pytest.approx(1.0, abs=1e-3)
    assert rec[FIELD["ground_contact"]] == 0.0


@pytest.mark.parametrize("backend", BACKENDS)
def test_drives_on_flat_land_at_the_commanded_speed_and_turn_rate(backend: str) -> None:
    p = RobotParams()
    sim = Simulator(flat(0.5), p, SimConfig(backend=backend))
    sim.reset(7.5, 7.5, 0.0, Mode.LAND)
    run(sim, 0.6, 0.0, 40)
    assert sim.state().body.u == pytest.approx(0.6 * p.track_speed_max, rel=0.02)
    sim.reset(7.5, 7.5, 0.0, Mode.LAND)
    run(sim, 0.3, 0.5, 40)
    assert sim.state().body.u == pytest.approx(0.3 * p.track_speed_max, rel=0.02)
    assert sim.state().body.r == pytest.approx(0.5 * p.turn_rate_max, rel=0.03)
    # Energy: driving straight at 1.5 m/s on grass costs the rolling resistance f_r W v.
    sim.reset(7.5, 7.5, 0.0, Mode.LAND)
    run(sim, 1.0, 0.0, 40)
    e0 = sim.state().energy
    run(sim, 1.0, 0.0, 20)
    grass = material_table()[GRASS]
    expected = grass.rolling_resistance * p.mass * p.gravity * 1.5 * 1.0
    assert sim.state().energy - e0 == pytest.approx(expected, rel=0.03)


@pytest.mark.parametrize(
    ("z", "mode", "v", "w", "steps"),
    [
        (0.5, Mode.LAND, 1.0, 0.0, 40),
        (0.5, Mode.LAND, 0.4, 0.6, 40),
        (-2.0, Mode.WATER, 1.0, 0.0, 300),
        (-2.0, Mode.WATER, 0.0, 1.0, 300),
        (-2.0, Mode.WATER, 1.0, 0.5, 300),
    ],
)
def test_backends_agree_within_ten_percent(z: float, mode: Mode, v: float, w: float, steps: int) -> None:
    out = {}
    for backend in BACKENDS:
        sim = Simulator(flat(z), config=SimConfig(backend=backend))
        sim.reset(7.5, 7.5, 0.0, mode)
        run(sim, v, w, steps)
        out[backend] = (sim.state().body.u, sim.state().body.r)
    for k in range(2):
        ref, got = out["planar"][k], out["ode"][k]
        if abs(ref) > 0.05:
            assert got / ref == pytest.approx(1.0, abs=0.10)
        else:
            assert got == pytest.approx(ref, abs=0.01)


@pytest.mark.parametrize("backend", BACKENDS)
def test_sand_ramp_climbs_below_the_traction_limit_and_stalls_above(backend: str) -> None:
    sand = material_table()[SAND]
    limit = math.degrees(math.atan(sand.friction - sand.rolling_resistance))
    for deg, climbs in ((limit - 8.0, True), (limit + 5.0, False)):
        sim = Simulator(ramp(deg, SAND, 0.0, 0.5), config=SimConfig(backend=backend))
        sim.reset(3.0, 6.0, 0.0, Mode.LAND)
        x0 = sim.state().body.x
        run(sim, 1.0, 0.0, 100)
        dx = sim.state().body.x - x0
        if climbs:
            assert dx > 0.8 * 1.5 * math.cos(math.radians(deg)) * 4.5
        else:
            assert dx < 0.1


@pytest.mark.parametrize("backend", BACKENDS)
def test_grounding_in_the_shallows(backend: str) -> None:
    sim = Simulator(beach(12.0), config=SimConfig(backend=backend))
    sim.reset(6.0, 3.0, 0.0, Mode.WATER)
    for _ in range(600):
        info = sim.step(1.0, 0.0)
        if info.grounding:
            break
    assert info.grounding
    assert info.wet and info.ground_contact
    assert math.hypot(sim.state().body.vx, sim.state().body.vy) < 0.05
    # Without a drive command the same robot is never "grounded".
    sim.reset(sim.state().body.x, 3.0, 0.0, Mode.WATER)
    assert not any(sim.step(0.0, 0.0).grounding for _ in range(80))


@pytest.mark.parametrize("backend", BACKENDS)
def test_collision_with_an_obstacle_cell_and_a_vessel(backend: str) -> None:
    obs = np.zeros((80, 80), np.uint8)
    obs[30:34, 50:53] = 1  # x 12.5 .. 13.25
    t = Terrain(np.full((80, 80), 0.5), 0.25, materials=np.full((80, 80), GRASS, np.uint8), obstacles=obs)
    sim = Simulator(t, config=SimConfig(backend=backend))
    sim.reset(9.0, 8.0, 0.0)
    hits = [sim.step(0.6, 0.0).collision for _ in range(100)]
    assert any(hits)
    first = hits.index(True)
    sim.reset(9.0, 8.0, 0.0)
    for _ in range(first + 1):
        sim.step(0.6, 0.0)
    assert sim.state().body.x == pytest.approx(12.5 - RobotParams().hull_length / 2, abs=0.06)

    water = Simulator(flat(-2.0, 80), config=SimConfig(backend=backend))
    water.set_vessels([VesselSpec.line(15.0, 10.0, math.pi, 1.0, 0.6)])
    water.reset(10.0, 10.0, 0.0, Mode.WATER)
    states = water.vessel_states()
    assert states.shape == (1, 6) and states[0, 0] == pytest.approx(15.0)
    hit_step = next(i for i in range(200) if water.step(0.0, 0.0).collision)
    assert (hit_step + 1) * 0.05 == pytest.approx(5.0 - 0.6 - 0.25, abs=0.06)
    vx = water.vessel_states()[0]
    assert vx[0] == pytest.approx(15.0 - (hit_step + 1) * 0.05, abs=1e-9)
    assert vx[2] == pytest.approx(-1.0) and vx[5] == 0.6


def test_rollover_on_a_too_steep_side_slope_ode() -> None:
    for deg, expect in ((25.0, False), (50.0, True)):
        sim = Simulator(ramp(deg, ASPHALT, 4.0, 0.5, along_y=True), config=SimConfig(backend="ode"))
        sim.reset(3.0, 6.0, 0.0, Mode.LAND)
        rolled = any(sim.step(0.3, 0.0).rollover for _ in range(40))
        assert rolled is expect


@pytest.mark.parametrize("backend", BACKENDS)
def test_current_drifts_a_floating_robot(backend: str) -> None:
    speed, direction = 1.0, -2.0
    sim = Simulator(flat(-2.0, 120, 0.5), config=SimConfig(backend=backend, current_speed=speed,
                                                            current_direction=direction))
    sim.reset(30.0, 30.0, 0.0, Mode.WATER)
    run(sim, 0.0, 0.0, 400)
    body = sim.state().body
    assert body.vx == pytest.approx(speed * math.cos(direction), abs=0.03)
    assert body.vy == pytest.approx(speed * math.sin(direction), abs=0.03)


@pytest.mark.parametrize("backend", BACKENDS)
def test_mode_switch_takes_the_reconfiguration_time_and_costs_energy(backend: str) -> None:
    p = RobotParams()
    sim = Simulator(flat(0.5), p, SimConfig(backend=backend))
    sim.reset(7.5, 7.5, 0.0, Mode.LAND)
    out = np.zeros(RECORD_SIZE)
    sim.step_into(out, 0.0, 0.0, int(Mode.WATER))
    assert out[FIELD["switched"]] == 1.0 and out[FIELD["target_mode"]] == 0.0
    assert out[FIELD["energy_step"]] == pytest.approx(p.reconfig_energy)
    n = round(p.reconfig_time / 0.05)
    modes = [out[FIELD["mode"]]]
    for _ in range(n - 1):
        sim.step_into(out, 0.0, 0.0, None)
        modes.append(out[FIELD["mode"]])
    assert modes[:-1] == [2.0] * (n - 1) and modes[-1] == 0.0  # water after exactly 1.5 s
    assert out[FIELD["time"]] == pytest.approx(p.reconfig_time)
    # A new request mid-way restarts the reconfiguration (and charges again).
    sim.step(0.0, 0.0, Mode.LAND)
    run(sim, 0.0, 0.0, 10)
    sim.step(0.0, 0.0, Mode.TRANSITION)
    st = sim.state().mode
    assert st.reconfig_remaining == pytest.approx(p.reconfig_time - 0.05)
    assert st.switch_count == 3
    assert sim.state().energy == pytest.approx(3 * p.reconfig_energy)


def _coast() -> Terrain:
    n = 120
    ix, iy = np.meshgrid(np.arange(n), np.arange(n))
    elev = -0.8 + 0.025 * ix + 0.1 * np.sin(0.3 * iy) * np.cos(0.2 * ix)
    mats = ((ix // 10 + iy // 15) % 8).astype(np.uint8)
    obs = np.zeros((n, n), np.uint8)
    obs[60:63, 80:83] = 1
    return Terrain(elev, 0.25, materials=mats, obstacles=obs)


@pytest.mark.parametrize("backend", BACKENDS)
def test_bitwise_determinism_and_batch_equals_singles(backend: str) -> None:
    t, n, steps = _coast(), 8, 100
    rng = np.random.default_rng(4)
    actions = rng.uniform(-1.2, 1.2, size=(steps, n, 2))
    modes = np.where(rng.random((steps, n)) < 0.1, rng.integers(0, 3, (steps, n)), -1)
    poses = np.column_stack([5.0 + 2.5 * np.arange(n), 10.0 + 1.5 * np.arange(n), 0.3 * np.arange(n)])
    start_modes = np.arange(n) % 3
    cfg = SimConfig(backend=backend)
    batch = BatchSimulator(t, n, config=cfg, threads=2)
    batch.sim(3).set_vessels([VesselSpec.turn(12.0, 14.0, 0.0, 0.8, 0.2, 0.7)])
    batch.reset(poses, start_modes, np.arange(n) + 100)
    recs = np.stack([batch.step(actions[k], modes[k]) for k in range(steps)])
    assert recs.shape == (steps, n, RECORD_SIZE)
    for i in range(n):
        single = Simulator(t, config=cfg)
        if i == 3:
            single.set_vessels([VesselSpec.turn(12.0, 14.0, 0.0, 0.8, 0.2, 0.7)])
        single.reset(*poses[i], Mode(start_modes[i]), seed=100 + i)
        out = np.zeros(RECORD_SIZE)
        mine = []
        for k in range(steps):
            m = int(modes[k, i])
            single.step_into(out, float(actions[k, i, 0]), float(actions[k, i, 1]), None if m < 0 else m)
            mine.append(out.copy())
        assert np.array_equal(np.stack(mine), recs[:, i], equal_nan=True), f"sim {i}"
    # Same batch again after a reset: the same bits.
    batch.reset(poses, start_modes, np.arange(n) + 100)
    again = np.stack([batch.step(actions[k], modes[k]) for k in range(steps)])
    assert np.array_equal(again, recs, equal_nan=True)


def test_step_into_matches_record_and_layout() -> None:
    sim = Simulator(flat(0.5), config=SimConfig(backend="planar"))
    sim.reset(7.5, 7.5, 0.0)
    out = np.zeros(RECORD_SIZE)
    sim.step_into(out, 0.5, 0.1)
    assert np.array_equal(out, sim.record(), equal_nan=True)
    assert len(RECORD_FIELDS) == RECORD_SIZE == len(set(RECORD_FIELDS))
    st = sim.state()
    assert out[FIELD["x"]] == st.body.x and out[FIELD["v_ref"]] == st.v_ref
    assert np.isnan(out[FIELD["goal_distance"]])
    sim.set_goal(8.0, 7.5)
    sim.step_into(out, 0.5, 0.0)
    assert out[FIELD["goal_distance"]] == pytest.approx(math.hypot(st.body.x - 8.0, st.body.y - 7.5), abs=0.05)


def test_command_law_and_robot_params() -> None:
    p = RobotParams()
    t = track_speeds(p, 0.5, 1.0, 1.5)
    half = 1.0 * p.skid_expansion * p.track_gauge / 2
    assert (t.left, t.right) == pytest.approx((0.5 - half, 0.5 + half))
    p.mass = 25.0
    assert p.draft() == pytest.approx(25.0 / (997.8 * 0.5 * 0.42))
    modes = p.modes
    assert [m.swim_efficiency for m in modes] == sorted((m.swim_efficiency for m in modes), reverse=True)
    p.set_mode_config(Mode.TRANSITION, ModeConfig(0.5, 0.5, 0.8))
    assert p.mode_config(Mode.TRANSITION).speed_cap == 0.8
    with pytest.raises(ValueError, match="skid_expansion"):
        q = RobotParams()
        q.skid_expansion = 0.5
        q.validate()


def test_mode_traction_per_ground() -> None:
    # eta = traction_efficiency (1 + fin_engagement (fin_gain - 1)) (x wet_soil_traction on wet soil)
    water, transition, land = RobotParams().modes
    assert transition.traction(1.48, False) == pytest.approx(0.85 * 1.48)
    assert transition.traction(1.17, True) == pytest.approx(0.85 * 1.17)
    assert land.traction(1.17, False) == pytest.approx(1.0) and land.traction(1.17, True) == pytest.approx(0.5)
    assert water.traction(1.48, True) == pytest.approx(0.5)
    c = ModeConfig(1.0, 0.8, 1.0, 1.5, fin_engagement=0.5, wet_soil_traction=0.6)
    assert c.traction(1.4, True) == pytest.approx(0.8 * 1.2 * 0.6)
    q = RobotParams()
    q.set_mode_config(Mode.LAND, ModeConfig(0.35, 1.0, 1.5, 1.0, wet_soil_traction=1.5))
    with pytest.raises(ValueError, match=r"modes\[land\]\.wet_soil_traction"):
        q.validate()


def test_bad_input_raises_value_error_naming_the_argument() -> None:
    t = flat(0.0, 20)
    with pytest.raises(ValueError, match="backend"):
        SimConfig(backend="bullet")
    with pytest.raises(ValueError, match="physics_dt"):
        SimConfig(physics_dt=0.03)
    sim = Simulator(t, config=SimConfig(backend="planar"))
    with pytest.raises(ValueError, match="v"):
        sim.step(float("nan"), 0.0)
    with pytest.raises(ValueError, match="omega"):
        sim.step(0.0, float("inf"))
    with pytest.raises(ValueError, match="mode"):
        sim.step(0.0, 0.0, 5)
    with pytest.raises(ValueError, match="out"):
        sim.step_into(np.zeros(RECORD_SIZE, np.float32), 0.0, 0.0)
    with pytest.raises(ValueError, match="out"):
        sim.step_into(np.zeros(RECORD_SIZE - 1), 0.0, 0.0)
    with pytest.raises(ValueError, match="mode"):
        sim.step(0.0, 0.0, 1.0)
    # numpy scalars are accepted (a gymnasium Discrete mode and a float32 Box action).
    sim.step(np.float32(0.1), np.float32(0.0), np.int64(2))
    sim.reset(5.0, 5.0)
    sim.step(3.0, -7.0)  # finite out-of-range values are clipped
    assert sim.state().v_ref == pytest.approx(RobotParams().accel_max * 0.05)
    batch = BatchSimulator(t, 3, config=SimConfig(backend="planar"))
    with pytest.raises(ValueError, match="actions"):
        batch.step(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="actions"):
        batch.step(np.array([[0.0, 0.0], [np.nan, 0.0], [0.0, 0.0]]))
    with pytest.raises(ValueError, match="modes"):
        batch.step(np.zeros((3, 2)), np.array([0, 1, 3]))
    with pytest.raises(ValueError, match="poses"):
        batch.reset(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="out"):
        batch.step_into(np.zeros((3, RECORD_SIZE + 1)), np.zeros((3, 2)))
    with pytest.raises(IndexError):
        batch.sim(3)
    with pytest.raises(ValueError, match="radius"):
        VesselSpec.line(0.0, 0.0, 0.0, 1.0, -1.0)


def test_batch_step_releases_the_gil() -> None:
    t = _coast()
    batch = BatchSimulator(t, 16, config=SimConfig(backend="ode"), threads=1)
    batch.reset(np.column_stack([np.full(16, 10.0), np.linspace(5, 25, 16), np.zeros(16)]))
    actions = np.tile([0.5, 0.2], (16, 1))
    started, done = threading.Event(), threading.Event()

    def work() -> None:
        started.set()
        for _ in range(40):
            batch.step(actions)
        done.set()

    th = threading.Thread(target=work)
    th.start()
    started.wait()
    count = 0
    while not done.is_set():
        count += 1
    th.join()
    # With the GIL held for every 16-robot ODE step this loop could hardly run at all.
    assert count > 10_000

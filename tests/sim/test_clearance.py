"""Pedestrians of recorded logs keep clear of the robot (mimic_core.sim.clearance)."""

import numpy as np
import pytest

from mimic_core.errors import ConfigError
from mimic_core.sim.clearance import PED_CLEARANCE_M, closest_approach, keep_clear, offsets, path_positions
from mimic_core.sim.driver import DT_NS, SimulatedDrive
from mimic_core.sim.scene import Pedestrian, Scene
from mimic_core.sim.simulate import SimConfig, build, log_seed
from mimic_core.sim.world import generate_scene


def _straight_drive(n: int, v: float, t0_ns: int, y: float = 0.0) -> SimulatedDrive:
    """A robot driving along +x at ``v`` m/s (stands still for v = 0)."""
    t = t0_ns + np.arange(n, dtype=np.int64) * DT_NS
    x = v * np.arange(n) * DT_NS * 1e-9
    z = np.zeros(n)
    return SimulatedDrive(
        t_ns=t,
        x=x,
        y=np.full(n, y),
        z=z,
        yaw=z,
        v=np.full(n, v),
        w=z,
        yaw_rec=z,
        w_rec=z,
        gps_idx=np.zeros(0, np.int64),
        gps_enu=np.zeros((0, 2)),
        gps_std=np.zeros(0),
    )


@pytest.fixture(scope="module")
def scene():
    return generate_scene(3, n_blocks=3, n_pedestrians=0)


def test_head_on_walker_steps_aside_smoothly(scene):
    # walks along -x through the robot's path; the robot drives along +x at 1.2 m/s
    scene.pedestrians = [Pedestrian(path=[(30.0, 0.05), (-10.0, 0.05)], speed=1.2, phase=0.0)]
    traj = _straight_drive(600, 1.2, scene.t0_ns)
    assert closest_approach(scene, traj)[0] < 0.1
    assert keep_clear(scene, traj) >= 1
    assert closest_approach(scene, traj)[0] >= PED_CLEARANCE_M
    t = np.arange(0, 30, 0.01)
    off = offsets(scene.pedestrians[0], t)
    assert np.allclose(off[:, 0], 0.0, atol=1e-9)  # sideways only (perpendicular to where it walks)
    assert np.abs(off[:, 1]).max() <= PED_CLEARANCE_M + 0.1
    speed = np.hypot(*np.diff(off, axis=0).T) / 0.01
    assert speed.max() < 0.8  # a walking person's sideways pace, no jumps
    assert np.abs(off[0]).max() == 0 and np.abs(off[-1]).max() == 0  # back on its path after the encounter


def test_standing_person_on_the_path_steps_out_of_the_way(scene):
    scene.pedestrians = [Pedestrian(path=[(12.0, -0.1)], speed=0.0, phase=0.0, kind="standing")]
    traj = _straight_drive(600, 1.2, scene.t0_ns)
    keep_clear(scene, traj)
    assert closest_approach(scene, traj)[0] >= PED_CLEARANCE_M
    ((t0, t1, ramp, dx, dy),) = scene.pedestrians[0].detours
    assert dx == pytest.approx(0.0, abs=1e-9) and dy < 0  # across the robot's heading, away from it


def test_people_clear_of_the_robot_need_no_detour(scene):
    scene.pedestrians = [Pedestrian(path=[(30.0, 2.0), (-10.0, 2.0)], speed=1.2, phase=0.0)]
    traj = _straight_drive(600, 1.2, scene.t0_ns)
    assert keep_clear(scene, traj) == 0 and scene.pedestrians[0].detours == []
    assert "detours" not in scene.pedestrians[0].to_dict()  # scenes without them serialise as before


def test_vectorised_positions_match_the_scalar_state():
    p = Pedestrian(
        path=[(0.0, 0.0), (4.0, 0.0), (4.0, 3.0)],
        speed=1.1,
        phase=2.5,
        detours=[[3.0, 5.0, 1.5, 0.2, -0.7], [4.0, 4.5, 1.0, -0.1, 0.3]],
    )
    t = np.linspace(-2.0, 20.0, 301)
    xy, hd = path_positions(p, t)
    want = np.array([p.state(tt) for tt in t])
    np.testing.assert_allclose(xy + offsets(p, t), want[:, :2], atol=1e-9)
    np.testing.assert_allclose(np.cos(hd - want[:, 2]), 1.0, atol=1e-9)
    with pytest.raises(ConfigError):
        Pedestrian(path=[(0.0, 0.0)], speed=0.0, phase=0.0, detours=[[2.0, 1.0, 1.0, 0.0, 0.0]])


def test_recorded_logs_keep_every_pedestrian_clear_and_rerender_the_same():
    """Log 2 of seed 11 had a person walking through the robot (0.09 m from its centre) before."""
    scene, traj = build(SimConfig(seconds=60.0, seed=log_seed(11, 2)))
    assert sum(len(p.detours) for p in scene.pedestrians) >= 1
    assert closest_approach(scene, traj).min() >= PED_CLEARANCE_M - 1e-9
    again = Scene.from_json(scene.to_json())  # the detours travel with the scene stored in the log
    for t_ns in traj.t_ns[::37]:
        np.testing.assert_array_equal(again.pedestrian_states(int(t_ns)), scene.pedestrian_states(int(t_ns)))
    # deterministic
    scene2, _ = build(SimConfig(seconds=60.0, seed=log_seed(11, 2)))
    assert [p.to_dict() for p in scene2.pedestrians] == [p.to_dict() for p in scene.pedestrians]

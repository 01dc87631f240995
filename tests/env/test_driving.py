"""The driving environment against hand-worked cases: the bicycle's steps, its inverse,
the lidar, and the episode ending on a collision or off the road."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cftraj.data.windows import WindowSpec
from cftraj.env.driving import DrivingSim, EnvConfig, lidar
from cftraj.env.expert import expert_demonstrations
from cftraj.env.kinematics import bicycle_step, invert_bicycle
from cftraj.errors import CftrajError
from tests.env._scenes import lane_windows, window_set

try:  # the environments need the rl extra; the simulation and its maths do not
    from cftraj.env.vec_env import DrivingEnv, DrivingVecEnv
except ImportError:  # pragma: no cover - without the rl extra
    DrivingEnv = DrivingVecEnv = None  # type: ignore[assignment, misc]

needs_rl = pytest.mark.skipif(DrivingEnv is None, reason="needs the rl extra")


def test_bicycle_steps_by_hand() -> None:
    # 10 m/s along +x, 2 m/s² for 0.1 s, no steering: 10.2 m/s, 1.02 m further.
    pos, heading, speed = bicycle_step(
        np.zeros(2), np.array(0.0), np.array(10.0), np.array(2.0), np.array(0.0), 2.5, 0.1
    )
    assert np.allclose(pos, [1.02, 0.0]) and heading == 0.0 and math.isclose(speed, 10.2)
    # tan(steer) = 0.25 on a 2.5 m wheelbase at 10 m/s turns 10 * 0.25 / 2.5 = 1 rad/s.
    steer = math.atan(0.25)
    pos, heading, speed = bicycle_step(
        np.zeros(2), np.array(0.0), np.array(10.0), np.array(0.0), np.array(steer), 2.5, 0.1
    )
    assert math.isclose(heading, 0.1)
    assert np.allclose(pos, [math.cos(0.1), math.sin(0.1)])
    # Braking never reverses.
    _, _, speed = bicycle_step(
        np.zeros(2), np.array(0.0), np.array(1.0), np.array(-50.0), np.array(0.0), 2.5, 0.1
    )
    assert speed == 0.0


def test_inverted_actions_replay_the_recorded_track() -> None:
    dt, wheelbase = 0.2, 2.7
    t = np.arange(12) * dt
    # A car speeding up through a gentle left curve (an arc of growing heading).
    heading = 0.05 * t**2
    speed = 12 + 0.8 * t
    step = np.stack([np.cos(heading), np.sin(heading)], -1) * (speed * dt)[:, None]
    pos = np.cumsum(step, 0)
    hd, sp, accel, steer, ok = invert_bicycle(pos, np.ones(12, bool), dt, wheelbase)
    assert ok.all()
    p, h, v = pos[1], hd[0], sp[0]
    for k in range(len(accel)):
        p, h, v = bicycle_step(p, h, v, accel[k], steer[k], wheelbase, dt)
        assert np.allclose(p, pos[k + 2], atol=1e-9)
    # By hand: the speed gains 0.8 m/s² * 0.2 s per step.
    assert np.allclose(accel, 0.8)


def test_lidar_by_hand() -> None:
    # A 4 x 2 m box 10 m ahead, closing at 15 m/s; four beams: ahead, left, behind, right.
    def scan(box_heading: float) -> tuple[np.ndarray, np.ndarray]:
        return lidar(
            np.zeros((1, 2)),
            np.zeros(1),
            np.array([[10.0, 0.0]]),
            np.array([[[10.0, 0.0]]]),
            np.array([[box_heading]]),
            np.array([[4.0]]),
            np.array([[2.0]]),
            np.array([[[-5.0, 0.0]]]),
            np.ones((1, 1), bool),
            4,
            50.0,
        )

    rng, rate = scan(0.0)
    assert np.allclose(rng, [[8.0, 50.0, 50.0, 50.0]])
    assert np.allclose(rate, [[-15.0, 0.0, 0.0, 0.0]])
    rng, _ = scan(math.pi / 2)  # turned across the road: its side is 1 m nearer
    assert np.allclose(rng[0, 0], 9.0)


def _collision_windows() -> tuple:
    """An ego at 10 m/s along +x from x = 0, a parked car (not focal) centred at x = 6:
    both 4.5 m long, so 1.5 m apart; 0.1 s steps."""
    spec = WindowSpec(dt=0.1, n_hist=3, n_fut=5)
    t = np.arange(-2, 6) * 0.1
    ego = np.stack([10 * t, np.zeros_like(t)], -1)
    parked = np.tile([6.0, 0.0], (8, 1))
    valid = np.ones((2, 8), bool)
    valid[1, 0] = False  # not present over the whole window: never the ego
    return window_set(np.stack([ego, parked]), valid, np.array([0, 2]), spec), spec


@needs_rl
def test_episode_ends_on_the_collision_worked_by_hand() -> None:
    # Without acting: 1 m per step; after one step 0.5 m apart, after two overlapping.
    ws, _ = _collision_windows()
    env = DrivingEnv(ws, EnvConfig())
    obs, _ = env.reset(seed=0)
    assert obs.shape == env.observation_space.shape
    # The parked car is dead ahead: beam 0, from the ego's centre, meets its rear at
    # 6 - 2.25 = 3.75 m, closing at 10 m/s.
    assert math.isclose(obs[5] * 50.0, 3.75, rel_tol=1e-5)
    assert math.isclose(obs[5 + 20] * 30.0, -10.0, rel_tol=1e-5)
    _, _, terminated, truncated, info = env.step(np.zeros(2, np.float32))
    assert not terminated and not truncated and info["event"] is None
    _, _, terminated, truncated, info = env.step(np.zeros(2, np.float32))
    assert terminated and not truncated and info["event"] == "collision"


@needs_rl
def test_vectorised_episodes_end_and_restart() -> None:
    ws, _ = _collision_windows()
    env = DrivingVecEnv(ws, EnvConfig(), n_scenes=3)
    env.reset()
    for _ in range(2):
        obs, _, dones, infos = env.step(np.zeros((3, 2)))
    assert dones.all() and env.events["collision"] == 3
    assert all(i["event"] == "collision" and not i["TimeLimit.truncated"] for i in infos)
    # The scenes restarted (the parked car 3.75 m ahead again), while the terminal
    # observation saw it 2 m nearer.
    assert np.allclose(obs[:, 5] * 50.0, 3.75, rtol=1e-5)
    assert np.allclose([i["terminal_observation"][5] * 50.0 for i in infos], 1.75, rtol=1e-5)


@needs_rl
def test_without_termination_a_collision_is_bootstrapped_like_the_horizon() -> None:
    ws, _ = _collision_windows()
    env = DrivingVecEnv(ws, EnvConfig(), n_scenes=3, terminate=False)
    env.reset()
    for _ in range(2):
        _, _, dones, infos = env.step(np.zeros((3, 2)))
    assert dones.all() and env.events["collision"] == 3  # still counted and named
    assert all(i["event"] == "collision" and i["TimeLimit.truncated"] for i in infos)


def test_leaving_the_road_worked_by_hand() -> None:
    # The road is three recorded points on the x axis, the margin 2.5 m: at 10 m/s in
    # 0.1 s steps the ego is 1, 2, then 3 m past the last one, off the road at step 3.
    pos = np.zeros((1, 1, 6, 2))
    pos[0, 0, :, 0] = np.arange(-2, 4) * 1.0
    sim = DrivingSim(
        pos,
        np.ones((1, 1, 6), bool),
        np.array([[[4.5, 1.8]]]),
        np.ones((1, 1), bool),
        3,
        0.1,
        EnvConfig(road_margin=2.5),
        road=pos[0, 0, :3][None],
        road_valid=np.ones((1, 3), bool),
    )
    zero = np.zeros(1, np.int64)
    off = []
    for _ in range(3):
        sim.step(np.zeros((1, 1, 2)))
        off.append(bool(sim.events(zero, zero)[1][0]))
    assert off == [False, False, True]
    assert np.allclose(sim.state_pos[0, 0], [3.0, 0.0])


def test_a_controlled_agent_needs_two_observed_points() -> None:
    valid = np.ones((1, 1, 6), bool)
    valid[0, 0, 1] = False
    with pytest.raises(CftrajError, match="last two observed points"):
        DrivingSim(
            np.zeros((1, 1, 6, 2)),
            valid,
            np.zeros((1, 1, 2)),
            np.ones((1, 1), bool),
            3,
            0.1,
            EnvConfig(),
        )


def test_demonstrations_are_the_recorded_actions() -> None:
    ws = lane_windows(6)
    cfg = EnvConfig()
    demos = expert_demonstrations(ws, cfg, 100, all_agents=False)
    # Every focal car, every future step; no car on these lanes collides.
    assert len(demos.obs) == ws.num_focal * ws.spec.n_fut
    assert demos.dones.sum() == demos.episodes == ws.num_focal
    assert demos.events == {"collision": 0, "offroad": 0}
    # Straight lanes: no steering, and the accelerations the tracks were drawn with.
    assert np.allclose(demos.acts[:, 1], 0.0, atol=1e-6)
    assert np.all(np.abs(demos.acts[:, 0] * cfg.accel_max) <= 0.5 + 1e-4)
    joint = expert_demonstrations(ws, cfg, 100, all_agents=True)
    assert len(joint.obs) == len(demos.obs) and joint.episodes == ws.num_windows


@needs_rl
@pytest.mark.filterwarnings("ignore:.*Box observation space.*")
def test_the_single_scene_environment_passes_gymnasiums_checker() -> None:
    from gymnasium.utils.env_checker import check_env

    check_env(DrivingEnv(lane_windows(5), EnvConfig()), skip_render_check=True)

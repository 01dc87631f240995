"""The driving simulation as environments: a vectorised one for training, a single one
for anything that speaks gymnasium.

:class:`DrivingVecEnv` (a stable-baselines3 ``VecEnv``) runs ``n_scenes`` windows
drawn from a :class:`~cftraj.data.windows.WindowSet` at once, ``agents_per_scene`` of
each one's focal agents controlled; every controlled agent is one of its
``n_scenes * agents_per_scene`` environments.  GAIL-GRU controls one agent per scene
(the others replay their recorded futures); PS-GAIL several, all driven by the one
shared policy.  An episode starts at a window's last observed step and lasts its
future horizon; it ends early, for the whole scene, when a controlled agent collides
or leaves the road.  The agent that did is *terminated*; the scene's other controlled
agents are *truncated* (``TimeLimit.truncated``, so their values are bootstrapped), as
are all of them at the horizon; with ``terminate=False`` the agent that collided or left
the road is truncated too, so that ending costs it nothing a continued episode would have
earned (under a reward that is never negative, such as GAIL's, ending an episode is
otherwise a loss the policy learns to avoid by slowing down).  Each ending is counted
in :attr:`DrivingVecEnv.events` and named in the ``event`` of the agents' ``info``.  The
scene is then replaced by a new window.

:class:`DrivingEnv` is the same for one scene and one agent, a ``gymnasium.Env``.
Needs the ``rl`` extra (gymnasium, stable-baselines3).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from cftraj.data.windows import WindowSet
from cftraj.env.driving import DrivingSim, EnvConfig
from cftraj.env.scenes import ScenePool
from cftraj.errors import CftrajError

__all__ = ["DrivingEnv", "DrivingVecEnv", "spaces"]


def spaces(config: EnvConfig) -> tuple[gym.spaces.Box, gym.spaces.Box]:
    """The observation space ``(obs_dim,)`` and the action space ``[-1, 1]^2``
    (acceleration and steering as fractions of their bounds)."""
    obs = gym.spaces.Box(-np.inf, np.inf, (config.obs_dim,), np.float32)
    act = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    return obs, act


class DrivingVecEnv(VecEnv):
    """``n_scenes`` scenes, ``agents_per_scene`` controlled agents each (module
    docstring).  Rewards are 0: GAIL replaces them with the discriminator's.

    Args:
        ws: the windows scenes are drawn from.
        config: the simulation's settings.
        n_scenes: scenes run at once.
        agents_per_scene: controlled agents per scene.
        seed: seed of the draws.
        focal_only: control only agents recorded over the whole window (else any
            with two observed points; see :class:`ScenePool`).
    """

    def __init__(
        self,
        ws: WindowSet,
        config: EnvConfig,
        n_scenes: int,
        agents_per_scene: int = 1,
        seed: int = 0,
        focal_only: bool = True,
        terminate: bool = True,
    ) -> None:
        if n_scenes < 1:
            raise CftrajError(f"n_scenes must be >= 1, got {n_scenes}")
        self.pool = ScenePool(ws, config, agents_per_scene, focal_only)
        self.n_scenes, self.per_scene = n_scenes, agents_per_scene
        self.terminate = terminate
        self.rng = np.random.default_rng(seed)
        self.events = {"collision": 0, "offroad": 0, "horizon": 0}
        obs, act = spaces(config)
        self.render_mode = None
        super().__init__(n_scenes * agents_per_scene, obs, act)
        self._scene = np.repeat(np.arange(n_scenes), agents_per_scene)
        self._actions = np.zeros((self.num_envs, 2))
        self.sim, self.slots = self.pool.draw(n_scenes, self.rng)

    def _agent(self) -> np.ndarray:
        return self.slots.reshape(-1)

    def reset(self) -> np.ndarray:
        self.sim, self.slots = self.pool.draw(self.n_scenes, self.rng)
        return self.sim.observe(self._scene, self._agent())

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, 2)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        sim, scene, agent = self.sim, self._scene, self._agent()
        act = np.zeros((sim.num_scenes, sim.num_agents, 2))
        act[scene, agent] = self._actions
        sim.step(act)
        collided, offroad = sim.events(scene, agent)
        own = collided | offroad
        crashed = own.reshape(self.n_scenes, self.per_scene).any(-1)
        done_scene = crashed | (sim.t >= sim.n_fut)
        obs = sim.observe(scene, agent)
        dones = done_scene[scene]
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        ended = np.flatnonzero(done_scene)
        if len(ended):
            first = np.where(collided, "collision", np.where(offroad, "offroad", "horizon"))
            for e in np.flatnonzero(dones):  # the API wants one dict per environment
                infos[e] = {
                    "terminal_observation": obs[e].copy(),
                    "TimeLimit.truncated": not (own[e] and self.terminate),
                    "event": str(first[e]) if own[e] else "horizon",
                }
            self.events["collision"] += int(collided.sum())
            self.events["offroad"] += int((offroad & ~collided).sum())
            self.events["horizon"] += int((~crashed[ended]).sum())
            fresh, slots = self.pool.draw(len(ended), self.rng)
            sim.replace_scenes(ended, fresh)
            self.slots[ended] = slots
            envs = np.flatnonzero(dones)
            obs[envs] = sim.observe(scene[envs], self._agent()[envs])
        return obs, np.zeros(self.num_envs, np.float32), dones, infos

    def close(self) -> None:
        pass

    # The remaining VecEnv API addresses sub-environments this class does not have.
    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        if not hasattr(self, attr_name):
            raise AttributeError(attr_name)
        return [getattr(self, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: Any = None, **kwargs: Any
    ) -> list[Any]:
        raise CftrajError(f"DrivingVecEnv has no sub-environments to call {method_name!r} on")

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(self._get_indices(indices))

    def _get_indices(self, indices: Any) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        return [indices] if isinstance(indices, int) else list(indices)


class DrivingEnv(gym.Env):
    """One scene, one controlled agent (GAIL-GRU's setting) as a ``gymnasium.Env``:
    ``terminated`` on a collision or leaving the road, ``truncated`` at the horizon,
    ``info["event"]`` naming which."""

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, ws: WindowSet, config: EnvConfig) -> None:
        self.pool = ScenePool(ws, config, 1)
        self.observation_space, self.action_space = spaces(config)
        self.sim: DrivingSim | None = None
        self._ego = np.zeros(1, dtype=np.int64)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.sim, slots = self.pool.draw(1, self.np_random)
        self._ego = slots[:, 0]
        return self.sim.observe(np.zeros(1, np.int64), self._ego)[0], {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self.sim is None:
            raise CftrajError("call reset() before step()")
        zero = np.zeros(1, np.int64)
        act = np.zeros((1, self.sim.num_agents, 2))
        act[0, self._ego[0]] = action
        self.sim.step(act)
        collided, offroad = self.sim.events(zero, self._ego)
        terminated = bool(collided[0] or offroad[0])
        truncated = not terminated and bool(self.sim.t[0] >= self.sim.n_fut)
        event = "collision" if collided[0] else "offroad" if offroad[0] else None
        info = {"event": event or ("horizon" if truncated else None)}
        return self.sim.observe(zero, self._ego)[0], 0.0, terminated, truncated, info

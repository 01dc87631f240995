"""GAIL-GRU (Kuefler et al. 2017) and PS-GAIL (Bhattacharyya et al. 2018): a driving
policy learned by generative adversarial imitation, predicting by rolling it out.

Both learn a recurrent (GRU) Gaussian policy over the driving environment of
:mod:`cftraj.env`: a discriminator tells the recorded drivers' (observation, action)
pairs from the policy's, and the policy is trained by recurrent PPO on the
discriminator's reward (:mod:`cftraj.train.gail`, with ``imitation``'s GAIL and
sb3-contrib's RecurrentPPO).  GAIL-GRU controls one vehicle per scene while the others
replay their recorded futures; PS-GAIL controls several with the one policy, its
parameters shared across agents.

Prediction rolls the policy out from each row's last observed state over the horizon,
at the data's time step, in a scene built from the batch alone: the rows that are not
driven follow their constant-velocity extrapolation (their futures are what is being
predicted).  GAIL-GRU drives each row in its own copy of its window; PS-GAIL drives all
of a window's rows together.  ``mean`` is the rollout of the policy's mean action,
``samples`` the sampling config's ``samples`` rollouts of sampled actions (seeded by its
``seed`` and the batch's first window).  A row without its last two observed points has no speed to
start from and is extrapolated at constant velocity.

The networks need the ``rl`` extra (stable-baselines3, sb3-contrib, imitation); they are
imported when a model is built, so the rest of cftraj works without it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import torch
from torch import Tensor, nn

from cftraj.data.batch import SceneBatch
from cftraj.env.driving import DrivingSim, EnvConfig
from cftraj.errors import CftrajError
from cftraj.models.base import register_model
from cftraj.models.learned import LearnedPredictor, ModelContext, ModelOutput
from cftraj.sampling import SamplingConfig, SamplingSupport

__all__ = ["GAILConfig", "GAILGRU", "GAILPredictor", "PSGAIL", "require_rl"]


def require_rl() -> None:
    """Refuse clearly when the ``rl`` extra is missing."""
    try:
        import imitation  # noqa: F401
        import sb3_contrib  # noqa: F401
    except ImportError as exc:
        raise CftrajError(
            f"the GAIL models need the rl extra ({exc.name} is not installed): "
            "pip install 'cftraj[rl]'"
        ) from None


@dataclass
class GAILConfig:
    """GAIL-GRU and PS-GAIL hyperparameters.

    Attributes:
        n_beams, max_range, accel_max, steer_max, wheelbase_ratio, road_margin: the
            environment's (:class:`~cftraj.env.driving.EnvConfig`): lidar rays and
            metres, action bounds (m/s², radians), wheelbase per metre of length, metres
            off the recorded traffic that count as leaving the road.
        gru_dim: the policy's (and the value function's) GRU state width.
        hidden_dim: width of the MLP layer after each GRU.
        log_std_init: initial log standard deviation of the Gaussian acceleration
            (of the action scaled to [-1, 1]): -2.5, narrower than the recorded
            drivers' spread (1.6 m/s²), so that the policy's mean, which predictions
            roll out, has to carry their behaviour (docs/gail.md).
        steer_log_std_init: the same for the steering angle, -4.5: nine tenths of the
            recorded steering lie within 0.003 rad on the synthetic benchmark, and a
            spread as wide as the acceleration's sends most training episodes off the
            road.
        n_scenes: scenes simulated at once while training.
        agents_per_scene: controlled agents per training scene (1 for GAIL-GRU).
        n_steps: environment steps per controlled agent in each PPO rollout.
        ppo_batch_size, ppo_epochs, ppo_lr, gamma, gae_lambda, clip_range, ent_coef:
            recurrent PPO's minibatch (transitions), passes per rollout, Adam rate,
            discount, GAE lambda, clipping and entropy bonus.
        disc_hidden: width of the discriminator's two hidden layers.
        disc_lr: the discriminator's Adam rate.
        demo_batch_size: expert (and policy) transitions per discriminator update.
        disc_updates: discriminator updates per round (one round = one PPO rollout
            and update).
        demo_windows: windows whose recorded futures become demonstrations.
        terminate: whether a training episode that ends in a collision or off the road
            is terminal for the agent that caused it (the papers'); False bootstraps its
            value as at the horizon.  GAIL's reward, -log(1 - D), is never negative, so
            a terminal ending forfeits reward and the policy learns to avoid it by
            driving slower than the recorded drivers (docs/gail.md).
        val_windows: validation windows whose rollout ADE selects the kept weights.
    """

    n_beams: int = 20
    max_range: float = 50.0
    accel_max: float = 5.0
    steer_max: float = 0.5
    wheelbase_ratio: float = 0.6
    road_margin: float = 5.0
    gru_dim: int = 64
    hidden_dim: int = 64
    log_std_init: float = -2.5
    steer_log_std_init: float = -4.5
    n_scenes: int = 16
    agents_per_scene: int = 1
    n_steps: int = 64
    ppo_batch_size: int = 256
    ppo_epochs: int = 4
    ppo_lr: float = 3e-4
    gamma: float = 0.95
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    disc_hidden: int = 64
    disc_lr: float = 3e-4
    demo_batch_size: int = 512
    disc_updates: int = 2
    demo_windows: int = 500
    val_windows: int = 128
    terminate: bool = True

    def __post_init__(self) -> None:
        self.env()  # the environment's own checks
        counts = (
            "gru_dim",
            "hidden_dim",
            "n_scenes",
            "agents_per_scene",
            "n_steps",
            "ppo_batch_size",
            "ppo_epochs",
            "disc_hidden",
            "demo_batch_size",
            "disc_updates",
            "demo_windows",
            "val_windows",
        )
        for name in counts:
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not (self.ppo_lr > 0 and self.disc_lr > 0):
            raise ValueError("ppo_lr and disc_lr must be positive")
        if not (0 < self.gamma <= 1 and 0 < self.gae_lambda <= 1 and self.clip_range > 0):
            raise ValueError("gamma and gae_lambda must be in (0, 1], clip_range > 0")
        if self.ent_coef < 0:
            raise ValueError(f"ent_coef must be >= 0, got {self.ent_coef}")
        if self.n_steps * self.n_scenes * self.agents_per_scene < self.demo_batch_size:
            raise ValueError(
                "a rollout (n_steps * n_scenes * agents_per_scene transitions) must hold at "
                f"least demo_batch_size ({self.demo_batch_size}) for the discriminator"
            )

    def env(self) -> EnvConfig:
        """The environment these settings describe."""
        return EnvConfig(
            n_beams=self.n_beams,
            max_range=self.max_range,
            accel_max=self.accel_max,
            steer_max=self.steer_max,
            wheelbase_ratio=self.wheelbase_ratio,
            road_margin=self.road_margin,
        )


class GAILPredictor(LearnedPredictor):
    """The policy (``policy``, sb3-contrib's recurrent actor-critic with GRUs) and the
    discriminator (``discriminator``, imitation's reward network), and the rollouts
    that predict (module docstring).  Trained by :mod:`cftraj.train.gail`."""

    Config = GAILConfig
    config: GAILConfig
    sampling = SamplingConfig(samples=6)
    sampling_support = SamplingSupport(
        frozenset({"samples", "seed"}), "it rolls out sampled actions of its policy", min_samples=1
    )
    monitor = "ade"
    extra = "rl"
    extra_modules = ("imitation", "sb3_contrib")
    #: Whether the policy drives all of a window's agents together (PS-GAIL).
    shared: ClassVar[bool] = False

    def __init__(self, config: GAILConfig, context: ModelContext) -> None:
        super().__init__(config, context)
        if not self.shared and config.agents_per_scene != 1:
            raise ValueError(
                f"{self.name} controls one vehicle per scene (the others replay): "
                f"agents_per_scene must be 1, got {config.agents_per_scene}"
            )
        if context.n_hist < 2:
            raise ValueError("the GAIL models need two observed points (a speed and heading)")
        require_rl()
        from imitation.rewards.reward_nets import BasicRewardNet
        from imitation.util.networks import RunningNorm

        from cftraj.env.vec_env import spaces
        from cftraj.models.components.recurrent_policy import GRUActorCriticPolicy

        obs_space, act_space = spaces(config.env())
        # sb3 moves its modules with .to(device), which a meta tensor refuses: the
        # networks are small, so they are built on the CPU whatever the default device.
        with torch.device("cpu"):
            self.policy = GRUActorCriticPolicy(
                obs_space, act_space, lambda _: config.ppo_lr, **self.policy_kwargs()
            )
            self.discriminator: nn.Module = BasicRewardNet(
                obs_space,
                act_space,
                normalize_input_layer=RunningNorm,
                hid_sizes=(config.disc_hidden, config.disc_hidden),
            )
            # sb3 starts every action's log std at one value; steering gets its own.
            self.policy.log_std.data[1] = config.steer_log_std_init

    def policy_kwargs(self) -> dict[str, Any]:
        """The policy's construction arguments (RecurrentPPO's ``policy_kwargs``)."""
        c = self.config
        return {
            "lstm_hidden_size": c.gru_dim,
            "net_arch": {"pi": [c.hidden_dim], "vf": [c.hidden_dim]},
            "log_std_init": c.log_std_init,
            "ortho_init": True,
        }

    def forward(self, batch: SceneBatch) -> ModelOutput:
        gen = torch.Generator()
        first = int(batch.window_index[0]) if batch.num_windows else 0
        gen.manual_seed(self.sampling.seed * 1_000_003 + first)
        futures = self.rollout(batch, self.sampling.samples, gen)
        return ModelOutput(mean=futures[:, 0], samples=futures[:, 1:])

    def loss(self, batch: SceneBatch, out: ModelOutput) -> dict[str, Tensor]:
        raise CftrajError(f"{self.name} is trained by imitation (cftraj.train.gail), not a loss")

    @torch.no_grad()
    def rollout(self, batch: SceneBatch, k: int, generator: torch.Generator) -> Tensor:
        """``(N, 1 + k, F, 2)`` futures, absolute metres: the mean-action rollout first,
        then ``k`` sampled ones (module docstring)."""
        n_fut, n_hist = self.context.n_fut, batch.hist.shape[1]
        hist = batch.hist.double().cpu().numpy()
        ok = batch.hist_valid.cpu().numpy()
        last, prev = hist[:, -1], hist[:, -2]
        start = ok[:, -1] & ok[:, -2]
        step = np.where(start[:, None], last - prev, 0.0)
        cv = last[:, None] + np.arange(1, n_fut + 1)[None, :, None] * step[:, None]
        track = np.concatenate([hist, cv], 1)  # (N, H + F, 2)
        track_ok = np.concatenate([ok, np.repeat(ok[:, -1:], n_fut, 1)], 1)
        win, slot = batch.window.cpu().numpy(), batch.slot().cpu().numpy()
        b, a = batch.num_windows, batch.max_agents
        pos = np.zeros((b, a, n_hist + n_fut, 2))
        valid = np.zeros((b, a, n_hist + n_fut), dtype=bool)
        extent = np.zeros((b, a, 2))
        pos[win, slot], valid[win, slot] = track, track_ok
        extent[win, slot] = batch.extent.double().cpu().numpy()
        rows = np.flatnonzero(start)
        if self.shared:  # one scene per window, every startable row driven
            scene_of = win[rows]
            n_scenes = b
        else:  # one scene per startable row, itself driven
            scene_of = np.arange(len(rows))
            n_scenes = len(rows)
        copies = 1 + k
        scene_win = win[rows] if not self.shared else np.arange(b)
        controlled = np.zeros((n_scenes, a), dtype=bool)
        controlled[scene_of, slot[rows]] = True
        rep = np.tile(scene_win, copies)
        sim = DrivingSim(
            pos[rep],
            valid[rep],
            extent[rep],
            np.tile(controlled, (copies, 1)),
            n_hist,
            batch.dt,
            self.config.env(),
        )
        c_scene = (np.arange(copies)[:, None] * n_scenes + scene_of[None]).reshape(-1)
        c_agent = np.tile(slot[rows], copies)
        sampled = torch.from_numpy(np.repeat(np.arange(copies) > 0, len(rows)))[:, None]
        out = self._drive(sim, c_scene, c_agent, sampled, n_fut, generator)  # (C, F, 2)
        futures = np.repeat(cv[:, None], copies, 1)
        futures[rows] = out.reshape(copies, len(rows), n_fut, 2).transpose(1, 0, 2, 3)
        return torch.from_numpy(futures).to(batch.hist.dtype).to(batch.hist.device)

    def _drive(
        self,
        sim: DrivingSim,
        scene: np.ndarray,
        agent: np.ndarray,
        sampled: Tensor,
        n_fut: int,
        generator: torch.Generator,
    ) -> np.ndarray:
        """Drive agents ``(scene, agent)`` ``(C,)`` for ``n_fut`` steps; ``sampled``
        ``(C, 1)`` bool: sample actions (else the mean).  ``(C, n_fut, 2)`` positions."""
        policy = self.policy
        was_training = policy.training
        policy.set_training_mode(False)
        n, device = len(scene), policy.device
        state = policy.initial_state(n, device)
        starts = torch.ones(n, device=device)
        sampled = sampled.to(device)
        path = np.zeros((n, n_fut, 2))
        try:
            for t in range(n_fut):
                obs = torch.from_numpy(sim.observe(scene, agent)).to(device)
                dist, state = policy.get_distribution(obs, state, starts)
                normal = dist.distribution
                noise = torch.randn(normal.mean.shape, generator=generator).to(device)
                act = torch.where(sampled, normal.mean + normal.stddev * noise, normal.mean)
                full = np.zeros((sim.num_scenes, sim.num_agents, 2))
                full[scene, agent] = act.clamp(-1, 1).double().cpu().numpy()
                sim.step(full)
                path[:, t] = sim.state_pos[scene, agent]
                starts = torch.zeros(n, device=device)
        finally:
            policy.set_training_mode(was_training)
        return path


@register_model("gail-gru")
class GAILGRU(GAILPredictor):
    """GAIL-GRU: one vehicle per scene driven by the policy, the others replaying."""

    shared = False


@register_model("ps-gail")
class PSGAIL(GAILPredictor):
    """PS-GAIL: every controlled vehicle driven by the one shared policy."""

    shared = True

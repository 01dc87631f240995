"""``cftraj train gail-gru`` / ``ps-gail``: adversarial imitation in the driving
environment, into the same run folder as every other model.

One *round* is one recurrent-PPO rollout and update of the policy on the
discriminator's reward (``imitation``'s GAIL, sb3-contrib's RecurrentPPO, the
environment :class:`~cftraj.env.vec_env.DrivingVecEnv`) followed by ``disc_updates``
updates of the discriminator on expert and policy transitions.  The budget is
``train.max_steps`` rounds (and ``train.max_time``); every ``train.val_every_steps``
rounds the policy's mean rollouts are scored on validation windows (ADE, metres), the
weights with the best score are kept, and ``checkpoints/last.pt`` is written: running
the same command again resumes from it.  The run folder::

    config.yaml, run.json       as for every model (cftraj.train.folder)
    checkpoints/last.pt         networks, optimisers, counters and RNG states: plain
                                tensors and numbers, loaded with weights_only=True
    logs/version_N/metrics.csv  per round: disc_loss, disc_acc, policy_loss (minus the
                                policy's mean discriminator reward), the rollouts'
                                collision and off-road rates; val_ade per validation
    model.safetensors, model.json   the kept weights, written last

Settings of ``train:`` that only batch-trained models use (``lr``, ``batch_size``,
schedules, EMA) are ignored here; the optimisers' settings are the model's.
"""

from __future__ import annotations

import csv
import math
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from cftraj.data.batch import collate_windows
from cftraj.data.windows import WindowSet
from cftraj.errors import CftrajError
from cftraj.io import atomic_path, write_json_atomic
from cftraj.models.baselines.gail import GAILPredictor, require_rl
from cftraj.models.learned import WEIGHTS_FILE, LearnedModel, save_model
from cftraj.progress import progress_bar
from cftraj.provenance import fingerprint, versions
from cftraj.train.common import safe_load_checkpoint
from cftraj.train.folder import write_config
from cftraj.train.job import TrainJob

__all__ = ["GAILSession", "GAILTrainer", "train_gail", "validation_ade", "validation_windows"]


def validation_ade(model: GAILPredictor, ws: WindowSet, windows: np.ndarray) -> float:
    """Mean displacement (metres) of the mean rollout from the truth over the focal
    rows' valid future steps of ``windows``, 32 windows a batch."""
    total, count = 0.0, 0
    for start in range(0, len(windows), 32):
        batch = collate_windows(ws, windows[start : start + 32])
        mean = model.predict(batch).mean
        mask = batch.fut_valid & batch.focal[:, None]
        err = (mean - batch.fut).norm(dim=-1)
        total += float(err[mask].sum())
        count += int(mask.sum())
    return total / max(count, 1)


def validation_windows(val_ws: WindowSet, n: int, seed: int) -> np.ndarray:
    """The ``n`` validation windows (sorted indices) a run of seed ``seed`` scores."""
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(val_ws.num_windows, min(n, val_ws.num_windows), replace=False))


class GAILSession:
    """A model with its environment, demonstrations, RecurrentPPO and GAIL, ready to
    run rounds (the pieces :func:`train_gail` drives and the tests inspect).

    Args:
        model: the GAIL model to train (its ``policy`` and ``discriminator`` are
            trained in place).
        train_ws: windows scenes and demonstrations come from.
        seed: seed of the environment, the demonstrations and the networks' updates.
        log_folder: where imitation's own logger keeps its (empty) folders (None: a
            temporary folder, removed with the session).
    """

    def __init__(
        self,
        model: GAILPredictor,
        train_ws: WindowSet,
        seed: int = 0,
        log_folder: Path | None = None,
    ) -> None:
        require_rl()
        from imitation.data.types import Transitions
        from imitation.util import logger as imitation_logger
        from sb3_contrib import RecurrentPPO

        from cftraj.env.expert import expert_demonstrations
        from cftraj.env.vec_env import DrivingVecEnv
        from cftraj.models.components.recurrent_policy import GRUActorCriticPolicy

        c = model.config
        env_cfg = c.env()
        self.model = model
        self.venv = DrivingVecEnv(
            train_ws,
            env_cfg,
            c.n_scenes,
            c.agents_per_scene,
            seed,
            focal_only=not model.shared,
            terminate=c.terminate,
        )
        demos = expert_demonstrations(train_ws, env_cfg, c.demo_windows, model.shared, seed)
        if len(demos.obs) < c.demo_batch_size:
            raise CftrajError(
                f"{len(demos.obs)} expert transitions from {demos.episodes} demonstrations, "
                f"fewer than demo_batch_size {c.demo_batch_size}: give more windows "
                "(model.demo_windows) or a smaller model.demo_batch_size"
            )
        self.demos = demos
        transitions = Transitions(
            obs=demos.obs,
            acts=demos.acts,
            infos=np.array([{}] * len(demos.obs)),
            next_obs=demos.next_obs,
            dones=demos.dones,
        )
        self.algo = RecurrentPPO(
            GRUActorCriticPolicy,
            self.venv,
            learning_rate=c.ppo_lr,
            n_steps=c.n_steps,
            batch_size=c.ppo_batch_size,
            n_epochs=c.ppo_epochs,
            gamma=c.gamma,
            gae_lambda=c.gae_lambda,
            clip_range=c.clip_range,
            ent_coef=c.ent_coef,
            policy_kwargs=model.policy_kwargs(),
            seed=seed,
            device="cpu",
            verbose=0,
        )
        # Train the model's own policy (same class and arguments as the one built).
        self.algo.policy = model.policy
        if log_folder is None:
            # imitation's logger always has a folder; without one it makes its own
            # under /tmp and leaves it there.
            self._log_tmp = tempfile.TemporaryDirectory(prefix="cftraj-gail-")
            log_folder = Path(self._log_tmp.name)
        folder = str(log_folder)
        self.gail = _recurrent_gail()(
            demonstrations=transitions,
            demo_batch_size=c.demo_batch_size,
            venv=self.venv,
            gen_algo=self.algo,
            reward_net=model.discriminator,
            n_disc_updates_per_round=c.disc_updates,
            disc_opt_kwargs={"lr": c.disc_lr},
            allow_variable_horizon=True,
            init_tensorboard=False,
            custom_logger=imitation_logger.configure(folder, format_strs=[]),
        )
        self.rounds = 0

    def train_policy(self) -> dict[str, float]:
        """One PPO rollout and update on the discriminator's reward; the rollout's
        ``policy_loss`` (minus its mean reward), its collision and off-road rates."""
        before = dict(self.venv.events)
        self.gail.train_gen()
        self.rounds += 1
        ended = {k: self.venv.events[k] - before[k] for k in before}
        episodes = max(sum(ended.values()), 1)
        return {
            "policy_loss": -self.policy_reward(),
            "collision_rate": ended["collision"] / episodes,
            "offroad_rate": ended["offroad"] / episodes,
        }

    def train_discriminator(self) -> dict[str, float]:
        """``disc_updates`` discriminator updates; the last one's loss and accuracy."""
        stats: dict[str, Any] = {}
        for _ in range(self.model.config.disc_updates):
            stats = self.gail.train_disc()
        return {"disc_loss": float(stats["disc_loss"]), "disc_acc": float(stats["disc_acc"])}

    @torch.no_grad()
    def policy_reward(self) -> float:
        """Mean discriminator reward (log D) of the latest policy transitions."""
        buffer = self.gail._gen_replay_buffer
        n = min(buffer.size() or 0, 4 * self.model.config.demo_batch_size)
        s = buffer.sample(n)
        reward = self.gail.reward_train.predict(s.obs, s.acts, s.next_obs, s.dones)
        return float(np.mean(reward))

    def state(self) -> dict[str, Any]:
        """Everything a resume needs, as tensors and plain numbers."""
        return {
            "model": {k: v.detach().clone() for k, v in self.model.state_dict().items()},
            "policy_opt": self.model.policy.optimizer.state_dict(),
            "disc_opt": self.gail._disc_opt.state_dict(),
            "rounds": self.rounds,
            "num_timesteps": int(self.algo.num_timesteps),
            "n_updates": int(self.algo._n_updates),
            "env_rng": _rng_state(self.venv.rng),
            "torch_rng": torch.get_rng_state(),
        }

    def load_state(self, state: dict[str, Any]) -> None:
        self.model.load_state_dict(state["model"])
        self.model.policy.optimizer.load_state_dict(state["policy_opt"])
        self.gail._disc_opt.load_state_dict(state["disc_opt"])
        self.rounds = int(state["rounds"])
        self.algo.num_timesteps = int(state["num_timesteps"])
        self.algo._n_updates = int(state["n_updates"])
        self.venv.rng.bit_generator.state = _rng_unpack(state["env_rng"])
        torch.set_rng_state(state["torch_rng"])


def _rng_state(rng: np.random.Generator) -> dict[str, Any]:
    # PCG64's 128-bit integers do not fit a tensor; they travel as decimal strings.
    state = rng.bit_generator.state
    return {
        "bit_generator": state["bit_generator"],
        "state": str(state["state"]["state"]),
        "inc": str(state["state"]["inc"]),
        "has_uint32": int(state["has_uint32"]),
        "uinteger": int(state["uinteger"]),
    }


def _rng_unpack(saved: dict[str, Any]) -> dict[str, Any]:
    return {
        "bit_generator": saved["bit_generator"],
        "state": {"state": int(saved["state"]), "inc": int(saved["inc"])},
        "has_uint32": saved["has_uint32"],
        "uinteger": saved["uinteger"],
    }


def _recurrent_gail() -> type:
    from imitation.algorithms.adversarial.gail import GAIL

    class RecurrentGAIL(GAIL):  # type: ignore[misc, valid-type]
        """GAIL whose generator is recurrent: imitation asks an ActorCriticPolicy for
        its actions' log-probabilities without the recurrent state a recurrent policy
        needs; GAIL's discriminator does not use them (AIRL's would)."""

        def _get_log_policy_act_prob(self, obs_th: Any, acts_th: Any) -> None:
            return None

    return RecurrentGAIL


class GAILTrainer:
    """Trains the GAIL policies (GAIL-GRU, PS-GAIL) by imitation in the environment."""

    def takes(self, model: type[LearnedModel]) -> bool:
        return issubclass(model, GAILPredictor)

    def train(self, job: TrainJob) -> Path:
        return train_gail(job)


#: The columns of a round's row in ``metrics.csv``.
LOG_FIELDS = (
    "step",
    "time_s",
    "disc_loss",
    "disc_acc",
    "policy_loss",
    "collision_rate",
    "offroad_rate",
    "val_ade",
    "val_time_s",
)


class _Best:
    """The best validated weights so far and when they were taken, and the run's clock
    (what ``checkpoints/last.pt`` carries beside the session's state)."""

    def __init__(self, elapsed: float = 0.0) -> None:
        self.ade, self.round, self.model = math.inf, None, None
        self.began = time.perf_counter() - elapsed

    def elapsed(self) -> float:
        return time.perf_counter() - self.began

    def offer(self, ade: float, rounds: int, model: GAILPredictor) -> None:
        if ade < self.ade:
            state = {k: v.detach().clone() for k, v in model.state_dict().items()}
            self.ade, self.round, self.model = ade, rounds, state


def train_gail(job: TrainJob) -> Path:
    """Train a GAIL model into run folder ``job.out`` (module docstring); resumes from
    ``checkpoints/last.pt`` when the folder holds one.  :func:`cftraj.train.run.train`
    checks the job and hands it to :class:`GAILTrainer`."""
    tc, out = job.train, job.out
    if tc.max_steps < 1:
        raise CftrajError(
            f"{job.model} trains for train.max_steps rounds (--max-steps N); it is unset"
        )
    torch.manual_seed(tc.seed)
    train_ws = job.info.load(job.data_dir, job.split, "train")
    val_ws = job.info.load(job.data_dir, job.split, "val")
    model = job.build(train_ws, val_ws)
    assert isinstance(model, GAILPredictor)
    write_config(out, job.run_cfg)
    session = GAILSession(model, train_ws, tc.seed, out / "logs" / "imitation")
    val_windows = validation_windows(val_ws, model.config.val_windows, tc.seed)
    ckpt = out / "checkpoints" / "last.pt"
    best = _resume(session, ckpt, job.model)
    _rounds(job, session, best, val_ws, val_windows, ckpt)
    if best.model is None:  # stopped by the clock before a validation
        best.offer(validation_ade(model, val_ws, val_windows), session.rounds, model)
    _save(session, best, ckpt)
    model.load_state_dict(best.model)
    meta = {
        "versions": versions(),
        "seed": tc.seed,
        "data_fingerprint": fingerprint(train_ws, val_ws),
        "monitor": "val_ade",
        "best_val_loss": float(best.ade),
        "epochs": 0,
        "steps": int(session.rounds),
        "best_step": best.round,
        "env_steps": int(session.algo.num_timesteps),
        "demonstrations": {"transitions": len(session.demos.obs), **session.demos.events},
        "train_seconds": round(best.elapsed(), 1),
    }
    write_json_atomic(out / "run.json", {"config": job.run_cfg, **meta})
    save_model(model, out, extra={"run": meta})
    assert (out / WEIGHTS_FILE).is_file()
    return out


def _resume(session: GAILSession, ckpt: Path, model: str) -> _Best:
    """The session restored from ``ckpt`` where it exists, and the best so far."""
    if not ckpt.is_file():
        return _Best()
    saved = safe_load_checkpoint(ckpt)
    try:
        session.load_state(saved["state_dict"])
    except (KeyError, RuntimeError, ValueError) as exc:
        raise CftrajError(
            f"{ckpt}: not a checkpoint of this {model} run ({type(exc).__name__}: "
            f"{str(exc).splitlines()[0]}); use a new --out or delete the folder"
        ) from None
    best = _Best(float(saved["elapsed"]))
    best.ade, best.round, best.model = (
        float(saved["best_ade"]),
        saved["best_round"],
        saved["best_model"],
    )
    return best


def _save(session: GAILSession, best: _Best, ckpt: Path) -> None:
    """``checkpoints/last.pt``: the session's state, the best so far, the clock."""
    ckpt.parent.mkdir(parents=True, exist_ok=True)
    data = {
        "state_dict": session.state(),
        "best_ade": best.ade,
        "best_round": best.round,
        "best_model": best.model,
        "elapsed": best.elapsed(),
    }
    with atomic_path(ckpt) as tmp:
        torch.save(data, tmp)


def _rounds(
    job: TrainJob,
    session: GAILSession,
    best: _Best,
    val_ws: WindowSet,
    val_windows: np.ndarray,
    ckpt: Path,
) -> None:
    """Train rounds until the step or time budget, validating (and checkpointing)
    every ``val_every_steps`` rounds and at the last, one row per round into a new
    ``logs/version_N/metrics.csv``."""
    tc = job.train
    logs = job.out / "logs"
    versions_done = [int(p.name[8:]) for p in logs.glob("version_*") if p.name[8:].isdigit()]
    log_dir = logs / f"version_{max(versions_done, default=-1) + 1}"
    log_dir.mkdir(parents=True, exist_ok=True)
    every = tc.val_every_steps or max(tc.max_steps // 10, 1)
    max_time = tc.max_time_s
    with open(log_dir / "metrics.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=LOG_FIELDS)
        writer.writeheader()
        with progress_bar(f"{job.model} rounds", tc.max_steps, job.progress) as advance:
            advance(session.rounds)
            while session.rounds < tc.max_steps:
                if max_time is not None and best.elapsed() >= max_time:
                    break
                row: dict[str, Any] = session.train_policy()
                row.update(session.train_discriminator())
                row["step"] = session.rounds - 1
                row["time_s"] = round(best.elapsed(), 2)
                if session.rounds % every == 0 or session.rounds == tc.max_steps:
                    ade = validation_ade(session.model, val_ws, val_windows)
                    row["val_ade"], row["val_time_s"] = ade, row["time_s"]
                    best.offer(ade, session.rounds, session.model)
                    _save(session, best, ckpt)
                writer.writerow(row)
                fh.flush()
                advance(1)

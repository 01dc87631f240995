"""``cftraj benchmark``: train and evaluate every model on the same splits and seeds.

Work is cut into *units* (one model variant, one training split, one seed).  Each
finished unit leaves ``units/<variant>__<split>__s<seed>.json`` (written atomically),
so a killed benchmark continues with the units already done; an interrupted training
resumes from its own ``last.ckpt``.  The teacher of a seed and split is trained once
and shared by every CF-LSTM variant that matches against it.
"""

from __future__ import annotations

import json
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cftraj.data.registry import DatasetInfo, get_dataset
from cftraj.data.windows import WindowSet
from cftraj.errors import CftrajError
from cftraj.evaluate import evaluate_splits
from cftraj.io import check_writable, remove_stale_temporaries, write_json_atomic
from cftraj.models import Predictor, get_predictor, is_trainable
from cftraj.provenance import data_digests

#: Models of the main comparison, in table order.
DEFAULT_MODELS: tuple[str, ...] = ("cv", "v-lstm", "s-lstm", "cs-lstm", "s-gan", "vae", "cf-lstm")


@dataclass(frozen=True)
class Variant:
    """A model under a name, with config overrides for it and for its teacher; with
    ``pretrained``, the packaged weights of ``model`` evaluated without training."""

    label: str
    model: str
    model_overrides: dict[str, Any] = field(default_factory=dict)
    teacher_overrides: dict[str, Any] = field(default_factory=dict)
    ablation: bool = False
    pretrained: bool = False

    @property
    def slug(self) -> str:
        return re.sub(r"[^a-z0-9]+", "-", self.label.lower()).strip("-")

    @property
    def needs_teacher(self) -> bool:
        if self.pretrained:
            return False
        return self.model == "cf-lstm" and self.model_overrides.get("matching", "gmm") != "none"


#: The ablation study of the method: pooling, matching, and mixture sizes.
ABLATIONS: tuple[Variant, ...] = (
    Variant("cf-lstm pooling=social", "cf-lstm", {"pooling": "social"}, ablation=True),
    Variant("cf-lstm matching=direct", "cf-lstm", {"matching": "direct"}, ablation=True),
    Variant("cf-lstm matching=none", "cf-lstm", {"matching": "none"}, ablation=True),
    Variant("cf-lstm M_P=1", "cf-lstm", {"n_components": 1}, ablation=True),
    Variant("cf-lstm M_P=8", "cf-lstm", {"n_components": 8}, ablation=True),
    Variant("cf-lstm M_Q=1", "cf-lstm", {}, {"n_components": 1}, ablation=True),
    Variant("cf-lstm M_Q=8", "cf-lstm", {}, {"n_components": 8}, ablation=True),
)


@dataclass(frozen=True)
class Budget:
    """Training budget of every learned model, as ``train:`` overrides; a field left
    None keeps each model's packaged budget (``cftraj/configs/<model>.yaml``).
    ``teacher_*`` fields apply to the teachers instead of the shared ones."""

    max_epochs: int | None = None
    max_steps: int | None = None
    max_time: str | None = None
    val_every_steps: int | None = None
    patience: int | None = None
    limit_train_batches: float | None = None
    teacher_epochs: int | None = None
    teacher_steps: int | None = None

    def train_overrides(self, seed: int, teacher: bool = False) -> dict[str, Any]:
        epochs = self.teacher_epochs if teacher and self.teacher_epochs else self.max_epochs
        steps = self.teacher_steps if teacher and self.teacher_steps else self.max_steps
        chosen = {
            "max_epochs": epochs,
            "max_steps": steps,
            "max_time": self.max_time,
            "val_every_steps": self.val_every_steps,
            "patience": self.patience,
            "limit_train_batches": self.limit_train_batches,
        }
        return {"seed": seed, **{k: v for k, v in chosen.items() if v is not None}}


def variants_for(
    models: Sequence[str], ablations: Sequence[Variant], pretrained: Sequence[str] = ()
) -> list[Variant]:
    """The models trained here, the ablations, then the packaged models evaluated as
    they are (labelled ``NAME packaged``)."""
    packaged = [Variant(f"{m} packaged", m, pretrained=True) for m in pretrained]
    return [Variant(m, m) for m in models] + list(ablations) + packaged


def training_splits(info: DatasetInfo, splits: Sequence[str]) -> dict[str, list[str]]:
    """Which evaluation splits each training serves: one pooled training (e.g. all
    synthetic scenarios) or one per split (ETH/UCY leave-one-out)."""
    if info.train_split is not None:
        return {info.train_split: list(splits)}
    return {s: [s] for s in splits}


@dataclass
class Benchmark:
    """One benchmark folder: plan, run (resumable), collect."""

    dataset: str
    data_dir: Path
    out: Path
    models: Sequence[str] = DEFAULT_MODELS
    seeds: Sequence[int] = (0,)
    splits: Sequence[str] | None = None
    ablations: Sequence[Variant] = ABLATIONS
    pretrained: Sequence[str] = ()
    samples: int = 20
    budget: Budget = field(default_factory=Budget)
    accelerator: str = "cpu"
    devices: int | str = 1
    log: Callable[[str], None] = print
    #: A Ray cluster's address (or ``local``): units run there as tasks (cluster.py).
    ray: str | None = None
    unit_cpus: float = 1
    unit_gpus: float = 0
    #: The CPUs of a ``local`` Ray instance (None: all of this machine's).
    ray_cpus: int | None = None

    def __post_init__(self) -> None:
        self.info = get_dataset(self.dataset)
        self.data_dir, self.out = Path(self.data_dir), Path(self.out)
        splits = list(self.splits or self.info.splits_in(self.data_dir))
        bad = [s for s in splits if s not in self.info.splits]
        if bad:
            raise CftrajError(f"unknown split(s) {bad} for {self.dataset}")
        self.splits = splits
        if not self.seeds:
            raise CftrajError("need at least one seed")
        self.variants = variants_for(self.models, self.ablations, self.pretrained)

    def __getstate__(self) -> dict[str, Any]:
        # Sent to Ray workers: their log goes nowhere (the driver logs each unit).
        return {**self.__dict__, "log": _no_log}

    # -- plan -------------------------------------------------------------------------
    def units(self) -> list[tuple[Variant, str, list[str], int]]:
        plan = []
        for seed in self.seeds:
            for train_split, eval_splits in training_splits(self.info, self.splits).items():
                for v in self.variants:
                    plan.append((v, train_split, eval_splits, seed))
        return plan

    def unit_path(self, v: Variant, split: str, seed: int) -> Path:
        return self.out / "units" / f"{v.slug}__{split}__s{seed}.json"

    def run_dir(self, v: Variant | str, split: str, seed: int) -> Path:
        slug = v if isinstance(v, str) else v.slug
        return self.out / "runs" / f"s{seed}" / split / slug

    # -- run --------------------------------------------------------------------------
    def run(self, progress: Callable[[int], None] | None = None) -> list[dict[str, Any]]:
        from cftraj.train.folder import RUN_DIR_BYTES

        plan = self.units()
        todo = [u for u in plan if not self.unit_path(u[0], u[1], u[3]).is_file()]
        need = RUN_DIR_BYTES * sum(is_trainable(u[0].model) and not u[0].pretrained for u in todo)
        check_writable(self.out / "results.json", need, f"{len(todo)} pending units")
        remove_stale_temporaries(self.out)
        self.out.mkdir(parents=True, exist_ok=True)
        if self.ray is not None and todo:
            if progress is not None:
                progress(len(plan) - len(todo))  # the units done before
            self._run_on_ray(todo, progress)
            progress = None  # every unit is done now; read them in plan order below
        entries: list[dict[str, Any]] = []
        for i, (v, train_split, eval_splits, seed) in enumerate(plan):
            path = self.unit_path(v, train_split, seed)
            if path.is_file():
                entries += json.loads(path.read_text())
            else:
                self.log(
                    f"[{i + 1}/{len(plan)}] {v.label} on {self.dataset}/{train_split}, seed {seed}"
                )
                entries += self.run_unit(v, train_split, eval_splits, seed)
            if progress is not None:
                progress(1)
        return entries

    def run_unit(
        self, v: Variant, train_split: str, eval_splits: list[str], seed: int
    ) -> list[dict[str, Any]]:
        """Train and evaluate one unit and write its file (atomically); its entries."""
        t0 = time.perf_counter()
        path = self.unit_path(v, train_split, seed)
        unit = self._run_unit(v, train_split, eval_splits, seed)
        for e in unit:
            e["seconds"] = round(time.perf_counter() - t0, 1)
            e["unit"] = path.stem
        write_json_atomic(path, unit)
        return unit

    def _run_on_ray(self, todo: list, progress: Callable[[int], None] | None) -> None:
        """The pending units as Ray tasks: first each teacher they share (so that no
        two tasks train the same one), then the units.  A unit that fails is reported
        with the others going on; the benchmark then stops naming every failure."""
        import torch

        from cftraj.cluster import ray_session, run_tasks

        threads = torch.get_num_threads()
        # A teacher is its run folder: the units that name the same one share it.
        teacher_of = {
            i: self._teacher_dir(v, split, seed)
            for i, (v, split, _, seed) in enumerate(todo)
            if v.needs_teacher
        }
        teachers: dict[Path, tuple] = {}
        for i, run in teacher_of.items():
            teachers.setdefault(run, todo[i])  # trained with the first unit that names it
        needs = {"cpus": self.unit_cpus, "gpus": self.unit_gpus}
        failed: list[str] = []
        with ray_session(self.ray, num_cpus=self.ray_cpus):
            runs = list(teachers)
            calls = [(self, v, split, seed, threads) for v, split, _, seed in teachers.values()]
            lost = set()
            for i, _, error in run_tasks(_teacher_task, calls, **needs):
                if error is not None:
                    lost.add(runs[i])
                    failed.append(f"teacher {runs[i]}: {error}")
            units = [u for i, u in enumerate(todo) if teacher_of.get(i) not in lost]
            calls = [(self, v, split, evals, seed, threads) for v, split, evals, seed in units]
            for i, _, error in run_tasks(_unit_task, calls, **needs):
                v, split, _, seed = units[i]
                if error is not None:
                    failed.append(f"{v.label} on {split}, seed {seed}: {error}")
                    self.log(f"failed: {failed[-1]}")
                else:
                    self.log(f"done: {v.label} on {self.dataset}/{split}, seed {seed}")
                if progress is not None:
                    progress(1)
        if failed:
            raise CftrajError(
                f"{len(failed)} unit(s) failed on Ray (the others are done; rerun to retry "
                "these):\n  " + "\n  ".join(failed)
            )

    def _teacher_dir(self, v: Variant, split: str, seed: int) -> Path:
        """The run folder of the teacher ``v`` trains against on ``split`` with ``seed``."""
        suffix = "-".join(f"{k}{val}" for k, val in sorted(v.teacher_overrides.items()))
        return self.run_dir("teacher" + (f"-{suffix}" if suffix else ""), split, seed)

    def _teacher(self, v: Variant, split: str, seed: int) -> Path:
        from cftraj.train.run import train

        run = self._teacher_dir(v, split, seed)
        return train(
            "teacher",
            self.dataset,
            self.data_dir,
            run,
            split=split,
            overrides={
                "train": self.budget.train_overrides(seed, teacher=True),
                "model": dict(v.teacher_overrides),
            },
            accelerator=self.accelerator,
            devices=self.devices,
            progress=False,
        )

    def _run_unit(
        self, v: Variant, train_split: str, eval_splits: list[str], seed: int
    ) -> list[dict[str, Any]]:
        from cftraj.train.run import train

        run = None
        if is_trainable(v.model) and not v.pretrained:
            teacher = self._teacher(v, train_split, seed) if v.needs_teacher else None
            run = train(
                v.model,
                self.dataset,
                self.data_dir,
                self.run_dir(v, train_split, seed),
                split=train_split,
                overrides={
                    "train": self.budget.train_overrides(seed),
                    "model": dict(v.model_overrides),
                },
                teacher=teacher,
                accelerator=self.accelerator,
                devices=self.devices,
                progress=False,
            )
        entries = evaluate_splits(
            get_predictor(v.model, run, pretrained=v.pretrained),
            self.info,
            self.data_dir,
            eval_splits,
            collision_horizons=self.info.horizons,
            samples=self.samples,
        )
        return [
            {
                "model": v.model,
                "variant": v.label,
                "ablation": v.ablation,
                "dataset": e["dataset"],
                "split": e["split"],
                "seed": seed,
                "n_trajectories": e["n_trajectories"],
                "metrics": e["metrics"],
            }
            for e in entries
        ]

    # -- report inputs ------------------------------------------------------------------
    def panel_predictors(self) -> dict[str, Predictor]:
        """The predictors drawn in the report's trajectory panels (:data:`PANEL_MODELS`
        that are part of the run, else the first model), trained on the first
        evaluation split's training split with the first seed."""
        train_of = {
            s: t for t, evals in training_splits(self.info, self.splits).items() for s in evals
        }
        panel = [m for m in PANEL_MODELS if m in self.models] or [self.models[0]]
        run_of = {
            m: self.run_dir(Variant(m, m), train_of[self.splits[0]], self.seeds[0])
            for m in panel
            if is_trainable(m)
        }
        return {m: get_predictor(m, run_of.get(m)) for m in panel}

    def panel_scenes(self) -> dict[str, WindowSet]:
        """Test windows of each split drawn in the panels: every split when one model
        serves them all, else the first."""
        splits = self.splits if self.info.train_split is not None else self.splits[:1]
        return {s: self.info.load(self.data_dir, s, "test") for s in splits}

    def trained_runs(self) -> dict[str, Path]:
        """Run folders of the first seed's trained variants (and teachers) that exist,
        by label, for the report's learning curves: the first training split's."""
        split = next(iter(training_splits(self.info, self.splits)))
        seed_dir = self.out / "runs" / f"s{self.seeds[0]}" / split
        runs = {
            v.label: self.run_dir(v, split, self.seeds[0])
            for v in self.variants
            if not v.pretrained
        }
        runs.update({p.name: p for p in sorted(seed_dir.glob("teacher*"))})
        return {k: p for k, p in runs.items() if (p / "logs").is_dir()}

    def data_digests(self) -> dict[str, str]:
        """The dataset's manifest digest and the test windows' fingerprint."""
        tests = [self.info.load(self.data_dir, s, "test") for s in self.splits]
        return data_digests(self.data_dir, tests)


def _no_log(message: str) -> None:
    """A Ray worker's log: the driver reports each unit instead."""


def _teacher_task(bench: Benchmark, v: Variant, split: str, seed: int, threads: int) -> str:
    """A Ray task: train the teacher ``v`` needs on ``split`` with ``seed``."""
    import torch

    torch.set_num_threads(threads)
    return str(bench._teacher(v, split, seed))


def _unit_task(
    bench: Benchmark, v: Variant, split: str, evals: list[str], seed: int, threads: int
) -> int:
    """A Ray task: one unit, its file written where every node sees it; its entry count."""
    import torch

    torch.set_num_threads(threads)
    return len(bench.run_unit(v, split, evals, seed))


#: Models drawn in the trajectory panels, when they are part of the run.
PANEL_MODELS: tuple[str, ...] = ("cf-lstm", "cs-lstm", "s-gan")

"""CF-LSTM: the CPM head, L1 against a teacher's mixture, ablations, and the export."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import pytest
import torch
from torch import Tensor, nn

from cftraj.config import ConfigError
from cftraj.data.batch import collate_windows
from cftraj.data.grid import GridSpec
from cftraj.data.registry import DatasetInfo
from cftraj.data.windows import WindowSpec
from cftraj.errors import CftrajError
from cftraj.models import base, build_model, load_model, load_predictor
from cftraj.models.cf_lstm import CFLSTM
from cftraj.models.learned import LearnedModel, ModelContext, save_model
from cftraj.train.run import train
from tests._logs import logged

D, M_Q = 8, 3


class Mixture(NamedTuple):
    w: Tensor
    mu: Tensor
    var: Tensor


@dataclass
class FakeTeacherConfig:
    latent_dim: int = D
    n_components: int = M_Q


class FakeTeacher(LearnedModel):
    """Q(o) is a fixed function of each row's observed displacement: learnable by a student."""

    Config = FakeTeacherConfig

    def __init__(self, config: FakeTeacherConfig, context: ModelContext) -> None:
        super().__init__(config, context)
        self.latent_dim, self.n_components = config.latent_dim, config.n_components
        g = torch.Generator().manual_seed(0)
        self.proj = nn.Linear(2, config.latent_dim)
        with torch.no_grad():
            self.proj.weight.copy_(torch.randn(config.latent_dim, 2, generator=g))
        self.register_buffer(
            "offsets", torch.randn(config.n_components, config.latent_dim, generator=g)
        )

    def latent(self, batch) -> Tensor:  # noqa: ANN001
        return self.proj(batch.hist[:, -1] - batch.hist[:, 0])

    def mixture(self, batch) -> Mixture:  # noqa: ANN001
        z = self.latent(batch)
        n = z.shape[0]
        w = torch.softmax(torch.arange(self.n_components, dtype=z.dtype), 0).expand(n, -1)
        return Mixture(
            w, z[:, None] + self.offsets, torch.full((n, self.n_components, self.latent_dim), 0.5)
        )


if "fake-teacher" not in base.REGISTRY:
    base.register_model("fake-teacher")(FakeTeacher)


@pytest.fixture
def teacher_dir(tmp_path: Path) -> Path:
    ctx = ModelContext(WindowSpec(0.4, 8, 12), dataset="toy")
    save_model(FakeTeacher(FakeTeacherConfig(), ctx), tmp_path / "teacher")
    return tmp_path / "teacher"


def overrides(**model: object) -> dict:
    # A small network keeps the suite fast; the mechanism does not depend on the width.
    # The fake teacher's patterns depend on the scene-frame displacement, which a
    # heading-frame student cannot see by design, so these students keep the scene frame.
    small = {"hidden_dim": 32, "decoder_dim": 32, "cpm_hidden": 32, "frame": "scene"}
    return {
        "model": {"latent_dim": D, **small, **model},
        "train": {"max_epochs": 3, "val_every_steps": None, "batch_size": 8},
    }


def test_gmm_matching_trains_and_export_excludes_teacher(
    tmp_path: Path, toy_dataset: DatasetInfo, teacher_dir: Path
) -> None:
    run = train(
        "cf-lstm",
        "toy",
        tmp_path,
        tmp_path / "run",
        overrides=overrides(),
        teacher=teacher_dir,
        progress=False,
    )
    l1 = logged(run, "val_l1")
    assert len(l1) == 3 and l1[-1] < l1[0]
    # The best epoch is chosen on the validation ADE (the packaged monitor), not on a
    # loss that L1 is part of, as for matching=none.
    meta = json.loads((run / "run.json").read_text())
    assert meta["monitor"] == "val_ade"
    assert meta["best_val_loss"] == pytest.approx(min(logged(run, "val_ade")))
    model = load_model(run)
    assert isinstance(model, CFLSTM)
    assert not any("teacher" in k or "offsets" in k for k in model.state_dict())
    # The exported student predicts without its teacher.
    batch = collate_windows(toy_dataset.load(tmp_path, "main", "test"), [0, 1])
    pred = load_predictor(run).predict(batch)
    assert pred.gaussian is not None and torch.isfinite(pred.gaussian).all()


def test_direct_matching(tmp_path: Path, toy_dataset: DatasetInfo, teacher_dir: Path) -> None:
    run = train(
        "cf-lstm",
        "toy",
        tmp_path,
        tmp_path / "d",
        overrides=overrides(matching="direct", l1_weight=1.0),
        teacher=teacher_dir,
        progress=False,
    )
    l1 = logged(run, "val_l1")
    assert l1[-1] < l1[0]


def test_social_pooling_ablation_trains(
    tmp_path: Path, toy_dataset: DatasetInfo, teacher_dir: Path
) -> None:
    run = train(
        "cf-lstm",
        "toy",
        tmp_path,
        tmp_path / "s",
        overrides=overrides(pooling="social"),
        teacher=teacher_dir,
        progress=False,
    )
    model = load_model(run)
    assert model.config.pooling == "social" and model.pool.__class__.__name__ == "SocialPooling"


def test_matching_none_needs_no_teacher(
    tmp_path: Path, toy_dataset: DatasetInfo, teacher_dir: Path
) -> None:
    run = train(
        "cf-lstm",
        "toy",
        tmp_path,
        tmp_path / "n",
        overrides=overrides(matching="none"),
        progress=False,
    )
    assert (run / "model.safetensors").is_file()
    with pytest.raises(CftrajError, match="uses no teacher"):
        train(
            "cf-lstm",
            "toy",
            tmp_path,
            tmp_path / "n2",
            overrides=overrides(matching="none"),
            teacher=teacher_dir,
            progress=False,
        )
    with pytest.raises(CftrajError, match="needs --teacher"):
        train("cf-lstm", "toy", tmp_path, tmp_path / "n3", overrides=overrides(), progress=False)


def test_latent_dim_mismatch_is_clear(
    tmp_path: Path, toy_dataset: DatasetInfo, teacher_dir: Path
) -> None:
    with pytest.raises(CftrajError, match="teacher latent dimension 8 != student latent_dim 64"):
        train(
            "cf-lstm",
            "toy",
            tmp_path,
            tmp_path / "m",
            overrides={"train": {"max_epochs": 1, "val_every_steps": None}},
            teacher=teacher_dir,
            progress=False,
        )


def test_alternate_combines_losses_in_turn(toy_dataset: DatasetInfo, tmp_path: Path) -> None:
    ctx = ModelContext(WindowSpec(0.4, 8, 12), dataset="toy", grid=toy_dataset.grid)
    model = build_model("cf-lstm", {"latent_dim": D, "combine": "alternate"}, ctx)
    model.attach_teacher(FakeTeacher(FakeTeacherConfig(), ctx))  # type: ignore[attr-defined]
    model.train()
    batch = collate_windows(toy_dataset.load(tmp_path, "main", "train"), [0, 1, 2])
    first = model.loss(batch, model(batch))
    second = model.loss(batch, model(batch))
    assert torch.isclose(first["loss"], first["nll"])
    assert torch.isclose(second["loss"], 0.01 * second["l1"])


@pytest.mark.parametrize("mode", ["mixture", "top"])
def test_the_decoder_reads_the_pattern_where_asked(mode: str) -> None:
    from tests.models.components._batches import random_batch

    ctx = ModelContext(WindowSpec(0.4, 4, 3), grid=GridSpec.metric(5, 3, 2.0))
    batch = random_batch(0, [3, 2], n_hist=4)
    for cpm_to_decoder, moves in ((mode, True), ("none", False)):
        torch.manual_seed(0)
        model = build_model(
            "cf-lstm", {"hidden_dim": 16, "latent_dim": 4, "cpm_to_decoder": cpm_to_decoder}, ctx
        )
        before = model.predict(batch).mean
        with torch.no_grad():
            model.cpm.mu.bias.add_(1.0)
            model.cpm.logits.bias.add_(torch.arange(4.0))
        after = model.predict(batch).mean
        assert (not torch.allclose(before, after)) == moves, cpm_to_decoder
    with pytest.raises(ConfigError, match="needs a CPM head"):
        build_model("cf-lstm", {"matching": "none", "cpm_to_decoder": "top"}, ctx)

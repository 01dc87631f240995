"""The student's collision terms: what they add to the loss, and what they need."""

from __future__ import annotations

import pytest
import torch

from cftraj.data.grid import GridSpec
from cftraj.data.registry import CollisionGeometry
from cftraj.data.windows import WindowSpec
from cftraj.losses.collision import soft_overlap_penalty
from cftraj.models import build_model
from cftraj.models.learned import ModelContext
from tests.models.components._batches import random_batch

GRID = GridSpec.metric(5, 3, 2.0)
DISCS = ModelContext(WindowSpec(0.4, 4, 3), grid=GRID, collision=CollisionGeometry("circle", 4.0))


@pytest.mark.parametrize("name", ["v-lstm", "cs-lstm", "cf-lstm", "vae"])
def test_collision_terms_add_the_weighted_penalties(name: str) -> None:
    torch.manual_seed(0)
    cfg = {"hidden_dim": 16, "collision_margin": 0.2}
    if name == "cf-lstm":
        cfg["matching"] = "none"
    plain = build_model(name, cfg, DISCS)
    heavy = build_model(name, {**cfg, "collision_weight": 2.0, "collision_gt_weight": 0.5}, DISCS)
    heavy.load_state_dict(plain.state_dict())
    batch = random_batch(3, [4, 3])
    torch.manual_seed(1)
    out = plain(batch)
    base = plain.loss(batch, out)
    losses = heavy.loss(batch, out)
    pred = batch.padded(out.mean)
    ok = batch.padded(torch.ones_like(batch.focal), False)[..., None].expand(-1, -1, 3)
    kw = {"kind": "circle", "radius": 4.0, "margin": 0.2, "temperature": 0.1}
    pp = soft_overlap_penalty(pred, ok, **kw)[batch.agent_mask()].mean()
    pg = soft_overlap_penalty(
        pred,
        ok,
        others=batch.padded(batch.fut),
        others_valid=batch.padded(batch.fut_valid, False),
        **kw,
    )[batch.agent_mask()].mean()
    assert float(pp) > 0
    torch.testing.assert_close(losses["coll_pp"], pp.detach())
    torch.testing.assert_close(losses["loss"], base["loss"] + 2.0 * pp + 0.5 * pg)


def test_collision_terms_need_the_datasets_geometry() -> None:
    model = build_model(
        "v-lstm", {"hidden_dim": 16, "collision_weight": 1.0}, ModelContext(WindowSpec(0.4, 4, 3))
    )
    batch = random_batch(0, [3])
    with pytest.raises(ValueError, match="collision geometry"):
        model.loss(batch, model(batch))

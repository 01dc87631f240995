"""Social-NCE: the InfoNCE loss against a direct computation, and where its keys sit."""

from __future__ import annotations

import math

import numpy as np
import torch

from cftraj.data.grid import GridSpec
from cftraj.data.registry import CollisionGeometry
from cftraj.data.windows import WindowSpec
from cftraj.losses.nce import info_nce
from cftraj.models import build_model
from cftraj.models.components import RowFrame, nce_locations
from cftraj.models.learned import ModelContext
from tests.models.components._batches import batch_from_rows, random_batch


def _cos(a: torch.Tensor, b: torch.Tensor) -> float:
    return float(a @ b / (a.norm() * b.norm()))


def test_info_nce_equals_a_direct_computation() -> None:
    gen = torch.Generator().manual_seed(0)
    q = torch.randn(3, 4, generator=gen, dtype=torch.float64)
    pos = torch.randn(3, 2, 4, generator=gen, dtype=torch.float64)
    neg = torch.randn(3, 2, 5, 4, generator=gen, dtype=torch.float64)
    pos_ok = torch.tensor([[True, True], [True, False], [False, True]])
    neg_ok = torch.rand(3, 2, 5, generator=gen) > 0.3
    neg_ok[0, 1] = False  # no negative: that pair does not count
    got = info_nce(q, pos, neg, pos_ok, neg_ok, temperature=0.5)
    terms = []
    for r in range(3):
        for t in range(2):
            if not pos_ok[r, t] or not neg_ok[r, t].any():
                continue
            cos = lambda a, b: float(a @ b / (a.norm() * b.norm()))  # noqa: E731
            s_pos = math.exp(cos(q[r], pos[r, t]) / 0.5)
            s_neg = sum(
                math.exp(cos(q[r], neg[r, t, m]) / 0.5) for m in range(5) if neg_ok[r, t, m]
            )
            terms.append(-math.log(s_pos / (s_pos + s_neg)))
    assert len(terms) == 3
    assert (
        float(got) == np.float64(np.mean(terms)).round(12)
        or abs(float(got) - np.mean(terms)) < 1e-12
    )


def test_negatives_sit_around_the_neighbours_futures() -> None:
    hist = np.array([[[0.0, 0.0], [1.0, 0.0]], [[5.0, 5.0], [5.0, 6.0]]])
    batch = batch_from_rows(hist, [2], n_fut=2)
    batch.fut[:] = torch.tensor([[[2.0, 0.0], [3.0, 0.0]], [[5.0, 7.0], [5.0, 8.0]]])
    frame = RowFrame.of(batch)  # scene axes, no scale
    rows = torch.tensor([0, 1])
    pos, pos_ok, neg, neg_ok = nce_locations(batch, frame, rows, torch.tensor([1]), radius=0.5)
    torch.testing.assert_close(pos[0, 0], torch.tensor([2.0, 0.0]))  # own future, relative
    assert bool(pos_ok.all())
    # Row 0's valid negatives: 8 points 0.5 m around agent 1 at step 1, (5, 8) - (1, 0).
    got = neg[0, 0][neg_ok[0, 0]]
    assert got.shape == (8, 2)
    torch.testing.assert_close(
        (got - torch.tensor([4.0, 8.0])).norm(dim=-1), torch.full((8,), 0.5), rtol=0, atol=1e-6
    )
    assert int(neg_ok[1, 0].sum()) == 8  # and row 1's around agent 0, never itself


def test_the_student_adds_the_weighted_nce_loss() -> None:
    grid = GridSpec.metric(5, 3, 2.0)
    ctx = ModelContext(WindowSpec(0.4, 4, 3), grid=grid, collision=CollisionGeometry("circle", 0.3))
    torch.manual_seed(0)
    model = build_model("cs-lstm", {"hidden_dim": 16, "nce_weight": 0.5}, ctx)
    batch = random_batch(5, [4, 3])
    batch.fut[:] = batch.hist[:, -1:, :] + torch.randn(7, 3, 2)
    out = model(batch)
    losses = model.loss(batch, out)
    assert float(losses["nce"]) > 0
    torch.testing.assert_close(losses["loss"], losses["nll"] + 0.5 * losses["nce"])
    losses["loss"].backward()
    assert model.nce.query[0].weight.grad.abs().sum() > 0
    assert model.encoder.lstm.weight_ih_l0.grad.abs().sum() > 0

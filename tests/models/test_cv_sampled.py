"""The sampled constant-velocity baseline: its draws and its fitted spreads."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from cftraj.data.windows import WindowSet
from cftraj.models import create_predictor
from cftraj.sampling import SamplingConfig, update
from tests.models.components._batches import batch_from_rows


def test_samples_turn_and_scale_the_last_displacement() -> None:
    hist = np.array([[[0.0, 0.0], [1.0, 0.0]]])
    batch = batch_from_rows(hist, [1], n_fut=3)
    model = create_predictor(
        "cv-sampled", angle_std=0.3, speed_std=0.2, sampling=SamplingConfig(samples=4000)
    )
    pred = model.predict(batch)
    torch.testing.assert_close(pred.mean[0], torch.tensor([[2.0, 0.0], [3.0, 0.0], [4.0, 0.0]]))
    assert pred.samples is not None and pred.samples.shape == (1, 4000, 3, 2)
    step = pred.samples[0, :, 0] - torch.tensor([1.0, 0.0])  # each sample's first step
    angle = torch.atan2(step[:, 1], step[:, 0])
    assert float(angle.std()) == pytest.approx(0.3, rel=0.05)
    assert float(step.norm(dim=-1).std()) == pytest.approx(0.2, rel=0.05)
    # A sample is a straight line at constant speed.
    torch.testing.assert_close(pred.samples[0, :, 2] - pred.samples[0, :, 1], step)
    torch.testing.assert_close(model.predict(batch).samples, pred.samples)  # reproducible
    # The spread scales both spreads as one: the same draws, turned and scaled less.
    update(model, spread=0.5)
    half = model.predict(batch).samples[0, :, 0] - torch.tensor([1.0, 0.0])
    torch.testing.assert_close(torch.atan2(half[:, 1], half[:, 0]), angle / 2)
    torch.testing.assert_close(half.norm(dim=-1) - 1, (step.norm(dim=-1) - 1) / 2)
    with pytest.raises(ValueError, match="spread must be > 0"):
        update(model, spread=0.0)
    with pytest.raises(ValueError, match="at least 1 for cv-sampled"):
        update(model, samples=0)


@pytest.mark.parametrize("draws", ["iid", "sobol"])
def test_window_coupling_turns_a_windows_agents_alike(draws: str) -> None:
    # Two windows: agents 0 and 1 (heading +x and +y) together, agent 2 alone.
    hist = np.array([[[0.0, 0.0], [1.0, 0.0]], [[5.0, 0.0], [5.0, 1.0]], [[0.0, 9.0], [1.0, 9.0]]])
    batch = batch_from_rows(hist, [2, 1], n_fut=2)
    sampling = SamplingConfig(samples=500, coupling="window", draws=draws)
    model = create_predictor("cv-sampled", sampling=sampling)
    step = model.predict(batch).samples[:, :, 0] - batch.hist[:, -1][:, None]  # (3, K, 2)
    # Agent 1's samples are agent 0's turned by its heading, +90 degrees.
    torch.testing.assert_close(torch.stack([step[1, :, 1], -step[1, :, 0]], dim=-1), step[0])
    angle = torch.atan2(step[..., 1], step[..., 0])
    assert float(np.corrcoef(angle[0].numpy(), angle[2].numpy())[0, 1]) < 0.2
    assert float(angle[0].std()) == pytest.approx(0.436, rel=0.12)
    with pytest.raises(ValueError, match="coupling must be agent or window"):
        SamplingConfig(coupling="scene")


def test_the_spreads_are_fitted_by_moment_matching() -> None:
    # Four agents at 1 m/step (5 m/s): turns of +-0.2 rad, speed ratios 0.9 and 1.1.
    rng_turn = [0.2, -0.2, 0.2, -0.2]
    ratios = [0.9, 1.1, 1.1, 0.9]
    pos = np.zeros((4, 4, 2), np.float32)
    pos[:, 0] = [-1.0, 0.0]  # history: two steps along +x
    for i, (a, r) in enumerate(zip(rng_turn, ratios, strict=True)):
        d = np.array([math.cos(a), math.sin(a)]) * r  # per future step
        pos[i, 2] = d
        pos[i, 3] = 2 * d
    ws = WindowSet(
        pos=pos,
        vel=np.zeros_like(pos),
        valid=np.ones((4, 4), bool),
        focal=np.ones(4, bool),
        agent_index=np.arange(4),
        agent_id=np.arange(4),
        agent_type=np.zeros(4, np.int8),
        extent=np.zeros((4, 2), np.float32),
        window_ptr=np.array([0, 4]),
        scene_index=np.zeros(1, np.int64),
        t_obs_frame=np.zeros(1, np.int64),
        spec=__import__("cftraj.data.windows", fromlist=["WindowSpec"]).WindowSpec(0.2, 2, 2),
    )
    model = create_predictor("cv-sampled").fit(ws)
    assert model.angle_std == pytest.approx(0.2, rel=1e-5)
    assert model.speed_std == pytest.approx(0.1, rel=1e-4)

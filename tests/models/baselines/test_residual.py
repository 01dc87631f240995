"""``residual`` (the family's flag): the same network, its means shifted by CV's future."""

from __future__ import annotations

import pytest
import torch

from cftraj.data.grid import GridSpec
from cftraj.data.windows import WindowSpec
from cftraj.models import build_model
from cftraj.models.components import cv_offsets, rotate_points
from cftraj.models.learned import ModelContext
from tests.models.components._batches import random_batch

_SMALL = {"hidden_dim": 16}
# S-GAN's pool-net reads scene-frame offsets, so its rotation test runs without it.
_SIZE = {
    "s-gan": {"encoder_dim": 16, "pooling": "none"},
    "v-lstm": _SMALL,
    "s-lstm": _SMALL,
    "cs-lstm": _SMALL,
}
_SIZE |= {"vae": _SMALL, "cf-lstm": _SMALL}
CTX = ModelContext(WindowSpec(0.4, 4, 3), grid=GridSpec.metric(5, 5, 2.0))


@pytest.mark.parametrize("name", ["s-lstm", "cs-lstm", "vae", "s-gan"])
def test_residual_adds_the_constant_velocity_future(name: str) -> None:
    batch = random_batch(0, [3, 2])
    torch.manual_seed(0)
    size = _SIZE[name]
    plain = build_model(name, {**size, "residual": False}, CTX)
    shifted = build_model(name, {**size, "residual": True}, CTX)
    shifted.load_state_dict(plain.state_dict())
    a, b = plain.predict(batch), shifted.predict(batch)  # type: ignore[attr-defined]
    offset = cv_offsets(batch, 3)
    assert offset.abs().sum() > 0
    if a.mean is not None:
        torch.testing.assert_close(b.mean, a.mean + offset)
    if a.gaussian is not None:
        torch.testing.assert_close(b.gaussian[..., :2], a.gaussian[..., :2] + offset)
        torch.testing.assert_close(b.gaussian[..., 2:], a.gaussian[..., 2:])
    if a.samples is not None:
        torch.testing.assert_close(b.samples, a.samples + offset[:, None])


@pytest.mark.parametrize("name", ["v-lstm", "cs-lstm", "cf-lstm", "vae", "s-gan"])
def test_heading_frame_predictions_rotate_with_the_scene(name: str) -> None:
    """In heading frames a model's prediction does not depend on the compass: rotating
    the whole scene rotates the prediction (means and covariances) with it."""
    from dataclasses import replace

    from cftraj.models.components import rotate_gaussian

    batch = random_batch(1, [3, 2])
    torch.manual_seed(0)
    model = build_model(name, {**_SIZE[name], "frame": "heading", "pos_scale": 2.0}, CTX)
    model.eval()
    angle = torch.tensor(0.7)
    cos, sin = torch.cos(angle).expand(batch.num_rows), torch.sin(angle).expand(batch.num_rows)
    turned = replace(
        batch,
        hist=rotate_points(batch.hist, cos, sin),
        hist_vel=rotate_points(batch.hist_vel, cos, sin),
        fut=rotate_points(batch.fut, cos, sin),
    )
    with torch.no_grad():
        a, b = model.predict(batch), model.predict(turned)  # type: ignore[attr-defined]
    # Rows without a heading (no previous point) get +x in both scenes: not equivariant.
    moved = batch.hist_valid[:, -2:].all(dim=1)
    assert moved.sum() >= 3
    a_pts = a.mean if a.mean is not None else a.samples
    b_pts = b.mean if b.mean is not None else b.samples
    want = rotate_points(a_pts, cos, sin)
    torch.testing.assert_close(b_pts[moved], want[moved], atol=1e-4, rtol=1e-4)
    assert not torch.allclose(b_pts[~moved], want[~moved], atol=1e-3)
    if a.gaussian is not None and a.gaussian.ndim == 3:
        want = rotate_gaussian(a.gaussian, cos, sin)
        torch.testing.assert_close(b.gaussian[moved], want[moved], atol=1e-4, rtol=1e-4)


@pytest.mark.parametrize(("growth", "power"), [("linear", 1), ("quadratic", 2)])
def test_residual_growth_scales_the_offsets_by_the_step(growth: str, power: int) -> None:
    from cftraj.models.components import cv_offsets

    torch.manual_seed(0)
    plain = build_model("v-lstm", {"hidden_dim": 8}, CTX)
    grown = build_model("v-lstm", {"hidden_dim": 8, "residual_growth": growth}, CTX)
    grown.load_state_dict(plain.state_dict())
    batch = random_batch(1, [3, 2])
    cv = batch.hist[:, -1][:, None] + cv_offsets(batch, 3)
    ratio = (grown.predict(batch).mean - cv) / (plain.predict(batch).mean - cv)
    want = (torch.arange(1, 4.0) / 3) ** power
    torch.testing.assert_close(ratio, want[None, :, None].expand_as(ratio), rtol=1e-4, atol=1e-5)

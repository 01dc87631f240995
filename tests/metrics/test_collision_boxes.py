"""Oriented-box collisions: hand-worked geometry, shapely, and a loop reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import cftraj.metrics.collisions as collisions
from cftraj.metrics import box_corners, boxes_overlap, colliding_agents_boxes, headings_from_motion
from tests.metrics import _reference as ref


def _overlap(a, b, dtype=torch.float64):
    """Boxes given as (cx, cy, heading, length, width)."""
    a = torch.tensor(a, dtype=dtype)
    b = torch.tensor(b, dtype=dtype)
    return bool(boxes_overlap(a[:2], a[2], a[3], a[4], b[:2], b[2], b[3], b[4]))


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_axis_aligned_touching_and_gap(dtype):
    a = (0.0, 0.0, 0.0, 2.0, 1.0)  # spans x in [-1, 1], y in [-0.5, 0.5]
    assert _overlap(a, (2.0, 1.0, 0.0, 2.0, 1.0), dtype)  # corner to corner
    assert _overlap(a, (2.0, 0.3, 0.0, 2.0, 1.0), dtype)  # edge to edge
    assert _overlap(a, (0.5, 0.0, 0.0, 0.2, 0.2), dtype)  # contained
    assert not _overlap(a, (2.001, 1.0, 0.0, 2.0, 1.0), dtype)
    assert not _overlap(a, (2.0, 1.001, 0.0, 2.0, 1.0), dtype)


def test_tiny_gap_float64():
    a = (0.0, 0.0, 0.0, 2.0, 1.0)
    assert not _overlap(a, (2.0 + 1e-7, 1.0, 0.0, 2.0, 1.0))
    assert not _overlap(a, (2.0, 1.0 + 1e-7, 0.0, 2.0, 1.0))
    # Within the documented 1e-9 m tolerance still counts as touching.
    assert _overlap(a, (2.0 + 1e-10, 1.0, 0.0, 2.0, 1.0))


def test_rotated_45_degrees():
    h = math.sqrt(0.5)  # half-diagonal of a unit square
    square = (0.0, 0.0, 0.0, 1.0, 1.0)
    # A diamond whose left vertex touches the square's right edge.
    assert _overlap(square, (0.5 + h, 0.0, math.pi / 4, 1.0, 1.0))
    assert not _overlap(square, (0.5 + h + 1e-6, 0.0, math.pi / 4, 1.0, 1.0))
    # Diamond off the square's corner along the diagonal: the axis-aligned bounding boxes
    # overlap for c < 0.5 + h, but the shapes only do for c <= (1 + h) / 2, which only the
    # diamond's own axes can tell.
    limit = (1 + h) / 2
    assert _overlap(square, (limit - 1e-6, limit - 1e-6, math.pi / 4, 1.0, 1.0))
    assert not _overlap(square, (0.9, 0.9, math.pi / 4, 1.0, 1.0))
    assert not _overlap((0.9, 0.9, math.pi / 4, 1.0, 1.0), square)  # symmetric
    # Both rotated by 45 degrees: the same as the axis-aligned case in a rotated frame.
    c, s = math.cos(math.pi / 4), math.sin(math.pi / 4)
    assert _overlap((0, 0, math.pi / 4, 2, 1), (2 * c - 1 * s, 2 * s + 1 * c, math.pi / 4, 2, 1))
    assert not _overlap((0, 0, math.pi / 4, 2, 1), (2.01 * c - s, 2.01 * s + c, math.pi / 4, 2, 1))


def test_box_corners_match_shapely():
    rng = np.random.default_rng(0)
    for _ in range(20):
        cx, cy, heading = rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-math.pi, math.pi)
        length, width = rng.uniform(0.5, 4), rng.uniform(0.5, 2)
        corners = box_corners(
            torch.tensor([cx, cy], dtype=torch.float64),
            torch.tensor(heading, dtype=torch.float64),
            torch.tensor(length, dtype=torch.float64),
            torch.tensor(width, dtype=torch.float64),
        ).numpy()
        expected = np.array(ref.shapely_rect(cx, cy, heading, length, width).exterior.coords[:4])
        # Same four points (shapely starts elsewhere on the ring).
        dist = np.linalg.norm(corners[:, None] - expected[None], axis=-1)
        assert np.all(dist.min(axis=1) < 1e-12)
        # Counter-clockwise: positive signed area.
        x, y = corners[:, 0], corners[:, 1]
        assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0
        # Front-right corner lies ahead along the heading and to the right of it.
        offset = corners[0] - [cx, cy]
        fwd = np.array([math.cos(heading), math.sin(heading)])
        assert offset @ fwd == pytest.approx(length / 2)
        assert offset @ [-fwd[1], fwd[0]] == pytest.approx(-width / 2)


def test_random_boxes_match_shapely_intersects():
    rng = np.random.default_rng(1)
    n = 600
    a = np.stack(
        [
            rng.uniform(-3, 3, n),
            rng.uniform(-3, 3, n),
            rng.uniform(-math.pi, math.pi, n),
            rng.uniform(0.2, 4, n),
            rng.uniform(0.2, 2, n),
        ],
        -1,
    )
    b = np.stack(
        [
            rng.uniform(-3, 3, n),
            rng.uniform(-3, 3, n),
            rng.uniform(-math.pi, math.pi, n),
            rng.uniform(0.2, 4, n),
            rng.uniform(0.2, 2, n),
        ],
        -1,
    )
    ta, tb = torch.from_numpy(a), torch.from_numpy(b)
    got = boxes_overlap(
        ta[:, :2], ta[:, 2], ta[:, 3], ta[:, 4], tb[:, :2], tb[:, 2], tb[:, 3], tb[:, 4]
    )
    expected = [
        ref.shapely_rect(*p).intersects(ref.shapely_rect(*q)) for p, q in zip(a, b, strict=True)
    ]
    np.testing.assert_array_equal(got.numpy(), expected)
    assert 0.2 < np.mean(expected) < 0.8  # both outcomes are well represented


def test_boxes_overlap_broadcasts():
    centers = torch.tensor([[0.0, 0.0], [3.0, 0.0], [10.0, 0.0]])
    zero, length, width = torch.tensor(0.0), torch.tensor(4.0), torch.tensor(2.0)
    got = boxes_overlap(centers[:, None], zero, length, width, centers[None], zero, length, width)
    expected = torch.tensor([[True, True, False], [True, True, False], [False, False, True]])
    torch.testing.assert_close(got, expected)


def test_headings_forward_fill_when_stopped():
    # +x, stop, stop, +y, stop; the last step's tiny jitter is below min_step.
    traj = torch.tensor([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 1.0], [1.0, 1.0005]])
    got = headings_from_motion(traj, None)
    np.testing.assert_allclose(got.numpy(), [0, 0, 0, 0, math.pi / 2, math.pi / 2], atol=1e-7)
    # Moving -x: pi (math convention), held while stopped.
    traj = torch.tensor([[0.0, 0.0], [-1.0, 0.0], [-1.0, 0.0]])
    np.testing.assert_allclose(headings_from_motion(traj, None).numpy(), [math.pi] * 3, atol=1e-7)


def test_headings_before_motion_use_heading0():
    # Stopped for two steps, then moves +y. Two agents, heading0 given per agent.
    traj = torch.tensor(
        [
            [[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 1.0]],
            [[2.0, 0.0], [2.0, 0.0], [3.0, 0.0], [4.0, 0.0]],
        ]
    )
    heading0 = torch.tensor([1.0, -2.0])
    got = headings_from_motion(traj, None, heading0=heading0)
    expected = [[1.0, 1.0, 1.0, math.pi / 2], [-2.0, -2.0, 0.0, 0.0]]
    np.testing.assert_allclose(got.numpy(), expected, atol=1e-7)
    # Without heading0, the fallback is 0.
    np.testing.assert_allclose(headings_from_motion(traj, None)[0, :3].numpy(), [0, 0, 0])


def test_headings_first_step_after_gap_looks_ahead():
    traj = torch.tensor([[0.0, 0.0], [9.0, 9.0], [0.0, 1.0], [0.0, 2.0]])
    valid = torch.tensor([True, False, True, True])
    got = headings_from_motion(traj, valid)
    # Step 0 has no usable motion (its neighbour is missing); step 2 uses 2 -> 3.
    np.testing.assert_allclose(got[[0, 2, 3]].numpy(), [0, math.pi / 2, math.pi / 2], atol=1e-7)


def test_headings_random_match_loop():
    rng = np.random.default_rng(2)
    steps = rng.normal(size=(3, 5, 8, 2))
    steps[rng.random((3, 5, 8)) < 0.3] = 0.0  # stops
    traj = np.cumsum(steps, axis=-2)
    valid = rng.random((3, 5, 8)) < 0.8
    heading0 = rng.uniform(-3, 3, size=(3, 5))
    got = headings_from_motion(
        torch.from_numpy(traj), torch.from_numpy(valid), torch.from_numpy(heading0)
    ).numpy()
    for b, n in np.ndindex(3, 5):
        expected = ref.headings(traj[b, n], valid[b, n], heading0[b, n])
        np.testing.assert_allclose(
            got[b, n][valid[b, n]], np.array(expected)[valid[b, n]], atol=1e-12
        )


def test_parallel_lanes_do_not_collide_but_crossing_cars_do():
    # Two 4.5 x 1.8 m cars driving +x in lanes 2 m apart: 0.2 m gap sideways.
    xs = torch.arange(5, dtype=torch.float64)
    lane0 = torch.stack([xs, torch.zeros(5, dtype=torch.float64)], -1)
    traj = torch.stack([lane0, lane0 + torch.tensor([0.0, 2.0], dtype=torch.float64)])
    length = torch.tensor([4.5, 4.5], dtype=torch.float64)
    width = torch.tensor([1.8, 1.8], dtype=torch.float64)
    assert colliding_agents_boxes(traj, None, length, width).tolist() == [False, False]
    # Had the boxes faced +y (wrong headings), they would overlap.
    assert colliding_agents_boxes(
        traj[:, :1], None, length, width, heading0=torch.full((2,), math.pi / 2)
    ).tolist() == [True, True]
    # The second car moving +y through the first car's lane.
    crossing = traj.clone()
    crossing[1] = torch.stack([torch.full((5,), 1.0), torch.linspace(-8.0, 8.0, 5)], -1)
    assert colliding_agents_boxes(crossing, None, length, width).tolist() == [True, True]


def test_interpolated_points_take_the_heading_of_the_segment_end():
    # A (2 m x 0.2 m) drives +x to the origin, then turns to +y. Half-way through the turn
    # segment, at (0, 1), it faces +y (end-step heading); facing +x (start-step heading)
    # it would reach the small box B at (0.8, 1).
    a = [[-2.0, 0.0], [0.0, 0.0], [0.0, 2.0]]
    b = [[0.8, 1.0]] * 3
    traj = torch.tensor([a, b], dtype=torch.float64)
    length = torch.tensor([2.0, 0.2], dtype=torch.float64)
    width = torch.tensor([0.2, 0.2], dtype=torch.float64)
    assert colliding_agents_boxes(traj, None, length, width).tolist() == [False, False]
    # Sanity check of the geometry: a +x box at (0, 1) does hit B.
    static = torch.tensor([[[0.0, 1.0]], [[0.8, 1.0]]], dtype=torch.float64)
    assert colliding_agents_boxes(static, None, length, width).tolist() == [True, True]


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_static_boxes_touching_at_corners_collide(dtype):
    # Centres sqrt(5) apart: exactly the sum of the half-diagonals.
    traj = torch.tensor([[[0.0, 0.0], [0.0, 0.0]], [[2.0, 1.0], [2.0, 1.0]]], dtype=dtype)
    assert colliding_agents_boxes(traj, None, 2.0, 1.0).tolist() == [True, True]
    traj[1, :, 0] += 0.001
    assert colliding_agents_boxes(traj, None, 2.0, 1.0).tolist() == [False, False]


@pytest.mark.parametrize("with_others", [False, True])
def test_random_scenes_match_shapely_loop(with_others):
    rng = np.random.default_rng(3 + with_others)
    n_scenes, n_agents, n_steps = 3, 6, 4
    steps = rng.normal(scale=0.8, size=(n_scenes, n_agents, n_steps, 2))
    steps[rng.random(steps.shape[:3]) < 0.25] = 0.0
    traj = rng.uniform(-1.5, 1.5, size=(n_scenes, n_agents, 1, 2)) + np.cumsum(steps, axis=-2)
    valid = rng.random((n_scenes, n_agents, n_steps)) < 0.85
    length = rng.uniform(0.5, 2.5, size=(n_scenes, n_agents))
    width = rng.uniform(0.3, 1.0, size=(n_scenes, n_agents))
    heading0 = rng.uniform(-3, 3, size=(n_scenes, n_agents))
    others = traj + rng.normal(scale=0.5, size=traj.shape) if with_others else None
    others_valid = rng.random(valid.shape) < 0.85 if with_others else None

    def t(x):
        return None if x is None else torch.from_numpy(x)

    got = colliding_agents_boxes(
        t(traj), t(valid), t(length), t(width), t(heading0), t(others), t(others_valid)
    )
    expected = np.stack(
        [
            ref.colliding_boxes(
                traj[s],
                valid[s],
                length[s],
                width[s],
                heading0[s],
                None if others is None else others[s],
                None if others_valid is None else others_valid[s],
            )
            for s in range(n_scenes)
        ]
    )
    np.testing.assert_array_equal(got.numpy(), expected)
    assert 0 < expected.sum() < expected.size


def test_box_chunking_gives_the_same_answer(monkeypatch):
    rng = np.random.default_rng(9)
    traj = torch.from_numpy(rng.uniform(0, 6.0, size=(5, 4, 3, 2)))
    valid = torch.from_numpy(rng.random((5, 4, 3)) < 0.8)
    whole = colliding_agents_boxes(traj, valid, 1.5, 0.8)
    assert 0 < whole.sum() < whole.numel()
    monkeypatch.setattr(collisions, "_CHUNK_ELEMENTS", 1)
    torch.testing.assert_close(colliding_agents_boxes(traj, valid, 1.5, 0.8), whole)


def test_box_argument_errors():
    traj = torch.zeros(3, 4, 2)
    with pytest.raises(ValueError, match="length"):
        colliding_agents_boxes(traj, None, torch.ones(2), 1.0)
    with pytest.raises(ValueError, match="heading0"):
        colliding_agents_boxes(traj, None, 1.0, 1.0, heading0=torch.zeros(4))

"""benchmarks/studies/recall_by_time.py: the recall per time bucket against a direct loop."""

from __future__ import annotations

import numpy as np

from tests._benchmarks import load_benchmark

study = load_benchmark("recall_by_time")


def test_recall_by_time_matches_a_direct_loop() -> None:
    rng = np.random.default_rng(0)
    n_fut, dt, edges = 25, 0.2, [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    gt = rng.integers(0, n_fut + 1, 500)  # n_fut: never truly collides
    pred = np.where(rng.random(500) < 0.5, rng.integers(0, n_fut, 500), n_fut)
    hits, counts = study.recall_by_time(pred, gt, dt, n_fut, edges)
    want_hits, want_counts = np.zeros(5, int), np.zeros(5, int)
    for p, g in zip(pred, gt, strict=True):
        if g == n_fut:
            continue
        t = (g + 1) * dt
        b = next(i for i in range(5) if edges[i] < t <= edges[i + 1] + 1e-9)
        want_counts[b] += 1
        want_hits[b] += p < n_fut
    assert counts.tolist() == want_counts.tolist()
    assert hits.tolist() == want_hits.tolist()
    assert counts.sum() == (gt < n_fut).sum()


def test_a_collision_on_a_bucket_edge_counts_in_the_earlier_bucket() -> None:
    # Step 4 at 0.2 s is 1.0 s after the last observation: the (0, 1] bucket.
    hits, counts = study.recall_by_time(np.array([0, 25]), np.array([4, 5]), 0.2, 25, [0, 1, 2])
    assert counts.tolist() == [1, 1] and hits.tolist() == [1, 0]
    # Step 2 at 0.1 s is 0.3 s, though 3 * 0.1 is 0.30000000000000004: the (0, 0.3] one.
    hits, counts = study.recall_by_time(np.array([0]), np.array([2]), 0.1, 50, [0, 0.3, 0.6])
    assert counts.tolist() == [1, 0] and hits.tolist() == [1, 0]

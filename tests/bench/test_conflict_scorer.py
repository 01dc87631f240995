"""benchmarks/studies/conflict_scorer.py: the cross-validated recall at a budget of kept
rows, worked by hand, and the datasets' pairs pooled by row."""

from __future__ import annotations

import pytest
import torch

from tests._benchmarks import load_benchmark

study = load_benchmark("conflict_scorer")


def _pairs(truly, pairs, labels) -> object:
    n = len(truly)
    pi = torch.tensor([a for a, _ in pairs])
    pj = torch.tensor([b for _, b in pairs])
    return study.Pairs(
        x=torch.zeros(len(pairs), 1), y=torch.tensor(labels), pi=pi, pj=pj,
        focal=torch.ones(n, dtype=torch.bool), truly=torch.tensor(truly),
    )  # fmt: skip


def test_best_recall_worked_by_hand() -> None:
    # A: rows 0, 1 truly collide, their pair scored 0.9; a phantom pair at 0.8, one at 0.1.
    a = _pairs([True, True, False, False, False, False], [(0, 1), (2, 3), (4, 5)],
               [True, False, False])  # fmt: skip
    # B: rows 0, 1 truly collide, their pair scored only 0.2; a phantom pair at 0.85.
    b = _pairs([True, True, False, False], [(0, 1), (2, 3)], [True, False])
    scores = [torch.tensor([0.9, 0.8, 0.1]), torch.tensor([0.2, 0.85])]
    got = study.best_recall([a, b], scores, [1.0, 1.5, 2.0])
    # 4 truly colliding rows of 10. At most 4 kept: t = 0.9 keeps A's true pair (recall
    # 0.5, 2 rows); 6: still 0.5 (t = 0.85 and 0.8 add phantoms only), the fewest rows
    # kept; 8: t = 0.2 adds B's true pair, recall 1 with 8 rows kept.
    assert [(r, k) for r, k, _ in got] == [(0.5, 20.0), (0.5, 20.0), (1.0, 80.0)]
    assert got[0][2] == pytest.approx(0.9) and got[2][2] == pytest.approx(0.2)
    # Nothing kept is always allowed: a budget of none gives no recall.
    assert study.best_recall([a, b], scores, [0.0])[0][:2] == (0.0, 0.0)


def test_a_threshold_grid_of_quantiles_where_the_scores_are_many() -> None:
    gen = torch.Generator().manual_seed(0)
    n = 300
    truly = torch.rand(2 * n, generator=gen) < 0.1
    pairs = [(2 * i, 2 * i + 1) for i in range(n)]
    labels = [bool(truly[2 * i]) for i in range(n)]
    p = _pairs(truly.tolist(), pairs, labels)
    score = torch.rand(n, generator=gen)
    exact = study.best_recall([p], [score], [1.5, 3.0], n_thresholds=10_000)
    grid = study.best_recall([p], [score], [1.5, 3.0], n_thresholds=50)
    for (r_exact, _, _), (r_grid, _, _) in zip(exact, grid, strict=True):
        assert r_grid <= r_exact + 1e-12  # a coarser grid can only miss the best
        assert r_grid >= r_exact - 0.15

"""benchmarks/collisions.py: the table over training seeds and the cache's key."""

from __future__ import annotations

import statistics

import torch

from tests._benchmarks import load_benchmark

collisions = load_benchmark("collisions")


def _rows(cs: float, cf: float, rmse_cs: float, rmse_cf: float) -> dict:
    def row(pp: float, rmse: float) -> dict[str, float]:
        return {"pred_pred": pp, "pred_gt": pp / 2, "ade": rmse / 4, "rmse5": rmse}

    return {"cs-lstm": row(cs, rmse_cs), "cf-lstm": row(cf, rmse_cf)}


def test_seed_table_takes_each_ratio_seed_by_seed() -> None:
    seeds = [_rows(20.0, 10.0, 10.0, 10.0), _rows(10.0, 8.0, 8.0, 8.4)]
    text = collisions.seed_table(seeds)
    cf = next(line for line in text.splitlines() if line.startswith("| cf-lstm"))
    cells = [c.strip() for c in cf.strip("|").split("|")]
    # Mean of the per-seed ratios 0.5 and 0.8, not the ratio of the means (9 / 15).
    ratios = [0.5, 0.8]
    assert cells[2] == f"{statistics.mean(ratios):.2f} ± {statistics.stdev(ratios):.2f}"
    assert cells[1] == f"{statistics.mean([10.0, 8.0]):.2f} ± {statistics.stdev([10.0, 8.0]):.2f}"
    rmse = [1.0, 8.4 / 8.0]
    assert cells[7] == f"{statistics.mean(rmse):.3f} ± {statistics.stdev(rmse):.3f}"
    cs = next(line for line in text.splitlines() if line.startswith("| cs-lstm"))
    assert "| 1.00 ± 0.00 |" in cs


def test_cache_key_follows_the_weights_and_the_settings() -> None:
    a, b = torch.nn.Linear(2, 2), torch.nn.Linear(2, 2)
    plain = collisions.Variant("cs-lstm", "cs-lstm")
    joint = collisions.Variant("cs-lstm + joint", "cs-lstm", collisions.JOINT)
    key = collisions.cache_key(plain, a, "m")
    assert key == collisions.cache_key(plain, a, "m")
    assert key != collisions.cache_key(plain, b, "m")  # other weights
    assert key != collisions.cache_key(joint, a, "m")  # other test-time settings
    assert key != collisions.cache_key(plain, a, "other data")
    b.load_state_dict(a.state_dict())
    assert key == collisions.cache_key(plain, b, "m")

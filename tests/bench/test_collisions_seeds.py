"""benchmarks/studies/collisions.py: the table over training seeds and the cache's key."""

from __future__ import annotations

import statistics

import torch

from cftraj.bench import collisions_page
from tests._benchmarks import load_benchmark

collisions = load_benchmark("collisions")


def _rows(cs: float, cf: float, rmse_cs: float, rmse_cf: float, gt: float) -> dict:
    def row(pp: float, rmse: float) -> dict:
        by_split = {"highway": rmse / 4, "local": rmse / 2}
        rates = {"pred_pred": pp, "pred_gt": pp / 2, "gt": gt, "false": pp / 3, "samples": 2 * pp}
        return {**rates, "recall": 0.5, "ade": rmse / 4, "ade_by_split": by_split, "rmse5": rmse}

    return {"cv": row(30.0, 12.0), "cs-lstm": row(cs, rmse_cs), "cf-lstm": row(cf, rmse_cf)}


def test_seed_table_takes_each_ratio_seed_by_seed() -> None:
    seeds = [_rows(20.0, 10.0, 10.0, 10.0, 1.0), _rows(10.0, 8.0, 8.0, 8.4, 2.0)]
    text = collisions_page.seed_table(seeds)
    cf = next(line for line in text.splitlines() if line.startswith("| cf-lstm"))
    cells = [c.strip() for c in cf.strip("|").split("|")]
    # Mean of the per-seed ratios to the truth 10 and 4, not the ratio of the means.
    ratios = [10.0, 4.0]
    assert cells[2] == f"{statistics.mean(ratios):.1f} ± {statistics.stdev(ratios):.1f}"
    assert cells[1] == f"{statistics.mean([10.0, 8.0]):.2f} ± {statistics.stdev([10.0, 8.0]):.2f}"
    rmse = [1.0, 8.4 / 8.0]
    assert cells[10] == f"{statistics.mean(rmse):.3f} ± {statistics.stdev(rmse):.3f}"
    worst = [10.0 / 12.0, 8.4 / 12.0]  # every scenario's ADE over cv's, the largest
    assert cells[8] == f"{statistics.mean(worst):.3f} ± {statistics.stdev(worst):.3f}"
    cs = next(line for line in text.splitlines() if line.startswith("| cs-lstm"))
    assert cs.rstrip().endswith("| 1.000 ± 0.000 |")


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


def test_a_scored_variants_key_follows_the_scorer_file_not_its_path(tmp_path) -> None:
    from cftraj.models.components.conflicts import ConflictScorer

    a = torch.nn.Linear(2, 2)
    first, second = tmp_path / "a.safetensors", tmp_path / "b.safetensors"
    torch.manual_seed(0)
    ConflictScorer(hidden=2).save(first)
    second.write_bytes(first.read_bytes())
    key = collisions.cache_key(collisions.scored(first, 0.4), a, "m")
    assert key == collisions.cache_key(collisions.scored(second, 0.4), a, "m")
    assert key != collisions.cache_key(collisions.scored(first, 0.3), a, "m")
    ConflictScorer(hidden=2, pairs="predicted+cv").save(second)
    assert key != collisions.cache_key(collisions.scored(second, 0.4), a, "m")
    # A scorer of the predicted+cv pairs names its variant for what it does.
    assert collisions.scored(first, 0.4).label.endswith("scored conflicts kept (p ≥ 0.4)")
    assert collisions.scored(second, 0.3).label.endswith("kept or committed (p ≥ 0.3)")

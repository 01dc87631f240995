"""benchmarks/release/seed_tables.py: the README's tables from evaluation files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests._benchmarks import load_benchmark

seed_tables = load_benchmark("seed_tables")

SCENES = ("highway", "local", "intersection", "aggressive")


def _write(folder: Path, model: str, ade: list[float], rmse5: list[float], min_ade=None) -> None:
    entries = []
    for i, split in enumerate(SCENES):
        metrics = {
            "ade": ade[i],
            "rmse": {h: rmse5[i] * float(h) / 5 for h in ("1.0", "2.0", "3.0", "4.0", "5.0")},
            "collision_rate": {"pred_pred": 0.01 * (i + 1), "pred_gt": 0.02, "gt": 0.0},
        }
        if min_ade is not None:
            metrics["min_ade"] = min_ade[i]
        entries.append({"model": model, "split": split, "metrics": metrics})
    # The average as cftraj evaluate writes it: the unweighted mean of the scenarios.
    avg = {
        "ade": sum(ade) / 4,
        "rmse": {h: sum(rmse5) / 4 * float(h) / 5 for h in ("1.0", "2.0", "3.0", "4.0", "5.0")},
        "collision_rate": {"pred_pred": 0.025, "pred_gt": 0.02, "gt": 0.0},
    }
    entries.append({"model": model, "split": "average", "metrics": avg})
    (folder / f"{model}.json").write_text(json.dumps(entries))


def test_tables_bold_the_lowest_and_hold_each_model_to_cv(tmp_path: Path) -> None:
    _write(tmp_path, "cv", [1.0, 1.5, 6.0, 8.0], [4.0, 6.0, 20.0, 26.0])
    # Better than CV everywhere but on the highway.
    _write(tmp_path, "v-lstm", [1.1, 1.0, 3.0, 5.0], [4.4, 5.0, 14.0, 18.0])
    # Its one sample is worse than CV everywhere, its best of K better except locally.
    _write(tmp_path, "s-gan", [8.0] * 4, [27.0] * 4, min_ade=[0.9, 1.6, 5.0, 7.0])
    results = seed_tables.load(tmp_path, ["cv", "v-lstm", "s-gan"])
    text = seed_tables.render(results, {"s-gan"})
    assert "| highway | **1.000** | 1.100 | 8.000 |" in text
    assert "| local | 1.500 | **1.000** | 8.000 |" in text
    # 100 × the rates, two decimals.
    assert "| aggressive | **4.00** | **4.00** | **4.00** |" in text
    # RMSE ratio of the averages: (4.4 + 5 + 14 + 18) / (4 + 6 + 20 + 26) = 41.4 / 56.
    assert f"| v-lstm | {41.4 / 56:.3f} | local, intersection, aggressive |" in text
    assert "| cv | 2.80 / 5.60 / 8.40 / 11.20 / 14.00 |" in text  # 56 / 4 = 14 at 5 s
    assert "| s-gan | " in text and "minADE < CV's ADE: highway, intersection, aggressive |" in text


def test_all_four_and_refusals(tmp_path: Path) -> None:
    _write(tmp_path, "cv", [1.0, 1.5, 6.0, 8.0], [4.0, 6.0, 20.0, 26.0])
    _write(tmp_path, "cs-lstm", [1.0, 1.0, 3.0, 5.0], [4.0, 5.0, 14.0, 18.0])
    text = seed_tables.render(seed_tables.load(tmp_path, ["cv", "cs-lstm"]), set())
    assert "| all four |" in text  # equal to CV's ADE on the highway counts
    with pytest.raises(SystemExit, match="no evaluation of vae"):
        seed_tables.load(tmp_path, ["cv", "vae"])
    (tmp_path / "one.json").write_text(json.dumps({"split": "highway", "metrics": {}}))
    with pytest.raises(SystemExit, match="--split all"):
        seed_tables.load(tmp_path, ["one"])


def test_the_tables_are_written_as_the_results_page_renders_them(tmp_path: Path) -> None:
    from cftraj.bench.tables import read_table

    _write(tmp_path, "cv", [1.0, 1.5, 6.0, 8.0], [4.0, 6.0, 20.0, 26.0])
    _write(tmp_path, "v-lstm", [1.1, 1.0, 3.0, 5.0], [4.4, 5.0, 14.0, 18.0])
    results = seed_tables.load(tmp_path, ["cv", "v-lstm"])
    paths = seed_tables.write_tables(results, set(), tmp_path / "t", "seed-9", "cmd")
    assert [p.name for p in paths] == [
        f"seed-9-{s}.json" for s in ("ade", "rmse-5s", "pred-pred", "pred-gt", "against-cv")
    ]
    ade = read_table(paths[0])
    assert ade.command == "cmd" and ade.about == "ADE (m)"
    assert ade.rows[1] == ("local", "1.500", "**1.000**")
    assert ade.markdown() in seed_tables.render(results, set())
    # The committed page's tables have the same shape as those written here.
    committed = read_table(
        Path(__file__).resolve().parents[2] / "docs/results/tables/results/seed-1-ade.json"
    )
    assert committed.columns[0] == ade.columns[0] and committed.align[:2] == ade.align[:2]

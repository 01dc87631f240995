"""benchmarks/release/seed_means.py: mean ± std over training seeds of evaluation files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tests._benchmarks import load_benchmark

seed_means = load_benchmark("seed_means")


def _write(path: Path, ade: float, rmse5: float, pp: float, pg: float) -> Path:
    avg = {
        "ade": ade,
        "rmse": {"5.0": rmse5},
        "collision_rate": {"pred_pred": pp, "pred_gt": pg, "gt": 0.0},
    }
    # A scenario entry first, to check that only the average is read.
    other = {**avg, "ade": 99.0}
    path.write_text(
        json.dumps([{"split": "highway", "metrics": other}, {"split": "average", "metrics": avg}])
    )
    return path


def test_mean_and_sample_std_against_numpy(tmp_path: Path) -> None:
    ades, rmses = [2.4, 2.5, 2.7], [9.9, 10.1, 10.6]
    files = [
        _write(tmp_path / f"s{i}.json", a, r, 0.1 + 0.01 * i, 0.12)
        for i, (a, r) in enumerate(zip(ades, rmses, strict=True))
    ]
    text = seed_means.markdown([("gmm", files)])
    row = next(line for line in text.splitlines() if line.startswith("| gmm | 3 |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[2] == f"{np.mean(ades):.3f} ± {np.std(ades, ddof=1):.3f}"
    assert cells[3] == f"{np.mean(rmses):.3f} ± {np.std(rmses, ddof=1):.3f}"
    assert cells[4] == "11.00 ± 1.00"  # pred-pred in %: 10, 11, 12
    assert cells[5] == "12.00 ± 0.00"
    # Each file's own row follows.
    assert f"| gmm | {files[1]} | 2.500 | 10.100 | 11.00 | 12.00 |" in text


def test_one_seed_has_zero_std(tmp_path: Path) -> None:
    text = seed_means.markdown([("none", [_write(tmp_path / "a.json", 2.0, 9.0, 0.1, 0.1)])])
    assert "| none | 1 | 2.000 ± 0.000 |" in text


def test_bad_inputs_are_named(tmp_path: Path) -> None:
    with pytest.raises(SystemExit, match="expected LABEL=FILE"):
        seed_means.parse_variant("gmm")
    with pytest.raises(SystemExit, match="no such evaluation"):
        seed_means.average_entry(tmp_path / "missing.json")
    one = tmp_path / "one.json"
    one.write_text(json.dumps({"split": "test", "metrics": {}}))
    with pytest.raises(SystemExit, match="--split all"):
        seed_means.average_entry(one)

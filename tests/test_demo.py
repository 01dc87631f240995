"""End to end: ``cftraj demo --fast`` writes a complete report (slow: a few minutes)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cftraj.cli import main


@pytest.mark.slow
def test_demo_fast_writes_the_report(tmp_path: Path) -> None:
    out = tmp_path / "report"
    assert main(["demo", "--fast", "--out", str(out)]) == 0
    results = json.loads((out / "results.json").read_text())
    variants = {e["variant"] for e in results}
    assert {"cv", "cs-lstm", "s-gan", "cf-lstm", "cf-lstm matching=none"} <= variants
    splits = {e["split"] for e in results}
    assert {"highway", "local", "intersection", "aggressive", "average"} <= splits
    for e in results:
        assert {"model", "dataset", "split", "n_trajectories", "metrics"} <= set(e)
        m = e["metrics"]
        assert {"ade", "fde", "rmse", "collision_rate"} <= set(m)
        assert set(m["collision_rate"]) == {"pred_pred", "pred_gt", "gt"}
        assert set(m["rmse"]) == {"1.0", "2.0", "3.0", "4.0", "5.0"}
    report = (out / "report.md").read_text()
    for title in ("Collision rate (%), prediction vs prediction", "RMSE (m) at 5.0 s", "Ablation"):
        assert title in report
    for fig in ("horizons.png", "trajectories.png"):
        assert (out / "figures" / fig).stat().st_size > 10_000
    for split in ("highway", "local", "intersection", "aggressive"):
        assert f"views/{split}.html" in report and (out / "views" / f"{split}.html").is_file()

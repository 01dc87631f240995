"""The benchmark runner: units, resume, results schema, report tables and figures."""

from __future__ import annotations

import json
from pathlib import Path

from cftraj.bench.report import aggregate, markdown_table, report_tables
from cftraj.bench.runner import Benchmark, Budget, with_averages, write_report
from cftraj.data.registry import DatasetInfo


def test_benchmark_runs_resumes_and_reports(tmp_path: Path, toy_dataset: DatasetInfo) -> None:
    kw = dict(
        dataset="toy",
        data_dir=tmp_path,
        out=tmp_path / "bm",
        models=["cv", "v-lstm"],
        seeds=[0, 1],
        ablations=(),
        budget=Budget(max_epochs=1),
        log=lambda s: None,
    )
    bench = Benchmark(**kw)
    entries = bench.run()
    assert len(entries) == 4 and {e["variant"] for e in entries} == {"cv", "v-lstm"}
    units = sorted(p.name for p in (tmp_path / "bm" / "units").glob("*.json"))
    assert units == [
        "cv__main__s0.json",
        "cv__main__s1.json",
        "v-lstm__main__s0.json",
        "v-lstm__main__s1.json",
    ]
    # A second run reuses finished units: removing a trained model's run folder shows it.
    for run in (tmp_path / "bm" / "runs").rglob("model.safetensors"):
        run.unlink()
    again = Benchmark(**kw).run()
    assert json.dumps(again, sort_keys=True) == json.dumps(entries, sort_keys=True)

    for run in (tmp_path / "bm" / "units").glob("*.json"):
        run.unlink()
    bench = Benchmark(**kw)
    entries = bench.run()
    report = write_report(bench, entries, "cftraj benchmark --dataset toy", 1.0)
    text = report.read_text()
    assert "Collision rate (%), prediction vs prediction" in text and "± " in text
    results = json.loads((tmp_path / "bm" / "results.json").read_text())
    for e in results:
        assert {"model", "dataset", "split", "n_trajectories", "metrics", "seed", "variant"} <= set(
            e
        )
    assert (tmp_path / "bm" / "figures" / "horizons.png").stat().st_size > 1000
    assert (tmp_path / "bm" / "figures" / "trajectories.png").stat().st_size > 1000


def test_tables_mean_std_and_bold() -> None:
    def entry(variant: str, seed: int, ade: float) -> dict:
        return {
            "variant": variant,
            "seed": seed,
            "split": "s",
            "model": variant,
            "metrics": {
                "ade": ade,
                "collision_rate": {"pred_pred": 0.1, "pred_gt": 0.2, "gt": 0.0},
            },
        }

    entries = [entry("a", 0, 1.0), entry("a", 1, 3.0), entry("b", 0, 1.5), entry("b", 1, 1.5)]
    agg = aggregate(entries, "ade")
    assert agg[("a", "s")] == (2.0, 2.0**0.5, 2) and agg[("b", "s")] == (1.5, 0.0, 2)
    table = markdown_table(["s"], ["a", "b"], lambda r, c: agg.get((c, r)), row_title="split")
    assert "| s | 2.000 ± 1.414 | **1.500 ± 0.000** |" in table
    titles = [t for t, _ in report_tables(with_averages(entries))]
    assert "ADE (m)" in titles

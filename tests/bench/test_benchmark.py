"""The benchmark runner: units, resume, results schema, report tables and figures."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cftraj.bench.report import markdown_table, report_tables, write_report
from cftraj.bench.runner import Benchmark, Budget
from cftraj.data.registry import DatasetInfo
from cftraj.results import aggregate, with_averages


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
    assert (tmp_path / "bm" / "figures" / "curves.png").stat().st_size > 1000
    assert "figures/curves.png" in text
    # The scene views of the most colliding windows, linked from the report.
    views = sorted((tmp_path / "bm" / "views").glob("*.html"))
    assert views and all(f"views/{v.name}" in text for v in views)
    assert 'id="cftraj-data"' in views[0].read_text()
    # Provenance: versions, seeds and which test data, in the report and beside it.
    prov = json.loads((tmp_path / "bm" / "provenance.json").read_text())
    assert prov["seeds"] == [0, 1] and "torch" in prov["versions"]
    digest = prov["test_windows_sha256"]
    assert len(digest) == 64 and digest in text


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


def test_ngsim_average_leaves_out_the_pooled_split() -> None:
    from cftraj.results import with_averages

    def entry(split: str, ade: float, n: int) -> dict:
        return {
            "model": "cv",
            "variant": "cv",
            "seed": 0,
            "ablation": False,
            "dataset": "ngsim",
            "split": split,
            "n_trajectories": n,
            "metrics": {"ade": ade},
        }

    entries = [entry("all-locations", 5.0, 30), entry("us-101", 2.0, 10), entry("i-80", 4.0, 20)]
    avg = [e for e in with_averages(entries) if e["split"] == "average"]
    assert len(avg) == 1
    assert avg[0]["metrics"]["ade"] == 3.0 and avg[0]["n_trajectories"] == 30


def test_ablation_labels_known_and_free_form() -> None:
    from cftraj.bench.runner import ABLATIONS
    from cftraj.commands.benchmark import _ablations
    from cftraj.errors import CftrajError

    assert _ablations("all", ABLATIONS) == ABLATIONS and _ablations("none", ABLATIONS) == ()
    known, weighted, both = _ablations(
        "matching=none, l1_weight=0.1, l1_weight=1+teacher.n_components=8", ABLATIONS
    )
    assert known.label == "cf-lstm matching=none" and not known.needs_teacher
    assert weighted.label == "cf-lstm l1_weight=0.1" and weighted.needs_teacher
    assert weighted.model_overrides == {"l1_weight": 0.1} and weighted.teacher_overrides == {}
    assert both.model_overrides == {"l1_weight": 1} and both.teacher_overrides == {
        "n_components": 8
    }
    assert weighted.slug != both.slug
    with pytest.raises(CftrajError, match="unknown ablation 'bogus'"):
        _ablations("bogus", ABLATIONS)
    with pytest.raises(CftrajError, match="l1_wieght"):
        _ablations("l1_wieght=0.1", ABLATIONS)
    with pytest.raises(CftrajError, match="l1_weight"):
        _ablations("l1_weight=-1", ABLATIONS)


def test_the_summary_shows_a_sampling_model_by_its_best_of_k_too() -> None:
    from cftraj.bench.report import summary_lines

    def entry(variant: str, ade: float, **extra: object) -> dict:
        metrics = {"ade": ade, "rmse": {"5.0": 3 * ade}, **extra}
        metrics["collision_rate"] = {"pred_pred": 0.1, "pred_gt": 0.1, "gt": 0.0}
        return {"model": variant, "variant": variant, "seed": 0, "dataset": "synthetic",
                "split": "average", "n_trajectories": 10, "metrics": metrics}  # fmt: skip

    lines = summary_lines([entry("cv", 4.0), entry("s-gan", 10.2, min_ade=1.8, k=20)])
    assert "minADE (K)" in lines[0]
    gan = next(line for line in lines if line.startswith("s-gan"))
    assert gan.split()[1] == "10.200" and gan.endswith("1.800 (20)")
    assert next(line for line in lines if line.startswith("cv")).endswith("-")

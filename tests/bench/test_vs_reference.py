"""benchmarks/perf/vs_reference.py: its children are valid programs, and the test RMSE
at 5 s it gives a kept model is the evaluation's own."""

from __future__ import annotations

from pathlib import Path

import pytest

from cftraj.bench.ngsim_synthetic import write_synthetic
from cftraj.cli import main
from cftraj.data.registry import CollisionGeometry, get_dataset
from cftraj.evaluate import evaluate_windows
from cftraj.models import create_predictor
from tests._benchmarks import load_benchmark

vs = load_benchmark("vs_reference")


@pytest.mark.parametrize("name", ["_REF_CHILD", "_REF_TTA_CHILD"])
def test_the_reference_children_compile_with_the_reference_arguments(name: str) -> None:
    compile(vs._REFERENCE_ARGS + getattr(vs, name), name, "exec")


def test_time_to_accuracy_test_rmse_is_the_evaluation_rmse_at_5_s(tmp_path: Path) -> None:
    csv = write_synthetic(tmp_path / "raw", 30_000, "csv", 20.0, 3)[0]
    data = tmp_path / "prepared"
    assert main(["prepare", "ngsim", "--input", str(csv), "--out", str(data)]) == 0
    got = vs._test_rmse5("cv", data, 1)
    ws = get_dataset("ngsim").load(data, "all-locations", "test")
    _, metrics = evaluate_windows(
        create_predictor("cv"), ws, horizons=(5.0,), geometry=CollisionGeometry("circle", 0.1)
    )
    assert got == pytest.approx(metrics["rmse"]["5.0"], rel=1e-5)

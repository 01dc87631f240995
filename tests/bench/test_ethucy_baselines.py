"""benchmarks/studies/ethucy_baselines.py: a finished run is evaluated, not trained
again, its result written beside its folder (evaluate refuses to write into the
folder it reads) and read from cftraj evaluate's list of entries."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from tests._benchmarks import load_benchmark

baselines = load_benchmark("ethucy_baselines")


def test_a_finished_run_is_evaluated_beside_its_folder(tmp_path: Path, monkeypatch) -> None:
    run = tmp_path / "cs-lstm" / "eth"
    run.mkdir(parents=True)
    (run / "model.safetensors").write_bytes(b"weights")
    (run / "run.json").write_text(json.dumps({"train_seconds": 12.5, "epochs": 3}))
    calls = []

    def fake_run(cmd: list[str], log: Path, threads: int) -> tuple[int, float]:
        calls.append(cmd[3])  # the cftraj subcommand
        out = Path(cmd[cmd.index("--out") + 1])
        assert run not in out.parents  # not inside the folder evaluate reads
        entries = [{"split": "eth", "metrics": {"ade": 0.5}}]
        out.write_text(json.dumps(entries))
        return 0, 1.0

    monkeypatch.setattr(baselines, "_run", fake_run)
    args = argparse.Namespace(out=tmp_path, data_dir=tmp_path, seed=0, max_epochs=None,
                              limit_train_batches=None, set=[], threads=1)  # fmt: skip
    entry = baselines.train_and_evaluate("cs-lstm", "eth", args)
    assert calls == ["evaluate"]  # trained already: not again
    assert entry["metrics"] == {"ade": 0.5}
    assert entry["timing"]["train_s"] == 12.5
    assert (tmp_path / "cs-lstm" / "eth.eval.json").is_file()
    # A second call reads the result: nothing runs.
    assert baselines.train_and_evaluate("cs-lstm", "eth", args)["metrics"] == {"ade": 0.5}
    assert calls == ["evaluate"]

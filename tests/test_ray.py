"""``--ray``: simulate and benchmark as Ray tasks give the same files and results as one
machine, a killed worker's task is run again, a failing unit leaves the others going,
and without Ray the flag is a clear error."""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path

import pytest

from cftraj.cli import main

ray = pytest.importorskip("ray", reason="the ray extra is not installed")


def _files(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


def _entries(path: Path) -> list[dict]:
    return [{k: v for k, v in e.items() if k != "seconds"} for e in json.loads(path.read_text())]


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ray") / "syn"
    assert (
        main(["simulate", "--clips", "80", "--seed", "11", "--workers", "2", "--out", str(out)])
        == 0
    )
    return out


def test_simulate_on_ray_writes_the_same_files(tmp_path: Path) -> None:
    args = ["simulate", "--clips", "24", "--seed", "11", "--workers", "2"]
    assert main([*args, "--out", str(tmp_path / "local")]) == 0
    assert main([*args, "--ray", "local", "--out", str(tmp_path / "ray")]) == 0
    local, on_ray = _files(tmp_path / "local"), _files(tmp_path / "ray")
    assert local.keys() == on_ray.keys() and "manifest.json" in local
    assert local == on_ray


BENCH = ["benchmark", "--dataset", "synthetic", "--models", "cv,cs-lstm", "--seeds", "2",
         "--max-steps", "20", "--ablations", "none"]  # fmt: skip


def _worker_killer(name: str, stop: threading.Event, killed: list[int]) -> None:
    """SIGKILL the first Ray worker seen running the task ``name`` (its process title)."""
    while not stop.is_set() and not killed:
        for pid in os.listdir("/proc"):
            if not pid.isdigit():
                continue
            try:
                cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
            except OSError:
                continue
            if cmd.startswith(f"ray::{name}".encode()):
                time.sleep(0.5)  # let it start training
                os.kill(int(pid), signal.SIGKILL)
                killed.append(int(pid))
                return
        time.sleep(0.05)


def test_benchmark_on_ray_gives_the_same_results_after_a_killed_worker(
    data: Path, tmp_path: Path
) -> None:
    assert main([*BENCH, "--data-dir", str(data), "--out", str(tmp_path / "local")]) == 0
    stop, killed = threading.Event(), []
    killer = threading.Thread(target=_worker_killer, args=("_unit_task", stop, killed))
    killer.start()
    try:
        out = tmp_path / "ray"
        assert main([*BENCH, "--data-dir", str(data), "--out", str(out), "--ray", "local"]) == 0
    finally:
        stop.set()
        killer.join()
    assert killed, "no Ray worker was seen running a unit"
    expected = _entries(tmp_path / "local" / "results.json")
    assert _entries(out / "results.json") == expected
    assert any(e["model"] == "cs-lstm" and e["metrics"]["ade"] > 0 for e in expected)
    # A rerun finds every unit done and gives the same file.
    assert main([*BENCH, "--data-dir", str(data), "--out", str(out), "--ray", "local"]) == 0
    assert _entries(out / "results.json") == expected


def test_a_failing_unit_is_reported_and_the_others_finish(data: Path, tmp_path: Path) -> None:
    from cftraj.bench.runner import Benchmark, Budget, Variant
    from cftraj.errors import CftrajError

    bad = Variant("cs-lstm bad", "cs-lstm", {"no_such_option": 1}, ablation=True)
    bench = Benchmark(dataset="synthetic", data_dir=data, out=tmp_path / "bm", models=["cv"],
                      seeds=[0, 1], ablations=(bad,), budget=Budget(max_steps=5), ray="local",
                      log=lambda message: None)  # fmt: skip
    with pytest.raises(CftrajError, match=r"2 unit\(s\) failed on Ray") as failure:
        bench.run()
    assert "cs-lstm bad on all, seed 0" in str(failure.value)
    assert "no_such_option" in str(failure.value)
    assert sorted(p.name for p in (tmp_path / "bm" / "units").glob("*.json")) == [
        "cv__all__s0.json",
        "cv__all__s1.json",
    ]


def test_without_ray_the_flag_names_the_extra(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "ray", None)  # import ray now fails
    args = ["simulate", "--clips", "2", "--ray", "local", "--out", str(tmp_path / "s")]
    assert main(args) == 2
    assert "pip install 'cftraj[ray]'" in capsys.readouterr().err
    assert not (tmp_path / "s").exists()

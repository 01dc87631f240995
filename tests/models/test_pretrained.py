"""The packaged models: checked against their checksums, and reproducing their provenance."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import cftraj
from cftraj.data.registry import get_dataset
from cftraj.errors import CftrajError
from cftraj.evaluate import evaluate_splits
from cftraj.models import load_predictor
from cftraj.models.pretrained import (
    MANIFEST,
    available_pretrained,
    pretrained_provenance,
    verify_pretrained,
)

ROOT = Path(cftraj.__file__).parent / "pretrained"
#: Every learned model of the benchmark is shipped.
SHIPPED = {
    *("teacher", "cf-lstm", "v-lstm", "s-lstm", "cs-lstm", "s-gan", "vae"),
    *("mfp", "matf-gan", "cvgmm-vim", "gail-gru", "ps-gail"),
}


def test_every_learned_model_is_packaged_and_small() -> None:
    assert set(available_pretrained()) == SHIPPED
    total = sum(p.stat().st_size for p in ROOT.rglob("*") if p.is_file())
    assert total < 20e6
    for name in SHIPPED:
        prov = pretrained_provenance(name)
        assert prov["steps"] > 0 and prov["train_seconds"] > 0
        assert prov["command"].startswith(f"cftraj train {name} ")
        assert len(prov["data"]["manifest_sha256"]) == 64


def test_a_damaged_file_is_refused(tmp_path: Path) -> None:
    root = tmp_path / "pretrained"
    shutil.copytree(ROOT, root)
    verify_pretrained("cs-lstm", root)  # intact
    weights = root / "cs-lstm" / "model.safetensors"
    data = bytearray(weights.read_bytes())
    data[len(data) // 2] ^= 0xFF
    weights.write_bytes(bytes(data))
    with pytest.raises(CftrajError, match="SHA-256.*reinstall"):
        verify_pretrained("cs-lstm", root)
    (root / "v-lstm" / "model.json").unlink()
    with pytest.raises(CftrajError, match="missing"):
        verify_pretrained("v-lstm", root)
    with pytest.raises(CftrajError, match="no packaged model 'nope'"):
        verify_pretrained("nope", root)
    (root / MANIFEST).write_text("[]")
    with pytest.raises(CftrajError, match="not a manifest"):
        verify_pretrained("cs-lstm", root)


def test_cli_and_api_load_the_packaged_weights(tmp_path: Path) -> None:
    model = cftraj.load_predictor("cs-lstm", pretrained=True)
    assert model.name == "cs-lstm"
    with pytest.raises(CftrajError, match="no packaged model"):
        cftraj.load_predictor("cv", pretrained=True)


#: Metrics the evaluation gained after the packaged models' checks were recorded.
ADDED_SINCE = {"collision_recall", "collision_false_rate", "collision_counts"}


def _close(got: object, want: object, path: str = "") -> None:
    if isinstance(want, dict):
        assert isinstance(got, dict) and set(got) - ADDED_SINCE == set(want) - ADDED_SINCE, path
        for k in want:
            _close(got[k], want[k], f"{path}.{k}")
    elif isinstance(want, float):
        assert got == pytest.approx(want, rel=1e-4, abs=1e-6), path
    else:
        assert got == want, path


def test_packaged_models_reproduce_their_recorded_metrics(tmp_path: Path) -> None:
    check = pretrained_provenance("cs-lstm")["check"]
    clips, seed = (int(x) for x in check["simulate"].split()[-3::2])
    data = tmp_path / "check"
    subprocess.run(
        [sys.executable, "-m", "cftraj", "simulate", "--out", str(data), "--clips", str(clips),
         "--seed", str(seed), "--workers", "2"],
        check=True, capture_output=True,
    )  # fmt: skip
    manifest = json.loads((data / "manifest.json").read_bytes())
    assert manifest  # the same dataset the packaging evaluated (digest below)
    import hashlib

    assert (
        hashlib.sha256((data / "manifest.json").read_bytes()).hexdigest()
        == (check["manifest_sha256"])
    )
    info = get_dataset("synthetic")
    for name in sorted(SHIPPED - {"teacher"}):
        want = pretrained_provenance(name)["check"]["entries"]
        got = evaluate_splits(load_predictor(name, pretrained=True), info, data, list(info.splits))
        assert len(got) == len(want) == 4
        for g, w in zip(got, want, strict=True):
            assert g["split"] == w["split"] and g["n_trajectories"] == w["n_trajectories"]
            _close(g["metrics"], w["metrics"], f"{name}/{w['split']}")


def test_packaged_models_whose_extra_is_missing_are_skipped_with_a_note(
    monkeypatch, capsys
) -> None:
    from cftraj.commands._checks import packaged_models_here
    from cftraj.models import missing_extra
    from cftraj.models.baselines.gail import GAILGRU, PSGAIL

    names = ["cs-lstm", "gail-gru", "ps-gail"]
    assert missing_extra("cs-lstm") is None and missing_extra("cv") is None
    if missing_extra("gail-gru") is None:  # the rl extra is installed here
        assert packaged_models_here(names) == names
        assert capsys.readouterr().err == ""
    for cls in (GAILGRU, PSGAIL):
        monkeypatch.setattr(cls, "extra_modules", ("cftraj_no_such_module",))
    assert missing_extra("gail-gru") == "rl"
    assert packaged_models_here(names) == ["cs-lstm"]
    err = capsys.readouterr().err
    assert "gail-gru, ps-gail need the rl extra" in err and "pip install 'cftraj[rl]'" in err

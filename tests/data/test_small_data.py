"""The small-data protocol's datasets: a proportional subset of a simulated dataset's
clips with tracker noise, read back by the ordinary loader."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cftraj.data import synthetic
from cftraj.data.noise import TrackerNoise
from cftraj.data.small_data import choose_clips, derive_small
from cftraj.errors import CftrajError
from tests.sim._tiny import tiny_dataset


@pytest.fixture(scope="module")
def tiny() -> Path:
    return tiny_dataset()


def test_choose_clips_keeps_every_scenario_and_part_in_proportion() -> None:
    clips = [
        {"clip": i, "scenario": s, "part": p}
        for i, (s, p) in enumerate(
            [("highway", "train")] * 60 + [("highway", "test")] * 20 + [("local", "val")] * 20
        )
    ]
    got = choose_clips(clips, 10, seed=3)
    groups = [(c["scenario"], c["part"]) for c in got]
    assert groups.count(("highway", "train")) == 6
    assert groups.count(("highway", "test")) == 2 and groups.count(("local", "val")) == 2
    assert [c["clip"] for c in got] == sorted(c["clip"] for c in got)
    assert choose_clips(clips, 10, seed=3) == got and choose_clips(clips, 10, seed=4) != got
    with pytest.raises(CftrajError, match="asked for 101 clips of a dataset of 100"):
        choose_clips(clips, 101, seed=0)


def test_a_derived_dataset_is_the_subset_jittered(tiny: Path, tmp_path: Path) -> None:
    source = json.loads((tiny / "manifest.json").read_text())
    n = max(2, len(source["clips"]) // 2)
    out = tmp_path / "small"
    noise = TrackerNoise(std=0.3, corr_time=0.5)
    manifest = derive_small(tiny, out, n, noise, seed=1)
    assert json.loads((out / "manifest.json").read_text()) == manifest
    assert manifest["derived"]["tracker_noise"] == {"std": 0.3, "corr_time": 0.5}
    assert manifest["stats"]["total"]["clips"] == len(manifest["clips"])
    kept = manifest["clips"]
    assert {c["clip"] for c in kept} <= {c["clip"] for c in source["clips"]}
    # The same clips, rows and frames; the positions moved by about the noise's std.
    before = synthetic.read_clip_rows(tiny, kept)
    after = synthetic.read_clip_rows(out, kept)
    assert after[["clip", "frame", "agent_id"]].equals(before[["clip", "frame", "agent_id"]])
    moved = np.concatenate([after["x"] - before["x"], after["y"] - before["y"]])
    assert 0.2 < float(np.std(moved)) < 0.4
    assert np.array_equal(after["length"], before["length"])
    # The ordinary loader reads it; a second call never replaces the folder.
    assert synthetic.load_windows(out, "all", "train").num_windows > 0
    with pytest.raises(CftrajError, match="exists already"):
        derive_small(tiny, out, n, noise, seed=1)


def _ethucy(root: Path, frames: int = 41) -> Path:
    """An ETH/UCY-shaped folder: every recording two walkers over ``frames`` frames 10
    ids apart (the real files' grid), the same in all_data/, train/ and val/."""
    from cftraj.data.ethucy import RECORDINGS

    lines = [f"{10 * f}.0\t{p}.0\t{0.4 * f:.2f}\t{p:.1f}" for f in range(frames) for p in (1, 2)]
    for part, suffix in (("all_data", ""), ("train", "_train"), ("val", "_val")):
        (root / part).mkdir(parents=True)
        for name in RECORDINGS:
            (root / part / f"{name}{suffix}.txt").write_text("\n".join(lines) + "\n")
    return root


def test_an_ethucy_slice_keeps_the_first_part_of_training_and_the_test_whole(
    tmp_path: Path,
) -> None:
    from cftraj.data.ethucy import read_ethucy_file
    from cftraj.data.small_data import slice_ethucy

    src = _ethucy(tmp_path / "src")
    info = slice_ethucy(src, tmp_path / "out", 0.25)
    out = tmp_path / "out"
    # Frames 0..400: the first quarter is frames 0..100, 11 of the 41 frames, 2 walkers.
    train = read_ethucy_file(out / "train" / "biwi_eth_train.txt")
    assert (train.frame0, train.frame_step, train.valid.shape) == (0, 10, (2, 11))
    assert info["files"]["train/biwi_eth_train.txt"] == {"lines": 82, "kept": 22}
    assert info["files"]["val/students001_val.txt"]["kept"] == 22
    assert (out / "all_data" / "biwi_eth.txt").read_text().count("\n") == 82
    # The kept lines are the source's, cell for cell.
    src_lines = (src / "train" / "biwi_eth_train.txt").read_text().splitlines()
    assert (out / "train" / "biwi_eth_train.txt").read_text().splitlines() == src_lines[:22]
    assert json.loads((out / "slice.json").read_text())["fraction"] == 0.25


def test_an_ethucy_slice_refuses_what_it_cannot_do_and_leaves_nothing(tmp_path: Path) -> None:
    from cftraj.data.small_data import slice_ethucy
    from cftraj.errors import DataError

    src = _ethucy(tmp_path / "src")
    with pytest.raises(CftrajError, match="fraction must be in"):
        slice_ethucy(src, tmp_path / "a", 0.0)
    (tmp_path / "b").mkdir()
    with pytest.raises(CftrajError, match="exists already"):
        slice_ethucy(src, tmp_path / "b", 0.5)
    with pytest.raises(DataError, match="not an ETH/UCY folder"):
        slice_ethucy(tmp_path / "b", tmp_path / "c", 0.5)
    bad = src / "train" / "crowds_zara02_train.txt"
    bad.write_text("0.0\t1.0\t1.0\n")
    with pytest.raises(DataError, match="crowds_zara02_train.txt: line 1 has 3 columns"):
        slice_ethucy(src, tmp_path / "d", 0.5)
    assert not (tmp_path / "d").exists() and not (tmp_path / "d.partial").exists()

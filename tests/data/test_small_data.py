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

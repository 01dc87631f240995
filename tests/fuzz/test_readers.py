"""Fuzzing the five readers of users' files: every failure is the project's own error.

The CSV/TSV tracks reader (``load_tracks``), the ETH/UCY reader, the NGSIM readers
(period text files and the CSV export, then cleaning), the highD reader (a recording's
three files, one broken, then cleaning) and the run-folder reader
(``load_model`` and a prediction) take hostile files from :mod:`tests.fuzz.strategies`.
Each must load the file into finite arrays or raise :class:`~cftraj.errors.CftrajError`
naming the file; any other exception fails the test.  A warning (a unit that looks
wrong) is allowed.

The default run tries 100 files per reader; ``-m slow`` runs 1,000 per reader
and prints the counts (loaded / refused)::

    python -m pytest tests/fuzz -m slow -s
"""

from __future__ import annotations

import json
import os
import tempfile
import warnings
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cftraj.data.ethucy import read_ethucy_file
from cftraj.data.grid import GridSpec
from cftraj.data.highd import HIGHD, discover_recordings, read_recording
from cftraj.data.ngsim import clean_period, read_ngsim_csv, read_ngsim_txt
from cftraj.data.scene import Scene, scene_from_table
from cftraj.data.table import load_tracks
from cftraj.data.windows import WindowSpec
from cftraj.errors import CftrajError, CftrajWarning
from cftraj.models import build_model, load_model
from cftraj.models.learned import META_FILE, WEIGHTS_FILE, LearnedPredictor, ModelContext
from cftraj.models.learned import save_model as save

from ..conftest import toy_scene
from .strategies import (
    HIGHD_TRACK_COLUMNS,
    damage_meta,
    damage_weights,
    ethucy_file,
    highd_files,
    ngsim_csv_file,
    ngsim_txt_file,
    tracks_file,
)

DEFAULT_EXAMPLES = 100
SLOW_EXAMPLES = 1000


def _scene_is_finite(scene: Scene) -> None:
    assert np.isfinite(scene.positions).all() and np.isfinite(scene.velocities).all()
    assert scene.valid.any() and scene.dt > 0


def _try(read: Callable[[], str], name: str) -> str:
    """``loaded`` or ``refused`` (a CftrajError naming the file ``name``); anything
    else propagates and fails the test."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CftrajWarning)
        try:
            return read()
        except CftrajError as exc:
            assert name in str(exc), f"the message does not name {name}: {exc}"
            return "refused"


# -- the readers, one input each ------------------------------------------------------------


def read_tracks(case: tuple[bytes, str]) -> str:
    raw, suffix = case
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"tracks{suffix}"
        path.write_bytes(raw)

        def read() -> str:
            _scene_is_finite(load_tracks(path, dt=0.1))
            return "loaded"

        return _try(read, path.name)


def read_ethucy(raw: bytes) -> str:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "crowds_zara01.txt"
        path.write_bytes(raw)

        def read() -> str:
            _scene_is_finite(read_ethucy_file(path))
            return "loaded"

        return _try(read, path.name)


def _period_is_finite(period) -> None:  # noqa: ANN001
    for value in vars(period).values():
        if isinstance(value, np.ndarray) and value.dtype.kind == "f":
            assert np.isfinite(value).all()


def read_ngsim(case: tuple[str, bytes]) -> str:
    fmt, raw = case
    with tempfile.TemporaryDirectory() as tmp:
        if fmt == "txt":
            path = Path(tmp) / "us-101" / "trajectories-0750am-0805am.txt"
        else:
            path = Path(tmp) / "NGSIM.csv"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(raw)

        def read() -> str:
            periods = [read_ngsim_txt(path)] if fmt == "txt" else read_ngsim_csv(path)[0]
            for period in periods:
                _period_is_finite(clean_period(period))
            return "loaded"

        return _try(read, path.name)


def read_highd(files: dict[str, bytes]) -> str:
    with tempfile.TemporaryDirectory() as tmp:
        for kind, raw in files.items():
            (Path(tmp) / f"01_{kind}.csv").write_bytes(raw)

        def read() -> str:
            (rec,) = discover_recordings([tmp], HIGHD)
            raw, _ = read_recording(rec, HIGHD)
            _period_is_finite(clean_period(raw))
            return "loaded"

        return _try(read, "01_")


def _saved_model(folder: Path) -> Path:
    """A small V-LSTM saved as training saves it (model.safetensors + model.json)."""
    if not (folder / WEIGHTS_FILE).is_file():
        torch.manual_seed(0)
        context = ModelContext(
            WindowSpec(0.4, 8, 12),
            dataset="toy",
            grid=GridSpec.metric(9, 9, 1.0),
        )
        config = {"embed_dim": 8, "hidden_dim": 16, "dyn_dim": 8, "decoder_dim": 16}
        save(build_model("v-lstm", config, context), folder)
    return folder


SCENE = scene_from_table(toy_scene(3, n_agents=4, n_frames=24), 0.4)


def read_run(case: tuple[bytes, bytes], base: Path) -> str:
    meta, weights = case
    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp) / "run"
        run.mkdir()
        (run / META_FILE).write_bytes(meta)
        (run / WEIGHTS_FILE).write_bytes(weights)

        def read() -> str:
            model = load_model(run)  # a refusal here names the run folder
            if isinstance(model, LearnedPredictor):
                try:
                    pred = model.predict(SCENE)
                except CftrajError as exc:  # names the window, or the scene
                    assert "window" in str(exc) or SCENE.name in str(exc), exc
                    return "refused at predict"
                assert torch.isfinite(pred.mean).all()
            return "loaded"

        return _try(read, str(run))


# -- hypothesis drivers -------------------------------------------------------------------------


def _fuzz(strategy: st.SearchStrategy, check: Callable[[object], str], n: int) -> Counter:
    counts: Counter = Counter()

    @settings(
        max_examples=n,
        deadline=None,
        database=None,
        suppress_health_check=list(HealthCheck),
    )
    @given(case=strategy)
    def run(case: object) -> None:
        counts[check(case)] += 1

    run()
    return counts


NGSIM = st.one_of(
    st.tuples(st.just("txt"), ngsim_txt_file()), st.tuples(st.just("csv"), ngsim_csv_file())
)


@st.composite
def _run_folder(draw: st.DrawFn, base: Path) -> tuple[bytes, bytes]:
    meta = json.loads((base / META_FILE).read_text())
    data = draw(st.data())
    return damage_meta(meta, data), damage_weights((base / WEIGHTS_FILE).read_bytes(), data)


@pytest.fixture(scope="module")
def saved_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _saved_model(tmp_path_factory.mktemp("fuzz-run"))


READERS: dict[str, tuple[Callable[[Path], st.SearchStrategy], Callable]] = {
    "load_tracks": (lambda base: tracks_file(), lambda base: read_tracks),
    "ethucy": (lambda base: ethucy_file(), lambda base: read_ethucy),
    "ngsim": (lambda base: NGSIM, lambda base: read_ngsim),
    "highd": (lambda base: highd_files(), lambda base: read_highd),
    "run folder": (_run_folder, lambda base: lambda case: read_run(case, base)),
}


@pytest.mark.parametrize("reader", list(READERS))
def test_reader_loads_or_refuses_with_its_own_error(reader: str, saved_run: Path) -> None:
    strategy, check = READERS[reader]
    counts = _fuzz(strategy(saved_run), check(saved_run), DEFAULT_EXAMPLES)
    assert sum(counts.values()) >= DEFAULT_EXAMPLES // 2


@pytest.mark.slow
@pytest.mark.parametrize("reader", list(READERS))
def test_reader_takes_a_thousand_fuzzed_inputs(reader: str, saved_run: Path) -> None:
    strategy, check = READERS[reader]
    counts = _fuzz(strategy(saved_run), check(saved_run), SLOW_EXAMPLES)
    total = sum(counts.values())
    line = (
        f"fuzz {reader}: {total} inputs, {counts['loaded']} loaded, "
        f"{total - counts['loaded']} refused with CftrajError"
        + (
            f" ({counts['refused at predict']} at predict)"
            if "refused at predict" in counts
            else ""
        )
        + ", 0 other exceptions"
    )
    print(line)
    report = os.environ.get("CFTRAJ_FUZZ_REPORT")
    if report:
        with open(report, "a") as fh:
            fh.write(line + "\n")
    assert total >= SLOW_EXAMPLES


def _one_vehicle_recording(folder: Path, *, frame: str = "frame", meta_id: str = "id"):
    """A one-row highD recording in ``folder`` whose tracks header spells ``frame`` and
    whose tracksMeta header spells ``id`` as given; what the reader makes of it."""
    folder.mkdir()
    header = ",".join(frame if c == "frame" else c for c in HIGHD_TRACK_COLUMNS)
    row = {"frame": "31", "id": "1", "x": "200.0", "y": "25.5", "width": "4.5"}
    row |= {"height": "1.9", "laneId": "7"}
    cells = ",".join(row.get(c, "0") for c in HIGHD_TRACK_COLUMNS)
    (folder / "01_tracks.csv").write_text(f"{header}\n{cells}\n")
    (folder / "01_tracksMeta.csv").write_text(f"{meta_id},class,drivingDirection\n1,Car,2\n")
    (folder / "01_recordingMeta.csv").write_text(
        "id,frameRate,upperLaneMarkings,lowerLaneMarkings\n1,25,8.5;12;15.5;19,21.5;25;28.5;32\n"
    )
    (rec,) = discover_recordings([folder], HIGHD)
    return read_recording(rec, HIGHD)[0]


def _same_vehicles(a, b) -> None:  # noqa: ANN001
    for field in ("vehicle_id", "frame", "x", "y"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))


def test_highd_header_with_a_spaced_name_is_read_by_its_stripped_name(tmp_path: Path) -> None:
    # Found by the fuzz test above: the header's "Frame " matched "frame" once stripped,
    # but pyarrow kept the space and raised its own KeyError.
    spaced = _one_vehicle_recording(tmp_path / "spaced", frame="Frame ")
    _same_vehicles(spaced, _one_vehicle_recording(tmp_path / "plain"))


def test_highd_metadata_header_with_a_spaced_name_is_read_by_its_stripped_name(
    tmp_path: Path,
) -> None:
    # The metadata files go through pandas, which kept "id " as it was, as pyarrow did.
    spaced = _one_vehicle_recording(tmp_path / "spaced", meta_id="id ")
    _same_vehicles(spaced, _one_vehicle_recording(tmp_path / "plain"))

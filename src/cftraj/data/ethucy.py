"""ETH/UCY pedestrian recordings and the leave-one-scene-out protocol.

Files are tab-separated ``frame_id pedestrian_id x y`` rows without header, ``x`` and
``y`` in metres.  Frames of one pedestrian are 10 ids apart, which is 0.4 s.

Protocol (as in Social-GAN): observe 8 points, predict 12, windows slide one frame; an
agent is evaluated where present in all 20 frames, and a window counts where at least
2 agents are.  Test scene ``s`` uses its full recordings in ``all_data/``; training and
validation use the ``train/`` and ``val/`` files of all other recordings.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd

from cftraj.data.scene import AGENT_TYPES, Scene, scene_from_table
from cftraj.data.table import check_input_file, read_text_csv, validate_tracks
from cftraj.data.windows import WindowSet, WindowSpec, windows_from_scenes
from cftraj.errors import DataError

DT = 0.4
SPEC = WindowSpec(dt=DT, n_hist=8, n_fut=12, min_focal=2)

RECORDINGS: tuple[str, ...] = (
    "biwi_eth",
    "biwi_hotel",
    "crowds_zara01",
    "crowds_zara02",
    "crowds_zara03",
    "students001",
    "students003",
    "uni_examples",
)

#: Test recordings of each leave-one-out scene.
SCENES: dict[str, tuple[str, ...]] = {
    "eth": ("biwi_eth",),
    "hotel": ("biwi_hotel",),
    "univ": ("students001", "students003"),
    "zara1": ("crowds_zara01",),
    "zara2": ("crowds_zara02",),
}

PARTS = ("train", "val", "test")


def read_ethucy_file(path: str | Path) -> Scene:
    """One recording as a Scene (pedestrians, dt = 0.4 s).

    The text may be UTF-8, UTF-16/32 or latin-1 (:func:`~cftraj.data.table.read_text_csv`).

    Raises:
        DataError: naming the file and the line: a line without exactly 4 columns, a
            cell that is not a number, a frame id off the recording's grid, ...
    """
    path = check_input_file(path)
    try:
        raw = read_text_csv(
            path, sep=r"\s+", header=None, dtype=str, keep_default_na=False, engine="c"
        )
    except pd.errors.EmptyDataError:
        raise DataError(f"{path}: file is empty") from None
    except pd.errors.ParserError as exc:
        m = re.search(r"Expected (\d+) fields in line (\d+), saw (\d+)", str(exc))
        if m is None:
            raise DataError(f"{path}: not a 4-column 'frame ped x y' file: {exc}") from None
        expected, line, saw = m.groups()
        if expected == "4":
            raise DataError(f"{path}: line {line} has {saw} columns, {_EXPECTED}") from None
        raise DataError(f"{path}: line 1 has {expected} columns, {_EXPECTED}") from None
    if len(raw) == 0:
        raise DataError(f"{path}: file is empty")
    if raw.shape[1] != 4:
        raise DataError(f"{path}: line 1 has {raw.shape[1]} columns, {_EXPECTED}")
    # A short line comes back with empty trailing cells.
    short = (raw == "").to_numpy().any(axis=1)
    if short.any():
        i = int(np.argmax(short))
        n = int((raw.iloc[i] != "").sum())
        raise DataError(f"{path}: line {i + 1} has {n} columns, {_EXPECTED}")
    raw.columns = ["frame", "agent_id", "x", "y"]
    df = validate_tracks(raw, path, csv_header=False)
    df["type"] = AGENT_TYPES.index("pedestrian")
    return scene_from_table(
        df,
        DT,
        metadata={"name": path.stem, "source": "ethucy"},
        where=str(path),
        row_label=lambda i: f"line {i + 1}",
    )


_EXPECTED = "expected 4 (frame_id pedestrian_id x y, separated by tabs or spaces)"


def check_root(data_dir: Path) -> None:
    """Refuse ``data_dir`` unless it holds ``all_data/``, ``train/`` and ``val/``."""
    missing = [d for d in ("all_data", "train", "val") if not (data_dir / d).is_dir()]
    if missing:
        raise DataError(
            f"{data_dir}: not an ETH/UCY folder (missing {', '.join(missing)}/; expected "
            "all_data/, train/ and val/ as in the community's release)"
        )


def split_files(data_dir: str | Path, scene: str, part: str) -> list[Path]:
    """Files of one leave-one-out split part (``train``, ``val`` or ``test``)."""
    data_dir = Path(data_dir)
    if scene not in SCENES:
        raise DataError(f"unknown ETH/UCY scene {scene!r}; choose from {', '.join(SCENES)}")
    if part not in PARTS:
        raise DataError(f"unknown split part {part!r}; choose from {', '.join(PARTS)}")
    check_root(data_dir)
    test = SCENES[scene]
    if part == "test":
        files = [data_dir / "all_data" / f"{name}.txt" for name in test]
    else:
        files = [data_dir / part / f"{name}_{part}.txt" for name in RECORDINGS if name not in test]
    missing = [str(f) for f in files if not f.is_file()]
    if missing:
        raise DataError(f"ETH/UCY file(s) not found: {', '.join(missing)}")
    return files


def load_split(data_dir: str | Path, scene: str, part: str) -> list[Scene]:
    """Scenes (one per recording) of a split part."""
    return [read_ethucy_file(f) for f in split_files(data_dir, scene, part)]


def load_windows(data_dir: str | Path, scene: str, part: str, spec: WindowSpec = SPEC) -> WindowSet:
    """Windows of a split part under the standard protocol."""
    ws = windows_from_scenes(load_split(data_dir, scene, part), spec)
    ws.metadata.update({"dataset": "ethucy", "split": scene, "part": part})
    return ws

"""Synthetic NGSIM inputs of the real format and size, for the benchmarks and the bad-input
harness (``benchmarks/perf/ngsim_prepare.py``, ``vs_reference.py``, ``benchmarks/qa/``):
vehicles driving in six lanes of a 600 m section at 10 Hz, changing lanes now and then,
with a few duplicate rows and gaps, written in feet as the real files are.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from cftraj.data.ngsim.raw import TXT_COLUMNS

FOOT = 0.3048
LANE_M = 3.7
SECTION_M = 600.0
N_LANES = 6
#: (location, period key, file stem, local start hh:mm).
PERIODS = (
    ("us-101", "0750am-0805am", 7 * 60 + 50),
    ("us-101", "0805am-0820am", 8 * 60 + 5),
    ("us-101", "0820am-0835am", 8 * 60 + 20),
    ("i-80", "0400-0415", 16 * 60),
    ("i-80", "0500-0515", 17 * 60),
    ("i-80", "0515-0530", 17 * 60 + 15),
)
#: 2005-06-15 00:00 Pacific daylight time, ms since the epoch (UTC-7).
DAY0_MS = 1118818800000


def synth_period(
    n_rows: int, spacing: float, minute0: int, rng: np.random.Generator
) -> pd.DataFrame:
    """About ``n_rows`` rows of one period in the NGSIM column layout (feet)."""
    concurrent = N_LANES * SECTION_M / spacing
    n_frames = max(int(n_rows / concurrent), 900)
    speed = rng.uniform(6.0, 20.0, size=int(2 * n_rows / (SECTION_M / 12.0 / 0.1)) + 10)
    length = (SECTION_M / speed / 0.1).astype(np.int64)
    n_veh = int(np.searchsorted(np.cumsum(length), n_rows)) + 1
    speed, length = speed[:n_veh], length[:n_veh]
    entry = rng.integers(1, n_frames, size=n_veh)
    ptr = np.concatenate([[0], np.cumsum(length)])
    veh = np.repeat(np.arange(n_veh), length)
    k = np.arange(ptr[-1]) - ptr[veh]
    t = k * 0.1
    lane0 = rng.integers(0, N_LANES, size=n_veh)
    change_t = rng.uniform(0, length * 0.1)
    direction = rng.choice([-1, 0, 0, 1], size=n_veh)
    direction[(lane0 + direction < 0) | (lane0 + direction >= N_LANES)] = 0
    s = np.clip((t - change_t[veh]) / 4.0, 0.0, 1.0)
    smooth = s * s * (3 - 2 * s)
    x = (lane0[veh] + 0.5 + direction[veh] * smooth) * LANE_M + rng.normal(0, 0.05, len(t))
    wobble = 0.5 * np.sin(t * 0.3 + veh)
    y = speed[veh] * t + wobble
    lane = np.clip((x // LANE_M).astype(np.int64) + 1, 1, N_LANES)
    v_class = rng.choice([1, 2, 3], p=[0.01, 0.95, 0.04], size=n_veh)
    v_len = np.where(v_class == 3, rng.uniform(30, 60, n_veh), rng.uniform(12, 18, n_veh))
    v_wid = np.where(v_class == 3, 8.5, rng.uniform(5.5, 7.0, n_veh))
    frame = entry[veh] + k
    keep = frame <= n_frames + 600
    # Defects as in the real data: a few duplicate rows and a few gaps.
    keep &= ~((rng.random(len(t)) < 2e-4) & (k > 40))
    rows = np.nonzero(keep)[0]
    dup = rows[rng.random(len(rows)) < 2e-4]
    rows = np.sort(np.concatenate([rows, dup]), kind="stable")
    vid = veh[rows] + 1
    vel = speed[veh[rows]] / FOOT
    return pd.DataFrame(
        {
            "Vehicle_ID": vid,
            "Frame_ID": frame[rows],
            "Total_Frames": length[veh[rows]],
            "Global_Time": DAY0_MS + minute0 * 60000 + frame[rows] * 100,
            "Local_X": np.round(x[rows] / FOOT, 3),
            "Local_Y": np.round(y[rows] / FOOT, 3),
            "Global_X": np.round(6451000 + y[rows] / FOOT, 3),
            "Global_Y": np.round(1873000 + x[rows] / FOOT, 3),
            "v_length": np.round(v_len[veh[rows]], 1),
            "v_Width": np.round(v_wid[veh[rows]], 1),
            "v_Class": v_class[veh[rows]],
            "v_Vel": np.round(vel, 2),
            "v_Acc": 0.0,
            "Lane_ID": lane[rows],
            "O_Zone": 0,
            "D_Zone": 0,
            "Int_ID": 0,
            "Section_ID": 0,
            "Direction": 2,
            "Movement": 1,
            "Preceding": 0,
            "Following": 0,
            "Space_Headway": 0.0,
            "Time_Headway": 0.0,
        }
    )


def txt_frame(df: pd.DataFrame) -> pd.DataFrame:
    """A :func:`synth_period` frame in the period text files' columns and order
    (``TXT_COLUMNS``, matched without case: the export spells ``v_length``)."""
    by_lower = {c.lower(): c for c in df.columns}
    return df[[by_lower[c.lower()] for c in TXT_COLUMNS]]


def write_synthetic(workdir: Path, rows: int, fmt: str, spacing: float, seed: int) -> list[Path]:
    """Write the synthetic inputs (or reuse them); returns the paths."""
    import pyarrow as pa
    import pyarrow.csv as pcsv

    rng = np.random.default_rng(seed)
    workdir.mkdir(parents=True, exist_ok=True)
    stamp = workdir / f"inputs-{fmt}-{rows}-{spacing}-{seed}.json"
    if stamp.is_file():
        return [Path(p) for p in json.loads(stamp.read_text())]
    per = rows // len(PERIODS)
    frames = []
    paths: list[Path] = []
    for loc, span, minute0 in PERIODS:
        df = synth_period(per, spacing, minute0, rng)
        if fmt == "txt":
            folder = workdir / loc
            folder.mkdir(exist_ok=True)
            path = folder / f"trajectories-{span}.txt"
            table = pa.Table.from_pandas(txt_frame(df), preserve_index=False)
            pcsv.write_csv(
                table,
                path,
                write_options=pcsv.WriteOptions(
                    include_header=False, delimiter=" ", quoting_style="none"
                ),
            )
            paths.append(path)
        else:
            df["Location"] = loc
            frames.append(df)
    if fmt == "csv":
        path = workdir / "NGSIM_synthetic.csv"
        table = pa.Table.from_pandas(pd.concat(frames, ignore_index=True), preserve_index=False)
        pcsv.write_csv(table, path, write_options=pcsv.WriteOptions(quoting_style="none"))
        paths.append(path)
    stamp.write_text(json.dumps([str(p) for p in paths]))
    return paths

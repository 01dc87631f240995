"""Time ``cftraj prepare highd`` on one synthetic recording of the real format and size.

Writes ``01_tracks.csv``, ``01_tracksMeta.csv`` and ``01_recordingMeta.csv`` with all of
highD's columns: vehicles on a 420 m section with three lanes each way at 25 Hz, at
highway speeds (trucks slower), changing lanes now and then, boxes given by their
upper-left corner in the image frame (y down), a few duplicate rows and gaps.  A real
recording has about 500k rows (``--rows``).  Then it prepares it in a child process
pinned to ``--cores`` CPUs and prints the seconds per stage, the child's peak resident
memory and the CPU model.

    python benchmarks/perf/highd_prepare.py --rows 5e5 --workdir /tmp/highd-bench
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import pandas as pd

from cftraj.bench.timing import cpu_model, pin_cores, print_measured, print_report, run_child

FRAME_RATE = 25
SECTION_M = 420.0
#: Image y of the lane markings (metres), upper carriageway then lower; lane ids 2, 3, 4
#: and 6, 7, 8 top to bottom, as highD numbers a recording with three lanes each way.
UPPER = (8.5, 12.3, 16.1, 19.9)
LOWER = (23.6, 27.4, 31.2, 35.0)
LANE_IDS = {1: (2, 3, 4), 2: (6, 7, 8)}
TRACK_COLUMNS = (
    "frame,id,x,y,width,height,xVelocity,yVelocity,xAcceleration,yAcceleration,"
    "frontSightDistance,backSightDistance,dhw,thw,ttc,precedingXVelocity,precedingId,"
    "followingId,leftPrecedingId,leftAlongsideId,leftFollowingId,rightPrecedingId,"
    "rightAlongsideId,rightFollowingId,laneId"
).split(",")
META_COLUMNS = (
    "id,width,height,initialFrame,finalFrame,numFrames,class,drivingDirection,"
    "traveledDistance,minXVelocity,maxXVelocity,meanXVelocity,minDHW,minTHW,minTTC,"
    "numLaneChanges"
).split(",")
RECORDING_COLUMNS = (
    "id,frameRate,locationId,speedLimit,month,weekDay,startTime,duration,"
    "totalDrivenDistance,totalDrivenTime,numVehicles,numCars,numTrucks,"
    "upperLaneMarkings,lowerLaneMarkings"
).split(",")


def synth_recording(n_rows: int, rng: np.random.Generator) -> tuple[pd.DataFrame, pd.DataFrame]:
    """About ``n_rows`` track rows and the tracks' metadata, highD's columns."""
    mean_len = SECTION_M / 30.0 * FRAME_RATE
    n_veh = max(int(n_rows / mean_len), 20)
    n_frames = max(int(n_rows / 25), 2000)  # about 25 vehicles in view, as in the data
    truck = rng.random(n_veh) < 0.2
    speed = np.where(truck, rng.uniform(22, 26, n_veh), rng.uniform(25, 42, n_veh))
    length = np.where(truck, rng.uniform(12, 18, n_veh), rng.uniform(4.0, 5.2, n_veh))
    width = np.where(truck, 2.5, rng.uniform(1.7, 2.1, n_veh))
    direction = rng.integers(1, 3, n_veh)
    n_pts = (SECTION_M / speed * FRAME_RATE).astype(np.int64)
    entry = rng.integers(1, n_frames, n_veh)
    ptr = np.concatenate([[0], np.cumsum(n_pts)])
    veh = np.repeat(np.arange(n_veh), n_pts)
    k = np.arange(ptr[-1]) - ptr[veh]
    t = k / FRAME_RATE
    lane0 = np.where(truck, 2, rng.integers(0, 3, n_veh))  # 0 median .. 2 outer
    change = rng.choice([-1, 0, 0, 0, 1], n_veh)
    change[(lane0 + change < 0) | (lane0 + change > 2)] = 0
    t_change = rng.uniform(0, n_pts / FRAME_RATE)
    s = np.clip((t - t_change[veh]) / 4.0, 0.0, 1.0)
    lane_pos = lane0[veh] + change[veh] * s * s * (3 - 2 * s)  # fractional lane from the median
    d = direction[veh]
    # Image y of the centre: the median is below the upper lanes and above the lower ones.
    y_c = np.where(d == 1, UPPER[-1] - (lane_pos + 0.5) * 3.8, LOWER[0] + (lane_pos + 0.5) * 3.8)
    x_c = np.where(d == 2, speed[veh] * t, SECTION_M - speed[veh] * t)
    from_median = np.clip(np.floor(lane_pos + 0.5).astype(np.int64), 0, 2)  # crossing a marking
    lane_id = np.where(d == 1, 4 - from_median, 6 + from_median)
    frame = entry[veh] + k
    keep = frame <= n_frames
    keep &= ~((rng.random(len(t)) < 2e-4) & (k > 50))  # a few gaps
    rows = np.nonzero(keep)[0]
    dup = rows[rng.random(len(rows)) < 2e-4]  # and duplicate rows
    rows = np.sort(np.concatenate([rows, dup]), kind="stable")
    v = veh[rows]
    sign = np.where(d[rows] == 2, 1.0, -1.0)
    tracks = pd.DataFrame(0.0, index=np.arange(len(rows)), columns=TRACK_COLUMNS)
    tracks["frame"] = frame[rows]
    tracks["id"] = v + 1
    tracks["x"] = np.round(x_c[rows] - length[v] / 2, 2)
    tracks["y"] = np.round(y_c[rows] - width[v] / 2, 2)
    tracks["width"] = np.round(length[v], 2)
    tracks["height"] = np.round(width[v], 2)
    tracks["xVelocity"] = np.round(sign * speed[v], 2)
    # The columns cftraj does not read still cost parsing: fill them like the real data
    # (two decimals, neighbour ids), so the file has the real size.
    n = len(rows)
    tracks["yVelocity"] = np.round(rng.normal(0, 0.2, n), 2)
    tracks["xAcceleration"] = np.round(rng.normal(0, 0.3, n), 2)
    tracks["yAcceleration"] = np.round(rng.normal(0, 0.05, n), 2)
    tracks["frontSightDistance"] = np.round(np.where(sign > 0, SECTION_M - x_c[rows], x_c[rows]), 2)
    tracks["backSightDistance"] = np.round(SECTION_M - tracks["frontSightDistance"], 2)
    tracks["dhw"] = np.round(rng.uniform(0, 120, n), 2)
    tracks["thw"] = np.round(tracks["dhw"] / speed[v], 2)
    tracks["ttc"] = np.round(rng.uniform(0, 200, n), 2)
    tracks["precedingXVelocity"] = np.round(sign * rng.uniform(20, 40, n), 2)
    neighbours = (
        "precedingId,followingId,leftPrecedingId,leftAlongsideId,leftFollowingId,"
        "rightPrecedingId,rightAlongsideId,rightFollowingId"
    ).split(",")
    for c in neighbours:
        tracks[c] = np.where(rng.random(n) < 0.5, rng.integers(1, n_veh + 1, n), 0)
    tracks["laneId"] = lane_id[rows]
    for c in ("frame", "id", "laneId", *neighbours):
        tracks[c] = tracks[c].astype(np.int64)
    ids = np.arange(1, n_veh + 1)
    meta = pd.DataFrame(0.0, index=np.arange(n_veh), columns=META_COLUMNS)
    meta["id"] = ids
    meta["width"], meta["height"] = np.round(length, 2), np.round(width, 2)
    meta["initialFrame"], meta["finalFrame"] = entry, entry + n_pts - 1
    meta["numFrames"] = n_pts
    meta["class"] = np.where(truck, "Truck", "Car")
    meta["drivingDirection"] = direction
    return tracks, meta


def write_synthetic(workdir: Path, rows: int, seed: int) -> Path:
    """Write the recording (or reuse it); returns its folder."""
    import pyarrow as pa
    import pyarrow.csv as pcsv

    folder = workdir / f"input-{rows}-{seed}"
    if (folder / "01_recordingMeta.csv").is_file():
        return folder
    folder.mkdir(parents=True, exist_ok=True)
    tracks, meta = synth_recording(rows, np.random.default_rng(seed))
    opts = pcsv.WriteOptions(quoting_style="none")
    pcsv.write_csv(
        pa.Table.from_pandas(tracks, preserve_index=False), folder / "01_tracks.csv", opts
    )
    meta.to_csv(folder / "01_tracksMeta.csv", index=False)
    rec = pd.DataFrame(0, index=[0], columns=RECORDING_COLUMNS)
    rec["id"], rec["frameRate"], rec["speedLimit"] = 1, FRAME_RATE, -1
    rec["numVehicles"] = len(meta)
    rec["upperLaneMarkings"] = ";".join(f"{v:.2f}" for v in UPPER)
    rec["lowerLaneMarkings"] = ";".join(f"{v:.2f}" for v in LOWER)
    rec.to_csv(folder / "01_recordingMeta.csv", index=False)
    return folder


def _child(args: argparse.Namespace) -> None:
    pin_cores(args.cores)
    from cftraj.data.highd import prepare_drone

    print_measured(
        lambda: prepare_drone(
            "highd", [args.child_input], args.workdir / "prepared", stride_sec=args.stride
        )
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rows", type=float, default=5e5, help="track rows (default 5e5)")
    p.add_argument("--stride", type=float, default=1.0, help="window stride, seconds")
    p.add_argument("--cores", type=int, default=2, help="CPUs to pin the preparation to")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workdir", type=Path, default=Path("/tmp/cftraj-highd-bench"))
    p.add_argument("--child-input", default=None, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child_input is not None:
        _child(args)
        return
    t0 = time.perf_counter()
    folder = write_synthetic(args.workdir, int(args.rows), args.seed)
    print(f"input: {folder} ({time.perf_counter() - t0:.1f} s)")
    mb = sum(f.stat().st_size for f in folder.iterdir()) / 2**20
    res = run_child(__file__, args, "--child-input", str(folder))
    print_report(res, mb)
    print(f"peak RSS {res['peak_rss_mb']:.0f} MB on {args.cores} cores of {cpu_model()}")


if __name__ == "__main__":
    main()

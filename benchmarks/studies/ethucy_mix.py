"""What each ETH/UCY recording contributes to a leave-one-out training set, and how
much its walkers slow down against constant velocity.

    python benchmarks/studies/ethucy_mix.py [--data-dir ../shared/data/ethucy] [--split zara1]

For the training part of ``--split`` (every recording but the test scene's), and for
the test part, one line per recording: windows and their share (what a loss averaged
over windows weighs), rows (agents in windows: what a loss averaged over rows weighs)
and their share, and the along-track distance by which the
constant-velocity extrapolation overshoots the true position at the last future step
(median and mean over the fully observed rows walking at 0.6-1.5 m/s, in metres;
positive: the walker ends up behind where CV puts them).  A model trained on rows
learns the slow-down of the recordings that hold most rows.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from cftraj.data.registry import get_dataset
from cftraj.data.windows import WindowSet


def overshoot(ws: WindowSet) -> tuple[np.ndarray, np.ndarray]:
    """Per row: CV's along-track overshoot at the last step (m) and the last speed (m/s)."""
    h = ws.spec.n_hist
    step = ws.pos[:, h - 1] - ws.pos[:, h - 2]
    norm = np.linalg.norm(step, axis=1)
    heading = step / np.maximum(norm, 1e-9)[:, None]
    cv_end = ws.pos[:, h - 1] + ws.spec.n_fut * step
    return ((cv_end - ws.pos[:, -1]) * heading).sum(1), norm / ws.spec.dt


def table(ws: WindowSet, title: str) -> None:
    rows = np.diff(ws.window_ptr)
    row_scene = np.repeat(ws.scene_index, rows)
    over, speed = overshoot(ws)
    walking = ws.focal & (speed >= 0.6) & (speed <= 1.5)
    print(f"{title}")
    print(f"{'recording':<24} {'windows':>8} {'share':>6} {'rows':>7} {'share':>6} "
          f"{'walkers':>8} {'median':>7} {'mean':>7}")  # fmt: skip
    for i, name in enumerate(ws.scene_names):
        sel = walking & (row_scene == i)
        med = f"{np.median(over[sel]):7.3f}" if sel.any() else "      -"
        mean = f"{over[sel].mean():7.3f}" if sel.any() else "      -"
        n_rows = int(rows[ws.scene_index == i].sum())
        share = n_rows / max(len(row_scene), 1)
        n_win = int((ws.scene_index == i).sum())
        w_share = n_win / max(ws.num_windows, 1)
        print(
            f"{name:<24} {n_win:>8} {w_share:>6.1%} {n_rows:>7} {share:>6.1%} "
            f"{int(sel.sum()):>8} {med} {mean}"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data-dir", type=Path, default=Path("../shared/data/ethucy"))
    info = get_dataset("ethucy")
    ap.add_argument("--split", default="zara1", choices=info.splits)
    args = ap.parse_args()
    for part in ("train", "test"):
        ws = info.load(args.data_dir, args.split, part)
        table(ws, f"{args.split}, {part} part")
        print()


if __name__ == "__main__":
    main()

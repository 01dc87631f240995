"""CV on ETH/UCY against an independent, loop-based computation of the standard protocol.

The reference below re-implements the protocol the way Social-GAN's loader describes
it (sliding over the sorted unique frame ids of each file, a pedestrian counts where
it has all 20 frames, a window counts where at least two do) with plain numpy loops,
sharing no code with the library.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cftraj.data.ethucy import SCENES
from cftraj.data.registry import get_dataset
from cftraj.evaluate import evaluate_windows
from cftraj.models import create_predictor

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "ethucy"
pytestmark = pytest.mark.skipif(not DATA.is_dir(), reason="ETH/UCY not at ../shared/data/ethucy")


def reference_cv(files: list[Path], obs: int = 8, pred: int = 12) -> tuple[int, float, float]:
    ade_sum = fde_sum = 0.0
    n = 0
    seq = obs + pred
    for f in files:
        data = np.loadtxt(f)
        frames = np.unique(data[:, 0]).tolist()
        by_frame = [data[data[:, 0] == fr] for fr in frames]
        for idx in range(len(frames) - seq + 1):
            window = np.concatenate(by_frame[idx : idx + seq])
            tracks = []
            for ped in np.unique(window[:, 1]):
                rows = window[window[:, 1] == ped]
                rows = rows[np.argsort(rows[:, 0])]
                if (
                    len(rows) == seq
                    and rows[0, 0] == frames[idx]
                    and rows[-1, 0] == frames[idx + seq - 1]
                ):
                    tracks.append(rows[:, 2:4])
            if len(tracks) < 2:
                continue
            for xy in tracks:
                step = xy[obs - 1] - xy[obs - 2]
                guess = xy[obs - 1] + np.arange(1, pred + 1)[:, None] * step
                err = np.linalg.norm(guess - xy[obs:], axis=1)
                ade_sum += err.mean()
                fde_sum += err[-1]
                n += 1
    return n, ade_sum / n, fde_sum / n


@pytest.mark.parametrize("scene", list(SCENES))
def test_cv_matches_independent_protocol(scene: str) -> None:
    info = get_dataset("ethucy")
    ws = info.load(DATA, scene, "test")
    n, metrics = evaluate_windows(
        create_predictor("cv"), ws, horizons=info.horizons, geometry=info.collision
    )
    ref_n, ref_ade, ref_fde = reference_cv([DATA / "all_data" / f"{r}.txt" for r in SCENES[scene]])
    assert n == ref_n
    assert metrics["ade"] == pytest.approx(ref_ade, abs=5e-4)
    assert metrics["fde"] == pytest.approx(ref_fde, abs=5e-4)

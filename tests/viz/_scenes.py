"""A constructed scene whose collisions are known by hand, for the viewer's tests.

Two pedestrians walk head-on along y = 0 at 1 m/s, 8 m apart at the last observed
frame (frame 6, ``dt`` 0.5 s: 3 s of history, 7 points).  Constant velocity brings
their centres together at x = 0 four seconds later: with the discs of 0.1 m and two
interpolated points per step, first within 0.2 m at the point of 4.0 s, future step 7
(step ``s`` ends ``(s + 1) * dt`` after the last observed frame).  Truly, B turns away
(y grows 0.5 m/s from then on), so the true futures never collide.  A third walker
stands 20 m away.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

DT = 0.5
LAST_OBSERVED = 6
COLLISION_STEP = 7
AGENT_A, AGENT_B, AGENT_C = 1, 2, 3


def head_on_tracks(path: Path) -> Path:
    """Write the scene as a tracks CSV (frames 0..16) and return its path."""
    frames = np.arange(17)
    t = (frames - LAST_OBSERVED) * DT  # seconds after the last observed frame
    rows = []
    for f, s in zip(frames, t, strict=True):
        rows.append((f, AGENT_A, -4.0 + s, 0.0))
        rows.append((f, AGENT_B, 4.0 - s, max(s, 0.0) * 0.5))
        rows.append((f, AGENT_C, 0.0, 20.0))
    df = pd.DataFrame(rows, columns=["frame", "agent_id", "x", "y"])
    df["type"] = "pedestrian"
    df.to_csv(path, index=False)
    return path

"""Oriented-box geometry of vehicles, in numpy (the simulation workers stay torch-free).

A pose is ``(cx, cy, heading, length, width)``: the box centre in metres, the heading in
radians counter-clockwise from +x, and the extents along and across it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def box_separation(a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray) -> np.ndarray:
    """Separation of two oriented boxes along their best separating axis, metres.

    By the separating axis theorem two rectangles are disjoint iff their projections
    are disjoint on one of the four box axes; the result is the largest projected gap
    over those axes: ``<= 0`` when the boxes overlap (touching gives 0), otherwise a
    lower bound of their Euclidean distance.  ``separation <= tol`` is exactly
    :func:`cftraj.metrics.collisions.boxes_overlap` with slack ``tol``.

    Args:
        a, b: ``(..., 5)`` poses ``(cx, cy, heading, length, width)``; broadcast together.

    Returns:
        ``(...)`` float64 metres.
    """
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    dx, dy = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
    ca, sa = np.cos(a[..., 2]), np.sin(a[..., 2])
    cb, sb = np.cos(b[..., 2]), np.sin(b[..., 2])
    la, wa, lb, wb = a[..., 3] / 2, a[..., 4] / 2, b[..., 3] / 2, b[..., 4] / 2
    c = np.abs(ca * cb + sa * sb)  # |cos| of the relative rotation
    s = np.abs(sa * cb - ca * sb)  # |sin| of it
    gaps = np.stack(
        [
            np.abs(dx * ca + dy * sa) - (la + lb * c + wb * s),
            np.abs(dy * ca - dx * sa) - (wa + lb * s + wb * c),
            np.abs(dx * cb + dy * sb) - (lb + la * c + wa * s),
            np.abs(dy * cb - dx * sb) - (wb + la * s + wa * c),
        ]
    )
    return gaps.max(axis=0)

"""The multi-agent scene: dense agents × time arrays in metres and seconds.

A :class:`Scene` is one continuous recording (or simulation run) on one time base.
Every dataset adapter produces Scenes; windowing (:mod:`cftraj.data.windows`) cuts them
into samples.  Scenes are built from a long table (one row per agent per frame) by
:func:`scene_from_table` without Python loops over rows, agents or frames.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from cftraj.errors import CftrajWarning, DataError
from cftraj.geometry import finite_difference_velocity, linked_steps

#: Agent type codes stored in ``Scene.agent_type`` (int8).  Index = code.
AGENT_TYPES: tuple[str, ...] = ("unknown", "vehicle", "pedestrian", "cyclist", "truck")

_TYPE_ALIASES: dict[str, str] = {
    "unknown": "unknown",
    "": "unknown",
    "vehicle": "vehicle",
    "car": "vehicle",
    "auto": "vehicle",
    "automobile": "vehicle",
    "motorcycle": "vehicle",
    "bus": "truck",
    "truck": "truck",
    "pedestrian": "pedestrian",
    "ped": "pedestrian",
    "person": "pedestrian",
    "cyclist": "cyclist",
    "bicycle": "cyclist",
    "bike": "cyclist",
}

#: Dense scenes larger than this many agent-frames are refused: a wrong ``frame``
#: column (e.g. timestamps in microseconds) would otherwise allocate gigabytes.
MAX_DENSE_CELLS = 400_000_000

#: A dense scene of more than ``MAX_SPARSE_CELLS`` agent-frames may hold at most
#: ``MAX_EMPTY_RATIO`` cells per row: a stray frame id (1e8 in a file of a hundred
#: rows) would otherwise stretch the time axis to millions of empty steps.  ETH/UCY's
#: recordings hold 8 to 110 cells per row.
MAX_SPARSE_CELLS = 10_000_000
MAX_EMPTY_RATIO = 1000

#: Speeds above this (m/s, the median over the moving points of a scene) are neither
#: vehicles nor pedestrians: the coordinates are in another unit, or the time step is
#: wrong.  Millimetres make a walker's 1.3 m/s 1,300 "m/s".
MAX_PLAUSIBLE_SPEED = 100.0


def agent_type_code(name: str) -> int:
    """Code of an agent type name (case-insensitive, common aliases accepted)."""
    key = _TYPE_ALIASES.get(name.strip().lower())
    if key is None:
        raise DataError(f"unknown agent type {name!r}; known types: {', '.join(AGENT_TYPES)}")
    return AGENT_TYPES.index(key)


@dataclass(frozen=True, eq=False)
class Scene:
    """Agents × time arrays of one recording, in metres, m/s and radians.

    Attributes:
        positions: ``(N, T, 2)`` float32 agent centres in metres (zero where invalid).
        velocities: ``(N, T, 2)`` float32 in m/s (zero where invalid).
        valid: ``(N, T)`` bool, True where the agent is present.
        agent_ids: ``(N,)`` int64 ids as in the source (unique within the scene).
        agent_type: ``(N,)`` int8 codes into :data:`AGENT_TYPES`.
        dt: time step between consecutive frames of the arrays, seconds.
        frame0: source frame id of time index 0.
        frame_step: source frame ids per time index (e.g. 10 for ETH/UCY's 0.4 s steps).
        extent: optional ``(N, 2)`` float32 (length, width) in metres.
        heading: optional ``(N, T)`` float32 radians, counter-clockwise from +x.
        metadata: free-form (``source``, ``name``, ``scenario``...).
    """

    positions: np.ndarray
    velocities: np.ndarray
    valid: np.ndarray
    agent_ids: np.ndarray
    agent_type: np.ndarray
    dt: float
    frame0: int = 0
    frame_step: int = 1
    extent: np.ndarray | None = None
    heading: np.ndarray | None = None
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n, t = self.valid.shape
        checks = {
            "positions": (self.positions.shape, (n, t, 2)),
            "velocities": (self.velocities.shape, (n, t, 2)),
            "agent_ids": (self.agent_ids.shape, (n,)),
            "agent_type": (self.agent_type.shape, (n,)),
        }
        if self.extent is not None:
            checks["extent"] = (self.extent.shape, (n, 2))
        if self.heading is not None:
            checks["heading"] = (self.heading.shape, (n, t))
        for name, (got, want) in checks.items():
            if got != want:
                raise ValueError(f"Scene.{name} has shape {got}, expected {want}")
        if not self.dt > 0:
            raise ValueError(f"Scene.dt must be positive, got {self.dt}")

    @property
    def num_agents(self) -> int:
        return int(self.valid.shape[0])

    @property
    def num_frames(self) -> int:
        return int(self.valid.shape[1])

    @property
    def name(self) -> str:
        return str(self.metadata.get("name", "scene"))

    def frame_ids(self) -> np.ndarray:
        """``(T,)`` int64 source frame id of each time index."""
        return self.frame0 + self.frame_step * np.arange(self.num_frames, dtype=np.int64)


def frame_grid_step(frames: np.ndarray, agents: np.ndarray) -> int:
    """The recording's frame step: the most common step between an agent's consecutive
    frame ids (the smallest of equally common ones).

    A gcd of all ids would let one stray id change the time base of the whole file;
    the most common step does not move.  Without two frames of one agent, the most
    common step between consecutive distinct frame ids; 1 for a single frame.

    Args:
        frames: ``(R,)`` int64 frame ids of the rows.
        agents: ``(R,)`` agent ids of the rows.
    """
    order = np.lexsort((frames, agents))
    f, a = frames[order], agents[order]
    steps = np.diff(f)[(np.diff(a) == 0)]
    steps = steps[steps > 0]
    if len(steps) == 0:
        steps = np.diff(np.unique(frames))
    if len(steps) == 0:
        return 1
    values, counts = np.unique(steps, return_counts=True)
    return int(values[np.argmax(counts)])


def _frame_index(
    frames: np.ndarray,
    agents: np.ndarray,
    frame_step: int | None,
    where: str,
    row_label: Callable[[int], str],
) -> tuple[np.ndarray, int, int]:
    """Map integer frame ids to dense time indices; returns (index, frame0, step).

    The grid is ``frame0 + k * step`` with ``step`` given or :func:`frame_grid_step`,
    and its phase the one most frame ids are on; a frame id off it is an error naming
    its row (the data need fixing, or the step is finer than the most common one).
    """
    inferred = frame_step is None
    step = frame_grid_step(frames, agents) if frame_step is None else int(frame_step)
    if step < 1:
        raise DataError(f"{where}: the frame step must be a whole number >= 1, got {step}")
    phase = frames % step
    values, counts = np.unique(phase, return_counts=True)
    on_grid = phase == values[np.argmax(counts)]
    if not on_grid.all():
        i = int(np.argmax(~on_grid))
        grid = frames[on_grid]
        g0 = int(grid.min())
        before, after = grid[grid < frames[i]], grid[grid > frames[i]]
        near = [str(int(before.max()))] if len(before) else []
        near += [str(int(after.min()))] if len(after) else []
        how = (
            "the most common step between an agent's consecutive frames"
            if inferred
            else "the frame step given"
        )
        raise DataError(
            f"{where}: {row_label(i)}: frame {int(frames[i])} is off the recording's frame "
            f"grid ({g0} + k x {step}, {how}; nearest on it: {' and '.join(near)}); correct that "
            "frame id, or state the frame step (--frame-step) if the grid is finer"
        )
    frame0 = int(frames.min())
    return (frames - frame0) // step, frame0, step


def _refuse_sparse_time_base(
    frames: np.ndarray, t_idx: np.ndarray, n_agents: int, where: str, row_label: Callable
) -> None:
    """A stray frame id far from the others would stretch the dense time axis (and the
    memory) for nothing: refuse an agents x steps grid far emptier than any recording."""
    t = int(t_idx.max()) + 1
    cells = n_agents * t
    if cells <= MAX_SPARSE_CELLS or cells <= MAX_EMPTY_RATIO * len(frames):
        return
    steps = np.unique(t_idx)
    gaps = np.diff(steps)
    k = int(np.argmax(gaps))
    after, before = int(steps[k + 1]), int(steps[k])
    i = int(np.argmax(t_idx == after))
    j = int(np.argmax(t_idx == before))
    raise DataError(
        f"{where}: {row_label(i)}: frame {int(frames[i])} is {after - before:,} steps after "
        f"the frame before it ({int(frames[j])}, {row_label(j)}): the recording would span "
        f"{t:,} steps of {n_agents} agents for {len(frames):,} rows; check that frame id "
        "(or split the recording)"
    )


class _DenseIndex(NamedTuple):
    """Where each of the ``R`` table rows goes in the dense ``(N, T)`` arrays."""

    agent_ids: np.ndarray  # (N,) int64 source ids, sorted
    agent: np.ndarray  # (R,) agent index of each row
    time: np.ndarray  # (R,) int64 time index of each row
    n_agents: int  # N
    n_frames: int  # T
    frame0: int  # source frame id of time index 0
    step: int  # source frame ids per time index


def scene_from_table(
    table: pd.DataFrame,
    dt: float,
    *,
    frame_step: int | None = None,
    metadata: dict[str, Any] | None = None,
    where: str = "table",
    row_label: Callable[[int], str] | None = None,
) -> Scene:
    """Build a :class:`Scene` from a validated long table, vectorised.

    Args:
        table: one row per (frame, agent) with integer ``frame``, ``agent_id`` and float
            ``x``, ``y`` in metres; optional ``vx``, ``vy`` (m/s), ``type`` (str or code),
            ``length``, ``width`` (m, the first row of each agent is used),
            ``heading`` (radians, counter-clockwise from +x).
        dt: seconds between consecutive frames of the dense time axis, i.e. between
            frame ids ``frame_step`` apart.
        frame_step: frame ids per time step; by default the most common step between
            an agent's consecutive frame ids (:func:`frame_grid_step`).  A frame id off
            the grid is an error.
        metadata: stored on the scene (``name``, ``source``, ``scenario``...).
        where: prefix for error messages (usually the file name).
        row_label: the words for row ``i`` of ``table`` in messages (e.g. its line in
            the file; default ``row i``).

    Warns:
        CftrajWarning: the agents move faster than any vehicle or pedestrian
            (:data:`MAX_PLAUSIBLE_SPEED`): a wrong unit or time step.
    """
    if len(table) == 0:
        raise DataError(f"{where}: no rows")
    label = row_label or (lambda i: f"row {i}")
    index = _dense_index(table, frame_step, where, label)
    valid = _presence(index, where)
    pos = _scatter_pairs(table, "x", "y", index)
    vel = _velocities(table, index, pos, valid, dt)
    # Called from here, not from a helper: its warning's stacklevel names our caller.
    warn_implausible_speed(vel[valid], where)

    # Per-agent attributes come from each agent's first row in table order.
    _, first = np.unique(index.agent, return_index=True)
    codes = _agent_type_codes(table, first, index.n_agents, where)
    extent = _agent_extent(table, first)
    heading = _heading(table, index)
    return Scene(
        positions=pos,
        velocities=vel,
        valid=valid,
        agent_ids=index.agent_ids,
        agent_type=codes,
        dt=float(dt),
        frame0=index.frame0,
        frame_step=index.step,
        extent=extent,
        heading=heading,
        metadata=dict(metadata or {}),
    )


def _dense_index(
    table: pd.DataFrame,
    frame_step: int | None,
    where: str,
    label: Callable[[int], str],
) -> _DenseIndex:
    """The dense ``(N, T)`` cell of each row: agents in sorted id order, time on the
    frame grid (:func:`_frame_index`).

    Raises:
        DataError: a frame id off the grid, a time axis far emptier than any recording
            (:func:`_refuse_sparse_time_base`), or more than :data:`MAX_DENSE_CELLS`
            cells, checked in that order before the dense arrays are allocated.
    """
    frames = table["frame"].to_numpy(dtype=np.int64)
    ids = table["agent_id"].to_numpy(dtype=np.int64)
    t_idx, frame0, step = _frame_index(frames, ids, frame_step, where, label)
    agent_ids, a_idx = np.unique(ids, return_inverse=True)
    n, t = len(agent_ids), int(t_idx.max()) + 1
    _refuse_sparse_time_base(frames, t_idx, n, where, label)
    if n * t > MAX_DENSE_CELLS:
        raise DataError(
            f"{where}: {n} agents x {t} frames is too large for one dense scene; "
            "check the frame column's units or split the recording"
        )
    return _DenseIndex(agent_ids, a_idx, t_idx, n, t, frame0, step)


def _presence(index: _DenseIndex, where: str) -> np.ndarray:
    """The ``(N, T)`` bool mask of the cells some row fills.

    Raises:
        DataError: two rows for one cell (a repeated (frame, agent_id)), which would
            otherwise silently overwrite each other.
    """
    valid = np.zeros((index.n_agents, index.n_frames), dtype=bool)
    flat = index.agent * index.n_frames + index.time
    if len(np.unique(flat)) != len(flat):
        raise DataError(f"{where}: duplicate (frame, agent_id) rows")
    valid[index.agent, index.time] = True
    return valid


def _scatter_pairs(table: pd.DataFrame, cx: str, cy: str, index: _DenseIndex) -> np.ndarray:
    """Columns ``cx``, ``cy`` of the rows in their cells of an ``(N, T, 2)`` float32
    array (positions in metres, velocities in m/s), zero where no row is."""
    out = np.zeros((index.n_agents, index.n_frames, 2), dtype=np.float32)
    out[index.agent, index.time, 0] = table[cx].to_numpy(dtype=np.float64)
    out[index.agent, index.time, 1] = table[cy].to_numpy(dtype=np.float64)
    return out


def _velocities(
    table: pd.DataFrame, index: _DenseIndex, pos: np.ndarray, valid: np.ndarray, dt: float
) -> np.ndarray:
    """``(N, T, 2)`` float32 velocities in m/s: the table's ``vx``, ``vy`` where it has
    both, else finite differences of ``pos`` (metres) over ``dt`` seconds between the
    ``valid`` cells."""
    if "vx" in table and "vy" in table:
        return _scatter_pairs(table, "vx", "vy", index)
    return finite_difference_velocity(pos, linked_steps(valid), dt)


def _agent_type_codes(table: pd.DataFrame, first: np.ndarray, n: int, where: str) -> np.ndarray:
    """``(N,)`` int8 codes into :data:`AGENT_TYPES` from the ``type`` of each agent's
    ``first`` row: integer codes as they are, names (and aliases) looked up, and
    ``unknown`` for all without the column.

    Raises:
        DataError: a type name that is not known.
    """
    if "type" not in table:
        return np.zeros(n, dtype=np.int8)
    types = table["type"].to_numpy()[first]
    if types.dtype.kind in "iu":
        return types.astype(np.int8)
    try:
        lookup = {name: agent_type_code(str(name)) for name in pd.unique(types)}
    except DataError as exc:
        raise DataError(f"{where}: column 'type': {exc}") from None
    return pd.Series(types).map(lookup).to_numpy(dtype=np.int8)


def _agent_extent(table: pd.DataFrame, first: np.ndarray) -> np.ndarray | None:
    """``(N, 2)`` float32 (length, width) in metres from each agent's ``first`` row;
    None unless the table has both columns."""
    if not ("length" in table and "width" in table):
        return None
    return np.stack(
        [
            table["length"].to_numpy(np.float64)[first],
            table["width"].to_numpy(np.float64)[first],
        ],
        axis=-1,
    ).astype(np.float32)


def _heading(table: pd.DataFrame, index: _DenseIndex) -> np.ndarray | None:
    """``(N, T)`` float32 heading in radians (counter-clockwise from +x), zero where no
    row is; None without a ``heading`` column."""
    if "heading" not in table:
        return None
    heading = np.zeros((index.n_agents, index.n_frames), dtype=np.float32)
    heading[index.agent, index.time] = table["heading"].to_numpy(dtype=np.float64)
    return heading


def warn_implausible_speed(velocities: np.ndarray, where: str) -> None:
    """Warn (:class:`~cftraj.errors.CftrajWarning`) when the median speed of the moving
    points exceeds :data:`MAX_PLAUSIBLE_SPEED`.

    Args:
        velocities: ``(P, 2)`` m/s of the valid points.
        where: the file or scene, for the message.
    """
    speed = np.hypot(velocities[:, 0].astype(np.float64), velocities[:, 1].astype(np.float64))
    speed = speed[np.isfinite(speed) & (speed > 0)]
    if len(speed) == 0:
        return
    median = float(np.median(speed))
    if median > MAX_PLAUSIBLE_SPEED:
        warnings.warn(
            f"{where}: the agents move at {median:,.0f} m/s (median), {median / 1000:,.1f} "
            "km/s: no vehicle or pedestrian does; are the coordinates in millimetres or "
            "centimetres, or is the time step wrong? cftraj reads metres and seconds",
            CftrajWarning,
            stacklevel=3,
        )

"""Collision checks between agents: discs (pedestrians) and oriented boxes (vehicles).

A scene is ``traj`` ``(..., N, T, 2)`` in metres with ``valid`` ``(..., N, T)`` bool; any
leading batch dims are allowed, and padded agents are simply all-invalid. Steps are
refined by linear interpolation before checking (TrajNet++ does the same), so two agents
that swap sides between two steps are still caught.

Two variants, as reported by TrajNet++:

* prediction vs prediction: ``others=None``, every agent against the other agents' ``traj``;
* prediction vs ground truth: ``others=gt``, agent ``i``'s ``traj`` against ``others[j]``
  for every ``j != i`` (an agent is never compared with its own ground truth).

Pairwise work is ``(..., N, N, S)`` for ``S = (T - 1) * substeps + 1`` points, so the batch is
processed in chunks of whole scenes to keep peak memory bounded (tens of MB per chunk for
scenes of up to ~100 agents; a single scene is never split).  From :data:`SPARSE_AGENTS`
agents a scene's pairs are first bounded with a grid (:mod:`cftraj.metrics.pairs`): only
points that can be within the collision distance at the same instant are tested, with the
same arithmetic, so the result is identical and the work grows with the agents, not
their square, at a fixed density.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

import torch
from torch import Tensor

import cftraj.geometry as geometry
from cftraj.metrics._checks import check_points, check_positive_int, mask_or_all, shape_str
from cftraj.metrics.pairs import near_pairs

__all__ = [
    "BOX_TOLERANCE",
    "PEDESTRIAN_RADIUS",
    "box_corners",
    "boxes_overlap",
    "collision_rate",
    "colliding_agents",
    "colliding_agents_boxes",
    "first_collision_step",
    "first_collision_step_boxes",
    "headings_from_motion",
    "interpolate_headings",
    "interpolate_steps",
]

PEDESTRIAN_RADIUS = 0.1
"""Default disc radius, metres: two pedestrians collide when centres are <= 0.2 m apart."""

BOX_TOLERANCE = 1e-9
"""Slack, metres, added to the separating-axis test so boxes that touch count as overlapping
despite rounding. Sized for float64; in float32 positions near 1 m are only resolved to
~1e-7 m, so exactly-touching float32 boxes are decided by rounding."""

# Elements of the (chunk, N, N, S) pair tensors per chunk: ~16 MB per float32 temporary.
_CHUNK_ELEMENTS = 1 << 22

SPARSE_AGENTS = 48
"""From this many agents per scene, pairs are bounded with a grid before the exact test
(the same results; chosen by ``benchmarks/perf/scene_scaling.py``)."""

# Slack on the grid's cell side over the collision distance: the grid only has to find a
# superset of the pairs the exact test (in the input's dtype) accepts.
_CELL_SLACK = 1e-3


def interpolate_steps(
    traj: Tensor, valid: Tensor | None, substeps: int = 2
) -> tuple[Tensor, Tensor]:
    """Split each step interval into ``substeps`` equal parts by linear interpolation.

    With ``substeps=2`` each segment yields 3 points, endpoints included (TrajNet++'s
    ``np.linspace(p1, p2, parts + 1)``); shared endpoints are not repeated. Original steps
    keep their validity; an inserted point is valid iff both ends of its segment are.

    Args:
        traj: ``(..., T, 2)`` positions, metres.
        valid: ``(..., T)`` bool; ``None`` means all valid.
        substeps: parts per interval, >= 1 (1 returns the input unchanged).

    Returns:
        ``traj_i`` ``(..., S, 2)`` and ``valid_i`` ``(..., S)`` with ``S = (T - 1) * substeps + 1``
        (``S = T`` when ``T <= 1``). Point ``k * substeps`` is original step ``k``.
    """
    check_points("traj", traj)
    if traj.ndim < 2:
        raise ValueError(f"traj must have shape (..., T, 2), got {shape_str(traj)}")
    check_positive_int("substeps", substeps)
    valid = mask_or_all("valid", valid, traj.shape[:-1], traj)
    if traj.shape[-2] < 2 or substeps == 1:
        return traj, valid
    frac = torch.arange(substeps, device=traj.device, dtype=traj.dtype) / substeps
    start = traj[..., :-1, None, :]
    # Keep padding (possibly NaN) at an invalid end out of the original start point:
    # start + 0 * NaN would be NaN.
    end = torch.where(valid[..., 1:, None, None], traj[..., 1:, None, :], start)
    points = (start + frac[:, None] * (end - start)).flatten(-3, -2)
    traj_i = torch.cat([points, traj[..., -1:, :]], dim=-2)
    inner_ok = valid[..., :-1, None] & ((frac == 0) | valid[..., 1:, None])
    valid_i = torch.cat([inner_ok.flatten(-2), valid[..., -1:]], dim=-1)
    return traj_i, valid_i


def interpolate_headings(heading: Tensor, substeps: int) -> Tensor:
    """``(..., T)`` -> ``(..., S)``: original steps keep theirs, inserted points take the
    heading of their segment's end step (the direction of travel along that segment)."""
    if heading.shape[-1] < 2 or substeps == 1:
        return heading
    is_start = torch.zeros(substeps, dtype=torch.bool, device=heading.device)
    is_start[0] = True
    inner = torch.where(is_start, heading[..., :-1, None], heading[..., 1:, None])
    return torch.cat([inner.flatten(-2), heading[..., -1:]], dim=-1)


def _check_scene(
    traj: Tensor, valid: Tensor | None, others: Tensor | None, others_valid: Tensor | None
) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Validate a ``(..., N, T, 2)`` scene and resolve the defaults of ``others``."""
    check_points("traj", traj)
    if traj.ndim < 3:
        raise ValueError(f"traj must have shape (..., N, T, 2), got {shape_str(traj)}")
    valid = mask_or_all("valid", valid, traj.shape[:-1], traj)
    if others is None:
        if others_valid is not None:
            raise ValueError("others_valid was given without others")
        return traj, valid, traj, valid
    check_points("others", others)
    if others.shape != traj.shape:
        raise ValueError(
            f"others must have the shape of traj (..., N, T, 2), "
            f"got traj {shape_str(traj)} and others {shape_str(others)}"
        )
    # Usually others is the ground truth the prediction is scored on, so the same mask.
    others_valid = valid if others_valid is None else others_valid
    others_valid = mask_or_all("others_valid", others_valid, traj.shape[:-1], traj)
    return traj, valid, others, others_valid


def _per_agent_in_chunks(
    pair_hits: Callable[..., Tensor],
    tensors: list[Tensor],
    lead: torch.Size,
    n_agents: int,
    elements_per_scene: int,
    budget: int,
    empty: int,
) -> Tensor:
    """Apply ``pair_hits`` to batch chunks of ``tensors`` (each ``(B, N, ...)``) and stitch
    the ``(b, N)`` int64 results back to ``lead + (N,)`` (``empty`` where there is no
    scene or no agent)."""
    n_batch = tensors[0].shape[0]
    device = tensors[0].device
    if n_batch == 0 or n_agents == 0:
        return torch.full((*lead, n_agents), empty, dtype=torch.int64, device=device)
    chunk = max(1, budget // max(1, elements_per_scene))
    parts = [pair_hits(*(x[i : i + chunk] for x in tensors)) for i in range(0, n_batch, chunk)]
    return torch.cat(parts, dim=0).reshape(*lead, n_agents)


def _pair_elements(n_agents: int, n_points: int, sparse: bool) -> int:
    """The pair tensors' elements one scene costs: every pair at every point, or about
    64 candidates per point where the grid bounds them."""
    return n_agents * n_points * (64 if sparse else n_agents)


def _others_mask(n_agents: int, device: torch.device) -> Tensor:
    """``(N, N, 1)`` bool, ``False`` on the diagonal: an agent never collides with itself."""
    return ~torch.eye(n_agents, dtype=torch.bool, device=device)[:, :, None]


def _valid_points(x: Tensor, ok: Tensor) -> tuple[tuple[Tensor, Tensor, Tensor], Tensor, Tensor]:
    """The valid points of ``x`` ``(B, N, S, 2)``: their ``(scene, agent, point)`` indices,
    coordinates and group (one group per scene and point: only simultaneous points pair)."""
    idx = ok.nonzero(as_tuple=True)
    return idx, x[idx], idx[0] * x.shape[2] + idx[2]


def _sparse_first(
    a: Tensor, a_ok: Tensor, b: Tensor | None, b_ok: Tensor | None, distance: float,
    test: Callable[..., Tensor], point_step: Tensor, n_steps: int,
) -> Tensor | None:  # fmt: skip
    """``(B, N)`` first steps from the pairs of simultaneous points within ``distance``
    (:func:`cftraj.metrics.pairs.near_pairs`) that pass ``test(scene, agent, other,
    point, pa, pb)`` (each pair's scene, the two agents, the point and the two points'
    coordinates), or ``None`` where the grid cannot be used.  ``b`` None: the agents of
    ``a`` against each other (their points gathered and hashed once)."""
    c, n = a.shape[:2]
    ia, pa, ga = _valid_points(a, a_ok)
    same = b is None or b_ok is None
    ib, pb, gb = (ia, pa, ga) if same else _valid_points(b, b_ok)  # type: ignore[arg-type]
    cell = distance * (1 + _CELL_SLACK) + 1e-9
    parts = near_pairs(pa, ga, None, None, cell) if same else near_pairs(pa, ga, pb, gb, cell)
    if parts is None:
        return None
    out = torch.full((c * n,), n_steps, dtype=torch.int64, device=a.device)
    for p, q in parts:
        agent, other = ia[1][p], ib[1][q]
        keep = agent != other  # an agent never collides with itself
        p, q, agent, other = p[keep], q[keep], agent[keep], other[keep]
        scene, point = ia[0][p], ia[2][p]
        hit = test(scene, agent, other, point, pa[p], pb[q])
        scene, agent, point = scene[hit], agent[hit], point[hit]
        out.scatter_reduce_(0, scene * n + agent, point_step[point], "amin")
    return out.view(c, n)


def first_collision_step(
    traj: Tensor,
    valid: Tensor | None,
    radius: float = PEDESTRIAN_RADIUS,
    others: Tensor | None = None,
    others_valid: Tensor | None = None,
    substeps: int = 2,
) -> Tensor:
    """The first step at which each agent, a disc, comes within ``2 * radius`` of another.

    Agent ``i`` collides at an (interpolated) point where both ``i`` (in ``traj``) and
    some ``j != i`` (in ``others``, default ``traj``) are valid and their centres are at
    most ``2 * radius`` apart.  The bound is closed (``<=``, as in TrajNet++) and has no
    extra tolerance: it is compared in the input dtype, squared on both sides.  A point
    between steps ``t - 1`` and ``t`` counts for step ``t``, so ``first < k`` says whether
    the agent collides within the first ``k`` steps (the check on ``traj[..., :k, :]``),
    and ``first < T`` whether it collides at all.

    Args:
        traj: ``(..., N, T, 2)`` positions, metres.
        valid: ``(..., N, T)`` bool; ``None`` means all valid.
        radius: disc radius, metres (>= 0).
        others: ``(..., N, T, 2)`` partner positions (e.g. ground truth); ``None`` uses ``traj``.
        others_valid: ``(..., N, T)`` bool for ``others``; defaults to ``valid``.
        substeps: interpolation parts per step interval (see :func:`interpolate_steps`).

    Returns:
        ``(..., N)`` int64 step index in ``0..T-1``, or ``T`` for agents that never collide.
    """
    given_others = others is not None
    traj, valid, others, others_valid = _check_scene(traj, valid, others, others_valid)
    if not radius >= 0:
        raise ValueError(f"radius must be >= 0 metres, got {radius!r}")
    check_positive_int("substeps", substeps)
    lead, n_agents, n_steps = traj.shape[:-3], traj.shape[-3], traj.shape[-2]
    pos, pos_ok = interpolate_steps(traj, valid, substeps)
    part, part_ok = (
        interpolate_steps(others, others_valid, substeps) if given_others else (pos, pos_ok)
    )
    n_points = pos.shape[-2]
    # The threshold goes through the same dtype rounding as the distances, so a gap of
    # exactly 2 * radius in the input dtype compares equal.
    limit_sq = torch.tensor(2.0 * radius, dtype=traj.dtype, device=traj.device).square()
    not_self = _others_mask(n_agents, traj.device)
    point_step = _point_steps(n_points, n_steps, substeps, traj.device)

    def hits(a: Tensor, a_ok: Tensor, b: Tensor, b_ok: Tensor) -> Tensor:
        # Per coordinate instead of a (b, N, N, S, 2) difference: one fewer big temporary.
        dx = a[:, :, None, :, 0] - b[:, None, :, :, 0]
        dy = a[:, :, None, :, 1] - b[:, None, :, :, 1]
        close = dx.square() + dy.square() <= limit_sq
        close &= a_ok[:, :, None] & b_ok[:, None] & not_self
        return torch.where(close, point_step, n_steps).flatten(-2).amin(-1)

    def pair_test(*pair: Tensor) -> Tensor:
        pa, pb = pair[-2:]
        dx, dy = pa[:, 0] - pb[:, 0], pa[:, 1] - pb[:, 1]  # as in hits, pair by pair
        return dx.square() + dy.square() <= limit_sq

    def sparse_hits(a: Tensor, a_ok: Tensor, b: Tensor, b_ok: Tensor) -> Tensor:
        pairs_of = (b, b_ok) if given_others else (None, None)
        first = _sparse_first(a, a_ok, *pairs_of, 2.0 * radius, pair_test, point_step, n_steps)
        return hits(a, a_ok, b, b_ok) if first is None else first

    n_batch = lead.numel()
    flat = [
        pos.reshape(n_batch, n_agents, n_points, 2),
        pos_ok.reshape(n_batch, n_agents, n_points),
        part.reshape(n_batch, n_agents, n_points, 2),
        part_ok.reshape(n_batch, n_agents, n_points),
    ]
    sparse = n_agents >= SPARSE_AGENTS
    per_scene = _pair_elements(n_agents, n_points, sparse)
    return _per_agent_in_chunks(
        sparse_hits if sparse else hits, flat, lead, n_agents, per_scene, _CHUNK_ELEMENTS, n_steps
    )


def colliding_agents(
    traj: Tensor,
    valid: Tensor | None,
    radius: float = PEDESTRIAN_RADIUS,
    others: Tensor | None = None,
    others_valid: Tensor | None = None,
    substeps: int = 2,
) -> Tensor:
    """Which agents come within ``2 * radius`` of another agent, treating agents as discs
    (:func:`first_collision_step` ``< T``; same arguments).

    Returns:
        ``(..., N)`` bool, ``True`` for colliding agents.
    """
    first = first_collision_step(traj, valid, radius, others, others_valid, substeps)
    return first < traj.shape[-2]


def _point_steps(n_points: int, n_steps: int, substeps: int, device: torch.device) -> Tensor:
    """``(S,)`` int64: the step each interpolated point counts for (point ``p`` lies on
    the segment ending at step ``ceil(p / substeps)``)."""
    if n_steps < 2 or substeps == 1:
        return torch.arange(n_points, device=device)
    return torch.div(
        torch.arange(n_points, device=device) + substeps - 1, substeps, rounding_mode="floor"
    )


def headings_from_motion(
    traj: Tensor,
    valid: Tensor | None,
    heading0: Tensor | None = None,
    min_step: float = 1e-3,
) -> Tensor:
    """Heading at each step from the direction of travel, held while the agent is stopped.

    The heading at step ``t`` is the direction of the displacement ``t-1 -> t``. Where that
    displacement is unavailable because step ``t - 1`` is missing (``t = 0``, or the first
    step after a gap) the displacement ``t -> t+1`` is used instead. A displacement shorter
    than ``min_step`` (or with a missing end) carries no direction: the last heading is
    held, and before the first usable motion the heading is ``heading0`` (default 0).

    Args:
        traj: ``(..., N, T, 2)`` positions, metres (any ``(..., T, 2)`` works).
        valid: ``(..., N, T)`` bool; ``None`` means all valid.
        heading0: ``(..., N)`` radians, heading before any motion (broadcastable);
            ``None`` means 0.
        min_step: shortest displacement, metres, that defines a direction.

    Returns:
        ``(..., N, T)`` radians in ``(-pi, pi]``, counter-clockwise from +x (``heading0`` is
        passed through as given). Values at invalid steps are filler.
    """
    check_points("traj", traj)
    if traj.ndim < 2:
        raise ValueError(f"traj must have shape (..., T, 2), got {shape_str(traj)}")
    valid = mask_or_all("valid", valid, traj.shape[:-1], traj)
    lead = traj.shape[:-2]
    if heading0 is None:
        start = torch.zeros(lead, dtype=traj.dtype, device=traj.device)
    else:
        start = _broadcast_param("heading0", heading0, lead, traj)
    return geometry.headings_from_motion(traj, valid, start, min_step)


def _broadcast_param(name: str, value: Tensor | float, shape: torch.Size, like: Tensor) -> Tensor:
    """Broadcast a per-agent parameter to ``shape`` in the dtype/device of ``like``."""
    value = torch.as_tensor(value, dtype=like.dtype, device=like.device)
    try:
        return torch.broadcast_to(value, shape)
    except RuntimeError as exc:
        raise ValueError(
            f"{name} of shape {shape_str(value)} does not broadcast to {tuple(shape)}"
        ) from exc


def box_corners(center: Tensor, heading: Tensor, length: Tensor, width: Tensor) -> Tensor:
    """Corners of oriented rectangles, counter-clockwise from front-right.

    Args:
        center: ``(..., 2)`` box centres, metres.
        heading: ``(...)`` radians, direction of the length axis, counter-clockwise from +x.
        length: ``(...)`` extent along the heading, metres.
        width: ``(...)`` extent across it, metres. All broadcast together.

    Returns:
        ``(..., 4, 2)`` corners: front-right, front-left, rear-left, rear-right.
    """
    check_points("center", center)
    heading, length, width = (
        torch.as_tensor(v, dtype=center.dtype, device=center.device)
        for v in (heading, length, width)
    )
    return geometry.box_corners(center, heading, length, width)


def boxes_overlap(
    center_a: Tensor,
    heading_a: Tensor,
    length_a: Tensor,
    width_a: Tensor,
    center_b: Tensor,
    heading_b: Tensor,
    length_b: Tensor,
    width_b: Tensor,
    tol: float = BOX_TOLERANCE,
) -> Tensor:
    """Whether oriented rectangles A and B overlap, by the separating axis theorem.

    Two convex polygons are disjoint iff their projections are disjoint on one of their
    edge normals; for two rectangles those are the 4 box axes, so the test is exact.
    Boxes are closed sets: touching counts as overlap, with ``tol`` metres of slack
    (see :data:`BOX_TOLERANCE`). NaN inputs give ``False``.

    Args:
        center_a, center_b: ``(..., 2)`` centres, metres.
        heading_a, heading_b: ``(...)`` radians, counter-clockwise from +x.
        length_a, length_b: ``(...)`` extents along the heading, metres (>= 0).
        width_a, width_b: ``(...)`` extents across the heading, metres (>= 0).
        tol: slack, metres.

    Returns:
        ``(...)`` bool, the broadcast of all inputs (centres without their last dim).
    """
    check_points("center_a", center_a)
    check_points("center_b", center_b)
    heading_a, length_a, width_a, heading_b, length_b, width_b = (
        torch.as_tensor(v, dtype=center_a.dtype, device=center_a.device)
        for v in (heading_a, length_a, width_a, heading_b, length_b, width_b)
    )
    shapes = [center_a.shape[:-1], center_b.shape[:-1]]
    shapes += [v.shape for v in (heading_a, length_a, width_a, heading_b, length_b, width_b)]
    try:
        torch.broadcast_shapes(*shapes)
    except RuntimeError as exc:
        raise ValueError(
            "box arguments do not broadcast: shapes (centres without the xy dim, then "
            f"heading/length/width of a and b) {[tuple(x) for x in shapes]}"
        ) from exc
    return geometry.boxes_overlap(
        center_a, heading_a, length_a, width_a, center_b, heading_b, length_b, width_b, tol
    )


def _first_box_overlaps(
    a: Tensor,
    ha: Tensor,
    a_ok: Tensor,
    b: Tensor,
    hb: Tensor,
    b_ok: Tensor,
    lg: Tensor,
    wd: Tensor,
    *,
    not_self: Tensor,
    point_step: Tensor,
    n_steps: int,
) -> Tensor:
    """``(B, N)`` the first step at which agent ``i``'s box (centres ``a`` ``(B, N, S, 2)``,
    headings ``ha``, valid ``a_ok``, sizes ``lg``/``wd`` ``(B, N)``) overlaps partner
    ``j``'s in ``b``/``hb``/``b_ok`` at one of the ``S`` interpolated points, ``n_steps``
    where it never does (:func:`first_collision_step_boxes`; ``point_step`` maps a point
    to its step, ``not_self`` is the ``(N, N)`` pair mask)."""
    # Agent i along dim 1 (its own box), partner j along dim 2 (j's box in others).
    # Boxes can only overlap if their circumscribed circles do; that cheap test on the
    # full (b, N, N, S) grid leaves the separating-axis test to the few close pairs.
    # The filter's slack only has to be generous: the exact test decides.
    reach = torch.hypot(lg, wd) / 2
    reach_pair = (reach[:, :, None] + reach[:, None, :]) * (1 + 1e-5) + 2 * BOX_TOLERANCE
    dx = b[:, None, :, :, 0] - a[:, :, None, :, 0]
    dy = b[:, None, :, :, 1] - a[:, :, None, :, 1]
    near = dx.square() + dy.square() <= reach_pair[..., None].square()
    near &= a_ok[:, :, None] & b_ok[:, None] & not_self
    bi, i, j, k = near.nonzero(as_tuple=True)
    overlap = boxes_overlap(
        a[bi, i, k], ha[bi, i, k], lg[bi, i], wd[bi, i],
        b[bi, j, k], hb[bi, j, k], lg[bi, j], wd[bi, j],
    )  # fmt: skip
    out = torch.full(a.shape[:2], n_steps, dtype=torch.int64, device=a.device)
    flat = (bi * a.shape[1] + i)[overlap]
    return out.view(-1).scatter_reduce(0, flat, point_step[k[overlap]], "amin").view_as(out)


def _sparse_box_overlaps(
    a: Tensor, ha: Tensor, a_ok: Tensor, b: Tensor, hb: Tensor, b_ok: Tensor,
    lg: Tensor, wd: Tensor, *, not_self: Tensor, point_step: Tensor, n_steps: int, same: bool,
) -> Tensor:  # fmt: skip
    """:func:`_first_box_overlaps` on the pairs of simultaneous points a grid finds
    within the largest pair of circumscribed circles; the same filter and exact test
    pair by pair, so the same result (``same``: ``b`` is ``a``, the agents against each
    other's boxes)."""
    reach = torch.hypot(lg, wd) / 2

    def pair_test(sa: Tensor, i: Tensor, j: Tensor, k: Tensor, pa: Tensor, pb: Tensor) -> Tensor:
        reach_pair = (reach[sa, i] + reach[sa, j]) * (1 + 1e-5) + 2 * BOX_TOLERANCE
        dx, dy = pb[:, 0] - pa[:, 0], pb[:, 1] - pa[:, 1]
        near = dx.square() + dy.square() <= reach_pair.square()
        sa, i, j, k = sa[near], i[near], j[near], k[near]
        hit = near.clone()
        hit[near] = boxes_overlap(
            a[sa, i, k], ha[sa, i, k], lg[sa, i], wd[sa, i],
            b[sa, j, k], hb[sa, j, k], lg[sa, j], wd[sa, j],
        )  # fmt: skip
        return hit

    largest = float(reach.max()) if reach.numel() else 0.0
    distance = 2 * largest * (1 + 1e-5) + 2 * BOX_TOLERANCE
    pairs_of = (None, None) if same else (b, b_ok)
    first = _sparse_first(a, a_ok, *pairs_of, distance, pair_test, point_step, n_steps)
    if first is not None:
        return first
    return _first_box_overlaps(
        a, ha, a_ok, b, hb, b_ok, lg, wd,
        not_self=not_self, point_step=point_step, n_steps=n_steps,
    )  # fmt: skip


def first_collision_step_boxes(
    traj: Tensor,
    valid: Tensor | None,
    length: Tensor | float,
    width: Tensor | float,
    heading0: Tensor | None = None,
    others: Tensor | None = None,
    others_valid: Tensor | None = None,
    substeps: int = 2,
) -> Tensor:
    """The first step at which each agent's oriented box overlaps another agent's box.

    Boxes are centred on the positions, oriented by :func:`headings_from_motion` (computed
    separately for ``traj`` and ``others``, both starting from ``heading0``); an
    interpolated point takes the heading of its segment's end step. Pairing (``j != i``,
    ``others``) is as in :func:`colliding_agents`; agent ``j``'s box in ``others`` uses
    ``length[..., j]`` and ``width[..., j]``.

    Args:
        traj: ``(..., N, T, 2)`` positions, metres.
        valid: ``(..., N, T)`` bool; ``None`` means all valid.
        length: ``(..., N)`` box lengths along the heading, metres (broadcastable).
        width: ``(..., N)`` box widths, metres (broadcastable).
        heading0: ``(..., N)`` radians, heading before any motion; ``None`` means 0.
        others: ``(..., N, T, 2)`` partner positions; ``None`` uses ``traj``.
        others_valid: ``(..., N, T)`` bool for ``others``; defaults to ``valid``.
        substeps: interpolation parts per step interval.

    Returns:
        ``(..., N)`` int64 step index in ``0..T-1`` (a point between steps ``t - 1`` and
        ``t`` counts for ``t``, as in :func:`first_collision_step`), or ``T`` for agents
        whose box never overlaps another's.  ``first < k`` is the check on the first
        ``k`` steps, with one difference: where step ``k - 2`` is missing (``k = 1``, or
        an agent that appears at step ``k - 1``) the heading at step ``k - 1`` comes from
        the motion to step ``k``, which the truncated track does not have.
    """
    given_others = others is not None
    traj, valid, others, others_valid = _check_scene(traj, valid, others, others_valid)
    check_positive_int("substeps", substeps)
    lead, n_agents, n_steps = traj.shape[:-3], traj.shape[-3], traj.shape[-2]
    length = _broadcast_param("length", length, traj.shape[:-2], traj)
    width = _broadcast_param("width", width, traj.shape[:-2], traj)

    heading = headings_from_motion(traj, valid, heading0)
    heading_o = headings_from_motion(others, others_valid, heading0) if given_others else heading
    pos, pos_ok = interpolate_steps(traj, valid, substeps)
    part, part_ok = (
        interpolate_steps(others, others_valid, substeps) if given_others else (pos, pos_ok)
    )
    head = interpolate_headings(heading, substeps)
    head_o = interpolate_headings(heading_o, substeps) if given_others else head
    n_points = pos.shape[-2]
    not_self = _others_mask(n_agents, traj.device)
    point_step = _point_steps(n_points, n_steps, substeps, traj.device)

    sparse = n_agents >= SPARSE_AGENTS
    common = {"not_self": not_self, "point_step": point_step, "n_steps": n_steps}
    hits = (
        partial(_sparse_box_overlaps, **common, same=not given_others)
        if sparse
        else partial(_first_box_overlaps, **common)
    )
    n_batch = lead.numel()
    flat = [
        pos.reshape(n_batch, n_agents, n_points, 2),
        head.reshape(n_batch, n_agents, n_points),
        pos_ok.reshape(n_batch, n_agents, n_points),
        part.reshape(n_batch, n_agents, n_points, 2),
        head_o.reshape(n_batch, n_agents, n_points),
        part_ok.reshape(n_batch, n_agents, n_points),
        length.reshape(n_batch, n_agents),
        width.reshape(n_batch, n_agents),
    ]
    per_scene = _pair_elements(n_agents, n_points, sparse)
    return _per_agent_in_chunks(hits, flat, lead, n_agents, per_scene, _CHUNK_ELEMENTS, n_steps)


def colliding_agents_boxes(
    traj: Tensor,
    valid: Tensor | None,
    length: Tensor | float,
    width: Tensor | float,
    heading0: Tensor | None = None,
    others: Tensor | None = None,
    others_valid: Tensor | None = None,
    substeps: int = 2,
) -> Tensor:
    """Which agents' oriented boxes overlap another agent's box at some (interpolated)
    point (:func:`first_collision_step_boxes` ``< T``; same arguments).

    Returns:
        ``(..., N)`` bool, ``True`` for colliding agents.
    """
    first = first_collision_step_boxes(
        traj, valid, length, width, heading0, others, others_valid, substeps
    )
    return first < traj.shape[-2]


def collision_rate(colliding: Tensor, focal: Tensor | None = None) -> tuple[Tensor, Tensor]:
    """Counts behind a collision rate: colliding focal agents and focal agents.

    Returned as counts, not a ratio, so batches combine exactly:
    ``rate = sum(n_colliding) / sum(n_focal)``.

    Args:
        colliding: ``(..., N)`` bool, e.g. from :func:`colliding_agents`.
        focal: ``(..., N)`` bool, the agents being scored (e.g. the primary pedestrian, or
            all valid agents); ``None`` means every agent.

    Returns:
        ``n_colliding`` and ``n_focal``, int64 scalars.
    """
    if not isinstance(colliding, Tensor) or colliding.dtype != torch.bool:
        raise ValueError(
            f"colliding must be a bool tensor, got {getattr(colliding, 'dtype', type(colliding))}"
        )
    focal = mask_or_all("focal", focal, colliding.shape, colliding)
    return (colliding & focal).sum(), focal.sum()


def collision_confusion(
    predicted: Tensor, true: Tensor, focal: Tensor | None = None
) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Counts behind a collision recall and a false-collision rate: how the agents whose
    prediction collides (``predicted``) meet those whose true future collides (``true``).

    Returned as counts, not ratios, so batches and splits combine exactly:
    ``recall = n_caught / n_true`` (of the truly colliding agents, those whose
    prediction collides too; undefined where none truly collides) and
    ``false_rate = n_false / n_agents`` (of all scored agents, those whose prediction
    collides while their true future does not).

    Args:
        predicted: ``(..., N)`` bool, e.g. a prediction's collisions with the other
            predictions (pred-pred) or with the others' true futures (pred-gt).
        true: ``(..., N)`` bool, the true futures' own collisions.
        focal: ``(..., N)`` bool, the agents scored; ``None`` means every agent.

    Returns:
        ``n_agents``, ``n_true``, ``n_caught``, ``n_false``: int64 scalars.
    """
    for name, x in (("predicted", predicted), ("true", true)):
        if not isinstance(x, Tensor) or x.dtype != torch.bool:
            raise ValueError(f"{name} must be a bool tensor, got {getattr(x, 'dtype', type(x))}")
    if predicted.shape != true.shape:
        raise ValueError(
            f"predicted {shape_str(predicted)} and true {shape_str(true)} must have one shape"
        )
    focal = mask_or_all("focal", focal, predicted.shape, predicted)
    true = true & focal
    predicted = predicted & focal
    return focal.sum(), true.sum(), (predicted & true).sum(), (predicted & ~true).sum()

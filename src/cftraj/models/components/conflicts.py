"""Which predicted collisions are real: a learned scorer of colliding pairs.

Test-time refinement (:mod:`cftraj.models.components.refine`) removes the overlaps of a
scene's predicted futures, the real conflicts with the phantom ones.  A
:class:`ConflictScorer` tells them apart: for every pair of agents of a window whose
predicted futures collide (:func:`colliding_pairs`), it gives the probability that
their true futures collide too, from what the history and the prediction say about the
pair (:data:`FEATURES`: their gap and closing speed now, the time of closest approach,
their speeds and accelerations, headings and sizes, when the prediction collides and
when constant velocity would).  The rows of a pair it scores at or above a threshold
are left as predicted by the refinement (:func:`kept_rows`), so a conflict the scorer
believes is kept while the others are moved apart.

The scorer is a small network (two layers over standardised features) fitted by
:func:`fit_scorer` on the colliding pairs of a training part, labelled by the ground
truth (:func:`pair_labels`), and saved as safetensors with its feature names
(:meth:`ConflictScorer.save`, :meth:`ConflictScorer.load`).

A scorer judges the pairs of one of two :data:`PAIRS` sets, fixed when it is fitted:

* ``predicted``: the pairs whose predicted futures collide.  A conflict it keeps is one
  the prediction already holds, so it can keep no more of the true collisions than the
  prediction foresees.
* ``predicted+cv``: those and the pairs whose constant-velocity futures collide (the
  history's own extrapolation: two agents that go on as they are meet).  A pair kept
  whose predicted futures do not collide is *committed*: both rows are predicted as
  going on at constant velocity (:func:`judge_conflicts`), the conflict their history
  implies, and left so by the refinement.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import NamedTuple

import torch
from torch import Tensor, nn

from cftraj.data.batch import SceneBatch
from cftraj.data.registry import CollisionGeometry
from cftraj.metrics.collisions import (
    first_collision_step,
    first_collision_step_boxes,
    headings_from_motion,
)
from cftraj.models.components.joint import sample_collisions

__all__ = [
    "FEATURES",
    "PAIRS",
    "ConflictScorer",
    "Conflicts",
    "candidate_pairs",
    "colliding_pairs",
    "constant_velocity",
    "fit_scorer",
    "judge_conflicts",
    "kept_rows",
    "pair_features",
    "pair_first_step",
    "pair_labels",
]

#: The features of a pair ``(i, j)``, in the order of :func:`pair_features`' columns.
FEATURES: tuple[str, ...] = (
    "gap_m",  # distance between the two current positions
    "closing_mps",  # how fast that distance shrinks
    "closest_approach_s",  # time of closest approach at the current velocities
    "speed_sum_mps",
    "speed_min_mps",
    "speed_diff_mps",
    "accel_min_mps2",  # along-track acceleration over the last half second, lower
    "accel_max_mps2",
    "heading_diff_rad",
    "length_max_m",
    "width_max_m",
    "predicted_first_s",  # the time of the step at which the predicted futures first collide
    "cv_first_s",  # the same of constant velocity's futures (a step past the horizon: never)
    "cv_collides",
)

#: The pairs a scorer judges (see the module docstring).
PAIRS: tuple[str, ...] = ("predicted", "predicted+cv")

_KIND = "cftraj-conflict-scorer"


def _check_pairs(pairs: str, where: str = "") -> None:
    """Raises ValueError, prefixed by ``where``, unless ``pairs`` is one of :data:`PAIRS`."""
    if pairs not in PAIRS:
        raise ValueError(f"{where}unknown conflict pairs {pairs!r} (known: {', '.join(PAIRS)})")


def constant_velocity(batch: SceneBatch) -> Tensor:
    """``(N, F, 2)`` each row going on at its last observed velocity (``hist_vel``),
    metres: the extrapolation :data:`FEATURES`' ``cv_*`` describe.  The ``cv`` model
    extrapolates the last displacement instead (``cv_offsets``)."""
    p, v = batch.hist[:, -1], batch.hist_vel[:, -1]
    steps = torch.arange(1, batch.fut.shape[1] + 1, dtype=p.dtype, device=p.device) * batch.dt
    return p[:, None] + v[:, None] * steps[None, :, None]


def pair_first_step(
    batch: SceneBatch, traj: Tensor, pi: Tensor, pj: Tensor, geometry: CollisionGeometry,
    valid: Tensor | None = None, heading0: Tensor | None = None,
) -> Tensor:  # fmt: skip
    """``(P,)`` the first step at which rows ``pi`` and ``pj`` of ``traj`` ``(N, F, 2)``
    collide with each other alone (the metric's check on the pair; ``F`` where never).

    Args:
        valid: ``(N, F)`` bool, the steps each row is there (default all).
        heading0: ``(N,)`` each row's last observed heading, where the caller has it
            (boxes; default: from the history's motion).
    """
    pair = torch.stack([traj[pi], traj[pj]], 1)  # (P, 2, F, 2)
    ok = None if valid is None else torch.stack([valid[pi], valid[pj]], 1)
    if geometry.kind == "box":
        h0 = _last_heading(batch) if heading0 is None else heading0
        first = first_collision_step_boxes(
            pair, ok,
            torch.stack([batch.extent[pi, 0], batch.extent[pj, 0]], 1),
            torch.stack([batch.extent[pi, 1], batch.extent[pj, 1]], 1),
            heading0=torch.stack([h0[pi], h0[pj]], 1),
        )  # fmt: skip
    else:
        first = first_collision_step(pair, ok, geometry.radius)
    return first[:, 0]


def colliding_pairs(
    batch: SceneBatch, traj: Tensor, geometry: CollisionGeometry
) -> tuple[Tensor, Tensor, Tensor]:
    """The pairs of rows of one window whose futures ``traj`` ``(N, F, 2)`` collide with
    each other: ``(pi, pj, first)``, ``pi < pj``, and the first colliding step of each.

    Only rows that collide at all (:func:`~cftraj.models.components.joint.sample_collisions`)
    are paired, so the work follows the colliding rows, not all pairs of a scene.
    """
    hits = sample_collisions(batch, traj[:, None], geometry)[:, 0]
    rows = hits.nonzero(as_tuple=True)[0]
    window = batch.window[rows]
    # Only pairs whose swept boxes (the path's bounds, widened by the agent's reach)
    # overlap can collide: the exact test runs on those.
    reach = (batch.extent.norm(dim=-1) / 2 if geometry.kind == "box"
             else torch.full_like(batch.extent[:, 0], geometry.radius))[rows]  # fmt: skip
    lo = traj[rows].amin(dim=1) - reach[:, None]
    hi = traj[rows].amax(dim=1) + reach[:, None]
    near = ((lo[:, None] <= hi[None, :]) & (lo[None, :] <= hi[:, None])).all(-1)
    same = ((window[:, None] == window[None, :]) & near).triu(1)
    a, b = same.nonzero(as_tuple=True)
    pi, pj = rows[a], rows[b]
    first = pair_first_step(batch, traj, pi, pj, geometry)
    keep = first < traj.shape[1]
    return pi[keep], pj[keep], first[keep]


def candidate_pairs(
    batch: SceneBatch, traj: Tensor, geometry: CollisionGeometry, pairs: str = "predicted"
) -> tuple[Tensor, Tensor, Tensor]:
    """The pairs of one window a scorer of ``pairs`` (:data:`PAIRS`) judges:
    ``(pi, pj, first)``, ``pi < pj``, sorted, ``first`` the step at which the predicted
    futures ``traj`` ``(N, F, 2)`` first collide (``F`` where they never do: a pair
    only constant velocity's futures bring together)."""
    _check_pairs(pairs)
    pi, pj, first = colliding_pairs(batch, traj, geometry)
    if pairs == "predicted":
        return pi, pj, first
    ci, cj, _ = colliding_pairs(batch, constant_velocity(batch), geometry)
    n = batch.num_rows
    key = torch.cat([pi * n + pj, ci * n + cj])
    firsts = torch.cat([first, torch.full_like(ci, traj.shape[1])])
    # One entry per pair, the predicted one where both sets hold it.
    order = torch.argsort(key * (traj.shape[1] + 1) + firsts)
    key, firsts = key[order], firsts[order]
    fresh = torch.ones_like(key, dtype=torch.bool)
    fresh[1:] = key[1:] != key[:-1]
    key, firsts = key[fresh], firsts[fresh]
    return key // n, key % n, firsts


def _last_heading(batch: SceneBatch) -> Tensor:
    """``(N,)`` radians, each row's heading at its last observed step."""
    return headings_from_motion(batch.hist, batch.hist_valid)[:, -1]


def _along_accel(batch: SceneBatch) -> Tensor:
    """``(N,)`` m/s^2 along the motion over the last half second of history (0 where
    that part of the history is missing)."""
    back = min(max(int(round(0.5 / batch.dt)), 1), batch.hist.shape[1] - 1)
    if back < 1:
        return torch.zeros(batch.num_rows, dtype=batch.hist.dtype, device=batch.hist.device)
    v1, v0 = batch.hist_vel[:, -1], batch.hist_vel[:, -1 - back]
    speed = v1.norm(dim=-1).clamp_min(1e-3)
    acc = ((v1 - v0) * v1).sum(-1) / speed / (back * batch.dt)
    there = batch.hist_valid[:, -1] & batch.hist_valid[:, -1 - back]
    return torch.where(there, acc, torch.zeros_like(acc))


def pair_features(
    batch: SceneBatch, pi: Tensor, pj: Tensor, first: Tensor, geometry: CollisionGeometry
) -> Tensor:
    """``(P, len(FEATURES))`` the features of pairs ``(pi, pj)`` whose predicted futures
    first collide at step ``first`` (:data:`FEATURES`; metres, seconds, radians)."""
    n_fut = batch.fut.shape[1]
    p, v = batch.hist[:, -1], batch.hist_vel[:, -1]
    cv = constant_velocity(batch)
    h0 = _last_heading(batch)
    cv_first = pair_first_step(batch, cv, pi, pj, geometry, heading0=h0)
    dp, dv = p[pj] - p[pi], v[pj] - v[pi]
    gap = dp.norm(dim=-1)
    closing = -(dp * dv).sum(-1) / gap.clamp_min(1e-6)
    tca = (-(dp * dv).sum(-1) / dv.square().sum(-1).clamp_min(1e-9)).clamp(-5.0, 20.0)
    si, sj = v[pi].norm(dim=-1), v[pj].norm(dim=-1)
    acc = _along_accel(batch)
    dh = torch.remainder(h0[pj] - h0[pi] + torch.pi, 2 * torch.pi).sub(torch.pi).abs()
    ext = batch.extent
    cols = [
        gap, closing, tca, si + sj, torch.minimum(si, sj), (si - sj).abs(),
        torch.minimum(acc[pi], acc[pj]), torch.maximum(acc[pi], acc[pj]), dh,
        torch.maximum(ext[pi, 0], ext[pj, 0]), torch.maximum(ext[pi, 1], ext[pj, 1]),
        (first + 1).to(p.dtype) * batch.dt, (cv_first + 1).to(p.dtype) * batch.dt,
        (cv_first < n_fut).to(p.dtype),
    ]  # fmt: skip
    return torch.stack(cols, dim=1)


def pair_labels(batch: SceneBatch, pi: Tensor, pj: Tensor, geometry: CollisionGeometry) -> Tensor:
    """``(P,)`` bool: the true futures of rows ``pi`` and ``pj`` collide with each other."""
    first = pair_first_step(batch, batch.fut, pi, pj, geometry, batch.fut_valid)
    return first < batch.fut.shape[1]


class ConflictScorer(nn.Module):
    """The probability that a pair of its :data:`PAIRS` set (``pairs``) truly collides,
    from its :func:`pair_features` (standardised by the training pairs' mean and
    spread)."""

    def __init__(
        self, hidden: int = 32, features: tuple[str, ...] = FEATURES, pairs: str = "predicted"
    ) -> None:
        super().__init__()
        _check_pairs(pairs)
        self.features = tuple(features)
        self.pairs = pairs
        d = len(self.features)
        self.register_buffer("mean", torch.zeros(d))
        self.register_buffer("std", torch.ones(d))
        self.net = nn.Sequential(nn.Linear(d, hidden), nn.Tanh(), nn.Linear(hidden, 1))

    def logits(self, x: Tensor) -> Tensor:
        """``(P,)`` log-odds of ``x`` ``(P, D)``."""
        return self.net((x - self.mean) / self.std)[:, 0]

    def forward(self, x: Tensor) -> Tensor:
        """``(P,)`` probabilities of ``x`` ``(P, D)``."""
        return torch.sigmoid(self.logits(x))

    def save(self, path: str | Path) -> None:
        """Write the scorer as safetensors, its feature names in the metadata."""
        from safetensors.torch import save_file

        meta = {"kind": _KIND, "features": json.dumps(list(self.features)),
                "hidden": str(self.net[0].out_features), "pairs": self.pairs}  # fmt: skip
        state = {k: v.detach().contiguous() for k, v in self.state_dict().items()}
        save_file(state, str(path), metadata=meta)

    @classmethod
    def load(cls, path: str | Path) -> ConflictScorer:
        """A scorer written by :meth:`save`.

        Raises:
            ValueError: naming the file, where it is not a scorer of these features.
        """
        from safetensors import safe_open
        from safetensors.torch import load_file

        path = Path(path)
        if not path.is_file():
            raise ValueError(f"{path}: no such conflict scorer file")
        try:
            with safe_open(str(path), "pt") as f:
                meta = f.metadata() or {}
            state = load_file(str(path))
        except Exception as exc:  # a corrupt or foreign file
            raise ValueError(f"{path}: not a safetensors file ({exc})") from None
        if meta.get("kind") != _KIND:
            raise ValueError(f"{path}: not a conflict scorer (ConflictScorer.save writes one)")
        features = tuple(json.loads(meta["features"]))
        if features != FEATURES:
            raise ValueError(
                f"{path}: its features {', '.join(features)} are not this version's "
                f"({', '.join(FEATURES)}); fit it again"
            )
        pairs = meta.get("pairs", "predicted")  # files of before the choice: predicted
        _check_pairs(pairs, f"{path}: ")
        scorer = cls(int(meta.get("hidden", 0)) or 1, features, pairs)
        try:
            scorer.load_state_dict(state)
        except RuntimeError as exc:  # tensors missing or of other shapes
            raise ValueError(f"{path}: a damaged conflict scorer ({exc})") from None
        return scorer.eval()


def fit_scorer(
    x: Tensor, y: Tensor, *, hidden: int = 32, steps: int = 1500, lr: float = 0.01,
    weight_decay: float = 1e-3, seed: int = 0, pairs: str = "predicted",
) -> ConflictScorer:  # fmt: skip
    """A :class:`ConflictScorer` of the ``pairs`` set fitted to pairs ``x`` ``(P, D)``
    (of that set, :func:`candidate_pairs`) and their labels ``y`` ``(P,)`` bool by
    full-batch Adam on the binary cross-entropy.

    Raises:
        ValueError: where the pairs hold no true or no false conflict.
    """
    y = y.to(torch.float32)
    if x.shape[0] != y.shape[0] or not 0 < float(y.sum()) < y.numel():
        raise ValueError(
            f"fitting a conflict scorer needs pairs that truly collide and pairs that do "
            f"not; got {int(y.sum())} of {y.numel()} truly colliding"
        )
    torch.manual_seed(seed)
    scorer = ConflictScorer(hidden, pairs=pairs)
    x = x.to(torch.float32)
    scorer.mean.copy_(x.mean(0))
    scorer.std.copy_(x.std(0).clamp_min(1e-6))
    opt = torch.optim.Adam(scorer.net.parameters(), lr=lr, weight_decay=weight_decay)
    with torch.enable_grad():
        for _ in range(steps):
            opt.zero_grad()
            loss = nn.functional.binary_cross_entropy_with_logits(scorer.logits(x), y)
            loss.backward()
            opt.step()
    return scorer.eval()


class Conflicts(NamedTuple):
    """What :func:`judge_conflicts` decides for the rows of a batch, each ``(N,)`` bool."""

    kept: Tensor
    """Rows of a conflict judged real, left as they are by the refinement."""
    committed: Tensor
    """Those of them to predict at constant velocity (a kept pair whose predicted
    futures do not collide; never a row of a kept pair whose do)."""


def judge_conflicts(
    batch: SceneBatch, traj: Tensor, geometry: CollisionGeometry, scorer: ConflictScorer,
    threshold: float,
) -> Conflicts:  # fmt: skip
    """The rows of the pairs of ``scorer``'s set (:func:`candidate_pairs` of ``traj``
    ``(N, F, 2)``) that it gives a probability of at least ``threshold`` of truly
    colliding."""
    pi, pj, first = candidate_pairs(batch, traj, geometry, scorer.pairs)

    def rows(pair: Tensor) -> Tensor:  # the rows of the pairs ``pair`` marks
        out = torch.zeros(batch.num_rows, dtype=torch.bool, device=traj.device)
        out[pi[pair]] = True
        out[pj[pair]] = True
        return out

    if pi.numel() == 0:
        none = torch.zeros(0, dtype=torch.bool, device=pi.device)
        return Conflicts(rows(none), rows(none))
    with torch.no_grad():
        real = scorer(pair_features(batch, pi, pj, first, geometry).float()) >= threshold
    kept = rows(real)
    held = rows(real & (first < traj.shape[1]))  # kept pairs the prediction holds
    return Conflicts(kept, kept & ~held)


def kept_rows(
    batch: SceneBatch, traj: Tensor, geometry: CollisionGeometry, scorer: ConflictScorer,
    threshold: float,
) -> Tensor:  # fmt: skip
    """``(N,)`` bool: the rows of the pairs of ``scorer``'s set that it gives a
    probability of at least ``threshold`` of truly colliding (:func:`judge_conflicts`'
    ``kept``)."""
    return judge_conflicts(batch, traj, geometry, scorer, threshold).kept

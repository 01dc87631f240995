"""Does the teacher's Q(o) separate windows with near-misses from those without?

For every window of a dataset split (and for every evaluated agent), this computes the
teacher's mixture weights λ and a label from the ground-truth future, then reports

* the mutual information between the argmax component and the label (plug-in estimate,
  nats and bits, with the mean over label permutations as the estimator's chance level),
* the accuracy of a logistic regression from λ to the label, fitted on one part (default
  ``train``) and scored on another (default ``test``), against the majority class of the
  fitting part; also its balanced accuracy and ROC AUC, and the same regression from the
  number of agents alone (congestion in its crudest form) for context.

Labels (computed from the windows themselves):

* ``circle`` geometry (pedestrians): a window is positive when some pair of its agents
  comes within ``--threshold`` metres of each other over the ground-truth future (steps
  refined by linear interpolation as in the collision metrics) *and* was at least
  ``--min-gap`` metres apart at the last observation.  The gap excludes people walking
  together, who stay within a metre of each other all the time: without it nearly every
  ETH/UCY window is "positive" at any threshold that catches near-misses.
* ``box`` geometry (vehicles): positive when some agent's box overlaps another's over the
  future (:func:`cftraj.metrics.collisions.colliding_agents_boxes`, extents from the data).

An agent is positive when it is part of such a pair (circle) or colliding (box).  Where
λ is the same for every window (``--mixture global``), the mean responsibilities of the
observed frames' latents are used instead.

Usage::

    python benchmarks/studies/teacher_separability.py --teacher RUN --dataset ethucy \\
        --data-dir ../shared/data/ethucy --split zara1 [--out result.json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch

from cftraj.data.batch import SceneBatch, collate_windows
from cftraj.data.registry import get_dataset
from cftraj.data.windows import WindowSet
from cftraj.errors import CftrajError
from cftraj.io import write_json_atomic
from cftraj.metrics.collisions import colliding_agents_boxes, interpolate_steps
from cftraj.models import load_model
from cftraj.models.components.frames import last_heading
from cftraj.models.teacher import Teacher

# -- labels ---------------------------------------------------------------------------------


def near_miss_pairs(
    fut: torch.Tensor,
    fut_valid: torch.Tensor,
    last: torch.Tensor,
    threshold: float,
    min_gap: float,
    substeps: int = 2,
) -> torch.Tensor:
    """Pairs that come within ``threshold`` over the future after being ``min_gap`` apart.

    Args:
        fut: ``(B, A, F, 2)`` ground-truth future, metres (padding anything).
        fut_valid: ``(B, A, F)`` bool.
        last: ``(B, A, 2)`` last observed positions, metres.
        threshold: metres; the closed bound ``distance <= threshold`` counts, as in
            :func:`cftraj.metrics.collisions.colliding_agents` with ``radius = threshold / 2``.
        min_gap: metres; pairs closer than this at the last observation do not count.
        substeps: interpolation parts per step interval.

    Returns:
        ``(B, A, A)`` bool, symmetric, False on the diagonal and at padding.
    """
    pos, ok = interpolate_steps(fut, fut_valid, substeps)
    diff = pos[:, :, None] - pos[:, None]
    d2 = diff.square().sum(-1)  # (B, A, A, S)
    both = ok[:, :, None] & ok[:, None]
    n = fut.shape[1]
    off = ~torch.eye(n, dtype=torch.bool, device=fut.device)[None, :, :, None]
    close = ((d2 <= threshold**2) & both & off).any(-1)
    gap2 = (last[:, :, None] - last[:, None]).square().sum(-1)
    return close & (gap2 >= min_gap**2)


def labels(
    batch: SceneBatch, geometry: str, threshold: float, min_gap: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """``(B,)`` window labels and ``(N,)`` row labels (see the module docstring)."""
    fut = batch.padded(batch.fut)
    fut_valid = batch.padded(batch.fut_valid, False)
    if geometry == "circle":
        pairs = near_miss_pairs(fut, fut_valid, batch.padded(batch.hist[:, -1]), threshold, min_gap)
        agent = pairs.any(-1)
    else:
        extent = batch.padded(batch.extent)
        h = last_heading(batch)
        heading0 = torch.atan2(h[:, 1], h[:, 0])
        agent = colliding_agents_boxes(
            fut, fut_valid, extent[..., 0], extent[..., 1], heading0=batch.padded(heading0)
        )
    return agent.any(-1), agent[batch.window, batch.slot()]


# -- features -------------------------------------------------------------------------------


def row_weights(teacher: Teacher, batch: SceneBatch, kind: str) -> torch.Tensor:
    """``(N, M)``: λ of every row's Q(o); for the global mixture (the same λ everywhere)
    the mean responsibilities of the row's observed frame latents."""
    if kind == "global":
        r = teacher.responsibilities(batch, kind="global")
        n = r.sum(-1).sum(-1, keepdim=True).clamp_min(1.0)
        return r.sum(1) / n
    return teacher.mixture(batch, kind="deep").w


def collect(
    teacher: Teacher,
    ws: WindowSet,
    kind: str,
    geometry: str,
    threshold: float,
    min_gap: float,
    batch_size: int,
) -> dict[str, np.ndarray]:
    """Per window: mean λ of its evaluated rows, label, number of agents; per evaluated row:
    λ, label, number of agents in its window."""
    out: dict[str, list[np.ndarray]] = {k: [] for k in ("w", "y", "n", "rw", "ry", "rn")}
    with torch.no_grad():
        for start in range(0, ws.num_windows, batch_size):
            batch = collate_windows(ws, np.arange(start, min(start + batch_size, ws.num_windows)))
            lam = row_weights(teacher, batch, kind)
            y_win, y_row = labels(batch, geometry, threshold, min_gap)
            # Windows' λ: the mean over their evaluated rows (all rows if none is).
            counts = torch.bincount(batch.window, minlength=batch.num_windows)
            sel = batch.focal.clone()
            no_focal = torch.bincount(batch.window[sel], minlength=batch.num_windows) == 0
            sel |= no_focal[batch.window]
            mass = torch.zeros(batch.num_windows, lam.shape[1]).index_add_(
                0, batch.window[sel], lam[sel]
            )
            mean = mass / torch.bincount(batch.window[sel], minlength=batch.num_windows)[:, None]
            f = batch.focal
            for key, val in (
                ("w", mean),
                ("y", y_win),
                ("n", counts),
                ("rw", lam[f]),
                ("ry", y_row[f]),
                ("rn", counts[batch.window][f]),
            ):
                out[key].append(val.numpy())
    return {k: np.concatenate(v) for k, v in out.items()}


# -- statistics -----------------------------------------------------------------------------


def mutual_information(a: np.ndarray, y: np.ndarray) -> float:
    """Plug-in ``I(A; Y)`` in nats of two discrete samples ``(n,)`` (``0 log 0 = 0``)."""
    a = np.unique(np.asarray(a), return_inverse=True)[1]
    y = np.unique(np.asarray(y), return_inverse=True)[1]
    joint = np.zeros((a.max() + 1, y.max() + 1))
    np.add.at(joint, (a, y), 1.0)
    joint /= joint.sum()
    outer = joint.sum(1, keepdims=True) * joint.sum(0, keepdims=True)
    nz = joint > 0
    return float((joint[nz] * np.log(joint[nz] / outer[nz])).sum())


def entropy(y: np.ndarray) -> float:
    """Plug-in entropy in nats of a discrete sample."""
    p = np.unique(np.asarray(y), return_counts=True)[1] / len(y)
    return float(-(p * np.log(p)).sum())


def fit_logistic(
    x: np.ndarray, y: np.ndarray, l2: float = 1e-2, n_iter: int = 50
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """L2-regularised logistic regression by Newton's method on standardised features.

    Args:
        x: ``(n, d)`` features; y: ``(n,)`` bool labels.
        l2: penalty on the (standardised) weights, not on the intercept.

    Returns:
        ``(theta (d + 1,), mean (d,), std (d,))``: intercept first; predict with
        :func:`predict_logistic`.
    """
    mean, std = x.mean(0), x.std(0)
    std = np.where(std > 1e-12, std, 1.0)
    z = np.column_stack([np.ones(len(x)), (x - mean) / std])
    t = y.astype(np.float64)
    theta = np.zeros(z.shape[1])
    penalty = np.full(z.shape[1], l2)
    penalty[0] = 0.0
    for _ in range(n_iter):
        p = 1.0 / (1.0 + np.exp(-(z @ theta)))
        grad = z.T @ (p - t) / len(t) + penalty * theta
        hess = (z * (p * (1 - p))[:, None]).T @ z / len(t) + np.diag(penalty + 1e-9)
        step = np.linalg.solve(hess, grad)
        theta -= step
        if np.abs(step).max() < 1e-10:
            break
    return theta, mean, std


def predict_logistic(model: tuple[np.ndarray, np.ndarray, np.ndarray], x: np.ndarray) -> np.ndarray:
    """``(n,)`` probabilities of the positive class."""
    theta, mean, std = model
    return 1.0 / (1.0 + np.exp(-(theta[0] + ((x - mean) / std) @ theta[1:])))


def roc_auc(score: np.ndarray, y: np.ndarray) -> float | None:
    """Area under the ROC curve (Mann-Whitney, ties counted half); None with one class."""
    pos, neg = score[y], score[~y]
    if len(pos) == 0 or len(neg) == 0:
        return None
    order = np.argsort(score, kind="mergesort")
    ranks = np.empty(len(score))
    ranks[order] = np.arange(1, len(score) + 1)
    for s in np.unique(score):  # average ranks of ties
        tie = score == s
        ranks[tie] = ranks[tie].mean()
    return float((ranks[y].sum() - len(pos) * (len(pos) + 1) / 2) / (len(pos) * len(neg)))


def balanced_accuracy(pred: np.ndarray, y: np.ndarray) -> float:
    rates = [float((pred[y == c] == c).mean()) for c in (False, True) if (y == c).any()]
    return float(np.mean(rates))


def separability(
    fit: dict[str, np.ndarray], test: dict[str, np.ndarray], prefix: str = "", n_perm: int = 200
) -> dict[str, Any]:
    """All statistics of one level (windows: prefix ``""``; agents: ``"r"``)."""
    wf, yf = fit[prefix + "w"], fit[prefix + "y"].astype(bool)
    wt, yt = test[prefix + "w"], test[prefix + "y"].astype(bool)
    nf, nt = fit[prefix + "n"][:, None].astype(float), test[prefix + "n"][:, None].astype(float)
    arg = wt.argmax(1)
    mi = mutual_information(arg, yt)
    rng = np.random.default_rng(0)
    chance = float(np.mean([mutual_information(arg, rng.permutation(yt)) for _ in range(n_perm)]))
    majority = bool(yf.mean() >= 0.5)
    out: dict[str, Any] = {
        "n_fit": int(len(yf)),
        "n_test": int(len(yt)),
        "positive_rate_fit": float(yf.mean()),
        "positive_rate_test": float(yt.mean()),
        "components_used_test": np.bincount(arg, minlength=wt.shape[1]).tolist(),
        "mi_nats": mi,
        "mi_bits": mi / math.log(2.0),
        "mi_chance_nats": chance,
        "mi_over_label_entropy": mi / entropy(yt) if entropy(yt) > 0 else None,
        "majority_accuracy": float((yt == majority).mean()),
    }
    for name, xf, xt in (("lambda", wf, wt), ("n_agents", nf, nt)):
        model = fit_logistic(xf, yf)
        p = predict_logistic(model, xt)
        out[f"logreg_{name}_accuracy"] = float(((p >= 0.5) == yt).mean())
        out[f"logreg_{name}_balanced_accuracy"] = balanced_accuracy(p >= 0.5, yt)
        out[f"logreg_{name}_auc"] = roc_auc(p, yt)
    return out


# -- command line ---------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--teacher", required=True, type=Path, help="trained teacher run folder")
    p.add_argument("--dataset", required=True)
    p.add_argument("--data-dir", required=True, type=Path)
    p.add_argument("--split", default=None)
    p.add_argument("--fit-part", default="train", choices=("train", "val", "test"))
    p.add_argument("--eval-part", default="test", choices=("train", "val", "test"))
    p.add_argument("--mixture", default=None, choices=("deep", "global"))
    p.add_argument("--geometry", default=None, choices=("circle", "box"), help="default: dataset's")
    p.add_argument("--threshold", type=float, default=1.0, help="circle: metres (default 1.0)")
    p.add_argument(
        "--min-gap", type=float, default=2.0, help="circle: metres apart at the last observation"
    )
    p.add_argument("--batch-size", type=int, default=128)
    p.add_argument("--out", type=Path, default=None, help="write the JSON result here")
    args = p.parse_args(argv)
    try:
        info = get_dataset(args.dataset)
        split = args.split or info.default_split
        teacher = load_model(args.teacher)
        if not isinstance(teacher, Teacher):
            raise CftrajError(f"{args.teacher}: not a teacher run")
        kind = args.mixture or teacher.config.mixture
        geometry = args.geometry or info.collision.kind
        parts = {}
        for role, part in (("fit", args.fit_part), ("test", args.eval_part)):
            ws = info.load(args.data_dir, split, part)
            parts[role] = collect(
                teacher, ws, kind, geometry, args.threshold, args.min_gap, args.batch_size
            )
    except CftrajError as exc:
        print(f"teacher_separability: error: {exc}", file=sys.stderr)
        return 2
    result = {
        "teacher": str(args.teacher),
        "dataset": info.name,
        "split": split,
        "fit_part": args.fit_part,
        "eval_part": args.eval_part,
        "mixture": kind,
        "geometry": geometry,
        "threshold_m": args.threshold if geometry == "circle" else None,
        "min_gap_m": args.min_gap if geometry == "circle" else None,
        "windows": separability(parts["fit"], parts["test"], ""),
        "agents": separability(parts["fit"], parts["test"], "r"),
    }
    print(json.dumps(result, indent=2))
    if args.out is not None:
        write_json_atomic(args.out, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())

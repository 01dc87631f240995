"""C-VGMM + VIM (Deo, Rangesh & Trivedi 2018): a Gaussian mixture per maneuver class
over whole tracks, conditioned on the history, and an interaction model that
re-weights the maneuvers by how plausible the joint configuration is.

**Tracks.** A row's track, in its heading frame and units of ``pos_scale``, is a
vector ``[x, y]``: ``x`` its observed positions relative to the last observed one at
``hist_points`` evenly spaced steps, ``y`` its future positions relative to the same
point (less the constant-velocity extrapolation where ``residual``), every step.

**C-VGMM.** For each maneuver class ``m`` (CS-LSTM's 3 lateral x 2 longitudinal
classes, :mod:`cftraj.models.components.maneuvers`) a mixture of ``components``
full-covariance Gaussians models ``p([x, y] | m)``, fitted on the class's tracks only.
Prediction conditions it on the observed ``x`` (Gaussian mixture regression,
:func:`condition_mixture`): each component gives ``p(y | x, m, c)``, Gaussian, and a
responsibility ``p(c | x, m)``; the classes get ``p(m | x) ∝ p(m) p(x | m)``.

**VIM.** The agents of a window are coupled by a pairwise potential on their
maneuvers, ``psi(m_i, m_j) = 1 - exp(-d^2 / (2 s^2))`` with ``d`` the closest approach
of their mean tracks under those maneuvers (``vim_scale`` = ``s`` metres): a joint
configuration that brings two agents together is implausible.  The re-weighted
maneuver probabilities are the marginals of ``prod_i p(m_i | x_i) prod_{i<j} psi``,
approximated by ``vim_iterations`` mean-field updates (:func:`vim_reweight`).

**Fitting.** Maximum likelihood, each covariance with ``reg_covar`` on its diagonal,
not variational Bayes (docs/baselines.md).  With ``fit: em`` (the packaged config) the
mixtures are fitted by EM on every complete, labelled training track before the first
step (:meth:`CVGMM.fit_closed_form`, :func:`fit_gaussian_mixture`) and the class prior
is the classes' frequencies; with ``fit: gradient`` the trainer's minibatches fit them
by gradient descent on the class-conditional negative log-likelihood and the prior by
cross-entropy.

**Predictions.** ``mean`` is the mixture mean, ``gaussian`` the moment-matched
bivariate Gaussian of every step, ``samples`` draws of (class, component) and then a
whole track from its conditional Gaussian (the sampling config's ``samples``, seeded
by its ``seed``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from cftraj.data.batch import SceneBatch, iter_batches
from cftraj.data.windows import WindowSet
from cftraj.errors import CftrajError
from cftraj.models.base import register_model
from cftraj.models.components import (
    AugmentConfig,
    FrameConfig,
    FramedModel,
    augmented_forward,
)
from cftraj.models.components.decoder import RHO_SCALE, SIGMA_FLOOR
from cftraj.models.components.maneuvers import LAT_CLASSES, LON_CLASSES, maneuver_labels
from cftraj.models.learned import LearnedPredictor, ModelContext, ModelOutput
from cftraj.sampling import SamplingConfig, SamplingSupport

__all__ = ["CVGMM", "CVGMMConfig", "condition_mixture", "fit_gaussian_mixture", "vim_reweight"]

#: Maneuver classes: lateral x longitudinal, ``m = lat * LON_CLASSES + lon``.
N_MANEUVERS = LAT_CLASSES * LON_CLASSES
_LOG_2PI = math.log(2 * math.pi)


@dataclass
class CVGMMConfig(FrameConfig, AugmentConfig):
    """C-VGMM + VIM hyperparameters.

    Attributes:
        components: Gaussians per maneuver class.
        hist_points: observed points in a track's ``x`` (evenly spaced, the last
            observed one excluded: it is the origin; at most one per observed step
            before it, fewer where the history is shorter).
        reg_covar: added to every covariance's diagonal, squared network units.
        fit: ``em``: before the first training step the mixtures are fitted by
            expectation-maximisation on every complete, labelled track of the
            training windows, and the class prior is set to the classes' frequencies
            (:meth:`CVGMM.fit_closed_form`); the training steps then report the loss
            without descending it.  ``gradient``: minibatch gradient descent on the
            same likelihood from a start at the first batch (the earlier packaged
            weights').
        em_iterations: the most EM iterations per class.
        em_tol: EM stops once the mean log-likelihood per track gains less than this.
        maneuver_labels: ``auto`` (NGSIM's labels where known, else derived from the
            track), ``extras`` or ``trajectory`` (see CS-LSTM).
        lane_change_m, brake_ratio: thresholds of the derived labels.
        use_vim: re-weight the maneuvers with the interaction model at prediction.
        vim_scale: the potential's distance scale ``s``, metres.
        vim_iterations: mean-field updates.
        vim_stride: the closest approach is taken every this many future steps (and
            at the last).
        residual, frame, pos_scale, augment_rotation, augment_mirror, augment_speed: the
            shared ones.
    """

    components: int = 4
    hist_points: int = 4
    reg_covar: float = 1e-3
    fit: Literal["em", "gradient"] = "gradient"
    em_iterations: int = 300
    em_tol: float = 1e-4
    maneuver_labels: Literal["auto", "extras", "trajectory"] = "auto"
    lane_change_m: float = 1.8
    brake_ratio: float = 0.8
    use_vim: bool = True
    vim_scale: float = 2.0
    vim_iterations: int = 5
    vim_stride: int = 5

    def __post_init__(self) -> None:
        super().__post_init__()
        if min(self.components, self.hist_points, self.vim_stride, self.em_iterations) < 1:
            raise ValueError("components, hist_points, vim_stride and em_iterations must be >= 1")
        if self.fit not in ("em", "gradient"):
            raise ValueError(f"fit must be em or gradient, got {self.fit!r}")
        if not self.em_tol > 0:
            raise ValueError(f"em_tol must be > 0, got {self.em_tol}")
        if not self.reg_covar > 0 or not self.vim_scale > 0 or self.vim_iterations < 0:
            raise ValueError("reg_covar and vim_scale must be > 0, vim_iterations >= 0")


def condition_mixture(
    log_weight: Tensor, mean: Tensor, cov: Tensor, x: Tensor
) -> tuple[Tensor, Tensor, Tensor]:
    """Condition Gaussian mixtures over ``[x, y]`` on observed ``x``.

    Args:
        log_weight: ``(G, C)`` log mixture weights of ``G`` mixtures of ``C`` components.
        mean: ``(G, C, Dx + Dy)``.
        cov: ``(G, C, Dx + Dy, Dx + Dy)`` positive definite.
        x: ``(N, Dx)``.

    Returns:
        ``log p(x, c)`` ``(N, G, C)`` (weight times marginal density of ``x``), the
        conditional means of ``y`` ``(N, G, C, Dy)`` and covariances ``(G, C, Dy, Dy)``
        (the same for every ``x``).
    """
    dx = x.shape[-1]
    mu_x, mu_y = mean[..., :dx], mean[..., dx:]
    sxx, syx, syy = cov[..., :dx, :dx], cov[..., dx:, :dx], cov[..., dx:, dx:]
    lxx = torch.linalg.cholesky(sxx)
    diff = x[:, None, None, :] - mu_x  # (N, G, C, Dx)
    g, c = mean.shape[:2]
    flat = diff.permute(1, 2, 0, 3).reshape(g * c, len(x), dx)
    log_px = _log_normal(flat, lxx.reshape(g * c, dx, dx)).view(g, c, -1).permute(2, 0, 1)
    # gain = Syx Sxx^-1, from Sxx^-1 Sxy by two triangular solves.
    gain = torch.cholesky_solve(syx.transpose(-1, -2), lxx).transpose(-1, -2)  # (G, C, Dy, Dx)
    cond_mean = mu_y + (gain @ diff[..., None])[..., 0]
    cond_cov = syy - gain @ syx.transpose(-1, -2)
    return log_weight + log_px, cond_mean, cond_cov


def fit_gaussian_mixture(
    z: Tensor,
    components: int,
    *,
    reg_covar: float,
    iterations: int = 300,
    tol: float = 1e-4,
    seed: int = 0,
) -> tuple[Tensor, Tensor, Tensor, float]:
    """Maximum-likelihood mixture of full-covariance Gaussians by expectation-
    maximisation, in float64.

    The start is k-means++ seeding (by ``seed``) and ten Lloyd iterations; each
    M-step adds ``reg_covar`` to every covariance's diagonal (as scikit-learn's
    ``GaussianMixture``), and a component left with no track keeps a vanishing weight
    (its count is floored at ``10 eps``).  The loop stops after ``iterations`` or once
    the mean log-likelihood per track gains less than ``tol``.  Components are
    visited one at a time, so memory grows with the tracks, not tracks x components.

    Args:
        z: ``(N, D)`` tracks, ``N >= 1``.
        components: ``C``.

    Returns:
        weights ``(C,)``, means ``(C, D)``, covariances ``(C, D, D)`` (``reg_covar``
        included) and the final mean log-likelihood per track.
    """
    z = z.to(torch.float64)
    n, d = z.shape
    gen = torch.Generator().manual_seed(seed)
    # k-means++: each next centre drawn with probability proportional to the squared
    # distance to the nearest centre so far.
    centres = [z[torch.randint(n, (1,), generator=gen)][0]]
    near = (z - centres[0]).square().sum(-1)
    for _ in range(1, components):
        total = float(near.sum())
        if total > 0:
            pick = torch.multinomial(near / total, 1, generator=gen)
        else:  # every track is a centre already
            pick = torch.randint(n, (1,), generator=gen)
        centres.append(z[pick[0]])
        near = torch.minimum(near, (z - centres[-1]).square().sum(-1))
    mu = torch.stack(centres)
    for _ in range(10):
        label = torch.cdist(z, mu).argmin(-1)
        count = torch.bincount(label, minlength=components).to(z.dtype)
        sums = torch.zeros_like(mu).index_add_(0, label, z)
        mu = torch.where(count[:, None] > 0, sums / count.clamp_min(1)[:, None], mu)
    resp = F.one_hot(torch.cdist(z, mu).argmin(-1), components).to(z.dtype)
    eye = torch.eye(d, dtype=z.dtype)
    floor = 10 * torch.finfo(z.dtype).eps
    prev, ll = -math.inf, -math.inf
    for _ in range(iterations):
        count = resp.sum(0) + floor  # M-step
        weight = count / count.sum()
        mu = (resp.T @ z) / count[:, None]
        cov = torch.empty(components, d, d, dtype=z.dtype)
        log_p = torch.empty(n, components, dtype=z.dtype)
        for k in range(components):
            diff = z - mu[k]
            cov[k] = (resp[:, k, None] * diff).T @ diff / count[k] + reg_covar * eye
            # E-step: this component's density of every track.
            log_p[:, k] = _log_normal(diff[None], torch.linalg.cholesky(cov[k])[None])[0]
        joint = log_p + torch.log(weight)
        total = torch.logsumexp(joint, -1)
        ll = float(total.mean())
        resp = torch.exp(joint - total[:, None])
        if ll - prev < tol:
            break
        prev = ll
    return weight, mu, cov, ll


def _log_normal(diff: Tensor, low: Tensor) -> Tensor:
    """``log N(diff; 0, low low^T)`` ``(G, R)`` of ``diff`` ``(G, R, D)``, one Cholesky
    factor ``low`` ``(G, D, D)`` per group: a triangular solve per group, not a
    covariance per row."""
    white = torch.linalg.solve_triangular(low, diff.transpose(-1, -2), upper=False)
    log_det = torch.log(torch.diagonal(low, dim1=-2, dim2=-1)).sum(-1)
    return -0.5 * white.square().sum(-2) - log_det[:, None] - 0.5 * diff.shape[-1] * _LOG_2PI


def vim_reweight(
    batch: SceneBatch,
    prob: Tensor,
    tracks: Tensor,
    scale: float,
    iterations: int,
    stride: int = 1,
) -> Tensor:
    """The maneuver marginals of each window's agents under the interaction model.

    The joint is ``prod_i prob_i(m_i) prod_{i<j} psi(m_i, m_j)`` over the agents of a
    window, ``psi = 1 - exp(-d^2 / (2 scale^2))`` with ``d`` the smallest distance of
    the two agents' ``tracks`` at steps ``stride - 1, 2 stride - 1, ...`` and the
    last; the marginals are approximated by ``iterations`` mean-field updates
    ``q_i(m) ∝ prob_i(m) exp(sum_j sum_m' q_j(m') log psi(m, m'))``.

    Args:
        prob: ``(N, M)`` each row's maneuver probabilities from its own track.
        tracks: ``(N, M, F, 2)`` each row's mean future under each maneuver, metres.
        scale: metres.

    Returns:
        ``(N, M)``; a row alone in its window keeps ``prob``.
    """
    f = tracks.shape[2]
    steps = list(range(stride - 1, f, stride))
    if not steps or steps[-1] != f - 1:
        steps.append(f - 1)
    pts = batch.padded(tracks[:, :, steps])  # (B, A, M, T, 2)
    d2 = (pts[:, :, :, None, None] - pts[:, None, None]).square().sum(-1).amin(-1)
    log_psi = torch.log((-torch.expm1(-d2 / (2 * scale**2))).clamp_min(1e-6))  # (B,A,M,A,M)
    real = batch.agent_mask()
    others = real[:, :, None] & real[:, None, :]
    others &= ~torch.eye(real.shape[1], dtype=torch.bool, device=real.device)
    log_psi = log_psi * others[:, :, None, :, None]
    log_prob = torch.log(batch.padded(prob, 1.0).clamp_min(1e-12))
    q = log_prob.softmax(-1)
    for _ in range(iterations):
        q = torch.softmax(log_prob + torch.einsum("biajm,bjm->bia", log_psi, q), dim=-1)
    return q[batch.window, batch.slot()]


@register_model("cvgmm-vim")
class CVGMM(FramedModel, LearnedPredictor):
    """Maneuver-class Gaussian mixtures over tracks, conditioned on the history, with
    the vehicle interaction model re-weighting the maneuvers."""

    Config = CVGMMConfig
    sampling = SamplingConfig(samples=20)
    sampling_support = SamplingSupport(
        frozenset({"samples", "seed"}),
        "it draws (class, component) and then a whole track from its mixture",
        min_samples=1,
    )
    config: CVGMMConfig

    def __init__(self, config: CVGMMConfig, context: ModelContext) -> None:
        super().__init__(config, context)
        c = config
        self.dx, self.dy = 2 * len(self.hist_steps(context.n_hist)), 2 * context.n_fut
        d = self.dx + self.dy
        self.maneuver_logits = nn.Parameter(torch.zeros(N_MANEUVERS))
        self.weight_logits = nn.Parameter(torch.zeros(N_MANEUVERS, c.components))
        self.means = nn.Parameter(0.1 * torch.randn(N_MANEUVERS, c.components, d))
        # Cholesky factor of (covariance - reg_covar I): strict lower part and the
        # diagonal before a softplus (0.5413 gives 1).
        self.tril = nn.Parameter(torch.zeros(N_MANEUVERS, c.components, d, d))
        self.diag = nn.Parameter(torch.full((N_MANEUVERS, c.components, d), 0.5413))
        # Whether the mixtures were initialised from data (the first training batch).
        self.register_buffer("initialised", torch.zeros((), dtype=torch.bool))

    def covariances(self) -> Tensor:
        """``(M, C, D, D)`` the components' covariances, squared network units."""
        low = torch.tril(self.tril, -1) + torch.diag_embed(F.softplus(self.diag))
        eye = torch.eye(low.shape[-1], dtype=low.dtype, device=low.device)
        return low @ low.transpose(-1, -2) + self.config.reg_covar * eye

    def hist_steps(self, n_hist: int) -> Tensor:
        """Indices of the observed steps in ``x``: ``hist_points`` evenly spaced before
        the last one, each step once (fewer where the history has fewer steps)."""
        last = max(n_hist - 2, 0)
        steps = np.unique(np.round(np.linspace(0, last, self.config.hist_points)))
        return torch.as_tensor(steps.astype(np.int64))

    def features(self, batch: SceneBatch) -> tuple[Tensor, Tensor, Tensor]:
        """``x`` ``(N, Dx)``, ``y`` ``(N, Dy)`` (local units) and ``(N,)`` whether the row's
        track is complete (every point of ``x`` and ``y`` observed)."""
        frame = self.row_frame(batch)
        steps = self.hist_steps(batch.hist.shape[1]).to(batch.hist.device)
        x = frame.history(batch)[:, steps, :2].flatten(1)
        y = frame.vectors_to_local(batch.fut - batch.hist[:, -1:])
        if self.config.residual:
            y = y - self.local_cv_offsets(batch, frame, batch.fut.shape[1])
        complete = batch.hist_valid[:, steps].all(-1) & batch.fut_valid.all(-1)
        return x, y.flatten(1), complete

    def forward(self, batch: SceneBatch) -> ModelOutput:
        """:meth:`_forward`, under the config's augmentations while training."""
        return augmented_forward(self._forward, batch, self.config, self.training)

    def labelled_tracks(self, batch: SceneBatch) -> tuple[Tensor, Tensor, Tensor]:
        """:meth:`features`' ``x`` and ``y`` and ``(N,)`` each row's maneuver class,
        ``-1`` for a row not fitted on (its track incomplete or its class unknown)."""
        x, y, complete = self.features(batch)
        cfg = self.config
        lat, lon = maneuver_labels(
            batch, cfg.maneuver_labels, cfg.lane_change_m, cfg.brake_ratio, model=self.name
        )
        known = complete & (lat >= 0) & (lon >= 0)
        return x, y, torch.where(known, lat * LON_CLASSES + lon, -1)

    def _forward(self, batch: SceneBatch) -> ModelOutput:
        x, y, label = self.labelled_tracks(batch)
        # The features as this forward saw them (under augmentation, the transformed
        # window's), for the loss; prediction below reads x only.
        aux = {"x": x, "y": y, "label": label}
        if self.training:
            if not bool(self.initialised):
                self.init_from(torch.cat([x, y], -1), aux["label"])
            return ModelOutput(aux=aux)
        out = self.predict_from(batch, x)
        out.aux.update(aux)
        return out

    def optimizer_groups(self) -> list[dict[str, Any]]:
        """With ``fit: em`` the mixtures are fitted before training and the steps leave
        them as they are (a learning rate and weight decay of 0); else every parameter
        at the run's rate."""
        params = [p for p in self.parameters() if p.requires_grad]
        if self.config.fit == "em":
            return [{"params": params, "lr": 0.0, "weight_decay": 0.0}]
        return [{"params": params}]

    @torch.no_grad()
    def fit_closed_form(self, windows: WindowSet, batch_size: int = 512) -> None:
        """With ``fit: em``: every class's mixture fitted by EM
        (:func:`fit_gaussian_mixture`) on the complete, labelled tracks of
        ``windows`` (the training part; a class with fewer than two tracks gets the
        mixture of all of them), the class prior set to the classes' frequencies (add
        one).  The trainer calls it before the first step of a fresh run; nothing
        happens with ``fit: gradient``.  The tracks are read as :meth:`features` reads
        them, without the augmentations.

        Raises:
            CftrajError: no window holds a complete, labelled track.
        """
        cfg = self.config
        if cfg.fit != "em":
            return
        was_training = self.training
        self.eval()
        tracks, labels = [], []
        for batch in iter_batches(windows, batch_size):
            x, y, label = self.labelled_tracks(batch)
            tracks.append(torch.cat([x, y], -1)[label >= 0])
            labels.append(label[label >= 0])
        self.train(was_training)
        z = torch.cat(tracks) if tracks else torch.zeros(0, self.dx + self.dy)
        m = torch.cat(labels) if labels else torch.zeros(0, dtype=torch.long)
        if len(z) < 2:
            raise CftrajError(
                f"{self.name}: fit em needs at least two complete, labelled tracks in the "
                f"training windows, found {len(z)}"
            )
        eye = torch.eye(z.shape[1], dtype=torch.float64)
        for k in range(N_MANEUVERS):
            own = z[m == k] if int((m == k).sum()) >= 2 else z
            weight, mean, cov, _ = fit_gaussian_mixture(
                own,
                cfg.components,
                reg_covar=cfg.reg_covar,
                iterations=cfg.em_iterations,
                tol=cfg.em_tol,
                seed=k,
            )
            # covariances() adds reg_covar back; a tiny jitter keeps a singular scatter
            # factorable.
            self._set_factor(k, torch.linalg.cholesky(cov - cfg.reg_covar * eye + 1e-9 * eye))
            self.means[k] = mean.to(self.means.dtype)
            self.weight_logits[k] = torch.log(weight.clamp_min(1e-30)).to(self.means.dtype)
        self._set_prior(m)
        self.initialised.fill_(True)

    @torch.no_grad()
    def _set_factor(self, k: slice | int, low: Tensor) -> None:
        """Class ``k``'s covariance factors (:meth:`covariances`, less ``reg_covar``) set
        to the lower triangular ``low``, broadcast over its components."""
        self.tril[k] = low.to(self.tril.dtype)
        # The floor keeps the softplus inverse finite where a near-singular scatter's
        # factor has a vanishing diagonal.
        diag = low.diagonal(dim1=-2, dim2=-1).clamp_min(1e-6)
        self.diag[k] = torch.log(torch.expm1(diag)).to(self.diag.dtype)

    @torch.no_grad()
    def _set_prior(self, label: Tensor) -> None:
        """The class prior at the frequencies of ``label`` (add one)."""
        counts = torch.bincount(label, minlength=N_MANEUVERS).to(torch.float64) + 1
        self.maneuver_logits.copy_(torch.log(counts / counts.sum()).to(self.maneuver_logits.dtype))

    @torch.no_grad()
    def init_from(self, tracks: Tensor, label: Tensor) -> None:
        """Start the mixtures at data, as EM implementations do (gradient descent from
        unit covariances took hundreds of steps to reach the tracks' scale and their
        correlation over time): each component's mean a random labelled track of its
        class (of any class where its class has none), its covariance the tracks'
        covariance shrunk a tenth of the way to its diagonal (positive definite even
        from fewer tracks than dimensions); the class prior the batch's class
        frequencies.

        Args:
            tracks: ``(N, D)`` ``[x, y]`` of the batch's rows.
            label: ``(N,)`` their classes, ``-1`` for rows not fitted on.
        """
        keep = label >= 0
        if int(keep.sum()) < 2:
            return
        z, m = tracks[keep], label[keep]
        cov = torch.cov(z.T).reshape(z.shape[1], z.shape[1])
        cov = (
            0.9 * cov
            + 0.1 * torch.diag_embed(cov.diagonal())
            + self.config.reg_covar * torch.eye(z.shape[1], dtype=z.dtype, device=z.device)
        )
        self._set_factor(slice(None), torch.linalg.cholesky(cov))
        # The class prior at the batch's class frequencies (add-one): left to its
        # cross-entropy from uniform, it was still near uniform after 300 steps.
        self._set_prior(m)
        c = self.config.components
        for k in range(N_MANEUVERS):
            pool = z[m == k] if bool((m == k).any()) else z
            pick = torch.randint(len(pool), (c,), device=z.device)
            self.means[k] = pool[pick]
        self.initialised.fill_(True)

    def predict_from(self, batch: SceneBatch, x: Tensor) -> ModelOutput:
        """The prediction from the observed features ``x`` ``(N, Dx)``."""
        cfg = self.config
        n, n_fut = batch.num_rows, batch.fut.shape[1]
        log_w = torch.log_softmax(self.weight_logits, -1)
        # Conditioned in float64: with a small reg_covar the conditional covariances of
        # a fitted mixture are too near singular for float32 (they stay float64 here).
        log_joint, cmean, ccov = condition_mixture(
            log_w.double(), self.means.double(), self.covariances().double(), x.double()
        )
        log_joint, cmean = log_joint.to(x.dtype), cmean.to(x.dtype)
        log_px_m = torch.logsumexp(log_joint, -1)  # (N, M)
        resp = torch.softmax(log_joint, -1)  # p(c | x, m)
        prob = torch.softmax(torch.log_softmax(self.maneuver_logits, -1) + log_px_m, -1)
        frame = self.row_frame(batch)
        cv = self.local_cv_offsets(batch, frame, n_fut) if cfg.residual else None

        def to_points(local: Tensor) -> Tensor:  # (N, ..., F * 2) → scene (N, ..., F, 2)
            pts = local.reshape(*local.shape[:-1], n_fut, 2)
            if cv is not None:
                pts = pts + cv.reshape(n, *([1] * (pts.ndim - 3)), n_fut, 2)
            return frame.points_to_scene(pts)

        maneuver_mean = (resp[..., None] * cmean).sum(2)  # (N, M, Dy)
        if cfg.use_vim and cfg.vim_iterations > 0:
            prob = vim_reweight(
                batch,
                prob,
                to_points(maneuver_mean),
                cfg.vim_scale,
                cfg.vim_iterations,
                cfg.vim_stride,
            )
        weight = prob[..., None] * resp  # (N, M, C)
        mean_local = (weight[..., None] * cmean).sum((1, 2))  # (N, Dy)
        # Moment-matched per-step Gaussian: E[cov] + Cov[mean], 2 x 2 blocks.
        steps = torch.arange(n_fut, device=x.device)
        blocks = ccov.view(*ccov.shape[:2], n_fut, 2, n_fut, 2)[:, :, steps, :, steps]
        blocks = blocks.permute(1, 2, 0, 3, 4).to(x.dtype)  # (M, C, F, 2, 2)
        spread = cmean.view(n, *cmean.shape[1:3], n_fut, 2) - mean_local.view(n, 1, 1, n_fut, 2)
        second = blocks[None] + spread[..., :, None] * spread[..., None, :]
        cov = (weight[..., None, None, None] * second).sum((1, 2))  # (N, F, 2, 2)
        sx = cov[..., 0, 0].clamp_min(0).sqrt().clamp_min(SIGMA_FLOOR / self.pos_scale)
        sy = cov[..., 1, 1].clamp_min(0).sqrt().clamp_min(SIGMA_FLOOR / self.pos_scale)
        rho = (cov[..., 0, 1] / (sx * sy)).clamp(-RHO_SCALE, RHO_SCALE)
        mean_pts = mean_local.view(n, n_fut, 2)
        if cv is not None:
            mean_pts = mean_pts + cv
        gaussian = frame.gaussian_to_scene(torch.stack([*mean_pts.unbind(-1), sx, sy, rho], -1))
        samples = to_points(self._draw(batch, weight, cmean, ccov))
        return ModelOutput(
            mean=gaussian[..., :2],
            gaussian=gaussian,
            samples=samples,
            aux={"log_joint": log_joint, "cond_mean": cmean, "cond_cov": ccov},
        )

    def _draw(self, batch: SceneBatch, weight: Tensor, cmean: Tensor, ccov: Tensor) -> Tensor:
        """``(N, K, Dy)`` local tracks: a (class, component) by ``weight`` ``(N, M, C)``,
        then its conditional Gaussian."""
        n, k = weight.shape[0], self.sampling.samples
        gen = torch.Generator(device=weight.device)
        first = int(batch.window_index[0]) if batch.num_windows else 0
        gen.manual_seed(self.sampling.seed * 1_000_003 + first)
        flat = weight.reshape(n, -1).clamp_min(0)
        pick = torch.multinomial(flat + 1e-12, k, replacement=True, generator=gen)  # (N, K)
        dy = cmean.shape[-1]
        eye = torch.eye(dy, dtype=ccov.dtype, device=ccov.device)
        chol = torch.linalg.cholesky(ccov.reshape(-1, dy, dy) + 1e-6 * eye)  # (G, Dy, Dy)
        chol = chol.to(cmean.dtype)
        z = torch.randn(n, k, dy, generator=gen, device=weight.device).to(cmean.dtype)
        rows = torch.arange(n, device=weight.device)[:, None]
        out = cmean.reshape(n, -1, dy)[rows, pick]  # (N, K, Dy)
        for g in range(chol.shape[0]):  # one component at a time: (N, K, Dy, Dy) is big
            hit = pick == g
            if bool(hit.any()):
                out = out + torch.where(hit[..., None], z @ chol[g].t(), 0.0)
        return out

    def loss(self, batch: SceneBatch, out: ModelOutput) -> dict[str, Tensor]:
        """Class-conditional NLL of the complete, labelled tracks (per 2-d point) plus
        the class prior's cross-entropy; in eval also ``pred_nll``, the NLL per step of
        the true future under the predicted (conditional) mixture."""
        x, y, label = out.aux["x"], out.aux["y"], out.aux["label"]
        keep = label >= 0
        if not bool(keep.any()):
            zero = self.means.sum() * 0
            return {"loss": zero, "track_nll": zero.detach(), "maneuver_ce": zero.detach()}
        z = torch.cat([x, y], -1)[keep]
        m = label[keep]
        # In float64 as predict_from's; one class at a time, so memory grows with the rows
        # and components, not rows x components x D x D.
        low = torch.linalg.cholesky(self.covariances().double())  # (M, C, D, D)
        log_w = torch.log_softmax(self.weight_logits, -1)
        log_p = z.new_zeros(len(z))
        for k in torch.unique(m).tolist():
            rows = m == k
            dens = _log_normal(z[rows].double()[None] - self.means[k].double()[:, None], low[k])
            log_p = log_p.index_put(
                (rows.nonzero()[:, 0],), torch.logsumexp(log_w[k] + dens.T.to(z.dtype), -1)
            )
        track_nll = -log_p.mean() / (z.shape[-1] / 2)
        ce = F.cross_entropy(self.maneuver_logits.expand(len(m), -1), m)
        losses = {
            "loss": track_nll + ce,
            "track_nll": track_nll.detach(),
            "maneuver_ce": ce.detach(),
        }
        if "cond_mean" in out.aux:
            losses["pred_nll"] = self._predictive_nll(out, y[keep], keep)
        return losses

    def _predictive_nll(self, out: ModelOutput, y: Tensor, keep: Tensor) -> Tensor:
        """Per-step NLL of ``y`` under the conditional mixture (without the VIM), in
        network units (a constant shift from metres: ``2 log pos_scale`` per step)."""
        log_joint, cmean, ccov = out.aux["log_joint"], out.aux["cond_mean"], out.aux["cond_cov"]
        prior = torch.log_softmax(self.maneuver_logits, -1)[None, :, None]
        log_mc = torch.log_softmax((prior + log_joint[keep]).flatten(1), -1)
        diff = y[:, None].to(ccov.dtype) - cmean[keep].flatten(1, 2).to(ccov.dtype)  # (R, G, Dy)
        dens = _log_normal(diff.transpose(0, 1), torch.linalg.cholesky(ccov.flatten(0, 1)))
        log_p = torch.logsumexp(log_mc + dens.T.to(y.dtype), -1)
        return (-log_p.mean() / (y.shape[-1] / 2)).detach()

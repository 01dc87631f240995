"""Standard normal draws for a model's K samples: independent, or stratified.

A best-of-K metric scores how well K samples cover the distribution they are drawn
from.  Independent draws leave some of it uncovered by chance; a randomised
quasi-Monte Carlo set (``sobol``) spreads the K draws evenly over it:

* one scrambled Sobol point set ``u_1..u_K`` in ``[0, 1)^d`` (``d = 2`` for a position's
  Gaussian, the latent width for a latent);
* for each row (or group of rows), one uniform shift ``s`` (Cranley-Patterson), so
  the row's points are ``(u_k + s) mod 1``;
* mapped through the standard normal quantile function.

Each shifted point is uniform on the unit cube, so each single draw is exactly
``N(0, I)``: every sample still follows the predicted distribution, and only the
K samples' dependence on one another changes.
"""

from __future__ import annotations

import torch
from torch import Tensor

from cftraj.sampling import COUPLINGS, DRAWS, Coupling, Draws

__all__ = ["COUPLINGS", "DRAWS", "Coupling", "Draws", "normal_draws"]

#: Quantiles are kept this far inside (0, 1) so that no draw is infinite.
_EDGE = 1e-7


def normal_draws(
    n: int,
    k: int,
    generator: torch.Generator | None = None,
    kind: str = "iid",
    device: torch.device | str | None = None,
    dim: int = 2,
) -> Tensor:
    """``(n, k, dim)`` standard normal draws: ``k`` per row, independent (``iid``) or a
    randomly shifted Sobol set (``sobol``, see the module).  Float32."""
    if kind == "iid":
        return torch.randn(n, k, dim, generator=generator, device=device)
    if kind != "sobol":
        raise ValueError(f"draws must be one of {', '.join(DRAWS)}, got {kind!r}")
    seed = int(torch.randint(0, 2**31 - 1, (1,), generator=generator, device=device).item())
    engine = torch.quasirandom.SobolEngine(dim, scramble=True, seed=seed)
    points = engine.draw(k, dtype=torch.float64)
    shift = torch.rand(n, 1, dim, generator=generator, device=device, dtype=torch.float64)
    u = torch.remainder(points.to(shift.device)[None] + shift, 1.0).clamp(_EDGE, 1 - _EDGE)
    return torch.special.ndtri(u).float()

"""The RBF kernel with the median-heuristic bandwidth, and the amortised SVGD direction.

Shapes: `fixed` x is (B, F, d) and `updated` y is (B, U, d): F fixed and U updated particles
for each of B states. Everything is batched over states; no Python loop touches a particle.
"""

from __future__ import annotations

import math

import torch


def _squared_distances(fixed: torch.Tensor, updated: torch.Tensor) -> torch.Tensor:
    """||x - y||^2 for every fixed x and updated y of each state: (B, F, U).

    `cdist` from the differences, not through |x|^2 + |y|^2 - 2 x.y (which cancels badly for
    close particles, the very pairs the median bandwidth depends on); one fused kernel instead
    of the difference tensor (B, F, U, d), its square and its sum (~3x faster; timings in
    docs/performance.md).
    """
    return torch.cdist(fixed, updated, compute_mode="donot_use_mm_for_euclid_dist").square_()


def _bandwidth(dist_sq: torch.Tensor, num_fixed: int, min_bandwidth: float) -> torch.Tensor:
    """h = median_{x, y} ||x - y||^2 / log F per state (lower median), floored: (B,).

    log F is taken at F >= 2: the fine-tuning schedule ends at one fixed particle (log 1 = 0).
    """
    median_sq = dist_sq.detach().flatten(1).median(dim=1).values
    return (median_sq / math.log(max(num_fixed, 2))).clamp_min_(min_bandwidth)


def rbf_kernel(
    fixed: torch.Tensor, updated: torch.Tensor, min_bandwidth: float = 1e-3
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """k(x, y) = exp(-||x - y||^2 / h) and its gradient with respect to x.

    h = median_{x, y} ||x - y||^2 / log F, per state, floored at `min_bandwidth` and treated as
    a constant (no gradient), as in the paper's code. For an even number of pairs the lower
    median is used.

    Returns (k, grad_x k, h) with shapes (B, F, U), (B, F, U, d), (B,).
    """
    diff = fixed.unsqueeze(2) - updated.unsqueeze(1)  # (B, F, U, d): x - y
    dist_sq = diff.pow(2).sum(-1)  # (B, F, U)
    h = _bandwidth(dist_sq, fixed.shape[1], min_bandwidth)
    k = torch.exp(-dist_sq / h[:, None, None])
    # grad_x exp(-||x - y||^2 / h) = -2 (x - y) / h * k
    grad_k = -2.0 * diff / h[:, None, None, None] * k.unsqueeze(-1)
    return k, grad_k, h


def svgd_direction(
    fixed: torch.Tensor,
    grad_q_fixed: torch.Tensor,
    updated: torch.Tensor,
    alpha: float,
    min_bandwidth: float = 1e-3,
) -> torch.Tensor:
    """The amortised SVGD direction for each updated particle y (Haarnoja et al. 2017, eq. 13):

        phi(y) = mean_x [ k(x, y) grad_x Q(s, x) + alpha grad_x k(x, y) ]

    This is alpha times standard SVGD towards p(x) proportional to exp(Q(s, x) / alpha), so
    alpha appears here and nowhere else in the sampler's update. Shape (B, U, d).

    With grad_x k(x, y) = -(2 / h) (x - y) k(x, y) and c = 2 alpha / h, the sum over x is

        sum_x k(x, y) [grad_x Q(s, x) - c x]  +  c y sum_x k(x, y),

    one batched (U x F) @ (F x d) product plus elementwise terms; the same value as summing
    `rbf_kernel`'s (B, F, U, d) gradient tensor, which this never builds (~25% faster here).
    """
    dist_sq = _squared_distances(fixed, updated)  # (B, F, U)
    h = _bandwidth(dist_sq, fixed.shape[1], min_bandwidth)
    k = torch.exp(dist_sq.div_(-h[:, None, None]))  # (B, F, U)
    c = (2.0 * alpha / h)[:, None, None]  # (B, 1, 1)
    steer = torch.addcmul(grad_q_fixed, fixed, c, value=-1.0)  # grad Q(x) - c x: (B, F, d)
    spread = updated * (c * k.sum(dim=1).unsqueeze(-1))  # c y sum_x k: (B, U, d)
    return torch.baddbmm(spread, k.transpose(1, 2), steer).div_(fixed.shape[1])

"""Differentiable log-domain Sinkhorn with dustbins, for training.

The same operator as :func:`romo.kernels.sinkhorn_log` (the C++ kernel used
at inference), written with torch so that gradients flow to the scores and
the dustbin score. Both follow RoMo Sec. 3.1 / SuperGlue Sec. 3.3 with the
marginals stated there: 1 for every real row and column, c (valid columns)
for the dustbin row and m (valid rows) for the dustbin column.
"""
from __future__ import annotations

import torch


def _valid_mask(counts: torch.Tensor | None, batch: int, size: int, device: torch.device) -> torch.Tensor:
    """(B, size) bool, True for the first counts[b] entries of item b."""
    if counts is None:
        return torch.ones(batch, size, dtype=torch.bool, device=device)
    return torch.arange(size, device=device)[None, :] < counts.to(device)[:, None]


def sinkhorn_log_torch(
    scores: torch.Tensor,
    dustbin: torch.Tensor | float,
    iters: int = 100,
    row_counts: torch.Tensor | None = None,
    col_counts: torch.Tensor | None = None,
) -> torch.Tensor:
    """Log-domain Sinkhorn with a dustbin row and column.

    Args:
        scores: (B, n, N) float scores, points in rows and labels in columns.
        dustbin: scalar score of every dustbin entry (a learnable parameter in training).
        iters: Sinkhorn iterations (rows, then columns).
        row_counts, col_counts: (B,) valid rows / columns per item, or None for all.

    Returns:
        (B, n + 1, N + 1) log assignment; row n and column N are the dustbins;
        padding and zero-mass dustbin entries are -inf.
    """
    B, n, N = scores.shape
    dev, dt = scores.device, scores.dtype
    # Masked entries hold a large finite negative number instead of -inf, so
    # that no inf - inf appears and the gradient stays finite; they are set
    # to -inf at the end.
    neg = torch.finfo(dt).min / 8
    rows = _valid_mask(row_counts, B, n, dev)
    cols = _valid_mask(col_counts, B, N, dev)
    m = rows.sum(1).to(dt)
    c = cols.sum(1).to(dt)
    alpha = torch.as_tensor(dustbin, dtype=dt, device=dev)

    rows1 = torch.cat([rows, torch.ones(B, 1, dtype=torch.bool, device=dev)], 1)
    cols1 = torch.cat([cols, torch.ones(B, 1, dtype=torch.bool, device=dev)], 1)
    valid = rows1[:, :, None] & cols1[:, None, :]
    Z = torch.cat([scores, alpha.expand(B, n, 1)], 2)
    Z = torch.cat([Z, alpha.expand(B, 1, N + 1)], 1)
    Z = torch.where(valid, Z, torch.full_like(Z, neg))

    total = (m + c).clamp(min=1)
    norm = -total.log()
    log_mu = torch.where(rows, norm[:, None], torch.full_like(norm[:, None], neg).expand(B, n))
    log_nu = torch.where(cols, norm[:, None], torch.full_like(norm[:, None], neg).expand(B, N))
    dust_row = torch.where(c > 0, c.clamp(min=1).log() + norm, torch.full_like(c, neg))
    dust_col = torch.where(m > 0, m.clamp(min=1).log() + norm, torch.full_like(m, neg))
    log_mu = torch.cat([log_mu, dust_row[:, None]], 1)
    log_nu = torch.cat([log_nu, dust_col[:, None]], 1)

    u = torch.zeros_like(log_mu)
    v = torch.zeros_like(log_nu)
    for _ in range(iters):
        u = log_mu - torch.logsumexp(Z + v[:, None, :], dim=2)
        v = log_nu - torch.logsumexp(Z + u[:, :, None], dim=1)
    out = Z + u[:, :, None] + v[:, None, :] - norm[:, None, None]
    zero_mass = torch.zeros_like(valid)
    zero_mass[:, n, :] = (c == 0)[:, None]
    zero_mass[:, :, N] |= (m == 0)[:, None]
    return out.masked_fill(~valid | zero_mass, float("-inf"))

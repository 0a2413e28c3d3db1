"""Horizontal correlation of two feature maps over a band of displacements, as tiled matrix products.

Shared by iResNet's Caffe ``Correlation1D`` and MC-CNN's cosine volume. Each tile of ``T`` left
columns meets the ``T + K - 1`` right columns its ``K`` displacements reach in one batched GEMM
(about 2x the products needed, at GEMM speed instead of one elementwise pass per displacement),
and the band ``u = t + j`` of every (T, T + K - 1) product is read by a pad-and-reshape view.
Autograd flows through (einsum, pad, reshape). Memory: about 2x the output, in row blocks.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

BLOCK_BYTES = 64 << 20  # products held at once (float32): bounds the memory at full resolution


def band_correlation(left: torch.Tensor, right: torch.Tensor, lo: int, hi: int) -> torch.Tensor:
    """``out[:, j, y, x] = sum_ch left[:, ch, y, x] * right[:, ch, y, x + lo + j]`` for j = 0..hi - lo.

    Args:
        left, right: (B, C, H, W) features.
        lo, hi: displacement range (px), ``lo <= 0 <= hi``.

    Returns:
        (B, hi - lo + 1, H, W), 0 where ``x + lo + j`` is outside the map (zero padding).
    """
    if left.shape != right.shape or left.dim() != 4:
        raise ValueError(f"features must be equal (B, C, H, W), got {tuple(left.shape)}, {tuple(right.shape)}")
    if not lo <= 0 <= hi:
        raise ValueError(f"need lo <= 0 <= hi, got {lo}, {hi}")
    B, C, H, W = left.shape
    K = hi - lo + 1
    n = -(-W // K)  # tiles of T = K left columns
    U = 2 * K - 1  # right columns a tile reaches
    lt = F.pad(left, (0, n * K - W))
    rt = F.pad(right, (-lo, hi + n * K - W))
    rows = max(1, BLOCK_BYTES // (4 * B * n * K * U))
    blocks = []
    for y in range(0, H, rows):
        h = min(rows, H - y)
        a = lt[:, :, y : y + h].reshape(B, C, h, n, K)
        b = rt[:, :, y : y + h].unfold(-1, U, K)  # B x C x h x n x U: the window of tile n
        prod = torch.einsum("bchnt,bchnu->bhntu", a, b)  # [.., t, u] = L[nK + t] . R[nK + lo + u]
        band = F.pad(prod.reshape(B, h, n, K * U), (0, K)).reshape(B, h, n, K, U + 1)[..., :K]  # [t, j] = prod[t, t + j]
        blocks.append(band.reshape(B, h, n * K, K)[:, :, :W].permute(0, 3, 1, 2))
    return blocks[0] if len(blocks) == 1 else torch.cat(blocks, dim=2)

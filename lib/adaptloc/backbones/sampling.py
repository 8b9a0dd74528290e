"""Bicubic sampling of a dense map at sparse points, with a backward made for training.

The forward is `F.grid_sample(mode="bicubic", align_corners=False)` itself, so what
training samples equals what extraction samples, bit for bit. Only the backward is
rewritten, for the CPU, where torch's grid-sampler backward took 13 ms for 4,096 points
on a 64×60×80 map: here it is one sparse product with the transposed tap matrix (~3 ms,
building it included). The taps' weights are torch's cubic convolution (A = −0.75) with
zero padding, so the gradient equals torch's up to float rounding (tests/test_sampling.py).
"""
from __future__ import annotations

import warnings

import torch
import torch.nn.functional as F

_A = -0.75  # torch's bicubic (Keys' cubic convolution)


def _cubic_weights(t: torch.Tensor) -> torch.Tensor:
    """The 4 weights of taps at offsets −1, 0, 1, 2 for fractional positions t (N) → N×4."""
    def near(x):  # |x| <= 1
        return ((_A + 2) * x - (_A + 3)) * x * x + 1

    def far(x):  # 1 < |x| < 2
        return ((_A * x - 5 * _A) * x + 8 * _A) * x - 4 * _A

    return torch.stack([far(t + 1), near(t), near(1 - t), far(2 - t)], -1)


def bicubic_taps(grid: torch.Tensor, h: int, w: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The 16 map cells each point reads and their weights: (index N×16 into the row-major
    h·w cells, h·w for a tap outside the map; weight N×16, 0 outside). grid N×2 in
    grid_sample's normalised coordinates (align_corners=False)."""
    ix = ((grid[:, 0] + 1) * w - 1) / 2
    iy = ((grid[:, 1] + 1) * h - 1) / 2
    x0, y0 = torch.floor(ix), torch.floor(iy)
    wx, wy = _cubic_weights(ix - x0), _cubic_weights(iy - y0)
    offsets = torch.arange(-1, 3, device=grid.device)
    xs = x0.long()[:, None] + offsets  # N×4
    ys = y0.long()[:, None] + offsets
    inside = ((ys >= 0) & (ys < h))[:, :, None] & ((xs >= 0) & (xs < w))[:, None, :]  # N×4(y)×4(x)
    index = torch.where(inside, ys[:, :, None] * w + xs[:, None, :], h * w)
    weight = wy[:, :, None] * wx[:, None, :] * inside
    return index.reshape(-1, 16), weight.reshape(-1, 16)


class _BicubicSample(torch.autograd.Function):
    @staticmethod
    def forward(ctx, dense, grid):
        ctx.save_for_backward(grid)
        ctx.map_shape = dense.shape
        return F.grid_sample(dense, grid, mode="bicubic", align_corners=False)

    @staticmethod
    def backward(ctx, grad_out):
        (grid,) = ctx.saved_tensors
        _, c, h, w = ctx.map_shape
        index, weight = bicubic_taps(grid.reshape(-1, 2), h, w)
        # ∂L/∂map = Wᵀ g with W the N × (h·w + 1) tap matrix (the last column: outside the
        # map), built directly as Wᵀ in CSR form: the taps sorted by cell.
        cells = index.reshape(-1)
        order = torch.argsort(cells)
        rows = torch.zeros(h * w + 2, dtype=torch.long, device=cells.device)
        torch.cumsum(torch.bincount(cells, minlength=h * w + 1), 0, out=rows[1:])
        g = grad_out[0].reshape(c, -1).T.contiguous()  # N×C
        with warnings.catch_warnings():  # torch's "sparse CSR is in beta" (this product: tests/test_sampling.py)
            warnings.simplefilter("ignore", UserWarning)
            taps_t = torch.sparse_csr_tensor(rows, order // 16, weight.reshape(-1)[order].to(g.dtype), (h * w + 1, len(g)))
        return (taps_t @ g)[:-1].T.reshape(1, c, h, w), None


def bicubic_sample(dense: torch.Tensor, grid: torch.Tensor) -> torch.Tensor:
    """`F.grid_sample(dense, grid, mode="bicubic", align_corners=False)` for a map of batch
    one (1×C×h×w) at points grid 1×N×1×2, with the fast backward for `dense` on the CPU.
    On CUDA (whose own backward is parallel), for a grid that needs a gradient or a larger
    batch, it is torch's own backward."""
    fast = (dense.device.type == "cpu" and dense.requires_grad and not grid.requires_grad
            and dense.shape[0] == grid.shape[0] == 1 and grid.shape[2] == 1)
    return _BicubicSample.apply(dense, grid) if fast else F.grid_sample(dense, grid, mode="bicubic", align_corners=False)

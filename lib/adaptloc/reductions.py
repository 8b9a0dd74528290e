"""Row-wise maxima of similarity matrices, the inner loop of every nearest-neighbour
search here (matching, hardest negatives)."""
from __future__ import annotations

import math

import torch

# Columns per block: the block maxima are a vectorised reduction (amax), and the argmax
# that remains runs over a block and over the block maxima only.
_BLOCK = 64


def row_max(sim: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The maximum of each row of `sim` (N×M) and its column: torch.max(sim, dim=1),
    bitwise (the first column where a row's maximum occurs, as torch.max), in a fifth of
    its time on CPU, where torch's argmax has no vectorised kernel (measured at 1024×4096,
    2 cores: 5.0 ms against 1.0 ms; amax alone takes 0.3 ms).

    The first block whose maximum is the row's maximum holds its first occurrence; the
    argmax is then taken within that block. Rows of -inf give column 0, as torch.max."""
    n, m = sim.shape
    if m < 2 * _BLOCK or n == 0:
        return torch.max(sim, dim=1)
    values, block = torch.max(_block_maxima(sim), dim=1)
    # Past the last column the block repeats it, after its own place.
    cols = _block_columns(block[:, None]).clamp_(max=m - 1)
    inner = torch.argmax(torch.gather(sim, 1, cols), dim=1)
    return values, torch.gather(cols, 1, inner[:, None])[:, 0]


def _block_maxima(sim: torch.Tensor) -> torch.Tensor:
    """N×⌈M/_BLOCK⌉: the maximum of each row within each block of columns."""
    full = sim.shape[1] - sim.shape[1] % _BLOCK
    maxima = torch.amax(sim[:, :full].unflatten(1, (-1, _BLOCK)), dim=2)
    if full < sim.shape[1]:  # the last, partial block
        maxima = torch.cat([maxima, torch.amax(sim[:, full:], dim=1, keepdim=True)], dim=1)
    return maxima


def _block_columns(blocks: torch.Tensor) -> torch.Tensor:
    """N×(B·_BLOCK): the columns of each row's B blocks `blocks` (N×B), block after block."""
    return (blocks[:, :, None] * _BLOCK + torch.arange(_BLOCK, device=blocks.device)).flatten(1)


def row_top2(sim: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The two largest values of each row of `sim` (N×M) and their columns, as
    torch.topk(sim, 2, dim=1) gives them: the values bitwise; the column of the largest
    wherever it is unique (a tie for it leaves the columns in an unspecified order, in
    torch.topk too). In about two fifths of topk's time on CPU (1024×8192: 24 → 9 ms).

    Both lie in the two blocks of the largest block maxima: the second largest value is in
    the block of the largest or is its own block's maximum."""
    n, m = sim.shape
    if m < 2 * _BLOCK or n == 0:
        return torch.topk(sim, 2, dim=1)
    blocks = torch.topk(_block_maxima(sim), 2, dim=1).indices
    cols = _block_columns(blocks)
    values = torch.gather(sim, 1, cols.clamp(max=m - 1)).masked_fill_(cols >= m, -math.inf)
    top, inner = torch.topk(values, 2, dim=1)
    return top, torch.gather(cols, 1, inner)

"""The four adaptation losses of Baik et al. (BMVC 2020) as pure tensor functions.

Source-side inputs are the fixed reference descriptors (and their scores / positions);
target-side inputs come from the network being adapted and carry the gradient. Nothing
here detaches the source side: a caller that lets it require grad gets its gradient too.
All functions work on any device and float dtype; positions are pixels (x, y).
"""
from __future__ import annotations

import math
from typing import Callable

import torch

from .reductions import row_max

LOSSES = ("corres", "vw_coral", "cd_sos", "softmatch")

# Largest similarity block (rows × candidates) the hardest-negative search holds at once.
_CHUNK_ELEMENTS = 1 << 24


def _zero(*tensors: torch.Tensor) -> torch.Tensor:
    """A scalar 0 that is part of the graph of `tensors` (so backward() still works)."""
    return sum((t.sum() * 0 for t in tensors), torch.zeros((), device=tensors[0].device, dtype=tensors[0].dtype))


def _safe_sqrt(x: torch.Tensor) -> torch.Tensor:
    """sqrt with the exact value everywhere and gradient 0 (not inf/NaN) at x <= 0."""
    positive = x > 0
    return torch.where(positive, torch.sqrt(torch.where(positive, x, torch.ones_like(x))), torch.zeros_like(x))


def _fill_grid_window(sim, query_pos, cand_pos, grid, safe_radius):
    """In place: sim[i, r·w + c] = −inf for every grid cell (r, c) inside safe_radius of query i.

    Along each axis the cells inside the radius are a contiguous run (the grid's
    coordinates increase), so the inside set is a row run × a column run: only those cells
    are written, not an N×M mask. Same cells as the per-axis comparison, so the same result.
    """
    w = grid[1]
    near_x = (query_pos[:, None, 0] - cand_pos[None, :w, 0]).abs() <= safe_radius  # N×w
    near_y = (query_pos[:, None, 1] - cand_pos[None, ::w, 1]).abs() <= safe_radius  # N×h
    nx, ny = near_x.sum(1), near_y.sum(1)
    kx, ky = int(nx.max()), int(ny.max())
    if kx == 0 or ky == 0:
        return
    x0, y0 = near_x.int().argmax(1), near_y.int().argmax(1)  # first cell of each run
    # Runs shorter than the longest repeat their last cell (writing −inf twice is harmless).
    cols = x0[:, None] + torch.minimum(torch.arange(kx, device=sim.device)[None], (nx - 1).clamp_min(0)[:, None])
    rows = y0[:, None] + torch.minimum(torch.arange(ky, device=sim.device)[None], (ny - 1).clamp_min(0)[:, None])
    cells = (rows[:, :, None] * w + cols[:, None, :]).reshape(len(sim), kx * ky)
    empty = ((nx == 0) | (ny == 0))[:, None]  # nothing inside: write the values back unchanged
    inf = torch.full(cells.shape, -math.inf, dtype=sim.dtype, device=sim.device)
    sim.scatter_(1, cells, torch.where(empty, sim.gather(1, cells), inf))


def _fill_band_window(sim, query_pos, cand_pos, order, xs, safe_radius):
    """In place: sim[i, j] = −inf for every candidate j inside safe_radius of query i, for
    scattered candidates (a keypoint list). With the candidates sorted by x (`order`, their
    sorted x `xs`), those within the radius along x are one run of the sorted list: only
    that run is tested, with the same per-pair comparison as a full N×M mask, so the same
    cells are written. The run is found with 1 px to spare, so that rounding at its ends
    can only add candidates, which the exact test then leaves out."""
    lo = torch.searchsorted(xs, query_pos[:, 0] - (safe_radius + 1))
    n_run = torch.searchsorted(xs, query_pos[:, 0] + (safe_radius + 1), right=True) - lo
    k = int(n_run.max())
    if k == 0:
        return
    # Runs shorter than the longest repeat their last slot: the same column, the same test,
    # the same value written twice. An empty run writes its slot's value back unchanged.
    slot = lo[:, None] + torch.minimum(torch.arange(k, device=sim.device)[None], (n_run - 1).clamp_min(0)[:, None])
    cols = order[slot.clamp_max(len(order) - 1)]
    pos = cand_pos[cols]  # N×k×2
    inside = (n_run > 0)[:, None] & (torch.maximum((query_pos[:, None, 0] - pos[..., 0]).abs(),
                                                   (query_pos[:, None, 1] - pos[..., 1]).abs()) <= safe_radius)
    sim.scatter_(1, cols, torch.where(inside, torch.full_like(sim[:, :1], -math.inf), sim.gather(1, cols)))


@torch.no_grad()
def _hardest_negatives(query, query_pos, cand, cand_pos, safe_radius, grid=None):
    """Index of the most similar candidate outside `safe_radius` of each query's position.

    query N×D at query_pos N×2, cand M×D at cand_pos M×2. "Outside" is D2-Net's
    max(|dx|, |dy|) > safe_radius. grid=(h, w) says cand_pos is a row-major h×w grid
    (cand_pos[i·w + j] = (x_j, y_i), a dense map's cells): the inside set is then a
    rectangle of cells, written directly; otherwise only each query's band of candidates
    along x is tested. Both give a full N×M mask's result in a fraction of its time.
    Returns (idx N long, valid N bool); valid is False where every candidate is inside
    the radius. No gradient: the caller gathers cand.index_select(0, idx).
    """
    n, m = len(query), len(cand)
    idx = torch.zeros(n, dtype=torch.long, device=query.device)
    valid = torch.zeros(n, dtype=torch.bool, device=query.device)
    if n == 0 or m == 0:
        return idx, valid
    query, cand = query.detach(), cand.detach()
    query_pos, cand_pos = query_pos.detach().to(query.dtype), cand_pos.detach().to(query.dtype)
    rows = max(1, _CHUNK_ELEMENTS // m)
    if grid is None:  # sorted once for every chunk of queries
        order = torch.argsort(cand_pos[:, 0])
        xs = cand_pos[order, 0].contiguous()
    for start in range(0, n, rows):
        sl = slice(start, start + rows)
        sim = query[sl] @ cand.T
        if grid is None:
            _fill_band_window(sim, query_pos[sl], cand_pos, order, xs, safe_radius)
        else:
            _fill_grid_window(sim, query_pos[sl], cand_pos, grid, safe_radius)
        best, idx[sl] = row_max(sim)
        valid[sl] = best > -math.inf
    return idx, valid


def corres_loss(
    src_desc: torch.Tensor,
    tgt_desc: torch.Tensor,
    src_scores: torch.Tensor,
    tgt_scores: torch.Tensor,
    tgt_pos: torch.Tensor,
    neg_tgt_desc: torch.Tensor,
    neg_tgt_pos: torch.Tensor,
    safe_radius: float,
    margin: float = 1.0,
    negatives: str = "target",
    src_pos: torch.Tensor | None = None,
    neg_src_desc: torch.Tensor | None = None,
    neg_src_pos: torch.Tensor | None = None,
    neg_tgt_grid: tuple[int, int] | None = None,
    neg_tgt_gather: Callable[[torch.Tensor], torch.Tensor] | None = None,
) -> torch.Tensor:
    """D2-Net's detection-score-weighted triplet margin ranking loss (scalar).

        p_i = ‖x^S_i − x^T_{i+}‖²,   n_i = min_{j outside r} ‖x^S_i − x^T_j‖²
        L = Σ_i w_i max(0, m + p_i − n_i) / Σ_i w_i,   w_i = s^S_i s^T_{i+}

    with squared distances of unit vectors written ‖a − b‖² = 2 − 2 aᵀb, as D2-Net does.
    (The paper prints the hinge flipped; this is D2-Net's, which the paper says it uses.)

    Shapes: src_desc, tgt_desc N×D (L2-normalised; tgt_desc sampled at the true positions
    tgt_pos N×2 in the target image), src_scores, tgt_scores N, neg_tgt_desc M×D at
    neg_tgt_pos M×2 (candidate negatives in the target image, e.g. the dense map at its
    cell centres). A candidate with max(|dx|, |dy|) <= safe_radius (pixels) of the positive
    is not a negative. neg_tgt_grid=(h, w) when neg_tgt_pos is a row-major h×w grid of
    cells (faster, same result). neg_tgt_gather(idx) gives the descriptors of candidates
    idx with gradient, for candidates computed without it (default: neg_tgt_desc's rows).

    negatives="target": n_i as above (the paper). negatives="both": D2-Net's min(n1, n2),
    also taking the min over source candidates neg_src_desc K×D at neg_src_pos K×2 outside
    safe_radius of src_pos N×2, measured to the TARGET descriptor x^T_{i+}.

    The hardest negative is searched without gradient and its descriptor gathered, so
    n_i carries the gradient of the chosen pair only (the same gradient as a differentiable
    min, without an N×M graph). A correspondence with no candidate outside the radius (on
    either side for "both") has no negative: it is left out of both sums. If none is left,
    the loss is a zero that still backpropagates.
    """
    if negatives not in ("target", "both"):
        raise ValueError(f"negatives must be 'target' or 'both', got {negatives!r}")
    if negatives == "both" and (src_pos is None or neg_src_desc is None or neg_src_pos is None):
        raise ValueError("negatives='both' needs src_pos, neg_src_desc and neg_src_pos")
    if src_desc.shape != tgt_desc.shape:
        raise ValueError(f"src_desc {tuple(src_desc.shape)} and tgt_desc {tuple(tgt_desc.shape)} differ")

    positive = 2 - 2 * (src_desc * tgt_desc).sum(-1)
    idx, valid = _hardest_negatives(src_desc, tgt_pos, neg_tgt_desc, neg_tgt_pos, safe_radius, neg_tgt_grid)
    # index_select, not neg_tgt_desc[idx]: the backward of advanced indexing accumulates
    # repeated indices in a thread-dependent order (training would not be reproducible).
    gather = neg_tgt_gather or (lambda i: neg_tgt_desc.index_select(0, i))
    negative = 2 - 2 * (src_desc * gather(idx)).sum(-1) if len(neg_tgt_desc) else positive.new_full(positive.shape, math.inf)
    negative = torch.where(valid, negative, torch.full_like(negative, math.inf))
    if negatives == "both":
        idx_s, valid_s = _hardest_negatives(tgt_desc, src_pos, neg_src_desc, neg_src_pos, safe_radius)
        if len(neg_src_desc):
            negative_s = 2 - 2 * (tgt_desc * neg_src_desc.index_select(0, idx_s)).sum(-1)
            negative = torch.minimum(negative, torch.where(valid_s, negative_s, torch.full_like(negative_s, math.inf)))
        valid = valid | valid_s

    weights = src_scores * tgt_scores
    # relu(m + p − inf) is 0 with gradient 0; the where() keeps excluded terms out anyway.
    hinge = torch.where(valid, torch.relu(margin + positive - negative), torch.zeros_like(positive))
    weights = torch.where(valid, weights, torch.zeros_like(weights))
    if not bool(valid.any()):
        return _zero(tgt_desc, neg_tgt_desc, tgt_scores)
    return (weights * hinge).sum() / weights.sum().clamp_min(torch.finfo(weights.dtype).tiny)


def _word_blocks(words, min_samples: int, *tensors: torch.Tensor):
    """The rows of each tensor grouped by visual word, for the words with >= min_samples
    rows (ascending word id, rows in input order): (one list of blocks per tensor, words
    skipped). One gather and one split per tensor: the backward is one concatenation, not
    a scatter per word."""
    words = torch.as_tensor(words, device=tensors[0].device).reshape(-1)
    present, inverse, counts = torch.unique(words, return_inverse=True, return_counts=True)
    order = torch.argsort(inverse, stable=True)
    sizes = counts.tolist()
    used = [k for k, c in enumerate(sizes) if c >= min_samples]
    blocks = [[chunks[k] for k in used] for chunks in (torch.split(t.index_select(0, order), sizes) for t in tensors)]
    return blocks, len(present) - len(used)


def _check_word_inputs(src_desc, tgt_desc, words, min_samples, least):
    if src_desc.shape != tgt_desc.shape or src_desc.dim() != 2:
        raise ValueError(f"src_desc {tuple(src_desc.shape)} and tgt_desc {tuple(tgt_desc.shape)} must be the same N×D")
    if len(words) != len(src_desc):
        raise ValueError(f"{len(words)} words for {len(src_desc)} correspondences")
    if min_samples < least:
        raise ValueError(f"min_samples must be at least {least}, got {min_samples}")


def vw_coral_loss(
    src_desc: torch.Tensor, tgt_desc: torch.Tensor, words: torch.Tensor, min_samples: int = 8
) -> tuple[torch.Tensor, int, int]:
    """CORAL per visual word: (loss, words used, words skipped).

        L = (1/K) Σ_k 1/(4 d²) ‖C^S_k − C^T_k‖²_F

    src_desc, tgt_desc N×D (the two ends of N correspondences), words N (the visual word
    of each correspondence, assigned through its source descriptor). C^S_k, C^T_k are the
    unbiased (n − 1) D×D covariances of the source / target descriptors of word k, as in
    Deep CORAL; d = D. Only words with >= min_samples correspondences count (K of them);
    the others present are skipped and counted. Zero (in the graph) if K = 0.
    """
    _check_word_inputs(src_desc, tgt_desc, words, min_samples, least=2)
    (src, tgt), skipped = _word_blocks(words, min_samples, src_desc, tgt_desc)
    if not src:
        return _zero(tgt_desc), 0, skipped
    d = src_desc.shape[1]

    def cov(x):
        x = x - x.mean(0, keepdim=True)
        return x.T @ x / (len(x) - 1)

    terms = [((cov(s) - cov(t)) ** 2).sum() for s, t in zip(src, tgt)]
    return torch.stack(terms).mean() / (4 * d * d), len(src), skipped


def _pairwise_distances(x: torch.Tensor, eps: float = 1e-12) -> torch.Tensor:
    """N×N Euclidean distances. Centred first (distances are translation invariant, and it
    reduces the cancellation in ‖a‖² + ‖b‖² − 2aᵀb); the clamp at eps keeps the gradient
    finite at coincident points (it is 0 there) and is the same in both domains, so
    identical inputs still give identical distances."""
    x = x - x.mean(0, keepdim=True)
    sq = (x * x).sum(-1)
    d2 = sq[:, None] + sq[None, :] - 2 * x @ x.T
    return torch.sqrt(d2.clamp_min(eps))


def cd_sos_loss(
    src_desc: torch.Tensor, tgt_desc: torch.Tensor, words: torch.Tensor, min_samples: int = 8
) -> tuple[torch.Tensor, int, int]:
    """Cross-domain second-order similarity per visual word: (loss, words used, skipped).

        L = (1/K) Σ_k (1/N_k) sqrt(Σ_{i≠j} (‖x^S_i − x^S_j‖ − ‖x^T_i − x^T_j‖)²)

    over the N_k correspondences of word k (ordered pairs i ≠ j, so each pair counts
    twice), words with >= min_samples correspondences only (K of them), as vw_coral_loss.
    The outer sqrt is exact with gradient 0 where its argument is 0 (identical domains),
    and pairwise distances are clamped at sqrt(1e-12): gradients stay finite and the value
    at identical domains is exactly 0.
    """
    _check_word_inputs(src_desc, tgt_desc, words, min_samples, least=2)
    (src, tgt), skipped = _word_blocks(words, min_samples, src_desc, tgt_desc)
    if not src:
        return _zero(tgt_desc), 0, skipped
    terms = []
    for s, t in zip(src, tgt):
        off_diagonal = 1 - torch.eye(len(s), dtype=s.dtype, device=s.device)  # i ≠ j: exact zeros, no gradient
        diff = (_pairwise_distances(s) - _pairwise_distances(t)) * off_diagonal
        terms.append(_safe_sqrt((diff ** 2).sum()) / len(s))
    return torch.stack(terms).mean(), len(src), skipped


def softmatch_loss(
    src_desc: torch.Tensor,
    tgt_kp_desc: torch.Tensor,
    tgt_kp_pos: torch.Tensor,
    true_pos: torch.Tensor,
    image_size,
    temperature: float = 0.02,
) -> torch.Tensor:
    """Soft-argmax match of each source descriptor among the detected target features.

        p̂_i = Σ_j softmax_j(x^S_iᵀ x^T_j / T) p_j,   L = (1/n) Σ_i ‖p̂_i − p^T_{i+}‖₂ / l

    src_desc n×D, tgt_kp_desc M×D at tgt_kp_pos M×2 (the detected target keypoints,
    pixels), true_pos n×2 (reprojected true points p^T_{i+}), image_size (w, h) of the
    target image, l = sqrt(w² + h²). Differentiable w.r.t. tgt_kp_desc (and tgt_kp_pos).
    With no source descriptor or no detected keypoint the loss is a zero in the graph.
    """
    if temperature <= 0:
        raise ValueError(f"temperature must be positive, got {temperature}")
    if len(src_desc) == 0 or len(tgt_kp_desc) == 0:
        return _zero(tgt_kp_desc)
    w, h = (float(v) for v in image_size)
    # 1/T scales the n source descriptors, not the n×m similarities (one pass less each way).
    prob = torch.softmax((src_desc / temperature) @ tgt_kp_desc.T, dim=1)
    soft = prob @ tgt_kp_pos.to(prob.dtype)
    err = _safe_sqrt(((soft - true_pos.to(prob.dtype)) ** 2).sum(-1))
    return err.mean() / math.hypot(w, h)


def auto_weight(mean: float, std: float) -> float:
    """λ = 1 / (4 (μ + 3σ)) from a loss's mean and standard deviation over the training set
    under the starting model (docs/design.md, "Losses"): brings the loss's typical upper range
    to about 1/4."""
    scale = float(mean) + 3 * float(std)
    if not math.isfinite(scale) or scale <= 0:
        raise ValueError(f"auto weight needs mean + 3 std > 0 and finite, got mean={mean}, std={std}")
    return 1.0 / (4 * scale)

import math

import pytest
import torch
import torch.nn.functional as F

from adaptloc import losses
from adaptloc.losses import LOSSES, auto_weight, cd_sos_loss, corres_loss, softmatch_loss, vw_coral_loss


def t(x, grad=False):
    return torch.tensor(x, dtype=torch.float32, requires_grad=grad)


def unit(n, d, seed):
    return F.normalize(torch.randn(n, d, generator=torch.Generator().manual_seed(seed)), dim=1)


# ---------------------------------------------------------------- corres

def small_corres(grad=False):
    """Two correspondences in 2-D, three target candidates, safe radius 10 px.

    i=0: x^S=(1,0), x^T+=(0.6,0.8) at (0,0): p0 = 2 − 2·0.6 = 0.8.
         candidates a=(0.8,0.6) at (50,0): 2 − 1.6 = 0.4; b=(0,1) at (0,50): 2;
         c=(1,0) at (3,−4), inside the radius (max-norm 4 <= 10), would give 0.
         n0 = 0.4, hinge 1 + 0.8 − 0.4 = 1.4.
    i=1: x^S=(0,1), x^T+=(0,1) at (100,0): p1 = 0; a: 2 − 1.2 = 0.8, b: 0, c: 2 (all
         outside), n1 = 0, hinge 1.
    w = (1·0.5, 2·1) = (0.5, 2): L = (0.5·1.4 + 2·1) / 2.5 = 1.08.
    """
    return dict(
        src_desc=t([[1.0, 0.0], [0.0, 1.0]]),
        tgt_desc=t([[0.6, 0.8], [0.0, 1.0]], grad),
        src_scores=t([1.0, 2.0]),
        tgt_scores=t([0.5, 1.0]),
        tgt_pos=t([[0.0, 0.0], [100.0, 0.0]]),
        neg_tgt_desc=t([[0.8, 0.6], [0.0, 1.0], [1.0, 0.0]], grad),
        neg_tgt_pos=t([[50.0, 0.0], [0.0, 50.0], [3.0, -4.0]]),
        safe_radius=10.0,
    )


def random_corres(n=40, m=300, k=250, d=8, seed=0, grad=True):
    g = torch.Generator().manual_seed(seed)
    src = unit(n, d, seed)
    tgt = F.normalize(src + 0.7 * torch.randn(n, d, generator=g), dim=1)
    return dict(
        src_desc=src,
        tgt_desc=tgt.requires_grad_(grad),
        src_scores=torch.rand(n, generator=g) + 0.1,
        tgt_scores=(torch.rand(n, generator=g) + 0.1).requires_grad_(grad),
        tgt_pos=torch.rand(n, 2, generator=g) * 200,
        neg_tgt_desc=unit(m, d, seed + 1).requires_grad_(grad),
        neg_tgt_pos=torch.rand(m, 2, generator=g) * 200,
        safe_radius=20.0,
        src_pos=torch.rand(n, 2, generator=g) * 200,
        neg_src_desc=unit(k, d, seed + 2),
        neg_src_pos=torch.rand(k, 2, generator=g) * 200,
    )


def brute_force_corres(src_desc, tgt_desc, src_scores, tgt_scores, tgt_pos, neg_tgt_desc, neg_tgt_pos,
                       safe_radius, margin=1.0, negatives="target", src_pos=None, neg_src_desc=None, neg_src_pos=None):
    """D2-Net's loss written directly: differentiable min over the whole masked matrix."""
    def hardest(q, q_pos, c, c_pos):
        dist = 2 - 2 * q @ c.T
        inside = (q_pos[:, None] - c_pos[None]).abs().max(-1).values <= safe_radius
        return torch.where(inside, torch.full_like(dist, math.inf), dist).min(1).values

    pos = 2 - 2 * (src_desc * tgt_desc).sum(1)
    neg = hardest(src_desc, tgt_pos, neg_tgt_desc, neg_tgt_pos)
    if negatives == "both":
        neg = torch.minimum(neg, hardest(tgt_desc, src_pos, neg_src_desc, neg_src_pos))
    w = src_scores * tgt_scores
    return (w * F.relu(margin + pos - neg)).sum() / w.sum()


def test_corres_hand_computed():
    assert corres_loss(**small_corres()).item() == pytest.approx(1.08, abs=1e-6)


def test_corres_safe_radius_excludes_the_hardest_negative():
    # With radius 0 candidate c (at max-norm 4) becomes i=0's negative: n0 = 0, hinge 1.8,
    # L = (0.5·1.8 + 2·1) / 2.5 = 1.16.
    case = small_corres()
    assert corres_loss(**{**case, "safe_radius": 0.0}).item() == pytest.approx(1.16, abs=1e-6)
    # Max-norm, not Euclidean: c at (3, −4) is 5 px away but max(|dx|, |dy|) = 4, so a radius
    # of 4.5 (or exactly 4: "outside" is > radius, as D2-Net) still excludes it.
    assert corres_loss(**{**case, "safe_radius": 4.5}).item() == pytest.approx(1.08, abs=1e-6)
    assert corres_loss(**{**case, "safe_radius": 4.0}).item() == pytest.approx(1.08, abs=1e-6)
    assert corres_loss(**{**case, "safe_radius": 3.9}).item() == pytest.approx(1.16, abs=1e-6)


def test_corres_independent_of_candidates_inside_safe_radius():
    # All positives in [0, 10]², radius 20: a candidate in [−10, 20]² is inside every
    # positive's radius. Turning those into perfect negatives (copies of x^S) or adding more
    # of them changes nothing.
    case = random_corres(grad=False)
    g = torch.Generator().manual_seed(5)
    case["tgt_pos"] = torch.rand(len(case["tgt_pos"]), 2, generator=g) * 10
    ref = corres_loss(**case)
    inside = ((case["neg_tgt_pos"] >= -10) & (case["neg_tgt_pos"] <= 20)).all(1)
    assert inside.sum() >= 1
    desc = case["neg_tgt_desc"].clone()
    desc[inside] = case["src_desc"][: int(inside.sum())]
    extra_pos = torch.rand(10, 2, generator=g) * 30 - 10
    altered = {**case, "neg_tgt_desc": torch.cat([desc, case["src_desc"][:10]]),
               "neg_tgt_pos": torch.cat([case["neg_tgt_pos"], extra_pos])}
    assert corres_loss(**altered).item() == pytest.approx(ref.item(), abs=1e-6)


def test_corres_zero_when_hinge_inactive():
    src = t([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    # p = 0, every candidate orthogonal: n = 2, 1 + 0 − 2 < 0.
    loss = corres_loss(src, src.clone().requires_grad_(), t([1.0, 1.0]), t([1.0, 1.0]), t([[0.0, 0.0], [50.0, 50.0]]),
                       t([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]]), t([[100.0, 0.0], [0.0, 100.0]]), 5.0)
    assert loss.item() == 0.0


def test_corres_gradient_pulls_positive_toward_source():
    case = small_corres(grad=True)
    corres_loss(**case).backward()
    g = case["tgt_desc"].grad
    # dL/dx^T_{i+} = −2 w_i/Σw x^S_i: the descent direction is x^S_i itself.
    w = torch.tensor([0.5, 2.0]) / 2.5
    assert torch.allclose(-g, 2 * w[:, None] * case["src_desc"], atol=1e-6)
    step = case["tgt_desc"] - 0.05 * g
    assert corres_loss(**{**small_corres(), "tgt_desc": step.detach()}) < corres_loss(**small_corres())


def test_corres_both_negatives_only_lower_n():
    case = random_corres(grad=False)
    target_only = corres_loss(**case).item()
    both = corres_loss(**case, negatives="both").item()
    assert both >= target_only - 1e-7
    assert both > target_only  # random source candidates do find harder negatives here


def test_corres_matches_brute_force_value_and_gradient(monkeypatch):
    for negatives in ("target", "both"):
        a, b = random_corres(seed=3), random_corres(seed=3)
        ref = brute_force_corres(**a, negatives=negatives)
        ref.backward()
        monkeypatch.setattr(losses, "_CHUNK_ELEMENTS", 1000)  # several chunks of the N×M search
        ours = corres_loss(**b, negatives=negatives)
        ours.backward()
        monkeypatch.undo()
        assert ours.item() == pytest.approx(ref.item(), rel=1e-5)
        for key in ("tgt_desc", "tgt_scores", "neg_tgt_desc"):
            assert torch.allclose(a[key].grad, b[key].grad, atol=1e-6), (negatives, key)


def test_corres_grid_candidates_same_as_positions(monkeypatch):
    # A dense map's cells as a row-major 15×20 grid (uneven spacing, cells on the radius
    # edge): the axis-mask path gives the generic path's negatives.
    case = random_corres(m=300, seed=4, grad=False)
    ys, xs = torch.meshgrid(torch.linspace(3, 197, 15), torch.linspace(0, 200, 20) ** 1.1 / 2, indexing="ij")
    case["neg_tgt_pos"] = torch.stack([xs, ys], -1).reshape(-1, 2)
    case["tgt_pos"][:5] = case["neg_tgt_pos"][:5] + torch.tensor([20.0, 0.0])  # exactly safe_radius away
    # Far off the grid along x, along y, along both: no cell inside on that axis.
    case["tgt_pos"][5:8] = torch.tensor([[-2000.0, 100.0], [100.0, 3000.0], [-2000.0, -2000.0]])
    case["src_desc"][5:8] = case["neg_tgt_desc"][0]  # their hardest negative is cell 0: it must not be masked
    for radius in (20.0, 1000.0):  # 1000: every cell inside for the on-grid queries
        idx, valid = losses._hardest_negatives(case["src_desc"], case["tgt_pos"], case["neg_tgt_desc"], case["neg_tgt_pos"], radius)
        monkeypatch.setattr(losses, "_CHUNK_ELEMENTS", 1000)
        idx_g, valid_g = losses._hardest_negatives(case["src_desc"], case["tgt_pos"], case["neg_tgt_desc"], case["neg_tgt_pos"], radius, grid=(15, 20))
        monkeypatch.undo()
        assert torch.equal(idx, idx_g) and torch.equal(valid, valid_g)
    assert valid_g[5:8].all() and not valid_g[8:].any()  # radius 1000: only the off-grid queries have negatives
    assert corres_loss(**case, neg_tgt_grid=(15, 20)).item() == corres_loss(**case).item()


def test_scattered_candidates_window_equals_the_full_mask(monkeypatch):
    # Keypoint lists (no grid): the x-band search must mask exactly the cells a full N×M
    # mask does, so the chosen negatives are the same, bit for bit. Cases: candidates
    # exactly on the radius, repeated x values, runs that reach either end of the sorted
    # list, queries with no candidate near, and a radius that holds everything.
    g = torch.Generator().manual_seed(5)
    n, m = 200, 700
    query, cand = unit(n, 16, 11), unit(m, 16, 12)
    cand_pos = torch.rand(m, 2, generator=g) * 300
    cand_pos[:50, 0] = cand_pos[50:100, 0]  # repeated x
    query_pos = torch.rand(n, 2, generator=g) * 300
    query_pos[:10] = cand_pos[:10] + torch.tensor([25.0, 0.0])  # on the edge along x
    query_pos[10:20] = cand_pos[10:20] + torch.tensor([3.0, -25.0])  # on the edge along y
    query_pos[20:23] = torch.tensor([[-1e4, 50.0], [1e4, 50.0], [150.0, 1e4]])  # nothing near
    query_pos[23:26] = torch.tensor([[0.0, 0.0], [300.0, 300.0], [300.0, 0.0]])  # runs at the list's ends

    def full_mask(radius):
        sim = query @ cand.T
        inside = torch.maximum((query_pos[:, None, 0] - cand_pos[None, :, 0]).abs(),
                               (query_pos[:, None, 1] - cand_pos[None, :, 1]).abs()) <= radius
        best, idx = sim.masked_fill(inside, -math.inf).max(dim=1)
        return idx, best > -math.inf

    for radius in (25.0, 1e5):
        idx, valid = full_mask(radius)
        for chunk in (1 << 24, 3000):  # one block, and several
            monkeypatch.setattr(losses, "_CHUNK_ELEMENTS", chunk)
            idx_b, valid_b = losses._hardest_negatives(query, query_pos, cand, cand_pos, radius)
            assert torch.equal(valid, valid_b) and torch.equal(idx[valid], idx_b[valid])
        assert valid.all() if radius == 25.0 else not valid.any()


def test_corres_gradient_is_bitwise_reproducible():
    # The hardest negatives repeat (many rows pick the same cell): gathering them with
    # advanced indexing accumulates its backward in a thread-dependent order.
    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        g = torch.Generator().manual_seed(0)
        n, m = 4096, 4800
        src = F.normalize(torch.randn(n, 64, generator=g), dim=1)
        case = dict(src_desc=src, tgt_desc=F.normalize(src + 0.5 * torch.randn(n, 64, generator=g), dim=1),
                    src_scores=torch.rand(n, generator=g), tgt_scores=torch.rand(n, generator=g),
                    tgt_pos=torch.rand(n, 2, generator=g) * 600, neg_tgt_pos=torch.rand(m, 2, generator=g) * 600, safe_radius=32.0)
        grads = []
        for _ in range(4):
            neg = F.normalize(torch.randn(m, 64, generator=torch.Generator().manual_seed(1)), dim=1).requires_grad_()
            corres_loss(neg_tgt_desc=neg, **case).backward()
            grads.append(neg.grad)
    finally:
        torch.set_num_threads(threads)
    assert grads[0].abs().sum(1).gt(0).sum() > 1000  # most rows get a gradient, many from several
    assert all(torch.equal(grads[0], g) for g in grads[1:])


def test_corres_correspondence_without_negative_is_left_out():
    case = small_corres()
    # Every candidate within 10 px of i=0's positive (max-norm <= 4), far from i=1's.
    near0 = t([[1.0, 1.0], [-2.0, 3.0], [3.0, -4.0]])
    only_i1 = corres_loss(**{**case, "neg_tgt_pos": near0})
    # i=1 alone: all three candidates outside, n1 = 0 → hinge 1, so the loss is 1 (weights cancel).
    assert only_i1.item() == pytest.approx(1.0, abs=1e-6)
    # No correspondence with a negative: a zero that still backpropagates.
    g = small_corres(grad=True)
    empty = corres_loss(**{**g, "safe_radius": 1e6})
    assert empty.item() == 0.0 and empty.requires_grad
    empty.backward()
    assert torch.all(g["tgt_desc"].grad == 0)


def test_corres_argument_errors_and_grad_on_source():
    case = small_corres()
    with pytest.raises(ValueError, match="negatives"):
        corres_loss(**case, negatives="source")
    with pytest.raises(ValueError, match="needs src_pos"):
        corres_loss(**case, negatives="both")
    src = case["src_desc"].clone().requires_grad_()
    corres_loss(**{**case, "src_desc": src}).backward()  # a source side requiring grad does not break
    assert torch.isfinite(src.grad).all()


# ---------------------------------------------------------------- word losses

def test_vw_coral_hand_computed_and_skipped_words():
    # Word 0 (3 samples): source (1,0),(−1,0),(0,0): mean 0, C^S = [[2,0],[0,0]]/(3−1) = diag(1, 0);
    # target (0,1),(0,−1),(0,0): C^T = diag(0, 1). ‖C^S − C^T‖²_F = 2, /(4·2²) = 0.125.
    # Word 5 (3 samples): identical domains → 0. Word 9 (2 samples < 3): skipped.
    src = t([[1, 0], [-1, 0], [0, 0], [1, 2], [3, 1], [0, 0], [5, 5], [6, 6]])
    tgt = t([[0, 1], [0, -1], [0, 0], [1, 2], [3, 1], [0, 0], [0, 0], [9, 9]])
    words = torch.tensor([0, 0, 0, 5, 5, 5, 9, 9])
    loss, used, skipped = vw_coral_loss(src, tgt, words, min_samples=3)
    assert loss.item() == pytest.approx((0.125 + 0) / 2, abs=1e-7)
    assert (used, skipped) == (2, 1)


def random_words(n=120, d=6, seed=0, words=4):
    g = torch.Generator().manual_seed(seed)
    src = unit(n, d, seed)
    tgt = F.normalize(src @ torch.randn(d, d, generator=g) * 0.5 + src, dim=1)
    return src, tgt, torch.randint(0, words, (n,), generator=g)


@pytest.mark.parametrize("fn", [vw_coral_loss, cd_sos_loss])
def test_word_losses_zero_at_identical_domains_with_finite_gradient(fn):
    src, _, words = random_words()
    tgt = src.clone().requires_grad_()
    loss, used, skipped = fn(src, tgt, words)
    assert loss.item() == 0.0 and used == 4 and skipped == 0
    loss.backward()
    assert torch.isfinite(tgt.grad).all()


@pytest.mark.parametrize("fn", [vw_coral_loss, cd_sos_loss])
def test_word_losses_gradient_step_reduces_loss(fn):
    src, tgt, words = random_words(seed=1)
    tgt.requires_grad_()
    loss, _, _ = fn(src, tgt, words)
    loss.backward()
    assert torch.isfinite(tgt.grad).all() and tgt.grad.abs().sum() > 0
    lr = 1e-2 * loss.item() / tgt.grad.pow(2).sum().item()
    assert fn(src, (tgt - lr * tgt.grad).detach(), words)[0] < loss


@pytest.mark.parametrize("fn", [vw_coral_loss, cd_sos_loss])
def test_word_losses_no_word_qualifies(fn):
    src, tgt, words = random_words(n=10, words=5)
    tgt.requires_grad_()
    loss, used, skipped = fn(src, tgt, words, min_samples=8)
    assert loss.item() == 0.0 and loss.grad_fn is not None
    assert used == 0 and skipped == len(torch.unique(words))
    loss.backward()
    with pytest.raises(ValueError, match="min_samples"):
        fn(src, tgt, words, min_samples=1)


def test_word_losses_equal_their_per_word_definition():
    # Value and gradient against the formulas written with torch.cov and torch.cdist,
    # word by word, with skewed word sizes and skipped words (float64: the CORAL
    # gradients are ~1e-12).
    g = torch.Generator().manual_seed(5)
    src = unit(300, 8, 5).double()
    tgt = F.normalize(src + 0.3 * torch.randn(300, 8, generator=g, dtype=torch.float64), dim=1).requires_grad_()
    words = torch.cat([torch.zeros(200, dtype=torch.long), torch.randint(1, 12, (100,), generator=g)])
    words = words[torch.randperm(300, generator=g)]
    coral, sos = [], []
    for k in torch.unique(words):
        s, tt = src[words == k], tgt[words == k]
        if len(s) < 8:
            continue
        cs, ct = torch.cov(s.T), torch.cov(tt.T)
        coral.append(((cs - ct) ** 2).sum() / (4 * 8 * 8))
        diff = torch.cdist(s, s) - torch.cdist(tt, tt)
        sos.append(torch.sqrt((diff ** 2).sum()) / len(s))
    for fn, terms in ((vw_coral_loss, coral), (cd_sos_loss, sos)):
        loss, used, skipped = fn(src, tgt, words)
        expected = torch.stack(terms).mean()
        assert used == len(terms) and skipped > 0 and used + skipped == len(torch.unique(words))
        assert loss.item() == pytest.approx(expected.item(), rel=1e-9)
        grad, = torch.autograd.grad(loss, tgt)
        ref, = torch.autograd.grad(expected, tgt, retain_graph=True)  # the terms share indexing
        assert torch.allclose(grad, ref, rtol=1e-6, atol=1e-9 * ref.abs().max().item())


def test_vw_coral_invariant_to_translation_per_word():
    src, tgt, words = random_words(seed=2)
    ref = vw_coral_loss(src, tgt, words)[0]
    shifts = torch.randn(4, src.shape[1], generator=torch.Generator().manual_seed(9)) * 3
    moved = vw_coral_loss(src, tgt + shifts[words], words)[0]
    assert moved.item() == pytest.approx(ref.item(), rel=1e-4)


def test_cd_sos_hand_computed():
    # Source (0,0),(1,0),(0,1): d01 = 1, d02 = 1, d12 = √2.
    # Target (0,0),(2,0),(0,1): d01 = 2, d02 = 1, d12 = √5.
    # Ordered pairs i≠j: 2·[(1−2)² + 0 + (√2−√5)²] = 2·(1 + 7 − 2√10) = 16 − 4√10; L = sqrt(·)/3.
    src = t([[0, 0], [1, 0], [0, 1], [4, 4]])
    tgt = t([[0, 0], [2, 0], [0, 1], [0, 0]])
    loss, used, skipped = cd_sos_loss(src, tgt, torch.tensor([3, 3, 3, 7]), min_samples=3)
    assert loss.item() == pytest.approx(math.sqrt(16 - 4 * math.sqrt(10)) / 3, rel=1e-5)
    assert (used, skipped) == (1, 1)


def test_cd_sos_invariant_to_common_rotation_of_target():
    src, tgt, words = random_words(seed=3)
    q, _ = torch.linalg.qr(torch.randn(src.shape[1], src.shape[1], generator=torch.Generator().manual_seed(4)))
    ref = cd_sos_loss(src, tgt, words)[0]
    assert cd_sos_loss(src, tgt @ q, words)[0].item() == pytest.approx(ref.item(), rel=1e-4)


def test_cd_sos_finite_gradient_with_duplicate_descriptors():
    src = t([[1, 0], [1, 0], [0, 1], [0.6, 0.8]])
    tgt = t([[0, 1], [0, 1], [1, 0], [0.8, 0.6]], grad=True)  # coincident pair in both domains
    loss, _, _ = cd_sos_loss(src, tgt, torch.zeros(4, dtype=torch.long), min_samples=2)
    loss.backward()
    assert torch.isfinite(tgt.grad).all()


# ---------------------------------------------------------------- softmatch

def test_softmatch_hand_computed():
    # x^S = (1,0); keypoints (1,0) at (0,0) and (0,1) at (10,0); T = 1: logits (1, 0),
    # weights (e, 1)/(e + 1): p̂ = (10/(1 + e), 0). True point (0,0), image 30×40 → l = 50.
    loss = softmatch_loss(t([[1.0, 0.0]]), t([[1.0, 0.0], [0.0, 1.0]]), t([[0.0, 0.0], [10.0, 0.0]]),
                          t([[0.0, 0.0]]), (30, 40), temperature=1.0)
    assert loss.item() == pytest.approx(10 / (1 + math.e) / 50, rel=1e-6)


def test_softmatch_zero_when_true_point_is_the_sharp_match():
    src = unit(5, 4, 0)
    kp = torch.cat([src, unit(20, 4, 1)]).requires_grad_()
    pos = torch.rand(25, 2, generator=torch.Generator().manual_seed(0)) * 100
    loss = softmatch_loss(src, kp, pos, pos[:5], (100, 80), temperature=1e-4)
    assert loss.item() == pytest.approx(0.0, abs=1e-6)
    loss.backward()
    assert torch.isfinite(kp.grad).all()


def test_softmatch_gradient_step_reduces_loss_and_empty_inputs():
    src = unit(30, 8, 0)
    kp = unit(60, 8, 1).requires_grad_()
    g = torch.Generator().manual_seed(2)
    pos, true = torch.rand(60, 2, generator=g) * 300, torch.rand(30, 2, generator=g) * 300
    loss = softmatch_loss(src, kp, pos, true, (320, 240), temperature=0.1)
    loss.backward()
    assert softmatch_loss(src, (kp - 1e-2 * kp.grad / kp.grad.norm()).detach(), pos, true, (320, 240), 0.1) < loss
    empty = softmatch_loss(src, kp[:0], pos[:0], true, (320, 240))
    assert empty.item() == 0.0 and empty.requires_grad
    with pytest.raises(ValueError, match="temperature"):
        softmatch_loss(src, kp, pos, true, (320, 240), temperature=0)


# ---------------------------------------------------------------- weights, devices

def test_auto_weight_and_names():
    assert auto_weight(0.5, 0.25) == pytest.approx(1 / (4 * 1.25))
    with pytest.raises(ValueError):
        auto_weight(0.0, 0.0)
    assert LOSSES == ("corres", "vw_coral", "cd_sos", "softmatch")


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_cuda_equals_cpu():
    case = random_corres(grad=False)
    cuda = {k: v.cuda() if torch.is_tensor(v) else v for k, v in case.items()}
    for negatives in ("target", "both"):
        assert corres_loss(**cuda, negatives=negatives).item() == pytest.approx(corres_loss(**case, negatives=negatives).item(), rel=1e-4)
    src, tgt, words = random_words()
    for fn in (vw_coral_loss, cd_sos_loss):
        a, b = fn(src, tgt, words), fn(src.cuda(), tgt.cuda(), words.cuda())
        assert b[0].item() == pytest.approx(a[0].item(), rel=1e-4, abs=1e-7) and a[1:] == b[1:]
    pos, true = torch.rand(len(tgt), 2) * 100, torch.rand(len(src), 2) * 100
    a = softmatch_loss(src, tgt, pos, true, (100, 100))
    b = softmatch_loss(src.cuda(), tgt.cuda(), pos.cuda(), true.cuda(), (100, 100))
    assert b.item() == pytest.approx(a.item(), rel=1e-4)

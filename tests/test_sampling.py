import pytest
import torch
import torch.nn.functional as F

from adaptloc.backbones.sampling import bicubic_sample, bicubic_taps


def _inputs(dtype, n=300, seed=0):
    g = torch.Generator().manual_seed(seed)
    dense = torch.randn(1, 8, 6, 10, generator=g, dtype=dtype)
    # Points inside, on the border cells and beyond the map (zero padding), and exactly on cells.
    grid = torch.rand(1, n, 1, 2, generator=g, dtype=dtype) * 2.4 - 1.2
    grid[0, :10, 0] = torch.tensor([[-1.0, -1.0], [1.0, 1.0], [0.0, 0.0], [-0.9, 0.3], [0.9, -0.7],
                                    [-1.1, 0.0], [1.1, 0.5], [0.1, -1.0], [0.05, 0.95], [-0.3, 0.1]], dtype=dtype)
    return dense, grid


def test_forward_is_grid_sample_itself():
    dense, grid = _inputs(torch.float32)
    ours = bicubic_sample(dense.requires_grad_(True), grid)
    assert torch.equal(ours, F.grid_sample(dense, grid, mode="bicubic", align_corners=False))


@pytest.mark.parametrize("dtype, tol", [(torch.float64, 1e-12), (torch.float32, 1e-5)])
def test_gradient_equals_torch_grid_sample(dtype, tol):
    dense, grid = _inputs(dtype)
    upstream = torch.randn(1, 8, grid.shape[1], 1, generator=torch.Generator().manual_seed(1), dtype=dtype)
    d1 = dense.clone().requires_grad_(True)
    (ours,) = torch.autograd.grad(bicubic_sample(d1, grid), d1, upstream)
    d2 = dense.clone().requires_grad_(True)
    (ref,) = torch.autograd.grad(F.grid_sample(d2, grid, mode="bicubic", align_corners=False), d2, upstream)
    assert ours.abs().sum() > 0
    torch.testing.assert_close(ours, ref, rtol=tol, atol=tol)


def test_taps_reproduce_the_forward_and_zero_outside():
    dense, grid = _inputs(torch.float64)
    index, weight = bicubic_taps(grid.reshape(-1, 2), 6, 10)
    cells = torch.cat([dense[0].reshape(8, -1).T, torch.zeros(1, 8, dtype=dense.dtype)])  # the extra row: outside
    ours = (cells[index] * weight[..., None]).sum(1)
    ref = F.grid_sample(dense, grid, mode="bicubic", align_corners=False)[0, :, :, 0].T
    torch.testing.assert_close(ours, ref, rtol=1e-12, atol=1e-12)
    assert bool((weight[index == 60] == 0).all()) and bool((index == 60).any())


def test_gradient_is_the_same_every_run_on_two_threads():
    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        dense, grid = _inputs(torch.float32, n=4096)
        dense = dense.requires_grad_(True)
        grads = [torch.autograd.grad(bicubic_sample(dense, grid).square().sum(), dense)[0] for _ in range(3)]
    finally:
        torch.set_num_threads(threads)
    assert all(torch.equal(grads[0], g) for g in grads[1:])


def test_a_grid_that_needs_a_gradient_gets_torchs_own():
    dense, grid = _inputs(torch.float64, n=20)
    grid = grid.requires_grad_(True)
    dense = dense.requires_grad_(True)
    ours = torch.autograd.grad(bicubic_sample(dense, grid).sum(), (dense, grid))
    ref = torch.autograd.grad(F.grid_sample(dense, grid, mode="bicubic", align_corners=False).sum(), (dense, grid))
    assert all(torch.equal(a, b) for a, b in zip(ours, ref))

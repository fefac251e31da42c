"""photometric_error's fused path (a hand-written backward for a reconstruction that needs a gradient): the values
and gradients of the composite ops, and fewer bytes kept for the backward pass."""

from __future__ import annotations

import pytest
import torch

from superdepth.losses.photometric import local_moments, photometric_error, ssim


def _composite(target, reconstruction, alpha, moments=None):
    # The formula written out with the public composite ssim (which never takes the fused path).
    l1 = (target - reconstruction).abs().mean(dim=1, keepdim=True)
    dissimilarity = ((1.0 - ssim(target, reconstruction, moments)) / 2.0).clamp(0.0, 1.0).mean(dim=1, keepdim=True)
    return alpha * dissimilarity + (1.0 - alpha) * l1


@pytest.mark.parametrize("alpha", [0.85, 0.05, 1.0])
@pytest.mark.parametrize("shared_moments", [False, True])
def test_the_fused_error_and_its_gradient_are_the_composite_ones(alpha, shared_moments):
    generator = torch.Generator().manual_seed(1)
    target = torch.rand(2, 3, 7, 10, generator=generator, dtype=torch.float64)
    reconstruction = torch.rand(2, 3, 7, 10, generator=generator, dtype=torch.float64, requires_grad=True)
    moments = local_moments(target) if shared_moments else None
    fused = photometric_error(target, reconstruction, alpha, moments)
    assert fused.grad_fn is not None and "PhotometricError" in type(fused.grad_fn).__name__
    torch.testing.assert_close(fused, _composite(target, reconstruction, alpha, moments), rtol=1e-12, atol=1e-14)
    weights = torch.rand(2, 1, 7, 10, generator=generator, dtype=torch.float64)
    (got,) = torch.autograd.grad((fused * weights).sum(), reconstruction)
    (want,) = torch.autograd.grad((_composite(target, reconstruction, alpha, moments) * weights).sum(), reconstruction)
    torch.testing.assert_close(got, want, rtol=1e-10, atol=1e-13)


def test_the_fused_gradient_passes_gradcheck():
    generator = torch.Generator().manual_seed(2)
    target = torch.rand(1, 3, 4, 5, generator=generator, dtype=torch.float64)
    reconstruction = torch.rand(1, 3, 4, 5, generator=generator, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda r: photometric_error(target, r, 0.85), (reconstruction,))


def test_identical_images_and_the_clamp_edges_follow_torchs_rules():
    # SSIM = 1 exactly (the clamp's lower edge) and equal pixels (|0|'s subgradient 0): as autograd does.
    target = torch.rand(1, 3, 6, 6, dtype=torch.float64)
    reconstruction = target.clone().requires_grad_(True)
    (got,) = torch.autograd.grad(photometric_error(target, reconstruction, 0.85).sum(), reconstruction)
    (want,) = torch.autograd.grad(_composite(target, reconstruction, 0.85).sum(), reconstruction)
    torch.testing.assert_close(got, want, rtol=1e-10, atol=1e-13)


def test_channels_last_float32_and_a_target_with_a_gradient():
    target = torch.rand(2, 3, 12, 20).contiguous(memory_format=torch.channels_last)
    reconstruction = torch.rand(2, 3, 12, 20).requires_grad_(True)
    (got,) = torch.autograd.grad(photometric_error(target, reconstruction, 0.85).sum(), reconstruction)
    (want,) = torch.autograd.grad(_composite(target, reconstruction, 0.85).sum(), reconstruction)
    torch.testing.assert_close(got, want, rtol=1e-4, atol=1e-6)
    # A target in a graph takes the composite ops, so both inputs get their gradients.
    learned = target.detach().clone().requires_grad_(True)
    error = photometric_error(learned, reconstruction, 0.85)
    assert "PhotometricError" not in type(error.grad_fn).__name__
    grads = torch.autograd.grad(error.sum(), (learned, reconstruction))
    assert all(g is not None and torch.isfinite(g).all() for g in grads)


def test_the_fused_error_keeps_fewer_maps_for_backward():
    target = torch.rand(2, 3, 16, 24)
    moments = local_moments(target)
    image_bytes = target.numel() * 4

    def kept(fn):
        reconstruction = torch.rand(2, 3, 16, 24, requires_grad=True)
        storages = {}

        def pack(tensor):
            storages[tensor.untyped_storage().data_ptr()] = tensor.untyped_storage().nbytes()
            return tensor

        with torch.autograd.graph.saved_tensors_hooks(pack, lambda tensor: tensor):
            fn(reconstruction)
        known = {t.untyped_storage().data_ptr() for t in (target, *moments, reconstruction)}
        return sum(size for ptr, size in storages.items() if ptr not in known)

    fused = kept(lambda r: photometric_error(target, r, 0.85, moments))
    composite = kept(lambda r: _composite(target, r, 0.85, moments))
    # Three maps of its own (mu_y and SSIM's factors b and d, which took box means); the elementwise rest of SSIM is
    # recomputed in the backward pass.
    assert fused <= 3 * image_bytes < composite, (fused / image_bytes, composite / image_bytes)


def test_autocast_leaves_the_fused_error_in_float32():
    # The loss runs inside the training step's bf16 autocast region: nothing of the error may drop to bf16.
    target, reconstruction = torch.rand(2, 3, 8, 8), torch.rand(2, 3, 8, 8, requires_grad=True)
    plain = photometric_error(target, reconstruction, 0.85)
    (plain_grad,) = torch.autograd.grad(plain.sum(), reconstruction)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        autocast = photometric_error(target, reconstruction, 0.85)
        (autocast_grad,) = torch.autograd.grad(autocast.sum(), reconstruction)
    assert autocast.dtype == torch.float32
    assert torch.equal(autocast, plain) and torch.equal(autocast_grad, plain_grad)

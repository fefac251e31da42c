"""StereoLoss(recompute_photometric=True): the photometric error maps are recomputed in the backward pass instead
of kept; values and gradients are those of the plain loss, and far fewer bytes are kept for backward."""

from __future__ import annotations

import functools

import pytest
import torch

from superdepth.losses.objectives import StereoLoss


def _inputs(dtype, sizes, seed=0):
    generator = torch.Generator().manual_seed(seed)
    target = torch.rand(2, 3, 16, 24, generator=generator, dtype=dtype)
    source = torch.rand(2, 3, 16, 24, generator=generator, dtype=dtype)
    disparities = [
        (0.02 + 0.05 * torch.rand(2, 1, h, w, generator=generator, dtype=dtype)).requires_grad_(True) for h, w in sizes
    ]
    return disparities, target, source


def _saved_bytes(fn):
    storages = {}

    def pack(tensor):
        storages[tensor.untyped_storage().data_ptr()] = tensor.untyped_storage().nbytes()
        return tensor

    with torch.autograd.graph.saved_tensors_hooks(pack, lambda tensor: tensor):
        out = fn()
    return out, sum(storages.values())


FULL = [(16, 24)] * 4
PYRAMID = [(16, 24), (8, 12), (4, 6), (2, 3)]


@pytest.mark.parametrize("sizes, full_resolution", [(FULL, False), (PYRAMID, False), (PYRAMID, True)])
def test_recomputing_gives_the_same_loss_and_gradients(sizes, full_resolution):
    results = []
    for recompute in (False, True):
        disparities, target, source = _inputs(torch.float64, sizes)
        loss_fn = StereoLoss(full_resolution=full_resolution, recompute_photometric=recompute)
        loss, terms = loss_fn(disparities, target, source)
        loss.backward()
        results.append((loss.detach(), terms, [d.grad for d in disparities]))
    (loss_a, terms_a, grads_a), (loss_b, terms_b, grads_b) = results
    torch.testing.assert_close(loss_b, loss_a, rtol=1e-12, atol=1e-14)
    assert terms_a.keys() == terms_b.keys()
    for key in terms_a:
        torch.testing.assert_close(terms_b[key], terms_a[key], rtol=1e-12, atol=1e-14)
    for grad_a, grad_b in zip(grads_a, grads_b):
        torch.testing.assert_close(grad_b, grad_a, rtol=1e-10, atol=1e-14)


def test_recomputing_keeps_a_fraction_of_the_bytes_for_backward():
    kept = {}
    for recompute in (False, True):
        disparities, target, source = _inputs(torch.float32, FULL)
        loss_fn = StereoLoss(recompute_photometric=recompute)
        _, kept[recompute] = _saved_bytes(functools.partial(loss_fn, disparities, target, source))
    image_bytes = 2 * 3 * 16 * 24 * 4
    # The plain loss keeps three image-sized maps per level of its own for SSIM (the fused error's mu_y, b, d) on top
    # of what recomputing keeps: the inputs of each level's error (its reconstruction; the shared target and its
    # moments) and the warp's and the regularisers' own (about 26 against 13 maps here).
    assert kept[False] - kept[True] >= 4 * 3 * image_bytes, kept
    assert kept[True] < kept[False] * 0.6, kept


def test_without_a_graph_nothing_is_checkpointed():
    disparities, target, source = _inputs(torch.float32, FULL)
    with torch.no_grad():
        plain = StereoLoss()(disparities, target, source)[0]
        recomputed = StereoLoss(recompute_photometric=True)(disparities, target, source)[0]
    assert torch.equal(plain, recomputed)


def test_the_option_shows_in_the_modules_repr():
    assert "recompute_photometric=True" in repr(StereoLoss(recompute_photometric=True))

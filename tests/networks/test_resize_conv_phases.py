"""ResizeConv's phase (sub-pixel) decomposition: the same function as nearest up-sampling + convolution, with the
same parameters and state dict, saving the low-resolution input for backward instead of the up-sampled one."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from superdepth.networks.upsamplers import ResizeConv, split_taps_into_phases


def reference(module: ResizeConv, x: torch.Tensor) -> torch.Tensor:
    """The plain formulation, with the module's own convolution."""
    s = module.scale_factor
    up = F.interpolate(x, scale_factor=float(s), mode="nearest") if s > 1 else x
    return module.conv(up)


def phase_taps(scale: int, kernel_size: int) -> torch.Tensor:
    """The 0/1 map ``A`` (s, K', K): ``A[p, a, k] = 1`` iff ``floor((p + k - r) / s) == a - r'``, straight from the
    definition (``r = K // 2``, ``r' = ceil(r / s)``, ``K' = 2 r' + 1``)."""
    r = kernel_size // 2
    r_low = -(-r // scale)
    taps = torch.zeros(scale, 2 * r_low + 1, kernel_size, dtype=torch.float64)
    for p in range(scale):
        for a in range(2 * r_low + 1):
            for k in range(kernel_size):
                taps[p, a, k] = float((p + k - r) // scale == a - r_low)
    return taps


def gradients(module: ResizeConv, x: torch.Tensor, out: torch.Tensor, grad_out: torch.Tensor) -> list[torch.Tensor]:
    return list(torch.autograd.grad(out, (x, module.conv.weight, module.conv.bias), grad_out))


def saved_bytes(module: torch.nn.Module, x: torch.Tensor) -> int:
    """Bytes of the tensors autograd saves for backward in ``module(x)``: parameters excluded, storages counted once."""
    parameters = {p.untyped_storage().data_ptr() for p in module.parameters()}
    storages: dict[int, int] = {}

    def pack(t: torch.Tensor) -> torch.Tensor:
        storage = t.untyped_storage()
        if storage.data_ptr() not in parameters:
            storages[storage.data_ptr()] = storage.nbytes()
        return t

    with torch.autograd.graph.saved_tensors_hooks(pack, lambda t: t):
        module(x)
    return sum(storages.values())


@pytest.mark.parametrize("scale", [1, 2, 3, 4, 8])
@pytest.mark.parametrize("kernel_size", [1, 3, 5])
@pytest.mark.parametrize(("height", "width"), [(5, 7), (4, 6)])
def test_equals_nearest_upsampling_then_convolution_with_its_gradients(
    scale: int, kernel_size: int, height: int, width: int
) -> None:
    torch.manual_seed(scale * 100 + kernel_size * 10 + height)
    module = ResizeConv(3, 2, scale, kernel_size=kernel_size).double()
    x = torch.randn(2, 3, height, width, dtype=torch.float64, requires_grad=True)
    assert module.uses_phases(x) == (scale > 1)
    out = module(x)
    want = reference(module, x)
    assert out.shape == want.shape == (2, 2, height * scale, width * scale)
    torch.testing.assert_close(out, want, rtol=0, atol=1e-12)
    grad_out = torch.randn_like(want)
    for got, expected in zip(gradients(module, x, out, grad_out), gradients(module, x, want, grad_out)):
        torch.testing.assert_close(got, expected, rtol=0, atol=1e-10)


@pytest.mark.parametrize(("scale", "kernel_size"), [(1, 3), (2, 1), (2, 3), (3, 5), (4, 7), (8, 5)])
def test_phase_weight_is_the_einsum_of_the_tap_map_with_the_weight(scale: int, kernel_size: int) -> None:
    # W'[o, py, px, i, a, b] = sum_kl A[py, a, k] A[px, b, l] W[o, i, k, l], in pixel_shuffle's channel order.
    module = ResizeConv(3, 2, scale, kernel_size=kernel_size).double()
    taps = phase_taps(scale, kernel_size)
    assert taps.sum(dim=1).eq(1).all()  # every tap lands on exactly one low-resolution tap
    k_low = taps.shape[1]
    assert module.phase_kernel_size == k_low
    want = torch.einsum("pak,qbl,oikl->opqiab", taps, taps, module.conv.weight).reshape(2 * scale**2, 3, k_low, k_low)
    weight, bias = module.phase_weight()
    torch.testing.assert_close(weight, want, rtol=0, atol=1e-15)
    torch.testing.assert_close(bias, module.conv.bias.repeat_interleave(scale**2), rtol=0, atol=0)
    # Row k of the identity is tap k alone: split into phases it is A[:, :, k].
    split = split_taps_into_phases(torch.eye(kernel_size, dtype=torch.float64), scale, kernel_size)
    torch.testing.assert_close(split.permute(1, 2, 0), taps, rtol=0, atol=0)


def test_a_tiny_feature_map_under_a_large_weight_keeps_the_plain_form() -> None:
    # DispNet's coarsest decoder levels: 512 channels at a few pixels, where the derived weight (s**2 times the
    # parameter) would outweigh the up-sampled input. Same function, and no more saved than the plain form.
    torch.manual_seed(1)
    module = ResizeConv(16, 64, 2)
    x = torch.rand(1, 16, 2, 3, requires_grad=True)
    assert not module.uses_phases(x)
    assert module.uses_phases(torch.rand(1, 16, 40, 40))
    torch.testing.assert_close(module(x), reference(module, x), rtol=0, atol=0)
    plain = torch.nn.Sequential(torch.nn.Upsample(scale_factor=2, mode="nearest"), module.conv)
    assert saved_bytes(module, x) == saved_bytes(plain, x)


def test_saves_the_input_for_backward_not_the_upsampled_input() -> None:
    # Measured: nearest up-sampling + convolution saves the up-sampled input, 262144 bytes = 4x x's 65536; the
    # phase form saves x (65536) and the derived weight (8 * 4 * 16 * 3 * 3 floats, 18432 bytes): 83968.
    torch.manual_seed(0)
    scale, cin, cout = 2, 16, 8
    module = ResizeConv(cin, cout, scale)
    x = torch.rand(1, cin, 32, 32, requires_grad=True)
    x_bytes = x.numel() * x.element_size()
    k_low = module.phase_kernel_size
    weight_bytes = cout * scale**2 * cin * k_low**2 * x.element_size()
    assert module.uses_phases(x)
    saved = saved_bytes(module, x)
    assert saved <= x_bytes + weight_bytes + 4096
    assert saved < scale**2 * x_bytes
    # The plain formulation, for the record, saves the up-sampled input.
    plain = saved_bytes(torch.nn.Sequential(torch.nn.Upsample(scale_factor=scale, mode="nearest"), module.conv), x)
    assert plain >= scale**2 * x_bytes


@pytest.mark.parametrize("scale", [2, 8])
def test_bf16_autocast_channels_last_matches_the_plain_formulation(scale: int) -> None:
    torch.manual_seed(scale)
    module = ResizeConv(8, 4, scale).to(memory_format=torch.channels_last)
    x = torch.randn(2, 8, 6, 10).contiguous(memory_format=torch.channels_last).requires_grad_(True)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = module(x)
        want = reference(module, x)
    assert out.dtype == want.dtype == torch.bfloat16
    assert out.shape == want.shape == (2, 4, 6 * scale, 10 * scale)
    assert out.is_contiguous(memory_format=torch.channels_last) == want.is_contiguous(memory_format=torch.channels_last)
    scale_of = float(want.detach().float().abs().max())
    torch.testing.assert_close(out.float(), want.float(), rtol=2e-2, atol=2e-2 * scale_of)
    grad_out = torch.randn(want.shape)
    got = gradients(module, x, out.float(), grad_out)
    expected = gradients(module, x, want.float(), grad_out)
    for g, e in zip(got, expected):
        assert g.dtype == e.dtype == torch.float32 and torch.isfinite(g).all()
        torch.testing.assert_close(g, e, rtol=2e-2, atol=2e-2 * float(e.abs().max()))


def test_state_dict_holds_only_the_convolution_and_loads_strictly() -> None:
    module = ResizeConv(3, 2, 4)
    state = module.state_dict()
    assert list(state) == ["conv.weight", "conv.bias"]
    fresh = ResizeConv(3, 2, 4)
    fresh.load_state_dict(state, strict=True)
    x = torch.rand(1, 3, 5, 6)
    with torch.no_grad():
        torch.testing.assert_close(fresh(x), module(x), rtol=0, atol=0)


def test_without_gradients_the_phase_weight_is_computed_once_until_a_parameter_changes(monkeypatch) -> None:
    torch.manual_seed(0)
    module = ResizeConv(8, 4, 2).eval()
    x = torch.rand(2, 8, 6, 5)
    calls = []
    phase_weight = module.phase_weight
    monkeypatch.setattr(module, "phase_weight", lambda: calls.append(1) or phase_weight())
    with torch.no_grad():
        first = module(x)
        again = module(x)
    assert len(calls) == 1 and torch.equal(first, again)
    with torch.no_grad():
        module.conv.weight.mul_(2.0)  # an optimiser step or load_state_dict: in place, a new version
        changed = module(x)
    assert len(calls) == 2
    expected = F.conv2d(F.interpolate(x, scale_factor=2.0), module.conv.weight, module.conv.bias, padding=1)
    torch.testing.assert_close(changed, expected)
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
        cast = module(x)  # autocast's dtype is another key; the kept value is what the convolution casts to
        weight, bias = phase_weight()
        expected = F.pixel_shuffle(F.conv2d(x.bfloat16(), weight.bfloat16(), bias.bfloat16(), padding=1), 2)
    assert len(calls) == 3 and cast.dtype == torch.bfloat16 and torch.equal(cast, expected)
    module.train()
    assert module._inference_phase_weight is None  # training does not keep it
    out = module(x)
    out.sum().backward()
    assert module.conv.weight.grad is not None and len(calls) == 4

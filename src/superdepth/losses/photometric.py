"""Appearance matching: SSIM on 3x3 windows and the per-pixel photometric error of Eq. 4 / Eq. 8."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from superdepth.checks import check_image, check_same_shape

# Stabilisers of SSIM for images in [0, 1] (data range L = 1): C1 = (0.01 L)^2, C2 = (0.03 L)^2.
SSIM_C1 = 0.01**2
SSIM_C2 = 0.03**2


def _check_image_pair(x: Tensor, y: Tensor, names: tuple[str, str]) -> None:
    for value, name in zip((x, y), names):
        check_image(value, name)
    check_same_shape(x, y, names)


def _box_mean_forward(image: Tensor) -> Tensor:
    padded = F.pad(image, (1, 1, 1, 1), mode="reflect")
    rows = padded[..., :-2, :] + padded[..., 1:-1, :] + padded[..., 2:, :]
    return (rows[..., :-2] + rows[..., 1:-1] + rows[..., 2:]) / 9.0


def _box_mean_backward(grad: Tensor) -> Tensor:
    # The adjoint of the reflection-padded 3-tap sum along one axis is the zero-padded 3-tap sum of the gradient
    # at the same size, plus the border taps that the reflection copied: output 0 also read input 1, output n - 1
    # also read input n - 2. In place on one fresh tensor per axis: no padded copies, no zero fills.
    out = grad.clone()
    out[..., 1:] += grad[..., :-1]
    out[..., :-1] += grad[..., 1:]
    out[..., 1] += grad[..., 0]
    out[..., -2] += grad[..., -1]
    rows = out.clone()
    rows[..., 1:, :] += out[..., :-1, :]
    rows[..., :-1, :] += out[..., 1:, :]
    rows[..., 1, :] += out[..., 0, :]
    rows[..., -2, :] += out[..., -1, :]
    return rows.div_(9.0)


class _BoxMean(torch.autograd.Function):
    """The 3x3 box mean with its adjoint as the backward pass. Autograd's own backward of the shifted slices
    zero-fills and copies one full-size tensor per slice (six per mean); the adjoint is two copies and four
    in-place sums. It keeps nothing for the backward pass (the mean is linear)."""

    @staticmethod
    def forward(ctx, image: Tensor) -> Tensor:
        return _box_mean_forward(image)

    @staticmethod
    def backward(ctx, grad: Tensor) -> Tensor:
        return _box_mean_backward(grad)


def _local_mean(image: Tensor) -> Tensor:
    """3x3 box mean with reflection padding (the border pixel is not repeated); keeps (H, W).

    Written as sums of shifted slices (rows, then columns) rather than ``F.avg_pool2d(kernel_size=3,
    stride=1)``: the same sums up to float rounding (~1e-7), but on the CPU about 4x faster forward and 2x
    forward + backward (measured at 16 x 3 x 64 x 192, one thread), and SSIM was the largest cost of a
    pose-stage training step. The backward pass is the sums' adjoint (:class:`_BoxMean`), the same values
    (gradcheck in float64): a mean, a product and a sum, forward + backward on 4 x 3 x 192 x 512 float32, took
    168 ms against 232 ms through the slices' autograd (median of 7, 2 threads, 2026-12-17, machine under load).
    """
    return _BoxMean.apply(image)


def local_moments(x: Tensor) -> tuple[Tensor, Tensor]:
    """SSIM's moments of one image: the 3x3 local mean and variance, each (B, C, H, W).

    An image compared with several reconstructions (the target of every full-resolution pyramid level) needs
    them once: :func:`ssim` and :func:`photometric_error` take them as ``x_moments`` / ``target_moments``.
    """
    mu_x = _local_mean(x)
    return mu_x, _local_mean(x * x) - mu_x * mu_x


def ssim(x: Tensor, y: Tensor, x_moments: tuple[Tensor, Tensor] | None = None) -> Tensor:
    """Structural similarity map of two images on 3x3 windows.

    Local moments are 3x3 box averages over a reflection-padded image (Godard et al. 2017, monodepth2),
    with ``C1 = 0.01**2`` and ``C2 = 0.03**2`` for images in [0, 1]; no extra epsilon, so two identical
    images score exactly 1 everywhere, flat regions included.

    Args:
        x: (B, C, H, W) image, values in [0, 1]; H, W >= 2 (reflection padding needs a neighbour).
        y: (B, C, H, W) image of the same shape.
        x_moments: ``local_moments(x)`` when already computed (the same values, computed once).

    Returns:
        (B, C, H, W) SSIM per pixel and channel, in [-1, 1]; not clipped.
    """
    # kornia.metrics.ssim (0.9.2) is not used: its window is always a Gaussian with sigma 1.5, so it cannot
    # express the 3x3 box window of the reference losses (a 3-tap Gaussian gives different moments).
    _check_image_pair(x, y, ("x", "y"))
    if x.shape[-2] < 2 or x.shape[-1] < 2:
        raise ValueError(f"ssim needs images of at least 2x2 pixels for reflection padding, got {tuple(x.shape)}")
    mu_x, sigma_x = local_moments(x) if x_moments is None else x_moments
    mu_y = _local_mean(y)
    sigma_y = _local_mean(y * y) - mu_y * mu_y
    sigma_xy = _local_mean(x * y) - mu_x * mu_y
    numerator = (2.0 * mu_x * mu_y + SSIM_C1) * (2.0 * sigma_xy + SSIM_C2)
    denominator = (mu_x * mu_x + mu_y * mu_y + SSIM_C1) * (sigma_x + sigma_y + SSIM_C2)
    return numerator / denominator


def _ssim_moments(target: Tensor, reconstruction: Tensor, mu_x: Tensor, sigma_x: Tensor) -> tuple[Tensor, ...]:
    """The pieces of SSIM that need box means of the reconstruction, written in place where a fresh tensor allows
    (no graph is recorded here): ``mu_y``, the numerator's factor ``b = 2 sigma_xy + C2`` and the denominator's
    factor ``d = sigma_x + sigma_y + C2``."""
    mu_y = _box_mean_forward(reconstruction)
    sigma_y = _box_mean_forward(reconstruction * reconstruction).sub_(mu_y * mu_y)
    b = _box_mean_forward(target * reconstruction).sub_(mu_x * mu_y).mul_(2.0).add_(SSIM_C2)
    d = sigma_y.add_(sigma_x).add_(SSIM_C2)
    return mu_y, b, d


def _ssim_from_moments(mu_x: Tensor, mu_y: Tensor, b: Tensor, d: Tensor) -> tuple[Tensor, ...]:
    """The per-pixel rest of SSIM from its moments, a few elementwise ops: the numerator's factor
    ``a = 2 mu_x mu_y + C1``, the denominator's ``c = mu_x^2 + mu_y^2 + C1``, ``c * d`` and SSIM ``a b / (c d)``.
    The backward pass calls it again with the same tensors, so it recomputes these maps to the bit."""
    a = (2.0 * mu_x).mul_(mu_y).add_(SSIM_C1)
    c = torch.addcmul(mu_x * mu_x, mu_y, mu_y).add_(SSIM_C1)
    cd = c * d
    return a, c, cd, a * b / cd


class _PhotometricError(torch.autograd.Function):
    """:func:`photometric_error` for a reconstruction that needs a gradient (and a target that does not), with a
    hand-written backward pass: autograd's through the composite ops keeps about a dozen image-sized maps per
    call and runs one kernel per op and its derivative; this keeps three of its own (``mu_y``, ``b``, ``d``: the
    ones that took box means to compute) besides its inputs, recomputes the elementwise rest of SSIM in the
    backward pass (four maps, a few flops per element), and runs fewer kernels, in place where it can.

    Backward, with ``g`` the upstream gradient over the channels and ``s`` SSIM: the clipped ``(1 - s) / 2``
    passes ``-alpha g / 2`` where it is inside [0, 1] (torch's clamp rule); ``s = a b / (c d)`` gives
    ``ds a``, ``ds b``, ``ds c``, ``ds d``; ``mu_y``, ``E[y^2]`` and ``E[x y]`` collect them
    (``d mu_y = 2 (mu_x (da - db) + mu_y (dc - dd))``, ``d E[y^2] = dd``, ``d E[x y] = 2 db``), the box mean's
    adjoint takes each back to the pixels, and the L1 term adds ``(1 - alpha) g sign(y - x)``.
    """

    @staticmethod
    def forward(ctx, target: Tensor, reconstruction: Tensor, mu_x: Tensor, sigma_x: Tensor, alpha: float) -> Tensor:
        mu_y, b, d = _ssim_moments(target, reconstruction, mu_x, sigma_x)
        s = _ssim_from_moments(mu_x, mu_y, b, d)[-1]
        ctx.alpha = alpha
        ctx.save_for_backward(target, reconstruction, mu_x, mu_y, b, d)
        dissimilarity = (1.0 - s).mul_(0.5).clamp_(0.0, 1.0).mean(dim=1, keepdim=True)
        l1 = (target - reconstruction).abs_().mean(dim=1, keepdim=True)
        return dissimilarity.mul_(alpha).add_(l1, alpha=1.0 - alpha)

    @staticmethod
    def backward(ctx, grad: Tensor) -> tuple[Tensor | None, ...]:
        target, reconstruction, mu_x, mu_y, b, d = ctx.saved_tensors
        a, c, cd, s = _ssim_from_moments(mu_x, mu_y, b, d)
        alpha = ctx.alpha
        grad = grad / target.shape[1]  # the mean over the channels
        half = (1.0 - s).mul_(0.5)
        d_s = (grad * (-0.5 * alpha)) * ((half >= 0.0) & (half <= 1.0))
        d_s_over_cd = d_s / cd
        d_a, d_b = d_s_over_cd * b, d_s_over_cd * a
        d_s_s = d_s * s
        d_c, d_d = -d_s_s / c, -d_s_s / d
        d_mu_y = (mu_x * (d_a - d_b)).addcmul_(mu_y, d_c - d_d).mul_(2.0)
        d_y = _box_mean_backward(d_mu_y)
        d_y.addcmul_(reconstruction, _box_mean_backward(d_d), value=2.0)
        d_y.addcmul_(target, _box_mean_backward(d_b), value=2.0)
        d_y.add_(torch.sign(reconstruction - target) * grad, alpha=1.0 - alpha)
        return None, d_y, None, None, None


def _fused_applies(target: Tensor, reconstruction: Tensor, moments: tuple[Tensor, Tensor] | None) -> bool:
    # The fused path differentiates with respect to the reconstruction only: anything else that needs a gradient
    # (a learned target, moments in a graph) takes the composite ops, as do images too small for the box mean.
    if not (torch.is_grad_enabled() and reconstruction.requires_grad) or target.requires_grad:
        return False
    if moments is not None and any(m.requires_grad for m in moments):
        return False
    return target.shape[-2] >= 2 and target.shape[-1] >= 2


def photometric_error(
    target: Tensor, reconstruction: Tensor, alpha: float, target_moments: tuple[Tensor, Tensor] | None = None
) -> Tensor:
    """Per-pixel appearance error ``alpha * clip((1 - SSIM) / 2, 0, 1) + (1 - alpha) * |target - reconstruction|``.

    This is L_p of Eq. 4 (``alpha = alpha_1 = 0.85``) and L_pm of Eq. 8 (``alpha = alpha_2 = 0.05``) before
    any spatial averaging.

    Args:
        target: (B, C, H, W) image I_t, values in [0, 1].
        reconstruction: (B, C, H, W) synthesised target I_t_hat.
        alpha: weight of the SSIM term, in [0, 1].
        target_moments: ``local_moments(target)`` when already computed.

    Returns:
        (B, 1, H, W) error per pixel, averaged over the C channels.
    """
    if isinstance(alpha, bool) or not isinstance(alpha, (int, float)):
        raise TypeError(f"alpha must be a float in [0, 1], got {type(alpha).__name__}")
    if not 0.0 <= alpha <= 1.0:
        raise ValueError(f"alpha must lie in [0, 1], got {alpha}")
    _check_image_pair(target, reconstruction, ("target", "reconstruction"))
    if alpha > 0.0 and _fused_applies(target, reconstruction, target_moments):
        mu_x, sigma_x = local_moments(target) if target_moments is None else target_moments
        return _PhotometricError.apply(target, reconstruction, mu_x, sigma_x, float(alpha))
    l1 = (target - reconstruction).abs().mean(dim=1, keepdim=True)
    if alpha == 0.0:
        # Skips SSIM entirely, which also lets alpha = 0 work on images smaller than 2x2.
        return l1
    dissimilarity = (
        ((1.0 - ssim(target, reconstruction, target_moments)) / 2.0).clamp(0.0, 1.0).mean(dim=1, keepdim=True)
    )
    return alpha * dissimilarity + (1.0 - alpha) * l1

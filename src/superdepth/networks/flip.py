"""Differentiable flip augmentation (SuperDepth) and the post-processing it makes trainable.

Godard et al. 2017 post-process a disparity map ``d`` with ``d_f``, the disparity predicted for the
horizontally flipped image and flipped back: the left border (which the right camera cannot see, so the
network learns a poor prior there) comes from ``d_f``, the right border from ``d``, the middle is their
mean (Godard et al., CVPR 2017, section 4.3: monodepth's post-processing). SuperDepth runs the same blend
inside the model, so the network is trained
through it; under ``torch.no_grad`` it is the classic non-differentiable post-processing.
"""

from __future__ import annotations

import operator
from collections.abc import Sequence

import torch
from torch import nn

from superdepth.checks import check_image, check_tensor


def border_ramps(
    width: int, dtype: torch.dtype = torch.float32, device: torch.device | str | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Blend weights ``(m_l, m_r)``, each ``(width,)``, for x = linspace(0, 1, width).

    ``m_l(x) = 1 - clip(20 (x - 0.05), 0, 1)``: 1 on the left 5 %, 0 from 10 % on. ``m_r(x) = m_l(1 - x)``
    is computed as the mirror image of ``m_l`` (equal in exact arithmetic, since 1 - x_i = x_{W-1-i}),
    so that the blend is exactly mirror-symmetric in floating point too.
    """
    try:
        # operator.index also takes the 0-d int tensors that image sizes become under ONNX tracing.
        steps = operator.index(width) if not isinstance(width, bool) else 0
    except TypeError:
        steps = 0
    if steps < 1:
        raise ValueError(f"width must be a positive int, got {width!r}")
    x = torch.linspace(0.0, 1.0, steps, dtype=dtype, device=device)
    m_l = _left_ramp(x)
    # linspace(0, 1, 1) is [0], not symmetric, so a single column takes the formula literally.
    return m_l, (m_l.flip(0) if steps > 1 else _left_ramp(1.0 - x))


def _left_ramp(x: torch.Tensor) -> torch.Tensor:
    return 1.0 - torch.clamp(20.0 * (x - 0.05), 0.0, 1.0)


def blend_flipped(disp: torch.Tensor, disp_flipped_back: torch.Tensor) -> torch.Tensor:
    """Godard's border-aware blend of a disparity map and the flipped-back flipped-image prediction.

    ``disp``, ``disp_flipped_back``: (B, 1, H, W) (any leading shape ``(..., H, W)`` works), any width.
    Returns ``m_r * d + m_l * d_f + (1 - m_l - m_r) * (d + d_f) / 2``, same shape, differentiable in
    both inputs. Written as ``mean + m_r (d - mean) + m_l (d_f - mean)`` (the same expression) so that
    ``d == d_f`` returns ``d`` bit for bit.
    """
    check_tensor(disp, "disp")
    check_tensor(disp_flipped_back, "disp_flipped_back")
    if disp.shape != disp_flipped_back.shape or disp.dim() < 2:
        raise ValueError(
            "disp and disp_flipped_back must have the same shape (B, 1, H, W), got "
            f"{tuple(disp.shape)} and {tuple(disp_flipped_back.shape)}"
        )
    m_l, m_r = border_ramps(disp.shape[-1], dtype=disp.dtype, device=disp.device)
    mean = 0.5 * (disp + disp_flipped_back)
    return mean + m_r * (disp - mean) + m_l * (disp_flipped_back - mean)


def _as_scale_list(outputs: object, what: str) -> list[torch.Tensor]:
    if isinstance(outputs, torch.Tensor):
        return [outputs]
    if isinstance(outputs, Sequence) and outputs and all(isinstance(t, torch.Tensor) for t in outputs):
        return list(outputs)
    raise TypeError(f"{what} must return a tensor or a non-empty list of tensors, got {type(outputs).__name__}")


class FlipAugmentation(nn.Module):
    """Run ``depth_net`` on the image and its mirror image and fuse every scale with :func:`blend_flipped`.

    ``forward(image (B, 3, H, W))`` -> list of fused disparities, one per scale of ``depth_net``'s output
    (finest first for DispNet), each (B, 1, h_i, w_i) (a single tensor if ``depth_net`` returns one).
    The two passes share one call of ``depth_net`` on a batch of 2B (same weights, one kernel launch
    per layer), so the wrapped network must not mix samples across the batch (DispNet does not; a
    network with batch normalisation would see both views in its statistics). The second output is
    flipped back with ``torch.flip`` (the paper's ``index_select`` on reversed indices is the same
    operation) and everything is differentiable, so gradients reach ``depth_net`` through both passes. With
    ``enabled=False`` it is ``depth_net(image)`` unchanged. The non-differentiable test-time baseline is
    :meth:`post_process` (or :func:`flip_post_process` for a bare network).
    """

    def __init__(self, depth_net: nn.Module, enabled: bool = True) -> None:
        super().__init__()
        if not isinstance(depth_net, nn.Module):
            raise TypeError(f"depth_net must be an nn.Module, got {type(depth_net).__name__}")
        self.depth_net = depth_net
        self.enabled = bool(enabled)

    def forward(self, image: torch.Tensor) -> list[torch.Tensor] | torch.Tensor:
        if not self.enabled:
            return self.depth_net(image)
        return self._fused(image)

    def post_process(self, image: torch.Tensor) -> list[torch.Tensor] | torch.Tensor:
        """Godard's test-time post-processing: the same blend under ``torch.no_grad``, even if disabled.

        ``image`` (B, 3, H, W) -> fused disparities like :meth:`forward` (no graph).
        """
        with torch.no_grad():
            return self._fused(image)

    def _fused(self, image: torch.Tensor) -> list[torch.Tensor] | torch.Tensor:
        check_image(image, "image")
        batch = image.shape[0]
        outputs = self.depth_net(torch.cat([image, image.flip(-1)], dim=0))
        fused = [blend_flipped(d[:batch], d[batch:].flip(-1)) for d in _as_scale_list(outputs, "depth_net")]
        # Keep the wrapped network's output type, so enabling the wrapper changes values, not structure.
        return fused[0] if isinstance(outputs, torch.Tensor) else fused

    def extra_repr(self) -> str:
        return f"enabled={self.enabled}"


def flip_post_process(depth_net: nn.Module, image: torch.Tensor) -> list[torch.Tensor] | torch.Tensor:
    """Godard et al.'s test-time post-processing: :class:`FlipAugmentation` without gradients.

    ``image`` (B, 3, H, W) -> list of blended disparities like ``depth_net``'s output.
    """
    return FlipAugmentation(depth_net).post_process(image)

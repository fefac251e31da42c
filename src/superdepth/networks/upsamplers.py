"""Learned and fixed spatial up-samplers behind one interface.

Every up-sampler is built as ``Upsampler(in_channels, out_channels, scale_factor)`` and maps a feature
map ``(B, in_channels, h, w)`` to ``(B, out_channels, h * s, w * s)`` with ``s = scale_factor`` (an
integer >= 1). The four implementations are the ones the SuperDepth paper compares:

- :class:`ResizeConv`: nearest-neighbour up-sampling, then a 3x3 convolution (Odena et al. 2016); the
  decoder up-sampler of Godard et al. 2017 and the baseline's disparity branch.
- :class:`Deconv`: a transposed convolution whose kernel size is a multiple of its stride, so that every
  output pixel receives the same number of kernel taps (no checkerboard from uneven overlap).
- :class:`SubPixel`: ESPCN (Shi et al. 2016): 3x3 stride-1 convolutions + ReLU on the low-resolution
  features, a last convolution to ``out_channels * s**2`` channels and ``PixelShuffle(s)``; the last
  convolution is ICNR-initialised (Aitken et al. 2017) so it starts free of checkerboard.
- :class:`Bilinear`: bilinear interpolation only, with a 1x1 convolution when the channel counts differ.

Networks take an up-sampler *factory*: anything called as ``factory(in_channels, out_channels,
scale_factor)`` that returns an :class:`Upsampler`. A class is such a factory, so is a
``functools.partial`` of one (what Hydra's ``_partial_: true`` produces from ``conf/upsampler/*.yaml``),
and so is a name from :data:`UPSAMPLERS` through :func:`upsampler_factory`.
"""

from __future__ import annotations

import abc
import functools
import math
from collections.abc import Callable, Sequence

import torch
import torch.nn.functional as F
from torch import nn

from superdepth.checks import check_int

UpsamplerFactory = Callable[[int, int, int], "Upsampler"]


class Upsampler(nn.Module, abc.ABC):
    """Base class: ``(B, in_channels, h, w) -> (B, out_channels, h * s, w * s)``.

    Subclasses implement :meth:`_upsample`; :meth:`forward` validates the input shape first so that a
    wrongly wired network fails with the expected and received shapes, not deep inside a convolution.
    """

    def __init__(self, in_channels: int, out_channels: int, scale_factor: int) -> None:
        super().__init__()
        self.in_channels = check_int(in_channels, "in_channels", minimum=1)
        self.out_channels = check_int(out_channels, "out_channels", minimum=1)
        self.scale_factor = check_int(scale_factor, "scale_factor", minimum=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``x`` (B, in_channels, h, w) -> (B, out_channels, h * s, w * s)."""
        if x.dim() != 4 or x.shape[1] != self.in_channels:
            raise ValueError(
                f"{type(self).__name__} expects x of shape (B, {self.in_channels}, h, w), got {tuple(x.shape)}"
            )
        return self._upsample(x)

    @abc.abstractmethod
    def _upsample(self, x: torch.Tensor) -> torch.Tensor:
        """The actual mapping, on an input whose shape has been checked."""

    @property
    def output_is_new(self) -> bool:
        """Whether the output is always a new tensor, never ``x`` or a view of it, so a caller may modify it in
        place (DispNet's decoder applies its ELU in place then). False unless a subclass knows better."""
        return False

    def extra_repr(self) -> str:
        return f"{self.in_channels}, {self.out_channels}, scale_factor={self.scale_factor}"


def split_taps_into_phases(taps: torch.Tensor, scale_factor: int, kernel_size: int) -> torch.Tensor:
    """Rows of ``K = kernel_size`` taps (``K`` odd) as ``(s, K')`` taps per row: ``(n, K) -> (n, s, K')``.

    One axis of nearest up-sampling by ``s`` then a ``K``-tap convolution with padding ``r = K // 2``:
    output row ``Y = s * i + p`` reads up-sampled rows ``Y + k - r`` (tap ``k`` in ``[0, K)``), which are
    input rows ``i + floor((p + k - r) / s)``, and rows out of range are the zero padding in both views.
    So phase ``p`` is a ``K' = 2 r' + 1``-tap convolution of the input with padding ``r' = ceil(r / s)``,
    whose tap ``a`` is the sum of the taps ``k`` with ``floor((p + k - r) / s) == a - r'``.

    Computed without matrix products (autocast runs an einsum in bf16, and turning autocast off around one
    makes torch.compile's weight gradient differ from eager's): for phase ``p`` the taps are zero-padded so
    that tap ``k`` sits at ``j = p + k - r + s r'`` in ``[0, s K')``; since ``floor(j / s) = a``, summing
    groups of ``s`` consecutive entries gives the ``K'`` taps. Sizes are Python ints, never read from ``taps``: a traced
    export would turn them into graph values (and the legacy ONNX exporter then mistranslates the Pad).
    """
    s = check_int(scale_factor, "scale_factor", minimum=1)
    k = check_int(kernel_size, "kernel_size", minimum=1)
    r = k // 2
    r_low = -(-r // s)
    k_low = 2 * r_low + 1
    phases = []
    for phase in range(s):
        left = phase + s * r_low - r
        padded = F.pad(taps, (left, s * k_low - k - left))
        phases.append(padded.reshape(-1, k_low, s).sum(dim=-1))
    return torch.stack(phases, dim=-2)


class ResizeConv(Upsampler):
    """Nearest-neighbour up-sampling by ``s``, then a ``kernel_size`` convolution (stride 1, zero padding).

    ``(B, in_channels, h, w) -> (B, out_channels, h * s, w * s)``; the parameters (state-dict keys
    ``conv.weight`` ``(out, in, K, K)`` and ``conv.bias``) are those of that convolution. For ``s > 1``
    it is usually computed by an exact reformulation, the phase (sub-pixel) decomposition: each of the
    ``s**2`` output phases ``(py, px)`` is a convolution of the *low-resolution* input with a kernel summed
    from the taps of ``conv.weight`` (:func:`split_taps_into_phases`), so all of them are one convolution
    ``in -> out * s**2`` with kernel ``K' = 2 * ceil((K // 2) / s) + 1`` (3 for ``K = 3``) and padding
    ``K' // 2`` (:meth:`phase_weight`), followed by ``pixel_shuffle(s)``. It equals
    ``conv(interpolate(x, scale_factor=s, mode="nearest"))`` up to float rounding; :meth:`uses_phases`
    says which of the two runs (the one that keeps less for the backward pass).

    At ``s = 1`` this is a plain convolution, i.e. exactly Godard et al.'s ``get_disp`` layer when it
    produces one disparity channel.
    """

    def __init__(self, in_channels: int, out_channels: int, scale_factor: int, kernel_size: int = 3) -> None:
        super().__init__(in_channels, out_channels, scale_factor)
        kernel_size = check_int(kernel_size, "kernel_size", minimum=1)
        if kernel_size % 2 == 0:
            raise ValueError(f"kernel_size must be odd so the output stays aligned, got {kernel_size}")
        self.conv = nn.Conv2d(in_channels, out_channels, kernel_size, padding=kernel_size // 2)
        self.kernel_size = kernel_size
        self.phase_kernel_size = 2 * -(-(kernel_size // 2) // self.scale_factor) + 1
        self._inference_phase_weight: tuple[tuple, torch.Tensor, torch.Tensor | None] | None = None

    def phase_weight(self) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Weight ``(out * s**2, in, K', K')`` and bias ``(out * s**2,)`` of the low-resolution convolution.

        Channel ``o * s**2 + py * s + px`` is output channel ``o`` at phase ``(py, px)``, the order
        ``pixel_shuffle`` reads. Computed from the live ``conv.weight`` in its own dtype, so gradients flow
        to it and, under autocast, the convolution casts the result as it casts ``conv.weight`` otherwise.
        """
        s, k, k_low = self.scale_factor, self.kernel_size, self.phase_kernel_size
        c_out, c_in = self.out_channels, self.in_channels
        weight, bias = self.conv.weight, self.conv.bias
        columns = split_taps_into_phases(weight.reshape(-1, k), s, k).reshape(c_out, c_in, k, s, k_low)
        rows = columns.movedim(2, -1).reshape(-1, k)  # (out, in, px, b, K), flattened
        phased = split_taps_into_phases(rows, s, k).reshape(c_out, c_in, s, k_low, s, k_low)  # (out, in, px, b, py, a)
        phased = phased.permute(0, 4, 2, 1, 5, 3).reshape(c_out * s * s, c_in, k_low, k_low)
        return phased, (None if bias is None else bias.repeat_interleave(s * s))

    def train(self, mode: bool = True) -> ResizeConv:
        self._inference_phase_weight = None  # training recomputes it every step: do not hold the memory
        return super().train(mode)

    def _apply(self, fn, recurse: bool = True):  # .to(), .float(), .cuda(): new parameter values
        self._inference_phase_weight = None
        return super()._apply(fn, recurse)

    def _frozen_phase_weight(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """:meth:`phase_weight` without gradients, kept between calls while ``conv``'s parameters are unchanged.

        Inference recomputed it every forward: pads, group sums and copies of weights up to 4x ``conv.weight``,
        about 5 % of DispNet's no-grad forward at 1024x384 (profile of 2026-12-17). The key is each parameter's
        storage and version counter, so an optimiser step, ``load_state_dict`` or ``.to()`` recomputes it. Under
        autocast the result is kept in autocast's dtype, the value the convolution would have cast it to anyway.
        Not under torch.compile, which folds the computation into its graph itself, nor off the CPU and CUDA.
        """
        if torch.compiler.is_compiling() or x.device.type not in ("cpu", "cuda"):  # meta tensors: nothing to keep
            return self.phase_weight()
        weight, bias = self.conv.weight, self.conv.bias
        dtype = torch.get_autocast_dtype(x.device.type) if torch.is_autocast_enabled(x.device.type) else weight.dtype
        key = (
            weight.data_ptr(),
            weight._version,
            None if bias is None else (bias.data_ptr(), bias._version),
            dtype,
            weight.device,
        )
        cached = self._inference_phase_weight
        if cached is None or cached[0] != key:
            phased, phased_bias = self.phase_weight()
            phased = phased.to(dtype)
            phased_bias = None if phased_bias is None else phased_bias.to(dtype)
            self._inference_phase_weight = cached = (key, phased, phased_bias)
        return cached[1], cached[2]

    def uses_phases(self, x: torch.Tensor) -> bool:
        """Whether ``x`` goes through the phase form: when it saves fewer elements for backward.

        The convolution saves its input and weight: the plain form the ``s**2`` times larger up-sampled
        input (and the parameter, or under autocast its cast, which is not counted here), the phase form
        ``x`` and the derived weight, ``s**2 K'**2 / K**2`` times the parameter's size (4x at ``s = 2``,
        ``K = 3``). The phase form wins unless the feature map is tiny next to the weight (DispNet's coarsest
        decoder levels: 512 channels at a few pixels). Both forms compute the same function.
        """
        if self.scale_factor == 1:
            return False
        s2 = self.scale_factor**2
        pixels = x.shape[0] * x.shape[-2] * x.shape[-1]  # per input channel
        return pixels + self.out_channels * s2 * self.phase_kernel_size**2 < pixels * s2

    @property
    def output_is_new(self) -> bool:
        return True  # a convolution's output (pixel_shuffle of one is a new tensor too)

    def _upsample(self, x: torch.Tensor) -> torch.Tensor:
        # Why the phase form: conv(interpolate(x)) makes autograd keep the s**2 times larger up-sampled input
        # for the convolution's backward (4x the input at s = 2, 64x at s = 8). Convolving x itself, one output
        # channel per phase, keeps x instead (plus the small derived weight), never materialises the up-sampled
        # tensor, and costs the same FLOPs for K = 3 (fewer for larger kernels, whose taps merge).
        if not self.uses_phases(x):
            if self.scale_factor > 1:
                x = F.interpolate(x, scale_factor=float(self.scale_factor), mode="nearest")
            return self.conv(x)
        weight, bias = self.phase_weight() if torch.is_grad_enabled() else self._frozen_phase_weight(x)
        out = F.conv2d(x, weight, bias, padding=self.phase_kernel_size // 2)
        # Functional, not nn.PixelShuffle, so the module tree is unchanged; it keeps channels_last.
        return F.pixel_shuffle(out, self.scale_factor)


def deconv_geometry(scale_factor: int) -> tuple[int, int]:
    """Kernel size and padding of :class:`Deconv` for stride ``scale_factor``: ``(kernel, padding)``.

    The kernel is a multiple ``m * s`` of the stride, so every output pixel is covered by exactly ``m``
    kernel taps per axis (Odena et al. 2016: uneven overlap is what draws the checkerboard). The output
    size ``(h - 1) * s - 2 * p + k`` equals ``h * s`` iff ``p = (k - s) / 2``, an integer for ``m = 2``
    when ``s`` is even (``s = 2``: kernel 4, padding 1) and for ``m = 3`` when ``s`` is odd (``s = 1``:
    kernel 3, padding 1, an ordinary 3x3 convolution).
    """
    s = check_int(scale_factor, "scale_factor", minimum=1)
    multiple = 2 if s % 2 == 0 else 3
    kernel = multiple * s
    return kernel, (kernel - s) // 2


class Deconv(Upsampler):
    """Transposed convolution with stride ``s``, kernel and padding from :func:`deconv_geometry`."""

    def __init__(self, in_channels: int, out_channels: int, scale_factor: int) -> None:
        super().__init__(in_channels, out_channels, scale_factor)
        kernel, padding = deconv_geometry(scale_factor)
        self.deconv = nn.ConvTranspose2d(in_channels, out_channels, kernel, stride=scale_factor, padding=padding)

    @property
    def output_is_new(self) -> bool:
        return True  # a convolution's output (pixel_shuffle of one is a new tensor too)

    def _upsample(self, x: torch.Tensor) -> torch.Tensor:
        return self.deconv(x)


@torch.no_grad()
def icnr_(weight: torch.Tensor, scale_factor: int, init: Callable[[torch.Tensor], object] | None = None) -> None:
    """ICNR initialisation (Aitken et al. 2017) in place, for a conv followed by ``PixelShuffle(s)``.

    ``weight`` (out * s**2, in, k, k). ``PixelShuffle`` sends channel ``c * s**2 + i * s + j`` to output
    channel ``c`` at sub-pixel offset ``(i, j)``; giving the ``s**2`` channels of each ``c`` the same
    kernel makes the shuffled output equal to nearest-neighbour up-sampling of one ordinary convolution,
    which has no checkerboard.
    """
    s2 = scale_factor**2
    if weight.dim() != 4 or weight.shape[0] % s2 != 0:
        raise ValueError(
            f"icnr_ expects weight of shape (out * {s2}, in, k, k) for scale_factor={scale_factor}, "
            f"got {tuple(weight.shape)}"
        )
    base = torch.empty(weight.shape[0] // s2, *weight.shape[1:], dtype=weight.dtype, device=weight.device)
    # Default: the same distribution nn.Conv2d uses, so ICNR changes only the sharing, not the scale.
    (init or (lambda w: nn.init.kaiming_uniform_(w, a=math.sqrt(5))))(base)
    weight.copy_(base.repeat_interleave(s2, dim=0))


class SubPixel(Upsampler):
    """ESPCN sub-pixel convolution branch (Shi et al. 2016), as SuperDepth uses it for disparities.

    A stack of 3x3, stride-1 convolutions with ReLU at the *input* (low) resolution with
    ``hidden_channels`` outputs (paper: 32, 32, 32, 16), a last 3x3 convolution to
    ``out_channels * s**2`` channels, then ``PixelShuffle(s)``. With ``icnr=True`` the last convolution
    is ICNR-initialised and its bias is shared by each group of ``s**2`` sub-pixel channels, so on a
    constant input the initial output is constant away from the zero-padded border.
    ``hidden_channels=()`` gives the single-layer sub-pixel convolution.
    """

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        scale_factor: int,
        hidden_channels: Sequence[int] = (32, 32, 32, 16),
        icnr: bool = True,
        kernel_size: int = 3,
    ) -> None:
        super().__init__(in_channels, out_channels, scale_factor)
        # Hydra hands a ListConfig; keep plain ints so the module pickles and prints cleanly.
        hidden = tuple(check_int(c, f"hidden_channels[{i}]", minimum=1) for i, c in enumerate(list(hidden_channels)))
        kernel_size = check_int(kernel_size, "kernel_size", minimum=1)
        if kernel_size % 2 == 0:
            raise ValueError(f"kernel_size must be odd so the output stays aligned, got {kernel_size}")
        self.hidden_channels = hidden
        self.icnr = bool(icnr)
        layers: list[nn.Module] = []
        channels = in_channels
        for width in hidden:
            layers += [nn.Conv2d(channels, width, kernel_size, padding=kernel_size // 2), nn.ReLU(inplace=True)]
            channels = width
        last = nn.Conv2d(channels, out_channels * scale_factor**2, kernel_size, padding=kernel_size // 2)
        if self.icnr:
            icnr_(last.weight, scale_factor)
            with torch.no_grad():
                last.bias.copy_(last.bias[:: scale_factor**2].repeat_interleave(scale_factor**2))
        layers.append(last)
        self.body = nn.Sequential(*layers)
        self.shuffle = nn.PixelShuffle(scale_factor)

    @property
    def output_is_new(self) -> bool:
        return True  # a convolution's output (pixel_shuffle of one is a new tensor too)

    def _upsample(self, x: torch.Tensor) -> torch.Tensor:
        return self.shuffle(self.body(x))


class Bilinear(Upsampler):
    """Bilinear interpolation (``align_corners=False``), plus a 1x1 convolution when channels differ.

    Both are linear and commute exactly (a 1x1 convolution mixes channels per pixel; bilinear weights
    mix pixels per channel and sum to one, so the bias passes through), so the convolution runs at
    whichever resolution is cheaper: before interpolating when it reduces channels, after otherwise.
    """

    def __init__(self, in_channels: int, out_channels: int, scale_factor: int) -> None:
        super().__init__(in_channels, out_channels, scale_factor)
        self.project = nn.Conv2d(in_channels, out_channels, 1) if in_channels != out_channels else None

    def _interpolate(self, x: torch.Tensor) -> torch.Tensor:
        if self.scale_factor == 1:
            return x
        # An integer scale_factor gives exactly (h * s, w * s) and, unlike a size read from x.shape,
        # stays a constant when the network is traced for export.
        return F.interpolate(x, scale_factor=float(self.scale_factor), mode="bilinear", align_corners=False)

    @property
    def output_is_new(self) -> bool:
        return self.scale_factor > 1 or self.project is not None  # else _upsample returns x itself

    def _upsample(self, x: torch.Tensor) -> torch.Tensor:
        if self.project is None:
            return self._interpolate(x)
        if self.out_channels < self.in_channels:
            return self._interpolate(self.project(x))
        return self.project(self._interpolate(x))


UPSAMPLERS: dict[str, type[Upsampler]] = {
    "resize_conv": ResizeConv,
    "deconv": Deconv,
    "subpixel": SubPixel,
    "bilinear": Bilinear,
}
"""Up-sampler classes by the names of the Hydra ``upsampler`` group (``conf/upsampler/<name>.yaml``)."""


def upsampler_factory(spec: str | UpsamplerFactory, **kwargs: object) -> UpsamplerFactory:
    """Turn a name from :data:`UPSAMPLERS` or a factory into a factory ``(in, out, s) -> Upsampler``.

    ``kwargs`` are bound as keyword arguments (e.g. ``hidden_channels`` for ``"subpixel"``); they are
    only accepted together with a name, since a factory already carries its own arguments.
    """
    if isinstance(spec, str):
        if spec not in UPSAMPLERS:
            raise ValueError(f"unknown upsampler {spec!r}; expected one of {sorted(UPSAMPLERS)}")
        cls = UPSAMPLERS[spec]
        return functools.partial(cls, **kwargs) if kwargs else cls
    if not callable(spec):
        raise TypeError(
            "upsampler must be a name from "
            f"{sorted(UPSAMPLERS)} or a callable (in_channels, out_channels, scale_factor) -> Upsampler, "
            f"got {type(spec).__name__}"
        )
    if kwargs:
        raise TypeError(f"keyword arguments {sorted(kwargs)} can only be bound to an upsampler given by name")
    return spec


def build_upsampler(spec: str | UpsamplerFactory, in_channels: int, out_channels: int, scale_factor: int) -> Upsampler:
    """Build one up-sampler from a name or factory, checking that the result honours the interface."""
    module = upsampler_factory(spec)(in_channels, out_channels, scale_factor)
    if not isinstance(module, nn.Module):
        raise TypeError(f"upsampler factory {spec!r} returned {type(module).__name__}, expected an nn.Module")
    return module

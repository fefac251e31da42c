# SuperDepth's sub-pixel convolution branch (ESPCN, Shi et al. 2016): 3x3 stride-1 convolutions with
# ReLU on the low-resolution features (hidden_channels, paper: 32, 32, 32, 16), a last convolution to
# out_channels * s^2 channels, PixelShuffle(s); ICNR initialisation of that last convolution.
# A factory: the network calls it as factory(in_channels, out_channels, scale_factor).
_target_: superdepth.networks.upsamplers.SubPixel
_partial_: true
hidden_channels: [32, 32, 32, 16]
icnr: true
kernel_size: 3

# Transposed convolution with stride s and a kernel that is a multiple of s (s = 2: kernel 4,
# padding 1), so every output pixel gets the same number of taps: no checkerboard from uneven overlap.
# A factory: the network calls it as factory(in_channels, out_channels, scale_factor).
_target_: superdepth.networks.upsamplers.Deconv
_partial_: true

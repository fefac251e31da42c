# Bilinear interpolation (align_corners=False) only, with a 1x1 convolution when the channel counts
# differ (in a disparity branch: a 1x1 projection to one channel, interpolated).
# A factory: the network calls it as factory(in_channels, out_channels, scale_factor).
_target_: superdepth.networks.upsamplers.Bilinear
_partial_: true

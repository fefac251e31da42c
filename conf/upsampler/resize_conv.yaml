# Resize-convolution (Odena et al. 2016): nearest-neighbour up-sampling by s, then a 3x3 convolution.
# Godard et al.'s decoder up-sampler and the baseline ("Ours") disparity branch.
# A factory: the network calls it as factory(in_channels, out_channels, scale_factor).
_target_: superdepth.networks.upsamplers.ResizeConv
_partial_: true
kernel_size: 3

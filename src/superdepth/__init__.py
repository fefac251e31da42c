"""SuperDepth: self-supervised, super-resolved monocular depth and ego-motion estimation."""

__version__ = "0.1.0"

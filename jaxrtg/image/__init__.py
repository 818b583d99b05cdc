"""Images: OpenImageIO read/write (PNG, EXR with named channels), display encoding, metrics."""

from jaxrtg.image.display import colormap, error_map, to_display, to_srgb
from jaxrtg.image.io import read, read_channels, write
from jaxrtg.image.metrics import flip, mse, psnr, ssim

__all__ = ["read", "read_channels", "write", "to_srgb", "to_display", "colormap", "error_map",
           "mse", "psnr", "ssim", "flip"]

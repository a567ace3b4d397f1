"""warpsplat: real-time semantic 3D Gaussian Splatting mapping on NVIDIA Warp kernels."""

__version__ = "0.1.0"

from .camera import Camera  # noqa: E402,F401
from .render import RenderOutput, rasterize_features, render  # noqa: E402,F401

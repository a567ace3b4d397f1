"""warpsplat: real-time semantic 3D Gaussian Splatting mapping on NVIDIA Warp kernels."""

__version__ = "0.1.0"

from .lazy import lazy_exports  # noqa: E402

# imported on first use: the command line (warpsplat.cli) starts without torch and Warp
lazy_exports(__name__, {".camera": "Camera", ".render": "RenderOutput rasterize_features render"})

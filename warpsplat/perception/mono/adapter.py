"""A ``transformers`` depth model (Depth Anything V2, DPT, GLPN, ... through
``AutoModelForDepthEstimation``) loaded from a local folder, as a function image -> relative map.

What the output means depends on the model: Depth Anything (relative) and DPT predict an affine-
invariant *inverse* depth, GLPN and metric Depth Anything a depth. :attr:`TransformersDepthModel.inverse`
says which; the scale fit works in that space. Preprocessing: the image is resized (bilinear) so that
both sides are multiples of the model's patch (14 for DINOv2 backbones, 32 otherwise) near
``input_height`` rows, normalised with the folder's ``preprocessor_config.json`` mean/std (ImageNet's
if absent); the output is resized back to the frame.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
import torch.nn.functional as F

from .hf import transformers

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
INVERSE_TYPES = ("depth_anything", "dpt")  # model types whose output is inverse depth (unless metric)


class TransformersDepthModel:
    """``model(rgb [H, W, 3] uint8) -> [H, W] float32`` (inverse depth or depth, see :attr:`inverse`)."""

    def __init__(self, model_dir, device="cpu", input_height: int | None = None, amp: bool = True):
        path = Path(model_dir)
        if not path.is_dir():
            raise FileNotFoundError(f"{path}: no model folder there (expected a transformers model's config.json in it)")
        if not (path / "config.json").is_file():
            raise FileNotFoundError(f"{path}: not a transformers model folder (no config.json)")
        T = transformers()
        try:
            self.model = T.AutoModelForDepthEstimation.from_pretrained(str(path), local_files_only=True)
        except (OSError, ValueError, KeyError) as exc:
            raise ValueError(f"{path}: cannot load a depth model ({type(exc).__name__}: {exc})") from exc
        self.device = torch.device(device)
        self.model = self.model.float().to(self.device).eval()
        cfg = self.model.config
        self.model_type = cfg.model_type
        self.inverse = cfg.model_type in INVERSE_TYPES and getattr(cfg, "depth_estimation_type", "relative") != "metric"
        bb = getattr(cfg, "backbone_config", None)
        self.multiple = int(getattr(bb, "patch_size", 14)) if cfg.model_type == "depth_anything" else 32
        mean, std = IMAGENET_MEAN, IMAGENET_STD
        pre = path / "preprocessor_config.json"
        if pre.is_file():
            p = json.loads(pre.read_text())
            mean, std = p.get("image_mean", mean), p.get("image_std", std)
        self.mean = torch.tensor(mean, dtype=torch.float32, device=self.device).view(1, 3, 1, 1)
        self.std = torch.tensor(std, dtype=torch.float32, device=self.device).view(1, 3, 1, 1)
        self.input_height = input_height
        self.amp = amp

    def num_parameters(self) -> int:
        return int(sum(p.numel() for p in self.model.parameters()))

    def input_size(self, height: int, width: int) -> tuple[int, int]:
        """(h, w) the network sees: multiples of the patch, near ``input_height`` rows (default: the frame's)."""
        h = self.input_height or height
        w = h * width / height
        m = self.multiple
        return max(m, m * round(h / m)), max(m, m * round(w / m))

    def preprocess(self, rgb: torch.Tensor) -> torch.Tensor:
        """[B, 3, H, W] 0..255 -> normalised [B, 3, h, w] at the network's size."""
        x = rgb.float() / 255.0
        h, w = self.input_size(*x.shape[-2:])
        x = F.interpolate(x, (h, w), mode="bilinear", align_corners=False)
        return (x - self.mean) / self.std

    @torch.no_grad()
    def __call__(self, rgb: torch.Tensor) -> torch.Tensor:
        if rgb.dim() != 3 or rgb.shape[-1] != 3:
            raise ValueError(f"rgb must be [H, W, 3], got {tuple(rgb.shape)}")
        H, W = rgb.shape[:2]
        x = self.preprocess(rgb.to(self.device).permute(2, 0, 1)[None])
        use_amp = self.amp and self.device.type == "cuda"
        with torch.autocast("cuda", dtype=torch.float16, enabled=use_amp):
            out = self.model(pixel_values=x).predicted_depth
        out = out.float().view(1, 1, *out.shape[-2:])
        return F.interpolate(out, (H, W), mode="bilinear", align_corners=False)[0, 0]


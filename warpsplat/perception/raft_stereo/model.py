"""RAFT-Stereo (Lipson, Teed and Deng, 3DV 2021) in plain torch.

Feature encoder (``fnet``, or ``conv2`` on the shared backbone), context encoder (``cnet``) whose
outputs initialise the GRU states and, through ``context_zqr_convs``, bias the GRU gates; a 1-D
correlation pyramid (:mod:`.corr`); ``update_block`` refines the field for a number of iterations;
convex upsampling to full resolution.

Checkpoint compatibility with the reference implementation (princeton-vl/RAFT-Stereo, its
``core/raft_stereo.py``, ``update.py``, ``extractor.py`` and ``corr.py`` were read for the layout):
module and parameter names (``fnet``, ``cnet.{conv1,norm1,layer1-5,outputs08/16/32}``,
``conv2``, ``context_zqr_convs.{i}``, ``update_block.{encoder.convc1/c2/f1/f2/conv, gru08/16/32.convz/r/q,
flow_head.conv1/2, mask.0/2}``) and every tensor shape follow it for the same settings; the field
keeps the reference's sign (``x`` of the right-image match minus ``x``, i.e. minus the disparity) and
its input scaling (``2 img / 255 - 1``). :func:`load_reference_state_dict` strips the ``module.``
prefix of its DataParallel checkpoints and drops the modules the reference builds but a configuration
never runs (``layer4/5``, ``outputs16/32``, ``gru16/32`` with fewer GRU levels); everything else must
match exactly (strict). Checked: a sample of the reference's parameter names and shapes for its default
model (:data:`~.config.REFERENCE`, tests/test_raft_stereo.py) and loading a ``module.``-prefixed state
dict of the realtime layout with the reference's extra 3-level modules. Not checked: an actual
published ``.pth`` (none can be downloaded here).
The all-pairs lookup (the reference's default ``reg``) is the same arithmetic as its
``CorrBlock1D``; the optional CUDA sampler is not needed.
"""

from __future__ import annotations

import contextlib

import torch
import torch.nn.functional as F
from torch import nn

from .config import RaftStereoConfig
from .corr import CorrBlock1D
from .extractor import BasicEncoder, MultiBasicEncoder, ResidualBlock
from .update import BasicMultiUpdateBlock

FEATURE_DIM = 256  # matching-feature width (the reference's)


def coords_grid(batch: int, height: int, width: int, device, dtype=torch.float32) -> torch.Tensor:
    """Pixel coordinates (x, y).  # -> [B, 2, H, W]"""
    y, x = torch.meshgrid(torch.arange(height, device=device, dtype=dtype),
                          torch.arange(width, device=device, dtype=dtype), indexing="ij")
    return torch.stack([x, y]).unsqueeze(0).expand(batch, -1, -1, -1).contiguous()


class RAFTStereo(nn.Module):
    """``RAFTStereo(cfg)(image1, image2, iters)`` -> list of full-resolution fields ``[B, 1, H, W]`` (one
    per iteration, minus the disparity) or, with ``test_mode``, ``(low-res field [B, 2, h, w], last
    full-res field)``. Images ``[B, 3, H, W]`` in 0..255 with sides a multiple of ``cfg.pad_multiple``."""

    def __init__(self, cfg: RaftStereoConfig = RaftStereoConfig()):
        super().__init__()
        if not isinstance(cfg, RaftStereoConfig):
            raise TypeError(f"cfg must be a RaftStereoConfig, got {type(cfg).__name__}")
        self.cfg = cfg
        dims = cfg.hidden_dims
        self.cnet = MultiBasicEncoder(output_dim=[dims, dims], norm_fn=cfg.context_norm, downsample=cfg.n_downsample,
                                      levels=cfg.n_gru_layers)
        self.update_block = BasicMultiUpdateBlock(cfg)
        # context level i (1/f, 1/2f, 1/4f) -> gate biases; the reference indexes the widths by i too
        self.context_zqr_convs = nn.ModuleList([nn.Conv2d(dims[i], dims[i] * 3, 3, padding=1)
                                                for i in range(cfg.n_gru_layers)])
        if cfg.shared_backbone:
            self.conv2 = nn.Sequential(ResidualBlock(128, 128, "instance", stride=1),
                                       nn.Conv2d(128, FEATURE_DIM, 3, padding=1))
        else:
            self.fnet = BasicEncoder(output_dim=FEATURE_DIM, norm_fn="instance", downsample=cfg.n_downsample)

    def upsample_flow(self, flow: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Convex combination of each coarse pixel's 3x3 neighbourhood.  # [B, D, h, w], [B, 9 f^2, h, w] -> [B, D, fh, fw]"""
        N, D, H, W = flow.shape
        f = self.cfg.factor
        mask = torch.softmax(mask.float().view(N, 1, 9, f, f, H, W), dim=2)
        up = F.unfold(f * flow.float(), [3, 3], padding=1).view(N, D, 9, 1, 1, H, W)
        up = torch.sum(mask * up, dim=2)  # [N, D, f, f, H, W]
        return up.permute(0, 1, 4, 2, 5, 3).reshape(N, D, f * H, f * W)

    def forward(self, image1: torch.Tensor, image2: torch.Tensor, iters: int | None = None, flow_init=None,
                test_mode: bool = False, amp: bool = False):
        cfg = self.cfg
        iters = cfg.train_iters if iters is None else iters
        if not isinstance(iters, int) or iters < 1:
            raise ValueError(f"iters must be a positive int, got {iters!r}")
        image1 = 2 * (image1 / 255.0) - 1.0
        image2 = 2 * (image2 / 255.0) - 1.0
        use_amp = amp and image1.is_cuda
        autocast = (lambda: torch.autocast("cuda", dtype=torch.float16)) if use_amp else contextlib.nullcontext
        with autocast():
            if cfg.shared_backbone:
                *cnet_list, x = self.cnet(torch.cat((image1, image2), dim=0), dual_inp=True, num_layers=cfg.n_gru_layers)
                fmap1, fmap2 = self.conv2(x).split(x.shape[0] // 2, dim=0)
            else:
                cnet_list = self.cnet(image1, num_layers=cfg.n_gru_layers)
                fmap1, fmap2 = self.fnet([image1, image2])
            net_list = [torch.tanh(x[0]) for x in cnet_list]
            inp_list = [torch.relu(x[1]) for x in cnet_list]
            inp_list = [list(conv(i).split(conv.out_channels // 3, dim=1)) for i, conv in zip(inp_list, self.context_zqr_convs)]
        corr_fn = CorrBlock1D(fmap1, fmap2, num_levels=cfg.corr_levels, radius=cfg.corr_radius)
        B, _, h, w = net_list[0].shape
        coords0 = coords_grid(B, h, w, image1.device)
        coords1 = coords0.clone() if flow_init is None else coords0 + flow_init
        predictions = []
        flow_up = None
        for itr in range(iters):
            coords1 = coords1.detach()
            corr = corr_fn(coords1)
            flow = coords1 - coords0
            with autocast():
                n = cfg.n_gru_layers
                if n == 3 and cfg.slow_fast_gru:
                    net_list = self.update_block(net_list, inp_list, iter32=True, iter16=False, iter08=False, update=False)
                if n >= 2 and cfg.slow_fast_gru:
                    net_list = self.update_block(net_list, inp_list, iter32=n == 3, iter16=True, iter08=False, update=False)
                last = itr == iters - 1
                net_list, up_mask, delta = self.update_block(net_list, inp_list, corr, flow, iter32=n == 3, iter16=n >= 2,
                                                             compute_mask=not test_mode or last)
            delta = delta.float()
            delta = torch.cat([delta[:, :1], torch.zeros_like(delta[:, 1:])], dim=1)  # stay on the epipolar line
            coords1 = coords1 + delta
            if test_mode and not last:
                continue
            flow_up = self.upsample_flow(coords1 - coords0, up_mask)[:, :1]
            predictions.append(flow_up)
        if test_mode:
            return coords1 - coords0, flow_up
        return predictions

    @torch.no_grad()
    def disparity(self, left: torch.Tensor, right: torch.Tensor, iters: int | None = None, amp: bool = True) -> torch.Tensor:
        """Positive disparity of the left view at any size (edge-padded to the multiple the network needs).
        # [B, 3, H, W] 0..255 x2 -> [B, H, W] float32 px"""
        if left.shape != right.shape or left.dim() != 4 or left.shape[1] != 3:
            raise ValueError(f"left and right must both be [B, 3, H, W], got {tuple(left.shape)} and {tuple(right.shape)}")
        H, W = left.shape[-2:]
        m = self.cfg.pad_multiple
        ph, pw = (-H) % m, (-W) % m
        pad = [pw // 2, pw - pw // 2, ph // 2, ph - ph // 2]
        left = F.pad(left.float(), pad, mode="replicate")
        right = F.pad(right.float(), pad, mode="replicate")
        _, up = self(left, right, iters=self.cfg.valid_iters if iters is None else iters, test_mode=True, amp=amp)
        return -up[:, 0, pad[2]:pad[2] + H, pad[0]:pad[0] + W].float()


def _unused_reference_prefixes(cfg: RaftStereoConfig) -> tuple:
    n = cfg.n_gru_layers
    prefixes = []
    if n < 3:
        prefixes += ["cnet.layer5.", "cnet.outputs32.", "update_block.gru32.", "context_zqr_convs.2."]
    if n < 2:
        prefixes += ["cnet.layer4.", "cnet.outputs16.", "update_block.gru16.", "context_zqr_convs.1."]
    return tuple(prefixes)


def load_reference_state_dict(model: RAFTStereo, state_dict: dict) -> RAFTStereo:
    """Load a reference RAFT-Stereo checkpoint (``torch.load(path)``, possibly ``module.``-prefixed) into
    ``model`` built with the checkpoint's settings; see the module docstring for what is dropped."""
    if not isinstance(state_dict, dict):
        raise TypeError(f"state_dict must be a dict, got {type(state_dict).__name__}")
    drop = _unused_reference_prefixes(model.cfg)
    clean = {}
    for k, v in state_dict.items():
        k = k[len("module."):] if k.startswith("module.") else k
        if not k.startswith(drop):
            clean[k] = v
    model.load_state_dict(clean, strict=True)
    return model

"""RAFT-Stereo's update operator (module names as in the reference's ``core/update.py``): a motion
encoder over correlation and disparity, ConvGRUs at up to three resolutions, the disparity-update head
and the convex-upsampling mask head."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .config import RaftStereoConfig

MOTION_DIM = 128  # width of the motion features (the reference's encoder_output_dim)
HEAD_DIM = 256  # hidden width of the flow and mask heads (the reference's)


class FlowHead(nn.Module):
    """Two 3x3 convs: GRU state -> update of the (x, y) field.  # [B, C, h, w] -> [B, 2, h, w]"""

    def __init__(self, input_dim: int = 128, hidden_dim: int = HEAD_DIM, output_dim: int = 2):
        super().__init__()
        self.conv1 = nn.Conv2d(input_dim, hidden_dim, 3, padding=1)
        self.conv2 = nn.Conv2d(hidden_dim, output_dim, 3, padding=1)
        self.relu = nn.ReLU(inplace=True)

    def forward(self, x):
        return self.conv2(self.relu(self.conv1(x)))


class ConvGRU(nn.Module):
    """Convolutional GRU whose gates also get precomputed context terms ``cz, cr, cq``.
    # h [B, C, h, w], inputs [B, *, h, w] -> [B, C, h, w]"""

    def __init__(self, hidden_dim: int, input_dim: int, kernel_size: int = 3):
        super().__init__()
        p = kernel_size // 2
        self.convz = nn.Conv2d(hidden_dim + input_dim, hidden_dim, kernel_size, padding=p)
        self.convr = nn.Conv2d(hidden_dim + input_dim, hidden_dim, kernel_size, padding=p)
        self.convq = nn.Conv2d(hidden_dim + input_dim, hidden_dim, kernel_size, padding=p)

    def forward(self, h, cz, cr, cq, *inputs):
        x = torch.cat(inputs, dim=1)
        hx = torch.cat([h, x], dim=1)
        z = torch.sigmoid(self.convz(hx) + cz)
        r = torch.sigmoid(self.convr(hx) + cr)
        q = torch.tanh(self.convq(torch.cat([r * h, x], dim=1)) + cq)
        return (1 - z) * h + z * q


class BasicMotionEncoder(nn.Module):
    """Correlation and current field -> motion features (the field passes through as the last 2 channels).
    # flow [B, 2, h, w], corr [B, L (2r+1), h, w] -> [B, MOTION_DIM, h, w]"""

    def __init__(self, cfg: RaftStereoConfig):
        super().__init__()
        cor_planes = cfg.corr_levels * (2 * cfg.corr_radius + 1)
        self.convc1 = nn.Conv2d(cor_planes, 64, 1, padding=0)
        self.convc2 = nn.Conv2d(64, 64, 3, padding=1)
        self.convf1 = nn.Conv2d(2, 64, 7, padding=3)
        self.convf2 = nn.Conv2d(64, 64, 3, padding=1)
        self.conv = nn.Conv2d(64 + 64, MOTION_DIM - 2, 3, padding=1)

    def forward(self, flow, corr):
        cor = F.relu(self.convc2(F.relu(self.convc1(corr))))
        flo = F.relu(self.convf2(F.relu(self.convf1(flow))))
        out = F.relu(self.conv(torch.cat([cor, flo], dim=1)))
        return torch.cat([out, flow.to(out.dtype)], dim=1)


def pool2x(x):
    return F.avg_pool2d(x, 3, stride=2, padding=1)


def interp(x, dest):
    return F.interpolate(x, dest.shape[2:], mode="bilinear", align_corners=True).to(x.dtype)


class BasicMultiUpdateBlock(nn.Module):
    """One refinement step over the GRU levels ``net = [1/f, 1/2f, 1/4f]``; each level also hears its
    neighbours (pooled finer, interpolated coarser). Returns the new states, the convex-upsampling mask
    logits (``[B, 9 f^2, h, w]``, scaled by 1/4 as the reference does) and the field update."""

    def __init__(self, cfg: RaftStereoConfig):
        super().__init__()
        self.n_gru_layers = cfg.n_gru_layers
        dims = cfg.hidden_dims
        self.encoder = BasicMotionEncoder(cfg)
        self.gru08 = ConvGRU(dims[2], MOTION_DIM + dims[1] * (cfg.n_gru_layers > 1))
        if cfg.n_gru_layers > 1:
            self.gru16 = ConvGRU(dims[1], dims[0] * (cfg.n_gru_layers == 3) + dims[2])
        if cfg.n_gru_layers > 2:
            self.gru32 = ConvGRU(dims[0], dims[1])
        self.flow_head = FlowHead(dims[2], hidden_dim=HEAD_DIM, output_dim=2)
        factor = cfg.factor
        self.mask = nn.Sequential(nn.Conv2d(dims[2], HEAD_DIM, 3, padding=1), nn.ReLU(inplace=True),
                                  nn.Conv2d(HEAD_DIM, factor * factor * 9, 1, padding=0))

    def forward(self, net, inp, corr=None, flow=None, iter08=True, iter16=True, iter32=True, update=True,
                compute_mask=True):
        net = list(net)
        n = self.n_gru_layers
        if iter32 and n > 2:
            net[2] = self.gru32(net[2], *inp[2], pool2x(net[1]))
        if iter16 and n > 1:
            if n > 2:
                net[1] = self.gru16(net[1], *inp[1], pool2x(net[0]), interp(net[2], net[1]))
            else:
                net[1] = self.gru16(net[1], *inp[1], pool2x(net[0]))
        if iter08:
            motion = self.encoder(flow, corr)
            if n > 1:
                net[0] = self.gru08(net[0], *inp[0], motion, interp(net[1], net[0]))
            else:
                net[0] = self.gru08(net[0], *inp[0], motion)
        if not update:
            return net
        delta = self.flow_head(net[0])
        mask = 0.25 * self.mask(net[0]) if compute_mask else None
        return net, mask, delta

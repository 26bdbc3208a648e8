"""The goal network: frame + command -> goal mask and goal pixel (the paper's goal prediction module).

Image encoder with taps V2, V3, V4 after its stages 2-4 (a compact CNN trained from scratch:
no pretrained vision weights can be had here; anything with the same `taps` interface plugs
in); ConvBlocks bring the taps to one size (1/16 of the frame, `d_model` channels); the
sentence embedding T becomes a few tokens; a DETR-style transformer encoder (shared across
levels) runs over each flattened V_i ⊕ T; the image tokens, reshaped and stacked, feed two
ASPP heads with a skip from stage 1: the goal mask (sigmoid) and the goal heatmap.

The goal pixel is the soft-argmax of the heatmap, not a regression from pooled features:
it keeps the head convolutional (a goal is where its evidence is in the image), it is
differentiable everywhere, which E2E training needs to move the goal, and it is sub-cell
accurate, which a far goal needs (at 36 m one pixel of height is several metres of depth).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn


@dataclass(frozen=True)
class GoalNetConfig:
    width_px: int = 256
    height_px: int = 192
    channels: tuple[int, ...] = (24, 32, 48, 64, 96)  # stem, stages 1-4
    d_model: int = 64
    text_dim: int = 384
    text_tokens: int = 4
    layers: int = 2
    heads: int = 4
    head_channels: int = 48
    mask_threshold: float = 0.4
    # a scalar "the frame shows what the words name" (trained on absent commands, lego_drive.data.absent):
    # without it the mask's peak is the only confidence, and a network trained on goals always in view
    # gives it ~1.0 on frames that show no such place
    presence_head: bool = False


def _conv(cin: int, cout: int, stride: int = 1, k: int = 3, dilation: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, k, stride, padding=dilation * (k // 2), dilation=dilation, bias=False),
                         nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class CompactCNN(nn.Module):
    """Five stride-2 stages; `forward` returns the stage-1 skip (1/4) and V2, V3, V4 (1/8, 1/16, 1/32)."""

    def __init__(self, channels: tuple[int, ...] = (24, 32, 48, 64, 96)):
        super().__init__()
        c0, c1, c2, c3, c4 = channels
        self.stem = _conv(3, c0, 2)
        self.stage1 = nn.Sequential(_conv(c0, c1, 2), _conv(c1, c1))
        self.stage2 = nn.Sequential(_conv(c1, c2, 2), _conv(c2, c2))
        self.stage3 = nn.Sequential(_conv(c2, c3, 2), _conv(c3, c3))
        self.stage4 = nn.Sequential(_conv(c3, c4, 2), _conv(c4, c4))
        self.skip_channels, self.tap_channels = c1, (c2, c3, c4)

    def forward(self, img: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor]]:
        s1 = self.stage1(self.stem(img))
        v2 = self.stage2(s1)
        v3 = self.stage3(v2)
        v4 = self.stage4(v3)
        return s1, [v2, v3, v4]


class ASPP(nn.Module):
    """Atrous spatial pyramid pooling (DeepLab v3+): parallel dilated convs and an image-level branch."""

    def __init__(self, cin: int, cout: int, rates: tuple[int, ...] = (1, 2, 3)):
        super().__init__()
        self.branches = nn.ModuleList([_conv(cin, cout, k=1)] + [_conv(cin, cout, dilation=r) for r in rates])
        self.pool = nn.Sequential(nn.AdaptiveAvgPool2d(1), nn.Conv2d(cin, cout, 1), nn.ReLU(inplace=True))
        self.project = _conv(cout * (len(rates) + 2), cout, k=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        pooled = self.pool(x).expand(-1, -1, x.shape[2], x.shape[3])
        return self.project(torch.cat([b(x) for b in self.branches] + [pooled], dim=1))


class _Decoder(nn.Module):
    """ASPP at 1/16, bilinear x4 to 1/4, fused with the stage-1 skip, one output channel."""

    def __init__(self, cin: int, skip: int, ch: int):
        super().__init__()
        self.aspp = ASPP(cin, ch)
        self.skip = _conv(skip, 16, k=1)
        self.fuse = nn.Sequential(_conv(ch + 16, ch), _conv(ch, ch))
        self.out = nn.Conv2d(ch, 1, 1)

    def forward(self, z: torch.Tensor, s1: torch.Tensor) -> torch.Tensor:
        x = F.interpolate(self.aspp(z), size=s1.shape[2:], mode="bilinear", align_corners=False)
        return self.out(self.fuse(torch.cat([x, self.skip(s1)], dim=1)))


def soft_argmax(logits: torch.Tensor, stride: int) -> torch.Tensor:
    """(B, 1, h, w) heatmap logits -> (B, 2) expected (u, v) in input pixels (cell centres)."""
    B, _, h, w = logits.shape
    p = torch.softmax(logits.reshape(B, -1), dim=1).reshape(B, h, w)
    us = (torch.arange(w, dtype=p.dtype, device=p.device) + 0.5) * stride - 0.5
    vs = (torch.arange(h, dtype=p.dtype, device=p.device) + 0.5) * stride - 0.5
    return torch.stack([(p.sum(1) * us).sum(1), (p.sum(2) * vs).sum(1)], dim=1)


class GoalNet(nn.Module):
    def __init__(self, config: GoalNetConfig = GoalNetConfig(), image_encoder: nn.Module | None = None):
        super().__init__()
        self.cfg = c = config
        if c.width_px % 32 or c.height_px % 32:
            raise ValueError(f"the working resolution {c.width_px}x{c.height_px} must be a multiple of 32")
        self.encoder = image_encoder or CompactCNN(c.channels)
        c2, c3, c4 = self.encoder.tap_channels
        d = c.d_model
        self.blocks = nn.ModuleList([_conv(c2, d, 2), _conv(c3, d, k=1), _conv(c4, d, k=1)])  # to 1/16
        self.gh, self.gw = c.height_px // 16, c.width_px // 16
        self.pos = nn.Parameter(torch.randn(1, self.gh * self.gw, d) * 0.02)
        self.level = nn.Parameter(torch.randn(3, 1, 1, d) * 0.02)
        self.text = nn.Sequential(nn.Linear(c.text_dim, d * c.text_tokens), nn.LayerNorm(d * c.text_tokens))
        self.text_type = nn.Parameter(torch.randn(1, 1, d) * 0.02)
        layer = nn.TransformerEncoderLayer(d, c.heads, dim_feedforward=2 * d, dropout=0.0, batch_first=True)
        self.transformer = nn.TransformerEncoder(layer, c.layers, enable_nested_tensor=False)
        self.mask_head = _Decoder(3 * d, self.encoder.skip_channels, c.head_channels)
        self.goal_head = _Decoder(3 * d, self.encoder.skip_channels, c.head_channels)
        # built last, so the other weights start as they do without it
        self.presence = nn.Sequential(nn.Linear(6 * d, d), nn.ReLU(inplace=True), nn.Linear(d, 1)) \
            if c.presence_head else None

    def forward(self, image: torch.Tensor, text_emb: torch.Tensor) -> dict:
        """image (B, 3, H, W) in [0, 1] at the working resolution; text_emb (B, text_dim).

        Returns mask logits and goal heatmap logits (B, 1, H/4, W/4), the goal pixel (B, 2) and, with
        `presence_head`, the logit (B,) that the frame shows what the words name."""
        s1, taps = self.encoder(image * 2.0 - 1.0)
        B, d = image.shape[0], self.cfg.d_model
        up = F.interpolate(self.blocks[2](taps[2]), size=(self.gh, self.gw), mode="bilinear", align_corners=False)
        feats = [self.blocks[0](taps[0]), self.blocks[1](taps[1]), up]
        t = self.text(text_emb).view(B, self.cfg.text_tokens, d) + self.text_type
        zs = []
        n = self.gh * self.gw
        for i, v in enumerate(feats):
            tokens = v.flatten(2).transpose(1, 2) + self.pos + self.level[i]
            x = self.transformer(torch.cat([tokens, t], dim=1))[:, :n]
            zs.append(x.transpose(1, 2).reshape(B, d, self.gh, self.gw))
        z = torch.cat(zs, dim=1)
        mask = self.mask_head(z, s1)
        heat = self.goal_head(z, s1)
        out = {"mask_logits": mask, "heat_logits": heat, "goal_px": soft_argmax(heat, image.shape[3] // heat.shape[3])}
        if self.presence is not None:  # the text-conditioned features' strongest and mean response
            out["presence_logit"] = self.presence(torch.cat([z.amax((2, 3)), z.mean((2, 3))], dim=1))[:, 0]
        return out

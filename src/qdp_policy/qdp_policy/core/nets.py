"""QDP-Net: the pick-net h1 (a U-Net), the place-net h2 and the theta-net h3 of the paper's Method section.

    h1: s -> (g(s), Q1(s, a_pick))
    h2: (g(s), f(s, a_pick)) -> (w(f(s, a_pick)), Q2(s, a_place))
    h3: (g(s), w(f(s, a_pick)), Q2) -> Q3(s, a_theta)
        with `theta_sees_place`: (g(s), w(f(s, a_pick)), Q2, a_place, Q2(a_place), w(f(s, a_place))) -> Q3

- s is a (B, 1, D, D) float32 grayscale image in [0, 1]; Q1 and Q2 are (B, D, D) maps over pixels;
  Q3 is (B, K) over the primitive's discrete parameter values.
- g(s) is the U-Net's bottleneck feature map together with its skip features: the place-net decodes its
  Q-map through the same skips, so it reuses what the pick-net saw at every scale.
- f(s, a_pick) is the E x E pick-centred crop of s (zero outside the image); w is its encoding.

Two alternative architectures replace the U-Net for the paper's architecture comparison ("these networks
do not share any parameters to decide the action parameters"): `f2f`, Form2Fit-style fully convolutional
encoder-decoders without skips, one per sub-action; and `mvp`, FlingBot's MVP-style shallow spatial value
network, one per sub-action. Both keep the sequential inputs (crop for the place, place Q-map for theta).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

ARCHITECTURES = ("unet", "f2f", "mvp")


@dataclass(frozen=True)
class NetConfig:
    """Sizes of QDP-Net. The defaults are sized for one CPU core; `paper()` is the GPU-sized one."""

    architecture: str = "unet"
    """unet (QDP) | f2f (Form2Fit-style, no sharing) | mvp (MVP-style, no sharing)."""
    image_side_px: int = 128
    """D: side of the square grayscale input [px]."""
    channels: tuple[int, ...] = (16, 32, 64)
    """U-Net channels per level, top to bottom; len - 1 down-samplings by 2."""
    stem_stride: int = 4
    """1: the U-Net's top level runs at D x D; 2 or 4: a strided stem runs it at D/2 or D/4 and the Q-maps
    are up-sampled bilinearly (each halving makes the network about 4x cheaper)."""
    crop_px: int = 32
    """E: side of the pick-centred crop f(s, a_pick) [px]; 32 px is about 0.3 m in the default view."""
    crop_channels: tuple[int, ...] = (8, 16, 32)
    """Crop encoder channels (each followed by a down-sampling by 2)."""
    theta_hidden: int = 128
    """Width of the theta-net's fully connected layer."""
    num_theta: int = 5
    """K: number of discrete parameter values of the primitive."""
    place_pick_offset: bool = False
    """False: the paper's place-net, which knows the pick only through the crop's content and must find where it
    was taken from. True: the place decoder also gets, at every level, two channels holding each pixel's offset
    from the pick ((u - u_pick) / D, (v - v_pick) / D), so Q2 can depend on the pick-to-place vector."""
    theta_sees_place: bool = False
    """False: the paper's theta-net, which sees the whole Q2 map but not the place the action goes to, so every
    parameter value is valued for "a place" rather than the chosen one. True: it also gets, at every cell, the
    offset from the chosen place and from the pick (four channels, as `place_pick_offset`), the encoding of the
    E x E crop at the place (the crop encoder shared with the pick's), and Q2 at the place: Q3(s, pick, place,
    theta) as the sequential factorisation means it, so the values of theta can differ between places."""

    def __post_init__(self) -> None:
        if self.architecture not in ARCHITECTURES:
            raise ValueError(f"net.architecture = {self.architecture!r} is unknown; allowed: {list(ARCHITECTURES)}")
        if len(self.channels) < 2 or any(c < 1 for c in self.channels):
            raise ValueError(f"net.channels = {self.channels} needs at least two positive entries")
        if self.stem_stride not in (1, 2, 4):
            raise ValueError(f"net.stem_stride = {self.stem_stride} must be 1, 2 or 4")
        factor = self.stem_stride * 2 ** (len(self.channels) - 1)
        if self.image_side_px % factor or not 32 <= self.image_side_px <= 512:
            raise ValueError(f"net.image_side_px = {self.image_side_px} must be in [32, 512] and divisible by "
                             f"{factor} (stem stride x 2^(levels - 1))")
        if not (8 <= self.crop_px <= self.image_side_px) or self.crop_px % 2**len(self.crop_channels):
            raise ValueError(f"net.crop_px = {self.crop_px} must be in [8, image_side_px] and divisible by "
                             f"{2 ** len(self.crop_channels)}")
        if not 1 <= self.num_theta <= 64:
            raise ValueError(f"net.num_theta = {self.num_theta} must be in [1, 64]")

    @staticmethod
    def paper(num_theta: int = 5) -> NetConfig:
        """ASR-sized U-Net (32-512 channels, full resolution): about 8 M parameters, for a GPU."""
        return NetConfig(channels=(32, 64, 128, 256, 512), stem_stride=1, crop_px=24 + 8, num_theta=num_theta)


def in_float32(fn: Callable[..., torch.Tensor], *xs: torch.Tensor) -> torch.Tensor:
    """`fn(*xs)`; under `torch.autocast` (a learner's `precision` "bf16") with autocast off and `xs` cast to float32,
    so the Q-value outputs (the 1x1 heads, the theta-net's fully connected layers, the reads off the stem maps) keep
    float32's resolution while the convolutions before them run in bfloat16. Outside autocast it is `fn(*xs)`."""
    device_type = xs[0].device.type
    if not torch.is_autocast_enabled(device_type):
        return fn(*xs)
    with torch.autocast(device_type, enabled=False):
        return fn(*(x.float() for x in xs))


def _block(c_in: int, c_out: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(c_in, c_out, 3, padding=1), nn.ReLU(inplace=True),
                         nn.Conv2d(c_out, c_out, 3, padding=1), nn.ReLU(inplace=True))


class _Encoder(nn.Module):
    """Stem plus down-sampling blocks; returns the per-level features, top first."""

    def __init__(self, cfg: NetConfig, in_channels: int = 1) -> None:
        super().__init__()
        c0 = cfg.channels[0]
        second_stride = 2 if cfg.stem_stride == 4 else 1
        self.stem = nn.Sequential(
            nn.Conv2d(in_channels, c0, 3, stride=min(cfg.stem_stride, 2), padding=1), nn.ReLU(inplace=True),
            nn.Conv2d(c0, c0, 3, stride=second_stride, padding=1), nn.ReLU(inplace=True))
        self.downs = nn.ModuleList(_block(a, b) for a, b in zip(cfg.channels[:-1], cfg.channels[1:]))

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        feats = [self.stem(x)]
        for down in self.downs:
            feats.append(down(F.max_pool2d(feats[-1], 2)))
        return feats


class _Decoder(nn.Module):
    """Up-sampling blocks back to the stem's resolution, then a 1x1 head and the stem's up-sampling."""

    def __init__(self, cfg: NetConfig, bottom_channels: int, skips: bool, extra_channels: int = 0) -> None:
        super().__init__()
        self.skips, self.extra_channels = skips, extra_channels
        chans = list(cfg.channels)
        ups, c = [], bottom_channels
        for c_skip in reversed(chans[:-1]):
            ups.append(_block(c + (c_skip if skips else 0) + extra_channels, c_skip))
            c = c_skip
        self.ups = nn.ModuleList(ups)
        self.head = nn.Conv2d(c, 1, 1)
        self.stem_stride = cfg.stem_stride

    def forward(self, bottom: torch.Tensor, feats: list[torch.Tensor],
                extra: Callable[[tuple[int, int]], torch.Tensor] | None = None,
                upsample: bool = True) -> torch.Tensor:
        """`extra(size)`: (B, extra_channels, *size) maps joined to every up block's input. `upsample` False: the
        map at the stem's resolution, before the bilinear up-sampling (see `value_at_upsampled`)."""
        x = bottom
        for up, skip in zip(self.ups, reversed(feats[:-1])):
            x = F.interpolate(x, size=skip.shape[-2:], mode="nearest")
            parts = [x, skip] if self.skips else [x]
            if self.extra_channels:
                parts.append(extra(tuple(skip.shape[-2:])))
            x = up(torch.cat(parts, 1))
        q = in_float32(self.head, x)
        if upsample and self.stem_stride > 1:
            q = F.interpolate(q, scale_factor=self.stem_stride, mode="bilinear", align_corners=False)
        return q[:, 0]


class _CropEncoder(nn.Module):
    """f(s, a_pick) -> w: conv blocks with down-sampling, global average pool."""

    def __init__(self, cfg: NetConfig) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        c = 1
        for c_out in cfg.crop_channels:
            layers += [nn.Conv2d(c, c_out, 3, padding=1), nn.ReLU(inplace=True), nn.MaxPool2d(2)]
            c = c_out
        self.net = nn.Sequential(*layers)
        self.out_channels = c

    def forward(self, crop: torch.Tensor) -> torch.Tensor:
        return self.net(crop).mean(dim=(-2, -1))


class _ThetaHead(nn.Module):
    """h3: (g, w, Q2) -> Q3 with a conv layer and a fully connected network."""

    def __init__(self, cfg: NetConfig, g_channels: int, w_channels: int) -> None:
        super().__init__()
        self.side_px, self.stem_stride = cfg.image_side_px, cfg.stem_stride
        self.sees_place = cfg.theta_sees_place
        extra_maps = w_channels + 4 if self.sees_place else 0  # the place crop's encoding, place and pick offsets
        self.conv = nn.Sequential(nn.Conv2d(g_channels + w_channels + 1 + extra_maps, cfg.theta_hidden // 2, 3,
                                            padding=1), nn.ReLU(inplace=True))
        self.fc = nn.Sequential(nn.Linear(cfg.theta_hidden // 2 + int(self.sees_place), cfg.theta_hidden),
                                nn.ReLU(inplace=True), nn.Linear(cfg.theta_hidden, cfg.num_theta))

    def forward(self, g: torch.Tensor, w: torch.Tensor, q2: torch.Tensor,
                place: PlaceInput | None = None) -> torch.Tensor:
        """`q2`: the (B, D, D) Q2, or its (B, D / stem, D / stem) map before the up-sampling (the same Q3).
        `place`: the chosen place, required when the net was built with `theta_sees_place`."""
        size = g.shape[-2:]
        if q2.shape[-1] == self.side_px:
            q2_small = F.adaptive_avg_pool2d(q2[:, None], size)
        else:
            q2_small = in_float32(lambda q: pool_upsampled(q, self.stem_stride, size[-1]), q2)
        maps = [g, w[:, :, None, None].expand(-1, -1, *size), q2_small.to(g.dtype)]
        if self.sees_place:
            if place is None:
                raise ValueError("this theta-net (net.theta_sees_place) needs the chosen place: theta(..., place=)")
            maps += [place.w[:, :, None, None].expand(-1, -1, *size),
                     pick_offset_maps(place.place_uv, self.side_px, tuple(size)).to(g.dtype),
                     pick_offset_maps(place.pick_uv, self.side_px, tuple(size)).to(g.dtype)]
        x = self.conv(torch.cat(maps, 1)).amax(dim=(-2, -1))
        if self.sees_place:
            stride = self.side_px // q2.shape[-1]
            q2_at = in_float32(lambda q: value_at_upsampled(q, place.place_uv, stride), q2)
            x = torch.cat([x, q2_at[:, None].to(x.dtype)], 1)
        return in_float32(self.fc, x)


@dataclass
class PlaceInput:
    """What a place-aware theta-net (`theta_sees_place`) gets of the chosen sub-actions."""

    pick_uv: torch.Tensor
    """(B, 2) int64 (u, v) in the D x D image."""
    place_uv: torch.Tensor
    """(B, 2) int64 (u, v)."""
    w: torch.Tensor
    """(B, C): the crop encoder's encoding of the E x E crop centred on the place."""


@dataclass
class PickOutput:
    """What h1 gives: Q1 and the encoding g(s) (bottleneck plus the skip features)."""

    q_pick: torch.Tensor
    """(B, D, D) float32."""
    features: list[torch.Tensor]


class QdpNet(nn.Module):
    """The three sub-action networks, evaluated in sequence by `pick`, `place` and `theta`."""

    def __init__(self, cfg: NetConfig) -> None:
        super().__init__()
        self.cfg = cfg
        shared = cfg.architecture == "unet"
        if cfg.architecture == "mvp":
            # FlingBot's MVP value net is a shallow fully convolutional network: two levels only.
            cfg_small = NetConfig(architecture="mvp", image_side_px=cfg.image_side_px, channels=cfg.channels[:2],
                                  stem_stride=cfg.stem_stride, crop_px=cfg.crop_px, crop_channels=cfg.crop_channels,
                                  theta_hidden=cfg.theta_hidden, num_theta=cfg.num_theta)
            enc_cfg = cfg_small
        else:
            enc_cfg = cfg
        self.enc_cfg = enc_cfg
        bottom = enc_cfg.channels[-1]
        self.pick_encoder = _Encoder(enc_cfg)
        self.pick_decoder = _Decoder(enc_cfg, bottom, skips=shared)
        self.crop_encoder = _CropEncoder(cfg)
        w = self.crop_encoder.out_channels
        # Without sharing, the place and theta networks encode the image themselves.
        self.place_encoder = None if shared else _Encoder(enc_cfg)
        self.theta_encoder = None if shared else _Encoder(enc_cfg)
        offset = 2 if cfg.place_pick_offset else 0
        self.place_decoder = _Decoder(enc_cfg, bottom + w + offset, skips=shared, extra_channels=offset)
        self.theta_head = _ThetaHead(cfg, bottom, w)

    # --- the three sub-action networks ------------------------------------------------------------------
    def pick(self, s: torch.Tensor, upsample: bool = True) -> PickOutput:
        """h1: (B, 1, D, D) -> Q1 (B, D, D) and g(s). `upsample` False: Q1 at the stem's resolution, before its
        bilinear up-sampling, for `value_at_upsampled` (the learner's cheaper path to the same values)."""
        feats = self.pick_encoder(s)
        return PickOutput(self.pick_decoder(feats[-1], feats, upsample=upsample), feats)

    def place(self, s: torch.Tensor, picked: PickOutput, crop: torch.Tensor,
              pick_uv: torch.Tensor | None = None, upsample: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
        """h2: g(s) and the (B, 1, E, E) crop -> (w (B, C), Q2 (B, D, D)); the (B, 2) pick pixels `pick_uv` are
        needed when `place_pick_offset` is set (and ignored otherwise); `upsample` as in `pick`."""
        w = self.crop_encoder(crop)
        feats = picked.features if self.place_encoder is None else self.place_encoder(s)
        bottom = feats[-1]
        w_map = w[:, :, None, None].expand(-1, -1, *bottom.shape[-2:])
        if not self.cfg.place_pick_offset:
            return w, self.place_decoder(torch.cat([bottom, w_map], 1), feats, upsample=upsample)
        if pick_uv is None:
            raise ValueError("this place-net (net.place_pick_offset) needs the pick pixels: place(..., pick_uv=)")
        side = s.shape[-1]

        def offsets(size: tuple[int, int]) -> torch.Tensor:
            return pick_offset_maps(pick_uv, side, size).to(bottom.dtype)

        return w, self.place_decoder(torch.cat([bottom, w_map, offsets(tuple(bottom.shape[-2:]))], 1), feats,
                                     offsets, upsample=upsample)

    def theta(self, s: torch.Tensor, picked: PickOutput, w: torch.Tensor, q_place: torch.Tensor,
              pick_uv: torch.Tensor | None = None, place_uv: torch.Tensor | None = None) -> torch.Tensor:
        """h3: (g(s), w, Q2) -> Q3 (B, K); Q2 up-sampled or not (`place(upsample=)`). The (B, 2) pick and place
        pixels are needed when `theta_sees_place` is set (and ignored otherwise)."""
        g = picked.features[-1] if self.theta_encoder is None else self.theta_encoder(s)[-1]
        place = None
        if self.cfg.theta_sees_place:
            if pick_uv is None or place_uv is None:
                raise ValueError("this theta-net (net.theta_sees_place) needs the pick and place pixels: "
                                 "theta(..., pick_uv=, place_uv=)")
            place = PlaceInput(pick_uv, place_uv, self.crop_encoder(crop_at(s, place_uv, self.cfg.crop_px)))
        return self.theta_head(g, w, q_place, place)


def upsampling_matrix(size: int, stride: int, dtype: torch.dtype = torch.float32,
                      device: torch.device | None = None) -> torch.Tensor:
    """(size * stride, size) U such that U @ x @ U.T is x (size x size) up-sampled as the decoders do it (bilinear,
    `scale_factor` = stride, align_corners False): that up-sampling is separable, so each of its rows is 1-D."""
    eye = torch.eye(size, dtype=dtype, device=device)[:, None, :]
    return F.interpolate(eye, scale_factor=stride, mode="linear", align_corners=False)[:, 0, :].T


def value_at_upsampled(q_low: torch.Tensor, uv: torch.Tensor, stride: int) -> torch.Tensor:
    """(B,) values at the (B, 2) pixels (u, v) of the up-sampled (B, h, h) maps `q_low`, without up-sampling them:
    each is U[v] @ q_low @ U[u] (`upsampling_matrix`), four stem cells' weighted sum. The learner reads its Q1 and
    Q2 so: the same values (to float rounding) and gradients, without the full-size maps and their backward."""
    if stride == 1:
        return q_low[torch.arange(q_low.shape[0], device=q_low.device), uv[:, 1], uv[:, 0]]
    u_mat = upsampling_matrix(q_low.shape[-1], stride, q_low.dtype, q_low.device)
    return torch.einsum("bi,bij,bj->b", u_mat[uv[:, 1]], q_low, u_mat[uv[:, 0]])


def pool_upsampled(q_low: torch.Tensor, stride: int, size: int) -> torch.Tensor:
    """(B, 1, size, size): `F.adaptive_avg_pool2d` of the up-sampled (B, h, h) maps `q_low`, computed as
    M @ q_low @ M.T with M the pooling of the up-sampling matrix (both operators are separable)."""
    u_mat = upsampling_matrix(q_low.shape[-1], stride, q_low.dtype, q_low.device)
    m = F.adaptive_avg_pool1d(u_mat.T[:, None, :], size)[:, 0, :].T
    return (m @ q_low @ m.T)[:, None]


def pick_offset_maps(pick_uv: torch.Tensor, side_px: int, size: tuple[int, int]) -> torch.Tensor:
    """(B, 2, h, w): each cell's centre minus the (B, 2) pick pixel (u, v), over D, for a map of `size` covering
    the D x D image."""
    h, w = size
    dev = pick_uv.device
    u = (torch.arange(w, device=dev, dtype=torch.float32) + 0.5) * (side_px / w) - 0.5
    v = (torch.arange(h, device=dev, dtype=torch.float32) + 0.5) * (side_px / h) - 0.5
    pu = pick_uv[:, 0].to(torch.float32)[:, None, None]
    pv = pick_uv[:, 1].to(torch.float32)[:, None, None]
    du = (u[None, None, :] - pu).expand(-1, h, w)
    dv = (v[None, :, None] - pv).expand(-1, h, w)
    return torch.stack([du, dv], 1) / side_px


def crop_at(images: torch.Tensor, pixels_uv: torch.Tensor, side_px: int) -> torch.Tensor:
    """f(s, a_pick): (B, 1, E, E) crops of (B, 1, D, D) `images` centred on (B, 2) integer (u, v) pixels."""
    half = side_px // 2
    padded = F.pad(images, (half, half, half, half))
    rows = []
    for b in range(images.shape[0]):
        u, v = int(pixels_uv[b, 0]), int(pixels_uv[b, 1])
        rows.append(padded[b, :, v:v + side_px, u:u + side_px])
    return torch.stack(rows)


def training_layout(net: nn.Module, device: torch.device, channels_last: bool = True) -> nn.Module:
    """`net` on `device`, its convolution weights channels-last when `channels_last`: the layout oneDNN (and
    cuDNN) convolve fastest in, which makes the batch-32 updates 1.2x (SDQN) and 1.8x (MVP) faster on one CPU
    core (bench/learning_speed.py). The learners use it; inference keeps the default layout, so evaluations
    stay bit-for-bit what they were. Weights load and save the same either way (state dicts copy values)."""
    return net.to(device=device, memory_format=torch.channels_last if channels_last else torch.contiguous_format)


def parameter_count(net: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in net.parameters() if p.requires_grad)

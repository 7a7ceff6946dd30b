"""qdp_policy.core.nets: Q-map shapes per architecture and stem stride, the pick-centred crop, config checks."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from qdp_policy.core.nets import ARCHITECTURES, NetConfig, QdpNet, crop_at, parameter_count

torch.set_num_threads(1)  # tiny nets gain nothing from threads; the machine's cores belong to training

D_PX = 32
K = 3


def tiny(architecture: str = "unet", stem_stride: int = 2, channels: tuple[int, ...] = (4, 8)) -> NetConfig:
    return NetConfig(architecture=architecture, image_side_px=D_PX, channels=channels, stem_stride=stem_stride,
                     crop_px=8, crop_channels=(4,), theta_hidden=16, num_theta=K)


def forward(net: QdpNet, s: torch.Tensor, pick_uv: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    picked = net.pick(s)
    w, q2 = net.place(s, picked, crop_at(s, pick_uv, net.cfg.crop_px))
    return picked.q_pick, q2, net.theta(s, picked, w, q2)


# --- shapes ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("stem_stride", [1, 2, 4])
@pytest.mark.parametrize("architecture", ARCHITECTURES)
def test_q_maps_have_the_image_shape_and_q3_one_value_per_theta(architecture: str, stem_stride: int) -> None:
    torch.manual_seed(0)
    net = QdpNet(tiny(architecture, stem_stride))
    s = torch.rand(2, 1, D_PX, D_PX)
    q1, q2, q3 = forward(net, s, torch.tensor([[0, 0], [31, 17]]))
    assert q1.shape == (2, D_PX, D_PX)
    assert q2.shape == (2, D_PX, D_PX)
    assert q3.shape == (2, K)
    assert all(torch.isfinite(q).all() for q in (q1, q2, q3))


@pytest.mark.parametrize("architecture", ARCHITECTURES)
def test_place_and_theta_depend_on_the_pick(architecture: str) -> None:
    """The sequential inputs: another pick gives another crop, hence another Q2 and Q3 (same image)."""
    torch.manual_seed(1)
    net = QdpNet(tiny(architecture))
    s = torch.rand(1, 1, D_PX, D_PX)
    q1_a, q2_a, q3_a = forward(net, s, torch.tensor([[5, 5]]))
    q1_b, q2_b, q3_b = forward(net, s, torch.tensor([[25, 20]]))
    assert torch.equal(q1_a, q1_b), "Q1 must not depend on the pick it is used to choose"
    assert not torch.allclose(q2_a, q2_b)
    assert not torch.allclose(q3_a, q3_b)


def test_only_the_unet_shares_the_image_encoder() -> None:
    assert QdpNet(tiny("unet")).place_encoder is None
    for architecture in ("f2f", "mvp"):
        net = QdpNet(tiny(architecture))
        assert net.place_encoder is not None and net.theta_encoder is not None, architecture


def test_mvp_is_shallow_whatever_the_channel_list() -> None:
    net = QdpNet(tiny("mvp", channels=(4, 8, 16)))
    assert len(net.pick_encoder.downs) == 1  # two levels
    assert len(QdpNet(tiny("unet", channels=(4, 8, 16))).pick_encoder.downs) == 2
    s = torch.rand(1, 1, D_PX, D_PX)
    assert net.pick(s).q_pick.shape == (1, D_PX, D_PX)


def test_paper_sized_net_has_about_eight_million_parameters() -> None:
    cfg = NetConfig.paper(num_theta=5)
    assert (cfg.stem_stride, cfg.channels[-1]) == (1, 512)
    assert 4e6 < parameter_count(QdpNet(cfg)) < 16e6


# --- the pick-centred crop ---------------------------------------------------------------------------------
def ramp(side: int) -> torch.Tensor:
    """(1, 1, side, side) with value 1 + row * side + column (so 0 means padding)."""
    return (1.0 + torch.arange(side * side, dtype=torch.float32)).reshape(1, 1, side, side)


def test_crop_is_centred_on_the_pick() -> None:
    image = ramp(6)
    crop = crop_at(image, torch.tensor([[2, 3]]), 4)  # (u, v) = column 2, row 3
    assert crop.shape == (1, 1, 4, 4)
    assert crop[0, 0, 2, 2] == image[0, 0, 3, 2]  # the pick pixel sits at (E/2, E/2)
    torch.testing.assert_close(crop[0, 0], image[0, 0, 1:5, 0:4])


def test_crop_is_zero_padded_at_the_borders() -> None:
    image = ramp(6)
    top_left = crop_at(image, torch.tensor([[0, 0]]), 4)[0, 0]
    assert torch.all(top_left[:2, :] == 0) and torch.all(top_left[:, :2] == 0)
    torch.testing.assert_close(top_left[2:, 2:], torch.tensor([[1.0, 2.0], [7.0, 8.0]]))
    bottom_right = crop_at(image, torch.tensor([[5, 5]]), 4)[0, 0]
    torch.testing.assert_close(bottom_right[:3, :3], image[0, 0, 3:6, 3:6])
    assert torch.all(bottom_right[3, :] == 0) and torch.all(bottom_right[:, 3] == 0)


def test_crops_in_a_batch_come_from_their_own_image_and_pixel() -> None:
    images = torch.cat([ramp(6), -ramp(6)])
    crops = crop_at(images, torch.tensor([[1, 1], [4, 2]]), 2)
    torch.testing.assert_close(crops[0, 0], images[0, 0, 0:2, 0:2])
    torch.testing.assert_close(crops[1, 0], images[1, 0, 1:3, 3:5])


# --- config validation -------------------------------------------------------------------------------------
@pytest.mark.parametrize("changes, field", [
    ({"architecture": "resnet"}, "net.architecture"),
    ({"channels": (8,)}, "net.channels"),
    ({"channels": (8, 0)}, "net.channels"),
    ({"stem_stride": 3}, "net.stem_stride"),
    ({"image_side_px": 100}, "net.image_side_px"),  # not divisible by 4 x 2^2
    ({"image_side_px": 16, "crop_px": 8}, "net.image_side_px"),
    ({"image_side_px": 1024}, "net.image_side_px"),
    ({"crop_px": 4}, "net.crop_px"),
    ({"crop_px": 36}, "net.crop_px"),  # not divisible by 2^3
    ({"crop_px": 256}, "net.crop_px"),  # larger than the image
    ({"num_theta": 0}, "net.num_theta"),
    ({"num_theta": 65}, "net.num_theta"),
])
def test_bad_config_names_the_field(changes: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        NetConfig(**changes)


def test_defaults_are_valid() -> None:
    cfg = NetConfig()
    assert (cfg.image_side_px, cfg.stem_stride) == (128, 4)


def test_pick_offset_maps_hold_each_cells_offset_from_the_pick() -> None:
    from qdp_policy.core.nets import pick_offset_maps

    maps = pick_offset_maps(torch.tensor([[10, 20], [0, 63]]), 64, (64, 64))
    assert maps.shape == (2, 2, 64, 64)
    assert maps[0, 0, 20, 10] == 0 and maps[0, 1, 20, 10] == 0  # zero at the pick itself
    assert maps[0, 0, 5, 42] == pytest.approx((42 - 10) / 64) and maps[0, 1, 5, 42] == pytest.approx((5 - 20) / 64)
    coarse = pick_offset_maps(torch.tensor([[10, 20]]), 64, (8, 8))  # cell (j, i) covers pixels 8i..8i+7
    assert coarse[0, 0, 0, 1] == pytest.approx((11.5 - 10) / 64)
    assert coarse[0, 1, 3, 0] == pytest.approx((27.5 - 20) / 64)


@pytest.mark.parametrize("architecture", ["unet", "f2f", "mvp"])
def test_the_offset_place_net_depends_on_where_the_pick_is(architecture: str) -> None:
    """Same image, same crop content, two pick pixels: the paper's place-net cannot tell them apart, the
    offset one can; both give D x D maps, and the offset one refuses to run without the pick."""
    torch.manual_seed(0)
    cfg = NetConfig(architecture=architecture, image_side_px=64, channels=(4, 8), stem_stride=2, crop_px=8,
                    crop_channels=(4,), theta_hidden=16, num_theta=3)
    s = torch.zeros(1, 1, 64, 64)
    crop = torch.rand(1, 1, 8, 8)
    for offset in (False, True):
        net = QdpNet(dataclasses.replace(cfg, place_pick_offset=offset)).eval()
        with torch.no_grad():
            picked = net.pick(s)
            _, q_a = net.place(s, picked, crop, torch.tensor([[10, 10]]))
            _, q_b = net.place(s, picked, crop, torch.tensor([[50, 40]]))
        assert q_a.shape == (1, 64, 64)
        assert torch.equal(q_a, q_b) is not offset
    with pytest.raises(ValueError, match="needs the pick pixels"):
        net.place(s, picked, crop)


# --- reading the up-sampled maps without up-sampling them ---------------------------------------------------
@pytest.mark.parametrize("stride", [2, 4])
def test_values_and_pooling_of_the_upsampled_map_come_from_the_stem_map(stride: int) -> None:
    import torch.nn.functional as F

    from qdp_policy.core.nets import pool_upsampled, upsampling_matrix, value_at_upsampled

    h = 8
    q_low = torch.randn(3, h, h, generator=torch.Generator().manual_seed(stride), requires_grad=True)
    full = F.interpolate(q_low[:, None], scale_factor=stride, mode="bilinear", align_corners=False)[:, 0]
    side = h * stride
    assert upsampling_matrix(h, stride).shape == (side, h)
    uv = torch.tensor([[0, 0], [side - 1, side - 1], [5, side - 2]])  # corners: the clamped edge weights
    picked = value_at_upsampled(q_low, uv, stride)
    torch.testing.assert_close(picked, full[torch.arange(3), uv[:, 1], uv[:, 0]], rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(pool_upsampled(q_low, stride, 4), F.adaptive_avg_pool2d(full[:, None], 4),
                               rtol=1e-5, atol=1e-6)
    # the gradients too: the loss reaches the stem cells with the up-sampling's weights
    (grad_direct,) = torch.autograd.grad(picked.sum(), q_low)
    (grad_full,) = torch.autograd.grad(full[torch.arange(3), uv[:, 1], uv[:, 0]].sum(), q_low)
    torch.testing.assert_close(grad_direct, grad_full, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("architecture", ARCHITECTURES)
def test_the_heads_give_the_same_q3_from_the_stem_maps(architecture: str) -> None:
    net = QdpNet(tiny(architecture, stem_stride=2)).eval()
    s = torch.rand(2, 1, D_PX, D_PX, generator=torch.Generator().manual_seed(1))
    pick_uv = torch.tensor([[3, 4], [30, 31]])
    with torch.no_grad():
        q1, q2, q3 = forward(net, s, pick_uv)
        picked = net.pick(s, upsample=False)
        w, q2_low = net.place(s, picked, crop_at(s, pick_uv, net.cfg.crop_px), upsample=False)
        assert picked.q_pick.shape == q2_low.shape == (2, D_PX // 2, D_PX // 2)
        torch.testing.assert_close(net.theta(s, picked, w, q2_low), q3, rtol=1e-5, atol=1e-6)

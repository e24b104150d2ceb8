"""lfp/prednet/kernels.py: each inference building block equals the plain operators it replaces."""

import pytest
import torch
import torch.nn.functional as F
from tests.support.prednet_helpers import conv_backend, one_thread  # noqa: F401

from lfp_baxter.lfp.prednet.kernels import (
    ConvBank,
    error_units,
    gate_affine,
    lstm_update,
    max_pool_2x2,
    upsampled_conv_as_subpixel,
)
from lfp_baxter.lfp.prednet.model import hard_sigmoid


@pytest.mark.parametrize("kernel", [1, 3, 5, 7])
def test_convolution_of_an_upsampled_input_as_one_subpixel_convolution(kernel):
    torch.manual_seed(0)
    x, weight = torch.rand(2, 6, 4, 5), torch.randn(8, 3, kernel, kernel)  # 2 groups
    upsampled = F.interpolate(x, scale_factor=2, mode="nearest")
    expected = F.conv2d(upsampled, weight, padding=kernel // 2, groups=2)
    subpixel, size = upsampled_conv_as_subpixel(weight)
    assert size == 2 * ((kernel // 2 + 1) // 2) + 1 and subpixel.shape == (4 * 8, 3, size, size)
    got = F.pixel_shuffle(F.conv2d(x, subpixel, padding=size // 2, groups=2), 2)
    torch.testing.assert_close(got, expected, atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("groups", [1, 3])
@pytest.mark.parametrize("fuse", [True, False])
def test_a_conv_bank_gives_each_convolution_of_its_input(groups, fuse, conv_backend):
    torch.manual_seed(1)
    channels = 4 if groups == 3 else 12  # input channels per group
    x = torch.rand(2, groups * channels, 9, 10)
    parts = [(torch.randn(groups * 5, channels, 3, 3), torch.randn(groups * 5), 1),  # these two fuse
             (torch.randn(groups * 7, channels, 3, 3), None, 1),
             (torch.randn(groups * 2, channels, 5, 5), torch.randn(groups * 2), 1),  # another kernel size
             (torch.randn(groups * 3, channels, 3, 3), None, 2)]  # another dilation
    bank = ConvBank(parts, groups, (1, *x.shape[1:]), fuse=fuse)
    assert len(bank._calls) == (3 if fuse else 4)
    for (weight, bias, dilation), out in zip(parts, bank(x)):
        expected = F.conv2d(x, weight, bias, padding=dilation * (weight.shape[-1] // 2), dilation=dilation,
                            groups=groups)
        assert out.shape == expected.shape
        torch.testing.assert_close(out, expected, atol=1e-4, rtol=1e-5)


def test_the_conv_bank_prepacks_for_onednn_where_it_runs():
    wide, narrow = torch.randn(8, 16, 3, 3), torch.randn(8, 4, 3, 3)
    runs = torch.backends.mkldnn.is_available()
    assert ConvBank([(wide, None, 1)], 1, (1, 16, 6, 6))._calls[0][0].onednn == runs
    assert not ConvBank([(narrow, None, 1)], 1, (1, 4, 6, 6))._calls[0][0].onednn  # few inputs: F.conv2d
    assert ConvBank([(narrow, None, 1)], 4, (1, 16, 6, 6))._calls[0][0].onednn == runs  # grouped: oneDNN
    assert not ConvBank([(wide.double(), None, 1)], 1, (1, 16, 6, 6))._calls[0][0].onednn  # float64


@pytest.mark.parametrize("layout", ["nchw", "channels_last", "channel slice"])
def test_max_pool_2x2_is_the_pooling_layer(layout):
    x = torch.randn(2, 10, 8, 12)
    if layout == "channels_last":
        x = x.contiguous(memory_format=torch.channels_last)
    elif layout == "channel slice":
        x = x.contiguous(memory_format=torch.channels_last)[:, 3:9]
    assert torch.equal(max_pool_2x2(x), F.max_pool2d(x, 2))


def test_error_units_are_both_rectified_differences():
    prediction, target = torch.randn(2, 3, 4, 5), torch.randn(2, 3, 4, 5)
    expected = torch.cat([F.relu(prediction - target), F.relu(target - prediction)], dim=1)
    assert torch.equal(error_units(prediction, target), expected)


def test_the_gate_affine_and_clamp_are_the_keras_hard_sigmoid_and_the_update_the_reference():
    torch.manual_seed(2)
    rows, networks = 3, 2
    raw = torch.randn(2, networks, 4 * rows, 4, 5) * 4  # reaches both ends of the hard sigmoid
    c = torch.randn(1, networks, rows, 4, 5)
    scale, shift = gate_affine(rows, raw.dtype, raw.device)
    assert torch.equal(scale, torch.tensor([0.2] * 9 + [1.0] * 3)) and shift.tolist() == [0.5] * 9 + [0.0] * 3
    pre = (raw * scale[:, None, None] + shift[:, None, None]).unflatten(2, (4, rows))
    r, cell = lstm_update(pre.clone(), c)
    i, f, o = (hard_sigmoid(raw[:, :, k * rows : (k + 1) * rows]) for k in range(3))
    expected_c = f * c + i * torch.tanh(raw[:, :, 3 * rows :])
    torch.testing.assert_close(cell, expected_c, atol=1e-6, rtol=1e-6)
    torch.testing.assert_close(r, o * torch.tanh(expected_c), atol=1e-6, rtol=1e-6)

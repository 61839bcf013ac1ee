"""The network of Sec. 4.2 and its loss: Table 1 parameter counts, shapes, SSIM vs scikit-image."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import torch
from skimage.metrics import structural_similarity

from dsgen.effects import EFFECTS
from dsgen.learn.losses import LOSSES, dssim, get_loss, ssim
from dsgen.learn.model import DeepShader, parameter_count

TABLE_1 = {
    "ao": 71e3,
    "gi": 134e3,
    "dof": 133e3,
    "mb": 133e3,
    "sss": 133e3,
    "multi": 135e3,
    "do": 135e3,
}


@pytest.mark.parametrize("name", list(TABLE_1))
def test_parameter_counts_match_table_1(name):
    spec = EFFECTS[name]
    io = spec.layout
    count = parameter_count(
        DeepShader(io.in_channels, io.out_channels, spec.u0, spec.levels, spec.kernel)
    )
    assert abs(count / TABLE_1[name] - 1) < 0.01, count


def test_rs_and_single_level_networks():
    # RS: Ns -> RGB, u0 16, 5 levels, 5 x 5 kernels: Table 1 says 370 K.
    assert abs(parameter_count(DeepShader(3, 3, 16, 5, 5)) / 370e3 - 1) < 0.01
    # IBL with the paper's nine input channels (Nw, Cw, R): 3.9 K.
    assert parameter_count(DeepShader(9, 3, 300, 1, 1)) == 9 * 300 + 300 + 300 * 3 + 3


def test_levels_have_u0_2n_kernels_in_2n_groups():
    net = DeepShader(6, 1, 8, 6, 3)
    for n, step in enumerate(net.down):
        assert step.conv.out_channels == 8 * 2**n and step.conv.groups == 2**n
    for n, step in enumerate(net.up, start=1):
        assert step.conv.in_channels == 3 * 8 * 2**n and step.conv.groups == 2**n
    assert net.out.conv.out_channels == 1


def test_he_init_keeps_each_steps_second_moment_and_the_coarse_levels_alive():
    """A He-initialised grouped step maps a unit-variance input to a unit second moment (within
    sampling error); through the AO network's 6 levels the coarsest features keep a useful share
    of the input's scale, where PyTorch's default init shrinks them by an order of magnitude."""
    torch.manual_seed(0)
    x = torch.randn(4, 32, 64, 64)
    step = DeepShader(32, 1, 32, 2, 3).down[1]  # 32 -> 64 kernels in 2 groups
    y = step(x)  # convolution and leaky ReLU
    assert float(y.detach().pow(2).mean()) == pytest.approx(float(x.pow(2).mean()), rel=0.1)
    assert float(step.conv.bias.detach().abs().max()) == 0
    rms = {}
    for init in ("he", "torch"):
        torch.manual_seed(1)
        net = DeepShader(6, 1, 8, 6, 3, init=init)
        h = torch.randn(2, 6, 128, 128)
        for n, down in enumerate(net.down):
            h = down(h if n == 0 else torch.nn.functional.avg_pool2d(h, 2))
        rms[init] = float(h.detach().pow(2).mean().sqrt())
    assert rms["he"] > 0.1 and rms["he"] > 5 * rms["torch"], rms
    with pytest.raises(ValueError, match="--init must be one of he, torch"):
        DeepShader(6, 1, 8, 6, 3, init="xavier")


def test_a_frame_is_one_pass_per_reference_channel_of_a_mono_network():
    per_frame = {name: spec.layout.per_frame for name, spec in EFFECTS.items()}
    assert per_frame["ao"] == 1 and per_frame["gi"] == per_frame["dof"] == 3
    assert per_frame["do"] == per_frame["multi"] == per_frame["ibl"] == 1


@pytest.mark.parametrize("size", [(16, 16), (20, 24), (33, 17)])
def test_any_image_size_keeps_its_shape(size):
    x = torch.randn(2, 6, *size)
    assert DeepShader(6, 1, 8, 6, 3)(x).shape == (2, 1, *size)


def test_ssim_agrees_with_scikit_image():
    rng = np.random.default_rng(0)
    for _ in range(3):
        a = rng.random((40, 48)).astype(np.float32)
        b = np.clip(a + rng.normal(0, 0.1, a.shape), 0, 1).astype(np.float32)
        ref = structural_similarity(
            a, b, win_size=7, data_range=1.0, gaussian_weights=False, use_sample_covariance=False
        )
        ours = float(ssim(torch.from_numpy(a)[None, None], torch.from_numpy(b)[None, None], 7, 1))
        assert abs(ours - ref) < 1e-5, (ours, ref)


def test_losses_vanish_on_identical_images_and_dssim_is_bounded():
    rng = torch.Generator().manual_seed(0)
    x = torch.rand(3, 2, 32, 32, generator=rng)
    for name in LOSSES:
        assert float(get_loss(name)(x, x)) == pytest.approx(0.0, abs=1e-6)
    d = dssim(x, torch.rand(3, 2, 32, 32, generator=rng))
    assert torch.all((d >= 0) & (d <= 1)) and torch.all(d > 0.1)
    assert torch.all(dssim(x, 1 - x) > d)  # anti-correlated is worse than unrelated
    with pytest.raises(ValueError, match="unknown loss 'l3'; known: dssim"):
        get_loss("l3")


@pytest.mark.heavy
def test_the_trainer_imports_no_renderer():
    code = "import sys, dsgen.learn.train, dsgen.assess.evaluate; print('mitsuba' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"

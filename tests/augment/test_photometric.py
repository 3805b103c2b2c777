"""Real-camera photometric effects: geometry untouched, inputs untouched, seeded, and each effect does what it says."""

import dataclasses

import pytest
import torch

from cuvo.augment.photometric import CameraEffects

NONE = CameraEffects(grayscale_p=0.0, vignetting_max=0.0, exposure_log_std=0.0, exposure_log_delta=0.0,
                     gamma_range=(1.0, 1.0), gamma_delta=0.0, colour_log_std=0.0, blur_p=0.0,
                     read_noise=(0.0, 0.0), shot_noise=(0.0, 0.0))


def _pair(seed=0, shape=(3, 24, 32)):
    g = torch.Generator().manual_seed(seed)
    return (torch.rand(shape, generator=g) * 200 + 20).round(), (torch.rand(shape, generator=g) * 200 + 20).round()


def test_no_effects_is_identity_and_inputs_untouched():
    a, b = _pair()
    a0, b0 = a.clone(), b.clone()
    out_a, out_b = NONE.apply(a, b, torch.Generator().manual_seed(1))
    assert torch.equal(out_a, a0) and torch.equal(out_b, b0)
    out_a, _ = CameraEffects().apply(a, b, torch.Generator().manual_seed(1))
    assert torch.equal(a, a0) and torch.equal(b, b0)  # the caller's tensors are not modified
    assert out_a.shape == a.shape and out_a.dtype == torch.float32


def test_same_seed_same_draw_and_range():
    a, b = _pair(shape=(2, 3, 24, 32))
    first = CameraEffects().apply(a, b, torch.Generator().manual_seed(5))
    second = CameraEffects().apply(a, b, torch.Generator().manual_seed(5))
    other = CameraEffects().apply(a, b, torch.Generator().manual_seed(6))
    assert all(torch.equal(x, y) for x, y in zip(first, second))
    assert not torch.equal(first[0], other[0])
    for x in first:
        assert x.min() >= 0 and x.max() <= 255 and torch.equal(x, x.round())


def test_grayscale_pair_has_equal_channels_with_luminance():
    a, b = _pair()
    grey = dataclasses.replace(NONE, grayscale_p=1.0)
    out_a, out_b = grey.apply(a, b, torch.Generator().manual_seed(0))
    luminance = (0.299 * a[0] + 0.587 * a[1] + 0.114 * a[2]).round()
    assert torch.equal(out_a[0], out_a[1]) and torch.equal(out_a[1], out_a[2]) and torch.equal(out_b[0], out_b[2])
    assert torch.allclose(out_a[0], luminance, atol=1.0)  # float rounding of /255 * 255 may move a level


def test_vignetting_darkens_corners_not_centre():
    flat = torch.full((3, 33, 33), 200.0)
    vig = dataclasses.replace(NONE, vignetting_max=0.4)
    out, _ = vig.apply(flat, flat, torch.Generator().manual_seed(3))
    assert out[0, 16, 16] == 200.0
    k = 1.0 - out[0, 0, 0] / 200.0  # corner gain 1 - k (r = 1 at the corners)
    assert 0.0 < k <= 0.4 + 1 / 200
    assert torch.equal(out[:, 0, 0], out[:, -1, -1])


def test_exposure_change_between_frames_only_from_delta():
    a, _ = _pair()
    shared = dataclasses.replace(NONE, exposure_log_std=0.3)
    out_a, out_b = shared.apply(a, a, torch.Generator().manual_seed(2))
    assert torch.equal(out_a, out_b)  # one shared gain: the frames stay equal
    assert not torch.equal(out_a, a)
    delta = dataclasses.replace(NONE, exposure_log_delta=0.2)
    out_a, out_b = delta.apply(a, a, torch.Generator().manual_seed(2))
    assert not torch.equal(out_a, out_b)


def test_noise_std_matches_read_noise():
    flat = torch.full((3, 200, 200), 128.0)
    noisy = dataclasses.replace(NONE, read_noise=(4.0, 4.0))
    out, _ = noisy.apply(flat, flat, torch.Generator().manual_seed(4))
    # 120,000 samples: the std estimate's relative error is ~0.2 %; rounding adds 1/12 to the variance
    assert (out - 128.0).std().item() == pytest.approx((16.0 + 1 / 12) ** 0.5, rel=0.02)


def test_blur_keeps_constant_images_and_smooths_edges():
    flat = torch.full((3, 20, 20), 90.0)
    blur = dataclasses.replace(NONE, blur_p=1.0, blur_sigma=(1.0, 1.0))
    out, _ = blur.apply(flat, flat, torch.Generator().manual_seed(0))
    assert torch.allclose(out, flat)
    step = torch.zeros(3, 20, 20)
    step[:, :, 10:] = 200.0
    out, _ = blur.apply(step, step, torch.Generator().manual_seed(0))
    assert 0 < out[0, 5, 9] < 200 and 0 < out[0, 5, 10] < 200


def test_bad_shapes_are_refused():
    with pytest.raises(ValueError, match="expected two"):
        CameraEffects().apply(torch.zeros(1, 8, 8), torch.zeros(1, 8, 8), torch.Generator())

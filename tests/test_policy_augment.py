"""policy.augment: every operation does what its name says, by the numbers; it is per sample, seedable, and one
sample's history shares its draws. (Switched off it is the evaluation view: test_policy_data.py.)"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from policy.augment import AugmentConfig, TrainAugment
from policy.preprocess import IMAGENET_MEAN, IMAGENET_STD, PreprocessConfig

PRE = PreprocessConfig(image_size=64)
OFF = dict(crop_scale=(1.0, 1.0), crop_ratio=(1.0, 1.0), jitter=0.0, hue=0.0, jitter_p=0.0, grayscale_p=0.0,
           blur_p=0.0)  # fmt: skip


def only(**strengths) -> AugmentConfig:
    """Every operation off but ``strengths``, each applied to every sample."""
    return AugmentConfig(**OFF, another_day_p=1.0, **strengths)


def unit(x: torch.Tensor) -> torch.Tensor:
    """Normalized (B, 3, S, S) back to [0, 1]."""
    mean, std = torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), torch.tensor(IMAGENET_STD).view(1, 3, 1, 1)
    return x * std + mean


def gray_batch(n: int = 32, level: int = 128) -> torch.Tensor:
    return torch.full((n, 64, 64, 3), level, dtype=torch.uint8)


def textured(n: int = 8, seed: int = 0) -> torch.Tensor:
    return torch.from_numpy(np.random.default_rng(seed).integers(40, 216, (n, 64, 64, 3), dtype=np.uint8))


def test_it_is_per_sample_seedable_and_leaves_the_global_rng_alone():
    cfg = AugmentConfig(exposure=1.0, shadow=0.6, relight=0.3, shift=0.05)
    batch = textured(1).expand(16, -1, -1, -1).contiguous()  # one frame, 16 times
    state = torch.get_rng_state()
    out = TrainAugment(PRE, cfg, seed=3)(batch)
    assert torch.equal(torch.get_rng_state(), state)
    torch.testing.assert_close(TrainAugment(PRE, cfg, seed=3)(batch), out)
    assert not torch.equal(TrainAugment(PRE, cfg, seed=4)(batch), out)
    assert len({tuple(o.flatten()[:50].tolist()) for o in out}) > 8  # the samples differ from each other


def test_a_samples_history_shares_every_draw():
    cfg = AugmentConfig(exposure=1.0, white_balance=0.5, colour_temperature=0.5, relight=0.5, shadow=0.8,
                        jpeg=0.5, shift=0.1, hue=0.1)  # fmt: skip
    frames = textured(4).unsqueeze(1).expand(-1, 3, -1, -1, -1).contiguous()  # 4 samples x 3 equal frames
    out = TrainAugment(PRE, cfg, seed=1)(frames)
    assert out.shape == (4, 3, 3, 64, 64)
    for sample in out:
        torch.testing.assert_close(sample[0], sample[1])
        torch.testing.assert_close(sample[0], sample[2])
    assert not torch.allclose(out[0, 0], out[1, 0])


def test_exposure_scales_by_at_most_its_stops():
    out = unit(TrainAugment(PRE, only(exposure=1.0), seed=0)(gray_batch(64, 100)))
    gain = out.mean(dim=(1, 2, 3)) / (100 / 255)
    assert gain.min() >= 0.5 - 1e-3 and gain.max() <= 2.0 + 1e-3
    assert gain.min() < 0.7 and gain.max() > 1.4  # the range is used


def test_white_balance_and_colour_temperature_move_red_and_blue_only():
    for name, s in (("white_balance", 0.5), ("colour_temperature", 0.5)):
        out = unit(TrainAugment(PRE, only(**{name: s}), seed=0)(gray_batch(64, 100))).mean(dim=(2, 3))
        red, green, blue = out[:, 0] / (100 / 255), out[:, 1] / (100 / 255), out[:, 2] / (100 / 255)
        torch.testing.assert_close(green, torch.ones(64), atol=3e-3, rtol=0)
        assert red.min() >= 2**-s - 3e-3 and red.max() <= 2**s + 3e-3
        if name == "colour_temperature":  # one warm-cool axis: red and blue move against each other
            torch.testing.assert_close(torch.log2(red), -torch.log2(blue), atol=2e-2, rtol=0)


def test_a_shadow_only_darkens_and_darkens_a_region():
    s = 0.6
    out = unit(TrainAugment(PRE, only(shadow=s), seed=0)(gray_batch(32, 200)))
    ratio = out / (200 / 255)
    assert ratio.max() <= 1 + 3e-3
    darkest = ratio.flatten(1).min(dim=1).values
    assert (darkest <= 1 - 0.3 * s + 0.02).all() and (darkest >= 1 - s - 0.02).all()
    shaded = (ratio < 0.95).float().mean(dim=(1, 2, 3))
    assert (shaded > 0).all() and (shaded < 1).any()  # a region, not the whole frame


def stripe_batch(n: int = 16, bright: int = 200, dark: int = 80) -> torch.Tensor:
    """A bright warm field with a cast shadow across it: rows 28-35 darker, colour kept."""
    frames = torch.empty(n, 64, 64, 3, dtype=torch.uint8)
    frames[..., 0], frames[..., 1], frames[..., 2] = bright, int(0.8 * bright), int(0.6 * bright)
    frames[:, 28:36, :, 0], frames[:, 28:36, :, 1], frames[:, 28:36, :, 2] = dark, int(0.8 * dark), int(0.6 * dark)
    return frames


def test_diffuse_light_lifts_a_shadow_by_its_share_in_log_luminance_and_keeps_the_colour():
    s = 0.6
    out = unit(TrainAugment(PRE, only(diffuse=s), seed=0)(stripe_batch()))
    lit, shade = out[:, :, 4:12, 20:44], out[:, :, 30:34, 20:44]  # away from the shadow; inside it
    unchanged = torch.tensor([200, 160, 120]).view(1, 3, 1, 1).expand_as(lit) / 255
    torch.testing.assert_close(lit, unchanged, atol=4e-3, rtol=0)  # the lit field stays as it was
    before = np.log(80 / 200)
    share = 1 - torch.log(shade[:, 0].mean(dim=(1, 2)) / lit[:, 0].mean(dim=(1, 2))) / before
    assert share.min() >= 0.3 * s - 0.03 and share.max() <= s + 0.03  # a share in [0.3 s, s] of the way up
    assert share.max() - share.min() > 0.15  # the range is used
    torch.testing.assert_close(shade[:, 1] / shade[:, 0], torch.full_like(shade[:, 0], 0.8), atol=0.02, rtol=0)


def test_darkness_darkens_by_its_stops_and_adds_sensor_noise():
    s = 2.0
    out = unit(TrainAugment(PRE, only(darkness=s), seed=0)(gray_batch(64, 200)))
    gain = out.mean(dim=(1, 2, 3)) / (200 / 255)
    assert gain.min() >= 2**-s - 0.01 and gain.max() <= 2 ** (-s / 2) + 0.01
    assert gain.max() - gain.min() > 0.1  # the range is used
    torch.testing.assert_close(out.std(dim=(1, 2, 3)), torch.full((64,), 0.02), atol=2e-3, rtol=0)


def test_relighting_is_a_smooth_gain_field():
    out = unit(TrainAugment(PRE, only(relight=0.5), seed=0)(gray_batch(16, 120)))
    gain = out / (120 / 255)
    assert gain.std(dim=(1, 2, 3)).min() > 0.01  # light from somewhere else
    step = (gain[..., 1:] - gain[..., :-1]).abs().amax(dim=(1, 2, 3))
    spread = gain.amax(dim=(1, 2, 3)) - gain.amin(dim=(1, 2, 3))
    assert (step < spread / 8).all()  # no edges: it moves light across the frame, it draws nothing


def test_jpeg_compresses_without_ruining_the_frame():
    batch = textured(8)
    out = unit(TrainAugment(PRE, only(jpeg=1.0), seed=0)(batch))
    clean = batch.permute(0, 3, 1, 2).float() / 255
    error = (out - clean).abs().mean(dim=(1, 2, 3))
    assert (error > 1e-3).all() and (error < 0.2).all()


def test_shift_translates_the_frame_by_at_most_its_fraction():
    ramp = torch.linspace(0, 255, 64).round().to(torch.uint8)
    batch = ramp.view(1, 1, 64, 1).expand(16, 64, 64, 3).contiguous()  # brightness grows left to right
    out = unit(TrainAugment(PRE, only(shift=0.1), seed=0)(batch))[:, 0, 32, 16:48]
    clean = (ramp.float() / 255)[16:48]
    pixels = (out - clean).mean(dim=1) / (clean[1] - clean[0])  # the ramp's offset, in pixels
    assert pixels.abs().max() <= 0.1 * 64 + 0.5 and pixels.abs().max() > 2


def depth_batch(n: int = 32) -> torch.Tensor:
    return torch.full((n, 192, 256), 1.5)


def depth_of(cfg: AugmentConfig, n: int = 32) -> torch.Tensor:
    return TrainAugment(PRE, cfg, seed=0).depth(depth_batch(n))


def test_depth_dropout_blanks_rectangles_of_up_to_its_share():
    s = 0.3
    out = depth_of(only(depth_dropout=s))
    blank = (out == 0).float().mean(dim=(1, 2))
    assert (blank > 0.005).all() and (blank <= s + 0.05).all()
    assert torch.equal(out[out != 0], torch.full_like(out[out != 0], 1.5))  # the rest is untouched


def test_depth_far_reads_rectangles_farther_by_up_to_its_metres():
    s = 1.0
    extra = depth_of(only(depth_far=s)) - 1.5
    changed = extra[extra.abs() > 1e-6]
    assert changed.min() >= 0.3 * s - 1e-5 and changed.max() <= s + 1e-5
    share = (extra.abs() > 1e-6).float().mean(dim=(1, 2))
    assert (share >= 0.15**2 - 1e-3).all() and (share < 0.6).all()


def test_depth_noise_has_its_relative_spread():
    out = depth_of(only(depth_noise=0.02), n=8)
    relative = out / out.mean(dim=(1, 2), keepdim=True) - 1
    assert relative.std().item() == pytest.approx(0.02, rel=0.1)


def test_an_operation_can_have_its_own_probability():
    base = gray_batch(200, 200)
    never = unit(TrainAugment(PRE, only(darkness=2.0, probability={"darkness": 0.0}), seed=0)(base))
    torch.testing.assert_close(never, torch.full_like(never, 200 / 255), atol=3e-3, rtol=0)
    cfg = AugmentConfig(**OFF, another_day_p=1.0, darkness=2.0, exposure=0.5, probability={"darkness": 0.25})
    dark = unit(TrainAugment(PRE, cfg, seed=0)(base)).mean(dim=(1, 2, 3)) < 0.5 * 200 / 255  # only darkness does that
    assert 0.15 < dark.float().mean() < 0.35  # about a quarter, while exposure stays at another_day_p
    with pytest.raises(ValueError, match="augment.probability names no operation"):
        AugmentConfig(probability={"dark": 0.2})
    with pytest.raises(ValueError, match="augment.probability.darkness"):
        AugmentConfig(probability={"darkness": 1.5})


def test_bad_settings_are_refused_by_name():
    with pytest.raises(ValueError, match="augment.shadow"):
        AugmentConfig(shadow=-0.1)
    with pytest.raises(ValueError, match="augment.jpeg"):
        AugmentConfig(jpeg=2.0)
    with pytest.raises(ValueError, match="no setting"):
        AugmentConfig.from_dict({"shadows": 0.5})
    assert AugmentConfig.from_dict({"shadow": 0.5, "crop_scale": [0.9, 1.0]}).another_day() == {"shadow": 0.5}

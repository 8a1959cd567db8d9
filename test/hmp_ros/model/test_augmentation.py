"""Augmentation of training windows: mirroring, scaling, time warping, noise."""

import numpy as np
import pytest
import torch

from hmp_ros import cli
from hmp_ros.kinematics import HumanModel
from hmp_ros.model.augmentation import (AUGMENTATIONS, MIRROR_PERMUTATION, augment_batch,
                                        input_noise, mirror, parse_augmentations,
                                        scale_motion, source_length, time_warp)
from hmp_ros.model.checkpoint import load_checkpoint
from hmp_ros.model.continuity import canonical_windows
from hmp_ros.skeleton import KEY_POINTS, STATE_NAMES


def _swap_side(name: str) -> str:
    return {'l': 'r', 'r': 'l'}[name[0]] + name[1:] if name[0] in 'lr' else name


def test_mirrored_state_is_the_mirror_image_of_the_body(real_clips):
    window = canonical_windows(real_clips[0].expmap[:45])
    model = HumanModel.default()               # the symmetric default adult
    points = model.torch_key_points(torch.from_numpy(window), 'expmap').numpy()
    mirrored = model.torch_key_points(torch.from_numpy(mirror(window)), 'expmap').numpy()
    swap = [KEY_POINTS.index(_swap_side(n)) for n in KEY_POINTS]
    expected = points[:, swap] * np.array([-1.0, 1.0, 1.0])
    np.testing.assert_allclose(mirrored, expected, atol=1e-9)
    np.testing.assert_allclose(mirror(mirror(window)), window)
    # Every left joint is exchanged with its right twin, nothing else moves.
    for i, j in enumerate(MIRROR_PERMUTATION):
        assert STATE_NAMES[j] == _swap_side(STATE_NAMES[i])


def test_scaling_scales_the_base_displacement_only(make_windows):
    windows = make_windows(4, 30).astype(np.float64)
    scaled = scale_motion(windows, np.array([0.9, 1.0, 1.1, 1.05]))
    move = windows[:, -1, :3] - windows[:, 0, :3]
    np.testing.assert_allclose(scaled[:, -1, :3] - scaled[:, 0, :3],
                               move * np.array([0.9, 1.0, 1.1, 1.05])[:, None])
    np.testing.assert_array_equal(scaled[:, :, 3:], windows[:, :, 3:])


def test_time_warp_replays_faster_or_slower():
    ramp = np.tile(np.arange(80.0)[None, :, None], (2, 1, 66))      # value = source frame
    out = time_warp(ramp, np.array([1.25, 0.8]), 60)
    np.testing.assert_allclose(out[0, :, 0], 1.25 * np.arange(60))
    np.testing.assert_allclose(out[1, :, 0], 0.8 * np.arange(60))
    np.testing.assert_array_equal(time_warp(ramp, np.ones(2), 60), ramp[:, :60])
    assert source_length(60, ('warp',)) == 75 and source_length(60, ('mirror',)) == 60
    with pytest.raises(ValueError, match='needs'):
        time_warp(ramp[:, :70], np.array([1.25, 1.0]), 60)


def test_augmented_batch_has_the_training_length_and_is_deterministic(make_windows):
    windows = canonical_windows(make_windows(8, 75))
    a = augment_batch(windows, 60, AUGMENTATIONS, np.random.default_rng(3))
    b = augment_batch(windows, 60, AUGMENTATIONS, np.random.default_rng(3))
    assert a.shape == (8, 60, 66) and np.isfinite(a).all()
    np.testing.assert_array_equal(a, b)
    # Exp-maps stay continuous (no 2 pi jumps) after warping and mirroring.
    assert np.abs(np.diff(a[:, :, 3:], axis=1)).max() < 0.5
    noise = input_noise((10000, 66), np.random.default_rng(0))
    assert noise[:, :3].std() == pytest.approx(0.002, rel=0.05)
    assert noise[:, 3:].std() == pytest.approx(0.005, rel=0.05)
    smaller = input_noise((10000, 66), np.random.default_rng(0), scale=0.2)
    assert smaller[:, :3].std() == pytest.approx(0.0004, rel=0.05)
    assert smaller[:, 3:].std() == pytest.approx(0.001, rel=0.05)


def test_augmentation_names_are_checked():
    assert parse_augmentations('all') == AUGMENTATIONS
    assert parse_augmentations('none') == ()
    assert parse_augmentations('warp, mirror') == ('mirror', 'warp')
    with pytest.raises(ValueError, match='unknown augmentation flip'):
        parse_augmentations('mirror,flip')


def test_cli_trains_with_every_augmentation_and_a_held_out_style(real_clips, tmp_path, capsys):
    from hmp_ros import dataset
    # The same capture filed under a second style (the fixture's clips share one).
    other = next(f'dataset-2_walk_normal_{i:03d}' for i in range(900, 1000)
                 if not dataset.is_test_file(f'dataset-2_walk_normal_{i:03d}'))
    copy = tmp_path / f'{other}.bvh'
    copy.write_bytes(open(real_clips[0].source, 'rb').read())
    files = [m.source for m in real_clips] + [str(copy)]
    out = tmp_path / 'aug.safetensors'
    common = ['train', '--data', *files, '--out', str(out), '--hidden', '8', '--layers', '1',
              '--epochs', '50', '--batch', '16', '--no-progress', '--device', 'cpu',
              '--cache-dir', str(tmp_path / 'cache'), '--augment', 'all', '--max-steps', '3']
    assert cli.main(common + ['--hold-out-style', 'normal']) == 0
    ckpt = load_checkpoint(out)
    assert ckpt.spec.training['held_out_styles'] == ['normal']
    assert ckpt.spec.training['styles'] == ['active']
    assert ckpt.spec.training['val_files'] == 1
    assert 'warp' in ckpt.spec.training['augmentation']
    assert load_checkpoint(tmp_path / 'aug.last.safetensors').resume['step'] == 3
    capsys.readouterr()
    assert cli.main(common + ['--hold-out-style', 'sleepy']) == 1
    assert 'no such style' in capsys.readouterr().err


def test_batches_carry_the_scaled_input_noise_on_the_observed_frames_only(make_windows):
    from hmp_ros.model.training import TrainConfig, _EpochBatches

    windows = canonical_windows(make_windows(64, 60))
    data = _EpochBatches(windows, [list(range(64))], seed=0, epoch=0, rank=0, start=0,
                         length=60, augment=('noise',), observed=30, noise_scale=0.2)
    clean, noisy = data[0]
    diff = (noisy - clean).double().numpy()
    assert np.abs(diff[:, 30:]).max() == 0
    assert diff[:, :30, 3:].std() == pytest.approx(0.001, rel=0.05)
    with pytest.raises(ValueError, match='noise_scale'):
        TrainConfig(out='model.safetensors', noise_scale=0.0)


def test_a_noise_fraction_leaves_the_other_windows_clean(make_windows):
    from hmp_ros.model.training import TrainConfig, _EpochBatches

    windows = canonical_windows(make_windows(64, 60))

    def noisy_windows(fraction):
        data = _EpochBatches(windows, [list(range(64))], seed=0, epoch=0, rank=0, start=0,
                             length=60, augment=('noise',), observed=30, noise_fraction=fraction)
        clean, noisy = data[0]
        return (noisy - clean).abs().amax(dim=(1, 2)).numpy() > 0, clean

    every, clean_all = noisy_windows(1.0)
    half, clean_half = noisy_windows(0.5)
    assert every.all()
    assert 16 <= half.sum() <= 48, half.sum()       # about half, binomial(64, 0.5)
    torch.testing.assert_close(clean_half, clean_all)   # the same windows, the same noise draw
    for bad in (0.0, 1.5, float('nan')):
        with pytest.raises(ValueError, match='noise_fraction'):
            TrainConfig(out='model.safetensors', noise_fraction=bad)
    from hmp_ros.model.training import augmentation_label
    label = augmentation_label(TrainConfig(out='m.safetensors', augment=('mirror', 'noise'),
                                           noise_scale=0.2, noise_fraction=0.5))
    assert label == 'rotation, mirror, noise x 0.2 on 0.5 of the windows'


def test_uniform_noise_gives_each_window_its_own_level(make_windows):
    from hmp_ros.model.training import TrainConfig, _EpochBatches, augmentation_label

    windows = canonical_windows(make_windows(64, 60))
    data = _EpochBatches(windows, [list(range(64))], seed=0, epoch=0, rank=0, start=0,
                         length=60, augment=('noise',), observed=30, noise_scale=2.0,
                         noise_uniform=True)
    clean, noisy = data[0]
    sigma = (noisy - clean)[:, :30, 3:].double().std(dim=(1, 2)).numpy() / 0.005
    assert sigma.max() < 2.1 and sigma.min() < 0.3          # from (nearly) none ...
    assert sigma.max() > 1.6 and 0.7 < np.median(sigma) < 1.3   # ... to 2 x, about 1 x typical
    label = augmentation_label(TrainConfig(out='m.safetensors', augment=('noise',),
                                           noise_scale=2.0, noise_uniform=True))
    assert label == 'rotation, noise x U(0, 2)'


def test_the_base_noise_scales_on_its_own(make_windows):
    from hmp_ros.model.training import TrainConfig, _EpochBatches, augmentation_label

    windows = canonical_windows(make_windows(64, 60))

    def noise(base_scale):
        data = _EpochBatches(windows, [list(range(64))], seed=0, epoch=0, rank=0, start=0,
                             length=60, augment=('noise',), observed=30,
                             noise_base_scale=base_scale)
        clean, noisy = data[0]
        return (noisy - clean)[:, :30].double()

    none, half, full = noise(0.0), noise(0.5), noise(1.0)
    assert none[..., :3].abs().max() == 0 and none[..., 3:].std() == pytest.approx(0.005, rel=0.05)
    assert half[..., :3].std() == pytest.approx(0.001, rel=0.1)
    torch.testing.assert_close(half[..., 3:], full[..., 3:])     # the rotations' noise unchanged
    with pytest.raises(ValueError, match='noise_base_scale'):
        TrainConfig(out='model.safetensors', noise_base_scale=-1.0)
    assert augmentation_label(TrainConfig(out='m.safetensors', augment=('noise',),
                                          noise_base_scale=0.0)) == 'rotation, noise (base x 0)'


def test_anchored_targets_carry_the_noise_of_the_frame_they_extrapolate(make_windows):
    from hmp_ros.model.training import TrainConfig, _EpochBatches, augmentation_label

    windows = canonical_windows(make_windows(64, 60))

    def batch(anchored):
        return _EpochBatches(windows, [list(range(64))], seed=0, epoch=0, rank=0, start=0,
                             length=60, augment=('noise',), observed=30,
                             noise_anchored=anchored)[0]

    clean, noisy = batch(False)
    target, anchored_noisy = batch(True)
    torch.testing.assert_close(anchored_noisy, noisy)          # the same input
    noise = (noisy - clean)[:, :30]
    moved = target - clean
    # Teacher-forced frame t (2 .. 29) is extrapolated from observed frame t - 1 ...
    torch.testing.assert_close(moved[:, 2:30], noise[:, 1:29])
    # ... and every predicted frame from the last observed one.
    torch.testing.assert_close(moved[:, 30:], noise[:, 29:30].expand(-1, 30, -1))
    assert float(noise[:, 29].abs().max()) > 0
    assert augmentation_label(TrainConfig(out='m.safetensors', augment=('noise',),
                                          noise_anchored=True)) == 'rotation, noise, anchored'

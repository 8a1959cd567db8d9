"""Training on real motion capture: the loss goes down; checkpoints; resume; CLI."""

import numpy as np
import torch

from hmp_ros import cli, dataset
from hmp_ros.model.augmentation import rotate_about_vertical
from hmp_ros.model.checkpoint import load_checkpoint
from hmp_ros.model.continuity import canonical_windows
from hmp_ros.model.predictor import MotionPredictor
from hmp_ros.model.training import (TrainConfig, prepare_windows, split_validation, train,
                                    validate)


def test_rotation_about_vertical_rotates_the_body(real_clips):
    motion = real_clips[0]
    window = canonical_windows(motion.expmap[None, :60])
    theta = np.array([2.5])
    turned = rotate_about_vertical(window, theta)
    points = motion.model.torch_key_points(torch.from_numpy(window), 'expmap').numpy()
    points2 = motion.model.torch_key_points(torch.from_numpy(turned), 'expmap').numpy()
    c, s = np.cos(2.5), np.sin(2.5)
    rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    pivot = window[0, 0, :3]
    expected = (points - pivot) @ rz.T + pivot
    np.testing.assert_allclose(points2, expected, atol=1e-9)
    np.testing.assert_array_equal(turned[..., 6:], window[..., 6:])  # joints untouched
    # exp-maps stay continuous in time (no 2 pi jumps) and start canonical
    assert np.abs(np.diff(turned[0, :, 3:6], axis=0)).max() < 0.3
    assert np.linalg.norm(turned[0, 0, 3:6]) <= np.pi + 1e-9


def test_validation_split_is_by_file_deterministic_and_per_content():
    names = [f'f{i}' for i in range(40)]
    contents = ['walk'] * 20 + ['wave'] * 20
    held = split_validation(names, contents, 0.1)
    assert held == split_validation(names, contents, 0.1)
    assert sum(held[:20]) == 2 and sum(held[20:]) == 2
    assert split_validation(names[:1], contents[:1], 0.1) == [False]
    assert not any(split_validation(names, contents, 0.0))


def test_short_real_training_lowers_the_loss(real_clips, tmp_path):
    windows = prepare_windows(dataset.make_windows(real_clips, 30, 30, stride=4))
    assert len(windows) >= 40
    train_w, val_w = windows[::2], windows[1::2]
    config = TrainConfig(out=tmp_path / 'm.safetensors', hidden=32, layers=2, epochs=100,
                         batch=16, lr=3e-3, seed=1, val_every=1000, progress=False)
    config.epochs = max(1, 80 // (len(train_w) // 16))  # about 80 steps
    result = train(config, train_w, val_w)
    first = result.history[0]['train_loss']
    losses = [h['train_loss'] for h in result.history]
    assert result.steps >= 60
    ckpt = load_checkpoint(config.out)
    # Compare the untrained network (same seed, same statistics) with the trained one.
    torch.manual_seed(config.seed)
    untrained = ckpt.spec.build()
    before = validate(untrained, val_w, 30, 1.0, result_ctx())['val_loss']
    after = validate(ckpt.network(), val_w, 30, 1.0, result_ctx())['val_loss']
    assert after < 0.6 * before, (before, after, losses)
    assert losses[-1] < first
    # The shipped-style checkpoint predicts through the public API.
    predictor = MotionPredictor.from_checkpoint(config.out)
    out = predictor.predict(real_clips[0].expmap[:30], 30)
    assert out.shape == (30, 66)


def result_ctx():
    from hmp_ros.model.distributed import DistributedContext
    return DistributedContext()


def test_resume_continues_exactly(real_clips, tmp_path):
    windows = prepare_windows(dataset.make_windows(real_clips[:2], 30, 30, stride=10))
    common = dict(hidden=8, layers=1, batch=8, lr=1e-3, seed=3, progress=False, val_every=1000)
    straight = train(TrainConfig(out=tmp_path / 'a.safetensors', epochs=2, **common),
                     windows, None)
    first = train(TrainConfig(out=tmp_path / 'b.safetensors', epochs=1, **common), windows, None)
    resumed = train(TrainConfig(out=tmp_path / 'b.safetensors', epochs=2,
                                resume=tmp_path / 'b.last.safetensors', **common), windows, None)
    assert resumed.steps == straight.steps == 2 * first.steps
    for (name, a), b in zip(straight.network.state_dict().items(),
                            resumed.network.state_dict().values()):
        assert torch.allclose(a, b, atol=1e-6), name
    assert load_checkpoint(tmp_path / 'b.last.safetensors').resume['epoch'] == 2


def test_cli_trains_from_bvh_and_resumes(real_clips, tmp_path, capsys):
    files = [m.source for m in real_clips]
    out = tmp_path / 'cli.safetensors'
    args = ['train', '--data', *files, '--out', str(out), '--hidden', '8', '--layers', '1',
            '--epochs', '1', '--batch', '32', '--lr', '1e-3', '--no-progress',
            '--cache-dir', str(tmp_path / 'cache'), '--device', 'cpu']
    assert cli.main(args) == 0
    ckpt = load_checkpoint(out)
    assert ckpt.spec.network.hidden == 8
    assert ckpt.spec.training['train_files'] + ckpt.spec.training['val_files'] == 3
    assert ckpt.spec.training['val_files'] == 1  # held out by file
    steps = load_checkpoint(tmp_path / 'cli.last.safetensors').resume['step']
    args[args.index('--epochs') + 1] = '2'
    # (the resumed run assembles its batches in a worker process)
    assert cli.main(args + ['--workers', '1',
                            '--resume', str(tmp_path / 'cli.last.safetensors')]) == 0
    last = load_checkpoint(tmp_path / 'cli.last.safetensors')
    assert last.resume['epoch'] == 2 and last.resume['step'] == 2 * steps
    capsys.readouterr()
    # Expected failures are one clean error line.
    assert cli.main(args + ['--resume', str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'not a resumable checkpoint' in err[0]
    if not torch.cuda.is_available():
        assert cli.main(args[:-2] + ['--device', 'cuda']) == 1
        assert 'CUDA' in capsys.readouterr().err
    assert cli.main(['train', '--data', str(tmp_path / 'nothing'), '--out', str(out)]) == 1


def test_paper_size_flag_trains_a_3_x_1000_network(real_clips, tmp_path):
    out = tmp_path / 'paper.safetensors'
    args = ['train', '--data', real_clips[0].source, '--out', str(out), '--paper-size',
            '--batch', '2', '--max-minutes', '0.001', '--val-fraction', '0', '--no-progress',
            '--cache-dir', str(tmp_path / 'cache'), '--device', 'cpu']
    assert cli.main(args) == 0
    ckpt = load_checkpoint(out)
    assert (ckpt.spec.network.layers, ckpt.spec.network.hidden) == (3, 1000)
    assert ckpt.state_dict['gru.weight_hh_l2'].shape == (3000, 1000)

"""``hmp train``: train the human motion network on bags or BVH files.

    hmp train --data ../shared/data/bandai-namco-2 --out models/hmp_default.safetensors

Only the *training* split of the data is used (``hmp_ros.dataset``); a part
of those files is held out for validation. Writes the best checkpoint to
``--out`` and the latest (resumable) one next to it as ``<out>.last``.
Runs under ``torchrun`` for several processes or nodes
(:mod:`hmp_ros.model.distributed`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..cli import CommandError


def configure(parser: argparse.ArgumentParser) -> None:
    data = parser.add_argument_group('data')
    data.add_argument('--data', nargs='+', action='extend', required=True, metavar='PATH',
                      help='bags, .bvh files, directories or .tar.xz archives (repeatable)')
    data.add_argument('--cache-dir', type=Path, default=None,
                      help='where archives are extracted and BVH conversions cached')
    data.add_argument('--observed', type=int, default=30, help='observed frames per window (30)')
    data.add_argument('--predicted', type=int, default=30, help='predicted frames per window (30)')
    data.add_argument('--stride', type=int, default=5, help='frames between window starts (5)')
    data.add_argument('--still-start', action='store_true',
                      help='also train on windows that observe the person standing still '
                           'before a clip that starts at rest (the first frame held, as '
                           'the reaching experiment pads), and on padded short clips')
    data.add_argument('--hold-out-style', action='append', default=[], metavar='STYLE',
                      help='leave this capture style (active, elderly, ...; repeatable) out of '
                           'training and validate on its training-split clips instead: '
                           'validation on people the network never saw')
    data.add_argument('--val-fraction', type=float, default=0.1,
                      help='fraction of the training files held out for validation (0.1)')

    model = parser.add_argument_group('model')
    model.add_argument('--hidden', type=int, default=256, help='GRU units per layer (256)')
    model.add_argument('--layers', type=int, default=3, help='stacked GRU cells (3)')
    model.add_argument('--paper-size', action='store_true',
                       help="the seed paper's network: 3 layers x 1000 units")
    model.add_argument('--velocity-skip', action='store_true',
                       help='add the fed velocity to the network output (predict a change '
                            'of velocity); off = the paper')
    model.add_argument('--noise-level-input', action='store_true',
                       help="feed the encoder its history's noise level (an experiment: "
                            'on held-out styles it forecast worse, see the model card; use '
                            'with --noise-uniform); off = the paper')

    opt = parser.add_argument_group('optimisation')
    opt.add_argument('--epochs', type=int, default=10, help='passes over the windows (10)')
    opt.add_argument('--batch', type=int, default=8, help='windows per step and process (8)')
    opt.add_argument('--lr', type=float, default=1e-4, help='Adam learning rate (1e-4)')
    opt.add_argument('--position-weight', type=float, default=1.0,
                     help='weight of the base-position term of the loss (1 = paper)')
    opt.add_argument('--grad-clip', type=float, default=1.0,
                     help='clip the gradient norm to this (0 = off; 1)')
    opt.add_argument('--augment', default='none', metavar='LIST',
                     help='comma-separated augmentations besides the vertical rotation: '
                          'mirror, scale, warp, noise; or all / none (none)')
    opt.add_argument('--noise-scale', type=float, default=1.0, metavar='S',
                     help='with --augment noise: the input noise, S times the default sigmas '
                          '(2 mm base, 0.005 rad rotations; 1)')
    opt.add_argument('--noise-fraction', type=float, default=1.0, metavar='F',
                     help='with --augment noise: the share of windows given the noise, the '
                          'rest clean (1)')
    opt.add_argument('--noise-base-scale', type=float, default=1.0, metavar='B',
                     help="with --augment noise: the base position's noise, B times the "
                          'default 2 mm (x S); 0 = noise on the rotations only (1)')
    opt.add_argument('--noise-anchored', action='store_true',
                     help='with --augment noise: the loss compares the prediction with the '
                          'clean future moved by the last observed frame\'s noise (the motion '
                          'from that frame), not with the clean future itself')
    opt.add_argument('--noise-uniform', action='store_true',
                     help='with --augment noise: each noisy window gets its own scale, uniform '
                          'in [0, S] (S = --noise-scale), instead of S')
    opt.add_argument('--max-steps', type=int, default=None,
                     help='stop after this many optimiser steps in all (equal-length runs)')
    opt.add_argument('--seed', type=int, default=0, help='seed of weights and batches (0)')
    opt.add_argument('--max-minutes', type=float, default=None,
                     help='stop (and save a resumable checkpoint) after this many minutes')
    opt.add_argument('--val-every', type=int, default=500, help='validate every N steps (500)')

    run_group = parser.add_argument_group('run')
    run_group.add_argument('--out', type=Path, required=True, metavar='CKPT',
                           help='best checkpoint (.safetensors); the latest goes to <stem>.last')
    run_group.add_argument('--resume', type=Path, default=None, metavar='CKPT',
                           help='continue from a <stem>.last checkpoint (optimiser, epoch, batch)')
    run_group.add_argument('--device', default='auto', help="auto (CUDA when present), cpu, cuda[:N]")
    run_group.add_argument('--workers', type=int, default=0,
                           help='data-loader worker processes for batch assembly (0)')
    run_group.add_argument('--threads', type=int, default=None,
                           help='torch CPU threads (default: torch chooses)')
    run_group.add_argument('--no-progress', action='store_true', help='no progress bars')


def run(args: argparse.Namespace) -> int:
    import torch

    from .. import dataset
    from ..model import distributed
    from ..model.augmentation import parse_augmentations, source_length
    from ..model.checkpoint import CheckpointError, load_checkpoint
    from ..model.training import (TrainConfig, augmentation_label, last_checkpoint_path,
                                  prepare_windows, split_validation, train)

    if args.threads:
        torch.set_num_threads(args.threads)
    if args.paper_size:
        args.hidden, args.layers = 1000, 3
    try:
        config = TrainConfig(
            out=args.out, hidden=args.hidden, layers=args.layers,
            velocity_skip=args.velocity_skip, epochs=args.epochs, batch=args.batch,
            lr=args.lr, seed=args.seed, observed=args.observed, predicted=args.predicted,
            val_every=args.val_every, max_minutes=args.max_minutes,
            position_weight=args.position_weight, grad_clip=args.grad_clip or None,
            workers=args.workers, resume=args.resume, progress=not args.no_progress,
            augment=parse_augmentations(args.augment), noise_scale=args.noise_scale,
            noise_fraction=args.noise_fraction, noise_uniform=args.noise_uniform,
            noise_level_input=args.noise_level_input, noise_base_scale=args.noise_base_scale,
            noise_anchored=args.noise_anchored, max_steps=args.max_steps)
        if args.stride < 1:
            raise ValueError(f'invalid stride: {args.stride}')
        if args.out.suffix not in ('.safetensors', '.pt', '.pth'):
            raise ValueError(f'--out must end in .safetensors (or .pt), got {args.out}')
        if args.resume is not None:  # fail before loading any data
            if load_checkpoint(args.resume).resume is None:
                raise ValueError(f'{args.resume}: not a resumable checkpoint (use the '
                                 f'{last_checkpoint_path(args.out).name} file written next to --out)')
        ctx = distributed.setup(args.device)
    except ValueError as exc:
        raise CommandError(str(exc)) from None

    try:
        # Rank 0 extracts/converts into the cache first; the others then read it.
        motions = []
        for turn in ('main', 'others'):
            if (turn == 'main') == ctx.is_main:
                motions = dataset.load_motions(args.data, cache_dir=args.cache_dir,
                                               progress=ctx.is_main and not args.no_progress,
                                               split='train')
            ctx.barrier()
        motions = dataset.split_motions(motions, 'train')
        if not motions:
            raise CommandError('no training motions found in ' + ', '.join(args.data))
        rates = sorted({m.rate for m in motions})
        if rates[-1] - rates[0] > 1e-3 * rates[0]:
            raise CommandError(f'motions have different rates {rates[0]:g} .. {rates[-1]:g} Hz')
        if args.hold_out_style:
            styles = {dataset.style_of(m.name) for m in motions}
            unknown = sorted(set(args.hold_out_style) - styles)
            if unknown:
                raise CommandError(f'--hold-out-style {", ".join(unknown)}: no such style in the '
                                   f'data (it has {", ".join(sorted(styles))})')
            held = [dataset.style_of(m.name) in args.hold_out_style for m in motions]
        else:
            held = split_validation([m.name for m in motions], [m.content for m in motions],
                                    args.val_fraction)
        fit = [m for m, h in zip(motions, held) if not h]
        val = [m for m, h in zip(motions, held) if h]
        if not fit:
            raise CommandError('no training motions left after holding out '
                               + ', '.join(args.hold_out_style))
        still = args.observed - 1 if args.still_start else 0
        extra = source_length(args.observed + args.predicted, config.augment) \
            - (args.observed + args.predicted)
        train_w = dataset.make_windows(fit, args.observed, args.predicted + extra, args.stride,
                                       pad=args.still_start, still_start=still)
        val_w = dataset.make_windows(val, args.observed, args.predicted, args.stride,
                                     pad=args.still_start, still_start=still)
        if len(train_w) == 0:
            raise CommandError(f'no training windows: every motion is shorter than '
                               f'{args.observed + args.predicted} frames')
        contents = sorted({m.content for m in motions})
        if ctx.is_main:
            print(f'hmp train: {len(fit)} training files ({len(train_w)} windows), '
                  f'{len(val)} validation files ({len(val_w)} windows); '
                  f'contents {", ".join(contents)}; '
                  + (f'held-out styles {", ".join(args.hold_out_style)}; ' if args.hold_out_style else '')
                  + f'augmentation {augmentation_label(config)}; device {ctx.device}, '
                  f'{ctx.world_size} process(es)', file=sys.stderr, flush=True)
        info = {
            'data': [str(p) for p in args.data],
            'split': 'train (hmp_ros.dataset test split excluded)',
            'contents': contents,
            'train_files': len(fit), 'val_files': len(val),
            'styles': sorted({dataset.style_of(m.name) for m in fit}),
            'held_out_styles': sorted(args.hold_out_style),
            'val_file_names': sorted(m.name for m in val),
            'stride': args.stride, 'command': ' '.join(['hmp'] + sys.argv[1:]),
        }
        result = train(config, prepare_windows(train_w), prepare_windows(val_w) if len(val_w) else None,
                       ctx, rate=round(rates[0], 3), data_info=info)
        if ctx.is_main:
            print(f'hmp train: {result.steps} steps; best checkpoint {result.best_path}, '
                  f'latest {result.last_path}', file=sys.stderr)
    except (dataset.DataError, CheckpointError, ValueError, FloatingPointError) as exc:
        raise CommandError(str(exc)) from None
    finally:
        ctx.close()
    return 0

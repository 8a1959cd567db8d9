"""The training loop behind ``hmp train``.

Data: 2 s windows (``observed`` + ``predicted`` frames at 30 Hz) of exp-map
states, taken from the *training* split of the motion files. A deterministic
part of those training files (``val_fraction`` per content, split by file,
independent of ``--seed``) is held out for validation; the test split is
never touched. All windows are first brought to canonical form
(:func:`hmp_ros.model.continuity.canonical_windows`); every training batch is
then augmented (:mod:`hmp_ros.model.augmentation`: optionally time-warped,
mirrored, scaled and given input noise, always rotated randomly about the
vertical); validation windows are not augmented. ``hold_out`` groups (a whole
style, say) are kept out of training by the command and validated on instead,
so that model selection judges people the network never saw.

Optimisation: Adam (default lr 1e-4, batch 8 as in the paper), loss
:func:`hmp_ros.model.loss.motion_loss` over the whole window, gradient norm
clipping. Every ``val_every`` steps and at the end of each epoch the
validation loss is computed; the checkpoint with the lowest one is written to
``out`` (weights + configuration), the latest state to ``<out>.last`` (plus
optimiser state, epoch and batch position, for ``resume``). Batches depend
only on (seed, epoch, batch index, rank), so a resumed run continues with
exactly the batches the interrupted one would have used.
"""

from __future__ import annotations

import hashlib
import math
import platform
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, DistributedSampler

from ..skeleton import STATE_DIM
from .augmentation import augment_batch, input_noise, random_rotation, source_length
from .checkpoint import ModelSpec, load_checkpoint, save_checkpoint
from .continuity import canonical_windows
from .distributed import DistributedContext
from .loss import frame_losses
from .network import MotionNetwork, NetworkConfig
from .normalization import Normalization


@dataclass
class TrainConfig:
    out: Path
    hidden: int = 256
    layers: int = 3
    velocity_skip: bool = False
    noise_level_input: bool = False     # the network reads its history's noise level
    epochs: int = 10
    batch: int = 8
    lr: float = 1e-4
    seed: int = 0
    observed: int = 30
    predicted: int = 30
    val_every: int = 500
    max_minutes: Optional[float] = None
    position_weight: float = 1.0
    grad_clip: Optional[float] = 1.0
    workers: int = 0
    resume: Optional[Path] = None
    progress: bool = True
    stats_windows: int = 8192
    augment: Tuple[str, ...] = ()
    noise_scale: float = 1.0            # the input noise's sigmas, times the defaults
    noise_fraction: float = 1.0         # share of the windows given the noise (the rest clean)
    noise_uniform: bool = False         # each noisy window's scale uniform in [0, noise_scale]
    noise_base_scale: float = 1.0       # the base position's noise, times the rest's
    noise_anchored: bool = False        # targets moved by their last observed frame's noise
    max_steps: Optional[int] = None

    def __post_init__(self):
        self.out = Path(self.out)
        checks = {'epochs': self.epochs >= 1, 'batch': self.batch >= 1,
                  'lr': self.lr > 0 and math.isfinite(self.lr),
                  'observed': self.observed >= 2, 'predicted': self.predicted >= 1,
                  'val_every': self.val_every >= 1, 'workers': self.workers >= 0,
                  'position_weight': self.position_weight >= 0,
                  'noise_scale': self.noise_scale > 0 and math.isfinite(self.noise_scale),
                  'noise_fraction': 0 < self.noise_fraction <= 1,
                  'noise_base_scale': self.noise_base_scale >= 0
                  and math.isfinite(self.noise_base_scale)}
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f'invalid {name}: {getattr(self, name)!r}')
        if self.max_steps is not None and not self.max_steps >= 1:
            raise ValueError(f'max_steps must be at least 1, got {self.max_steps!r}')
        from .augmentation import AUGMENTATIONS
        self.augment = tuple(self.augment)
        unknown = sorted(set(self.augment) - set(AUGMENTATIONS))
        if unknown:
            raise ValueError(f'unknown augmentation {", ".join(unknown)}')
        if self.max_minutes is not None and not self.max_minutes > 0:
            raise ValueError(f'max_minutes must be positive, got {self.max_minutes!r}')

    @property
    def last_path(self) -> Path:
        return last_checkpoint_path(self.out)


def last_checkpoint_path(out: Path) -> Path:
    """``model.safetensors`` -> ``model.last.safetensors``."""
    out = Path(out)
    return out.with_name(out.stem + '.last' + (out.suffix or '.safetensors'))


# -- data -----------------------------------------------------------------------

def split_validation(names: Sequence[str], contents: Sequence[str],
                     fraction: float) -> List[bool]:
    """Which files are held out for validation: ``fraction`` per content.

    Deterministic (a hash of the file name orders the files of each content;
    the first ``round(fraction * n)`` are held out, at least one where a
    content has two or more files and fraction > 0), independent of the
    training seed.
    """
    if not 0 <= fraction < 1:
        raise ValueError(f'val_fraction must be in [0, 1), got {fraction!r}')
    held = [False] * len(names)
    if fraction == 0:
        return held
    groups: Dict[str, List[int]] = {}
    for i, content in enumerate(contents):
        groups.setdefault(content, []).append(i)
    for members in groups.values():
        if len(members) < 2:
            continue
        order = sorted(members, key=lambda i: hashlib.sha256(names[i].encode()).hexdigest())
        count = min(len(members) - 1, max(1, round(fraction * len(members))))
        for i in order[:count]:
            held[i] = True
    return held


def prepare_windows(windows: np.ndarray, chunk: int = 2048) -> np.ndarray:
    """(W, L, 66) exp-map windows -> canonical windows, float32."""
    windows = np.asarray(windows)
    if windows.ndim != 3 or windows.shape[-1] != STATE_DIM:
        raise ValueError(f'expected (W, L, {STATE_DIM}) windows, got {windows.shape}')
    out = np.empty(windows.shape, dtype=np.float32)
    for start in range(0, len(windows), chunk):
        out[start:start + chunk] = canonical_windows(windows[start:start + chunk])
    return out


class _EpochBatches(Dataset):
    """Batch ``i`` of one epoch: gathered, augmented windows and the network's input."""

    def __init__(self, windows: np.ndarray, batches: List[List[int]], seed: int,
                 epoch: int, rank: int, start: int, length: int = 0,
                 augment: Sequence[str] = (), observed: int = 0, noise_scale: float = 1.0,
                 noise_fraction: float = 1.0, noise_uniform: bool = False,
                 noise_base_scale: float = 1.0, noise_anchored: bool = False):
        self.windows, self.batches = windows, batches
        self.noise_anchored = noise_anchored
        self.noise_scale, self.noise_fraction = noise_scale, noise_fraction
        self.noise_uniform, self.noise_base_scale = noise_uniform, noise_base_scale
        self.seed, self.epoch, self.rank, self.start = seed, epoch, rank, start
        self.length = length or windows.shape[1]
        self.augment, self.observed = tuple(augment), observed

    def __len__(self):
        return len(self.batches) - self.start

    def __getitem__(self, i):
        index = self.start + i
        rng = np.random.default_rng([self.seed, self.epoch, self.rank, index])
        batch = augment_batch(self.windows[self.batches[index]], self.length, self.augment, rng)
        clean = torch.from_numpy(batch.astype(np.float32))
        if 'noise' not in self.augment:
            return clean, clean
        noisy = batch.copy()
        noise = input_noise(noisy[:, :self.observed].shape, rng, self.noise_scale,
                            self.noise_base_scale)
        if self.noise_fraction < 1:
            # Clean windows among noisy ones: the network can tell a clean history
            # (mocap) from a jittery one (a tracker) and need not smooth the former.
            noise[rng.random(len(batch)) >= self.noise_fraction] = 0
        if self.noise_uniform:
            # Every level of noise, so that a network reading the noise level
            # (noise_level_input) learns how much to smooth at each.
            noise *= rng.uniform(0, 1, size=len(batch))[:, None, None]
        noisy[:, :self.observed] += noise
        if not self.noise_anchored:
            return clean, torch.from_numpy(noisy.astype(np.float32))
        # Anchored: each estimated frame's target is the clean frame moved by the
        # noise of the observed frame it is extrapolated from (frame t - 1 for the
        # teacher-forced ones, the last observed frame for the prediction), so the
        # network learns the motion from there, not to take that frame's noise
        # out: a denoiser smooths a clean history too, and its first predicted
        # frame then lags a clean capture.
        target = batch.copy()
        target[:, 2:self.observed] += noise[:, 1:self.observed - 1]
        target[:, self.observed:] += noise[:, self.observed - 1:self.observed]
        return torch.from_numpy(target.astype(np.float32)), torch.from_numpy(noisy.astype(np.float32))


def augmentation_label(config: 'TrainConfig', rotation: str = 'rotation') -> str:
    """The augmentations of ``config``, the noise with its scale and share."""
    return ', '.join((rotation,) + tuple(_noise_label(config) if a == 'noise' else a
                                         for a in config.augment))


def _noise_label(config: 'TrainConfig') -> str:
    """'noise', with its scale and the share of windows it is on where not 1."""
    if config.noise_uniform:
        label = f'noise x U(0, {config.noise_scale:g})'
    else:
        label = 'noise' if config.noise_scale == 1 else f'noise x {config.noise_scale:g}'
    if config.noise_base_scale != 1:
        label += f' (base x {config.noise_base_scale:g})'
    if config.noise_fraction < 1:
        label += f' on {config.noise_fraction:g} of the windows'
    if config.noise_anchored:
        label += ', anchored'
    return label


def epoch_batches(num_windows: int, batch: int, seed: int, epoch: int,
                  ctx: DistributedContext) -> List[List[int]]:
    sampler = DistributedSampler(range(num_windows), num_replicas=ctx.world_size,
                                 rank=ctx.rank, shuffle=True, seed=seed, drop_last=False)
    sampler.set_epoch(epoch)
    indices = list(sampler)
    if len(indices) < batch:  # tiny data sets: one (smaller) batch per epoch
        return [indices]
    return [indices[i:i + batch] for i in range(0, len(indices) - batch + 1, batch)]


def normalization_from(windows: np.ndarray, seed: int, count: int) -> Normalization:
    """Statistics of a random sample of rotated training windows."""
    rng = np.random.default_rng([seed, 7919])
    pick = rng.permutation(len(windows))[:count]
    return Normalization.from_windows(random_rotation(windows[np.sort(pick)], rng))


# -- evaluation -----------------------------------------------------------------

@torch.no_grad()
def validate(net: MotionNetwork, windows: np.ndarray, observed: int, position_weight: float,
             ctx: DistributedContext, batch: int = 256) -> Dict[str, float]:
    """Mean window loss, prediction-part loss and final base-position error."""
    net.eval()
    sums = torch.zeros(4, dtype=torch.float64)
    for start in range(ctx.rank * batch, len(windows), batch * ctx.world_size):
        w = torch.from_numpy(windows[start:start + batch]).to(ctx.device)
        est = net(w, observed)
        losses = frame_losses(est, w[:, 2:], position_weight).double().cpu()
        final = (est[:, -1, :3] - w[:, -1, :3]).norm(dim=-1).double().cpu()
        sums += torch.tensor([losses.sum(), losses[:, observed - 2:].sum(),
                              final.sum(), float(len(w))], dtype=torch.float64)
    net.train()
    sums = ctx.all_reduce_sum(sums).cpu()
    n = max(sums[3].item(), 1.0)
    frames = windows.shape[1] - 2
    pred = windows.shape[1] - observed
    return {'val_loss': sums[0].item() / (n * frames),
            'val_prediction_loss': sums[1].item() / (n * pred),
            'val_final_position_error': sums[2].item() / n}


# -- the loop -------------------------------------------------------------------

@dataclass
class TrainResult:
    network: MotionNetwork
    spec: ModelSpec
    best_path: Optional[Path]
    last_path: Optional[Path]
    history: List[Dict[str, Any]] = field(default_factory=list)
    steps: int = 0
    stopped_early: bool = False


def _log(ctx: DistributedContext, message: str) -> None:
    if ctx.is_main:
        print(message, file=sys.stderr, flush=True)


def train(config: TrainConfig, train_windows: np.ndarray, val_windows: Optional[np.ndarray],
          ctx: Optional[DistributedContext] = None, rate: float = 30.0,
          data_info: Optional[Dict[str, Any]] = None) -> TrainResult:
    """Train on prepared (canonical) windows of length observed + predicted."""
    ctx = ctx or DistributedContext()
    length = config.observed + config.predicted
    source = source_length(length, config.augment)
    for name, w, need in (('training', train_windows, source), ('validation', val_windows, length)):
        if w is not None and (w.ndim != 3 or w.shape[1:] != (need, STATE_DIM)):
            raise ValueError(f'{name} windows must be (W, {need}, {STATE_DIM}), got {w.shape}')
    if len(train_windows) == 0:
        raise ValueError('no training windows (motions shorter than observed + predicted?)')
    if val_windows is not None and len(val_windows) == 0:
        val_windows = None
    started = time.monotonic()
    train_windows = np.ascontiguousarray(train_windows, dtype=np.float32)

    # Model, statistics, optimiser -- or all of them from a resume checkpoint.
    resume_state: Dict[str, Any] = {}
    asked = NetworkConfig(config.hidden, config.layers, config.velocity_skip,
                          config.noise_level_input)
    if config.resume is not None:
        ckpt = load_checkpoint(config.resume)
        if ckpt.resume is None or ckpt.optimizer_state is None:
            raise ValueError(f'{config.resume}: not a resumable checkpoint (use the '
                             f'{last_checkpoint_path(config.out).name} file written next to --out)')
        if (ckpt.spec.observed, ckpt.spec.predicted) != (config.observed, config.predicted):
            raise ValueError(f'{config.resume}: trained on {ckpt.spec.observed}+'
                             f'{ckpt.spec.predicted} frames, asked for {config.observed}+'
                             f'{config.predicted}')
        net_config, normalization = ckpt.spec.network, ckpt.spec.normalization
        if net_config != asked:
            _log(ctx, f'resume: using the checkpoint network {net_config} (not {asked})')
        torch.manual_seed(config.seed)
        net = ckpt.network()
        resume_state = ckpt.resume
    else:
        net_config = asked
        normalization = normalization_from(train_windows, config.seed, config.stats_windows)
        if ctx.enabled:  # identical on all ranks by construction; make it certain
            stats = torch.from_numpy(np.concatenate([normalization.state_mean, normalization.state_std,
                                                     normalization.velocity_mean,
                                                     normalization.velocity_std]))
            stats = ctx.broadcast(stats).cpu().numpy()
            normalization = Normalization(stats[:63], stats[63:126], stats[126:192], stats[192:])
        torch.manual_seed(config.seed)
        net = MotionNetwork(net_config, normalization)
    net.to(ctx.device)
    optimizer = torch.optim.Adam(net.parameters(), lr=config.lr)
    if resume_state:
        optimizer.load_state_dict(ckpt.optimizer_state)
        for group in optimizer.param_groups:
            group['lr'] = config.lr
    model = ctx.wrap(net)

    epoch = int(resume_state.get('epoch', 0))
    start_batch = int(resume_state.get('batch', 0))
    step = int(resume_state.get('step', 0))
    best = float(resume_state.get('best', math.inf))
    history: List[Dict[str, Any]] = list(resume_state.get('history', []))
    elapsed_before = float(resume_state.get('elapsed_s', 0.0))

    def spec_now(extra: Optional[Dict[str, Any]] = None) -> ModelSpec:
        info = {
            'epochs_completed': epoch, 'steps': step, 'batch': config.batch,
            'world_size': ctx.world_size, 'lr': config.lr, 'optimizer': 'Adam',
            'seed': config.seed, 'position_weight': config.position_weight,
            'grad_clip': config.grad_clip,
            'augmentation': augmentation_label(config, 'random rotation about Z (uniform)'),
            'train_windows': int(len(train_windows)),
            'val_windows': int(0 if val_windows is None else len(val_windows)),
            'training_time_s': round(elapsed_before + time.monotonic() - started, 1),
            'best_val_loss': None if math.isinf(best) else best,
            'device': str(ctx.device), 'torch': torch.__version__,
            'python': platform.python_version(), 'history': history[-200:],
        }
        info.update(data_info or {})
        info.update(extra or {})
        return ModelSpec(net_config, normalization, rate, config.observed, config.predicted, info)

    def resume_info(next_epoch: int, next_batch: int) -> Dict[str, Any]:
        return {'epoch': next_epoch, 'batch': next_batch, 'step': step, 'best': best,
                'history': history, 'elapsed_s': elapsed_before + time.monotonic() - started,
                'config': {k: (str(v) if isinstance(v, Path) else v)
                           for k, v in asdict(config).items()}}

    best_path = config.out if ctx.is_main else None
    last_path = config.last_path if ctx.is_main else None

    def evaluate_and_save(next_epoch: int, next_batch: int, num_batches: int,
                          train_loss: float) -> None:
        nonlocal best
        progress_epochs = next_epoch + (next_batch / num_batches if next_batch else 0.0)
        record: Dict[str, Any] = {'epoch': round(progress_epochs, 3),
                                  'step': step, 'train_loss': train_loss,
                                  'elapsed_s': round(elapsed_before + time.monotonic() - started, 1)}
        if val_windows is not None:
            record.update(validate(net, val_windows, config.observed,
                                   config.position_weight, ctx))
            score = record['val_loss']
        else:
            score = train_loss
        improved = score < best
        if improved:
            best = score
        history.append(record)
        if ctx.is_main:
            extra = {'epochs_completed': round(progress_epochs, 3)}
            if improved:
                save_checkpoint(config.out, net, spec_now(extra))
            save_checkpoint(config.last_path, net, spec_now(extra), optimizer,
                            resume_info(next_epoch, next_batch))
        shown = ' '.join(f'{k} {v:.5g}' for k, v in record.items()
                         if isinstance(v, float) and k not in ('elapsed_s', 'epoch'))
        _log(ctx, f'epoch {progress_epochs:.2f} step {step} {shown} '
                  f't {record["elapsed_s"]:.0f}s{" (best)" if improved else ""}')

    deadline = None if config.max_minutes is None else started + 60.0 * config.max_minutes
    stopped = config.max_steps is not None and step >= config.max_steps
    window_sum, window_count = 0.0, 0
    ema = None
    progress = None
    if ctx.is_main and config.progress:
        from tqdm import tqdm
        progress = tqdm(desc='train', unit='step', dynamic_ncols=True, file=sys.stderr)
    try:
        while epoch < config.epochs and not stopped:
            batches = epoch_batches(len(train_windows), config.batch, config.seed, epoch, ctx)
            data = _EpochBatches(train_windows, batches, config.seed, epoch, ctx.rank, start_batch,
                                 length, config.augment, config.observed, config.noise_scale,
                                 config.noise_fraction, config.noise_uniform,
                                 config.noise_base_scale, config.noise_anchored)
            loader = DataLoader(data, batch_size=None, shuffle=False,
                                num_workers=config.workers,
                                persistent_workers=False)
            if progress is not None:
                progress.reset(total=len(batches))
                progress.update(start_batch)
                progress.set_description(f'epoch {epoch + 1}/{config.epochs}')
            index = start_batch
            for batch, inputs in loader:
                batch = batch.to(ctx.device, non_blocking=True)
                inputs = batch if inputs is batch else inputs.to(ctx.device, non_blocking=True)
                loss = frame_losses(model(inputs, config.observed), batch[:, 2:],
                                    config.position_weight).mean()
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                if config.grad_clip:
                    torch.nn.utils.clip_grad_norm_(net.parameters(), config.grad_clip)
                optimizer.step()
                step += 1
                index += 1
                value = loss.item()
                if not math.isfinite(value):
                    raise FloatingPointError(f'training loss became {value} at step {step}')
                window_sum += value
                window_count += 1
                ema = value if ema is None else 0.98 * ema + 0.02 * value
                if progress is not None:
                    progress.update(1)
                    progress.set_postfix(loss=f'{ema:.4f}', refresh=False)
                out_of_time = ((deadline is not None and time.monotonic() > deadline)
                               or (config.max_steps is not None and step >= config.max_steps))
                if ctx.any(out_of_time):
                    stopped = True
                at_end = index == len(batches)
                if stopped or at_end or step % config.val_every == 0:
                    mean = window_sum / max(window_count, 1)
                    window_sum, window_count = 0.0, 0
                    if at_end:
                        evaluate_and_save(epoch + 1, 0, len(batches), mean)
                    else:
                        evaluate_and_save(epoch, index, len(batches), mean)
                if stopped:
                    break
            if not stopped:
                epoch += 1
                start_batch = 0
    finally:
        if progress is not None:
            progress.close()
    if stopped:
        limit = (f'{config.max_steps} steps' if config.max_steps is not None
                 and step >= config.max_steps else f'{config.max_minutes} minutes')
        _log(ctx, f'stopped after {limit} at step {step}; '
                  f'resume with --resume {config.last_path}')
    return TrainResult(net, spec_now(), best_path, last_path, history, step, stopped)

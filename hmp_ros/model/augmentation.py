"""Augmentation of training windows: the people and tracks the data lacks.

* **Rotation about the vertical** (always on, the seed paper's): see below.
* **Mirroring** (``mirror``): the body reflected in a vertical plane, left and
  right joints swapped. The human model's zero pose is left-right symmetric,
  so a mirrored state is a person doing the mirrored motion.
* **Segment scaling** (``scale``): a person ``s`` times the size (s in
  [0.9, 1.1]) moving with the same joint angles moves the base ``s`` times as
  far. The state holds no segment lengths, so this is the whole effect on it.
* **Time warping** (``warp``): speed 0.8-1.25 x, by resampling a longer source
  window (linear in the continuous exp-maps, exact to second order at 30 Hz).
* **Sensor noise** (``noise``): small Gaussian noise on the network's observed
  input only; the loss still compares with the clean window.

Rotation:

The seed paper keeps the base rotation as a network input (it encodes the
direction of motion) and instead offsets it randomly during training. For a
window ``s_0 .. s_{L-1}`` and an angle θ drawn uniformly in [-π, π):

* base position: rotated about the vertical axis through the *first* frame's
  base position, ``p_t' = p_0 + Rz(θ) (p_t - p_0)`` (the window stays where it
  starts; only its heading changes; the network never sees positions, only
  their differences, so the pivot only matters for the loss's numbers, not
  for what is learnt),
* base rotation: ``R_t' = Rz(θ) R_t``, converted back to exp-maps that are
  canonical at frame 0 and continuous along the window
  (:func:`hmp_ros.model.continuity.canonical_windows`),
* joints: unchanged (they are relative to their parents).

numpy, vectorised over the batch (the time loop of the unwrap is over the
window length only).
"""

from __future__ import annotations

import math
from typing import Sequence, Tuple

import numpy as np

from .. import rotations
from ..skeleton import BASE_POS, BASE_ROT, STATE_DIM, STATE_NAMES
from .continuity import canonical

AUGMENTATIONS = ('mirror', 'scale', 'warp', 'noise')
SCALE_RANGE = (0.9, 1.1)
SPEED_RANGE = (0.8, 1.25)
NOISE_POSITION_M = 0.002      # per frame, on the observed input
NOISE_ROTATION_RAD = 0.005


def parse_augmentations(text: str) -> Tuple[str, ...]:
    """``'mirror,scale'`` -> ('mirror', 'scale'); ``'none'`` / ``''`` -> ()."""
    names = tuple(n.strip() for n in text.split(',') if n.strip() and n.strip() != 'none')
    if names == ('all',):
        return AUGMENTATIONS
    unknown = sorted(set(names) - set(AUGMENTATIONS))
    if unknown:
        raise ValueError(f'unknown augmentation {", ".join(unknown)} '
                         f'(choose from {", ".join(AUGMENTATIONS)}, all or none)')
    return tuple(n for n in AUGMENTATIONS if n in names)


def source_length(length: int, augmentations: Sequence[str]) -> int:
    """Frames a source window needs so that ``length`` frames survive the fastest warp."""
    if 'warp' not in augmentations:
        return length
    return int(math.ceil((length - 1) * SPEED_RANGE[1])) + 1


def _mirror_permutation() -> np.ndarray:
    def other(name: str) -> str:
        if name[0] in 'lr' and (name[1].isupper() or name[1:].startswith('inner')):
            return {'l': 'r', 'r': 'l'}[name[0]] + name[1:]
        return name
    index = {n: i for i, n in enumerate(STATE_NAMES)}
    return np.array([index[other(n)] for n in STATE_NAMES])


MIRROR_PERMUTATION = _mirror_permutation()
# Reflection x -> -x: positions flip x; every rotation's exp-map (x, y, z) -> (x, -y, -z).
MIRROR_SIGN = np.array([-1.0, 1.0, 1.0] + [1.0, -1.0, -1.0] * ((STATE_DIM - 3) // 3))


def mirror(windows: np.ndarray) -> np.ndarray:
    """(..., 66) exp-map states of the mirrored person (left and right swapped)."""
    return np.asarray(windows)[..., MIRROR_PERMUTATION] * MIRROR_SIGN


def scale_motion(windows: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """Base displacement from each window's first frame scaled by (B,) factors."""
    out = np.array(windows, dtype=np.float64)
    pos = out[:, :, BASE_POS]
    out[:, :, BASE_POS] = pos[:, :1] + scale[:, None, None] * (pos - pos[:, :1])
    return out


def time_warp(windows: np.ndarray, speed: np.ndarray, length: int) -> np.ndarray:
    """(B, L_src, 66) continuous windows -> (B, length, 66) played ``speed`` (B,) times faster.

    Frame i of the result is source time ``i * speed``, linearly interpolated.
    """
    windows = np.asarray(windows, dtype=np.float64)
    need = (length - 1) * np.max(speed) + 1
    if windows.shape[1] < need - 1e-9:
        raise ValueError(f'time warp x{np.max(speed):.3g} to {length} frames needs '
                         f'{need:.1f} source frames, got {windows.shape[1]}')
    t = np.arange(length)[None, :] * speed[:, None]                    # (B, length)
    i0 = np.minimum(np.floor(t).astype(int), windows.shape[1] - 2)
    w = (t - i0)[..., None]
    rows = np.arange(len(windows))[:, None]
    return windows[rows, i0] * (1 - w) + windows[rows, i0 + 1] * w


def augment_batch(windows: np.ndarray, length: int, augmentations: Sequence[str],
                  rng: np.random.Generator) -> np.ndarray:
    """A training batch: the optional augmentations, then the random vertical rotation.

    ``windows`` (B, L_src, 66) canonical windows of :func:`source_length` frames;
    returns (B, length, 66). (Sensor noise is added to the network input by
    :func:`input_noise`, not here: the loss compares with the clean window.)
    """
    batch = np.asarray(windows, dtype=np.float64)
    if 'warp' in augmentations:
        batch = time_warp(batch, rng.uniform(*SPEED_RANGE, size=len(batch)), length)
    else:
        batch = batch[:, :length]
    if 'mirror' in augmentations:
        flip = rng.random(len(batch)) < 0.5
        batch[flip] = mirror(batch[flip])
    if 'scale' in augmentations:
        batch = scale_motion(batch, rng.uniform(*SCALE_RANGE, size=len(batch)))
    return random_rotation(batch, rng)


def input_noise(shape: Tuple[int, ...], rng: np.random.Generator, scale: float = 1.0,
                base_scale: float = 1.0) -> np.ndarray:
    """Gaussian sensor noise for (..., 66) states: base position in metres, rotations in
    radians; ``scale`` times NOISE_POSITION_M / NOISE_ROTATION_RAD, the base position's
    ``base_scale`` times more."""
    sigma = np.full(STATE_DIM, NOISE_ROTATION_RAD * scale)
    sigma[BASE_POS] = NOISE_POSITION_M * scale * base_scale
    return rng.standard_normal(shape) * sigma


def rz(theta: np.ndarray) -> np.ndarray:
    """(B,) angles -> (B, 3, 3) rotations about Z."""
    c, s = np.cos(theta), np.sin(theta)
    out = np.zeros(theta.shape + (3, 3))
    out[..., 0, 0], out[..., 0, 1] = c, -s
    out[..., 1, 0], out[..., 1, 1] = s, c
    out[..., 2, 2] = 1.0
    return out


def rotate_about_vertical(windows: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Rotate (B, L, 66) exp-map windows by angles (B,) about Z; float64 out."""
    windows = np.asarray(windows, dtype=np.float64)
    theta = np.asarray(theta, dtype=np.float64)
    if windows.ndim != 3 or theta.shape != windows.shape[:1]:
        raise ValueError(f'expected (B, L, 66) windows and (B,) angles, got '
                         f'{windows.shape} and {theta.shape}')
    rot = rz(theta)  # (B, 3, 3)
    out = windows.copy()
    pos = windows[:, :, BASE_POS]
    pivot = pos[:, :1]
    out[:, :, BASE_POS] = pivot + np.einsum('bij,btj->bti', rot, pos - pivot)
    base = rotations.expmap_to_matrix(windows[:, :, BASE_ROT])  # (B, L, 3, 3)
    turned = rotations.matrix_to_expmap(np.einsum('bij,btjk->btik', rot, base))
    turned = canonical(turned)
    out[:, :, BASE_ROT] = rotations.unwrap_expmap(turned, axis=1)
    return out


def random_rotation(windows: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Rotate each window by its own uniform angle in [-π, π)."""
    theta = rng.uniform(-np.pi, np.pi, size=len(windows))
    return rotate_about_vertical(windows, theta)

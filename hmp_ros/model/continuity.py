"""Exp-map branches: the same rotation has many exp-maps.

``r`` and ``r + 2 pi k r/|r|`` (any integer ``k``) are the same rotation.
Motions are stored *continuous in time* (:func:`hmp_ros.rotations.unwrap_expmap`),
so after a long turn the base rotation of a recording can sit on any branch,
e.g. a heading of ``3 pi``. The network is trained on windows whose *first*
frame has canonical exp-maps (angle in ``[0, pi]``) and which are continuous
from there (:func:`canonical_windows`). At prediction time the observed
history is brought to that form, the prediction is made there, and every
predicted rotation is moved back onto the branch of the caller's history
(:func:`branch_offsets`, :func:`apply_branch`), so the prediction continues
the caller's exp-maps without a jump. Moving back is a smooth function of the
prediction, so gradients with respect to δ pass through it unchanged in
meaning.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from .. import rotations
from ..skeleton import NUM_ROTATIONS, STATE_DIM


def _rotations(states: np.ndarray) -> np.ndarray:
    return states[..., 3:].reshape(states.shape[:-1] + (NUM_ROTATIONS, 3))


def canonical(expmaps: np.ndarray) -> np.ndarray:
    """The exp-map with angle in [0, pi] of each rotation (..., 3)."""
    return rotations.quat_to_expmap(rotations.expmap_to_quat(np.asarray(expmaps, np.float64)))


def canonical_windows(states: np.ndarray) -> np.ndarray:
    """(..., L, 66) exp-map states -> same motion, first frame canonical, continuous.

    All 21 rotations of frame 0 are replaced by their canonical exp-maps and
    the rest of each window is unwrapped from there along the time axis (-2).
    The base position is unchanged. float64 out.
    """
    states = np.asarray(states, dtype=np.float64)
    if states.shape[-1] != STATE_DIM or states.ndim < 2:
        raise ValueError(f'expected (..., L, {STATE_DIM}) states, got {states.shape}')
    rot = _rotations(states)  # (..., L, 21, 3)
    first = canonical(rot[..., :1, :, :])
    # Canonicalise every frame, then unwrap from the canonical first frame:
    # this removes any branch the input carried and re-creates continuity.
    rest = canonical(rot[..., 1:, :, :])
    seq = np.concatenate((first, rest), axis=-3)
    seq = rotations.unwrap_expmap(seq, axis=seq.ndim - 3)
    out = states.copy()
    out[..., 3:] = seq.reshape(states.shape[:-1] + (NUM_ROTATIONS * 3,))
    return out


def branch_offsets(original: np.ndarray, canon: np.ndarray) -> np.ndarray:
    """Integer k (..., 21) with ``original = c + 2 pi k c/|c|`` per rotation.

    ``original`` and ``canon`` are (..., 66) states describing the same
    rotations (e.g. the last observed frame as given and as re-expressed by
    :func:`canonical_windows`). Rotations with a near-zero canonical angle
    get k = 0 (their direction is undefined there).
    """
    u = _rotations(np.asarray(original, np.float64))
    c = _rotations(np.asarray(canon, np.float64))
    norm = np.linalg.norm(c, axis=-1)
    unit = c / np.maximum(norm, 1e-12)[..., None]
    along = (u * unit).sum(-1)
    k = np.rint((along - norm) / (2 * math.pi))
    return np.where(norm > 1e-6, k, 0.0).astype(np.int64)


def apply_branch(states: torch.Tensor, k) -> torch.Tensor:
    """Move each rotation of (B, T, 66) states by ``2 pi k r/|r|``; k is (B, 21).

    Differentiable; a no-op (the same tensor) where all k are 0.
    """
    k = torch.as_tensor(k, device=states.device)
    if not bool((k != 0).any()):
        return states
    rot = states[..., 3:].reshape(states.shape[:-1] + (NUM_ROTATIONS, 3))
    sq = (rot * rot).sum(-1, keepdim=True)
    norm = torch.sqrt(torch.where(sq > 0, sq, torch.ones_like(sq)))
    shift = (2 * math.pi) * k.to(states.dtype)[:, None, :, None] * rot / norm
    shift = torch.where(k[:, None, :, None] != 0, shift, torch.zeros_like(shift))
    rot = rot + shift
    return torch.cat((states[..., :3], rot.reshape(states.shape[:-1] + (NUM_ROTATIONS * 3,))), -1)

"""Random rotation of a training window about the vertical (Z up).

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

import numpy as np

from .. import rotations
from ..skeleton import BASE_POS, BASE_ROT
from .continuity import canonical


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

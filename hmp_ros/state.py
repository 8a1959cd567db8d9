"""Conversions of whole 66-D states between the URDF and exp-map layouts.

Both layouts share the slots of :mod:`hmp_ros.skeleton`; they differ only in
how each of the 21 rotations is written: URDF joint values (Euler XYZ, what a
``JointState`` carries) or exponential maps (what the network sees).
"""

from __future__ import annotations

import numpy as np
import torch

from . import rotations
from .skeleton import NUM_ROTATIONS, STATE_DIM


def _split(states):
    if states.shape[-1] != STATE_DIM:
        raise ValueError(f'expected states with {STATE_DIM} values in the last axis, '
                         f'got shape {tuple(states.shape)}')
    rot = states[..., 3:].reshape(states.shape[:-1] + (NUM_ROTATIONS, 3))
    return states[..., :3], rot


def _join(pos, rot):
    flat = rot.reshape(rot.shape[:-2] + (NUM_ROTATIONS * 3,))
    if isinstance(pos, np.ndarray):
        return np.concatenate((pos, flat), axis=-1)
    return torch.cat((pos, flat), dim=-1)


def urdf_to_expmap(states, time_axis: int | None = None):
    """URDF joint values -> exp-map states.

    With ``time_axis`` the exp-maps are made continuous along that axis (see
    :func:`hmp_ros.rotations.unwrap_expmap`), which finite-difference
    velocities need. numpy in, numpy out; tensors stay tensors (no unwrap).
    """
    pos, rot = _split(states)
    expmap = rotations.euler_xyz_to_expmap(rot)
    if time_axis is not None:
        if not isinstance(expmap, np.ndarray):
            raise TypeError('unwrapping along time needs a numpy array')
        axis = time_axis if time_axis >= 0 else states.ndim + time_axis
        expmap = rotations.unwrap_expmap(expmap, axis=axis)
    return _join(pos, expmap)


def expmap_to_urdf(states):
    """Exp-map states -> URDF joint values (Euler XYZ per rotation)."""
    pos, rot = _split(states)
    return _join(pos, rotations.expmap_to_euler_xyz(rot))


def rotation_matrices(states, representation: str = 'expmap'):
    """(..., 66) -> base translation (..., 3) and rotations (..., 21, 3, 3)."""
    pos, rot = _split(states)
    if representation == 'expmap':
        return pos, rotations.expmap_to_matrix(rot)
    if representation == 'urdf':
        return pos, rotations.euler_xyz_to_matrix(rot)
    raise ValueError(f"representation must be 'expmap' or 'urdf', not {representation!r}")

"""Retarget a BVH capture onto the 66-D state with the subject's own segments.

The state is subject-independent: every joint angle is zero at the human
model's zero pose (standing, arms out to the sides, the default adult's bone
directions) whoever the subject is, and each segment's rotation is the
*minimal* one (no twist about the bone) that carries its bone from the zero
pose onto the capture's. So a person standing still has small joint angles,
the same for every subject and every capture session, and no joint's
exponential map comes near π in ordinary motion (a bone would have to point
opposite to its zero-pose direction).

Per joint, from the parent's frame down the tree:

* a joint with one child (a bone): the swing that turns the model's zero-pose
  bone direction onto the capture's bone direction seen from the parent;
* ``base`` and ``torso`` (three children each): the full frame of the
  capture's three child points (up = the spine, x = from the right child to
  the left one), i.e. the capture joint's global orientation times a
  constant correction ``C`` fixed from the skeleton alone;
* a leaf (head, wrists, toes: no bone of its own, nothing hangs off it): the
  capture's own rotation relative to its parent, expressed in the axes of the
  parent's bone; zero when the leaf is in line with its parent.

Only the capture's joint *positions* enter the bone joints, which is also how
a camera skeleton (positions only) maps onto the state
(:func:`state_from_positions`). The subject's segment lengths and the
relative placement of the hips and shoulders come from the file, so our
forward kinematics reproduces the capture's joint positions up to rounding
(and up to any bone stretching in the file).

``W`` turns the capture world (Y up, centimetres) into ours (Z up, metres).
"""

from __future__ import annotations

import dataclasses
from typing import Dict, Optional, Tuple

import numpy as np

from . import rotations
from .bvh import BvhClip, BvhError
from .kinematics import HumanModel
from .skeleton import DEFAULT_OFFSETS, JOINTS, KEY_POINTS, STATE_DIM

# Our joint -> the Bandai Namco skeleton's joint ("base" is the hips' centre).
BANDAI_NAMCO_MAP: Dict[str, str] = {
    'base': 'Hips', 'pelvis': 'Spine', 'torso': 'Chest', 'neck': 'Neck', 'head': 'Head',
    'linnerShoulder': 'Shoulder_L', 'lShoulder': 'UpperArm_L', 'lElbow': 'LowerArm_L',
    'lWrist': 'Hand_L', 'rinnerShoulder': 'Shoulder_R', 'rShoulder': 'UpperArm_R',
    'rElbow': 'LowerArm_R', 'rWrist': 'Hand_R', 'lHip': 'UpperLeg_L', 'lKnee': 'LowerLeg_L',
    'lAnkle': 'Foot_L', 'lToe': 'Toes_L', 'rHip': 'UpperLeg_R', 'rKnee': 'LowerLeg_R',
    'rAnkle': 'Foot_R', 'rToe': 'Toes_R',
}

# Capture world (Y up, the actor facing +Z) -> ours (Z up, facing -Y).
WORLD_FROM_BVH = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])

_CHILDREN: Dict[str, list] = {}
for _joint, _parent in JOINTS:
    _CHILDREN.setdefault(_parent or 'base', []).append(_joint)
# Joints with several children: (the child whose bone is "up", left child, right child).
_FRAMED = {'base': ('pelvis', 'lHip', 'rHip'), 'torso': ('neck', 'linnerShoulder', 'rinnerShoulder')}


@dataclasses.dataclass
class Retargeted:
    model: HumanModel
    states: np.ndarray      # (F, 66) URDF joint values
    times: np.ndarray       # (F,) seconds from the first frame
    rate: float


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v)
    if n < 1e-9:
        raise ValueError('zero-length bone')
    return v / n


def _min_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector a onto unit vector b."""
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(np.dot(a, b))
    if s < 1e-9:
        if c > 0:
            return np.eye(3)
        # Opposite: half a turn about any axis perpendicular to a.
        perp = _unit(np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0]))
        return 2 * np.outer(perp, perp) - np.eye(3)
    return rotations.expmap_to_matrix(axis / s * np.arctan2(s, c))


def _frame(up: np.ndarray, left: np.ndarray) -> np.ndarray:
    """Columns x (left), y (back), z (up) of an orthonormal frame."""
    z = _unit(up)
    x = _unit(left - np.dot(left, z) * z)
    return np.stack((x, np.cross(z, x), z), axis=1)


def _corrections(clip: BvhClip, names: Dict[str, str], trans0: np.ndarray
                 ) -> Dict[str, np.ndarray]:
    """C per joint: maps our joint frame into the capture joint's local frame."""
    index = {j: clip.index(b) for j, b in names.items()}

    def local_offset(child: str) -> np.ndarray:
        return trans0[index[child]]

    corrections: Dict[str, np.ndarray] = {}
    order = ['base'] + [j for j, _ in JOINTS]
    parent_of = {j: (p or 'base') for j, p in JOINTS}
    for joint in order:
        kids = _CHILDREN.get(joint, [])
        if joint in _FRAMED:
            up, left, right = _FRAMED[joint]
            capture = _frame(local_offset(up), local_offset(left) - local_offset(right))
            ours = _frame(np.asarray(DEFAULT_OFFSETS[up]),
                          np.asarray(DEFAULT_OFFSETS[left]) - np.asarray(DEFAULT_OFFSETS[right]))
            corrections[joint] = capture @ ours.T
        elif kids:
            (child,) = kids
            corrections[joint] = _min_rotation(_unit(np.asarray(DEFAULT_OFFSETS[child])),
                                               _unit(local_offset(child)))
        else:
            # A leaf (head, wrists, toes) has no bone of its own to align:
            # it keeps its parent's convention.
            corrections[joint] = corrections[parent_of[joint]]
    return corrections


def _swing(zero: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(F, 3, 3) minimal rotations taking unit vector ``zero`` onto unit ``target`` (F, 3)."""
    axis = np.cross(zero, target)
    s = np.linalg.norm(axis, axis=-1, keepdims=True)
    c = target @ zero
    expmap = axis / np.maximum(s, 1e-12) * np.arctan2(s, c[:, None])
    opposite = (s[:, 0] < 1e-9) & (c < 0)
    if opposite.any():  # half a turn about any axis perpendicular to the bone
        expmap[opposite] = np.pi * _unit(np.cross(zero, [1.0, 0.0, 0.0] if abs(zero[0]) < 0.9
                                                  else [0.0, 1.0, 0.0]))
    return rotations.expmap_to_matrix(expmap)


def _units(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    if (n < 1e-9).any():
        raise ValueError('zero-length bone')
    return v / n


def _frames(up: np.ndarray, left: np.ndarray) -> np.ndarray:
    """(F, 3, 3) frames, columns x (left), y (back), z (up); vectorised :func:`_frame`."""
    z = _units(up)
    x = _units(left - (left * z).sum(-1, keepdims=True) * z)
    return np.stack((x, np.cross(z, x), z), axis=-1)


def state_from_positions(model: HumanModel, positions,
                         leaf_rotations: Optional[Dict[str, np.ndarray]] = None) -> np.ndarray:
    """URDF states (F, 66) from global joint positions, the subject-independent convention.

    ``positions`` maps every joint of the model (``base`` and the 20 of
    :data:`hmp_ros.skeleton.JOINTS`) to its (F, 3) positions in our world
    (metres, Z up), or is one (F, 21, 3) array in that order (as
    :meth:`HumanModel.joint_positions` returns it). This is all a
    positions-only tracker (a camera skeleton)
    gives. Bones get their minimal rotation; ``base`` and ``torso`` the frame
    of their three child points. Leaves (head, wrists, toes) move no joint,
    so positions say nothing about them: their local rotations are
    ``leaf_rotations[joint]`` (F, 3, 3) when given, else zero. Joint positions
    are reproduced exactly when the segment lengths of ``model`` are the
    subject's.
    """
    if not isinstance(positions, dict):
        array = np.asarray(positions, dtype=np.float64)
        if array.ndim != 3 or array.shape[1:] != (len(JOINTS) + 1, 3):
            raise ValueError(f'positions must be (F, {len(JOINTS) + 1}, 3), got {array.shape}')
        positions = {j: array[:, i] for i, j in enumerate(['base'] + [j for j, _ in JOINTS])}
    base_pos = np.asarray(positions['base'], dtype=np.float64)
    frames = len(base_pos)
    offsets = {j: np.asarray(o, dtype=np.float64) for j, o in model.offsets.items()}
    world: Dict[str, np.ndarray] = {}
    local: Dict[str, np.ndarray] = {}
    for joint in ['base'] + [j for j, _ in JOINTS]:
        parent = None if joint == 'base' else dict(JOINTS)[joint] or 'base'
        parent_rot = np.broadcast_to(np.eye(3), (frames, 3, 3)) if parent is None else world[parent]
        if joint in _FRAMED:
            up, left, right = _FRAMED[joint]
            seen = _frames(positions[up] - positions[joint], positions[left] - positions[right])
            zero = _frame(offsets[up], offsets[left] - offsets[right])
            rot = seen @ zero.T
            local[joint] = np.swapaxes(parent_rot, -1, -2) @ rot
        elif _CHILDREN.get(joint):
            (child,) = _CHILDREN[joint]
            bone = _units(np.asarray(positions[child]) - np.asarray(positions[joint]))
            local[joint] = _swing(_unit(offsets[child]),
                                  np.einsum('fji,fj->fi', parent_rot, bone))
        elif leaf_rotations is not None and joint in leaf_rotations:
            local[joint] = np.asarray(leaf_rotations[joint], dtype=np.float64)
        else:
            local[joint] = np.broadcast_to(np.eye(3), (frames, 3, 3))
        world[joint] = parent_rot @ local[joint]
    local_rot = np.stack([local['base']] + [local[j] for j, _ in JOINTS], axis=1)
    angles = rotations.matrix_to_euler_xyz(local_rot)       # (F, 21, 3)
    states = np.concatenate((base_pos, angles.reshape(frames, -1)), axis=1)
    assert states.shape[1] == STATE_DIM
    return states


def retarget(clip: BvhClip, names: Dict[str, str] = BANDAI_NAMCO_MAP,
             unit_scale: float = 0.01, subject: Optional[str] = None) -> Retargeted:
    """Turn a BVH clip into URDF joint values of a subject-specific model."""
    missing = sorted(b for b in names.values() if b not in clip.names)
    if missing:
        raise BvhError(f'{clip.path}: cannot map this skeleton onto the human model: '
                       f'missing joints {", ".join(missing)}')
    index = {j: clip.index(b) for j, b in names.items()}
    for joint, parent in JOINTS:
        want = index[parent or 'base']
        if clip.joints[index[joint]].parent != want:
            raise BvhError(f'{clip.path}: cannot map this skeleton: {names[joint]} is not '
                           f'a child of {clip.joints[want].name}')
    trans = clip.local_translations()
    try:
        corrections = _corrections(clip, names, trans[0])
    except ValueError as exc:
        raise BvhError(f'{clip.path}: cannot map this skeleton: {exc}') from exc
    positions, globals_ = clip.global_transforms()

    # Segments from the file: bones along the default adult's directions with
    # the subject's lengths; the hips and shoulders placed as captured.
    offsets = {}
    for joint, parent in JOINTS:
        c_parent = corrections[parent or 'base']
        offsets[joint] = unit_scale * (c_parent.T @ trans[0, index[joint]])
    model = HumanModel(offsets, name=subject or 'bvh_subject')

    points = {j: unit_scale * positions[:, index[j]] @ WORLD_FROM_BVH.T for j in index}
    leaves = {}
    for joint, parent in JOINTS:
        if not _CHILDREN.get(joint):
            # The capture's rotation of the leaf relative to its parent, in the
            # parent bone's axes (the correction maps ours onto the capture's).
            c = corrections[parent]
            relative = np.swapaxes(globals_[:, index[parent]], -1, -2) @ globals_[:, index[joint]]
            leaves[joint] = c.T @ relative @ c
    try:
        states = state_from_positions(model, points, leaves)
    except ValueError as exc:
        raise BvhError(f'{clip.path}: cannot map this skeleton: {exc}') from exc
    times = np.arange(len(states)) * clip.frame_time
    return Retargeted(model, states, times, clip.rate)


def capture_key_points(clip: BvhClip, names: Dict[str, str] = BANDAI_NAMCO_MAP,
                       unit_scale: float = 0.01) -> np.ndarray:
    """(F, 9, 3) key points straight from the capture's own kinematics, our world."""
    positions, _ = clip.global_transforms()
    key = ['base' if k == 'pelvis' else k for k in KEY_POINTS]
    cols = [clip.index(names[k]) for k in key]
    return unit_scale * positions[:, cols] @ WORLD_FROM_BVH.T


def resample(states: np.ndarray, times: np.ndarray, rate: float) -> Tuple[np.ndarray, np.ndarray]:
    """Resample URDF states to ``rate`` Hz: linear base, slerp rotations."""
    if rate <= 0:
        raise ValueError('rate must be positive')
    new_times = np.arange(0.0, times[-1] + 1e-9, 1.0 / rate)
    idx = np.clip(np.searchsorted(times, new_times, side='right') - 1, 0, len(times) - 2) \
        if len(times) > 1 else np.zeros(len(new_times), dtype=int)
    if len(times) == 1:
        return np.repeat(states[:1], len(new_times), axis=0), new_times
    span = times[idx + 1] - times[idx]
    w = np.clip((new_times - times[idx]) / span, 0.0, 1.0)
    base = states[idx, :3] * (1 - w[:, None]) + states[idx + 1, :3] * w[:, None]
    rot = states[:, 3:].reshape(len(states), -1, 3)
    q0 = rotations.matrix_to_quat(rotations.euler_xyz_to_matrix(rot[idx]))
    q1 = rotations.matrix_to_quat(rotations.euler_xyz_to_matrix(rot[idx + 1]))
    q1 = np.where((q0 * q1).sum(-1, keepdims=True) < 0, -q1, q1)
    dot = np.clip((q0 * q1).sum(-1, keepdims=True), -1.0, 1.0)
    theta = np.arccos(dot)
    sin = np.sin(theta)
    ww = w[:, None, None]
    safe = sin > 1e-6
    a = np.where(safe, np.sin((1 - ww) * theta) / np.where(safe, sin, 1), 1 - ww)
    b = np.where(safe, np.sin(ww * theta) / np.where(safe, sin, 1), ww)
    q = a * q0 + b * q1
    angles = rotations.matrix_to_euler_xyz(rotations.quat_to_matrix(q))
    return np.concatenate((base, angles.reshape(len(new_times), -1)), axis=1), new_times

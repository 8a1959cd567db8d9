"""Human forward kinematics: Pinocchio as the reference, torch for speed and gradients.

A :class:`HumanModel` is one subject: the 20 segment offsets of
:mod:`hmp_ros.skeleton`. Its URDF is loaded with Pinocchio (which also checks
it), and a batched, differentiable torch forward kinematics reproduces
Pinocchio's joint placements; it takes states either as URDF joint values or
as exp-maps (the network's layout).
"""

from __future__ import annotations

from typing import Dict, Mapping, Optional, Sequence

import numpy as np
import torch

from . import state as state_layout
from .skeleton import (DEFAULT_OFFSETS, JOINT_NAMES, JOINTS, KEY_POINTS, STATE_DIM,
                       STATE_NAMES)
from .urdf import human_urdf

# Parent index of each joint in the FK arrays: 0 is the base, joint i is i + 1.
_PARENT_INDEX = tuple(0 if parent is None else JOINT_NAMES.index(parent) + 1
                      for _, parent in JOINTS)
# Where each key point sits in the (21, 3) array of base + joint positions.
# "pelvis" is the base origin (the centre between the hips).
_KEY_INDEX = tuple(0 if name == 'pelvis' else JOINT_NAMES.index(name) + 1
                   for name in KEY_POINTS)


def _import_pinocchio():
    try:
        import pinocchio
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError(
            'Pinocchio is required: on ROS install ros-jazzy-pinocchio (rosdep key '
            "'pinocchio'), elsewhere pip install 'hmp_ros[pinocchio]'") from exc
    return pinocchio


def _depth_levels():
    """The joints by depth in the tree: per level, (joint indices, each one's parent's
    slot in the level before, the joints' rotation slots); level 0 is the base alone.
    Also the order that puts the levels' positions back into base + JOINTS order."""
    depth = {0: 0}
    for i, parent in enumerate(_PARENT_INDEX):
        depth[i + 1] = depth[parent] + 1    # JOINTS lists every parent before its children
    levels, previous = [], [0]
    for d in range(1, max(depth.values()) + 1):
        nodes = [n for n in range(1, len(_PARENT_INDEX) + 1) if depth[n] == d]
        levels.append((torch.tensor([n - 1 for n in nodes]),
                       torch.tensor([previous.index(_PARENT_INDEX[n - 1]) for n in nodes]),
                       torch.tensor(nodes)))
        previous = nodes
    order = [0] + [int(n) for _, _, nodes in levels for n in nodes]
    return tuple(levels), torch.tensor([order.index(n) for n in range(len(order))])


# The 20 joints in six levels of the tree: one batched product per level instead of
# one per joint. At the online solver's sizes (1-5 x 30 states) the per-joint loop
# was mostly the dispatch of 3 x 3 products: side by side 1.3-1.7 x slower, forward
# and backward (benchmarks/bench_kinematics.py --levels).
_LEVELS, _LEVEL_ORDER = _depth_levels()
_LEVELS_ON: Dict[torch.device, tuple] = {}


def _levels_on(device: torch.device):
    if device not in _LEVELS_ON:
        _LEVELS_ON[device] = (tuple(tuple(t.to(device) for t in level) for level in _LEVELS),
                              _LEVEL_ORDER.to(device))
    return _LEVELS_ON[device]


def forward_kinematics(states: torch.Tensor, offsets: torch.Tensor,
                       representation: str = 'expmap') -> torch.Tensor:
    """(..., 66) states and (..., 20, 3) offsets -> (..., 21, 3) positions.

    ``offsets`` broadcasts against the states' leading dimensions, so a batch
    of different subjects is one call: states (B, T, 66), offsets (B, 1, 20, 3).
    """
    base_pos, rot = state_layout.rotation_matrices(states, representation)
    levels, order = _levels_on(rot.device)
    frames = rot[..., :1, :, :]
    positions = [base_pos[..., None, :]]
    last = len(levels) - 1
    for level, (joints, parents, nodes) in enumerate(levels):
        parent_rot = frames.index_select(-3, parents)
        positions.append(positions[-1].index_select(-2, parents)
                         + (parent_rot @ offsets.index_select(-2, joints)[..., None])[..., 0])
        if level < last:        # the last level's frames have no children
            frames = parent_rot @ rot.index_select(-3, nodes)
    return torch.cat(positions, dim=-2).index_select(-2, order)


def key_points_from_positions(positions: torch.Tensor) -> torch.Tensor:
    """(..., 21, 3) joint positions -> (..., 9, 3) key points."""
    return positions[..., list(_KEY_INDEX), :]


class HumanModel:
    """A human of given segment offsets (metres, parent frame, zero pose)."""

    def __init__(self, offsets: Mapping[str, Sequence[float]], name: str = 'human',
                 urdf: Optional[str] = None):
        missing = [j for j in JOINT_NAMES if j not in offsets]
        if missing:
            raise ValueError(f'offsets missing for joints: {", ".join(missing)}')
        self.name = name
        self.offsets: Dict[str, np.ndarray] = {
            j: np.asarray(offsets[j], dtype=np.float64).reshape(3) for j in JOINT_NAMES}
        self._offset_array = np.stack([self.offsets[j] for j in JOINT_NAMES])
        self._urdf = urdf
        self._pin = None
        self._torch_offsets: Dict[tuple, torch.Tensor] = {}

    # ----------------------------------------------------------------- loading
    @classmethod
    def default(cls) -> 'HumanModel':
        """The default adult of the spec (MoGaze participant p1_1)."""
        return cls(DEFAULT_OFFSETS, name='default_human')

    @classmethod
    def from_urdf_string(cls, urdf: str) -> 'HumanModel':
        """Load a human URDF with Pinocchio and read the offsets from its joints.

        Raises ``ValueError`` when the URDF lacks one of the 66 joints, has a
        joint of the wrong type or axis, or a rotated joint frame (the torch
        kinematics assumes the chain of the spec).
        """
        pin = _import_pinocchio()
        try:
            model = pin.buildModelFromXML(urdf)
        except (RuntimeError, ValueError) as exc:
            raise ValueError(f'not a loadable URDF: {exc}') from exc
        missing = [n for n in STATE_NAMES if not model.existJointName(n)]
        if missing:
            raise ValueError(f'URDF lacks joints of the human model: {", ".join(missing[:6])}'
                             + (' ...' if len(missing) > 6 else ''))
        for dof in STATE_NAMES:
            joint = model.joints[model.getJointId(dof)]
            placement = model.jointPlacements[model.getJointId(dof)]
            kind = joint.shortname()
            expected = ('JointModelP' if dof.startswith('baseTrans') else 'JointModelR') + dof[-1]
            if kind != expected:
                raise ValueError(f'joint {dof} is {kind}, expected {expected} '
                                 '(a revolute/prismatic joint along its own axis)')
            if not np.allclose(placement.rotation, np.eye(3), atol=1e-9):
                raise ValueError(f'joint {dof} has a rotated origin; the human model '
                                 'needs rpy="0 0 0" on every joint')
            if not dof.endswith('RotX') and not dof.startswith('base') \
                    and np.linalg.norm(placement.translation) > 1e-9:
                raise ValueError(f'joint {dof} must sit at its RotX joint (zero offset)')
        for dof in STATE_NAMES[1:6]:
            if np.linalg.norm(model.jointPlacements[model.getJointId(dof)].translation) > 1e-9:
                raise ValueError(f'base joint {dof} must have a zero offset')
        offsets = {j: model.jointPlacements[model.getJointId(f'{j}RotX')].translation.copy()
                   for j in JOINT_NAMES}
        human = cls(offsets, name=model.name or 'human', urdf=urdf)
        human._pin = model
        return human

    def to_urdf(self) -> str:
        if self._urdf is None:
            self._urdf = human_urdf(self.offsets, name=self.name)
        return self._urdf

    @property
    def pinocchio_model(self):
        if self._pin is None:
            self._pin = _import_pinocchio().buildModelFromXML(self.to_urdf())
        return self._pin

    @property
    def offset_array(self) -> np.ndarray:
        """(20, 3) offsets in JOINTS order."""
        return self._offset_array.copy()

    # ------------------------------------------------------------- kinematics
    def _offsets_for(self, like: torch.Tensor) -> torch.Tensor:
        key = (like.dtype, like.device)
        if key not in self._torch_offsets:
            self._torch_offsets[key] = torch.as_tensor(self._offset_array, dtype=like.dtype,
                                                       device=like.device)
        return self._torch_offsets[key]

    def torch_joint_positions(self, states: torch.Tensor, representation: str = 'expmap'
                              ) -> torch.Tensor:
        """(..., 66) -> (..., 21, 3): base origin, then the 20 joints in JOINTS order."""
        return forward_kinematics(states, self._offsets_for(states), representation)

    def torch_key_points(self, states: torch.Tensor, representation: str = 'expmap'
                         ) -> torch.Tensor:
        """(..., 66) -> (..., 9, 3) key points in :data:`KEY_POINTS` order."""
        return key_points_from_positions(self.torch_joint_positions(states, representation))

    def key_points(self, states) -> np.ndarray:
        """URDF joint values (N, 66) -> (N, 9, 3) world key points in metres."""
        arr = np.asarray(states, dtype=np.float64)
        if arr.ndim != 2 or arr.shape[1] != STATE_DIM:
            raise ValueError(f'states must be (N, {STATE_DIM}), got {arr.shape}')
        with torch.no_grad():
            return self.torch_key_points(torch.from_numpy(arr), 'urdf').numpy()

    def joint_positions(self, states, representation: str = 'urdf') -> np.ndarray:
        arr = torch.from_numpy(np.asarray(states, dtype=np.float64))
        with torch.no_grad():
            return self.torch_joint_positions(arr, representation).numpy()

    def pinocchio_joint_positions(self, states) -> np.ndarray:
        """Reference: the same (N, 21, 3) positions computed by Pinocchio."""
        pin = _import_pinocchio()
        model = self.pinocchio_model
        data = model.createData()
        q_index = [model.joints[model.getJointId(n)].idx_q for n in STATE_NAMES]
        frame_ids = [model.getJointId('baseRotZ')] + [model.getJointId(f'{j}RotX')
                                                      for j in JOINT_NAMES]
        arr = np.asarray(states, dtype=np.float64).reshape(-1, STATE_DIM)
        out = np.empty((arr.shape[0], len(frame_ids), 3))
        q = pin.neutral(model)
        for n, row in enumerate(arr):
            q[q_index] = row
            pin.forwardKinematics(model, data, q)
            for k, jid in enumerate(frame_ids):
                out[n, k] = data.oMi[jid].translation
        return out

    def height(self) -> float:
        """Standing height of the base origin above the soles (zero pose)."""
        knee, ankle, toe = (self.offsets[j] for j in ('lKnee', 'lAnkle', 'lToe'))
        return float(-(knee[2] + ankle[2] + toe[2]))

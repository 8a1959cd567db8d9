"""Frame positions and Jacobians of a whole trajectory at once, from a Pinocchio model.

Why: the robot block of a joint plan evaluates the tracked frame at every
step of the trajectory many times a cycle. Pinocchio called once per
configuration from Python cost about 0.7 ms for the 61 configurations of a
mobile-base plan on the reference VM, a third of the robot solve. Here every
joint's placement is composed for all configurations at once with numpy, in
the joint order of the model, so a call costs a few numpy operations per
joint.

Only chains of 1-dof joints along a coordinate axis are handled: revolute
and prismatic joints about x, y or z (Pinocchio's RX ... PZ), which is what
URDF revolute and prismatic joints along an axis load as. :func:`from_model`
returns ``None`` for any other model, and the caller keeps Pinocchio's
per-configuration loop. The values equal Pinocchio's (tested to 1e-12):
positions in the world, translational Jacobians in LOCAL_WORLD_ALIGNED.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np

_AXES = {'X': 0, 'Y': 1, 'Z': 2}
MAX_MOVING_JOINTS = 16


@dataclass(frozen=True)
class _Joint:
    parent: int            # index into the chain's joints, -1 for the universe
    rotation: np.ndarray   # (3, 3) placement in the parent joint's frame
    translation: np.ndarray
    revolute: bool
    axis: int              # 0, 1, 2: x, y, z of the joint's own frame
    index_q: int
    identity: bool         # rotation is the identity (skip its product)
    offset: bool           # translation is not zero


class ChainKinematics:
    """Batched forward kinematics of the tracked frames of a serial or tree robot."""

    def __init__(self, joints: Sequence[_Joint], frames: Sequence[Tuple[int, np.ndarray]],
                 nq: int):
        self._joints = tuple(joints)
        # per frame: (parent joint index, translation in the joint's frame)
        self._frames = tuple(frames)
        self.nq = nq
        # The joints that move each frame (its parent joint and that joint's ancestors).
        self._support = []
        for parent, _ in self._frames:
            chain, j = [], parent
            while j >= 0:
                chain.append(j)
                j = self._joints[j].parent
            self._support.append(tuple(reversed(chain)))
        self._needed = frozenset(j for chain in self._support for j in chain)

    @property
    def moving_joints(self) -> int:
        """How many joints move the tracked frames (each costs a few numpy operations)."""
        return len(self._needed)

    def positions_and_jacobians(self, q: np.ndarray, jacobians: bool = True
                                ) -> Tuple[np.ndarray, Optional[np.ndarray]]:
        """(N, nq) configurations -> positions (N, k, 3), Jacobians (N, k, 3, nq)."""
        n = len(q)
        rotations, origins = [], []
        for j, joint in enumerate(self._joints):
            if j not in self._needed:       # moves no tracked frame
                rotations.append(None)
                origins.append(None)
                continue
            angle = q[:, joint.index_q]
            if joint.parent < 0:    # placed in the world: constant before the joint moves
                r = np.broadcast_to(joint.rotation, (n, 3, 3))
                t = np.broadcast_to(joint.translation, (n, 3))
            else:
                r_parent, t_parent = rotations[joint.parent], origins[joint.parent]
                r = r_parent if joint.identity else r_parent @ joint.rotation
                t = t_parent + r_parent @ joint.translation if joint.offset else t_parent
            if joint.revolute:
                r = r @ _axis_rotations(joint.axis, angle)
            else:
                t = t + r[:, :, joint.axis] * angle[:, None]
            rotations.append(r)
            origins.append(t)
        k = len(self._frames)
        positions = np.empty((n, k, 3))
        jac = np.zeros((n, k, 3, self.nq)) if jacobians else None
        for i, (parent, offset) in enumerate(self._frames):
            if parent < 0:
                positions[:, i] = offset
                continue
            point = origins[parent] + rotations[parent] @ offset
            positions[:, i] = point
            if jac is None:
                continue
            for j in self._support[i]:
                joint = self._joints[j]
                axis = rotations[j][:, :, joint.axis]       # the joint's axis in the world
                jac[:, i, :, joint.index_q] = _cross(axis, point - origins[j]) \
                    if joint.revolute else axis
        return positions, jac


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a x b of (N, 3) arrays (np.cross costs more at these sizes)."""
    return np.stack((a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
                     a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]), axis=1)


def _axis_rotations(axis: int, angle: np.ndarray) -> np.ndarray:
    """(N,) angles -> (N, 3, 3) rotations about coordinate ``axis``."""
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros((len(angle), 3, 3))
    a, b = [(1, 2), (2, 0), (0, 1)][axis]
    out[:, axis, axis] = 1.0
    out[:, a, a] = c
    out[:, b, b] = c
    out[:, a, b] = -s
    out[:, b, a] = s
    return out


def from_model(model, frame_ids: Sequence[int],
               most: Optional[int] = MAX_MOVING_JOINTS) -> Optional[ChainKinematics]:
    """The batched kinematics of ``model``'s frames ``frame_ids``, or ``None``
    where a joint is not a 1-dof joint along a coordinate axis, or more than
    ``most`` joints (None: no limit) move the frames."""
    joints = []
    for j in range(1, model.njoints):
        name = model.joints[j].shortname()
        kind, axis = name[len('JointModel'):-1], name[-1:]
        if not name.startswith('JointModel') or kind not in ('R', 'P') or axis not in _AXES \
                or model.joints[j].nq != 1:
            return None
        placement = model.jointPlacements[j]
        rotation, translation = np.array(placement.rotation), np.array(placement.translation)
        joints.append(_Joint(int(model.parents[j]) - 1, rotation, translation, kind == 'R',
                             _AXES[axis], int(model.joints[j].idx_q),
                             bool(np.array_equal(rotation, np.eye(3))), bool(np.any(translation))))
    frames = []
    for fid in frame_ids:
        frame = model.frames[fid]
        parent = int(frame.parentJoint if hasattr(frame, 'parentJoint') else frame.parent)
        frames.append((parent - 1, np.array(frame.placement.translation)))
    chain = ChainKinematics(joints, frames, model.nq)
    # Each moving joint costs a few numpy operations over the whole trajectory;
    # at about 24 (the human model up to a wrist) that is Pinocchio's loop's time.
    return chain if most is None or chain.moving_joints <= most else None

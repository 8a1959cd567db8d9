"""The 66-D human state and its kinematic tree (``shared/spec/human-model.md``).

The state is ``s = (p, r, j)``: base translation (3, metres), base rotation
(3) and 20 joints with 3 angles each. As stored in a ``JointState`` (and as
URDF joint values) every rotation is a chain RotX -> RotY -> RotZ, i.e.
intrinsic Euler XYZ angles in radians. Inside the network the same slots hold
exponential maps instead (see :mod:`hmp_ros.rotations`).
"""

from __future__ import annotations

from typing import Dict, List, Optional, Tuple

# Joints in state order after the base, each with its parent (None = base).
JOINTS: Tuple[Tuple[str, Optional[str]], ...] = (
    ('pelvis', None),
    ('torso', 'pelvis'),
    ('neck', 'torso'),
    ('head', 'neck'),
    ('linnerShoulder', 'torso'),
    ('lShoulder', 'linnerShoulder'),
    ('lElbow', 'lShoulder'),
    ('lWrist', 'lElbow'),
    ('rinnerShoulder', 'torso'),
    ('rShoulder', 'rinnerShoulder'),
    ('rElbow', 'rShoulder'),
    ('rWrist', 'rElbow'),
    ('lHip', None),
    ('lKnee', 'lHip'),
    ('lAnkle', 'lKnee'),
    ('lToe', 'lAnkle'),
    ('rHip', None),
    ('rKnee', 'rHip'),
    ('rAnkle', 'rKnee'),
    ('rToe', 'rAnkle'),
)

JOINT_NAMES: Tuple[str, ...] = tuple(name for name, _ in JOINTS)
JOINT_PARENT: Dict[str, Optional[str]] = dict(JOINTS)
NUM_JOINTS = len(JOINTS)  # 20

# Names of the 66 degrees of freedom, in state order (JointState ``name``).
STATE_NAMES: Tuple[str, ...] = (
    ('baseTransX', 'baseTransY', 'baseTransZ', 'baseRotX', 'baseRotY', 'baseRotZ')
    + tuple(f'{joint}Rot{axis}' for joint in JOINT_NAMES for axis in 'XYZ')
)
STATE_DIM = len(STATE_NAMES)  # 66
assert STATE_DIM == 66

# Slices of the state vector.
BASE_POS = slice(0, 3)
BASE_ROT = slice(3, 6)
JOINT_ROT = slice(6, 66)


def rotation_slice(index: int) -> slice:
    """Slice of rotation ``index`` (0 = base, 1.. = JOINTS order) in the state."""
    return slice(3 + 3 * index, 6 + 3 * index)


NUM_ROTATIONS = NUM_JOINTS + 1  # base + joints

# Default adult (MoGaze participant p1_1), metres, parent frame at zero pose.
# Z up, +X to the person's left, the person faces -Y.
DEFAULT_OFFSETS: Dict[str, Tuple[float, float, float]] = {
    'pelvis': (0.0, 0.0, 0.074),
    'torso': (0.0, 0.0, 0.201),
    'neck': (0.0, 0.0, 0.234),
    'head': (0.0, -0.018, 0.140),
    'linnerShoulder': (0.036, 0.0, 0.183),
    'lShoulder': (0.153, 0.0, 0.0),
    'lElbow': (0.243, 0.0, 0.0),
    'lWrist': (0.259, 0.0, 0.0),
    'rinnerShoulder': (-0.036, 0.0, 0.183),
    'rShoulder': (-0.153, 0.0, 0.0),
    'rElbow': (-0.243, 0.0, 0.0),
    'rWrist': (-0.259, 0.0, 0.0),
    'lHip': (0.090, 0.0, 0.0),
    'lKnee': (0.0, 0.0, -0.383),
    'lAnkle': (0.0, 0.0, -0.35),
    'lToe': (0.0, -0.136, -0.059),
    'rHip': (-0.090, 0.0, 0.0),
    'rKnee': (0.0, 0.0, -0.383),
    'rAnkle': (0.0, 0.0, -0.35),
    'rToe': (0.0, -0.136, -0.059),
}

# Key points for evaluation and costs, in this order. "pelvis" is the base
# origin (the centre between the hips), not the pelvis joint above it.
KEY_POINTS: Tuple[str, ...] = (
    'pelvis', 'lWrist', 'rWrist', 'lElbow', 'rElbow',
    'lKnee', 'rKnee', 'lAnkle', 'rAnkle',
)
KEY_POINT_INDEX: Dict[str, int] = {name: i for i, name in enumerate(KEY_POINTS)}

# Height of the base origin above the floor for the default adult (hips to
# the sole along the leg, plus the toe drop).
DEFAULT_BASE_HEIGHT = 0.383 + 0.35 + 0.059


def children(joint: Optional[str]) -> List[str]:
    """Joints whose parent is ``joint`` (None = base)."""
    return [name for name, parent in JOINTS if parent == joint]


def limb_of(key_point: str) -> Tuple[str, ...]:
    """The joints whose rotations move ``key_point`` and nothing off its limb:
    its ancestors up to the first that branches (the torso) or the base.

    ``limb_of('lWrist')`` is ``('lElbow', 'lShoulder', 'linnerShoulder')``; the
    pelvis (the base origin) has no limb."""
    limb = []
    joint = JOINT_PARENT.get(key_point)
    while joint is not None:
        limb.append(joint)
        parent = JOINT_PARENT[joint]
        if parent is None or len(children(parent)) > 1:
            break
        joint = parent
    return tuple(limb)

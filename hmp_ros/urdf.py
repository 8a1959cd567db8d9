"""URDF text of a human with the 66 degrees of freedom of the spec.

Every rotation is three revolute joints RotX -> RotY -> RotZ (the JointState
names), every base translation a prismatic joint, so a ``JointState`` of the
state drives ``robot_state_publisher`` and RViz directly.
"""

from __future__ import annotations

import math
from typing import Dict, Mapping, Sequence
from xml.sax.saxutils import quoteattr

from .skeleton import JOINTS, STATE_NAMES

ROOT_LINK = 'world'
BASE_LINK = 'base'
_ANGLE_LIMIT = 2 * math.pi
_TRANSLATION_LIMIT = 1000.0
_BONE_RADIUS = 0.03
_JOINT_RADIUS = 0.045


# Below this (metres), a coordinate is rounding noise of the retargeting
# (1e-23 and the like, which differ between CPUs and maths libraries), written as 0.
_NOISE = 1e-12


def _clean(v: float) -> float:
    return 0.0 if abs(v) < _NOISE else v


def _fmt(values: Sequence[float]) -> str:
    return ' '.join(f'{_clean(v):.6g}' for v in values)


def _bone_visual(offset: Sequence[float]) -> str:
    """A cylinder from the link origin to ``offset`` (its child joint)."""
    x, y, z = (_clean(float(v)) for v in offset)
    length = math.sqrt(x * x + y * y + z * z)
    if length < 1e-6:
        return ''
    # URDF cylinders lie along local z: tilt z onto the bone direction. A bone
    # along z has no direction in x-y: its yaw is 0, not the angle of noise.
    pitch = math.acos(max(-1.0, min(1.0, z / length)))
    yaw = math.atan2(y, x) if math.hypot(x, y) > 1e-9 * length else 0.0
    return (f'    <visual><origin xyz="{_fmt((x / 2, y / 2, z / 2))}" rpy="0 {pitch:.6g} {yaw:.6g}"/>'
            f'<geometry><cylinder radius="{_BONE_RADIUS}" length="{length:.6g}"/></geometry>'
            f'<material name="skin"/></visual>\n')


def _link(name: str, visuals: str = '') -> str:
    # Tiny inertials keep Pinocchio and Gazebo-style parsers quiet.
    return (f'  <link name={quoteattr(name)}>\n{visuals}'
            '    <inertial><mass value="0.001"/><inertia ixx="1e-6" ixy="0" ixz="0" '
            'iyy="1e-6" iyz="0" izz="1e-6"/></inertial>\n  </link>\n')


def _joint(name: str, kind: str, parent: str, child: str, axis: str,
           xyz: Sequence[float] = (0.0, 0.0, 0.0)) -> str:
    limit = _TRANSLATION_LIMIT if kind == 'prismatic' else _ANGLE_LIMIT
    return (f'  <joint name={quoteattr(name)} type="{kind}">\n'
            f'    <parent link={quoteattr(parent)}/><child link={quoteattr(child)}/>\n'
            f'    <origin xyz="{_fmt(xyz)}" rpy="0 0 0"/><axis xyz="{axis}"/>\n'
            f'    <limit lower="{-limit:.6g}" upper="{limit:.6g}" effort="1000" velocity="100"/>\n'
            '  </joint>\n')


_AXES = {'X': '1 0 0', 'Y': '0 1 0', 'Z': '0 0 1'}


def human_urdf(offsets: Mapping[str, Sequence[float]], name: str = 'human') -> str:
    """URDF of a human whose joint ``j`` sits at ``offsets[j]`` in its parent."""
    missing = [j for j, _ in JOINTS if j not in offsets]
    if missing:
        raise ValueError(f'offsets missing for joints: {", ".join(missing)}')
    children: Dict[str, list] = {}
    for joint, parent in JOINTS:
        children.setdefault(parent or BASE_LINK, []).append(joint)

    def bones(link: str) -> str:
        return ''.join(_bone_visual(offsets[c]) for c in children.get(link, ()))

    sphere = (f'    <visual><geometry><sphere radius="{_JOINT_RADIUS}"/></geometry>'
              '<material name="skin"/></visual>\n')
    parts = [f'<?xml version="1.0"?>\n<robot name={quoteattr(name)}>\n',
             '  <material name="skin"><color rgba="0.85 0.65 0.5 1"/></material>\n',
             _link(ROOT_LINK)]
    # Base: three prismatic then three revolute joints, the spec's first six names.
    chain_parent = ROOT_LINK
    for index, dof in enumerate(STATE_NAMES[:6]):
        kind = 'prismatic' if index < 3 else 'revolute'
        child = BASE_LINK if index == 5 else f'{dof}_link'
        parts.append(_link(child, (sphere + bones(BASE_LINK)) if child == BASE_LINK else ''))
        parts.append(_joint(dof, kind, chain_parent, child, _AXES[dof[-1]]))
        chain_parent = child
    for joint, parent in JOINTS:
        chain_parent = parent or BASE_LINK
        for axis in 'XYZ':
            child = joint if axis == 'Z' else f'{joint}Rot{axis}_link'
            visuals = (sphere + bones(joint)) if axis == 'Z' else ''
            parts.append(_link(child, visuals))
            xyz = offsets[joint] if axis == 'X' else (0.0, 0.0, 0.0)
            parts.append(_joint(f'{joint}Rot{axis}', 'revolute', chain_parent, child,
                                _AXES[axis], xyz))
            chain_parent = child
    parts.append('</robot>\n')
    return ''.join(parts)

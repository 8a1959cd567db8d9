"""``nav_msgs/Path`` <-> arrays of stamped planar poses.

A path is ``N >= 1`` poses: stamps (N,) int64 nanoseconds, positions (N, 3)
metres and yaws (N,) radians about +z, all in one frame. Duck-typed like the
other adapters: :func:`poses_to_path` builds rclpy or rosbags messages from
the class it is given, :func:`path_to_arrays` reads either.
"""

from __future__ import annotations

import importlib
import sys
from typing import Any, Optional, Tuple

import numpy as np

from msg_adapters.construct import is_rosbags_class, make_message
from msg_adapters.robot import quaternion_to_yaw, yaw_to_quaternion
from msg_adapters.time import ns_to_stamp_fields, stamp_to_ns


def sequence_element_class(msg_cls: type, field: str) -> type:
    """The message class of the elements of the sequence field ``field``.

    rclpy classes name it in ``get_fields_and_field_types()``
    (``'sequence<geometry_msgs/PoseStamped>'``); rosbags classes annotate it
    as ``list[geometry_msgs__msg__PoseStamped]``, a class of the same module.
    Only use it for element types whose definition is the same in every ROS 2
    distribution: rosbags keeps a message in the module of the distribution
    that introduced it, so a changed element type (``Marker`` in
    ``MarkerArray``) would resolve to an older definition.
    """
    if is_rosbags_class(msg_cls):
        fields = {name: str(kind) for name, kind in msg_cls.__annotations__.items()}
        kind = fields.get(field)
        if kind is None or not (kind.startswith('list[') and kind.endswith(']')):
            raise TypeError(f'{msg_cls.__msgtype__}.{field} is not a sequence of messages')
        element = getattr(sys.modules.get(msg_cls.__module__), kind[5:-1], None)
    else:
        kind = msg_cls.get_fields_and_field_types().get(field)
        if kind is None or not kind.startswith('sequence<') or '/' not in kind:
            raise TypeError(f'{msg_cls.__name__}.{field} is not a sequence of messages')
        package, name = kind[len('sequence<'):].rstrip('>').split(',')[0].split('/')
        element = getattr(importlib.import_module(f'{package}.msg'), name, None)
    if not isinstance(element, type):
        raise TypeError(f'cannot resolve the element class of {msg_cls!r}.{field} ({kind})')
    return element


def _check_arrays(stamps_ns: Any, positions: Any, yaws: Any) -> Tuple[np.ndarray, np.ndarray,
                                                                         np.ndarray]:
    stamps = np.asarray(stamps_ns)
    if stamps.ndim != 1 or stamps.size == 0:
        raise ValueError(f'stamps_ns must have shape (N,) with N >= 1, got {stamps.shape}')
    if stamps.dtype.kind not in 'iu':
        raise ValueError(f'stamps_ns must be integer nanoseconds, got dtype {stamps.dtype}')
    if stamps.dtype.kind == 'u' and int(stamps.max()) > np.iinfo(np.int64).max:
        raise ValueError(f'stamps_ns must fit int64 nanoseconds, got {int(stamps.max())}')
    n = stamps.size
    xyz = np.asarray(positions, dtype=np.float64)
    if xyz.ndim != 2 or xyz.shape[0] != n or xyz.shape[1] not in (2, 3):
        raise ValueError(f'positions must have shape ({n}, 3) or ({n}, 2), got {xyz.shape}')
    if xyz.shape[1] == 2:
        xyz = np.concatenate([xyz, np.zeros((n, 1))], axis=1)
    headings = np.asarray(yaws, dtype=np.float64)
    if headings.shape != (n,):
        raise ValueError(f'yaws must have shape ({n},), got {headings.shape}')
    for name, values in (('positions', xyz), ('yaws', headings)):
        bad = ~np.isfinite(values.reshape(n, -1)).all(axis=1)
        if bad.any():
            raise ValueError(f'{name} are not finite at poses {np.flatnonzero(bad).tolist()[:8]}')
    stamps = stamps.astype(np.int64)
    back = np.flatnonzero(np.diff(stamps) < 0)
    if back.size:
        i = int(back[0])
        raise ValueError(f'stamps_ns must be non-decreasing: pose {i + 1} ({stamps[i + 1]} ns) '
                         f'is before pose {i} ({stamps[i]} ns)')
    return stamps, xyz, headings


def poses_to_path(
    msg_cls: type,
    stamps_ns: Any,
    positions: Any,
    yaws: Any,
    frame_id: str,
    header_stamp_ns: Optional[int] = None,
) -> Any:
    """A ``msg_cls`` (nav_msgs/Path) through the given poses.

    ``positions`` (N, 3), or (N, 2) for poses on the ground (z = 0). Every
    PoseStamped carries ``frame_id`` and its own stamp; the header stamp is
    ``header_stamp_ns``, by default the first pose's. Raises ``ValueError``
    for an empty path, inconsistent shapes, non-finite values, decreasing
    stamps or an empty ``frame_id``.
    """
    if not isinstance(frame_id, str) or not frame_id:
        raise ValueError(f'frame_id must be a non-empty frame name, got {frame_id!r}')
    stamps, xyz, headings = _check_arrays(stamps_ns, positions, yaws)
    header_stamp = int(stamps[0]) if header_stamp_ns is None else header_stamp_ns
    pose_cls = sequence_element_class(msg_cls, 'poses')
    poses = []
    for stamp, (x, y, z), yaw in zip(stamps.tolist(), xyz.tolist(), headings.tolist()):
        qx, qy, qz, qw = yaw_to_quaternion(yaw)
        poses.append(make_message(pose_cls, {
            'header': {'stamp': ns_to_stamp_fields(stamp), 'frame_id': frame_id},
            'pose': {'position': {'x': x, 'y': y, 'z': z},
                     'orientation': {'x': qx, 'y': qy, 'z': qz, 'w': qw}},
        }))
    return make_message(msg_cls, {
        'header': {'stamp': ns_to_stamp_fields(header_stamp), 'frame_id': frame_id},
        'poses': poses,
    })


def path_to_arrays(msg: Any) -> Tuple[str, np.ndarray, np.ndarray, np.ndarray]:
    """``(frame_id, stamps_ns, positions, yaws)`` of a nav_msgs/Path.

    ``frame_id`` is the header's; stamps_ns (N,) int64 are the poses' own
    stamps, positions (N, 3), yaws (N,) in [-pi, pi]. Raises ``ValueError``
    for an empty path, a pose in another frame than the header's (an empty
    pose frame_id means the header's), non-finite positions and orientations
    that are not rotations.
    """
    frame_id = str(msg.header.frame_id)
    poses = list(msg.poses)
    if not poses:
        raise ValueError('empty Path: no poses')
    n = len(poses)
    stamps = np.empty(n, dtype=np.int64)
    xyz = np.empty((n, 3), dtype=np.float64)
    headings = np.empty(n, dtype=np.float64)
    for i, pose_stamped in enumerate(poses):
        pose_frame = str(pose_stamped.header.frame_id)
        if pose_frame and pose_frame != frame_id:
            raise ValueError(f'Path pose {i} is in frame {pose_frame!r}, '
                             f'the path header in {frame_id!r}')
        stamps[i] = stamp_to_ns(pose_stamped.header.stamp)
        p, o = pose_stamped.pose.position, pose_stamped.pose.orientation
        xyz[i] = (float(p.x), float(p.y), float(p.z))
        if not np.isfinite(xyz[i]).all():
            raise ValueError(f'Path pose {i}: position {xyz[i].tolist()} is not finite')
        try:
            headings[i] = quaternion_to_yaw(float(o.x), float(o.y), float(o.z), float(o.w))
        except ValueError as err:
            raise ValueError(f'Path pose {i}: orientation: {err}') from None
    return frame_id, stamps, xyz, headings

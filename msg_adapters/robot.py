"""Planar robot poses <-> ``nav_msgs/Odometry`` and ``geometry_msgs/PoseStamped``.

A mobile base is described by a :class:`StampedPose`: a stamp, the frame the
pose is expressed in, a position in metres and the heading (yaw, radians,
counter-clockwise about +z; yaw 0 faces +x). Incoming messages must be in the
planner's fixed frame: no TF lookups happen here, a message in another frame
is refused with :class:`FrameMismatchError`.

Duck-typed like the other adapters: reading needs only the message fields,
writing takes the message class (rclpy's or a rosbags typestore class) and
builds it through :func:`msg_adapters.construct.make_message`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Dict, Sequence, Tuple

import numpy as np

from hmp_ros.limits import MAX_BASE_POSITION
from msg_adapters.construct import make_message
from msg_adapters.time import ns_to_stamp_fields, stamp_to_ns

# A quaternion shorter than this cannot be normalised into a rotation.
MIN_QUATERNION_NORM = 1e-6
# An incoming orientation must be a unit quaternion up to this much on its
# squared norm (tf2's tolerance for transforms): anything further off is a
# corrupt or hand-made value, not float rounding.
QUATERNION_NORM_TOLERANCE = 1e-2


class FrameMismatchError(ValueError):
    """A message is not in the expected fixed frame (an empty frame_id included)."""

    def __init__(self, given: str, expected: str, what: str = 'message'):
        self.given = given
        self.expected = expected
        self.what = what
        if given:
            text = f'{what} is in frame {given!r}, expected the fixed frame {expected!r}'
        else:
            text = f'{what} has an empty frame_id, expected the fixed frame {expected!r}'
        super().__init__(text)


@dataclass(frozen=True)
class StampedPose:
    """A planar pose: ``position`` (3,) in metres, ``yaw`` in radians about +z."""

    stamp_ns: int
    frame_id: str
    position: np.ndarray  # (3,) metres
    yaw: float  # rad, about +z

    def __post_init__(self) -> None:
        if isinstance(self.stamp_ns, (bool, np.bool_)) or int(self.stamp_ns) != self.stamp_ns:
            raise ValueError(f'stamp_ns must be an integer, got {self.stamp_ns!r}')
        position = np.array(self.position, dtype=np.float64)
        if position.shape != (3,):
            raise ValueError(f'position must have shape (3,), got {position.shape}')
        if not np.isfinite(position).all():
            raise ValueError(f'position must be finite, got {position.tolist()}')
        yaw = float(self.yaw)
        if not math.isfinite(yaw):
            raise ValueError(f'yaw must be finite, got {yaw}')
        position.setflags(write=False)  # frozen means frozen
        object.__setattr__(self, 'stamp_ns', int(self.stamp_ns))
        object.__setattr__(self, 'frame_id', str(self.frame_id))
        object.__setattr__(self, 'position', position)
        object.__setattr__(self, 'yaw', yaw)

    # The generated __eq__/__hash__ would compare the array element-wise.
    def __eq__(self, other: object) -> bool:
        if not isinstance(other, StampedPose):
            return NotImplemented
        return (self.stamp_ns == other.stamp_ns and self.frame_id == other.frame_id
                and bool(np.array_equal(self.position, other.position)) and self.yaw == other.yaw)

    def __hash__(self) -> int:
        return hash((self.stamp_ns, self.frame_id, self.position.tobytes(), self.yaw))


def quaternion_to_yaw(x: float, y: float, z: float, w: float) -> float:
    """Heading of the rotated x axis, in [-pi, pi]; the quaternion is normalised first.

    Raises ``ValueError`` for non-finite components and for quaternions whose
    norm is below :data:`MIN_QUATERNION_NORM` (an all-zero default
    orientation, for instance, is not a rotation).
    """
    q = np.array([x, y, z, w], dtype=np.float64)
    if not np.isfinite(q).all():
        raise ValueError(f'quaternion (x, y, z, w) = {q.tolist()} is not finite')
    norm = float(np.linalg.norm(q))
    if norm < MIN_QUATERNION_NORM:
        raise ValueError(f'quaternion (x, y, z, w) = {q.tolist()} has norm {norm:.3g}: '
                         'not a rotation')
    x, y, z, w = q / norm
    # Rotated x axis: (1 - 2(y^2 + z^2), 2(xy + wz), 2(xz - wy)); its heading.
    return math.atan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z))


def yaw_to_quaternion(yaw: float) -> Tuple[float, float, float, float]:
    """``(x, y, z, w)`` of the rotation by ``yaw`` radians about +z."""
    yaw = float(yaw)
    if not math.isfinite(yaw):
        raise ValueError(f'yaw must be finite, got {yaw}')
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


def _check_fixed_frame(fixed_frame: str) -> None:
    if not isinstance(fixed_frame, str) or not fixed_frame:
        raise ValueError(f'fixed_frame must be a non-empty frame name, got {fixed_frame!r}')


def check_frame(frame_id: str, fixed_frame: str, what: str = 'message') -> None:
    """Raise :class:`FrameMismatchError` unless ``frame_id == fixed_frame``."""
    _check_fixed_frame(fixed_frame)
    if str(frame_id) != fixed_frame:
        raise FrameMismatchError(str(frame_id), fixed_frame, what)


def _pose_from_fields(pose: Any, what: str) -> Tuple[np.ndarray, float]:
    """Position (3,) and yaw of a geometry_msgs/Pose-like object.

    Refuses non-finite values, a position beyond
    :data:`hmp_ros.limits.MAX_BASE_POSITION` on any axis and an orientation
    that is not a unit quaternion (see :data:`QUATERNION_NORM_TOLERANCE`).
    """
    p, o = pose.position, pose.orientation
    position = np.array([float(p.x), float(p.y), float(p.z)], dtype=np.float64)
    if not np.isfinite(position).all():
        raise ValueError(f'{what}: position {position.tolist()} is not finite')
    if np.abs(position).max() > MAX_BASE_POSITION:
        raise ValueError(f'{what}: position {position.tolist()} is beyond the physical limit '
                         f'of {MAX_BASE_POSITION:g} m from the origin on an axis '
                         '(hmp_ros.limits.MAX_BASE_POSITION)')
    q = [float(o.x), float(o.y), float(o.z), float(o.w)]
    if not all(math.isfinite(v) for v in q):
        raise ValueError(f'{what}: orientation: quaternion (x, y, z, w) = {q} is not finite')
    norm2 = sum(v * v for v in q)   # Python floats: a huge one overflows to inf, quietly
    if abs(norm2 - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise ValueError(f'{what}: orientation: quaternion (x, y, z, w) = {q} has norm '
                         f'{math.sqrt(norm2):.3g}: not a unit quaternion '
                         f'(|norm^2 - 1| <= {QUATERNION_NORM_TOLERANCE:g})')
    return position, quaternion_to_yaw(*q)


def odometry_to_pose(msg: Any, fixed_frame: str) -> StampedPose:
    """The pose of a ``nav_msgs/Odometry`` (``pose.pose``) in ``fixed_frame``.

    Raises :class:`FrameMismatchError` when ``header.frame_id`` is not
    ``fixed_frame`` and ``ValueError`` for a zero stamp, a non-finite or absurd
    position or an orientation that is not a unit quaternion. Twist and
    covariances are not read.
    """
    check_frame(msg.header.frame_id, fixed_frame, 'Odometry')
    stamp_ns = stamp_to_ns(msg.header.stamp)
    if stamp_ns == 0:
        raise ValueError('Odometry has a zero stamp: odometry must be stamped with its time')
    position, yaw = _pose_from_fields(msg.pose.pose, 'Odometry')
    return StampedPose(stamp_ns, fixed_frame, position, yaw)


def pose_stamped_to_pose(msg: Any, fixed_frame: str) -> StampedPose:
    """The pose of a ``geometry_msgs/PoseStamped`` in ``fixed_frame``.

    Like :func:`odometry_to_pose`, except that a zero stamp is accepted (goal
    poses from tools are often unstamped); it is returned as 0.
    """
    check_frame(msg.header.frame_id, fixed_frame, 'PoseStamped')
    stamp_ns = stamp_to_ns(msg.header.stamp)
    position, yaw = _pose_from_fields(msg.pose, 'PoseStamped')
    return StampedPose(stamp_ns, fixed_frame, position, yaw)


def _pose_fields(pose: StampedPose) -> Dict[str, Any]:
    x, y, z = (float(v) for v in pose.position)
    qx, qy, qz, qw = yaw_to_quaternion(pose.yaw)
    return {'position': {'x': x, 'y': y, 'z': z},
            'orientation': {'x': qx, 'y': qy, 'z': qz, 'w': qw}}


def _header_fields(pose: StampedPose) -> Dict[str, Any]:
    if not pose.frame_id:
        raise ValueError('pose has an empty frame_id: a message needs its frame')
    return {'stamp': ns_to_stamp_fields(pose.stamp_ns), 'frame_id': pose.frame_id}


def pose_to_pose_stamped(msg_cls: type, pose: StampedPose) -> Any:
    """A ``msg_cls`` (geometry_msgs/PoseStamped) holding ``pose``."""
    return make_message(msg_cls, {'header': _header_fields(pose), 'pose': _pose_fields(pose)})


def pose_to_odometry(
    msg_cls: type,
    pose: StampedPose,
    child_frame_id: str = 'base_footprint',
    linear_velocity: Sequence[float] = (0.0, 0.0, 0.0),
    angular_z: float = 0.0,
) -> Any:
    """A ``msg_cls`` (nav_msgs/Odometry) at ``pose``, moving with the given twist.

    As in nav_msgs/Odometry, the twist is in ``child_frame_id`` (the robot's
    own frame): ``linear_velocity`` (m/s, x forward) and ``angular_z``
    (rad/s). Covariances are zero (unknown).
    """
    velocity = np.array(linear_velocity, dtype=np.float64)
    if velocity.shape != (3,) or not np.isfinite(velocity).all():
        raise ValueError(f'linear_velocity must be 3 finite values, got {linear_velocity!r}')
    angular_z = float(angular_z)
    if not math.isfinite(angular_z):
        raise ValueError(f'angular_z must be finite, got {angular_z}')
    if not child_frame_id:
        raise ValueError('child_frame_id must not be empty')
    vx, vy, vz = (float(v) for v in velocity)
    return make_message(msg_cls, {
        'header': _header_fields(pose),
        'child_frame_id': str(child_frame_id),
        'pose': {'pose': _pose_fields(pose), 'covariance': np.zeros(36, dtype=np.float64)},
        'twist': {
            'twist': {'linear': {'x': vx, 'y': vy, 'z': vz},
                      'angular': {'x': 0.0, 'y': 0.0, 'z': angular_z}},
            'covariance': np.zeros(36, dtype=np.float64),
        },
    })

"""``trajectory_msgs/JointTrajectory`` <-> arrays of the predicted human state.

A predicted trajectory is the header stamp (the newest observed state the
prediction started from), the offsets of its points from that stamp
(``time_from_start``, int64 nanoseconds) and one state per point. Duck-typed
like the other adapters: :func:`joint_trajectory_to_arrays` reads rclpy and
rosbags messages alike, :func:`arrays_to_joint_trajectory` builds either
from the class it is given.
"""

from __future__ import annotations

from typing import Any, Sequence, Tuple

import numpy as np

from hmp_ros.skeleton import STATE_NAMES
from msg_adapters.construct import make_message
from msg_adapters.joint_state import name_index, quote_names
from msg_adapters.path import sequence_element_class
from msg_adapters.time import NS_PER_S, ns_to_stamp_fields, stamp_to_ns

# builtin_interfaces/msg/Duration: int32 sec, uint32 nanosec.
_SEC_MIN = -(2**31)
_SEC_MAX = 2**31 - 1


def duration_to_ns(duration: Any) -> int:
    """Nanoseconds of a Duration-like object (``sec``, ``nanosec``)."""
    sec, nanosec = int(duration.sec), int(duration.nanosec)
    if not 0 <= nanosec < NS_PER_S:
        raise ValueError(f'duration nanosec must be in [0, 1e9), got {nanosec}')
    return sec * NS_PER_S + nanosec


def ns_to_duration_fields(ns: int) -> dict:
    """``{'sec': .., 'nanosec': ..}`` of a duration in integer nanoseconds."""
    if isinstance(ns, bool) or int(ns) != ns:
        raise ValueError(f'duration must be integer nanoseconds, got {ns!r}')
    sec, nanosec = divmod(int(ns), NS_PER_S)
    if not _SEC_MIN <= sec <= _SEC_MAX:
        raise ValueError(f'duration {ns} ns does not fit builtin_interfaces/Duration')
    return {'sec': sec, 'nanosec': nanosec}


def joint_trajectory_to_arrays(
    msg: Any, names: Sequence[str] = STATE_NAMES
) -> Tuple[int, np.ndarray, np.ndarray]:
    """``(stamp_ns, times_from_start_ns (T,), positions (T, len(names)))``.

    Positions are ordered as ``names`` (the message may list the joints in
    any order). Raises ``ValueError`` for no points, joint names that are
    not ``names`` (duplicates, missing, extra), a point whose positions do
    not match the joint names, non-finite positions, or times from start
    that are negative or not strictly increasing.
    """
    msg_names = [str(n) for n in msg.joint_names]
    points = list(msg.points)
    if not points:
        raise ValueError('empty JointTrajectory: no points')
    columns = None if msg_names == list(names) else \
        name_index(msg_names, names, 'JointTrajectory')
    rows = np.empty((len(points), len(names)), dtype=np.float64)
    times = np.empty(len(points), dtype=np.int64)
    for k, point in enumerate(points):
        values = np.asarray(point.positions, dtype=np.float64)
        if values.shape != (len(msg_names),):
            raise ValueError(f'JointTrajectory point {k} has {values.size} positions for '
                             f'{len(msg_names)} joint names')
        if not np.isfinite(values).all():
            bad = [msg_names[i] for i in np.flatnonzero(~np.isfinite(values))]
            raise ValueError(f'JointTrajectory point {k} has non-finite positions for '
                             f'{quote_names(bad)}')
        rows[k] = values if columns is None else values[columns]
        times[k] = duration_to_ns(point.time_from_start)
    if times[0] < 0:
        raise ValueError(f'JointTrajectory point 0 has a negative time_from_start ({times[0]} ns)')
    back = np.flatnonzero(np.diff(times) <= 0)
    if back.size:
        k = int(back[0]) + 1
        raise ValueError(f'JointTrajectory time_from_start must increase: point {k} '
                         f'({times[k]} ns) follows {times[k - 1]} ns')
    return stamp_to_ns(msg.header.stamp), times, rows


def arrays_to_joint_trajectory(
    msg_cls: type,
    stamp_ns: int,
    times_from_start_ns: Any,
    positions: Any,
    names: Sequence[str] = STATE_NAMES,
    frame_id: str = 'world',
) -> Any:
    """A ``msg_cls`` JointTrajectory: one point per row of ``positions`` (T, len(names))
    at ``times_from_start_ns`` (T,); velocities, accelerations and efforts empty."""
    values = np.asarray(positions, dtype=np.float64)
    times = np.asarray(times_from_start_ns)
    if values.ndim != 2 or values.shape[1] != len(names) or values.shape[0] == 0:
        raise ValueError(f'positions must have shape (T >= 1, {len(names)}), got {values.shape}')
    if times.shape != (values.shape[0],) or times.dtype.kind not in 'iu':
        raise ValueError(f'times_from_start_ns must be {values.shape[0]} integers, '
                         f'got {times.dtype} {times.shape}')
    if not np.isfinite(values).all():
        raise ValueError('positions must be finite')
    point_cls = sequence_element_class(msg_cls, 'points')
    empty = np.zeros(0, dtype=np.float64)
    points = [make_message(point_cls, {
        'positions': row.copy(), 'velocities': empty.copy(), 'accelerations': empty.copy(),
        'effort': empty.copy(), 'time_from_start': ns_to_duration_fields(int(t))})
        for row, t in zip(values, times.tolist())]
    return make_message(msg_cls, {
        'header': {'stamp': ns_to_stamp_fields(stamp_ns), 'frame_id': frame_id},
        'joint_names': [str(n) for n in names],
        'points': points,
    })

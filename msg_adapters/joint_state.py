"""``sensor_msgs/msg/JointState`` <-> the 66-D human state vector."""

from __future__ import annotations

from typing import Any, Sequence, Tuple

import numpy as np

from hmp_ros.limits import STATE_BOUNDS, out_of_bounds, value_bounds
from hmp_ros.skeleton import STATE_NAMES
from msg_adapters.construct import make_message
from msg_adapters.time import ns_to_stamp_fields, stamp_to_ns

_MAX_LISTED = 8  # names quoted in an error before eliding the rest


def _quote(names: Sequence[str]) -> str:
    shown = ', '.join(repr(n) for n in names[:_MAX_LISTED])
    rest = len(names) - _MAX_LISTED
    return shown + (f' and {rest} more' if rest > 0 else '')


def quote_names(names: Sequence[str]) -> str:
    """The first names quoted, the rest counted (for error messages)."""
    return _quote(names)


def name_index(msg_names: Sequence[str], wanted: Sequence[str], what: str) -> np.ndarray:
    """Index into ``msg_names`` of each of the ``wanted`` names (any order).

    Raises ``ValueError`` naming ``what`` (the message type) for duplicate,
    missing or unexpected names.
    """
    msg_names = list(msg_names)
    if len(set(msg_names)) != len(msg_names):
        dups = sorted({n for n in msg_names if msg_names.count(n) > 1})
        raise ValueError(f'{what} has duplicate names: {_quote(dups)}')
    have, known = set(msg_names), set(wanted)
    missing = [n for n in wanted if n not in have]
    extra = [n for n in msg_names if n not in known]
    if missing or extra:
        parts = []
        if missing:
            parts.append(f'missing {len(missing)}: {_quote(missing)}')
        if extra:
            parts.append(f'unexpected {len(extra)}: {_quote(extra)}')
        raise ValueError(f'{what} names do not match the expected joints: ' + '; '.join(parts))
    index = {n: i for i, n in enumerate(msg_names)}
    return np.array([index[n] for n in wanted], dtype=np.int64)


def joint_state_to_array(
    msg: Any, names: Sequence[str] = STATE_NAMES
) -> Tuple[int, np.ndarray]:
    """``(stamp_ns, positions)`` of a JointState, positions ordered as ``names``.

    The message may list the joints in any order. Raises ``ValueError`` when
    it is empty, has duplicate, missing or extra names, a different number of
    positions than names, non-finite positions, or positions beyond the
    physical limits of :mod:`hmp_ros.limits` (``value_bounds``: 1e3 m for the
    base translation, 2 pi for a human joint angle, 1e3 for any other joint).
    """
    msg_names = [str(n) for n in msg.name]
    positions = np.asarray(msg.position, dtype=np.float64)
    if not msg_names and positions.size == 0:
        raise ValueError('empty JointState: no names and no positions')
    if positions.ndim != 1 or positions.size != len(msg_names):
        raise ValueError(
            f'JointState has {len(msg_names)} names but {positions.size} positions'
        )
    wanted = list(names)
    if msg_names != wanted:
        positions = positions[name_index(msg_names, wanted, 'JointState')]

    bad = ~np.isfinite(positions)
    if bad.any():
        bad_names = [wanted[i] for i in np.flatnonzero(bad)]
        raise ValueError(f'JointState has non-finite positions for {_quote(bad_names)}')
    bounds = STATE_BOUNDS if wanted == list(STATE_NAMES) else value_bounds(wanted)
    beyond = out_of_bounds(positions, bounds)
    if beyond.size:
        shown = ', '.join(f'{wanted[i]} = {positions[i]:.3g} (|x| <= {bounds[i]:.3g})'
                          for i in beyond[:_MAX_LISTED])
        rest = beyond.size - _MAX_LISTED
        raise ValueError(
            f'JointState has positions beyond the physical limits of hmp_ros.limits for '
            f'{beyond.size} joints: {shown}' + (f' and {rest} more' if rest > 0 else ''))
    return stamp_to_ns(msg.header.stamp), positions


def array_to_joint_state(
    msg_cls: type,
    stamp_ns: int,
    positions: Any,
    names: Sequence[str] = STATE_NAMES,
    frame_id: str = 'world',
) -> Any:
    """A ``msg_cls`` JointState with ``positions`` under ``names``.

    ``msg_cls`` may be rclpy's ``sensor_msgs.msg.JointState`` or a rosbags
    typestore class (``typestore.types['sensor_msgs/msg/JointState']``);
    velocity and effort are left empty.
    """
    values = np.asarray(positions, dtype=np.float64)
    if values.shape != (len(names),):
        raise ValueError(f'expected {len(names)} positions, got shape {values.shape}')
    if not np.isfinite(values).all():
        raise ValueError('positions must be finite')
    empty = np.zeros(0, dtype=np.float64)
    return make_message(
        msg_cls,
        {
            'header': {'stamp': ns_to_stamp_fields(stamp_ns), 'frame_id': frame_id},
            'name': [str(n) for n in names],
            'position': values.copy(),
            'velocity': empty,
            'effort': empty.copy(),
        },
    )

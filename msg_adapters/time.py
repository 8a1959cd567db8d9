"""``builtin_interfaces/msg/Time`` <-> integer nanoseconds."""

from __future__ import annotations

from typing import Any, Dict

NS_PER_S = 1_000_000_000
# builtin_interfaces/msg/Time: int32 sec, uint32 nanosec.
_SEC_MIN = -(2**31)
_SEC_MAX = 2**31 - 1


def stamp_to_ns(stamp: Any) -> int:
    """Nanoseconds of a Time-like object (anything with ``sec``, ``nanosec``)."""
    sec = int(stamp.sec)
    nanosec = int(stamp.nanosec)
    if not 0 <= nanosec < NS_PER_S:
        raise ValueError(f'stamp nanosec must be in [0, 1e9), got {nanosec}')
    return sec * NS_PER_S + nanosec


def ns_to_stamp_fields(stamp_ns: int) -> Dict[str, int]:
    """``{'sec': .., 'nanosec': ..}`` for ``stamp_ns`` (floor division, so
    negative times keep ``nanosec`` in range as ROS requires)."""
    if isinstance(stamp_ns, bool) or int(stamp_ns) != stamp_ns:
        raise ValueError(f'stamp must be an integer number of nanoseconds, got {stamp_ns!r}')
    sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
    if not _SEC_MIN <= sec <= _SEC_MAX:
        raise ValueError(f'stamp {stamp_ns} ns does not fit builtin_interfaces/Time (int32 sec)')
    return {'sec': sec, 'nanosec': nanosec}

"""Physical limits of an observed human state, and the checks against them.

A perception stack in trouble sends values that are finite but absurd
(1e30 rad, a person 1e6 m away, a pelvis that moves 100 m in one frame).
Such a state would pass a non-finite check and then drive the network,
the optimiser and everything published from them. These limits are far
outside anything a person does, so that real motion never meets them, and
tight enough that a corrupt value does not get through.

Measured on the 1998 clips of ``shared/data/bandai-namco-2`` (retargeted at
30 Hz, every style and content): joint values within [-pi, pi], the base
within 5.5 m of the capture origin, base speed up to 2.3 m/s and the
fastest joint (or base) rotation 19 rad/s.

Per value (checked by :func:`msg_adapters.joint_state.joint_state_to_array`):

``MAX_BASE_POSITION`` = 1e3 m
    Largest absolute base translation (each of x, y, z) in the fixed frame:
    a building or a campus, not a planet. A map whose origin is further away
    needs a local fixed frame.
``MAX_JOINT_ANGLE`` = 2 pi rad
    Largest absolute URDF joint value of a rotation (every ``...RotX/Y/Z``,
    the base rotation included). Euler angles are only defined modulo 2 pi:
    the project's converters give principal values in [-pi, pi], other
    conventions use [0, 2 pi); both fit. A value beyond a full turn is an
    unwrapped or corrupt angle.
``MAX_JOINT_VALUE`` = 1e3
    Any other joint (robot joints read with the same adapter): 1 km for a
    prismatic joint, about 160 turns for a continuous one.

Between two frames (checked by :class:`hmp_ros.online.OnlinePredictor` when a
frame joins a person's history):

``MAX_BASE_SPEED`` = 10 m/s
    Faster than any sprinter (the record peak is about 12.4 m/s, over a few
    metres of a 100 m race; walking people in the data reach 2.3 m/s).
``MAX_JOINT_SPEED`` = 50 rad/s
    Rotation speed of any joint relative to its parent (the base relative to
    the world), measured as the angle of the relative rotation, so that it
    does not depend on the Euler convention or on angle wrapping (pi to
    -pi is no motion). 2.5 times the fastest joint in the data; a figure
    skater's spin is about 40 rad/s. Elite throwing (shoulder internal
    rotation, about 100 rad/s for some 50 ms) exceeds it: a node for such
    motion must raise it.
``BASE_NOISE`` = 0.1 m and ``ANGLE_NOISE`` = 0.2 rad
    Tracker noise allowed on top of the speed limits: at 1 kHz a frame may
    jitter a few centimetres, which over one millisecond would be a speed
    far beyond the limits.
"""

from __future__ import annotations

import math
from typing import Optional, Sequence, Tuple

import numpy as np

from .skeleton import NUM_ROTATIONS, STATE_DIM, STATE_NAMES

MAX_BASE_POSITION = 1e3      # m
MAX_JOINT_ANGLE = 2 * math.pi  # rad
MAX_JOINT_VALUE = 1e3        # m or rad (joints other than the human state's)
MAX_BASE_SPEED = 10.0        # m/s
MAX_JOINT_SPEED = 50.0       # rad/s
BASE_NOISE = 0.1             # m
ANGLE_NOISE = 0.2            # rad

_BASE_NAMES = frozenset(STATE_NAMES[:3])
_ROTATION_NAMES = frozenset(STATE_NAMES[3:])
# One name per rotation of the state: 'base', 'pelvis', ... (the slot's joint).
ROTATION_JOINTS = tuple(STATE_NAMES[3 + 3 * r][:-len('RotX')] for r in range(NUM_ROTATIONS))


def value_bounds(names: Sequence[str]) -> np.ndarray:
    """The largest absolute value of each named joint: the base translation
    ``MAX_BASE_POSITION``, human rotations ``MAX_JOINT_ANGLE``, any other
    name ``MAX_JOINT_VALUE``."""
    return np.array([MAX_BASE_POSITION if n in _BASE_NAMES
                     else MAX_JOINT_ANGLE if n in _ROTATION_NAMES
                     else MAX_JOINT_VALUE for n in names], dtype=np.float64)


STATE_BOUNDS = value_bounds(STATE_NAMES)


def out_of_bounds(values: np.ndarray, bounds: np.ndarray = STATE_BOUNDS) -> np.ndarray:
    """Indices of the ``values`` whose magnitude exceeds ``bounds`` (NaN included)."""
    values = np.asarray(values, dtype=np.float64)
    # `not <=` so that NaN counts as out of bounds too.
    return np.flatnonzero(~(np.abs(values) <= bounds))


def _quaternions(states: np.ndarray) -> np.ndarray:
    """(..., 66) URDF states -> (..., 21, 4) unit quaternions (w, x, y, z) of
    the rotations, each RotX -> RotY -> RotZ (intrinsic XYZ)."""
    half = 0.5 * states[..., 3:].reshape(states.shape[:-1] + (NUM_ROTATIONS, 3))
    c, s = np.cos(half), np.sin(half)
    ca, cb, cc = c[..., 0], c[..., 1], c[..., 2]
    sa, sb, sc = s[..., 0], s[..., 1], s[..., 2]
    # qx(a) * qy(b) * qz(c), written out (numpy, no torch: runs for every frame).
    return np.stack([ca * cb * cc - sa * sb * sc, sa * cb * cc + ca * sb * sc,
                     ca * sb * cc - sa * cb * sc, ca * cb * sc + sa * sb * cc], axis=-1)


def rotation_steps(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(21,) angle in radians (0..pi) of each rotation of state ``b`` relative
    to the same rotation of state ``a`` (66-D URDF states)."""
    q = _quaternions(np.stack((np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64))))
    # q and -q are the same rotation: the shorter arc.
    dot = np.abs((q[0] * q[1]).sum(axis=-1))
    return 2.0 * np.arccos(np.minimum(dot, 1.0))


def _base_too_far(dt: float, a: np.ndarray, b: np.ndarray, max_base_speed: float) -> bool:
    step = np.subtract(b[:3], a[:3])
    return float(step @ step) > (max_base_speed * dt + BASE_NOISE) ** 2


def _turned_too_far(dt: float, a: np.ndarray, b: np.ndarray, max_joint_speed: float
                    ) -> Tuple[np.ndarray, np.ndarray]:
    """(21,) the rotation steps, and which exceed the limit."""
    turned = rotation_steps(a, b)
    return turned, turned > max_joint_speed * dt + ANGLE_NOISE


def within_speed_limits(dt_ns: int, a: np.ndarray, b: np.ndarray,
                        max_base_speed: float = MAX_BASE_SPEED,
                        max_joint_speed: float = MAX_JOINT_SPEED) -> bool:
    """True if state ``b`` can follow state ``a`` after ``dt_ns`` (> 0): the base
    moved at most ``max_base_speed * dt + BASE_NOISE`` and every rotation
    turned at most ``max_joint_speed * dt + ANGLE_NOISE``."""
    dt = dt_ns * 1e-9
    # The base first: cheap, and it settles most absurd states.
    if _base_too_far(dt, a, b, max_base_speed):
        return False
    return not _turned_too_far(dt, a, b, max_joint_speed)[1].any()


def implausible_motion(dt_ns: int, a: np.ndarray, b: np.ndarray,
                       max_base_speed: float = MAX_BASE_SPEED,
                       max_joint_speed: float = MAX_JOINT_SPEED) -> Optional[str]:
    """Why going from state ``a`` to state ``b`` in ``dt_ns`` (> 0) is beyond the
    speed limits (plus the noise allowances), or None if it is not: the
    reason for :func:`within_speed_limits` being False."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape != (STATE_DIM,) or b.shape != (STATE_DIM,):
        raise ValueError(f'states must have {STATE_DIM} values')
    if dt_ns <= 0:
        raise ValueError(f'dt_ns must be positive, got {dt_ns}')
    dt = dt_ns * 1e-9
    problems = []
    if _base_too_far(dt, a, b, max_base_speed):
        moved = float(np.linalg.norm(b[:3] - a[:3]))
        problems.append(f'the base moved {moved:.3g} m in {dt * 1e3:.4g} ms '
                        f'(limit {max_base_speed:g} m/s + {BASE_NOISE:g} m)')
    turned, too_far = _turned_too_far(dt, a, b, max_joint_speed)
    fast = np.flatnonzero(too_far)
    if fast.size:
        shown = ', '.join(f'{ROTATION_JOINTS[i]} {turned[i]:.3g} rad' for i in fast[:4])
        more = f' and {fast.size - 4} more' if fast.size > 4 else ''
        problems.append(f'joints turned {shown}{more} in {dt * 1e3:.4g} ms '
                        f'(limit {max_joint_speed:g} rad/s + {ANGLE_NOISE:g} rad)')
    return '; '.join(problems) if problems else None

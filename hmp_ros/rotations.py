"""Rotation conversions: exp-map <-> quaternion <-> matrix <-> Euler XYZ.

All functions take and return torch tensors with arbitrary leading batch
dimensions and are differentiable where the underlying map is smooth.
Quaternions are ``(w, x, y, z)``. Euler angles are the URDF joint chain
RotX -> RotY -> RotZ: ``R = Rx(a) @ Ry(b) @ Rz(c)``.

``numpy`` arrays are accepted too; the result then is a numpy array of the
same dtype (computed in float64). The conversions the online cycle makes on
every history and prediction (Euler <-> exp-map, canonical exp-maps, unwrapping)
have numpy twins of the same formulas: through torch, a few thousand rotations
cost milliseconds of per-op dispatch (8 people's histories: about 9 ms a cycle).
"""

from __future__ import annotations

import functools
import math

import numpy as np
import torch

_EPS = 1e-8


def _accept_numpy(fn):
    """Let ``fn`` (written for tensors) take and return numpy arrays."""

    @functools.wraps(fn)
    def wrapper(x, *args, **kwargs):
        if isinstance(x, np.ndarray):
            out = fn(torch.from_numpy(np.asarray(x, dtype=np.float64)), *args, **kwargs)
            return out.numpy().astype(x.dtype if x.dtype.kind == 'f' else np.float64)
        return fn(x, *args, **kwargs)

    return wrapper


def _numpy_twin(np_fn):
    """Let ``fn`` (written for tensors) hand numpy arrays to ``np_fn`` (float64 in,
    the same formulas) and return them in the input's float dtype."""

    def decorate(fn):
        @functools.wraps(fn)
        def wrapper(x, *args, **kwargs):
            if isinstance(x, np.ndarray):
                out = np_fn(np.asarray(x, dtype=np.float64), *args, **kwargs)
                return out.astype(x.dtype if x.dtype.kind == 'f' else np.float64, copy=False)
            return fn(x, *args, **kwargs)

        return wrapper

    return decorate


def _np_expmap_to_quat(expmap: np.ndarray) -> np.ndarray:
    angle = np.sqrt(np.einsum('...i,...i->...', expmap, expmap))
    small = angle < 1e-4
    safe = np.where(small, 1.0, angle)
    sinc_half = np.where(small, 0.5 - angle ** 2 / 48.0, np.sin(safe / 2) / safe)
    out = np.empty(expmap.shape[:-1] + (4,))
    out[..., 0] = np.cos(angle / 2)
    out[..., 1:] = expmap * sinc_half[..., None]
    return out


def _np_quat_to_expmap(quat: np.ndarray) -> np.ndarray:
    quat = quat / np.maximum(np.sqrt(np.einsum('...i,...i->...', quat, quat)), _EPS)[..., None]
    quat = np.where(quat[..., :1] < 0, -quat, quat)
    w, xyz = quat[..., 0], quat[..., 1:]
    sin_half = np.sqrt(np.einsum('...i,...i->...', xyz, xyz))
    small = sin_half < 1e-8
    scale = np.where(small, 2.0 / np.maximum(w, _EPS),
                     2 * np.arctan2(sin_half, w) / np.where(small, 1.0, sin_half))
    return xyz * scale[..., None]


def _np_euler_xyz_to_quat(angles: np.ndarray) -> np.ndarray:
    # q = q_x(a) q_y(b) q_z(c), the quaternion of Rx(a) Ry(b) Rz(c), from half angles.
    half = 0.5 * angles
    c, s = np.cos(half), np.sin(half)
    ca, cb, cc = c[..., 0], c[..., 1], c[..., 2]
    sa, sb, sc = s[..., 0], s[..., 1], s[..., 2]
    return np.stack((ca * cb * cc - sa * sb * sc, sa * cb * cc + ca * sb * sc,
                     ca * sb * cc - sa * cb * sc, sa * sb * cc + ca * cb * sc), axis=-1)


def _np_euler_xyz_to_expmap(angles: np.ndarray) -> np.ndarray:
    return _np_quat_to_expmap(_np_euler_xyz_to_quat(angles))


def _np_expmap_to_euler_xyz(expmap: np.ndarray) -> np.ndarray:
    # matrix_to_euler_xyz's formulas on the entries of the quaternion's matrix.
    w, x, y, z = np.moveaxis(_np_expmap_to_quat(expmap), -1, 0)
    r00, r01 = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z)
    r02 = np.clip(2 * (x * z + w * y), -1.0, 1.0)
    r11, r12 = 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    r21, r22 = 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    locked = np.sqrt(r00 ** 2 + r01 ** 2) < 1e-6
    a = np.where(locked, np.arctan2(r21, r11), np.arctan2(-r12, r22))
    c = np.where(locked, 0.0, np.arctan2(-r01, r00))
    return np.stack((a, np.arcsin(r02), c), axis=-1)


def _axis_rotation(angle: torch.Tensor, axis: int) -> torch.Tensor:
    c, s = torch.cos(angle), torch.sin(angle)
    one, zero = torch.ones_like(angle), torch.zeros_like(angle)
    if axis == 0:
        rows = (one, zero, zero, zero, c, -s, zero, s, c)
    elif axis == 1:
        rows = (c, zero, s, zero, one, zero, -s, zero, c)
    else:
        rows = (c, -s, zero, s, c, zero, zero, zero, one)
    return torch.stack(rows, dim=-1).reshape(angle.shape + (3, 3))


@_accept_numpy
def euler_xyz_to_matrix(angles: torch.Tensor) -> torch.Tensor:
    """(..., 3) intrinsic XYZ angles -> (..., 3, 3) rotation matrices."""
    return (_axis_rotation(angles[..., 0], 0)
            @ _axis_rotation(angles[..., 1], 1)
            @ _axis_rotation(angles[..., 2], 2))


@_accept_numpy
def matrix_to_euler_xyz(matrix: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) -> (..., 3) intrinsic XYZ angles, b in [-pi/2, pi/2].

    At gimbal lock (|b| = pi/2) only a +/- c is defined; c is set to 0 there.
    """
    r02 = matrix[..., 0, 2].clamp(-1.0, 1.0)
    b = torch.asin(r02)
    cos_b = torch.sqrt(matrix[..., 0, 0] ** 2 + matrix[..., 0, 1] ** 2)
    locked = cos_b < 1e-6
    a = torch.where(locked,
                    torch.atan2(matrix[..., 2, 1], matrix[..., 1, 1]),
                    torch.atan2(-matrix[..., 1, 2], matrix[..., 2, 2]))
    c = torch.where(locked, torch.zeros_like(b),
                    torch.atan2(-matrix[..., 0, 1], matrix[..., 0, 0]))
    return torch.stack((a, b, c), dim=-1)


def _sinc_half(angle: torch.Tensor) -> torch.Tensor:
    """sin(angle / 2) / angle, smooth through 0."""
    small = angle < 1e-4
    safe = torch.where(small, torch.ones_like(angle), angle)
    return torch.where(small, 0.5 - angle ** 2 / 48.0, torch.sin(safe / 2) / safe)


def _norm(v: torch.Tensor) -> torch.Tensor:
    # The gradient of a plain norm at 0 is NaN; this one is 0 there.
    sq = (v * v).sum(-1)
    return torch.sqrt(torch.where(sq > 0, sq, torch.ones_like(sq))) * (sq > 0)


@_numpy_twin(_np_expmap_to_quat)
def expmap_to_quat(expmap: torch.Tensor) -> torch.Tensor:
    """(..., 3) axis * angle -> (..., 4) unit quaternion (w, x, y, z)."""
    angle = _norm(expmap)
    w = torch.cos(angle / 2)
    xyz = expmap * _sinc_half(angle)[..., None]
    return torch.cat((w[..., None], xyz), dim=-1)


@_numpy_twin(_np_quat_to_expmap)
def quat_to_expmap(quat: torch.Tensor) -> torch.Tensor:
    """(..., 4) quaternion -> (..., 3) exp-map with angle in [0, pi]."""
    quat = quat / quat.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    quat = torch.where(quat[..., :1] < 0, -quat, quat)
    xyz = quat[..., 1:]
    sin_half = _norm(xyz)
    angle = 2 * torch.atan2(sin_half, quat[..., 0])
    small = sin_half < 1e-8
    scale = torch.where(small, 2.0 / quat[..., 0].clamp_min(_EPS),
                        angle / torch.where(small, torch.ones_like(sin_half), sin_half))
    return xyz * scale[..., None]


@_accept_numpy
def quat_to_matrix(quat: torch.Tensor) -> torch.Tensor:
    quat = quat / quat.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    w, x, y, z = quat.unbind(-1)
    rows = (
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    )
    return torch.stack(rows, dim=-1).reshape(quat.shape[:-1] + (3, 3))


@_accept_numpy
def matrix_to_quat(matrix: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) -> (..., 4) quaternion with w >= 0 (largest-pivot method)."""
    m = matrix
    trace = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    # Four candidate solutions; each is accurate where its pivot is large.
    candidates = torch.stack((
        torch.stack((1 + trace, m[..., 2, 1] - m[..., 1, 2],
                     m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]), -1),
        torch.stack((m[..., 2, 1] - m[..., 1, 2], 1 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2],
                     m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0]), -1),
        torch.stack((m[..., 0, 2] - m[..., 2, 0], m[..., 0, 1] + m[..., 1, 0],
                     1 - m[..., 0, 0] + m[..., 1, 1] - m[..., 2, 2], m[..., 1, 2] + m[..., 2, 1]), -1),
        torch.stack((m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0],
                     m[..., 1, 2] + m[..., 2, 1], 1 - m[..., 0, 0] - m[..., 1, 1] + m[..., 2, 2]), -1),
    ), dim=-2)
    pivots = torch.stack((trace, m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]), -1)
    best = pivots.argmax(-1)
    quat = torch.gather(candidates, -2, best[..., None, None].expand(best.shape + (1, 4)))[..., 0, :]
    quat = quat / quat.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    return torch.where(quat[..., :1] < 0, -quat, quat)


@_accept_numpy
def expmap_to_matrix(expmap: torch.Tensor) -> torch.Tensor:
    """Rodrigues' formula, smooth through the zero rotation."""
    angle = _norm(expmap)
    small = angle < 1e-4
    safe = torch.where(small, torch.ones_like(angle), angle)
    a = torch.where(small, 1 - angle ** 2 / 6, torch.sin(safe) / safe)
    b = torch.where(small, 0.5 - angle ** 2 / 24, (1 - torch.cos(safe)) / safe ** 2)
    x, y, z = expmap.unbind(-1)
    zero = torch.zeros_like(x)
    k = torch.stack((zero, -z, y, z, zero, -x, -y, x, zero), -1).reshape(expmap.shape + (3,))
    eye = torch.eye(3, dtype=expmap.dtype, device=expmap.device).expand(k.shape)
    return eye + a[..., None, None] * k + b[..., None, None] * (k @ k)


@_accept_numpy
def matrix_to_expmap(matrix: torch.Tensor) -> torch.Tensor:
    return quat_to_expmap(matrix_to_quat(matrix))


@_numpy_twin(_np_euler_xyz_to_expmap)
def euler_xyz_to_expmap(angles: torch.Tensor) -> torch.Tensor:
    return matrix_to_expmap(euler_xyz_to_matrix(angles))


@_numpy_twin(_np_expmap_to_euler_xyz)
def expmap_to_euler_xyz(expmap: torch.Tensor) -> torch.Tensor:
    return matrix_to_euler_xyz(expmap_to_matrix(expmap))


def quat_distance(q1: torch.Tensor, q2: torch.Tensor) -> torch.Tensor:
    """min(|q1 - q2|, |q1 + q2|): the paper's sign-invariant quaternion loss."""
    return torch.minimum(_norm(q1 - q2), _norm(q1 + q2))


def unwrap_expmap(expmaps: np.ndarray, axis: int = 0) -> np.ndarray:
    """Make a sequence of exp-maps continuous along ``axis``.

    An exp-map ``r`` with angle ``t`` and the one with angle ``t - 2 pi`` along
    the same axis are the same rotation; near ``t = pi`` the canonical choice
    jumps. Finite-difference velocities need the continuous one, so each step
    takes whichever of ``r + 2 pi k r/|r|`` lies closest to its predecessor.
    """
    seq = np.moveaxis(np.array(expmaps, dtype=np.float64, copy=True), axis, 0)
    if seq.shape[0] < 2:
        return np.moveaxis(seq, 0, axis)
    # Every candidate of a frame lies on its own axis u_t: phi u_t with phi = |r_t| +
    # 2 pi k. Its squared distance to the previous frame's choice phi' u_{t-1} is a
    # parabola in k, lowest at (phi' u_t.u_{t-1} - |r_t|) / 2 pi, so the closest of
    # k = -2..2 is that rounded and clipped (exact ties, measure zero, aside). The
    # loop over frames (each depends on the choice before it) then carries only the
    # signed angle phi; near-zero rotations keep k = 0.
    flat = seq.reshape(seq.shape[0], -1, 3)                               # (L, N, 3)
    angle = np.sqrt(np.einsum('lni,lni->ln', flat, flat))
    unit = flat / np.maximum(angle, 1e-12)[..., None]
    cosines = np.einsum('lni,lni->ln', unit[1:], unit[:-1])             # (L - 1, N)
    free = angle > 1e-12
    phi = angle.copy()
    two_pi = 2 * math.pi
    lowest = (-angle / two_pi)[1:]                                      # (L - 1, N)
    scaled = cosines / two_pi
    for t in range(1, seq.shape[0]):
        k = np.rint(phi[t - 1] * scaled[t - 1] + lowest[t - 1])
        phi[t] = angle[t] + two_pi * np.minimum(np.maximum(k, -2.0), 2.0) * free[t]
    out = np.where(free[..., None], unit * phi[..., None], flat)
    out[0] = flat[0]
    return np.moveaxis(out.reshape(seq.shape), 0, axis)

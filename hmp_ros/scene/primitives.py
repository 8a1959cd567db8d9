"""Obstacle primitives as signed distance fields (torch, differentiable).

Every primitive has a pose (``center`` in metres, ``rotation`` a 3x3 matrix
mapping local to world axes) and ``sdf(points) -> distances`` vectorised over
any leading dimensions: negative inside, zero on the surface, positive
outside, in metres. Sizes follow python-fcl (and ROS markers): a box has
full edge lengths, cylinders and capsules have their axis along local z with
``length`` the length of the straight part.

A :class:`Scene` is the union of several primitives: its SDF is the minimum
over them.
"""

from __future__ import annotations

import math
from typing import Dict, Iterable, List, Optional, Sequence, Tuple

import numpy as np
import torch


def safe_norm(v: torch.Tensor, dim: int = -1) -> torch.Tensor:
    """Euclidean norm whose gradient is 0 (not NaN) where ``v`` is 0."""
    sq = (v * v).sum(dim)
    positive = sq > 0
    return torch.sqrt(torch.where(positive, sq, torch.ones_like(sq))) * positive


def quaternion_to_matrix(quat: Sequence[float]) -> np.ndarray:
    """(w, x, y, z), normalised here -> 3x3 rotation matrix."""
    q = np.asarray(quat, dtype=np.float64).reshape(4)
    n = np.linalg.norm(q)
    if not np.isfinite(n) or n < 1e-12:
        raise ValueError(f'quaternion {list(q)} has no direction')
    w, x, y, z = q / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quaternion(rotation: np.ndarray) -> np.ndarray:
    """3x3 rotation -> (w, x, y, z) with w >= 0."""
    m = np.asarray(rotation, dtype=np.float64)
    trace = np.trace(m)
    if trace > 0:
        s = 2.0 * math.sqrt(1.0 + trace)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1.0 + m[i, i] - m[j, j] - m[k, k], 1e-300))
        q = [0.0] * 4
        q[0] = (m[k, j] - m[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (m[j, i] + m[i, j]) / s
        q[1 + k] = (m[k, i] + m[i, k]) / s
    q = np.asarray(q)
    q /= np.linalg.norm(q)
    return -q if q[0] < 0 else q


def rpy_to_matrix(rpy: Sequence[float]) -> np.ndarray:
    """URDF roll-pitch-yaw (fixed axes X, then Y, then Z) -> 3x3 rotation."""
    r, p, y = (float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _vector(value, size: int, what: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ValueError(f'{what} must be {size} numbers, got {value!r}') from exc
    if arr.size != size:
        raise ValueError(f'{what} must be {size} numbers, got {arr.size}')
    if not np.all(np.isfinite(arr)):
        raise ValueError(f'{what} must be finite, got {list(arr)}')
    return arr


def _positive(value, what: str) -> float:
    if isinstance(value, bool):
        raise ValueError(f'{what} must be a number, got {value!r}')
    try:
        number = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f'{what} must be a number, got {value!r}') from exc
    if not math.isfinite(number) or number <= 0:
        raise ValueError(f'{what} must be positive and finite, got {value!r}')
    return number


class Primitive:
    """Base class: a posed solid with a signed distance field."""

    kind = 'primitive'

    def __init__(self, center: Sequence[float], rotation: Optional[np.ndarray] = None,
                 name: Optional[str] = None):
        self.name = name or self.kind
        self.center = _vector(center, 3, f'{self.name}: center')
        if rotation is None:
            rotation = np.eye(3)
        rotation = np.asarray(rotation, dtype=np.float64)
        if rotation.shape != (3, 3) or not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6) \
                or np.linalg.det(rotation) < 0:
            raise ValueError(f'{self.name}: rotation must be a proper 3x3 rotation matrix')
        self.rotation = rotation
        self._cache: Dict[tuple, Tuple[torch.Tensor, torch.Tensor]] = {}

    def _pose_for(self, points: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        key = (points.dtype, points.device)
        if key not in self._cache:
            self._cache[key] = (torch.as_tensor(self.center, dtype=points.dtype, device=points.device),
                                torch.as_tensor(self.rotation, dtype=points.dtype, device=points.device))
        return self._cache[key]

    def to_local(self, points: torch.Tensor) -> torch.Tensor:
        """World points (..., 3) -> the primitive's frame: R^T (p - c)."""
        if points.shape[-1] != 3:
            raise ValueError(f'points must have 3 coordinates in the last axis, got {tuple(points.shape)}')
        center, rotation = self._pose_for(points)
        return (points - center) @ rotation

    def sdf(self, points: torch.Tensor) -> torch.Tensor:
        """Signed distance (...,) of world points (..., 3), metres."""
        return self._local_sdf(self.to_local(points))

    def _local_sdf(self, local: torch.Tensor) -> torch.Tensor:  # pragma: no cover - abstract
        raise NotImplementedError

    @property
    def quaternion(self) -> np.ndarray:
        """Orientation as (w, x, y, z)."""
        return matrix_to_quaternion(self.rotation)

    def parameters(self) -> Dict[str, object]:
        """Shape parameters (the YAML keys besides name, type and pose)."""
        raise NotImplementedError  # pragma: no cover

    def to_dict(self) -> Dict[str, object]:
        """The YAML form understood by :func:`hmp_ros.scene.loader.primitive_from_dict`."""
        data: Dict[str, object] = {'name': self.name, 'type': self.kind,
                                   'center': [float(v) for v in self.center]}
        data.update(self.parameters())
        if not np.allclose(self.rotation, np.eye(3)):
            data['quaternion'] = [float(v) for v in self.quaternion]
        return data

    def moved(self, center: Sequence[float], rotation: Optional[np.ndarray] = None) -> 'Primitive':
        """The same shape at another pose."""
        params = self.parameters()
        return type(self)(center=center, rotation=rotation, name=self.name, **params)

    def __repr__(self) -> str:
        params = ', '.join(f'{k}={v}' for k, v in self.parameters().items())
        return f'{type(self).__name__}({self.name!r}, center={[round(float(v), 6) for v in self.center]}, {params})'


class Sphere(Primitive):
    kind = 'sphere'

    def __init__(self, center, radius, rotation=None, name=None):
        super().__init__(center, rotation, name)
        self.radius = _positive(radius, f'{self.name}: radius')

    def _local_sdf(self, local):
        return safe_norm(local) - self.radius

    def parameters(self):
        return {'radius': self.radius}


class Box(Primitive):
    """Box of full edge lengths ``size`` (x, y, z) in its own frame."""

    kind = 'box'

    def __init__(self, center, size, rotation=None, name=None):
        super().__init__(center, rotation, name)
        size = _vector(size, 3, f'{self.name}: size')
        for axis, value in zip('xyz', size):
            _positive(value, f'{self.name}: size {axis}')
        self.size = size
        self._half = size / 2

    def _local_sdf(self, local):
        half = torch.as_tensor(self._half, dtype=local.dtype, device=local.device)
        q = local.abs() - half
        outside = safe_norm(q.clamp_min(0))
        inside = q.max(dim=-1).values.clamp_max(0)
        return outside + inside

    def parameters(self):
        return {'size': [float(v) for v in self.size]}


class Cylinder(Primitive):
    """Cylinder of ``radius`` and ``length`` along its local z, centred on ``center``."""

    kind = 'cylinder'

    def __init__(self, center, radius, length, rotation=None, name=None):
        super().__init__(center, rotation, name)
        self.radius = _positive(radius, f'{self.name}: radius')
        self.length = _positive(length, f'{self.name}: length')

    def _local_sdf(self, local):
        radial = safe_norm(local[..., :2]) - self.radius
        axial = local[..., 2].abs() - self.length / 2
        d = torch.stack((radial, axial), dim=-1)
        return safe_norm(d.clamp_min(0)) + d.max(dim=-1).values.clamp_max(0)

    def parameters(self):
        return {'radius': self.radius, 'length': self.length}


class Capsule(Primitive):
    """Capsule: the points within ``radius`` of a segment of ``length`` along local z."""

    kind = 'capsule'

    def __init__(self, center, radius, length, rotation=None, name=None):
        super().__init__(center, rotation, name)
        self.radius = _positive(radius, f'{self.name}: radius')
        self.length = _positive(length, f'{self.name}: length')

    def _local_sdf(self, local):
        half = self.length / 2
        z = local[..., 2].clamp(-half, half)
        closest = torch.stack((torch.zeros_like(z), torch.zeros_like(z), z), dim=-1)
        return safe_norm(local - closest) - self.radius

    def parameters(self):
        return {'radius': self.radius, 'length': self.length}


PRIMITIVE_TYPES = {cls.kind: cls for cls in (Sphere, Box, Cylinder, Capsule)}


class Scene:
    """Union of primitives; ``sdf`` is the minimum over them (+inf when empty)."""

    def __init__(self, primitives: Iterable[Primitive] = (), frame_id: str = 'world'):
        self.primitives: List[Primitive] = list(primitives)
        for p in self.primitives:
            if not isinstance(p, Primitive):
                raise TypeError(f'a Scene holds primitives, not {type(p).__name__}')
        self.frame_id = frame_id

    def __len__(self) -> int:
        return len(self.primitives)

    def __iter__(self):
        return iter(self.primitives)

    def __bool__(self) -> bool:
        return bool(self.primitives)

    def sdf(self, points: torch.Tensor) -> torch.Tensor:
        """Signed distance (...,) to the nearest primitive."""
        if not self.primitives:
            if points.shape[-1] != 3:
                raise ValueError(f'points must have 3 coordinates in the last axis, got {tuple(points.shape)}')
            return torch.full(points.shape[:-1], math.inf, dtype=points.dtype, device=points.device)
        if len(self.primitives) == 1:
            return self.primitives[0].sdf(points)
        return torch.stack([p.sdf(points) for p in self.primitives], dim=-1).amin(dim=-1)

    __call__ = sdf

    def inside(self, points) -> np.ndarray:
        """Boolean mask (...,) of points strictly inside any primitive."""
        pts = torch.as_tensor(np.asarray(points, dtype=np.float64))
        with torch.no_grad():
            return (self.sdf(pts) < 0).numpy()

    def to_dict(self) -> Dict[str, object]:
        return {'frame_id': self.frame_id, 'obstacles': [p.to_dict() for p in self.primitives]}

    def __repr__(self) -> str:
        return f'Scene({self.primitives!r}, frame_id={self.frame_id!r})'

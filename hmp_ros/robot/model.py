"""Robot kinematics from URDF with Pinocchio, bridged to torch autograd.

A robot trajectory is ``x`` of shape (T, nq): one configuration per predicted
step. :meth:`RobotModel.frame_positions` maps it to the world positions of
named frames (T, k, 3) as a ``torch.autograd.Function`` whose backward pass
uses the frame Jacobians, so costs on the robot get exact gradients without
re-implementing its kinematics in torch. Positions and Jacobians come from
Pinocchio's model: for a whole trajectory in one numpy pass where every joint
is 1-dof along an axis (:mod:`hmp_ros.robot.chain`), else from Pinocchio one
configuration at a time.

Collision bodies are read from the URDF's ``<collision>`` elements (sphere,
box, cylinder and the common ``<capsule>`` extension) and posed with the
frame of their link, for FCL queries against a scene.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import List, Optional, Sequence, Tuple, Union

import numpy as np
import torch

from hmp_ros.robot.chain import from_model as chain_kinematics
from hmp_ros.scene.primitives import Box, Capsule, Cylinder, Primitive, Scene, Sphere, rpy_to_matrix


def _import_pinocchio():
    try:
        import pinocchio
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError(
            'Pinocchio is required: on ROS install ros-jazzy-pinocchio, elsewhere pip install pin'
        ) from exc
    return pinocchio


@dataclass
class CollisionBody:
    """A collision shape of a link: ``shape`` is posed in the link frame."""

    link: str
    shape: Primitive

    @property
    def radius(self) -> float:
        """Radius of the body across its axis (for point-based costs), metres."""
        if isinstance(self.shape, (Sphere, Cylinder, Capsule)):
            return self.shape.radius
        return float(np.linalg.norm(self.shape.size[:2]) / 2)  # box: half its xy diagonal


def _parse_collisions(urdf: str) -> Tuple[List[CollisionBody], List[str]]:
    """Collision bodies of every link, and descriptions of those skipped (meshes)."""
    root = ET.fromstring(urdf)
    bodies, skipped = [], []
    for link in root.findall('link'):
        name = link.get('name')
        for k, collision in enumerate(link.findall('collision')):
            origin = collision.find('origin')
            xyz = [0.0, 0.0, 0.0] if origin is None else [float(v) for v in origin.get('xyz', '0 0 0').split()]
            rpy = [0.0, 0.0, 0.0] if origin is None else [float(v) for v in origin.get('rpy', '0 0 0').split()]
            geometry = collision.find('geometry')
            shape_el = None if geometry is None else next(iter(geometry), None)
            label = f'{name}_collision_{k}'
            rotation = rpy_to_matrix(rpy)
            if shape_el is None:
                skipped.append(f'{label}: no geometry')
            elif shape_el.tag == 'sphere':
                bodies.append(CollisionBody(name, Sphere(xyz, float(shape_el.get('radius')), rotation, label)))
            elif shape_el.tag == 'box':
                size = [float(v) for v in shape_el.get('size').split()]
                bodies.append(CollisionBody(name, Box(xyz, size, rotation, label)))
            elif shape_el.tag in ('cylinder', 'capsule'):
                cls = Cylinder if shape_el.tag == 'cylinder' else Capsule
                bodies.append(CollisionBody(name, cls(xyz, float(shape_el.get('radius')),
                                                      float(shape_el.get('length')), rotation, label)))
            else:
                skipped.append(f'{label}: {shape_el.tag} geometry is not supported')
    return bodies, skipped


class RobotModel:
    """A URDF robot: frame positions, Jacobians and collision bodies."""

    def __init__(self, model, urdf: str, frames: Optional[Sequence[str]] = None):
        pin = _import_pinocchio()
        self._pin = pin
        self.model = model
        self.data = model.createData()
        self.urdf = urdf
        if model.nq != model.nv:
            raise ValueError(
                f'robot {model.name!r} has nq={model.nq} != nv={model.nv} (a continuous or '
                'free-flyer joint); trajectories are additive in q, so use revolute/prismatic joints')
        self.collision_bodies, self.skipped_collisions = _parse_collisions(urdf)
        if frames is None:
            # Default: the links that have collision bodies (the mobile base: its body),
            # else the last frame of the model (an arm's tip).
            frames = list(dict.fromkeys(b.link for b in self.collision_bodies)) \
                or [model.frames[len(model.frames) - 1].name]
        if not frames:
            raise ValueError('name at least one frame to track')
        missing = [f for f in frames if not model.existFrame(f)]
        if missing:
            known = [fr.name for fr in model.frames]
            raise ValueError(f'robot {model.name!r} has no frames {missing}; it has {known}')
        self.frames: Tuple[str, ...] = tuple(frames)
        self.frame_ids: Tuple[int, ...] = tuple(model.getFrameId(f) for f in frames)
        for body in self.collision_bodies:
            if not model.existFrame(body.link, pin.FrameType.BODY):
                raise ValueError(f'collision body of unknown link {body.link!r}')
        self._body_frame_ids = [model.getFrameId(b.link, pin.FrameType.BODY) for b in self.collision_bodies]
        # Batched numpy kinematics where every joint is 1-dof along an axis (None: Pinocchio's loop).
        self._chain = chain_kinematics(model, self.frame_ids)

    # ----------------------------------------------------------------- loading
    @classmethod
    def from_urdf(cls, urdf: Union[str, Path], frames: Optional[Sequence[str]] = None
                  ) -> 'RobotModel':
        """Load from a URDF file path or URDF XML text; ``frames`` are tracked
        (default: the links with collision bodies, else the last frame)."""
        pin = _import_pinocchio()
        text = str(urdf)
        if '<robot' not in text:
            path = Path(text)
            if not path.is_file():
                raise FileNotFoundError(f'no URDF file at {path}')
            text = path.read_text()
        try:
            model = pin.buildModelFromXML(text)
        except (RuntimeError, ValueError) as exc:
            raise ValueError(f'not a loadable URDF: {exc}') from exc
        return cls(model, text, frames)

    # -------------------------------------------------------------- properties
    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def name(self) -> str:
        return self.model.name

    @property
    def joint_names(self) -> List[str]:
        return [n for n in self.model.names[1:]]

    @property
    def lower_limits(self) -> np.ndarray:
        return np.array(self.model.lowerPositionLimit)

    @property
    def upper_limits(self) -> np.ndarray:
        return np.array(self.model.upperPositionLimit)

    @property
    def velocity_limits(self) -> np.ndarray:
        """(nq,) URDF velocity limits (m/s or rad/s; 0 or inf where the URDF gives none)."""
        return np.array(self.model.velocityLimit, dtype=np.float64)

    def neutral(self) -> np.ndarray:
        return np.array(self._pin.neutral(self.model))

    def frame_radius(self, frame: str) -> float:
        """Radius of the collision body of the link called ``frame`` (0 if none).

        Point costs treat the frame as the centre of that body and subtract this.
        """
        return max((b.radius for b in self.collision_bodies if b.link == frame), default=0.0)

    # -------------------------------------------------------------- kinematics
    def _check_q(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=np.float64)
        if q.shape[-1] != self.nq:
            raise ValueError(f'robot {self.name!r} has nq={self.nq}, got configurations of shape {q.shape}')
        if not np.all(np.isfinite(q)):
            raise ValueError('robot configuration is not finite')
        return q

    def positions_and_jacobians(self, q) -> Tuple[np.ndarray, np.ndarray]:
        """Configurations (..., nq) -> frame positions (..., k, 3) and their
        translational Jacobians (..., k, 3, nq) in LOCAL_WORLD_ALIGNED."""
        q = self._check_q(q)
        if self._chain is None:
            return self.pinocchio_positions_and_jacobians(q)
        k = len(self.frame_ids)
        pos, jac = self._chain.positions_and_jacobians(q.reshape(-1, self.nq))
        return pos.reshape(q.shape[:-1] + (k, 3)), jac.reshape(q.shape[:-1] + (k, 3, self.nq))

    def pinocchio_positions_and_jacobians(self, q) -> Tuple[np.ndarray, np.ndarray]:
        """:meth:`positions_and_jacobians` by Pinocchio, one configuration at a time
        (the reference of the batched kinematics, and the path for other joints)."""
        pin = self._pin
        q = self._check_q(q)
        flat = q.reshape(-1, self.nq)
        k = len(self.frame_ids)
        pos = np.empty((len(flat), k, 3))
        jac = np.empty((len(flat), k, 3, self.nq))
        for t, qt in enumerate(flat):
            # One pass for all joints, then each frame's Jacobian is a cheap read-out;
            # equal to pin.computeFrameJacobian per frame (checked in the tests).
            pin.computeJointJacobians(self.model, self.data, qt)
            pin.updateFramePlacements(self.model, self.data)
            for i, fid in enumerate(self.frame_ids):
                pos[t, i] = self.data.oMf[fid].translation
                jac[t, i] = pin.getFrameJacobian(self.model, self.data, fid,
                                                 pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
        return pos.reshape(q.shape[:-1] + (k, 3)), jac.reshape(q.shape[:-1] + (k, 3, self.nq))

    def positions(self, q) -> np.ndarray:
        """Configurations (..., nq) -> frame positions (..., k, 3)."""
        pin = self._pin
        q = self._check_q(q)
        flat = q.reshape(-1, self.nq)
        if self._chain is not None:
            pos, _ = self._chain.positions_and_jacobians(flat, jacobians=False)
            return pos.reshape(q.shape[:-1] + (len(self.frame_ids), 3))
        pos = np.empty((len(flat), len(self.frame_ids), 3))
        for t, qt in enumerate(flat):
            pin.framesForwardKinematics(self.model, self.data, qt)
            for i, fid in enumerate(self.frame_ids):
                pos[t, i] = self.data.oMf[fid].translation
        return pos.reshape(q.shape[:-1] + (len(self.frame_ids), 3))

    def frame_positions(self, x: torch.Tensor) -> torch.Tensor:
        """Differentiable: trajectory (..., nq) tensor -> (..., k, 3) frame positions."""
        return _FramePositions.apply(x, self)

    def inverse_kinematics(self, frame: str, target: Sequence[float], q0=None,
                           iterations: int = 200, damping: float = 1e-6,
                           tolerance: float = 1e-6) -> np.ndarray:
        """A configuration putting ``frame`` at ``target`` (3 values, or 2 for x-y
        only), by damped least squares from ``q0``, within the joint limits."""
        pin = self._pin
        fid = self.model.getFrameId(frame)
        target = np.asarray(target, dtype=np.float64).reshape(-1)
        dims = target.size
        if dims not in (2, 3):
            raise ValueError(f'target must have 2 (x, y) or 3 values, got {dims}')
        q = self.neutral() if q0 is None else self._check_q(q0).copy()
        for _ in range(iterations):
            jac = pin.computeFrameJacobian(self.model, self.data, q, fid,
                                           pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:dims]
            err = target - self.data.oMf[fid].translation[:dims]
            if np.linalg.norm(err) < tolerance:
                break
            step = jac.T @ np.linalg.solve(jac @ jac.T + damping * np.eye(dims), err)
            q = np.clip(q + step, self.lower_limits, self.upper_limits)
        return q

    def configuration_at(self, target: Sequence[float], frame: Optional[str] = None,
                         q0=None) -> np.ndarray:
        """A configuration placing ``frame`` (default the first tracked) at ``target``
        (x-y or x-y-z), from ``q0`` (default the neutral one); see :meth:`inverse_kinematics`."""
        return self.inverse_kinematics(frame or self.frames[0], target, q0)

    # --------------------------------------------------------------- collision
    def collision_primitives(self, q) -> List[Primitive]:
        """The robot's collision bodies posed in the world at configuration ``q``."""
        pin = self._pin
        q = self._check_q(q).reshape(self.nq)
        pin.framesForwardKinematics(self.model, self.data, q)
        placed = []
        for body, fid in zip(self.collision_bodies, self._body_frame_ids):
            frame = self.data.oMf[fid]
            rotation = frame.rotation @ body.shape.rotation
            center = frame.rotation @ body.shape.center + frame.translation
            placed.append(body.shape.moved(center, rotation))
        return placed

    def scene_distance(self, q, scene: Scene):
        """FCL distance of the robot at ``q`` to the scene (a ``DistanceInfo``)."""
        from hmp_ros.scene.collision import min_distance
        return min_distance(self.collision_primitives(q), scene)

    def trajectory_clearance(self, x, scene: Scene) -> np.ndarray:
        """FCL distance to the scene at every step of a trajectory (T, nq) -> (T,)."""
        from hmp_ros.scene.collision import SceneCollision
        checker = SceneCollision(scene)
        x = self._check_q(x).reshape(-1, self.nq)
        out = np.empty(len(x))
        for t, q in enumerate(x):
            out[t] = min((checker.distance(b) for b in self.collision_primitives(q)), default=np.inf)
        return out


class _FramePositions(torch.autograd.Function):
    """x (..., nq) -> frame positions (..., k, 3); backward via the frame Jacobians."""

    @staticmethod
    def forward(ctx, x: torch.Tensor, robot: RobotModel) -> torch.Tensor:
        pos, jac = robot.positions_and_jacobians(x.detach().cpu().double().numpy())
        ctx.save_for_backward(torch.from_numpy(jac).to(dtype=x.dtype, device=x.device))
        return torch.from_numpy(pos).to(dtype=x.dtype, device=x.device)

    @staticmethod
    def backward(ctx, grad_out: torch.Tensor):
        (jac,) = ctx.saved_tensors
        # dL/dq = sum_k J_k^T dL/dp_k
        return torch.einsum('...kc,...kcv->...v', grad_out, jac), None

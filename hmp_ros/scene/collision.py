"""Exact collision and distance queries against a scene with python-fcl.

The differentiable SDFs of :mod:`hmp_ros.scene.primitives` drive the
optimisation; FCL is the independent check (robot bodies against the scene,
and the tests that the SDFs agree with it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import List, Optional, Sequence

import numpy as np

from .primitives import Box, Capsule, Cylinder, Primitive, Scene, Sphere

# Radius of the sphere standing in for a point in point queries: small enough
# to be negligible against the 1 mm tolerance the SDF is held to.
POINT_RADIUS = 1e-6


def _import_fcl():
    try:
        import fcl
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError("python-fcl is required for collision queries: pip install python-fcl") from exc
    return fcl


def fcl_geometry(primitive: Primitive):
    """The FCL shape of a primitive (in its own frame; same size conventions)."""
    fcl = _import_fcl()
    if isinstance(primitive, Sphere):
        return fcl.Sphere(primitive.radius)
    if isinstance(primitive, Box):
        return fcl.Box(*(float(v) for v in primitive.size))
    if isinstance(primitive, Cylinder):
        return fcl.Cylinder(primitive.radius, primitive.length)
    if isinstance(primitive, Capsule):
        return fcl.Capsule(primitive.radius, primitive.length)
    raise TypeError(f'no FCL geometry for {type(primitive).__name__}')


def fcl_object(primitive: Primitive):
    """A posed ``fcl.CollisionObject`` for a primitive."""
    fcl = _import_fcl()
    transform = fcl.Transform(np.asarray(primitive.rotation, dtype=np.float64),
                              np.asarray(primitive.center, dtype=np.float64))
    return fcl.CollisionObject(fcl_geometry(primitive), transform)


@dataclass
class DistanceInfo:
    """Result of a query: ``distance`` (m) to the nearest obstacle, negative
    (minus the penetration depth) when in collision; ``obstacle`` names it."""

    distance: float
    obstacle: Optional[str]
    in_collision: bool


class SceneCollision:
    """FCL objects of a scene, for distance and collision queries."""

    def __init__(self, scene: Scene):
        self.scene = scene
        self._objects = [fcl_object(p) for p in scene]
        self._names = [p.name for p in scene]

    def query(self, primitive: Primitive) -> DistanceInfo:
        """Distance from a posed primitive (e.g. a robot body) to the scene."""
        if not self._objects:
            return DistanceInfo(float('inf'), None, False)
        fcl = _import_fcl()
        body = fcl_object(primitive)
        best = DistanceInfo(float('inf'), None, False)
        for obj, name in zip(self._objects, self._names):
            result = fcl.DistanceResult()
            dist = fcl.distance(body, obj, fcl.DistanceRequest(), result)
            if dist <= 0:
                # FCL reports -1 for intersecting shapes; ask for the contact depth instead.
                request = fcl.CollisionRequest(num_max_contacts=8, enable_contact=True)
                contacts = fcl.CollisionResult()
                fcl.collide(body, obj, request, contacts)
                depth = max((c.penetration_depth for c in contacts.contacts), default=0.0)
                dist = -abs(float(depth))
                collided = True
            else:
                collided = False
            if dist < best.distance:
                best = DistanceInfo(float(dist), name, collided)
        return best

    def distance(self, primitive: Primitive) -> float:
        return self.query(primitive).distance

    def in_collision(self, primitive: Primitive) -> bool:
        return self.query(primitive).in_collision

    def point_distances(self, points: Sequence[Sequence[float]]) -> np.ndarray:
        """Distance of each point (N, 3) to the scene (a tiny FCL sphere per point).

        Inside an obstacle the value is the (approximate) negative penetration depth.
        """
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        out = np.empty(len(pts))
        for i, p in enumerate(pts):
            out[i] = self.distance(Sphere(p, POINT_RADIUS, name="point")) + POINT_RADIUS
        return out


def min_distance(bodies: List[Primitive], scene: Scene) -> DistanceInfo:
    """Closest approach of several bodies to the scene."""
    checker = SceneCollision(scene)
    best = DistanceInfo(float('inf'), None, False)
    for body in bodies:
        info = checker.query(body)
        if info.distance < best.distance:
            best = info
    return best

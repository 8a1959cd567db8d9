"""FCL queries: distances and penetration between posed primitives and a scene."""

import math

import pytest

from hmp_ros.scene import Box, Capsule, Cylinder, Scene, Sphere
from hmp_ros.scene.collision import SceneCollision, fcl_geometry, min_distance


def test_every_primitive_has_an_fcl_shape():
    import fcl
    kinds = [Sphere([0, 0, 0], 1), Box([0, 0, 0], [1, 2, 3]), Cylinder([0, 0, 0], 1, 2),
             Capsule([0, 0, 0], 1, 2)]
    shapes = [fcl_geometry(p) for p in kinds]
    assert [type(s) for s in shapes] == [fcl.Sphere, fcl.Box, fcl.Cylinder, fcl.Capsule]


def test_cylinder_to_sphere_distance_is_exact():
    # a robot body (vertical cylinder) and a sphere at mid height: gap = centres - radii
    scene = Scene([Sphere([2.0, 0.0, 0.6], 0.4, name='ball')])
    body = Cylinder([0.0, 0.0, 0.6], 0.3, 1.2, name='body')
    info = SceneCollision(scene).query(body)
    assert info.distance == pytest.approx(2.0 - 0.3 - 0.4, abs=1e-6)
    assert info.obstacle == 'ball' and not info.in_collision


def test_penetration_is_negative():
    scene = Scene([Box([0.5, 0, 0.6], [0.4, 0.4, 0.4], name='crate')])
    info = SceneCollision(scene).query(Cylinder([0.0, 0.0, 0.6], 0.4, 1.2))
    assert info.in_collision and info.distance < 0 and info.obstacle == 'crate'


def test_nearest_of_several_obstacles_and_bodies():
    scene = Scene([Sphere([3, 0, 0], 0.5, name='far'), Sphere([0, 1.5, 0], 0.5, name='near')])
    bodies = [Sphere([0, 0, 0], 0.2), Sphere([0, 0.5, 0], 0.2)]
    info = min_distance(bodies, scene)
    assert info.obstacle == 'near'
    assert info.distance == pytest.approx(1.5 - 0.5 - 0.5 - 0.2, abs=1e-6)


def test_empty_scene():
    info = SceneCollision(Scene()).query(Sphere([0, 0, 0], 1))
    assert math.isinf(info.distance) and info.obstacle is None

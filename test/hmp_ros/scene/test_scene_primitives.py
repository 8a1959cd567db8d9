"""SDF primitives: values, gradients against finite differences, agreement with FCL."""

import math

import numpy as np
import pytest
import torch

from hmp_ros.scene import Box, Capsule, Cylinder, Scene, Sphere
from hmp_ros.scene.collision import SceneCollision
from hmp_ros.scene.primitives import matrix_to_quaternion, quaternion_to_matrix, rpy_to_matrix

torch.set_num_threads(1)


def primitives():
    return [
        Sphere([0.1, 0.2, 0.3], 0.5, name='s'),
        Box([0.1, -0.2, 0.4], [1.0, 0.5, 0.3], rotation=rpy_to_matrix([0.3, 0.2, 1.0]), name='b'),
        Cylinder([0.0, 0.0, 0.6], 0.3, 1.2, rotation=rpy_to_matrix([0.5, 0.0, 0.2]), name='c'),
        Capsule([1.0, 0.0, 0.0], 0.2, 0.8, rotation=rpy_to_matrix([0.0, 1.0, 0.4]), name='k'),
    ]


def sdf(prim, *points):
    return prim.sdf(torch.tensor(np.asarray(points, dtype=np.float64))).numpy()


def test_known_values():
    sphere = Sphere([1, 0, 0], 0.5)
    np.testing.assert_allclose(sdf(sphere, [1, 0, 0], [2, 0, 0], [1, 0.5, 0]), [-0.5, 0.5, 0.0])
    box = Box([0, 0, 0], [2, 4, 6])
    # face, edge and corner regions outside; deepest point inside
    np.testing.assert_allclose(sdf(box, [2, 0, 0], [2, 3, 0], [2, 3, 4], [0, 0, 0], [0.5, 0, 0]),
                               [1.0, math.sqrt(2), math.sqrt(3), -1.0, -0.5])
    cyl = Cylinder([0, 0, 0], 1.0, 2.0)
    np.testing.assert_allclose(sdf(cyl, [2, 0, 0], [0, 0, 3], [2, 0, 2], [0, 0, 0.5], [0.9, 0, 0]),
                               [1.0, 2.0, math.sqrt(2), -0.5, -0.1])
    cap = Capsule([0, 0, 0], 0.5, 2.0)
    np.testing.assert_allclose(sdf(cap, [1, 0, 0.7], [0, 0, 2], [0, 0, 0]), [0.5, 0.5, -0.5])


def test_rotation_is_applied():
    # a long thin box along x, turned 90 degrees about z, lies along y
    box = Box([0, 0, 0], [2.0, 0.2, 0.2], rotation=rpy_to_matrix([0, 0, math.pi / 2]))
    np.testing.assert_allclose(sdf(box, [0, 0.9, 0], [0.9, 0, 0]), [-0.1, 0.8], atol=1e-12)


@pytest.mark.parametrize('prim', primitives(), ids=lambda p: p.kind)
def test_gradient_matches_finite_differences(prim):
    rng = np.random.default_rng(1)
    pts = torch.tensor(rng.normal(scale=0.8, size=(12, 3)) + prim.center, requires_grad=True)
    assert torch.autograd.gradcheck(prim.sdf, (pts,), eps=1e-6, atol=1e-5)


@pytest.mark.parametrize('prim', primitives(), ids=lambda p: p.kind)
def test_gradient_is_unit_outside(prim):
    # an SDF's gradient has norm 1 wherever it is differentiable
    rng = np.random.default_rng(2)
    pts = torch.tensor(rng.normal(scale=1.5, size=(50, 3)) + prim.center, requires_grad=True)
    prim.sdf(pts).sum().backward()
    np.testing.assert_allclose(pts.grad.norm(dim=-1).numpy(), 1.0, atol=1e-9)


def test_gradient_is_finite_at_a_sphere_centre():
    pts = torch.tensor([[1.0, 2.0, 3.0]], dtype=torch.float64, requires_grad=True)
    Sphere([1, 2, 3], 0.4).sdf(pts).sum().backward()
    assert torch.isfinite(pts.grad).all()


@pytest.mark.parametrize('prim', primitives(), ids=lambda p: p.kind)
def test_sdf_agrees_with_fcl_outside(prim):
    rng = np.random.default_rng(3)
    pts = rng.normal(scale=1.0, size=(150, 3)) + prim.center
    ours = sdf(prim, *pts)
    outside = ours > 1e-3
    assert outside.sum() > 50
    fcl_d = SceneCollision(Scene([prim])).point_distances(pts[outside])
    np.testing.assert_allclose(ours[outside], fcl_d, atol=1e-3)


def test_scene_is_the_minimum_and_agrees_with_fcl():
    scene = Scene(primitives())
    rng = np.random.default_rng(4)
    pts = rng.uniform(-2, 2, size=(200, 3))
    each = np.stack([sdf(p, *pts) for p in scene], axis=-1)
    ours = sdf(scene, *pts)
    np.testing.assert_allclose(ours, each.min(axis=-1))
    outside = ours > 1e-3
    np.testing.assert_allclose(ours[outside], SceneCollision(scene).point_distances(pts[outside]),
                               atol=1e-3)
    assert (scene.inside(pts) == (ours < 0)).all()


def test_empty_scene_is_infinitely_far():
    d = Scene().sdf(torch.zeros(4, 3))
    assert d.shape == (4,) and torch.isinf(d).all()


def test_vectorised_over_leading_dimensions():
    pts = torch.zeros(5, 9, 3, dtype=torch.float64)
    assert Scene(primitives()).sdf(pts).shape == (5, 9)


@pytest.mark.parametrize('make, message', [
    (lambda: Sphere([0, 0, 0], -1.0, name='ball'), 'ball: radius must be positive'),
    (lambda: Sphere([0, 0], 1.0), 'center must be 3 numbers'),
    (lambda: Sphere([0, 0, float('nan')], 1.0), 'center must be finite'),
    (lambda: Box([0, 0, 0], [1, 0, 1], name='crate'), 'crate: size y must be positive'),
    (lambda: Cylinder([0, 0, 0], 1.0, 'long'), 'length must be a number'),
    (lambda: Capsule([0, 0, 0], True, 1.0), 'radius must be a number'),
    (lambda: Box([0, 0, 0], [1, 1, 1], rotation=2 * np.eye(3)), 'proper 3x3 rotation'),
])
def test_bad_primitives_are_rejected(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_quaternion_round_trip():
    r = rpy_to_matrix([0.3, -1.1, 2.5])
    np.testing.assert_allclose(quaternion_to_matrix(matrix_to_quaternion(r)), r, atol=1e-12)
    np.testing.assert_allclose(quaternion_to_matrix([2, 0, 0, 0]), np.eye(3))

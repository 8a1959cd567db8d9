"""Obstacles: differentiable SDF primitives, YAML loading, FCL queries."""

from .loader import SceneError, load_scene, primitive_from_dict, scene_from_dict, scene_from_yaml_string
from .primitives import Box, Capsule, Cylinder, Primitive, Scene, Sphere

__all__ = ['Box', 'Capsule', 'Cylinder', 'Primitive', 'Scene', 'SceneError', 'Sphere',
           'load_scene', 'primitive_from_dict', 'scene_from_dict', 'scene_from_yaml_string']

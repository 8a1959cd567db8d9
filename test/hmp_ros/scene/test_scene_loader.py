"""Scenes from YAML: the shipped default, round trips, and errors that name the entry."""

import numpy as np
import pytest
import torch

from hmp_ros.resources import config_path
from hmp_ros.scene import Box, Cylinder, SceneError, Sphere, load_scene, scene_from_yaml_string
from hmp_ros.scene.loader import dump_scene


def test_default_scene_loads():
    scene = load_scene(config_path('scene_default.yaml'))
    assert [type(p) for p in scene] == [Sphere, Box, Cylinder]
    assert [p.name for p in scene] == ['chair', 'table', 'pillar']
    assert scene.frame_id == 'world'
    chair = scene.primitives[0]
    assert chair.radius == pytest.approx(0.45)
    # the centre of the chair is 0.45 m inside it
    d = scene.sdf(torch.tensor([[1.2, 0.6, 0.45]], dtype=torch.float64))
    assert float(d) == pytest.approx(-0.45)


def test_round_trip_keeps_shapes_and_poses():
    text = """
frame_id: map
obstacles:
  - {type: box, center: [1, 2, 3], size: [0.5, 0.6, 0.7], rpy: [0.1, 0.2, 0.3]}
  - {name: c, type: capsule, center: [0, 0, 1], radius: 0.2, length: 1.0, quaternion: [0.9, 0.1, 0, 0.3]}
"""
    scene = scene_from_yaml_string(text)
    again = scene_from_yaml_string(dump_scene(scene))
    assert again.frame_id == 'map'
    assert [p.name for p in again] == ['box_0', 'c']
    pts = torch.tensor(np.random.default_rng(0).normal(size=(40, 3)) + [0.5, 1, 2])
    torch.testing.assert_close(again.sdf(pts), scene.sdf(pts))


@pytest.mark.parametrize('entry, message', [
    ('{type: cone, center: [0, 0, 0]}', r"obstacle 0: type must be one of"),
    ('{name: ball, type: sphere, center: [0, 0, 0]}', r"obstacle 0 \('ball'\): missing \['radius'\]"),
    ('{type: sphere, center: [0, 0, 0], radius: 1, size: 2}', r"obstacle 0: unknown keys \['size'\]"),
    ('{name: ball, type: sphere, center: [0, 0], radius: 1}', r"\('ball'\): ball: center must be 3 numbers"),
    ('{type: sphere, center: [0, 0, 0], radius: -2}', r'obstacle 0: sphere: radius must be positive'),
    ('{type: box, center: [0, 0, 0], size: [1, 1, 1], rpy: [0, 0, 0], quaternion: [1, 0, 0, 0]}',
     'rpy or quaternion, not both'),
    ('{type: box, center: [0, 0, 0], size: [1, 1, 1], rpy: [0, 0]}', 'rpy must be 3 numbers'),
    ('{type: box, center: [0, 0, 0], size: [1, 1, 1], quaternion: [0, 0, 0, 0]}', 'has no direction'),
    ('[1, 2]', 'obstacle 0: expected a mapping'),
])
def test_bad_entries_name_the_entry(entry, message):
    text = f'obstacles:\n  - {{type: sphere, center: [5, 5, 5], radius: 1}}\n  - {entry}\n'
    with pytest.raises(SceneError, match=message.replace('obstacle 0', 'obstacle 1')):
        scene_from_yaml_string(text, source='test.yaml')


@pytest.mark.parametrize('text, message', [
    ('obstacles: {a: 1}', 'obstacles must be a list'),
    ('walls: []', r"unknown keys \['walls'\]"),
    ('obstacles: [', 'not valid YAML'),
    ('- 1', 'expected a mapping'),
    ('obstacles:\n  - {name: a, type: sphere, center: [0,0,0], radius: 1}\n'
     '  - {name: a, type: sphere, center: [1,0,0], radius: 1}', r"duplicate obstacle names \['a'\]"),
])
def test_bad_documents(text, message):
    with pytest.raises(SceneError, match=message):
        scene_from_yaml_string(text)


def test_empty_document_is_an_empty_scene(tmp_path):
    path = tmp_path / 'empty.yaml'
    path.write_text('')
    assert len(load_scene(path)) == 0


def test_missing_file(tmp_path):
    with pytest.raises(SceneError, match='cannot read scene file'):
        load_scene(tmp_path / 'nope.yaml')

"""Scenes from YAML.

Format (see ``config/scene_default.yaml``)::

    frame_id: world            # optional, default "world"
    obstacles:
      - name: chair            # optional, default "<type>_<index>"
        type: sphere           # sphere | box | cylinder | capsule
        center: [1.0, 0.5, 0.45]
        radius: 0.4
      - type: box
        center: [2.0, 0.0, 0.4]
        size: [1.2, 0.8, 0.8]  # full edge lengths
        rpy: [0, 0, 0.3]       # or quaternion: [w, x, y, z]; default identity

Cylinders and capsules take ``radius`` and ``length`` (axis along local z).
Every error names the offending entry.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Union

import yaml

from hmp_ros.safe_io import YamlFileError, load_yaml, one_line

from .primitives import PRIMITIVE_TYPES, Primitive, Scene, quaternion_to_matrix, rpy_to_matrix

_SHAPE_KEYS = {'sphere': ('radius',), 'box': ('size',), 'cylinder': ('radius', 'length'),
               'capsule': ('radius', 'length')}
_POSE_KEYS = ('center', 'rpy', 'quaternion')


class SceneError(ValueError):
    """A scene description that cannot be loaded."""


def primitive_from_dict(entry: Mapping[str, Any], label: str = 'obstacle') -> Primitive:
    """One primitive from its mapping; ``label`` names it in errors."""
    if not isinstance(entry, Mapping):
        raise SceneError(f'{label}: expected a mapping, got {type(entry).__name__}')
    name = entry.get('name')
    if name is not None:
        label = f"{label} ('{name}')"
    kind = entry.get('type')
    if kind not in _SHAPE_KEYS:
        raise SceneError(f'{label}: type must be one of {sorted(_SHAPE_KEYS)}, got {kind!r}')
    allowed = {'name', 'type', *_POSE_KEYS, *_SHAPE_KEYS[kind]}
    unknown = sorted(set(entry) - allowed)
    if unknown:
        raise SceneError(f'{label}: unknown keys {unknown} for a {kind} '
                         f'(allowed: {sorted(allowed)})')
    missing = [k for k in ('center', *_SHAPE_KEYS[kind]) if k not in entry]
    if missing:
        raise SceneError(f'{label}: missing {missing}')
    if 'rpy' in entry and 'quaternion' in entry:
        raise SceneError(f'{label}: give rpy or quaternion, not both')
    try:
        rotation = None
        if 'rpy' in entry:
            rpy = entry['rpy']
            if not isinstance(rpy, (list, tuple)) or len(rpy) != 3:
                raise ValueError(f'rpy must be 3 numbers, got {rpy!r}')
            rotation = rpy_to_matrix([float(a) for a in rpy])
        elif 'quaternion' in entry:
            rotation = quaternion_to_matrix(entry['quaternion'])
        params = {k: entry[k] for k in _SHAPE_KEYS[kind]}
        return PRIMITIVE_TYPES[kind](center=entry['center'], rotation=rotation,
                                     name=str(name) if name is not None else None, **params)
    except (TypeError, ValueError) as exc:
        raise SceneError(f'{label}: {exc}') from exc


def scene_from_dict(data: Mapping[str, Any], source: str = 'scene') -> Scene:
    """A :class:`Scene` from the parsed YAML mapping."""
    if data is None:
        return Scene()
    if not isinstance(data, Mapping):
        raise SceneError(f'{source}: expected a mapping with "obstacles", got {type(data).__name__}')
    unknown = sorted(set(data) - {'frame_id', 'obstacles'})
    if unknown:
        raise SceneError(f'{source}: unknown keys {unknown} (allowed: frame_id, obstacles)')
    entries = data.get('obstacles') or []
    if not isinstance(entries, list):
        raise SceneError(f'{source}: obstacles must be a list')
    primitives = []
    for i, entry in enumerate(entries):
        primitive = primitive_from_dict(entry, f'{source}: obstacle {i}')
        if isinstance(entry, Mapping) and entry.get('name') is None:
            primitive.name = f'{primitive.kind}_{i}'
        primitives.append(primitive)
    names = [p.name for p in primitives]
    dups = sorted({n for n in names if names.count(n) > 1})
    if dups:
        raise SceneError(f'{source}: duplicate obstacle names {dups}')
    frame_id = data.get('frame_id', 'world')
    if not isinstance(frame_id, str) or not frame_id:
        raise SceneError(f'{source}: frame_id must be a non-empty string, got {frame_id!r}')
    return Scene(primitives, frame_id=frame_id)


def scene_from_yaml_string(text: str, source: str = 'scene') -> Scene:
    try:
        data = load_yaml(text, source)   # yaml.safe_load; duplicate keys refused
    except YamlFileError as exc:
        raise SceneError(str(exc)) from None
    return scene_from_dict(data, source)


def load_scene(path: Union[str, Path]) -> Scene:
    """Read a scene YAML file."""
    path = Path(path)
    try:
        text = path.read_text(encoding='utf-8')
    except OSError as exc:
        raise SceneError(f'cannot read scene file {path}: {one_line(exc)}') from None
    except UnicodeDecodeError as exc:
        raise SceneError(f'{path}: not a YAML text file (byte {exc.start} is not UTF-8)') \
            from None
    return scene_from_yaml_string(text, source=str(path))


def dump_scene(scene: Scene) -> str:
    """YAML text that :func:`scene_from_yaml_string` reads back."""
    return yaml.safe_dump(scene.to_dict(), sort_keys=False)

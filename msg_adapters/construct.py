"""Build a message of a given class from nested field values.

rclpy message classes default-construct (``JointState()``) and their nested
messages exist already; rosbags typestore classes are dataclasses whose
constructors need every field, nested messages included. ``make_message``
hides that difference so adapters can be written once.
"""

from __future__ import annotations

import dataclasses
import sys
from typing import Any, Mapping


def is_rosbags_class(msg_cls: type) -> bool:
    """True for rosbags typestore message classes (dataclasses with ``__msgtype__``)."""
    return dataclasses.is_dataclass(msg_cls) and hasattr(msg_cls, '__msgtype__')


def make_message(msg_cls: type, fields: Mapping[str, Any]) -> Any:
    """Instance of ``msg_cls`` with ``fields``; a Mapping value builds a nested message."""
    if is_rosbags_class(msg_cls):
        return _make_rosbags(msg_cls, fields)
    return _make_rclpy(msg_cls, fields)


def _make_rclpy(msg_cls: type, fields: Mapping[str, Any]) -> Any:
    # Nested messages go to the constructor as built messages: one call per
    # message instead of a default-constructed child and a setter per field
    # (the node builds about a thousand messages a cycle; this is its cost).
    declared = _rclpy_fields(msg_cls)
    kwargs = {}
    for name, value in fields.items():
        nested = declared.get(name, _UNKNOWN)
        if nested is _UNKNOWN:
            raise TypeError(f'{msg_cls.__name__} has no field {name!r}')
        if type(value) is dict or (not isinstance(value, (str, bytes, list, tuple))
                                   and isinstance(value, Mapping)):
            if nested is None:
                raise TypeError(f'{msg_cls.__name__}.{name} is not a message field')
            value = _make_rclpy(nested, value)
        kwargs[name] = value
    return msg_cls(**kwargs)


_UNKNOWN = object()
_RCLPY_FIELDS: dict = {}


def _rclpy_fields(msg_cls: type) -> dict:
    """Field name -> nested message class (None for other fields), cached per class."""
    fields = _RCLPY_FIELDS.get(msg_cls)
    if fields is None:
        sample = msg_cls()
        fields = {}
        for name in msg_cls.get_fields_and_field_types():
            value = getattr(sample, name)
            fields[name] = type(value) if hasattr(type(value), 'get_fields_and_field_types') \
                else None
        _RCLPY_FIELDS[msg_cls] = fields
    return fields


def _make_rosbags(msg_cls: type, fields: Mapping[str, Any]) -> Any:
    declared = [f for f in dataclasses.fields(msg_cls) if f.name != '__msgtype__']
    names = {f.name for f in declared}
    # rosbags declares message constants (Marker.ARROW, ...) as fields with
    # defaults: they need no value, every real field does.
    constant = {f.name for f in declared
                if f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING}
    unknown = sorted(set(fields) - names)
    missing = sorted(names - set(fields) - constant)
    if unknown or missing:
        raise TypeError(
            f'{msg_cls.__msgtype__}: rosbags messages need exactly the fields {sorted(names)}; '
            f'missing {missing}, unknown {unknown}'
        )
    kwargs = {}
    for field in declared:
        if field.name not in fields:
            continue
        value = fields[field.name]
        if isinstance(value, Mapping):
            value = _make_rosbags(_resolve_nested(msg_cls, field), value)
        kwargs[field.name] = value
    return msg_cls(**kwargs)


def _resolve_nested(msg_cls: type, field: dataclasses.Field) -> type:
    # rosbags annotates nested message fields with the generated class name as
    # a string forward reference; it lives in the class's own module.
    annotation = field.type
    if isinstance(annotation, type):
        return annotation
    nested = getattr(sys.modules.get(msg_cls.__module__), str(annotation), None)
    if not isinstance(nested, type):
        raise TypeError(
            f'cannot resolve the message class {annotation!r} of field '
            f'{msg_cls.__msgtype__}.{field.name}'
        )
    return nested

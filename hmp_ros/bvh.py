"""BVH motion capture: parsing and the capture's own forward kinematics."""

from __future__ import annotations

import dataclasses
import os
from typing import Dict, List, Optional, Tuple

import numpy as np


class BvhError(ValueError):
    """A file that is not a readable BVH motion (message names the file)."""


@dataclasses.dataclass
class BvhJoint:
    name: str
    parent: Optional[int]
    offset: np.ndarray          # (3,) in the parent frame, file units
    channels: List[str]         # e.g. ['Xposition', ..., 'Zrotation', ...]
    channel_start: int = 0      # first column of its channels in a frame row


@dataclasses.dataclass
class BvhClip:
    path: str
    joints: List[BvhJoint]
    frame_time: float
    frames: np.ndarray          # (F, total channels) float64

    @property
    def names(self) -> List[str]:
        return [j.name for j in self.joints]

    def index(self, name: str) -> int:
        for i, joint in enumerate(self.joints):
            if joint.name == name:
                return i
        raise KeyError(name)

    @property
    def rate(self) -> float:
        return 1.0 / self.frame_time

    def local_translations(self) -> np.ndarray:
        """(F, J, 3): position channels where present, else the OFFSET."""
        out = np.empty((self.frames.shape[0], len(self.joints), 3))
        for j, joint in enumerate(self.joints):
            out[:, j] = joint.offset
            for k, channel in enumerate(joint.channels):
                if channel.endswith('position'):
                    axis = 'XYZ'.index(channel[0])
                    out[:, j, axis] = self.frames[:, joint.channel_start + k]
        return out

    def local_rotations(self) -> np.ndarray:
        """(F, J, 3, 3): rotation channels applied in file order (intrinsic)."""
        count = self.frames.shape[0]
        out = np.tile(np.eye(3), (count, len(self.joints), 1, 1))
        for j, joint in enumerate(self.joints):
            for k, channel in enumerate(joint.channels):
                if channel.endswith('rotation'):
                    angle = np.radians(self.frames[:, joint.channel_start + k])
                    out[:, j] = out[:, j] @ _axis_matrix(channel[0], angle)
        return out

    def global_transforms(self) -> Tuple[np.ndarray, np.ndarray]:
        """World positions (F, J, 3) and rotations (F, J, 3, 3) of every joint."""
        trans = self.local_translations()
        rots = self.local_rotations()
        pos = np.empty_like(trans)
        glob = np.empty_like(rots)
        for j, joint in enumerate(self.joints):
            if joint.parent is None:
                pos[:, j] = trans[:, j]
                glob[:, j] = rots[:, j]
            else:
                p = joint.parent
                pos[:, j] = pos[:, p] + np.einsum('fab,fb->fa', glob[:, p], trans[:, j])
                glob[:, j] = glob[:, p] @ rots[:, j]
        return pos, glob


def _axis_matrix(axis: str, angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    m = np.zeros(angle.shape + (3, 3))
    i = 'XYZ'.index(axis)
    j, k = (i + 1) % 3, (i + 2) % 3
    m[..., i, i] = 1.0
    m[..., j, j] = c
    m[..., k, k] = c
    m[..., j, k] = -s
    m[..., k, j] = s
    return m


_VALID_CHANNELS = {f'{a}{kind}' for a in 'XYZ' for kind in ('position', 'rotation')}


def read_bvh(path: str | os.PathLike) -> BvhClip:
    """Parse a BVH file; raise :class:`BvhError` naming the file on any defect."""
    path = os.fspath(path)
    try:
        with open(path, 'r', encoding='utf-8', errors='strict') as handle:
            text = handle.read()
    except (OSError, UnicodeDecodeError) as exc:
        raise BvhError(f'{path}: cannot read BVH: {exc}') from exc
    try:
        return _parse(path, text)
    except BvhError:
        raise
    except (ValueError, IndexError) as exc:
        raise BvhError(f'{path}: malformed BVH: {exc}') from exc


def _parse(path: str, text: str) -> BvhClip:
    tokens = text.split()
    if not tokens or tokens[0] != 'HIERARCHY':
        raise BvhError(f'{path}: not a BVH file (no HIERARCHY header)')
    pos = 1
    joints: List[BvhJoint] = []
    stack: List[Optional[int]] = []
    channel_count = 0
    pending_end_site = False

    def expect(word: str):
        nonlocal pos
        if pos >= len(tokens):
            raise BvhError(f'{path}: truncated BVH: the file ends where {word!r} was expected')
        if tokens[pos] != word:
            raise BvhError(f'{path}: malformed BVH: expected {word!r}, found {tokens[pos]!r}')
        pos += 1

    while pos < len(tokens) and tokens[pos] != 'MOTION':
        word = tokens[pos]
        if word in ('ROOT', 'JOINT'):
            name = tokens[pos + 1]
            pos += 2
            expect('{')
            expect('OFFSET')
            offset = np.array([float(t) for t in tokens[pos:pos + 3]])
            pos += 3
            expect('CHANNELS')
            n = int(tokens[pos])
            if pos + 1 + n > len(tokens):
                raise BvhError(f'{path}: truncated BVH: the file ends inside the HIERARCHY')
            channels = tokens[pos + 1:pos + 1 + n]
            pos += 1 + n
            bad = [c for c in channels if c not in _VALID_CHANNELS]
            if bad or len(channels) != n:
                raise BvhError(f'{path}: malformed BVH: joint {name} has bad channels {bad}')
            parent = stack[-1] if stack else None
            if word == 'JOINT' and parent is None:
                raise BvhError(f'{path}: malformed BVH: JOINT {name} outside a ROOT')
            joints.append(BvhJoint(name, parent, offset, list(channels), channel_count))
            channel_count += n
            stack.append(len(joints) - 1)
        elif word == 'End':
            expect('End')
            expect('Site')
            expect('{')
            expect('OFFSET')
            pos += 3
            pending_end_site = True
        elif word == '}':
            pos += 1
            if pending_end_site:
                pending_end_site = False
            elif stack:
                stack.pop()
            else:
                raise BvhError(f'{path}: malformed BVH: unbalanced braces')
        else:
            raise BvhError(f'{path}: malformed BVH: unexpected {word!r} in HIERARCHY')
    if stack or not joints:
        raise BvhError(f'{path}: truncated BVH: the file ends inside the HIERARCHY')
    expect('MOTION')
    expect('Frames:')
    count = int(tokens[pos])
    pos += 1
    expect('Frame')
    expect('Time:')
    frame_time = float(tokens[pos])
    pos += 1
    if count <= 0 or not frame_time > 0:
        raise BvhError(f'{path}: BVH has no frames or a bad frame time')
    values = tokens[pos:]
    expected = count * channel_count
    if len(values) < expected:
        raise BvhError(f'{path}: truncated BVH: {count} frames announced, '
                       f'{len(values) // max(channel_count, 1)} present')
    frames = np.array(values[:expected], dtype=np.float64).reshape(count, channel_count)
    if not np.isfinite(frames).all():
        raise BvhError(f'{path}: BVH has non-finite values')
    return BvhClip(path, joints, frame_time, frames)


def joint_map(clip: BvhClip) -> Dict[str, int]:
    return {name: i for i, name in enumerate(clip.names)}

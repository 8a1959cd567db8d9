"""Human motion recordings as ROS 2 bags (rosbags only, no rclpy).

A human bag holds ``/human/joint_states`` (``sensor_msgs/msg/JointState``
with the 66 :data:`~hmp_ros.skeleton.STATE_NAMES`) and, once at the start,
``/human/robot_description`` (``std_msgs/msg/String`` with the URDF).

Paths: a name ending in ``.mcap`` or ``.db3`` is a single self-contained
storage file (one file to ship, readable by rosbags and ``ros2 bag``);
any other name is a regular rosbag2 directory with ``metadata.yaml``.
"""

from __future__ import annotations

import logging
import os
import re
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence, Union

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from hmp_ros.safe_io import one_line
from hmp_ros.skeleton import STATE_DIM, STATE_NAMES
from msg_adapters.joint_state import array_to_joint_state, joint_state_to_array

JOINT_STATES_TOPIC = '/human/joint_states'
ROBOT_DESCRIPTION_TOPIC = '/human/robot_description'
FRAME_ID = 'world'
# The model a bag without a description is read with (hmp_ros.kinematics.HumanModel.default).
DEFAULT_HUMAN_MODEL = 'default_human'

JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'
STRING_TYPE = 'std_msgs/msg/String'

_STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
_FILE_SUFFIX = {'mcap': '.mcap', 'sqlite3': '.db3'}
_SUFFIX_STORAGE = {suffix: name for name, suffix in _FILE_SUFFIX.items()}

PathLike = Union[str, os.PathLike]
logger = logging.getLogger(__name__)


class HumanBagError(ValueError):
    """A bag exists but is not a usable human recording."""


@dataclass
class HumanRecording:
    """One recorded human: states sorted by stamp."""

    stamps_ns: np.ndarray  # int64 (N,)
    states: np.ndarray  # float64 (N, 66)
    urdf: Optional[str]
    path: Path

    def __len__(self) -> int:
        return int(self.stamps_ns.shape[0])

    @property
    def human_model(self) -> str:
        """The name of the human model the recording is read with: its URDF's
        robot name, or :data:`DEFAULT_HUMAN_MODEL` when the bag has none."""
        if self.urdf is None:
            return DEFAULT_HUMAN_MODEL
        match = re.search(r'<robot\b[^>]*\bname\s*=\s*["\']([^"\']*)["\']', self.urdf)
        return match.group(1) if match else 'unnamed'


def _typestore():
    return get_typestore(Stores.ROS2_JAZZY)


def _qos(depth: int, durability: QosDurability) -> Qos:
    zero = QosTime(sec=0, nsec=0)
    return Qos(
        history=QosHistory.KEEP_LAST,
        depth=depth,
        reliability=QosReliability.RELIABLE,
        durability=durability,
        deadline=zero,
        lifespan=zero,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=zero,
        avoid_ros_namespace_conventions=False,
    )


def _storage_for(path: Path, storage: Optional[str]) -> str:
    from_suffix = _SUFFIX_STORAGE.get(path.suffix)
    if storage is None:
        return from_suffix or 'mcap'
    if storage not in _STORAGES:
        raise ValueError(f"storage must be one of {sorted(_STORAGES)}, got {storage!r}")
    if from_suffix is not None and from_suffix != storage:
        raise ValueError(f'{path.name!r} names a {from_suffix} file but storage={storage!r}')
    return storage


def _check_inputs(stamps_ns, states) -> tuple:
    stamps = np.asarray(stamps_ns)
    values = np.asarray(states, dtype=np.float64)
    if stamps.ndim != 1 or stamps.size == 0:
        raise ValueError(f'stamps_ns must be a non-empty 1-D array, got shape {stamps.shape}')
    if stamps.dtype.kind == 'f':
        if not np.all(np.isfinite(stamps)) or np.any(stamps != np.round(stamps)):
            raise ValueError('stamps_ns must be whole nanoseconds')
    elif stamps.dtype.kind not in 'iu':
        raise ValueError(f'stamps_ns must be integers, got dtype {stamps.dtype}')
    stamps = stamps.astype(np.int64)
    if values.shape != (stamps.size, STATE_DIM):
        raise ValueError(
            f'states must have shape ({stamps.size}, {STATE_DIM}) to match stamps_ns, '
            f'got {values.shape}'
        )
    if np.any(stamps < 0):
        raise ValueError('stamps_ns must be non-negative (bag times are unsigned)')
    if np.any(np.diff(stamps) <= 0):
        first = int(np.flatnonzero(np.diff(stamps) <= 0)[0])
        raise ValueError(
            f'stamps_ns must be strictly increasing; index {first + 1} '
            f'({stamps[first + 1]}) follows {stamps[first]}'
        )
    if not np.isfinite(values).all():
        rows = np.flatnonzero(~np.isfinite(values).all(axis=1))
        raise ValueError(f'states has non-finite values in rows {rows[:8].tolist()}')
    return stamps, values


def write_human_bag(
    path: PathLike,
    stamps_ns: Sequence[int],
    states: np.ndarray,
    urdf: Optional[str],
    storage: Optional[str] = None,
    *,
    overwrite: bool = False,
) -> Path:
    """Write a human bag and return its path.

    ``storage`` is ``'mcap'`` or ``'sqlite3'``; by default it follows the
    suffix (``.db3`` -> sqlite3) and is ``'mcap'`` otherwise. ``urdf=None``
    leaves out the description topic. The bag appears atomically: it is
    written into a hidden sibling and renamed, so a failure leaves nothing.
    """
    path = Path(path)
    storage = _storage_for(path, storage)
    stamps, values = _check_inputs(stamps_ns, states)
    if urdf is not None and not isinstance(urdf, str):
        raise TypeError(f'urdf must be a str or None, got {type(urdf).__name__}')
    if (path.exists() or path.is_symlink()) and not overwrite:
        raise FileExistsError(f'{path} exists; pass overwrite=True to replace it')
    parent = path.parent if str(path.parent) else Path('.')
    parent.mkdir(parents=True, exist_ok=True)

    single_file = path.suffix in _SUFFIX_STORAGE
    typestore = _typestore()
    js_cls = typestore.types[JOINT_STATE_TYPE]
    str_cls = typestore.types[STRING_TYPE]

    staging = Path(tempfile.mkdtemp(prefix=f'.{path.name}.', suffix='.tmp', dir=parent))
    try:
        # rosbags names the storage file after the bag directory, so the
        # staging bag dir carries the final name (its dir name is kept on rename).
        bag_dir = staging / (path.stem if single_file else path.name)
        with Writer(bag_dir, version=Writer.VERSION_LATEST, storage_plugin=_STORAGES[storage]) as writer:
            if urdf is not None:
                desc = writer.add_connection(
                    ROBOT_DESCRIPTION_TOPIC,
                    STRING_TYPE,
                    typestore=typestore,
                    offered_qos_profiles=[_qos(1, QosDurability.TRANSIENT_LOCAL)],
                )
                # Logged at the first stamp, written first: replays latch it
                # before the first state arrives.
                writer.write(
                    desc, int(stamps[0]), typestore.serialize_cdr(str_cls(data=urdf), STRING_TYPE)
                )
            states_conn = writer.add_connection(
                JOINT_STATES_TOPIC,
                JOINT_STATE_TYPE,
                typestore=typestore,
                offered_qos_profiles=[_qos(10, QosDurability.VOLATILE)],
            )
            for stamp, row in zip(stamps.tolist(), values):
                msg = array_to_joint_state(js_cls, stamp, row, STATE_NAMES, FRAME_ID)
                writer.write(states_conn, stamp, typestore.serialize_cdr(msg, JOINT_STATE_TYPE))
        produced = bag_dir / f'{bag_dir.name}{_FILE_SUFFIX[storage]}' if single_file else bag_dir
        _replace(produced, path, staging)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return path


def _replace(src: Path, dst: Path, staging: Path) -> None:
    """Move ``src`` to ``dst``, replacing an existing ``dst`` without a gap
    where a partial bag could be seen."""
    if not (dst.exists() or dst.is_symlink()):
        os.replace(src, dst)
        return
    if src.is_file() and dst.is_file() and not dst.is_symlink():
        os.replace(src, dst)  # atomic for files
        return
    # Directories cannot be swapped atomically: move the old one aside first.
    old = staging / 'previous'
    os.replace(dst, old)
    try:
        os.replace(src, dst)
    except BaseException:
        os.replace(old, dst)
        raise


def default_model_warning(path: PathLike) -> str:
    """The warning for a bag read without its own human description."""
    return (f'{path}: no {ROBOT_DESCRIPTION_TOPIC} in the bag; using the default human '
            f'model {DEFAULT_HUMAN_MODEL!r} (the default adult, config/human.urdf), '
            f'whose segment lengths may not be the subject\'s')


def has_robot_description(path: PathLike) -> bool:
    """Whether the bag carries a human description (reads its index only, not messages)."""
    reader = AnyReader([Path(path)], default_typestore=_typestore())
    reader.open()
    try:
        return any(c.topic == ROBOT_DESCRIPTION_TOPIC and c.msgtype == STRING_TYPE
                   and c.msgcount > 0 for c in reader.connections)
    finally:
        reader.close()


def _open(path: Path) -> AnyReader:
    if path.is_dir() and not (path / 'metadata.yaml').is_file():
        storage = sorted(p.name for p in path.iterdir() if p.suffix in _SUFFIX_STORAGE)
        hint = (f'; read {storage[0]} on its own, or rebuild the metadata with '
                f'`ros2 bag reindex`' if storage else '')
        raise HumanBagError(f'{path}: not a ROS 2 bag: a bag directory needs metadata.yaml{hint}')
    reader = AnyReader([path], default_typestore=_typestore())
    try:
        reader.open()
    except Exception as err:  # rosbags raises many types (its own, YAML, sqlite, KeyError) here
        raise HumanBagError(f'{path}: not a readable ROS 2 bag: {one_line(err)}') from None
    return reader


def read_human_bag(path: PathLike, *, warn: bool = True) -> HumanRecording:
    """Read a human bag (directory, ``.mcap`` or ``.db3``; either storage).

    Raises ``FileNotFoundError`` for a missing path and :class:`HumanBagError`
    (one line naming the bag) for anything else that makes it unusable: not a
    bag, truncated or corrupt, empty, ``/human/joint_states`` of another type
    or with bad messages. A bag without ``/human/robot_description`` is read
    (``urdf`` None: the default human model applies); with ``warn`` that is
    logged once, on the ``hmp_ros.bag_io`` logger.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f'human bag not found: {path}')
    reader = _open(path)
    stamps, rows, urdf = [], [], None
    try:
        topics = {c.topic: c.msgtype for c in reader.connections}
        if not topics:
            raise HumanBagError(f'{path}: empty bag (no topics, no messages)')
        found_type = topics.get(JOINT_STATES_TOPIC)
        if found_type is not None and found_type != JOINT_STATE_TYPE:
            raise HumanBagError(f'{path}: {JOINT_STATES_TOPIC} has type {found_type}, '
                                f'expected {JOINT_STATE_TYPE}')
        if found_type is None:
            found = ', '.join(f'{t} [{m}]' for t, m in sorted(topics.items()))
            raise HumanBagError(
                f'{path}: no {JOINT_STATES_TOPIC} topic of type {JOINT_STATE_TYPE} '
                f'(topics found: {found})'
            )
        wanted = [c for c in reader.connections if c.topic == JOINT_STATES_TOPIC
                  or (c.topic == ROBOT_DESCRIPTION_TOPIC and c.msgtype == STRING_TYPE)]
        try:
            for conn, logtime, raw in reader.messages(connections=wanted):
                msg = reader.deserialize(raw, conn.msgtype)
                if conn.topic == ROBOT_DESCRIPTION_TOPIC:
                    if urdf is None:  # the first description is the recording's
                        urdf = msg.data
                    continue
                try:
                    stamp, row = joint_state_to_array(msg, STATE_NAMES)
                except ValueError as err:
                    raise HumanBagError(
                        f'{path}: bad {JOINT_STATES_TOPIC} message #{len(stamps)} '
                        f'(logged at {logtime} ns): {one_line(err)}'
                    ) from None
                stamps.append(stamp)
                rows.append(row)
        except HumanBagError:
            raise
        except Exception as err:  # noqa: BLE001 - any failure to parse the bytes is a bad file
            # rosbags checks no checksums and raises whatever its parser hits
            # (its own errors, struct/Unicode/Overflow, sqlite corruption).
            raise HumanBagError(f'{path}: corrupt or truncated bag (after {len(stamps)} '
                                f'{JOINT_STATES_TOPIC} messages): {type(err).__name__}: '
                                f'{one_line(err)}') from None
    finally:
        reader.close()
    if not stamps:
        raise HumanBagError(f'{path}: {JOINT_STATES_TOPIC} has no messages')
    # rosbags verifies no checksums; a damaged index silently skips messages.
    indexed = sum(c.msgcount for c in wanted if c.topic == JOINT_STATES_TOPIC)
    if indexed != len(stamps):
        raise HumanBagError(f'{path}: corrupt bag: its index lists {indexed} '
                            f'{JOINT_STATES_TOPIC} messages but {len(stamps)} were read')
    stamps_arr = np.asarray(stamps, dtype=np.int64)
    # Header stamps, not log times, define the motion; recorders may log out of order.
    order = np.argsort(stamps_arr, kind='stable')
    stamps_arr = stamps_arr[order]
    repeated = np.flatnonzero(np.diff(stamps_arr) == 0)
    if repeated.size:
        # Two states at one instant make no motion (and no replay schedule).
        raise HumanBagError(f'{path}: {repeated.size} {JOINT_STATES_TOPIC} messages repeat an '
                            f'earlier header stamp (first: {stamps_arr[repeated[0]]} ns); a '
                            f'recording needs one state per stamp')
    if urdf is None and warn:
        logger.warning(default_model_warning(path))
    return HumanRecording(
        stamps_ns=stamps_arr,
        states=np.stack(rows)[order].astype(np.float64),
        urdf=urdf,
        path=path,
    )

"""Motion data: load bags, BVH files and the shared archives; split; window.

Every input becomes a :class:`Motion` (one subject, states at a fixed rate).
BVH files are retargeted once and cached as plain ``.npz`` arrays (no
pickles) keyed by the file's size, modification time and the converter
version; the ``.tar.xz`` archives of ``shared/data`` are extracted into the
cache once.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import re
import sys
import tarfile
from pathlib import Path
from typing import Iterable, List, Optional, Sequence, Tuple

import numpy as np

from . import state as state_layout
from .kinematics import HumanModel
from .skeleton import JOINT_NAMES

# Bump when the retargeting changes, so cached conversions are redone.
CONVERTER_VERSION = 2
DEFAULT_RATE = 30.0
TEST_FRACTION = 0.1
_BAG_SUFFIXES = ('.mcap', '.db3')
_NAME_PATTERN = re.compile(r'^dataset-2_(?P<content>[a-z-]+)_(?P<style>[a-z]+)_(?P<id>\d+)$')


@dataclasses.dataclass
class Motion:
    name: str
    content: str
    source: str
    rate: float
    states: np.ndarray            # (N, 66) URDF joint values
    model: HumanModel
    _expmap: Optional[np.ndarray] = dataclasses.field(default=None, repr=False)

    def __len__(self) -> int:
        return len(self.states)

    @property
    def expmap(self) -> np.ndarray:
        """(N, 66) exp-map states, continuous in time."""
        if self._expmap is None:
            self._expmap = state_layout.urdf_to_expmap(self.states, time_axis=0)
        return self._expmap

    @property
    def is_test(self) -> bool:
        return is_test_file(self.name)


class DataError(ValueError):
    """Input data that cannot be loaded (the message names the file)."""


def default_cache_dir() -> Path:
    root = os.environ.get('HMP_CACHE_DIR')
    if root:
        return Path(root)
    return Path(os.environ.get('XDG_CACHE_HOME', Path.home() / '.cache')) / 'hmp_ros'


def content_of(name: str) -> str:
    """Motion content from a file name (``dataset-2_<content>_<style>_<id>``)."""
    match = _NAME_PATTERN.match(name)
    if match:
        return match.group('content')
    if 'synth' in name:
        return 'synthetic'
    return 'unknown'


def style_of(name: str) -> str:
    """Capture style from a file name (``dataset-2_<content>_<style>_<id>``), else 'unknown'."""
    match = _NAME_PATTERN.match(name)
    return match.group('style') if match else 'unknown'


def is_test_file(name: str) -> bool:
    """The deterministic test split: a stable hash of the file name.

    A file is in the test split when the first 32 bits of SHA-1 of its name
    fall in the lowest 10 %. That is about 10 % of every content, and a
    file's side never depends on which other files were loaded, so a model
    trained on any subset never saw a test file.
    """
    digest = hashlib.sha1(name.encode('utf-8')).digest()
    return int.from_bytes(digest[:4], 'big') < TEST_FRACTION * 2 ** 32


def split_motions(motions: Sequence[Motion], split: str) -> List[Motion]:
    if split == 'all':
        return list(motions)
    if split not in ('train', 'test'):
        raise ValueError(f"split must be 'train', 'test' or 'all', not {split!r}")
    want_test = split == 'test'
    return [m for m in motions if m.is_test == want_test]


def validation_split(motions: Sequence[Motion], fraction: float = 0.1
                     ) -> Tuple[List[Motion], List[Motion]]:
    """Held-out part of the training files (by file, deterministic, salted
    differently from the test split)."""
    def held_out(m: Motion) -> bool:
        digest = hashlib.sha1(('validation:' + m.name).encode('utf-8')).digest()
        return int.from_bytes(digest[:4], 'big') < fraction * 2 ** 32
    train = [m for m in motions if not held_out(m)]
    val = [m for m in motions if held_out(m)]
    return train, val


# ------------------------------------------------------------------ finding files
def _is_bag_dir(path: Path) -> bool:
    return path.is_dir() and (path / 'metadata.yaml').exists()


def _extract_archive(archive: Path, cache_dir: Path) -> Path:
    stat = archive.stat()
    key = hashlib.sha1(f'{archive.resolve()}:{stat.st_size}:{int(stat.st_mtime)}'.encode()).hexdigest()[:12]
    target = cache_dir / 'archives' / f'{archive.name.split(".")[0]}-{key}'
    done = target / '.complete'
    if not done.exists():
        target.mkdir(parents=True, exist_ok=True)
        print(f'extracting {archive.name} into {target}', file=sys.stderr)
        with tarfile.open(archive, 'r:*') as tar:
            # The 'data' filter refuses absolute paths, links out of the tree
            # and device files: an archive cannot write outside the cache.
            tar.extractall(target, filter='data')
        done.write_text('ok\n')
    return target


def expand_paths(paths: Iterable[os.PathLike | str], cache_dir: Optional[Path] = None
                 ) -> List[Path]:
    """Bags and BVH files named by ``paths`` (files, directories, archives)."""
    cache_dir = Path(cache_dir) if cache_dir else default_cache_dir()
    found: List[Path] = []
    for raw in paths:
        path = Path(raw)
        if not path.exists():
            raise DataError(f'{path}: no such file or directory')
        if path.is_file() and path.name.endswith(('.tar.xz', '.tar.gz', '.tar', '.tgz')):
            found.extend(expand_paths([_extract_archive(path, cache_dir)], cache_dir))
        elif _is_bag_dir(path) or (path.is_file() and path.suffix in _BAG_SUFFIXES + ('.bvh',)):
            found.append(path)
        elif path.is_dir():
            children = sorted(path.iterdir())
            archives = [c for c in children if c.name.endswith(('.tar.xz', '.tar.gz'))]
            rest = [c for c in children if c not in archives and not c.name.startswith('.')]
            found.extend(expand_paths(archives, cache_dir))
            for child in rest:
                if child.is_dir() or child.suffix in _BAG_SUFFIXES + ('.bvh',):
                    found.extend(expand_paths([child], cache_dir))
        else:
            raise DataError(f'{path}: not a bag, BVH file, directory or archive')
    return found


# ---------------------------------------------------------------------- loading
def _cache_file(path: Path, cache_dir: Path) -> Path:
    stat = path.stat()
    key = hashlib.sha1(f'{path.resolve()}:{stat.st_size}:{stat.st_mtime_ns}:'
                       f'{CONVERTER_VERSION}'.encode()).hexdigest()[:16]
    return cache_dir / 'converted' / f'{path.stem}-{key}.npz'


def _load_bvh(path: Path, cache_dir: Path, rate: float) -> Motion:
    from .bvh import read_bvh
    from .retarget import resample, retarget

    cached = _cache_file(path, cache_dir)
    if cached.exists():
        with np.load(cached, allow_pickle=False) as data:
            states, offsets, clip_rate = data['states'], data['offsets'], float(data['rate'])
        model = HumanModel(dict(zip(JOINT_NAMES, offsets)), name=path.stem)
    else:
        result = retarget(read_bvh(path), subject=path.stem)
        states, clip_rate, model = result.states, result.rate, result.model
        if abs(clip_rate - rate) > 1e-3:
            states, _ = resample(states, result.times, rate)
            clip_rate = rate
        cached.parent.mkdir(parents=True, exist_ok=True)
        # A name of its own per process: two runs may convert the same file at once.
        tmp = cached.with_name(f'{cached.stem}.{os.getpid()}.tmp.npz')
        np.savez(tmp, states=states, offsets=model.offset_array, rate=clip_rate)
        os.replace(tmp, cached)
    return Motion(path.stem, content_of(path.stem), str(path), clip_rate, states, model)


def _load_bag(path: Path, rate: float) -> Motion:
    from .bag_io import read_human_bag
    from .retarget import resample

    recording = read_human_bag(path)
    model = (HumanModel.from_urdf_string(recording.urdf) if recording.urdf
             else HumanModel.default())
    times = (recording.stamps_ns - recording.stamps_ns[0]) * 1e-9
    states = recording.states
    if len(times) > 1:
        bag_rate = (len(times) - 1) / max(times[-1], 1e-9)
        if abs(bag_rate - rate) > 0.01 * rate:
            states, _ = resample(states, times, rate)
    name = path.stem if path.is_file() else path.name
    return Motion(name, content_of(name), str(path), rate, states, model)


def load_motions(paths: Iterable[os.PathLike | str], cache_dir: Optional[os.PathLike] = None,
                 progress: bool = True, rate: float = DEFAULT_RATE,
                 split: Optional[str] = None) -> List[Motion]:
    """Load every motion named by ``paths``, resampled to ``rate`` Hz.

    ``split`` ('train', 'test', 'all') filters by file name before any file
    is converted, so scoring the test split converts only test files.
    """
    cache = Path(cache_dir) if cache_dir else default_cache_dir()
    files = expand_paths(paths, cache)
    if split is not None and split != 'all':
        if split not in ('train', 'test'):
            raise ValueError(f"split must be 'train', 'test' or 'all', not {split!r}")
        files = [f for f in files if is_test_file(f.stem if f.is_file() else f.name)
                 == (split == 'test')]
    iterator: Iterable[Path] = files
    if progress and len(files) > 1:
        from tqdm import tqdm
        iterator = tqdm(files, desc='loading motions', unit='file', file=sys.stderr,
                        leave=False)
    motions = []
    for path in iterator:
        try:
            if path.suffix == '.bvh':
                motions.append(_load_bvh(path, cache, rate))
            else:
                motions.append(_load_bag(path, rate))
        except (ValueError, OSError, KeyError) as exc:
            raise DataError(f'{path}: {exc}') if str(path) not in str(exc) else DataError(str(exc))
    return motions


def scoring_motions(paths: Iterable[os.PathLike | str], style: Optional[str] = None,
                    progress: bool = True, cache_dir: Optional[os.PathLike] = None
                    ) -> List[Motion]:
    """The clips a model is scored on: the test split, or with ``style`` the
    training-split clips of that style (what a leave-one-style-out fold held
    out). A style without clips raises DataError."""
    if style is None:
        return load_motions(paths, cache_dir, progress, split='test')
    motions = [m for m in load_motions(paths, cache_dir, progress, split='train')
               if style_of(m.name) == style]
    if not motions:
        raise DataError(f'no training-split clips of style {style!r}')
    return motions


# ---------------------------------------------------------------------- windows
def pad_start(sequence: np.ndarray, length: int) -> np.ndarray:
    """Hold the first frame so the sequence has at least ``length`` frames."""
    if len(sequence) >= length:
        return sequence
    pad = np.repeat(sequence[:1], length - len(sequence), axis=0)
    return np.concatenate((pad, sequence), axis=0)


def starts_at_rest(motion: Motion, speed: float = 0.8, frames: int = 3) -> bool:
    """True when no key point moves faster than ``speed`` m/s over the first frames.

    0.8 m/s keeps the raise clips of the shared data (median 0.6 m/s: the
    capture starts just before the hand moves) and leaves out walking ones
    (at least 1.5 m/s), which start mid-stride and must not be held still.
    """
    if len(motion) < frames + 1:
        return False
    points = motion.model.key_points(motion.states[:frames + 1])
    return float(np.linalg.norm(np.diff(points, axis=0), axis=-1).max()) * motion.rate < speed


def window_starts(length: int, window: int, stride: int) -> List[int]:
    return list(range(0, length - window + 1, stride))


def make_windows(motions: Sequence[Motion], observed: int = 30, predicted: int = 30,
                 stride: int = 5, pad: bool = False, return_index: bool = False,
                 dtype=np.float32, still_start: int = 0):
    """Exp-map windows (W, observed + predicted, 66), float32 by default.

    ``pad`` holds the first frame of clips shorter than a window (the person
    standing still before the clip starts). ``still_start`` prepends that
    many held first frames to every clip that starts at rest
    (:func:`starts_at_rest`), so windows also observe the person standing
    before the motion sets in, as the reaching experiment does. With
    ``return_index`` also the (motion index, start frame) of each window,
    start relative to the padded clip.
    """
    size = observed + predicted
    windows, index = [], []
    for i, motion in enumerate(motions):
        seq = motion.expmap
        if still_start > 0 and starts_at_rest(motion):
            seq = pad_start(seq, len(seq) + still_start)
        if pad:
            seq = pad_start(seq, size)
        for start in window_starts(len(seq), size, stride):
            windows.append(seq[start:start + size])
            index.append((i, start))
    if not windows:
        out = np.zeros((0, size, 66), dtype=dtype)
    else:
        out = np.stack(windows).astype(dtype)
    if return_index:
        return out, np.asarray(index, dtype=np.int64).reshape(-1, 2)
    return out

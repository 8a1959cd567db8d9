"""Access to the real motion capture in ``../shared`` for tests.

Clips are extracted from the archives into a temporary directory, never
into the work tree. Without the shared data the tests that need it are
skipped, unless ``HMP_REQUIRE_SHARED_DATA=1`` or ``CI=true``, where they fail.
"""

from __future__ import annotations

import functools
import hashlib
import os
import tarfile
from pathlib import Path
from typing import List

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get('HMP_SHARED_DATA',
                                  REPO_ROOT.parent / 'shared' / 'data' / 'bandai-namco-2'))
CONTENTS = ('walk', 'walk-turn-left', 'walk-turn-right', 'raise-up-right-hand',
            'raise-up-left-hand', 'raise-up-both-hands', 'wave-both-hands')


def require_shared_data() -> Path:
    if not (SHARED_DATA / 'walk.tar.xz').exists():
        message = f'shared motion data not found at {SHARED_DATA}'
        if os.environ.get('HMP_REQUIRE_SHARED_DATA') == '1' or os.environ.get('CI') == 'true':
            pytest.fail(message)
        pytest.skip(message)
    return SHARED_DATA


@functools.lru_cache(maxsize=None)
def archive_members(content: str) -> tuple:
    with tarfile.open(require_shared_data() / f'{content}.tar.xz') as tar:
        return tuple(sorted(n for n in tar.getnames() if n.endswith('.bvh')))


def extract(content: str, names: List[str], target: Path) -> List[Path]:
    """Extract the named members (paths inside the archive) of one content."""
    target.mkdir(parents=True, exist_ok=True)
    wanted = set(names)
    with tarfile.open(require_shared_data() / f'{content}.tar.xz') as tar:
        members = [m for m in tar.getmembers() if m.name in wanted]
        tar.extractall(target, members=members, filter='data')
    return [target / n for n in names]


def stable_pick(names: List[str], count: int, salt: str) -> List[str]:
    """``count`` names chosen by a stable hash (not the first ones in order)."""
    return sorted(names, key=lambda n: hashlib.sha1((salt + n).encode()).hexdigest())[:count]

"""The bags shipped in ``bags/``: real test-split walking clips (see bags/README.md).

They let the demo and the tests replay real motion capture without
``../shared``. Found in the source tree or an installed
``share/hmp_ros/bags`` (the roots of :func:`hmp_ros.resources.share_dirs`).
"""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

from .dataset import content_of
from .resources import share_dirs

WALKING_CONTENTS = ('walk', 'walk-turn-left', 'walk-turn-right')
BAG_SUFFIX = '.mcap'


def shipped_bags_dir() -> Optional[Path]:
    """The first ``bags/`` folder of the package's share roots, or None."""
    for root in share_dirs():
        if (root / 'bags').is_dir():
            return root / 'bags'
    return None


def shipped_walking_bags(contents=WALKING_CONTENTS) -> List[Path]:
    """The shipped dataset bags of the walking contents, straight walks first,
    then by name; empty if none is installed."""
    folder = shipped_bags_dir()
    if folder is None:
        return []
    found = [p for p in folder.iterdir()
             if p.is_file() and p.suffix == BAG_SUFFIX and content_of(p.stem) in contents]
    order = {content: i for i, content in enumerate(contents)}
    return sorted(found, key=lambda p: (order[content_of(p.stem)], p.name))

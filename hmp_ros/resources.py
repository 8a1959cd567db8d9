"""Locate the package's data files (``config/``, ``bags/``) wherever it runs.

The same files are found in a source checkout (including ``pip install -e``),
in a pip-installed wheel (data_files under ``<prefix>/share/hmp_ros``) and in
a colcon/ament install (``install/hmp_ros/share/hmp_ros``).
"""

from __future__ import annotations

import sys
from pathlib import Path, PurePosixPath
from typing import List

PACKAGE = 'hmp_ros'
_SOURCE_ROOT = Path(__file__).resolve().parent.parent


def share_dirs() -> List[Path]:
    """Candidate roots holding ``config/``, ``bags/`` etc., most specific first."""
    roots: List[Path] = []
    # (a) A source tree: the package sits next to package.xml.
    if (_SOURCE_ROOT / 'package.xml').is_file():
        roots.append(_SOURCE_ROOT)
    # (b) A prefix install: <prefix>/lib/pythonX.Y/site-packages/hmp_ros ->
    # <prefix>/share/hmp_ros (colcon's per-package prefix, or a venv).
    if _SOURCE_ROOT.name in ('site-packages', 'dist-packages'):
        roots.append(_SOURCE_ROOT.parents[2] / 'share' / PACKAGE)
    roots.append(Path(sys.prefix) / 'share' / PACKAGE)
    # (c) The ament index (a sourced ROS workspace).
    try:
        from ament_index_python.packages import get_package_share_directory

        roots.append(Path(get_package_share_directory(PACKAGE)))
    except Exception:  # not importable, or hmp_ros not in the index
        pass
    unique: List[Path] = []
    for root in roots:
        if root not in unique:
            unique.append(root)
    return unique


def _find(kind: str, name: str) -> Path:
    rel = PurePosixPath(name)
    if not name or rel.is_absolute() or '..' in rel.parts:
        raise ValueError(f'{kind} name must be a relative path inside {kind}/, got {name!r}')
    tried = [root / kind / rel for root in share_dirs()]
    for candidate in tried:
        if candidate.exists():
            return candidate
    where = '\n  '.join(str(p) for p in tried)
    raise FileNotFoundError(f'{kind}/{name} of {PACKAGE} not found; looked in:\n  {where}')


def config_path(name: str) -> Path:
    """Path of ``config/<name>`` (e.g. ``'model.yaml'``)."""
    return _find('config', name)


def bags_path(name: str) -> Path:
    """Path of ``bags/<name>`` (a bag file or rosbag2 directory)."""
    return _find('bags', name)


def models_path(name: str) -> Path:
    """Path of ``models/<name>`` (a shipped checkpoint)."""
    return _find('models', name)

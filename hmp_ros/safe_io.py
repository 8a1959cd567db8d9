"""Reading untrusted files and writing outputs so that a failure leaves nothing.

Shared by the loaders (bags, YAML) and the writers of reports:

* :func:`one_line` makes any error text fit the one-line error contract of
  the commands and nodes;
* :func:`load_yaml` parses with ``yaml.safe_load`` (no Python tags, no code)
  and refuses duplicate keys, which ``safe_load`` silently resolves to the
  last one (a config edited twice would keep the wrong value unseen);
* :func:`staged_directory` lets a writer fill a hidden sibling directory
  and moves its files into place only when all of them were written.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import tempfile
from pathlib import Path
from typing import Any, Iterator, List, Union

import yaml

PathLike = Union[str, os.PathLike]


def one_line(text: Any) -> str:
    """``text`` with every run of whitespace (newlines included) as one space."""
    return re.sub(r'\s+', ' ', str(text)).strip()


class YamlFileError(ValueError):
    """A YAML document that cannot be parsed (the message names the file)."""


def _mark(problem: yaml.MarkedYAMLError) -> str:
    mark = problem.problem_mark or problem.context_mark
    return f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''


def _duplicate_key(node: yaml.Node, path: str = ''):
    """The first duplicated mapping key under ``node``: (dotted key, line) or None."""
    if isinstance(node, yaml.MappingNode):
        seen = set()
        for key, value in node.value:
            name = key.value if isinstance(key, yaml.ScalarNode) else None
            dotted = f'{path}.{name}' if path else str(name)
            if name is not None and name in seen:
                return dotted, key.start_mark.line + 1
            seen.add(name)
            found = _duplicate_key(value, dotted)
            if found:
                return found
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            found = _duplicate_key(item, f'{path}[{i}]')
            if found:
                return found
    return None


def load_yaml(text: str, source: str) -> Any:
    """Parse ``text`` with ``yaml.safe_load``; errors are one line naming ``source``."""
    try:
        data = yaml.safe_load(text)
        # Composing builds plain nodes only (no objects), so this second pass is as safe.
        duplicate = _duplicate_key(yaml.compose(text, Loader=yaml.SafeLoader))
    except yaml.MarkedYAMLError as exc:
        raise YamlFileError(f'{source}: not valid YAML{_mark(exc)}: '
                            f'{one_line(exc.problem or exc.context)}') from None
    except yaml.YAMLError as exc:
        raise YamlFileError(f'{source}: not valid YAML: {one_line(exc)}') from None
    if duplicate:
        key, line = duplicate
        raise YamlFileError(f'{source}: duplicate key {key!r} at line {line}')
    return data


def _existing_ancestor(path: Path) -> Path:
    path = path.absolute()
    while not path.exists():
        path = path.parent
    return path


@contextlib.contextmanager
def staged_directory(out_dir: PathLike) -> Iterator[Path]:
    """Yield an empty hidden directory to write into; on a clean exit move its
    files into ``out_dir`` (created if needed; each file replaced atomically)
    and remove it. On an exception nothing reaches ``out_dir``: no directory
    is created and no file there is touched.

    The staging directory is made in the nearest existing ancestor of
    ``out_dir``, so the final moves stay on one file system (atomic renames).
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f'{out} exists and is not a directory')
    base = _existing_ancestor(out)
    staging = Path(tempfile.mkdtemp(prefix=f'.{out.name or "out"}.', suffix='.tmp', dir=base))
    try:
        yield staging
        publish_staged(staging, out)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def publish_staged(staging: Path, out: Path) -> List[Path]:
    """Move every file under ``staging`` to the same place under ``out``."""
    moved = []
    for src in sorted(p for p in staging.rglob('*') if p.is_file()):
        dst = out / src.relative_to(staging)
        dst.parent.mkdir(parents=True, exist_ok=True)
        os.replace(src, dst)
        moved.append(dst)
    return moved

"""Compile and load the native kernels (``*.c`` beside this file) at first use.

The kernels are plain C with no Python or torch headers, so any C compiler
builds them in about a second; the library is cached per source, compiler and
machine under ``$HMP_NATIVE_CACHE`` (default ``~/.cache/hmp_ros/native``) and
loaded with :mod:`ctypes`, which releases the GIL during each call.

Nothing here is required: without a compiler, with ``HMP_NO_NATIVE=1`` in the
environment, or when the build fails, :func:`load` returns None with the
reason in :func:`unavailable_reason`, and callers keep their torch path.
``HMP_NATIVE_PORTABLE=1`` builds without ``-march=native`` (the kernels'
plain C path on x86), e.g. for a cache folder shared by different machines.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Dict, Optional, Tuple

HERE = Path(__file__).resolve().parent
# -march=native: the library is built on the machine that runs it; where the
# compiler refuses it, the portable build follows.
FLAG_SETS = (('-O3', '-march=native'), ('-O3',))
_LOADED: Dict[str, Tuple[Optional[ctypes.CDLL], str]] = {}


def cache_dir() -> Path:
    env = os.environ.get('HMP_NATIVE_CACHE')
    return Path(env) if env else Path.home() / '.cache' / 'hmp_ros' / 'native'


def disabled() -> bool:
    return os.environ.get('HMP_NO_NATIVE', '') not in ('', '0')


def _compiler() -> Optional[str]:
    for name in (os.environ.get('CC') or '', 'cc', 'gcc', 'clang'):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def _version(compiler: str) -> str:
    try:
        out = subprocess.run([compiler, '--version'], capture_output=True, text=True, timeout=30)
        return out.stdout.splitlines()[0] if out.stdout else ''
    except (OSError, subprocess.SubprocessError):
        return ''


def _build(source: Path, compiler: str) -> Tuple[Optional[Path], str]:
    """The cached library of ``source``, built now if missing: (path, '') or (None, why)."""
    text = source.read_bytes()
    version = _version(compiler)
    errors = []
    portable = os.environ.get('HMP_NATIVE_PORTABLE', '') not in ('', '0')
    for flags in FLAG_SETS[-1:] if portable else FLAG_SETS:
        key = hashlib.sha256(b'\0'.join([text, compiler.encode(), version.encode(),
                                         ' '.join(flags).encode(), platform.machine().encode(),
                                         platform.node().encode()])).hexdigest()[:16]
        target = cache_dir() / f'{source.stem}-{key}.so'
        if target.is_file():
            return target, ''
        target.parent.mkdir(parents=True, exist_ok=True)
        # Built beside the target and renamed: a concurrent process never loads half a file.
        fd, tmp = tempfile.mkstemp(suffix='.so', dir=target.parent)
        os.close(fd)
        cmd = [compiler, *flags, '-shared', '-fPIC', '-o', tmp, str(source), '-lm']
        try:
            done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        except (OSError, subprocess.SubprocessError) as err:
            done = None
            errors.append(f'{" ".join(cmd)}: {err}')
        if done is not None and done.returncode == 0:
            os.replace(tmp, target)
            return target, ''
        if done is not None:
            errors.append(f'{" ".join(flags)}: {done.stderr.strip()[-500:]}')
        Path(tmp).unlink(missing_ok=True)
    return None, 'the C compiler failed: ' + ' | '.join(errors)


def load(name: str) -> Optional[ctypes.CDLL]:
    """The library built from ``<name>.c`` beside this module, or None (see
    :func:`unavailable_reason`). Built once per process and cached on disk."""
    if disabled():
        return None
    if name not in _LOADED:
        source = HERE / f'{name}.c'
        compiler = _compiler()
        if not source.is_file():
            _LOADED[name] = (None, f'{source} is missing')
        elif compiler is None:
            _LOADED[name] = (None, 'no C compiler (set CC, or install gcc)')
        else:
            try:
                path, why = _build(source, compiler)
            except OSError as err:       # e.g. a read-only cache folder
                path, why = None, f'cannot build in {cache_dir()}: {err}'
            lib = None
            if path is not None:
                try:
                    lib = ctypes.CDLL(str(path))
                except OSError as err:
                    why = f'cannot load {path}: {err}'
            _LOADED[name] = (lib, why)
    return _LOADED[name][0]


def unavailable_reason(name: str) -> str:
    """Why :func:`load` gave None for ``name`` ('' if it loaded or was not tried)."""
    if disabled():
        return 'HMP_NO_NATIVE is set'
    return _LOADED.get(name, (None, ''))[1]


def forget() -> None:
    """Drop the per-process memory of loaded libraries (tests)."""
    _LOADED.clear()

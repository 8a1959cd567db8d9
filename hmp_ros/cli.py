"""``hmp``: the command-line entry point.

Each subcommand lives in its own module under :mod:`hmp_ros.commands` with
``configure(parser)`` and ``run(args) -> int``; modules are imported only
when their command runs, so ``hmp --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path
from typing import List, Optional

COMMANDS = {
    'convert': ('hmp_ros.commands.convert', 'convert BVH motion capture into rosbag2 bags'),
    'synth': ('hmp_ros.commands.synth', 'write a procedural motion of the default human'),
    'evaluate': ('hmp_ros.commands.evaluate', "run one of the paper's experiments"),
    'train': ('hmp_ros.commands.train', 'train the human motion network'),
    'bench': ('hmp_ros.commands.bench', 'measure cycle times, solver quality and limits'),
}


class CommandError(Exception):
    """An expected failure: printed as one line, exit code 1."""


# Errors of bad input files that any command may meet (a bag, a checkpoint, a
# YAML file): printed as one line with exit code 1 like CommandError. Named,
# not imported, so that `hmp --help` loads none of them (torch, rosbags).
_INPUT_ERRORS = (
    ('hmp_ros.bag_io', 'HumanBagError'),
    ('hmp_ros.dataset', 'DataError'),
    ('hmp_ros.model.checkpoint', 'CheckpointError'),
    ('hmp_ros.optim.config', 'ConfigError'),
    ('hmp_ros.scene.loader', 'SceneError'),
    ('hmp_ros.safe_io', 'YamlFileError'),
    ('hmp_ros.bvh', 'BvhError'),
)


def _input_errors() -> tuple:
    """The classes of :data:`_INPUT_ERRORS` whose modules are loaded (only
    those can have raised), plus OSError (its message names the file)."""
    found = [getattr(sys.modules[module], name, None) for module, name in _INPUT_ERRORS
             if module in sys.modules]
    return (CommandError, OSError, *(c for c in found if isinstance(c, type)))


def _one_line(exc: BaseException) -> str:
    import re

    text = re.sub(r'\s+', ' ', str(exc)).strip()
    return text or type(exc).__name__


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='hmp', description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    sub.required = True
    for name, (module, help_text) in COMMANDS.items():
        cmd = sub.add_parser(name, help=help_text, description=help_text)
        cmd.set_defaults(_module=module)
        # Arguments are added lazily (below) so only the chosen module loads.
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if argv and argv[0] in COMMANDS:
        module = importlib.import_module(COMMANDS[argv[0]][0])
        sub_parser = parser._subparsers._group_actions[0].choices[argv[0]]
        module.configure(sub_parser)
    args = parser.parse_args(argv)
    module = importlib.import_module(args._module)
    created = _missing_dirs(getattr(args, 'out', None))
    code = 1
    try:
        code = int(module.run(args) or 0)
        return code
    except Exception as exc:
        if not isinstance(exc, _input_errors()):
            raise  # a bug, not a bad input: keep the traceback
        print(f'hmp {args.command}: error: {_one_line(exc)}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f'hmp {args.command}: interrupted', file=sys.stderr)
        code = 130
        return code
    finally:
        if code != 0:
            _remove_empty(created)


def _missing_dirs(out) -> List[Path]:
    """``out`` and its ancestors that do not exist yet, deepest first."""
    if out is None:
        return []
    missing = []
    for path in (Path(out).absolute(), *Path(out).absolute().parents):
        if path.exists() or path.is_symlink():
            break
        missing.append(path)
    return missing


def _remove_empty(dirs: List[Path]) -> None:
    """Remove the directories a failed command created and left empty: a
    failure leaves nothing behind, not even an empty --out."""
    for path in dirs:
        try:
            if path.is_dir() and not path.is_symlink() and not any(path.iterdir()):
                path.rmdir()
        except OSError:
            pass   # gone already, or not ours to remove


if __name__ == '__main__':
    # `python -m hmp_ros.cli` runs this file as __main__; the commands raise
    # hmp_ros.cli.CommandError, so run the main of that module, not this copy's.
    from hmp_ros.cli import main as _main
    sys.exit(_main())

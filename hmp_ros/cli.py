"""``hmp``: the command-line entry point.

Each subcommand lives in its own module under :mod:`hmp_ros.commands` with
``configure(parser)`` and ``run(args) -> int``; modules are imported only
when their command runs, so ``hmp --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys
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
    try:
        return int(module.run(args) or 0)
    except CommandError as exc:
        print(f'hmp {args.command}: error: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f'hmp {args.command}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())

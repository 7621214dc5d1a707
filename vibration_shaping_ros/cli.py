"""
`vibration-shaping`: plan, compare and study vibration-cancelling moves without ROS.

Each subcommand is a module of `vibration_shaping_ros.tools` with `add_arguments(parser)` and
`run_command(args, out)`; this file only dispatches (and imports just the command asked for).
Bad arguments print one line on standard error and exit with status 2; a refusal of the
command itself (RuntimeError) prints one line and exits with status 1.
"""
from __future__ import annotations

import argparse
from importlib import import_module
import sys
from typing import Optional, Sequence

from .tools.arguments import Parser, UsageError

COMMANDS = {
    'plan': 'sample one move',
    'compare': 'settle time and residual of methods',
    'bench': 'benchmarks of the core (and the ROS node)',
    'benchmark': 'settle time of every method on the benchmark cases',
    'figures': "draw the paper's figures as PNG files",
    'identify': 'modes of each joint from a recording of its free vibration',
    'tune': 'identify the modes of a running system and apply them',
    'identification-benchmark': 'accuracy of identify on synthetic free decays',
    'scheduling-benchmark': 'settle time of the methods on modes that change with the pose',
    'jtc-points': 'what a joint_trajectory_controller executes: uniform vs exact points',
    'synchronization': 'none vs time vs phase on one goal of an arm',
    'shape': 'shape a given joint trajectory (a MoveIt plan): path deviation, residual',
}
"""Subcommand -> one-line help; the module of that name in tools/ ('-' read '_') implements it."""


def build_parser(command: Optional[str] = None) -> argparse.ArgumentParser:
    """Build the parser; only `command`'s options are added (and its module imported)."""
    parser = Parser(prog='vibration-shaping', description=__doc__.strip().splitlines()[0])
    commands = parser.add_subparsers(dest='command', required=True, parser_class=Parser)
    for name, text in COMMANDS.items():
        subparser = commands.add_parser(name, help=text, description=text)
        if name == command:
            tool = import_module(f'{__package__}.tools.{name.replace("-", "_")}')
            tool.add_arguments(subparser)
            subparser.set_defaults(run=tool.run_command)
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point; returns the exit status (0 ok, 1 refused, 2 bad arguments)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    command = next((word for word in argv if not word.startswith('-')), None)
    try:
        args = build_parser(command).parse_args(argv)
        args.run(args, sys.stdout)
    except (UsageError, ValueError) as error:
        sys.stderr.write(f'vibration-shaping: error: {error}\n')
        return 2
    except RuntimeError as error:
        sys.stderr.write(f'vibration-shaping: {error}\n')
        return 1
    except BrokenPipeError:
        return 0
    return 0


if __name__ == '__main__':
    sys.exit(main())

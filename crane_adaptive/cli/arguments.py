"""
argparse types and the parser shared by the commands: one rule for counts and for paths.

Counts (cranes, trials, workers, seeds) are integers with a least value: :func:`positive_int`
(at least 1) or :func:`count` (at least 0). An input file (:func:`input_file`) must exist and be
a readable file; an output file (:func:`output_file`) must be in an existing folder: the
commands create the output folders they are asked for (``--out``, ``--plots``) and the default
``runs/``, and no other. A refused argument is one line on stderr (:class:`Parser`), exit
status 2.

The configuration's arguments are one block (:func:`add_configuration`) that every command
running the closed loop shares: ``--config FILE`` (repeatable, later files win, as
``--params-file`` in ROS) and ``--set NAME=VALUE`` (repeatable); :func:`configuration` reads
them.
"""

import argparse
import os
from pathlib import Path
import sys
from typing import Sequence

from ..core.config import load_configs, parse_assignment

OUTPUTS = Path('runs')  # the default outputs' folder, created when a default needs it


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line: ``prog: error: ... (see --help)``."""

    def error(self, message: str):
        """Print one line and exit with status 2 (argparse's own prints the usage first)."""
        self.exit(2, f'{self.prog}: error: {message} (see {self.prog} --help)\n')


def refuse(prog: str, message: str):
    """Refuse the command line with one line (as :class:`Parser` does), exit status 2."""
    print(f'{prog}: error: {message}', file=sys.stderr)
    raise SystemExit(2)


def _integer(text: str, least: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not an integer')
    if value < least:
        raise argparse.ArgumentTypeError(f'{text!r} must be at least {least}')
    return value


def positive_int(text: str) -> int:
    """Parse an integer of at least 1 (an argparse type)."""
    return _integer(text, 1)


def count(text: str) -> int:
    """Parse an integer of at least 0: a count that may be none, or a seed (an argparse type)."""
    return _integer(text, 0)


def positive_float(text: str) -> float:
    """Parse a positive, finite number (an argparse type)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number')
    if not value > 0.0 or value == float('inf'):
        raise argparse.ArgumentTypeError(f'{text!r} must be a positive, finite number')
    return value


def input_file(text: str) -> Path:
    """Parse the path of a file to read: it must exist and be readable (an argparse type)."""
    path = Path(text)
    if not path.exists():
        raise argparse.ArgumentTypeError(f'{text}: no such file')
    if not path.is_file():
        raise argparse.ArgumentTypeError(f'{text}: not a file')
    if not os.access(path, os.R_OK):
        raise argparse.ArgumentTypeError(f'{text}: not readable')
    return path


def output_file(text: str) -> Path:
    """Parse the path of a file to write: its folder must exist (an argparse type)."""
    path = Path(text)
    check_folder(path)
    return path


def check_folder(path: Path) -> None:
    """Raise ArgumentTypeError unless the folder of output file ``path`` exists."""
    folder = path.parent
    if not folder.is_dir():
        raise argparse.ArgumentTypeError(f'{path}: the folder {folder} does not exist '
                                         f'(create it first)')
    if path.is_dir():
        raise argparse.ArgumentTypeError(f'{path}: is a folder, not a file')


def add_configuration(parser: argparse.ArgumentParser, base: str = 'config/paper.yaml',
                      assignments: str = 'override a parameter') -> None:
    """
    Add ``--config FILE`` (repeatable; later files win) and ``--set NAME=VALUE`` (repeatable).

    ``base`` is what the configuration is without a --config; ``assignments`` says what a
    --set does in the command.
    """
    parser.add_argument('--config', type=input_file, action='append', default=[],
                        metavar='FILE', help=f'ROS 2 params file (default: {base}); '
                        f'repeatable: the later files win, as --params-file does in ROS')
    parser.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                        dest='assignments', help=f'{assignments}, e.g. controller.window=40 '
                        f'(a YAML value; repeatable, the last wins)')


def configuration(arguments, base: Sequence[Path] = ()) -> tuple:
    """
    Return the configuration of the --config files (else ``base``, else the paper's).

    And the --set assignments as a dict, which the command applies (:func:`add_configuration`).
    """
    config = load_configs(list(arguments.config) or list(base))
    return config, dict(parse_assignment(text) for text in arguments.assignments)


def configuration_name(arguments, default: str = 'paper') -> str:
    """Name the configuration of a command by its --config files' stems ('paper' if none)."""
    return '+'.join(path.stem for path in arguments.config) or default

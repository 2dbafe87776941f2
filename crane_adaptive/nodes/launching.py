"""
What the launch files (launch/*.launch.py) check before they start a node, and how they end.

A wrong argument is refused in the launch's OpaqueFunction with one line, before any node
starts: an argument the launch file does not declare (with the nearest it does), a params file
that is missing or that a node would refuse (:mod:`.ros_arguments`), a value the nodes would
refuse (``duration:=-5``, ``controller_kind:=foo``, a params file's value of the wrong type).
``ros2 launch`` prints it as ``[ERROR] [launch]: Caught exception in launch ...: <the line>``
and exits with status 1. A node
that exits with a non-zero status ends the launch the same way (:func:`end_on_failure`),
instead of leaving the others waiting for it.

The launch arguments checked are those of ``ros2 launch`` (the context's ``argv``): a launch
file that includes one of these passes its own arguments there too, and would have them refused.
Only the functions that build launch actions import ``launch``.
"""

from typing import Callable, Sequence

from .ros_arguments import check_parameter_values, check_ros_arguments, params_file_values
from ..core.config import ConfigError, read_yaml, unknown_name


class LaunchArgumentError(RuntimeError):
    """A launch argument is refused; the message is one line naming it."""


def refuse_launch_arguments(argv: Sequence[str], declared: Sequence[str]) -> None:
    """Refuse an argument ``NAME:=VALUE`` of ``argv`` whose name the launch does not declare."""
    for item in argv:
        name, separator, _ = item.partition(':=')
        if separator and name not in declared:
            raise LaunchArgumentError(unknown_name(name, declared, 'launch argument'))


def launch_number(name: str, text: str, kind: Callable = float):
    """Parse the number of launch argument ``name``; refused with one line if it is none."""
    try:
        return kind(text)
    except ValueError:
        raise LaunchArgumentError(f'{name}:={text} is not '
                                  f'{"an integer" if kind is int else "a number"}') from None


def check_launch_parameters(params_files, values: dict) -> None:
    """Refuse a params file or a parameter value the nodes would refuse, with one line."""
    files = [params_files] if isinstance(params_files, str) else list(params_files)
    given: dict = {}
    try:
        for path in files:
            check_ros_arguments(['--ros-args', '--params-file', path])
            given.update(params_file_values(read_yaml(path, 'params file'), path))
        check_parameter_values({**given, **values})
    except ConfigError as error:
        raise LaunchArgumentError(str(error)) from None


def end_on_failure(actions: Sequence) -> list:
    """Event handlers: when one of ``actions`` (processes) exits non-zero, the launch fails."""
    from launch.actions import RegisterEventHandler
    from launch.event_handlers import OnProcessExit

    def exited(event, context) -> None:
        if event.returncode != 0:
            raise LaunchArgumentError(f'{event.action.name} exited with status '
                                      f'{event.returncode}')

    return [RegisterEventHandler(OnProcessExit(target_action=action, on_exit=exited))
            for action in actions]

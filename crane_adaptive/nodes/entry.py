"""
The console scripts' entry points: take over SIGINT and SIGTERM first, then import the node.

Importing rclpy and the nodes takes about half a second. A Ctrl-C in that time would raise
KeyboardInterrupt in the middle of an import (a traceback, a non-zero exit); so the signal
handlers of :mod:`.signals` are installed before anything heavy is imported, and a signal
that came during start-up makes the executable stop cleanly as soon as it can.

Once ``main`` has returned, stop signals are ignored: Python's finalization (which takes a
while after rclpy) resets every handler it knows to the default, so a second Ctrl-C then
would kill the process with status -2 instead of letting it exit with its own.

And the process ends with that status within FINALIZATION_LIMIT s of ``main``'s return, even if
Python's finalization hangs: it destroys what is left of rclpy (objects frozen out of the
garbage collector at start-up, runtime.quiet_garbage_collector) after it has unloaded
faulthandler, so neither the teardown's timer nor faulthandler's last resort covers it. CI saw
that twice in 140 signal trials: a controller that had sent its safe command and returned
from ``main`` did not end in 20 s, with no faulthandler dump.
"""

from .runtime import end_process_after
from .signals import ignore_stop_signals, install_stop_signals

FINALIZATION_LIMIT = 2.0  # s; Python's own finalization takes about 0.1 s here


def _run(module: str) -> int:
    signals = install_stop_signals()
    from importlib import import_module
    status = 1  # what Python exits with after an exception out of main
    try:
        status = refuse_arguments(module.lstrip('.'))
        if not status:
            status = import_module(module, __package__).main(signals=signals)
        return status
    finally:
        ignore_stop_signals()
        end_process_after(FINALIZATION_LIMIT, status)  # not disarmed: the process is ending


def refuse_arguments(program: str) -> int:
    """
    Check the process's ``--ros-args`` (:mod:`.ros_arguments`) before rclpy reads them.

    Return 0 if they are accepted; else print one line naming the file or the parameter and
    return 2, the status of invalid parameters.
    """
    import sys

    from .ros_arguments import check_ros_arguments
    from ..core.config import ConfigError

    try:
        check_ros_arguments(sys.argv)
    except ConfigError as error:
        print(f'{program}: {error}', file=sys.stderr)
        return 2
    return 0


def plant() -> int:
    """``ros2 run crane_adaptive plant``."""
    return _run('.plant')


def controller() -> int:
    """``ros2 run crane_adaptive controller``."""
    return _run('.controller')


def reference() -> int:
    """``ros2 run crane_adaptive reference``."""
    return _run('.reference')


def recorder() -> int:
    """``ros2 run crane_adaptive recorder``."""
    return _run('.recorder')


def bringup() -> int:
    """``ros2 run crane_adaptive bringup``."""
    return _run('.bringup')


def visualizer() -> int:
    """``ros2 run crane_adaptive visualizer``."""
    return _run('.visualizer')

"""
The console scripts' entry points: take over SIGINT and SIGTERM first, then import the node.

Importing rclpy and the nodes takes about half a second. A Ctrl-C in that time would raise
KeyboardInterrupt in the middle of an import (a traceback, a non-zero exit); so the signal
handlers of :mod:`.signals` are installed before anything heavy is imported, and a signal
that came during start-up makes the executable stop cleanly as soon as it can.

Once ``main`` has returned, stop signals are ignored: Python's finalization (which takes a
while after rclpy) resets every handler it knows to the default, so a second Ctrl-C then
would kill the process with status -2 instead of letting it exit with its own.
"""

from .signals import ignore_stop_signals, install_stop_signals


def _run(module: str) -> int:
    signals = install_stop_signals()
    from importlib import import_module
    try:
        return import_module(module, __package__).main(signals=signals)
    finally:
        ignore_stop_signals()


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

"""
SIGINT and SIGTERM as a request to stop, never as an exception.

rclpy's own handlers shut the context down from inside the signal and then raise
KeyboardInterrupt wherever Python happens to be. Both are wrong for a controller: a shut-down
context can no longer publish the safe command, and a KeyboardInterrupt raised inside a callback
that C++ called (the EventsExecutor) aborts the process (``terminate called after throwing an
instance of 'pybind11::error_already_set'``). So the executables initialise rclpy with
``SignalHandlerOptions.NO`` and install these handlers instead: a signal only records itself;
the spin loop sees it within one slice, sends the safe command, and shuts down in order. A
second signal (``ros2 launch`` forwards the terminal's Ctrl-C once more) changes nothing.

No rclpy import here: the handlers are installed before rclpy is imported.
"""

import faulthandler
import signal
from typing import List, Optional

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
# s from the first stop signal to the end of the process at the latest: a brake stop (10 s at
# most, core/loop.py BRAKE_STOP_LIMIT), the delivery of its last command, the shutdown.
EXIT_LIMIT = 15.0


class StopSignals:
    """Records SIGINT / SIGTERM; ``requested`` once one has come."""

    def __init__(self) -> None:
        self.received: List[int] = []

    @property
    def requested(self) -> bool:
        """Tell whether a stop signal has come."""
        return bool(self.received)

    @property
    def names(self) -> str:
        """Name the signals received, e.g. 'SIGINT, SIGINT'."""
        return ', '.join(signal.Signals(number).name for number in self.received)

    def install(self) -> 'StopSignals':
        """Install the handlers for SIGINT and SIGTERM (main thread only); return self."""
        for number in STOP_SIGNALS:
            signal.signal(number, self._on_signal)
        # ``kill -USR1 <pid>`` prints every thread's stack to stderr: where a stuck process is
        faulthandler.register(signal.SIGUSR1, all_threads=True)
        return self

    def _on_signal(self, number: int, frame) -> None:
        if not self.received:
            # The last resort: should the orderly stop hang (in DDS, say), the stack of every
            # thread goes to stderr and the process ends with status 1 after EXIT_LIMIT.
            faulthandler.dump_traceback_later(EXIT_LIMIT, exit=True)
        self.received.append(number)


_installed: Optional[StopSignals] = None


def ignore_stop_signals() -> None:
    """Ignore SIGINT and SIGTERM from now on (finalization leaves an ignored signal alone)."""
    for number in STOP_SIGNALS:
        signal.signal(number, signal.SIG_IGN)


def install_stop_signals() -> StopSignals:
    """Install the stop handlers once per process and return them."""
    global _installed
    if _installed is None:
        _installed = StopSignals().install()
    return _installed

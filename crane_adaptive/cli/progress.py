"""The commands' progress bar: simulated seconds of one run, or runs of a family."""

import sys
import time


class Progress:
    """
    A one-line progress bar on a terminal; a line per 10 % otherwise (a log, a pipe).

    Called as ``progress(done, total)`` in ``unit``s (simulated seconds, runs), which is what
    :meth:`crane_adaptive.study.evaluate.Runner.run` calls; :meth:`fraction` adapts it to
    :func:`crane_adaptive.core.simulator.simulate`'s ``progress(fraction)``.
    """

    def __init__(self, stream=None, verb: str = 'ran', unit: str = 'runs'):
        self.stream = sys.stderr if stream is None else stream
        self.verb = verb
        self.unit = unit
        self.interactive = hasattr(self.stream, 'isatty') and self.stream.isatty()
        self.started = time.perf_counter()
        self.last_decile = -1

    def __call__(self, done: float, total: float) -> None:
        if done <= 0:  # a run starts (a command may run several, one after the other)
            self.started = time.perf_counter()
            self.last_decile = -1
        fraction = done / total if total else 1.0
        elapsed = time.perf_counter() - self.started
        count = f'{done:g}/{total:g} {self.unit}'
        if self.interactive:
            bar = '#' * int(30 * fraction)
            self.stream.write(f'\r  {self.verb} [{bar:<30}] {100 * fraction:5.1f} %  {count}, '
                              f'{elapsed:6.1f} s wall')
            if fraction >= 1.0:
                self.stream.write('\n')
        elif int(10 * fraction) > self.last_decile:
            self.last_decile = int(10 * fraction)
            self.stream.write(f'  {self.verb} {100 * fraction:3.0f} % ({count}) in '
                              f'{elapsed:.1f} s\n')
        self.stream.flush()

    def fraction(self, total: float):
        """Return a ``progress(fraction)`` callback that reports ``fraction * total`` done."""
        return lambda fraction: self(round(fraction * total, 1), total)

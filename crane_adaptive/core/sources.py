"""
One source per input topic: a second publisher, or interleaving stamps (docs/robustness.md).

A second publisher on ``joint_states`` or on the set-point (another node, a test tool left
running, a replay) shows in two ways. The graph counts it: :func:`publisher_excess` says why a
count is too many. And the samples of two sources interleave: :class:`StampOrder` watches the
stamps of one topic. One DDS writer delivers in order, so a stamp that runs backwards and, within
:data:`INTERLEAVE_WINDOW` samples, forward again past where it was (an interleaving) comes from
two clocks (or two code paths behind one publisher, which the graph cannot tell apart). It is
judged a second source at the :data:`INTERLEAVINGS` th interleaving within
:data:`INTERLEAVE_MEMORY` samples: one stray old stamp is dropped by the loop as out of order
(docs/robustness.md), two sources keep interleaving. A time source that restarts runs back once
and goes on from there (the loop restarts the law): it would need ``safety.restart_jump`` of
stamps, at least, to pass the old ones again.
"""

from typing import Sequence

from .units import NANOSECONDS

INTERLEAVE_WINDOW = 10  # samples after a stamp ran back within which a return past it counts
INTERLEAVINGS = 2  # interleavings that make a second source
INTERLEAVE_MEMORY = 1000  # samples without an interleaving after which the count restarts


class StampOrder:
    """The stamps of one input topic, watched for a second source interleaving its own."""

    def __init__(self, topic: str, window: int = INTERLEAVE_WINDOW) -> None:
        self.topic = topic
        self.window = window
        self.clear()

    def clear(self) -> None:
        """Forget the stamps seen (a resume, a restart of the controller)."""
        self.newest: int | None = None  # the newest stamp of the current run of stamps
        self.back_from: int | None = None  # the newest stamp before the stamps ran back
        self.back_to: int = 0  # the stamp they ran back to
        self.left: int = 0  # samples left in which a return past back_from interleaves
        self.interleavings: int = 0  # counted since the last quiet INTERLEAVE_MEMORY samples
        self.quiet: int = 0  # samples since the last interleaving

    def update(self, stamp: int) -> str:
        """Take a sample's stamp (ns); return why the stamps interleave ('' if they do not)."""
        newest = self.newest
        self.quiet += 1
        if self.quiet > INTERLEAVE_MEMORY:
            self.interleavings = 0
        if newest is None:
            self.newest = stamp
            return ''
        if stamp < newest:  # ran back: a restart of the time source, or a second source
            if self.left == 0 or self.back_from is None:
                self.back_from, self.back_to = newest, stamp
            self.left = self.window
            self.newest = stamp
            return ''
        self.newest = stamp
        back_from = self.back_from
        if self.left > 0 and back_from is not None:
            if stamp > back_from:
                self.left, self.quiet = 0, 0
                self.interleavings += 1
                if self.interleavings >= INTERLEAVINGS:
                    reason = (f'{self.topic} stamps interleave: {stamp / NANOSECONDS:.6f} s '
                              f'after {self.back_to / NANOSECONDS:.6f} s after '
                              f'{back_from / NANOSECONDS:.6f} s, {self.interleavings} times '
                              f'(two sources)')
                    self.clear()
                    return reason
                return ''
            self.left -= 1
        return ''


def publisher_excess(topic: str, count: int, expected: int, names: Sequence[str]) -> str:
    """Return why ``count`` publishers of ``topic`` are too many ('' if at most ``expected``)."""
    if count <= expected:
        return ''
    return (f'{topic} has {count} publishers ({", ".join(names) or "names not yet known"}), '
            f'expected {expected}')

"""
The modes of the supervised loop and the one table of their transitions (docs/robustness.md).

:class:`ControlLoop` is always in one :class:`Mode`. What it sees is an :class:`Event`; the
next mode is :func:`transition` (mode, event), looked up in :data:`TRANSITIONS`, the only place
that says which mode survives which event: the latches (``runaway``, ``second_source``, which
only ``resume``, the operator's deactivate and activate, leaves; ``stopping``, which only
``resume`` leaves) are rows of the table, not guards around assignments. What a sample gets in
a mode is its :data:`COMMANDS` entry: the law's command, the safe command (``safety.safe_command``)
or the stop's (the safe command until the trolley is at rest, then zero force).

The modes and events are strings (:class:`enum.StrEnum`): ``Mode.RUNNING == 'running'``, so the
diagnostics, summaries and logs keep their words. :func:`markdown_table` prints the table into
docs/robustness.md (``python -m crane_adaptive.core.modes --write docs/robustness.md``; a test
fails when the page's copy is stale).
"""

import argparse
from enum import StrEnum
from pathlib import Path
import re
import sys
from typing import Sequence


class Mode(StrEnum):
    """A mode of the supervised loop (docs/robustness.md, the modes)."""

    IDLE = 'idle'
    RUNNING = 'running'
    FAULT = 'fault'
    STALE = 'stale'
    RUNAWAY = 'runaway'
    SECOND_SOURCE = 'second_source'
    STOPPING = 'stopping'


class Event(StrEnum):
    """What the loop sees: the classification of a sample, a detector's verdict, a request."""

    SWING_BELOW = 'swing_below'
    SWING_NEAR = 'swing_near'
    SWING_BEYOND = 'swing_beyond'
    RUNAWAY = 'runaway'
    FAILURE = 'failure'
    RESTART = 'restart'
    SILENCE = 'silence'
    SECOND_SOURCE = 'second_source'
    STOP = 'stop'
    RESUME = 'resume'


LAW, SAFE, STOP = 'law', 'safe command', 'stop'  # what a sample gets in a mode

COMMANDS: dict[Mode, str] = {
    Mode.IDLE: LAW, Mode.RUNNING: LAW, Mode.FAULT: SAFE, Mode.STALE: SAFE,
    Mode.RUNAWAY: SAFE, Mode.SECOND_SOURCE: SAFE, Mode.STOPPING: STOP}

MODE_MEANINGS: dict[Mode, str] = {
    Mode.IDLE: 'no command yet: at start, after a restart of the law or a resume',
    Mode.RUNNING: 'the law commands',
    Mode.FAULT: '\\|q2\\| beyond `safety.swing_limit` (cleared below 0.9 of it), or the law '
                'or the loop failed and restarted from θ̂(t0)',
    Mode.STALE: 'no valid joint state for `safety.input_timeout`',
    Mode.RUNAWAY: 'the runaway detector saw the law losing the crane (D23); latched',
    Mode.SECOND_SOURCE: 'an input has a second publisher or interleaving stamps; latched',
    Mode.STOPPING: 'told to stop (a signal, a lifecycle transition): the stop until the '
                   'trolley is at rest, then zero force',
}

EVENT_MEANINGS: dict[Event, str] = {
    Event.SWING_BELOW: 'a valid sample, \\|q2\\| < 0.9 `safety.swing_limit`',
    Event.SWING_NEAR: 'a valid sample, 0.9 `swing_limit` ≤ \\|q2\\| ≤ `swing_limit` '
                      "(the fault's hysteresis)",
    Event.SWING_BEYOND: 'a valid sample, \\|q2\\| > `safety.swing_limit`',
    Event.RUNAWAY: 'the runaway detector fires on a sample the law was to take (D23)',
    Event.FAILURE: 'the law failed numerically, or the loop raised (after the restart)',
    Event.RESTART: 'the law restarts from θ̂(t0): the stamps jumped back by '
                   '`safety.restart_jump`, or a failure',
    Event.SILENCE: 'no valid measurement for `safety.input_timeout`',
    Event.SECOND_SOURCE: 'a second publisher, or interleaving stamps, on an input',
    Event.STOP: 'a stop: a signal, a lifecycle deactivate, cleanup or shutdown',
    Event.RESUME: 'a resume: the lifecycle activate after a stop',
}

MODES = tuple(Mode)
EVENTS = tuple(Event)
_I, _R, _F, _S = Mode.IDLE, Mode.RUNNING, Mode.FAULT, Mode.STALE
_A, _X, _P = Mode.RUNAWAY, Mode.SECOND_SOURCE, Mode.STOPPING

# The next mode, one column per mode in the order of Mode (idle, running, fault, stale,
# runaway, second_source, stopping). The last three columns are the latches: they keep their
# mode but for second_source (a runaway then names the second source), stop and resume.
# Silence keeps idle: no sample has come since the start, a restart or a resume, so there is
# no command the drive holds.
TRANSITION_ROWS: dict[Event, tuple[Mode, ...]] = {
    #                    idle running fault stale runaway second stopping
    Event.SWING_BELOW:   (_R, _R, _R, _R, _A, _X, _P),
    Event.SWING_NEAR:    (_R, _R, _F, _R, _A, _X, _P),
    Event.SWING_BEYOND:  (_F, _F, _F, _F, _A, _X, _P),
    Event.RUNAWAY:       (_A, _A, _A, _A, _A, _X, _P),
    Event.FAILURE:       (_F, _F, _F, _F, _A, _X, _P),
    Event.RESTART:       (_I, _I, _I, _I, _A, _X, _P),
    Event.SILENCE:       (_I, _S, _S, _S, _A, _X, _P),
    Event.SECOND_SOURCE: (_X, _X, _X, _X, _X, _X, _P),
    Event.STOP:          (_P, _P, _P, _P, _P, _P, _P),
    Event.RESUME:        (_I, _I, _I, _I, _I, _I, _I),
}

TRANSITIONS: dict[tuple[Mode, Event], Mode] = {
    (mode, event): row[column] for event, row in TRANSITION_ROWS.items()
    for column, mode in enumerate(MODES)}


def transition(mode: Mode, event: Event) -> Mode:
    """Return the mode that ``event`` leads to from ``mode`` (:data:`TRANSITIONS`)."""
    return TRANSITIONS[mode, event]


def keeps(mode: Mode, event: Event) -> bool:
    """Tell whether ``event`` leaves the loop in ``mode`` (a latch, or nothing new)."""
    return TRANSITIONS[mode, event] == mode


def latched(mode: Mode) -> bool:
    """Tell whether only a stop, a resume or a second source leave ``mode`` (the latches)."""
    return all(TRANSITIONS[mode, event] == mode for event in EVENTS
               if event not in (Event.SECOND_SOURCE, Event.STOP, Event.RESUME))


class ModeChange:
    """One change of mode: when (ns on the stamps' clock, None before any), from, to, why."""

    def __init__(self, stamp: int | None, before: Mode, after: Mode, event: Event,
                 reason: str) -> None:
        self.stamp = stamp
        self.before = before
        self.after = after
        self.event = event
        self.reason = reason

    def __repr__(self) -> str:
        return (f'ModeChange({self.stamp!r}, {self.before.value} -> {self.after.value} on '
                f'{self.event.value}: {self.reason!r})')


def markdown_table() -> str:
    """Return the transition table as Markdown: a row per event, a column per mode."""
    header = ['event \\ mode'] + [f'`{mode}`' for mode in MODES]
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    for event in EVENTS:
        cells = [f'`{event}`: {EVENT_MEANINGS[event]}']
        for mode in MODES:
            after = TRANSITIONS[mode, event]
            cells.append('·' if after == mode else f'**{after}**')
        lines.append('| ' + ' | '.join(cells) + ' |')
    lines += ['', '| mode | a sample gets | latched | meaning |', '|---|---|---|---|']
    for mode in MODES:
        lines.append(f'| `{mode}` | {COMMANDS[mode]} | {"yes" if latched(mode) else "no"} | '
                     f'{MODE_MEANINGS[mode]} |')
    return '\n'.join(lines)


BLOCK = 'mode-table'


def replace_block(document: str, name: str, text: str) -> str:
    """Return ``document`` with its ``<!-- name:start/end -->`` block replaced by ``text``."""
    start, end = f'<!-- {name}:start -->', f'<!-- {name}:end -->'
    pattern = re.compile(re.escape(start) + '.*?' + re.escape(end), re.S)
    if not pattern.search(document):
        raise ValueError(f'no {start} ... {end} block')
    return pattern.sub(lambda _: f'{start}\n{text}\n{end}', document)


def main(argv: Sequence[str] | None = None) -> int:
    """Print the transition table, or write it into the mode-table block of a Markdown file."""
    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument('--write', type=Path, default=None,
                        help='Markdown file whose mode-table block is replaced')
    arguments = parser.parse_args(argv)
    text = markdown_table()
    if arguments.write is None:
        print(text)
        return 0
    path: Path = arguments.write
    path.write_text(replace_block(path.read_text(encoding='utf-8'), BLOCK, text),
                    encoding='utf-8')
    return 0


if __name__ == '__main__':
    sys.exit(main())

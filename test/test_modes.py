"""
The loop's modes (core/modes.py): every cell of the table on a real loop, the doc's copy.

Each mode is reached, and each event given, through the loop's own inputs (samples, silence,
the requests of the supervisor and the node); the mode that results must be the table's, and
the table must say what docs/robustness.md says of the modes, written out here as its rules.
"""

import ast
from pathlib import Path

from crane_adaptive.core.config import CraneConfig
from crane_adaptive.core.controllers import make_loop
from crane_adaptive.core.loop import ControlLoop
from crane_adaptive.core.modes import (
    BLOCK, Event, EVENTS, latched, markdown_table, Mode, MODES, replace_block, transition,
    TRANSITIONS)
from crane_adaptive.core.units import NANOSECONDS
import pytest

ROOT = Path(__file__).resolve().parents[1]
CONFIG = CraneConfig()
PERIOD = int(round(NANOSECONDS / CONFIG.simulation.rate))
LIMIT = CONFIG.safety.swing_limit
FAST = 2.0 * CONFIG.safety.runaway_rate * 5.8  # rad/s, beyond the rigid rope's rate (D23)


class Rig:
    """A loop and the clock of its samples (stamps only go forward, whatever the loop forgets)."""

    def __init__(self, loop: ControlLoop) -> None:
        self.loop = loop
        self.clock = 0

    def sample(self, q2: float = 0.0, dq2: float = 0.0) -> None:
        """Give the loop its next sample, one period on."""
        self.clock += PERIOD
        self.loop.on_reference(0.0)
        self.loop.on_measurement(self.clock, (0.0, 0.0, q2, dq2))

    def silence(self) -> None:
        """Let ``safety.input_timeout`` pass without a sample."""
        self.clock += self.loop.timeout
        self.loop.on_silence(self.clock)

    def runaway(self) -> None:
        """Give samples whose rope turns faster than a rigid rope can: the detector fires (D23)."""
        for _ in range(3):
            self.sample(dq2=FAST)


def into(mode: Mode) -> Rig:
    """Return a loop brought into ``mode`` by its inputs."""
    rig = Rig(make_loop(CONFIG))
    if mode == Mode.IDLE:
        return rig
    for _ in range(3):
        rig.sample()
    if mode == Mode.FAULT:
        rig.sample(q2=1.05 * LIMIT)
    elif mode == Mode.STALE:
        rig.silence()
    elif mode == Mode.RUNAWAY:
        rig.runaway()
    elif mode == Mode.SECOND_SOURCE:
        rig.loop.reject_source('a test: a second publisher')
    elif mode == Mode.STOPPING:
        rig.loop.stop('a test')
    return rig


GIVE = {  # each event through the loop's inputs
    Event.SWING_BELOW: lambda rig: rig.sample(q2=0.5 * LIMIT),
    Event.SWING_NEAR: lambda rig: rig.sample(q2=0.95 * LIMIT),
    Event.SWING_BEYOND: lambda rig: rig.sample(q2=1.05 * LIMIT),
    Event.RUNAWAY: Rig.runaway,
    Event.FAILURE: lambda rig: rig.loop.fail('a test: ZeroDivisionError'),
    Event.RESTART: lambda rig: rig.loop.restart('a test: a restart'),
    Event.SILENCE: Rig.silence,
    Event.SECOND_SOURCE: lambda rig: rig.loop.reject_source('a test: a second publisher'),
    Event.STOP: lambda rig: rig.loop.stop('a test'),
    Event.RESUME: lambda rig: rig.loop.resume(),
}


def documented(mode: Mode, event: Event) -> Mode:
    """Return the next mode as docs/robustness.md describes the modes, rule by rule."""
    if event == Event.STOP:
        return Mode.STOPPING  # every way to stop ends in the stop
    if event == Event.RESUME:
        return Mode.IDLE  # the operator's deactivate and activate: fresh filters, no command
    if mode == Mode.STOPPING:
        return mode  # a stopping controller does not command again until it is resumed
    if event == Event.SECOND_SOURCE:
        return Mode.SECOND_SOURCE  # latched, also over a runaway
    if mode in (Mode.RUNAWAY, Mode.SECOND_SOURCE):
        return mode  # latched: through restarts, stale input, any swing
    if event in (Event.SWING_BEYOND, Event.FAILURE):
        return Mode.FAULT
    if event == Event.SWING_NEAR:
        return Mode.FAULT if mode == Mode.FAULT else Mode.RUNNING  # the hysteresis
    if event == Event.SWING_BELOW:
        return Mode.RUNNING  # a fault clears below 0.9 swing_limit; stale input returns
    if event == Event.RUNAWAY:
        return Mode.RUNAWAY
    if event == Event.RESTART:
        return Mode.IDLE
    assert event == Event.SILENCE
    return Mode.IDLE if mode == Mode.IDLE else Mode.STALE  # idle: nothing to hold yet


@pytest.mark.parametrize('mode', MODES)
def test_every_event_from_every_mode_leads_where_the_table_and_the_doc_say(mode):
    assert into(mode).loop.mode == mode
    for event in EVENTS:
        rig = into(mode)
        GIVE[event](rig)
        assert transition(mode, event) == documented(mode, event), (mode, event)
        assert rig.loop.mode == transition(mode, event), (mode, event)


def test_the_table_has_every_cell_and_the_latches_are_its_last_columns():
    assert set(TRANSITIONS) == {(mode, event) for mode in MODES for event in EVENTS}
    assert [mode for mode in MODES if latched(mode)] == [
        Mode.RUNAWAY, Mode.SECOND_SOURCE, Mode.STOPPING]
    assert Mode.RUNNING == 'running' and f'{Mode.SECOND_SOURCE}' == 'second_source'


def test_each_change_is_recorded_with_its_stamp_and_reason():
    rig = into(Mode.RUNNING)
    loop, last = rig.loop, rig.clock
    rig.sample(q2=1.05 * LIMIT)
    rig.sample(q2=1.02 * LIMIT)  # still a fault: no change
    rig.sample(q2=0.5 * LIMIT)
    loop.stop('deactivated')
    changes = [(change.stamp, change.before, change.after, change.event)
               for change in loop.changes]
    assert changes == [
        (PERIOD, Mode.IDLE, Mode.RUNNING, Event.SWING_BELOW),
        (last + PERIOD, Mode.RUNNING, Mode.FAULT, Event.SWING_BEYOND),
        (last + 3 * PERIOD, Mode.FAULT, Mode.RUNNING, Event.SWING_BELOW),
        (last + 3 * PERIOD, Mode.RUNNING, Mode.STOPPING, Event.STOP)]
    assert loop.changes[1].reason.startswith('swing fault: |q2| = 1.050 rad')
    assert loop.changes[2].reason == loop.changes[1].reason  # cleared: why it last left the law
    assert loop.changes[3].reason == loop.reason == 'stopping: deactivated'


def test_a_brake_stop_ended_at_once_gives_its_first_and_its_last_command():
    loop = make_loop(CONFIG.with_parameters(safety={'safe_command': 'brake'}))
    loop.on_reference(0.0)
    loop.on_measurement(0, (0.0, 1.0, 0.0, 0.0))
    first, last = loop.stop('shutdown', at_once=True)
    assert first.force < 0.0 and last.force == 0.0 and loop.stopped
    assert loop.stop('shutdown', at_once=True) == []  # complete: nothing more to send
    assert loop.resume() == [] and loop.mode == Mode.IDLE and not loop.stopping


def test_the_docs_table_is_the_generated_one():
    path = ROOT / 'docs' / 'robustness.md'
    text = path.read_text(encoding='utf-8')
    assert replace_block(text, BLOCK, markdown_table()) == text, \
        'docs/robustness.md: the mode table is stale: python -m crane_adaptive.core.modes ' \
        '--write docs/robustness.md'


def _a_mode(node: ast.AST) -> bool:
    """Tell whether ``node`` names a mode: 'running', Mode.RUNNING, RUNNING, a tuple of them."""
    if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
        return any(_a_mode(element) for element in node.elts)
    return isinstance(node, ast.Constant) and isinstance(node.value, str) or \
        isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and \
        node.value.id == 'Mode' or isinstance(node, ast.Name) and node.id.isupper()


def _compared(tree: ast.AST) -> list[int]:
    """Return the lines where a mode is compared with a mode (mode == RUNNING, ...)."""
    lines = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Compare):
            operands = [node.left, *node.comparators]
            names = [operand.attr if isinstance(operand, ast.Attribute) else
                     operand.id if isinstance(operand, ast.Name) else '' for operand in operands]
            if 'mode' in names and any(_a_mode(operand) for operand in operands):
                lines.append(node.lineno)
    return lines


def test_the_mode_changes_in_one_function_and_is_compared_only_in_the_table():
    loop_source = ast.parse((ROOT / 'crane_adaptive' / 'core' / 'loop.py').read_text())
    assigning = [function.name for function in ast.walk(loop_source)
                 if isinstance(function, ast.FunctionDef)
                 for node in ast.walk(function) if isinstance(node, (ast.Assign, ast.AnnAssign))
                 for target in (node.targets if isinstance(node, ast.Assign) else [node.target])
                 if isinstance(target, ast.Attribute) and target.attr == 'mode']
    assert assigning == ['__init__', '_on']  # the initial mode, then only the transitions
    compared = {}
    for path in (ROOT / 'crane_adaptive').rglob('*.py'):
        if path.name != 'modes.py':
            lines = _compared(ast.parse(path.read_text(encoding='utf-8')))
            if lines:
                compared[str(path.relative_to(ROOT))] = lines
    assert compared == {}

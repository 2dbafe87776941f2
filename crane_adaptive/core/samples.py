"""
The loop's inputs before the law sees them: validation, stamp order and set-point sync.

:class:`SampleGate` is the one place that validates a sample (docs/robustness.md, the input
the controller refuses); :class:`ControlLoop` takes what it lets through. It refuses, with
:class:`InvalidMeasurement` and no change of state: non-finite or implausible values (beyond
``safety.position_limit`` / ``velocity_limit``; a set-point beyond ``position_limit`` too, which
the reference model could not follow), a stamp older than the last by less than
``safety.restart_jump`` (out of order), the same stamp with other values. The same stamp with
the same values is a repeat (a lockstep plant repeating a step); a stamp older by
``restart_jump`` or more is a restart of the time source.

The set-point is the latest one received; until one arrives it is the trolley position of the
first measurement, so the crane holds still. With ``reference_sync`` the set-point must carry a
stamp, and a measurement stamped t is due only once a set-point stamped >= t has arrived, with
the latest one stamped <= t. Set-points are assumed to arrive in stamp order. That makes a
lockstep simulation deterministic whatever order the two messages of a step arrive in.
"""

from collections import deque
import math
from typing import Sequence

from .config import SafetyParameters
from .units import NANOSECONDS, satisfies_assumption_1


class InvalidMeasurement(ValueError):
    """A sample or set-point the loop refuses: malformed, non-finite, implausible, out of order."""


NEW, REPEAT = '', 'repeat'  # SampleGate.order: a new sample, the last one again


class SampleGate:
    """Validation, stamp order and set-point sync of a loop's inputs (see the module docstring)."""

    def __init__(self, safety: SafetyParameters, reference_sync: bool) -> None:
        self.position_limit: float = safety.position_limit
        self.velocity_limit: float = safety.velocity_limit
        self.restart_jump: int = int(round(safety.restart_jump * NANOSECONDS))
        self.estimate_velocity: bool = safety.velocity_source == 'filtered_derivative'
        self.reference_sync: bool = reference_sync
        self.clear()

    def clear(self) -> None:
        """Forget every sample and set-point (a restart, a resume)."""
        self.last_stamp: int | None = None  # of the last accepted measurement
        self.last_values: tuple = ()
        self.setpoint: float | None = None
        self.references: deque[tuple[int, float]] = deque()  # (stamp ns, x_1d), in order
        self.pending: tuple[int, tuple] | None = None  # a measurement awaiting its set-point

    def check(self, x: Sequence[float]) -> tuple:
        """Refuse non-finite or implausible values; return x as a tuple of 4 floats."""
        try:
            q1, dq1, q2, dq2 = x
            q1, dq1, q2, dq2 = float(q1), float(dq1), float(q2), float(dq2)
        except (TypeError, ValueError):
            raise InvalidMeasurement(f'a measurement must be 4 numbers [q1, dq1, q2, dq2]; '
                                     f'got {x!r}')
        if not (math.isfinite(q1) and math.isfinite(q2)):
            raise InvalidMeasurement(f'non-finite position q1 = {q1!r}, q2 = {q2!r}')
        if not abs(q1) <= self.position_limit:
            raise InvalidMeasurement(f'implausible trolley position q1 = {q1!r} m (|q1| > '
                                     f'safety.position_limit = {self.position_limit:g})')
        if not satisfies_assumption_1(q2):
            raise InvalidMeasurement(f'swing angle q2 = {q2!r} rad is outside (-pi/2, pi/2) '
                                     f'(Assumption 1)')
        if self.estimate_velocity:
            return (q1, 0.0, q2, 0.0)  # the measured velocities are not used
        limit = self.velocity_limit
        if not (abs(dq1) <= limit and abs(dq2) <= limit):  # False for nan
            raise InvalidMeasurement(f'non-finite or implausible velocity dq1 = {dq1!r}, dq2 = '
                                     f'{dq2!r} (safety.velocity_limit = {limit:g})')
        return (q1, dq1, q2, dq2)

    def order(self, stamp: int, values: tuple) -> str:
        """
        Place a checked measurement in stamp order: NEW, REPEAT, or why the time source restarted.

        Raises :class:`InvalidMeasurement` for a stamp out of order or a second, different
        measurement of the same stamp.
        """
        last = self.last_stamp
        if last is None or stamp > last:
            return NEW
        if stamp == last:
            if values == self.last_values:
                return REPEAT
            raise InvalidMeasurement(f'a second, different measurement stamped {stamp} ns')
        if last - stamp < self.restart_jump:
            raise InvalidMeasurement(f'measurement stamp {stamp} ns is older than the last '
                                     f'one, {last} ns (out of order)')
        return (f'the stamps jumped back {(last - stamp) / NANOSECONDS:.3f} s '
                f'(a restart of the time source)')

    def due(self, stamp: int, values: tuple) -> bool:
        """Tell whether a measurement can be computed now; else it waits for its set-point."""
        references = self.references
        if self.reference_sync and not (references and references[-1][0] >= stamp):
            self.pending = (stamp, values)
            return False
        self.pending = None
        return True

    def on_reference(self, value: float, stamp: int | None) -> tuple[int, tuple] | None:
        """Take a set-point; return the measurement that waited for it, if it is now due."""
        if not math.isfinite(value):
            raise InvalidMeasurement(f'non-finite set-point x1d = {value!r}')
        if not abs(value) <= self.position_limit:
            raise InvalidMeasurement(f'implausible set-point x1d = {value!r} m (|x1d| > '
                                     f'safety.position_limit = {self.position_limit:g})')
        if not self.reference_sync:
            self.setpoint = value
            return None
        if stamp is None:
            raise InvalidMeasurement('reference_sync needs stamped set-points (reference_stamped)')
        references = self.references
        if references and stamp < references[-1][0]:
            if references[-1][0] - stamp < self.restart_jump:
                raise InvalidMeasurement(f'set-point stamp {stamp} ns is older than the last '
                                         f'one, {references[-1][0]} ns')
            references.clear()  # the time source restarted
        references.append((stamp, value))
        pending = self.pending
        if pending is None or stamp < pending[0]:
            return None
        self.pending = None
        return pending

    def accept(self, stamp: int, values: tuple) -> float:
        """Take a due measurement as the last one; return the set-point that goes with it."""
        setpoint = self._reference_for(stamp) if self.reference_sync else self.setpoint
        if setpoint is None:
            setpoint = values[0]
        self.last_stamp = stamp
        self.last_values = values
        if self.setpoint is None:
            self.setpoint = setpoint
        return setpoint

    def _reference_for(self, stamp: int) -> float | None:
        references = self.references
        while len(references) > 1 and references[1][0] <= stamp:
            references.popleft()
        if references and references[0][0] <= stamp:
            value: float = references[0][1]
            return value
        return self.setpoint

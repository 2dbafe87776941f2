"""
The sampling around a controller: stamped measurements and set-points in, commands out.

A ROS controller node receives joint states and set-points as separate, stamped messages.
:class:`ControlLoop` turns them into ``controller.update(x, x_1d, dt)`` calls:

- one update per new measurement, with ``dt`` the difference of the measurement stamps
  (the nominal period for the first one, which has no predecessor);
- the set-point is the latest one received; until one arrives it is the trolley position of
  the first measurement, so the crane holds still;
- with ``reference_sync`` the set-point must carry a stamp, and a measurement stamped t is
  computed only once a set-point stamped >= t has arrived, with the latest one stamped <= t.
  Set-points are assumed to arrive in stamp order. That makes a lockstep simulation
  deterministic whatever order the two messages of a step arrive in.

A refused sample raises :class:`InvalidMeasurement` and changes nothing.
"""

from collections import deque
import math
from typing import Sequence

from .control import ControllerOutput, CraneController, InvalidMeasurement

NANOSECONDS = 1_000_000_000


class ControlLoop:
    """Calls ``controller.update`` once per new stamped measurement (see the module docstring)."""

    def __init__(self, controller: CraneController, nominal_period: float,
                 reference_sync: bool = False) -> None:
        if not nominal_period > 0.0:
            raise ValueError(f'nominal period {nominal_period!r} must be positive')
        self.controller = controller
        self.nominal_period = nominal_period
        self.reference_sync = reference_sync
        self.last_stamp: int | None = None
        self.setpoint: float | None = None
        self._references: deque = deque()  # (stamp_ns, x_1d), stamps non-decreasing
        self._pending: tuple[int, tuple] | None = None

    @property
    def waiting(self) -> bool:
        """Tell whether a measurement waits for its set-point (reference_sync)."""
        return self._pending is not None

    def on_reference(self, value: float, stamp: int | None = None) -> ControllerOutput | None:
        """Take a set-point x_1d (stamped in ns, or not); return a command if one is now due."""
        if not math.isfinite(value):
            raise InvalidMeasurement(f'non-finite set-point x1d = {value!r}')
        if not self.reference_sync:
            self.setpoint = value
            return None
        if stamp is None:
            raise InvalidMeasurement('reference_sync needs stamped set-points (reference_stamped)')
        if self._references and stamp < self._references[-1][0]:
            raise InvalidMeasurement(f'set-point stamp {stamp} ns is older than the last one, '
                                     f'{self._references[-1][0]} ns')
        self._references.append((stamp, value))
        pending = self._pending
        if pending is None or stamp < pending[0]:
            return None
        self._pending = None
        return self._compute(pending[0], pending[1])

    def on_measurement(self, stamp: int, x: Sequence[float]) -> ControllerOutput | None:
        """
        Take a measured x = [q1, q1', q2, q2'] stamped in ns; return the command, if due.

        The same stamp again (a lockstep plant repeating a step whose command it missed) gets
        the same command again, without a new update.
        """
        if stamp == self.last_stamp:
            return self.controller.last_output
        if self.last_stamp is not None and stamp < self.last_stamp:
            raise InvalidMeasurement(f'measurement stamp {stamp} ns is older than the last one, '
                                     f'{self.last_stamp} ns')
        if self.reference_sync and not (self._references and self._references[-1][0] >= stamp):
            self._pending = (stamp, tuple(x))
            return None
        self._pending = None
        return self._compute(stamp, tuple(x))

    def _reference_for(self, stamp: int) -> float | None:
        references = self._references
        while len(references) > 1 and references[1][0] <= stamp:
            references.popleft()
        if references and references[0][0] <= stamp:
            return references[0][1]
        return self.setpoint

    def _compute(self, stamp: int, x: tuple) -> ControllerOutput:
        if self.reference_sync:
            setpoint = self._reference_for(stamp)
        else:
            setpoint = self.setpoint
        if setpoint is None:
            setpoint = x[0] if len(x) == 4 else math.nan  # update() refuses a bad x
        last = self.last_stamp
        dt = self.nominal_period if last is None else (stamp - last) / NANOSECONDS
        output = self.controller.update(x, setpoint, dt)
        self.last_stamp = stamp
        if self.setpoint is None:
            self.setpoint = setpoint
        return output

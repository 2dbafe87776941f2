"""
What a controller node does around its :class:`ControlLoop`, without ROS.

The ROS node only maps messages, timers and lifecycle transitions to this class; every decision
is here, where it is unit-tested without DDS (docs/robustness.md):

- **a joint state in**: the two joints are looked up by name, the arrays checked for length,
  and the values handed to :meth:`ControlLoop.on_measurement`, the one place that validates a
  sample. A refused message is counted with its reason and changes nothing else.
- **the stale-input watchdog**: :meth:`watch`, called every :attr:`watch_period` seconds on
  the node's clock, notes when valid samples last came; once none has come for
  ``safety.input_timeout`` it returns the safe command, and :attr:`watch_period` becomes the
  control period so that the node sends it at the control rate until input returns.
- **the status** shown on /diagnostics (:meth:`status`, :meth:`report`), with what the
  adaptive law's safeguards are doing (D16-D19) and why: WARN while the law acts on the
  trusted theta_hat (a hand-over to the frozen law, or an untrusted estimate).
- **the safe stop** (:meth:`stop`): whatever stops the controller (a signal, a lifecycle
  deactivate or shutdown, a failure) gets the loop's stop (:meth:`ControlLoop.stop`, the one
  stop protocol): the safe command, with the brake braking on the measured velocity until the
  trolley is at rest; :attr:`stopped` tells when the last command, zero force, has been given.
- **a failure** inside the loop that is not a refusal (:meth:`handle` catches it): the safe
  command, an error event, and a restart of the controller from theta_hat(t0).
- **a second source** of an input (:mod:`.sources`): the node reports each input topic's
  publishers (:meth:`on_publishers`, from the graph) and the joint states' and stamped
  set-points' stamps are watched for interleaving; either latches the safe command (the loop's
  mode ``second_source``) until :meth:`resume`, with the reason on the status as ERROR.

Events worth a log line go to ``log(event, text)``, ``event`` one of :data:`EVENTS`.
"""

import math
from typing import Callable, Optional, Sequence

from .control import AdaptiveController, ControllerOutput, FALLBACK, UNTRUSTED
from .loop import ControlLoop, InvalidMeasurement
from .modes import COMMANDS, Event, keeps, Mode, SAFE
from .sources import publisher_excess, StampOrder
from .units import NANOSECONDS

OK, WARN, ERROR = 0, 1, 2  # the levels of diagnostic_msgs/DiagnosticStatus
EVENTS = ('refused', 'restarted', 'safe_command', 'failed', 'safeguard', 'second_source')
WATCHES_PER_TIMEOUT = 4  # the watchdog looks every input_timeout / 4


class Supervisor:
    """The supervision of one :class:`ControlLoop` (see the module docstring)."""

    def __init__(self, loop: ControlLoop, joints: Sequence[str], control_period: float,
                 log: Callable[[str, str], None] = lambda event, text: None) -> None:
        self.loop = loop
        self.joints = tuple(joints)
        self.control_period = control_period
        self.log = log
        self.samples = 0  # commands computed from joint states
        self.refused = 0  # messages refused since the last periodic report
        self.last_reason = ''
        self.last_valid_time: Optional[int] = None  # ns on the node's clock, noted by watch()
        self.sending_safe = False  # the watchdog sends the safe command at the control rate
        self._samples_seen = 0
        self._restarts_seen = loop.restarts
        self._names_seen: Optional[tuple] = None
        self._columns: Optional[tuple] = None
        self._safeguard_seen = ''
        self.joint_state_stamps = StampOrder('joint_states')
        self.reference_stamps = StampOrder('reference_stamped')
        self.excess: dict[str, str] = {}  # input topic -> why it has too many publishers

    # -- inputs ------------------------------------------------------------------------
    def on_joint_state(self, stamp: int, names: Sequence[str], position: Sequence[float],
                       velocity: Sequence[float]) -> Optional[ControllerOutput]:
        """Take a joint state (stamp in ns); return the command to publish, if one is due."""
        columns = self._joint_columns(names)
        if columns is None:
            return self.refuse(f'joint_states lacks the joints {list(self.joints)} '
                               f'(it has {list(names)})')
        if len(position) != len(names):
            return self.refuse(f'joint_states needs a position per name; got {len(names)} '
                               f'names, {len(position)} positions')
        trolley, swing = columns
        interleaved = self.joint_state_stamps.update(stamp)
        if interleaved:
            return self.reject_source(interleaved)
        if len(velocity) == len(names):
            x = (position[trolley], velocity[trolley], position[swing], velocity[swing])
        elif self.loop.estimate_velocity:
            x = (position[trolley], math.nan, position[swing], math.nan)
        else:
            return self.refuse(
                f'joint_states needs a velocity per name; got {len(names)} names, '
                f'{len(velocity)} velocities (for a driver that publishes positions only, set '
                f'safety.velocity_source:=filtered_derivative)')
        return self.handle(self.loop.on_measurement, stamp, x)

    def on_reference(self, value: float, stamp: Optional[int] = None) -> Optional[
            ControllerOutput]:
        """Take a set-point x_1d (stamped in ns, or not); return a command if one is now due."""
        return self.handle(self.loop.on_reference, value, stamp)

    def on_stamped_reference(self, stamp: int, position: Sequence[float]) -> Optional[
            ControllerOutput]:
        """Take a reference_stamped message's stamp and positions (position[0] = x_1d)."""
        if len(position) < 1:
            return self.refuse('reference_stamped needs position[0] = x1d')
        interleaved = self.reference_stamps.update(stamp)
        if interleaved:
            return self.reject_source(interleaved)
        return self.on_reference(position[0], stamp)

    def on_publishers(self, topic: str, count: int, expected: int,
                      names: Sequence[str] = ()) -> Optional[ControllerOutput]:
        """
        Take an input topic's publisher count (the graph's); return the safe command if latched.

        More than ``expected`` latches the safe command; the count falling back clears the
        excess, not the latch (:meth:`resume` does, the operator's).
        """
        excess = publisher_excess(topic, count, expected, names)
        if not excess:
            self.excess.pop(topic, None)
            return None
        known = self.excess.get(topic) == excess
        self.excess[topic] = excess
        if known and self._latched_already():
            return None
        return self.reject_source(excess)

    def reject_source(self, reason: str) -> Optional[ControllerOutput]:
        """Latch the safe command for a second source of input; return it (logged)."""
        loop = self.loop
        if loop.stopping:
            self.log('second_source', f'second source of input: {reason} (not commanding)')
            return None
        latched = self._latched_already()
        output = loop.reject_source(reason)
        self.log('second_source', f'second source of input: {reason}; safe command '
                                  f'{output.force:g} N' + (' (latched already)' if latched
                                                           else ''))
        return output

    def _latched_already(self) -> bool:
        """Tell whether a second source changes the loop's mode no more (latched, stopping)."""
        return keeps(self.loop.mode, Event.SECOND_SOURCE)

    def refuse(self, reason: str) -> None:
        """Count a refused message with its reason (it changes nothing else)."""
        self.refused += 1
        self.last_reason = reason
        self.log('refused', reason)

    def handle(self, handler: Callable, *arguments) -> Optional[ControllerOutput]:
        """Run a loop handler: refusals counted, failures turned into the safe command."""
        loop = self.loop
        try:
            output = handler(*arguments)
        except InvalidMeasurement as error:
            return self.refuse(str(error))
        except Exception as error:  # a bug or an unforeseen input: never leave a force on
            output = loop.fail(f'{type(error).__name__}: {error}')
            self._restarts_seen = loop.restarts
            self.log('failed', f'the control loop failed ({loop.reason}); safe command '
                               f'{output.force:g} N, controller restarted from theta_hat(t0)')
            self.samples += 1
            return output
        if loop.restarts != self._restarts_seen:
            self._restarts_seen = loop.restarts
            self.log('restarted', f'controller restarted from theta_hat(t0): {loop.reason}')
        if output is not None:
            self.samples += 1
            if COMMANDS[loop.mode] == SAFE:
                self.log('safe_command', f'safe command {output.force:g} N: {loop.reason}')
            self._note_safeguard()
        return output

    def _note_safeguard(self) -> None:
        """Log a hand-over to the trusted theta_hat, and the return to adapting (D18, D19)."""
        safeguard = self.safeguard()
        acting = safeguard if safeguard in (FALLBACK, UNTRUSTED) else ''
        if acting != self._safeguard_seen:
            self._safeguard_seen = acting
            controller = self.loop.controller
            assert isinstance(controller, AdaptiveController)
            self.log('safeguard', f'{acting or "adapting"}: {controller.safeguard_reason}')

    def _joint_columns(self, names: Sequence[str]) -> Optional[tuple]:
        key = tuple(names)
        if key != self._names_seen:
            self._names_seen = key
            self._columns = tuple(key.index(name) for name in self.joints) \
                if all(name in key for name in self.joints) else None
        return self._columns

    # -- the stale-input watchdog ------------------------------------------------------
    @property
    def watch_period(self) -> float:
        """Seconds until the next :meth:`watch`: the control period while sending safe."""
        if self.sending_safe:
            return self.control_period
        return self.loop.safety.input_timeout / WATCHES_PER_TIMEOUT

    def watch(self, now: int) -> Optional[ControllerOutput]:
        """
        Look at the input (``now`` in ns on the node's clock); return the safe command if stale.

        The arrival of valid samples is noted here, not per sample (a clock read per sample
        costs more). The age of the input is measured on the node's clock, so a driver whose
        stamps are on another clock (or offset) is judged by when its samples arrive.
        """
        loop = self.loop
        if self.samples != self._samples_seen:
            self._samples_seen = self.samples
            self.last_valid_time = now
            self.sending_safe = False
            return None
        if loop.last_stamp is None or not self.input_stale(now):
            return None
        self.sending_safe = True
        # last_valid_time was noted up to a watch period late: at least input_timeout has
        # passed once the input is judged stale.
        age = now - (self.last_valid_time or now)
        return loop.on_silence(loop.last_stamp + max(age, loop.timeout))

    def input_stale(self, now: int) -> bool:
        """Tell whether no valid sample has come for safety.input_timeout (by the watchdog)."""
        last = self.last_valid_time
        return last is not None and (now - last) / NANOSECONDS > self.loop.safety.input_timeout

    # -- stopping: the loop's stop protocol ----------------------------------------------
    def stop(self, reason: str, at_once: bool = False) -> list[ControllerOutput]:
        """Stop commanding (:meth:`ControlLoop.stop`); return the commands to send now."""
        self.sending_safe = False
        return self.loop.stop(reason, at_once)

    @property
    def stopping(self) -> bool:
        """Tell whether a stop has begun (and not been resumed from)."""
        return self.loop.stopping

    @property
    def stopped(self) -> bool:
        """Tell whether the stop is complete (its last command was zero force)."""
        return self.loop.stopped

    def resume(self) -> list[ControllerOutput]:
        """
        Command again after a stop, keeping theta_hat (:meth:`ControlLoop.resume`).

        Returns the last command of a stop still braking, which ends first.
        """
        outputs = self.loop.resume()
        self._restarts_seen = self.loop.restarts
        self.sending_safe = False
        self.last_valid_time = None
        self.joint_state_stamps.clear()
        self.reference_stamps.clear()
        return outputs

    # -- a new payload -----------------------------------------------------------------
    def reset_estimate(self, source: str) -> tuple[bool, str]:
        """
        Restart the estimator for a known new payload (``~/reset_estimate``); (success, text).

        Refused while stopping or stopped (nothing is being estimated); otherwise the
        filters restart at the next joint state from ``source``'s theta_hat
        (:meth:`ControlLoop.reset_estimate`).
        """
        loop = self.loop
        if loop.stopping:
            return False, f'not commanding ({loop.reason}): activate the controller first'
        before = loop.current_theta_hat()
        theta = loop.reset_estimate(source)
        return True, (f'estimator restarted from theta_hat = [{theta[0]:.6g}, {theta[1]:.6g}] '
                      f'kg ({source}; it was [{before[0]:.6g}, {before[1]:.6g}] kg); fresh '
                      f'filters from the next joint state')

    # -- status ------------------------------------------------------------------------
    def status(self, now: int) -> tuple[int, str]:
        """(level, message): ERROR on a fault or stale input, WARN on dropped samples, else OK."""
        return MODE_STATUS[self.loop.mode](self, now)

    def _stopping_status(self, now: int) -> tuple[int, str]:
        loop = self.loop
        state = 'stopped' if loop.stopped else 'stopping'
        return WARN, f'{state}, not commanding: {loop.reason}'

    def _fault_status(self, now: int) -> tuple[int, str]:
        # a swing fault, or the law failing numerically: the reason says which
        return ERROR, f'fault, safe command: {self.loop.reason}'

    def _runaway_status(self, now: int) -> tuple[int, str]:
        return ERROR, (f'safe command until the controller is deactivated and activated '
                       f'again: {self.loop.reason}')

    def _second_source_status(self, now: int) -> tuple[int, str]:
        reason = self.loop.reason
        now_too = '; '.join(excess for excess in self.excess.values() if excess != reason)
        return ERROR, (f'second source of input, safe command until one source is left and '
                       f'the controller is deactivated and activated again: {reason}'
                       + (f'; now {now_too}' if now_too else ''))

    def _stale_status(self, now: int) -> tuple[int, str]:
        return ERROR, (f'no valid joint state for more than {self.loop.safety.input_timeout:g} '
                       f's, safe command')

    def _idle_status(self, now: int) -> tuple[int, str]:
        if self.input_stale(now):
            return self._stale_status(now)
        return self._running_status(now)

    def _running_status(self, now: int) -> tuple[int, str]:
        loop = self.loop
        if self.refused:
            return WARN, f'{self.refused} samples dropped: {self.last_reason}'
        if self.last_valid_time is None:
            return WARN, 'waiting for the first valid joint state'
        safeguard = self.safeguard()
        if safeguard in (FALLBACK, UNTRUSTED):
            controller = loop.controller
            assert isinstance(controller, AdaptiveController)
            return WARN, f'running, {safeguard}: {controller.safeguard_reason}'
        return OK, 'running'

    def safeguard(self) -> str:
        """Return what the adaptive law's safeguards did at the last command ('' if none)."""
        output = self.loop.last_output
        if not isinstance(self.loop.controller, AdaptiveController) or output is None:
            return ''
        return output.safeguard

    def report(self) -> list[tuple[str, str]]:
        """Return the key-value pairs of the diagnostics report."""
        loop = self.loop
        theta = loop.current_theta_hat()
        values = [('samples', str(self.samples)), ('samples_dropped', str(self.refused)),
                  ('mode', loop.mode.value), ('restarts', str(loop.restarts)),
                  ('estimate_resets', str(loop.resets)),
                  ('last_drop_reason', self.last_reason), ('M_hat', repr(theta[0])),
                  ('m_hat', repr(theta[1]))]
        controller = loop.controller
        if isinstance(controller, AdaptiveController):
            values += [('safeguard', self.safeguard() or 'adapting'),
                       ('safeguard_reason', controller.safeguard_reason),
                       ('handovers', str(controller.handovers)),
                       ('gated_updates', str(controller.estimator.gated_updates)),
                       ('trusted_M_hat', repr(controller.trusted[0])),
                       ('trusted_m_hat', repr(controller.trusted[1]))]
        return values


# What /diagnostics says in each mode (Supervisor.status)
MODE_STATUS: dict[Mode, Callable[[Supervisor, int], tuple[int, str]]] = {
    Mode.IDLE: Supervisor._idle_status, Mode.RUNNING: Supervisor._running_status,
    Mode.FAULT: Supervisor._fault_status, Mode.STALE: Supervisor._stale_status,
    Mode.RUNAWAY: Supervisor._runaway_status,
    Mode.SECOND_SOURCE: Supervisor._second_source_status,
    Mode.STOPPING: Supervisor._stopping_status}

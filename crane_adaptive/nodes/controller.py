"""
``controller``: the adaptive crane controller (3.31)-(3.32) as a ROS node.

Subscribes ``joint_states`` (sensor_msgs/JointState; the two joints are looked up by the names
in ``joints``, so any other joints in the message are ignored) and the set-point, ``reference``
(std_msgs/Float64) or ``reference_stamped`` (sensor_msgs/JointState, position[0]).

Publishes, once per new joint state:

- ``effort_controller/commands`` (std_msgs/Float64MultiArray, data = [trolley force in N]):
  the input of ros2_control's JointGroupEffortController;
- ``controller/theta_hat`` (Float64MultiArray [M_hat, m_hat] in kg);
- ``controller/disturbance_estimate`` (std_msgs/Float64, tau_df in N);
- ``controller/state`` (Float64MultiArray labelled with DIAGNOSTIC_LABELS);

and ``/diagnostics`` (diagnostic_msgs/DiagnosticArray) every ``diagnostics_period`` seconds
and whenever the status changes: OK while running, WARN with the reason while samples are
refused, ERROR in a swing fault (|q2| > ``safety.swing_limit``) or while no valid joint state
has come for ``safety.input_timeout`` seconds. In both ERROR cases the node publishes the safe
command (``safety.safe_command``: zero force, or a brake), in a fault once per joint state, on
stale input every control period until valid input returns.

The sample period is the difference of the joint-state stamps; the sampling and safety rules
are those of :class:`ControlLoop` (docs/robustness.md). A refused sample (malformed, non-finite,
implausible, out of order) is dropped with a throttled warning and changes nothing; stamps
jumping back by ``safety.restart_jump`` or more restart the controller from theta_hat(t0).
Without velocities in joint_states, set ``safety.velocity_source:=filtered_derivative``.
"""

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from .parameters import joint_names_check, NodeParameter, NodeParameters, positive_check
from .runtime import follow_clock, quiet_after_shutdown
from .wire import decode_float64, float64_encoder, JointStateDecoder, labelled_array_encoder
from .. import topics
from ..core.config import Bound, CraneConfig
from ..core.control import DIAGNOSTIC_LABELS, diagnostic_vector, InvalidMeasurement
from ..core.loop import ControlLoop, FAULT, RUNNING, STALE
from ..core.simulator import CONTROLLER_KINDS, make_loop

QOS_DEPTH = 10
# A controller that falls behind must act on the newest joint state, not work through a
# backlog of old ones (each an update with a stale state): keep only the latest.
JOINT_STATE_DEPTH = 1
NANOSECONDS = 1_000_000_000
STATUS_NAME = 'crane_adaptive: controller'


def controller_parameters() -> list:
    """Return the controller node's own parameters (besides the library configuration)."""
    return [
        NodeParameter('joints', list(topics.JOINT_NAMES),
                      'Joint names to read from joint_states: [trolley, payload swing].',
                      joint_names_check),
        NodeParameter('controller_kind', 'adaptive',
                      f'Control law: one of {", ".join(CONTROLLER_KINDS)} (oracle: (3.23) '
                      f'with the true masses of crane.*; frozen: (3.23) with theta_hat(t0); '
                      f'lqr, energy: the baselines).',
                      lambda kind: None if kind in CONTROLLER_KINDS
                      else f'must be one of {list(CONTROLLER_KINDS)}'),
        NodeParameter('reference_sync', False,
                      'Pair each joint state with the reference_stamped set-point of the same '
                      'stamp, waiting for it (deterministic lockstep runs). Off: use the '
                      'latest set-point of either topic.'),
        NodeParameter('diagnostics_period', 1.0, 'Seconds between /diagnostics messages.',
                      positive_check, Bound(low=0.0, low_inclusive=False)),
    ]


class ControllerNode(Node):
    """The adaptive controller (see the module docstring)."""

    def __init__(self, **kwargs) -> None:
        super().__init__('controller', **kwargs)
        self.parameters = NodeParameters(self, controller_parameters(), self._reconfigure)
        follow_clock(self)
        self.loop = self._new_loop(self.parameters.config)
        self.samples = 0
        self.refused = 0
        self.last_reason = ''
        self.last_valid_time: float | None = None
        self.restarts_seen = 0
        self.safe_timer = None
        self.level = DiagnosticStatus.WARN
        self.status_message = 'waiting for the first valid joint state'
        self._joint_indices: tuple | None = None
        self._joint_names_seen: tuple | None = None

        self._make_codecs()
        self.command_publisher = self.create_publisher(
            Float64MultiArray, topics.relative(topics.EFFORT_COMMANDS), QOS_DEPTH)
        self.theta_hat_publisher = self.create_publisher(
            Float64MultiArray, topics.relative(topics.THETA_HAT), QOS_DEPTH)
        self.disturbance_publisher = self.create_publisher(
            Float64, topics.relative(topics.DISTURBANCE_ESTIMATE), QOS_DEPTH)
        self.state_publisher = self.create_publisher(
            Float64MultiArray, topics.relative(topics.CONTROLLER_STATE), QOS_DEPTH)
        self.diagnostics_publisher = self.create_publisher(
            DiagnosticArray, topics.DIAGNOSTICS, QOS_DEPTH)
        self.create_subscription(JointState, topics.relative(topics.JOINT_STATES),
                                 self._on_joint_state, JOINT_STATE_DEPTH, raw=True)
        self.create_subscription(JointState, topics.relative(topics.REFERENCE_STAMPED),
                                 self._on_stamped_reference, QOS_DEPTH, raw=True)
        if not self.loop.reference_sync:
            self.create_subscription(Float64, topics.relative(topics.REFERENCE),
                                     self._on_reference, QOS_DEPTH, raw=True)
        self._samples_seen = 0
        self.input_timer = self.create_timer(
            0.25 * self.parameters.config.safety.input_timeout, self._watch_input)
        self.diagnostics_timer = self.create_timer(
            self.parameters.values['diagnostics_period'], self._publish_diagnostics)

    def _new_loop(self, config: CraneConfig) -> ControlLoop:
        values = self.parameters.values
        return make_loop(config, values['controller_kind'],
                         reference_sync=bool(values['reference_sync']))

    # -- inputs ------------------------------------------------------------------------
    def _joint_columns(self, names) -> tuple | None:
        key = tuple(names)
        if key != self._joint_names_seen:
            self._joint_names_seen = key
            wanted = self.parameters.values['joints']
            self._joint_indices = tuple(key.index(name) for name in wanted) \
                if all(name in key for name in wanted) else None
        return self._joint_indices

    def _make_codecs(self) -> None:
        joints = self.parameters.values['joints']
        self.joint_state_decoder = JointStateDecoder(joints)
        self.reference_decoder = JointStateDecoder(joints[:1], position_only=True)
        self.command_encoder = labelled_array_encoder(joints[:1])
        self.theta_hat_encoder = labelled_array_encoder(topics.THETA_HAT_LABELS)
        self.state_encoder = labelled_array_encoder(DIAGNOSTIC_LABELS)
        self.float64_encoder = float64_encoder()

    def _decode(self, decode, data: bytes, topic: str):
        """``decode(data)``, or None after refusing an undecodable message."""
        try:
            return decode(data)
        except Exception as error:  # rclpy raises plain exceptions on malformed CDR
            self._refuse(f'undecodable {topic} message: {error}')
            return None

    def _on_joint_state(self, data: bytes) -> None:
        decoded = self._decode(self.joint_state_decoder.decode, data, 'joint_states')
        if decoded is None:
            return
        stamp, names, position, velocity, _ = decoded
        columns = self._joint_columns(names)
        if columns is None:
            self._refuse(f'joint_states lacks the joints {list(self.parameters.values["joints"])}'
                         f' (it has {list(names)})')
            return
        if len(position) != len(names):
            self._refuse(f'joint_states needs a position per name; got {len(names)} names, '
                         f'{len(position)} positions')
            return
        trolley, swing = columns
        if len(velocity) == len(names):
            x = (position[trolley], velocity[trolley], position[swing], velocity[swing])
        elif self.loop.estimate_velocity:
            x = (position[trolley], math.nan, position[swing], math.nan)
        else:
            self._refuse(f'joint_states needs a velocity per name; got {len(names)} names, '
                         f'{len(velocity)} velocities (for a driver that publishes positions '
                         f'only, set safety.velocity_source:=filtered_derivative)')
            return
        self._run(self.loop.on_measurement, stamp, x)

    def _on_reference(self, data: bytes) -> None:
        value = self._decode(decode_float64, data, 'reference')
        if value is not None:
            self._run(self.loop.on_reference, value)

    def _on_stamped_reference(self, data: bytes) -> None:
        decoded = self._decode(self.reference_decoder.decode, data, 'reference_stamped')
        if decoded is None:
            return
        stamp, _, position, _, _ = decoded
        if len(position) < 1:
            self._refuse('reference_stamped needs position[0] = x1d')
            return
        self._run(self.loop.on_reference, position[0], stamp)

    def _run(self, handler, *arguments) -> None:
        loop = self.loop
        try:
            output = handler(*arguments)
        except InvalidMeasurement as error:
            self._refuse(str(error))
            return
        if loop.restarts != self.restarts_seen:
            self.restarts_seen = loop.restarts
            self.get_logger().warning(f'controller restarted from theta_hat(t0): {loop.reason}')
        if output is not None:
            self.samples += 1
            self._publish(output)
            if loop.mode != RUNNING:
                self.get_logger().error(f'safe command {output.force:g} N: {loop.reason}',
                                        throttle_duration_sec=1.0)

    def _refuse(self, reason: str) -> None:
        self.refused += 1
        self.last_reason = reason
        self.get_logger().warning(f'sample dropped: {reason}', throttle_duration_sec=1.0)
        self._update_status()

    # -- outputs -----------------------------------------------------------------------
    @quiet_after_shutdown
    def _publish(self, output) -> None:
        self.command_publisher.publish(self.command_encoder.encode((output.force,)))
        self.theta_hat_publisher.publish(self.theta_hat_encoder.encode(output.theta_hat))
        self.disturbance_publisher.publish(
            self.float64_encoder.encode((output.disturbance_estimate,)))
        self.state_publisher.publish(self.state_encoder.encode(diagnostic_vector(output)))
        if self.level != DiagnosticStatus.OK or self.loop.mode != RUNNING:
            self._update_status()

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds / NANOSECONDS

    def _watch_input(self) -> None:
        """
        Note when valid samples last came (cheaper than a clock read per sample).

        Once none has come for safety.input_timeout, start publishing the safe command every
        control period. The age is measured on the node's clock, so a driver whose stamps are
        on another clock (or offset) is judged by when its samples arrive.
        """
        if self.samples != self._samples_seen:
            self._samples_seen = self.samples
            self.last_valid_time = self._now()
            if self.safe_timer is not None:
                self.destroy_timer(self.safe_timer)
                self.safe_timer = None
        elif self._input_stale() and self.safe_timer is None and \
                self.loop.last_stamp is not None:
            self._publish_safe()
            self.safe_timer = self.create_timer(1.0 / self.parameters.config.simulation.rate,
                                                self._publish_safe)
        self._update_status()

    def _input_stale(self) -> bool:
        last = self.last_valid_time
        return last is not None and \
            self._now() - last > self.parameters.config.safety.input_timeout

    def _publish_safe(self) -> None:
        """Publish the safe command of stale input (the loop's clock: the last stamp + age)."""
        loop = self.loop
        last_stamp, last_time = loop.last_stamp, self.last_valid_time
        if self.samples != self._samples_seen:  # valid input is back
            self._watch_input()
            return
        if last_stamp is None or last_time is None:
            return
        # last_valid_time is noted at a watchdog tick, up to input_timeout / 4 late: at least
        # input_timeout has passed once the node judged the input stale.
        age = int((self._now() - last_time) * NANOSECONDS)
        output = loop.on_silence(last_stamp + max(age, loop.timeout))
        if output is not None:
            self._publish(output)

    def _status(self) -> tuple:
        """(level, message): ERROR on a fault or stale input, WARN on dropped samples, else OK."""
        timeout = self.parameters.config.safety.input_timeout
        mode = self.loop.mode
        if mode == FAULT:
            # a swing fault, or the law failing numerically: the reason says which
            return DiagnosticStatus.ERROR, f'fault, safe command: {self.loop.reason}'
        if mode == STALE or (mode != RUNNING and self._input_stale()):
            return DiagnosticStatus.ERROR, (f'no valid joint state for more than {timeout:g} s, '
                                            f'safe command')
        if self.refused:
            return DiagnosticStatus.WARN, f'{self.refused} samples dropped: {self.last_reason}'
        if self.last_valid_time is None:
            return DiagnosticStatus.WARN, 'waiting for the first valid joint state'
        return DiagnosticStatus.OK, 'running'

    def _update_status(self) -> None:
        """Publish /diagnostics now if the level changed."""
        level, message = self._status()
        if level != self.level:
            self._publish_diagnostics(reset=False, level_message=(level, message))
        self.status_message = message

    def _publish_diagnostics(self, reset: bool = True,
                             level_message: tuple | None = None) -> None:
        self.level, self.status_message = \
            self._status() if level_message is None else level_message
        status = DiagnosticStatus(level=self.level, name=STATUS_NAME,
                                  message=self.status_message,
                                  hardware_id=self.get_fully_qualified_name())
        output = self.loop.controller.last_output
        theta = output.theta_hat if output is not None else (math.nan, math.nan)
        status.values = [
            KeyValue(key='controller_kind', value=self.parameters.values['controller_kind']),
            KeyValue(key='samples', value=str(self.samples)),
            KeyValue(key='samples_dropped', value=str(self.refused)),
            KeyValue(key='mode', value=self.loop.mode),
            KeyValue(key='restarts', value=str(self.loop.restarts)),
            KeyValue(key='last_drop_reason', value=self.last_reason),
            KeyValue(key='M_hat', value=repr(theta[0])),
            KeyValue(key='m_hat', value=repr(theta[1])),
        ]
        if reset:  # a periodic report covers the samples dropped since the last one
            self.refused = 0
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.diagnostics_publisher.publish(array)

    def _reconfigure(self, config: CraneConfig, names: set) -> None:
        """Restart the controller from theta_0 on a change of the law, model or gains."""
        if 'joints' in names:
            self._joint_names_seen = None
            self._make_codecs()
        if names & {'controller_kind', 'reference_sync'} or \
                any(name.startswith(('crane.', 'controller.', 'safety.', 'simulation.rate'))
                    for name in names):
            self.loop = self._new_loop(config)
            self.restarts_seen = 0
            self.get_logger().warning('controller parameters changed: the controller restarts '
                                      'from theta_hat(t0) at the next joint state')
        if 'safety.input_timeout' in names:
            self.input_timer.timer_period_ns = int(
                0.25 * NANOSECONDS * config.safety.input_timeout)
        if 'diagnostics_period' in names:
            self.diagnostics_timer.timer_period_ns = int(
                NANOSECONDS * self.parameters.values['diagnostics_period'])


def main(args=None, signals=None) -> int:
    """``ros2 run crane_adaptive controller``."""
    from .runtime import run_nodes
    return run_nodes([ControllerNode], args, signals=signals)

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

The service ``~/reset_estimate`` (std_srvs/Trigger) restarts the estimator for a known new
payload: fresh filters from the current theta_hat (or ``controller.initial_estimate``, by
``controller.reset_from``), answered with success and the theta_hat it starts from; refused
(success false, the reason) unless the node is active (docs/derivation.md, D15).

Inputs from a second source: more publishers on ``joint_states`` than
``joint_state_publishers`` (default 1), or more than one on a set-point topic (the graph's
count, looked at on every message and every watch), or joint-state or stamped set-point stamps
that interleave (:mod:`..core.sources`), latch the safe command with ERROR on /diagnostics
naming the publishers, until the topic has its publishers again and the node is deactivated
and activated (the resume; an activate while the second source is still there latches again).

Parameters that change the safety function or restart the law (their declaration says
``restart_law``: ``safety.*``, ``adaptation.*``, ``crane.*``, the ``controller.*`` gains and
settings, ``controller_kind``, ``joints``, ``reference_sync``, ``joint_state_publishers``,
``simulation.rate``) are set only while the node is inactive: while it commands, a
SetParameters request for one is refused with the reason (deactivate, set, activate). Set while
inactive, they are validated as always and take effect at activation. The rest
(``diagnostics_period``, ``controller.reset_from``, ...) may change while active. Every
accepted change and every refusal is logged with the old and the new values (/rosout).

It is a managed node (REP-2002, ``rclpy.lifecycle``): *configure* validates the parameters,
builds the loop and the subscriptions; *activate* starts commanding; *deactivate* sends the
safe command (with the brake: brakes the trolley to rest on the measured velocity, then zero),
stops commanding and keeps theta_hat, which the next *activate* starts from; *cleanup* drops
the loop; *shutdown* stops like deactivate from any state and ends the process. With
``autostart`` (default) it configures and activates itself at start. On SIGINT or SIGTERM
(:func:`runtime.run_nodes`), or when the node is destroyed while commanding, it stops the same
way and waits (at most ``STOP_DELIVERY_TIMEOUT`` s) until the drive's subscription has
acknowledged the last command. All decisions are the core's :class:`Supervisor`; this module
maps messages, timers and transitions to it.
"""

import time
from typing import Callable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.duration import Duration
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from .messages import decode_float64, float64_encoder, JointStateDecoder, labelled_array_encoder
from .parameters import joint_names_check, NodeParameter, NodeParameters, positive_check
from .runtime import destroy_on_failure, follow_clock, HISTORY_DEPTH, QOS_DEPTH
from .runtime import quiet_after_shutdown
from .. import topics
from ..core.config import AT_START, Bound, ConfigError, CraneConfig, RESTART_LAW
from ..core.control import ControllerOutput, DIAGNOSTIC_LABELS, diagnostic_vector
from ..core.controllers import CONTROLLER_KINDS, make_loop
from ..core.loop import BRAKE_STOP_LIMIT
from ..core.supervisor import Supervisor
from ..core.units import NANOSECONDS

# A controller that falls behind must act on the newest joint state, not work through a
# backlog of old ones (each an update with a stale state): keep only the latest.
JOINT_STATE_DEPTH = 1
STATUS_NAME = 'crane_adaptive: controller'
STOP_DELIVERY_TIMEOUT = 0.5  # s to wait for the drive to acknowledge the last command
LEVELS = {0: DiagnosticStatus.OK, 1: DiagnosticStatus.WARN, 2: DiagnosticStatus.ERROR}


def controller_parameters() -> list:
    """Return the controller node's own parameters (besides the library configuration)."""
    return [
        NodeParameter('joints', list(topics.JOINT_NAMES),
                      'Joint names to read from joint_states: [trolley, payload swing].',
                      joint_names_check, at_run_time=(RESTART_LAW,)),
        NodeParameter('controller_kind', 'adaptive',
                      f'Control law: one of {", ".join(CONTROLLER_KINDS)} (oracle: (3.23) '
                      f'with the true masses of crane.*; frozen: (3.23) with theta_hat(t0); '
                      f'lqr, energy: the baselines; zv, zvd: input shaping around a PID; '
                      f'smc: sliding mode).',
                      lambda kind: None if kind in CONTROLLER_KINDS
                      else f'must be one of {list(CONTROLLER_KINDS)}', at_run_time=(RESTART_LAW,)),
        NodeParameter('reference_sync', False,
                      'Pair each joint state with the reference_stamped set-point of the same '
                      'stamp, waiting for it (deterministic lockstep runs). Off: use the '
                      'latest set-point of either topic.', at_run_time=(RESTART_LAW,)),
        NodeParameter('joint_state_publishers', 1,
                      'Publishers joint_states has (a driver that publishes from more than one '
                      'process: more); more than this, or stamps that interleave, latch the '
                      'safe command (a second source). A set-point topic has one.',
                      lambda count: None if isinstance(count, int) and count >= 1
                      else 'must be an integer >= 1', Bound(low=1.0), at_run_time=(RESTART_LAW,)),
        NodeParameter('diagnostics_period', 1.0, 'Seconds between /diagnostics messages.',
                      positive_check, Bound(low=0.0, low_inclusive=False)),
        NodeParameter('autostart', True,
                      'Configure and activate at start (false: wait for the lifecycle '
                      'transitions, e.g. ros2 lifecycle set /controller configure).',
                      at_run_time=(AT_START,)),
    ]


class ControllerNode(LifecycleNode):
    """The adaptive controller as a managed node (see the module docstring)."""

    @destroy_on_failure
    def __init__(self, **kwargs) -> None:
        super().__init__('controller', **kwargs)
        self.parameters = NodeParameters(self, controller_parameters(), self._reconfigure,
                                         self._locked)
        self._publisher_counts: dict = {}  # input topic -> the count last looked at
        follow_clock(self)
        self.supervisor: Supervisor | None = None
        self.commanding = False  # active, or finishing a stop
        self.done = Future()  # completed at the shutdown transition (the process then ends)
        self._inputs: list = []
        self.watch_timer = None
        self.level = DiagnosticStatus.WARN
        self.status_message = 'unconfigured'
        # Seams for tests and benchmarks: called on each joint state's arrival, and with each
        # command just before it is published.
        self.joint_state_hook: Callable[[], None] | None = None
        self.output_hook: Callable[[ControllerOutput], None] | None = None
        self._make_codecs()
        # The command goes out through a plain publisher, not a lifecycle one: the safe command
        # of a deactivate or shutdown must still reach the drive while the node leaves active.
        self.command_publisher = self.create_publisher(
            Float64MultiArray, topics.relative(topics.EFFORT_COMMANDS), HISTORY_DEPTH)
        self.theta_hat_publisher = self.create_lifecycle_publisher(
            Float64MultiArray, topics.relative(topics.THETA_HAT), HISTORY_DEPTH)
        self.disturbance_publisher = self.create_lifecycle_publisher(
            Float64, topics.relative(topics.DISTURBANCE_ESTIMATE), HISTORY_DEPTH)
        self.state_publisher = self.create_lifecycle_publisher(
            Float64MultiArray, topics.relative(topics.CONTROLLER_STATE), HISTORY_DEPTH)
        self.diagnostics_publisher = self.create_publisher(
            DiagnosticArray, topics.DIAGNOSTICS, HISTORY_DEPTH)
        self.diagnostics_timer = self.create_timer(
            self.parameters.values['diagnostics_period'], self._publish_diagnostics)
        self.reset_service = self.create_service(Trigger, '~/reset_estimate',
                                                 self._on_reset_estimate)
        if self.parameters.values['autostart']:
            self._autostart()

    def _autostart(self) -> None:
        if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
            raise ConfigError(f'configure failed: {self.status_message}')
        if self.trigger_activate() != TransitionCallbackReturn.SUCCESS:
            raise ConfigError(f'activate failed: {self.status_message}')

    @property
    def loop(self):
        """Return the supervised ControlLoop (None while unconfigured)."""
        return None if self.supervisor is None else self.supervisor.loop

    # -- lifecycle ---------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Validate the parameters, build the loop and the subscriptions."""
        try:
            config = CraneConfig.from_parameters(self.parameters.config.to_parameters())
            self.supervisor = self._new_supervisor(config)
        except (ConfigError, ValueError, ArithmeticError) as error:
            self.status_message = f'invalid parameters: {error}'
            self.get_logger().error(f'configure failed: {error}')
            return TransitionCallbackReturn.FAILURE
        self._inputs = [
            self.create_subscription(JointState, topics.relative(topics.JOINT_STATES),
                                     self._on_joint_state, JOINT_STATE_DEPTH, raw=True),
            self.create_subscription(JointState, topics.relative(topics.REFERENCE_STAMPED),
                                     self._on_stamped_reference, QOS_DEPTH, raw=True)]
        if not self.supervisor.loop.reference_sync:
            self._inputs.append(self.create_subscription(
                Float64, topics.relative(topics.REFERENCE), self._on_reference, QOS_DEPTH,
                raw=True))
        self.watch_timer = self.create_timer(self.supervisor.watch_period, self._watch)
        self._update_status()
        return super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Start commanding (after a deactivate: from the theta_hat it had)."""
        if self.supervisor.stopping:
            for output in self.supervisor.resume():  # the last command of a stop still braking
                self._publish_command(output)
            self.get_logger().info('activated: commanding again from theta_hat = '
                                   f'{list(self.supervisor.loop.controller.theta_hat)}')
        self.commanding = True
        self._check_publishers()
        self._update_status()
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Send the safe command and stop commanding; theta_hat is kept."""
        self._stop('deactivated')
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Drop the loop and the subscriptions (unconfigured)."""
        self._stop('cleanup', at_once=True)
        self._release()
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop safely from any state, release everything; the process then ends."""
        self._stop('shutdown', at_once=True)
        self._release()
        if not self.done.done():
            self.done.set_result(True)
        return super().on_shutdown(state)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Handle a failed transition: zero force if commanding, back to unconfigured."""
        self.get_logger().error('lifecycle error processing: stopping with the safe command')
        self._stop('lifecycle error', at_once=True)
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def stop_safely(self, spin) -> None:
        """
        Stop commanding before the process exits (SIGINT, SIGTERM, destruction).

        ``spin(seconds)`` keeps the executor going meanwhile: a brake stop brakes on the
        measured velocity until the trolley is at rest (at most BRAKE_STOP_LIMIT s plus the
        input timeout). Then the final, zero command is sent and its delivery awaited.
        """
        supervisor = self.supervisor
        if supervisor is None or not self.commanding:
            return
        self._stop('the process is stopping')
        deadline = time.monotonic() + BRAKE_STOP_LIMIT + supervisor.loop.safety.input_timeout
        while self.commanding and time.monotonic() < deadline and self.context.ok():
            spin(0.01)
        self._stop('the process is stopping', at_once=True)

    def destroy_node(self) -> None:
        """Stop commanding first (the safe command, delivered), then destroy the node."""
        if getattr(self, 'commanding', False) and self.context.ok():
            self._stop('the node is destroyed', at_once=True)
        super().destroy_node()

    def _stop(self, reason: str, at_once: bool = False) -> None:
        """
        Stop commanding by the loop's stop (:meth:`ControlLoop.stop`): publish what it gives.

        ``at_once`` ends a brake stop with zero force (no time to brake). Once the stop is
        complete its last command's delivery is awaited.
        """
        supervisor = self.supervisor
        if supervisor is None or not self.commanding:
            return
        begins = not supervisor.stopping
        outputs = supervisor.stop(reason, at_once)
        for output in outputs:
            self._publish_command(output)
        if begins:
            self.get_logger().info(f'{reason}: safe command {outputs[0].force:g} N'
                                   + ('' if supervisor.stopped else ', braking to rest'))
        self._after_stop_output()
        self._update_status()

    def _after_stop_output(self) -> None:
        """Once the stop is complete: no longer commanding, the last command delivered."""
        if self.supervisor.stopped:
            self.commanding = False
            self._await_delivery()

    @quiet_after_shutdown
    def _await_delivery(self) -> None:
        if not self.command_publisher.wait_for_all_acked(
                Duration(nanoseconds=int(STOP_DELIVERY_TIMEOUT * NANOSECONDS))):
            self.get_logger().warning(
                f'the safe command was not acknowledged within {STOP_DELIVERY_TIMEOUT:g} s by '
                f'the {self.command_publisher.get_subscription_count()} subscriptions '
                f'(a drive gone, or not answering)')

    def _release(self) -> None:
        for subscription in self._inputs:
            self.destroy_subscription(subscription)
        self._inputs = []
        if self.watch_timer is not None:
            self.destroy_timer(self.watch_timer)
            self.watch_timer = None
        self.supervisor = None
        self.commanding = False
        self.status_message = 'unconfigured'

    def _new_supervisor(self, config: CraneConfig) -> Supervisor:
        values = self.parameters.values
        loop = make_loop(config, values['controller_kind'],
                         reference_sync=bool(values['reference_sync']))
        return Supervisor(loop, values['joints'], 1.0 / config.simulation.rate, self._log)

    def _log(self, event: str, text: str) -> None:
        logger = self.get_logger()
        if event == 'refused':
            logger.warning(f'sample dropped: {text}', throttle_duration_sec=1.0)
            self._update_status()
        elif event == 'restarted':
            logger.warning(text)
        elif event == 'safe_command':
            logger.error(text, throttle_duration_sec=1.0)
        elif event == 'safeguard':
            logger.warning(text)
            self._update_status()
        else:
            logger.error(text)

    # -- inputs ------------------------------------------------------------------------
    def _make_codecs(self) -> None:
        joints = self.parameters.values['joints']
        self.joint_state_decoder = JointStateDecoder(joints)
        self.reference_decoder = JointStateDecoder(joints[:1], position_only=True)
        self.command_encoder = labelled_array_encoder(joints[:1])
        self.theta_hat_encoder = labelled_array_encoder(topics.THETA_HAT_LABELS)
        self.state_encoder = labelled_array_encoder(DIAGNOSTIC_LABELS)
        self.float64_encoder = float64_encoder()

    def _decode(self, decode, data: bytes, topic: str):
        """
        Return ``decode(data)``, or None after refusing an undecodable message.

        None too once the node is unconfigured: a message the executor had already taken
        before cleanup or shutdown destroyed the subscription is dropped.
        """
        if self.supervisor is None:
            return None
        try:
            return decode(data)
        except Exception as error:  # rclpy raises plain exceptions on malformed CDR
            self.supervisor.refuse(f'undecodable {topic} message: {error}')
            return None

    def _on_joint_state(self, data: bytes) -> None:
        if self.joint_state_hook is not None:
            self.joint_state_hook()
        if not self.commanding:
            return
        self._check_publishers()
        decoded = self._decode(self.joint_state_decoder.decode, data, 'joint_states')
        if decoded is not None:
            stamp, names, position, velocity, _ = decoded
            self._publish(self.supervisor.on_joint_state(stamp, names, position, velocity))

    def _on_reference(self, data: bytes) -> None:
        self._check_publishers()
        value = self._decode(decode_float64, data, 'reference')
        if value is not None:
            self._publish(self.supervisor.on_reference(value))

    def _on_stamped_reference(self, data: bytes) -> None:
        self._check_publishers()
        decoded = self._decode(self.reference_decoder.decode, data, 'reference_stamped')
        if decoded is not None:
            self._publish(self.supervisor.on_stamped_reference(decoded[0], decoded[2]))

    def _on_reset_estimate(self, request, response):
        """~/reset_estimate: the supervisor restarts the estimator, if the node is active."""
        supervisor = self.supervisor
        if supervisor is None:
            response.success, response.message = False, 'not configured: configure and ' \
                'activate the controller first'
        elif not self.commanding:
            response.success, response.message = False, 'inactive: activate the controller ' \
                'first'
        else:
            response.success, response.message = supervisor.reset_estimate(
                self.parameters.config.controller.reset_from)
        if response.success:  # (rclpy: one severity per call site)
            self.get_logger().info(f'reset_estimate: {response.message}')
        else:
            self.get_logger().warning(f'reset_estimate refused: {response.message}')
        return response

    # -- outputs -----------------------------------------------------------------------
    def _publish(self, output) -> None:
        """Publish a command the supervisor gave (None: nothing is due)."""
        if output is None or not self.commanding:
            return
        supervisor = self.supervisor
        self._publish_command(output)
        if supervisor.stopping:
            self._after_stop_output()
        elif self.level != DiagnosticStatus.OK or not supervisor.loop.commanding_law:
            self._update_status()

    @quiet_after_shutdown
    def _publish_command(self, output: ControllerOutput) -> None:
        if self.output_hook is not None:
            self.output_hook(output)
        self.command_publisher.publish(self.command_encoder.encode((output.force,)))
        self.theta_hat_publisher.publish(self.theta_hat_encoder.encode(output.theta_hat))
        self.disturbance_publisher.publish(
            self.float64_encoder.encode((output.disturbance_estimate,)))
        self.state_publisher.publish(self.state_encoder.encode(diagnostic_vector(output)))

    def _now(self) -> int:
        return self.get_clock().now().nanoseconds

    def _watch(self) -> None:
        supervisor = self.supervisor
        if supervisor is None or not self.commanding:
            return
        period = supervisor.watch_period
        self._check_publishers()
        self._publish(supervisor.watch(self._now()))
        if self.supervisor is supervisor and supervisor.watch_period != period:
            self.watch_timer.timer_period_ns = int(supervisor.watch_period * NANOSECONDS)
            self.watch_timer.reset()
        self._update_status()

    def _status(self) -> tuple:
        """(level, message) of the supervisor, or of the lifecycle state when not active."""
        if self.supervisor is None:
            return DiagnosticStatus.WARN, 'unconfigured'
        if not self.commanding and not self.supervisor.stopping:
            return DiagnosticStatus.WARN, 'inactive, not commanding'
        level, message = self.supervisor.status(self._now())
        return LEVELS[level], message

    def _update_status(self) -> None:
        """Publish /diagnostics now if the level changed."""
        level, message = self._status()
        if level != self.level:
            self._publish_diagnostics(reset=False, level_message=(level, message))
        self.status_message = message

    @quiet_after_shutdown
    def _publish_diagnostics(self, reset: bool = True,
                             level_message: tuple | None = None) -> None:
        self.level, self.status_message = \
            self._status() if level_message is None else level_message
        status = DiagnosticStatus(level=self.level, name=STATUS_NAME,
                                  message=self.status_message,
                                  hardware_id=self.get_fully_qualified_name())
        status.values = [KeyValue(key='controller_kind',
                                  value=self.parameters.values['controller_kind'])]
        if self.supervisor is not None:
            status.values += [KeyValue(key=key, value=value)
                              for key, value in self.supervisor.report()]
            if reset:  # a periodic report covers the samples dropped since the last one
                self.supervisor.refused = 0
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.diagnostics_publisher.publish(array)

    def _locked(self) -> str:
        """Why a restart_law parameter may not change now ('' while inactive)."""
        if not self.commanding:
            return ''
        name = self.get_fully_qualified_name()
        return (f'refused while the controller is active (it is part of the safety function, '
                f'and a change restarts the law from theta_hat(t0)): deactivate the controller, '
                f'set it, activate it (ros2 lifecycle set {name} deactivate; ros2 param set '
                f'{name} ...; ros2 lifecycle set {name} activate)')

    def _check_publishers(self) -> None:
        """Give the supervisor each input topic's publisher count (names when it changes)."""
        supervisor = self.supervisor
        if supervisor is None:
            return
        expected = self.parameters.values['joint_state_publishers']
        for subscription in self._inputs:
            topic = subscription.topic_name
            count = subscription.get_publisher_count()
            allowed = expected if subscription is self._inputs[0] else 1  # [0]: joint_states
            if count <= allowed and topic not in supervisor.excess:
                continue
            seen = self._publisher_counts.get(topic)
            names = seen[1] if seen is not None and seen[0] == count else \
                self._publisher_names(topic)
            self._publisher_counts[topic] = (count, names)
            self._publish(supervisor.on_publishers(topic, count, allowed, names))

    def _publisher_names(self, topic: str) -> tuple:
        return tuple(sorted(
            f'{info.node_namespace.rstrip("/")}/{info.node_name}'
            for info in self.get_publishers_info_by_topic(topic)))

    def _reconfigure(self, config: CraneConfig, names: set) -> None:
        """Restart the controller from theta_0 on a change of the law, model or gains."""
        if 'joints' in names:
            self._make_codecs()
        # Which changes restart the law is each parameter's declaration (at_run_time); they
        # are refused while commanding (_locked), so this happens while inactive.
        at_run_time = self.parameters.at_run_time
        if self.supervisor is not None and any(
                RESTART_LAW in at_run_time.get(name, ()) for name in names):
            stopping = self.supervisor.stopping
            self.supervisor = self._new_supervisor(config)
            if stopping:
                self.supervisor.stop('parameters changed while stopped')
            self.get_logger().warning('controller parameters changed: the controller restarts '
                                      'from theta_hat(t0) at activation')
        if self.watch_timer is not None and 'safety.input_timeout' in names:
            self.watch_timer.timer_period_ns = int(self.supervisor.watch_period * NANOSECONDS)
        if 'diagnostics_period' in names:
            self.diagnostics_timer.timer_period_ns = int(
                NANOSECONDS * self.parameters.values['diagnostics_period'])


def main(args=None, signals=None) -> int:
    """``ros2 run crane_adaptive controller``."""
    from .runtime import run_nodes
    return run_nodes([ControllerNode], args, signals=signals)

"""The controller as a managed node, driven through the standard lifecycle services over DDS."""

from crane_adaptive import topics
from crane_adaptive.nodes.controller import ControllerNode
from crane_adaptive.nodes.plant import PlantNode
from crane_adaptive.nodes.reference import ReferenceNode
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from node_helpers import NodeRig, overrides
import pytest
from rclpy.node import Node
from std_msgs.msg import Float64, Float64MultiArray

# A short DREM window and a high gain, so that theta_hat moves within seconds.
FAST = {'controller.window': 0.5, 'controller.adaptation_gain': 1e6,
        'simulation.duration': 10000.0, 'command_timeout': 0.0}


class Operator:
    """What ``ros2 lifecycle set / get`` does: the standard services of /controller."""

    def __init__(self, rig: NodeRig, context) -> None:
        self.rig = rig
        self.node = rig.add(Node('operator', context=context))
        self.change = self.node.create_client(ChangeState, '/controller/change_state')
        self.get = self.node.create_client(GetState, '/controller/get_state')
        self.commands, self.theta_hat, self.setpoints = [], [], []
        self.node.create_subscription(Float64, topics.REFERENCE,
                                      lambda message: self.setpoints.append(message.data), 100)
        self.node.create_subscription(Float64MultiArray, topics.EFFORT_COMMANDS,
                                      lambda message: self.commands.append(message.data[0]),
                                      100)
        self.node.create_subscription(Float64MultiArray, topics.THETA_HAT,
                                      lambda message: self.theta_hat.append(tuple(message.data)),
                                      100)
        rig.spin_until(lambda: self.change.service_is_ready() and self.get.service_is_ready(),
                       what='the lifecycle services')

    def _call(self, client, request):
        future = client.call_async(request)
        self.rig.spin_until(future.done, what=f'{client.srv_name} to answer')
        return future.result()

    def state(self) -> str:
        return self._call(self.get, GetState.Request()).current_state.label

    def transition(self, transition_id: int) -> bool:
        request = ChangeState.Request()
        request.transition.id = transition_id
        return self._call(self.change, request).success

    def quiet_for(self, setpoints: int) -> bool:
        """Tell whether no command arrives while the reference publishes ``setpoints`` more."""
        before, heard = len(self.commands), len(self.setpoints)
        self.rig.spin_until(lambda: len(self.setpoints) >= heard + setpoints,
                            what=f'{setpoints} more set-points')
        return len(self.commands) == before


@pytest.fixture
def crane(ros_context):
    with NodeRig(ros_context) as rig:
        plant = rig.add(PlantNode(context=ros_context, parameter_overrides=overrides(FAST)))
        rig.add(ReferenceNode(context=ros_context, parameter_overrides=overrides(FAST)))
        controller = rig.add(ControllerNode(context=ros_context, parameter_overrides=overrides(
            {'autostart': False, 'controller.window': 0.5,
             'controller.adaptation_gain': 1e6})))
        yield rig, plant, controller, Operator(rig, ros_context)


def test_the_controller_commands_only_while_active_and_keeps_theta_hat_across_deactivate(crane):
    rig, plant, controller, operator = crane
    assert operator.state() == 'unconfigured' and controller.supervisor is None
    assert operator.quiet_for(30)  # 0.3 s of the reference's 100 Hz
    assert operator.transition(Transition.TRANSITION_CONFIGURE)
    assert operator.state() == 'inactive' and controller.supervisor is not None
    assert operator.quiet_for(30)  # configured, not commanding

    assert operator.transition(Transition.TRANSITION_ACTIVATE)
    assert operator.state() == 'active'
    initial = tuple(controller.parameters.config.controller.initial_estimate)
    rig.spin_until(lambda: len(operator.theta_hat) > 100 and
                   operator.theta_hat[-1] != pytest.approx(initial, rel=1e-3),
                   what='theta_hat to move away from theta_hat(t0)')
    rig.spin_until(lambda: abs(plant.command) > 100.0, what='a force on the trolley')

    assert operator.transition(Transition.TRANSITION_DEACTIVATE)
    assert operator.state() == 'inactive'
    rig.spin_until(lambda: operator.commands[-1] == 0.0 and plant.command == 0.0,
                   what='the safe command, applied')
    assert operator.quiet_for(50)  # and nothing after it
    kept = controller.loop.last_output.theta_hat
    assert kept != pytest.approx(initial, rel=1e-3)

    published = len(operator.theta_hat)
    assert operator.transition(Transition.TRANSITION_ACTIVATE)
    rig.spin_until(lambda: len(operator.theta_hat) > published + 5, what='commands again')
    assert operator.theta_hat[published] == pytest.approx(kept, rel=1e-6)
    assert controller.loop.restarts == 0

    assert operator.transition(Transition.TRANSITION_DEACTIVATE)
    assert operator.transition(Transition.TRANSITION_CLEANUP)
    assert operator.state() == 'unconfigured' and controller.supervisor is None
    assert not controller.done.done()
    assert operator.transition(Transition.TRANSITION_UNCONFIGURED_SHUTDOWN)
    assert operator.state() == 'finalized' and controller.done.done()


def test_shutdown_from_active_sends_the_safe_command_and_ends_the_node(crane):
    rig, plant, controller, operator = crane
    assert operator.transition(Transition.TRANSITION_CONFIGURE)
    assert operator.transition(Transition.TRANSITION_ACTIVATE)
    rig.spin_until(lambda: abs(plant.command) > 100.0, what='a force on the trolley')
    assert operator.transition(Transition.TRANSITION_ACTIVE_SHUTDOWN)
    rig.spin_until(lambda: operator.commands[-1] == 0.0 and plant.command == 0.0,
                   what='the safe command, applied')
    assert operator.state() == 'finalized'
    assert controller.done.done() and operator.quiet_for(30)


def test_autostart_commands_at_once_and_an_invalid_kind_is_refused_at_start(ros_context):
    from crane_adaptive.core.config import ConfigError

    with NodeRig(ros_context) as rig:
        controller = rig.add(ControllerNode(context=ros_context))
        assert controller._state_machine.current_state[0] == State.PRIMARY_STATE_ACTIVE
        assert controller.commanding
    with pytest.raises(ConfigError, match='controller_kind'):
        ControllerNode(context=ros_context, parameter_overrides=overrides(
            {'controller_kind': 'pid'}))


def test_reset_estimate_is_refused_unless_active_and_restarts_the_filters_when_active(crane):
    """
    Call ~/reset_estimate (std_srvs/Trigger) over DDS.

    Refused unconfigured and inactive; when active, the next command comes from fresh filters
    started at the theta_hat last sent (or at theta_hat(t0), by controller.reset_from).
    """
    from std_srvs.srv import Trigger

    rig, plant, controller, operator = crane
    client = operator.node.create_client(Trigger, '/controller/reset_estimate')
    rig.spin_until(client.service_is_ready, what='the reset_estimate service')

    def reset():
        return operator._call(client, Trigger.Request())

    answer = reset()
    assert not answer.success and 'not configured' in answer.message
    assert operator.transition(Transition.TRANSITION_CONFIGURE)
    answer = reset()
    assert not answer.success and 'inactive' in answer.message
    assert controller.loop.resets == 0

    sent = []  # (resets so far, the controller that computed it, theta_hat), as published
    controller.output_hook = lambda output: sent.append(
        (controller.loop.resets, controller.loop.controller, output.theta_hat))
    assert operator.transition(Transition.TRANSITION_ACTIVATE)
    initial = tuple(controller.parameters.config.controller.initial_estimate)
    rig.spin_until(lambda: len(sent) > 200 and
                   sent[-1][2] != pytest.approx(initial, rel=1e-3),
                   what='theta_hat to move away from theta_hat(t0)')
    old = controller.loop.controller
    old_time = old.time  # the estimator's clock [s of simulated time]
    answer = reset()
    assert answer.success, answer.message
    assert 'estimator restarted' in answer.message and controller.loop.resets == 1
    rig.spin_until(lambda: sum(1 for entry in sent if entry[0] == 1) > 20,
                   what='commands after the reset')
    before = [entry for entry in sent if entry[0] == 0]
    after = [entry for entry in sent if entry[0] == 1]
    assert before[-1][1] is old and all(entry[1] is not old for entry in after)
    assert after[0][2] == pytest.approx(before[-1][2], rel=1e-12)  # from the theta_hat sent
    assert f'{before[-1][2][0]:.6g}' in answer.message
    fresh = controller.loop.controller
    assert fresh.time < old_time  # its clock restarted at t0 with the filters
    assert controller.loop.restarts == 0 and controller.loop.mode == 'running'

    # controller.reset_from: initial_estimate restarts from theta_hat(t0) instead.
    from rclpy.parameter import Parameter
    supervisor = controller.supervisor
    assert controller.set_parameters(
        [Parameter('controller.reset_from', value='initial_estimate')])[0].successful
    assert controller.supervisor is supervisor  # read at the call: no restart for it
    rig.spin_until(lambda: controller.loop.controller.time > 1.0, what='more commands')
    sent.clear()
    answer = reset()
    assert answer.success and 'initial_estimate' in answer.message
    rig.spin_until(lambda: sum(1 for entry in sent if entry[0] == 2) > 5,
                   what='commands after the second reset')
    assert [entry for entry in sent if entry[0] == 2][0][2] == pytest.approx(initial, rel=1e-12)

    assert operator.transition(Transition.TRANSITION_DEACTIVATE)
    answer = reset()
    assert not answer.success and 'inactive' in answer.message

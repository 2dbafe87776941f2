"""
No one changes the crane's limits behind the operator's back (docs/ros.md, "Parameters").

A real ``controller`` process, driven as a new user would, with rclpy's SetParameters,
GetParameters and lifecycle ChangeState services and nothing else: every parameter whose
declaration says ``restart_law`` is refused while the controller is active (the reason says
how: deactivate, set, activate), accepted while it is inactive and applied at activation; no
request moves the command off its course or past its limit; each refusal and change is logged
with the old and the new value and recorded (/rosout, by the recorder node).
"""

import math
import signal

from crane_adaptive import topics
from crane_adaptive.core.config import (
    ConfigError, CraneConfig, INTEGER, load_config, parameter_specs, RESTART_LAW)
from crane_adaptive.nodes.controller import controller_parameters
from crane_adaptive.nodes.plant import PlantNode
from crane_adaptive.nodes.recorder import RecorderNode
from crane_adaptive.nodes.reference import ReferenceNode
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from mcap_ros2.reader import read_ros2_messages
from node_helpers import Listener, NodeRig, overrides
from process_helpers import executable, problems, start, stop
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.parameter import Parameter, parameter_value_to_python
from std_msgs.msg import Float64MultiArray

PAPER_YAML = 'config/paper.yaml'
# A short DREM window and a high gain, so that theta_hat moves within a second or two.
FAST = {'controller.window': 0.5, 'controller.adaptation_gain': 1e6}
PLANT = {'simulation.duration': 10000.0, 'command_timeout': 0.0}
# Three requests that change the safety function while commanding; each once succeeded.
REQUESTS = {'safety.max_effort': 5e6, 'safety.swing_limit': 1.5, 'controller_kind': 'lqr'}
OWN_CHANGES = {'joints': [topics.PAYLOAD_JOINT, topics.TROLLEY_JOINT], 'controller_kind': 'lqr',
               'reference_sync': True, 'joint_state_publishers': 2}


def current_values() -> dict:
    values = load_config(PAPER_YAML).to_parameters()
    values.update(FAST)
    values.update({parameter.name: parameter.default for parameter in controller_parameters()})
    return values


def locked_names() -> list:
    """Every parameter of the controller that is set only while it is inactive."""
    names = [spec.name for spec in parameter_specs() if spec.locked_while_active]
    return names + [parameter.name for parameter in controller_parameters()
                    if RESTART_LAW in parameter.at_run_time]


def changed(name: str, values: dict):
    """Return a valid value other than the current one (the current one if none is found)."""
    if name in OWN_CHANGES:
        return OWN_CHANGES[name]
    value = values[name]
    spec = next(spec for spec in parameter_specs() if spec.name == name)
    if spec.choices:
        candidates = [choice for choice in spec.choices if choice != value]
    elif spec.kind == INTEGER:
        candidates = [value + 1, value - 1]
    elif isinstance(value, list):
        candidates = [[value[0] * 1.01 + 0.01, *value[1:]], [value[0] * 0.99, *value[1:]]]
    else:
        candidates = [value * 1.01, value * 0.99, value + 1.0, value + 0.5, value + 0.01]
    config = {name: v for name, v in values.items() if '.' in name}
    for candidate in candidates:
        if same(candidate, value):
            continue
        try:
            CraneConfig.from_parameters({**config, name: candidate})
        except ConfigError:
            continue
        return candidate
    return value


class Operator:
    """The controller's parameter and lifecycle services, as ``ros2 param`` would call them."""

    def __init__(self, rig: NodeRig, listener: Listener) -> None:
        self.rig = rig
        node = listener
        self.set = node.create_client(SetParameters, '/controller/set_parameters')
        self.get = node.create_client(GetParameters, '/controller/get_parameters')
        self.change = node.create_client(ChangeState, '/controller/change_state')
        rig.spin_until(lambda: all(client.service_is_ready()
                                   for client in (self.set, self.get, self.change)),
                       timeout=60.0, what='the controller process and its services')

    def _call(self, client, request):
        future = client.call_async(request)
        self.rig.spin_until(future.done, what=f'{client.srv_name} to answer')
        return future.result()

    def set_parameter(self, name: str, value):
        request = SetParameters.Request()
        request.parameters = [Parameter(name, value=value).to_parameter_msg()]
        (result,) = self._call(self.set, request).results
        return result

    def value(self, name: str):
        request = GetParameters.Request()
        request.names = [name]
        (value,) = self._call(self.get, request).values
        value = parameter_value_to_python(value)
        return list(value) if isinstance(value, (list, tuple)) or hasattr(value, 'tolist') \
            else value

    def transition(self, transition_id: int) -> bool:
        request = ChangeState.Request()
        request.transition.id = transition_id
        return self._call(self.change, request).success


def same(a, b) -> bool:
    if isinstance(a, list) or isinstance(b, list):
        return list(a) == list(b)
    return a == b


def test_limits_are_set_only_while_the_controller_is_inactive(ros_context, tmp_path):
    values = current_values()
    names = locked_names()
    record = tmp_path / 'rosout.mcap'
    fast = [item for name, value in FAST.items() for item in ('-p', f'{name}:={value}')]
    process = start([executable('controller'), '--ros-args', '--params-file', PAPER_YAML,
                     *fast])
    result = None
    try:
        with NodeRig(ros_context, executor='single') as rig:
            rig.add(PlantNode(context=ros_context, parameter_overrides=overrides(PLANT)))
            rig.add(ReferenceNode(context=ros_context))
            recorder = rig.add(RecorderNode(context=ros_context, parameter_overrides=overrides(
                {'output': str(record), 'topics': [topics.ROSOUT]})))
            listener = rig.add(Listener(ros_context))
            commands = listener.commands()
            theta_hat = listener.listen(topics.THETA_HAT, Float64MultiArray,
                                        lambda message: tuple(message.data))
            diagnostics = listener.diagnostics()
            operator = Operator(rig, listener)
            initial = tuple(values['controller.initial_estimate'])
            rig.spin_until(lambda: len(theta_hat) > 50 and theta_hat[-1] != initial,
                           timeout=60.0, what='the controller commanding, theta_hat moving')

            # -- active: every request is refused, and nothing changes ---------------------
            requests = [*REQUESTS.items(), *((name, changed(name, values)) for name in names)]
            for name, value in requests:
                answer = operator.set_parameter(name, value)
                assert not answer.successful, f'{name} = {value!r} was accepted while active'
                assert 'deactivate' in answer.reason and 'activate' in answer.reason, name
                assert same(operator.value(name), values[name]), name
            sent = len(commands)
            rig.spin_until(lambda: len(commands) > sent + 20, what='commands after the requests')
            assert [status for status in diagnostics if status.values.get('restarts') not in
                    (None, '0')] == [], 'a refused request restarted the law'
            moved = next(index for index, theta in enumerate(theta_hat) if theta != initial)
            assert initial not in theta_hat[moved:], 'theta_hat went back to theta_hat(t0)'
            assert all(math.isfinite(force) and abs(force) <= values['safety.max_effort']
                       for (force,) in commands)

            # -- inactive: each is accepted (and set back); the three stay -----------------
            assert operator.transition(Transition.TRANSITION_DEACTIVATE)
            rig.spin_for(0.3)  # the stop's safe command arrives (not an assertion)
            quiet = len(commands)
            tried = 0
            for name in names:
                value = changed(name, values)
                answer = operator.set_parameter(name, value)
                assert answer.successful, f'{name} = {value!r} refused while inactive: ' \
                    f'{answer.reason}'
                assert same(operator.value(name), value), name
                assert operator.set_parameter(name, values[name]).successful, name
                tried += not same(value, values[name])
            assert tried >= len(names) - 1  # a changed value for every one but projection
            for name, value in REQUESTS.items():
                assert operator.set_parameter(name, value).successful, name
            assert len(commands) == quiet, 'commands while inactive'

            # -- activated: applied ----------------------------------------------------------
            estimated = len(theta_hat)
            assert operator.transition(Transition.TRANSITION_ACTIVATE)
            since = len(diagnostics)
            rig.spin_until(lambda: any(status.values.get('controller_kind') == 'lqr'
                                       for status in diagnostics[since:]) and
                           len(commands) > quiet + 50, what='the lqr law commanding')
            assert all(math.isfinite(force) and abs(force) <= REQUESTS['safety.max_effort']
                       for (force,) in commands[quiet:])
            # the lqr baseline reports its nominal masses theta_hat(t0): the new law commands
            assert set(theta_hat[estimated:]) == {initial}
            rig.executor.remove_node(recorder)
            recorder.destroy_node()
            rig.nodes.remove(recorder)
    finally:
        result = stop(process, signal.SIGINT)
    assert not problems('controller', *result)
    output = result[1]
    assert 'parameter change refused: safety.max_effort: 20000.0 -> 5000000.0' in output
    assert 'parameter changed: safety.max_effort: 20000.0 -> 5000000.0' in output
    assert "parameter change refused: controller_kind: 'adaptive' -> 'lqr'" in output
    with open(record, 'rb') as stream:
        logged = [message.ros_msg.msg for message in read_ros2_messages(stream)
                  if message.ros_msg.name == 'controller']
    assert any(line.startswith('parameter change refused: safety.swing_limit: 1.0 -> 1.5')
               for line in logged)
    assert 'parameter changed: safety.swing_limit: 1.0 -> 1.5' in logged

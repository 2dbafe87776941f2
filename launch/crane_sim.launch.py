"""
Start the simulated crane: plant, reference, controller and visualizer, optionally recorded.

    ros2 launch crane_adaptive crane_sim.launch.py [params_file:=FILE] [duration:=S]
        [controller_kind:=adaptive|oracle|frozen|lqr|energy|zv|zvd|smc] [clock:=lockstep|wall]
        [namespace:=NS] [record:=PATH.mcap] [visualizer:=true|false] [foxglove_port:=PORT]

``clock:=lockstep`` (the default): the nodes run on simulated time, the plant publishes /clock
and waits for each step's command, the controller pairs each joint state with the set-point of
the same stamp; as fast as the loop goes, the same numbers every run. ``clock:=wall``: the
system clock, the plant at ``simulation.rate`` with the last command held.

``duration`` (default: the params file's ``simulation.duration``) is given to every node.
``record:=PATH`` starts the ``recorder`` on every topic, and the plant 2 s after it; the plant
then waits for both the controller and the recorder before its first step (on either clock), so
the first steps are recorded, and in lockstep later for the recorder whenever it falls behind
(its ``recorder/progress``), so that every step is recorded. ``visualizer:=true`` (the
default) runs the ``visualizer``: the crane's markers on ``crane/markers`` (recorded too), and
with ``foxglove_port:=8765`` the scene live over the Foxglove WebSocket protocol. The launch
ends when the plant does (at the end of the simulation): the other nodes get SIGINT and stop
cleanly. A node that exits with a non-zero status (a refused parameter, a diverged simulation)
ends the launch with status 1; a misspelt argument, a missing or refused ``params_file``, a
wrong ``duration`` or ``controller_kind`` are refused with one line before any node starts.
Without launch, ``bringup`` runs the same composition in one process.
"""

from crane_adaptive.nodes.launching import check_launch_parameters, end_on_failure
from crane_adaptive.nodes.launching import launch_number, refuse_launch_arguments
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction
from launch.actions import RegisterEventHandler, TimerAction
from launch.event_handlers import OnProcessExit, OnProcessStart
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

CLOCKS = ('lockstep', 'wall')
RECORDER_HEAD_START = 2.0  # s from the recorder's start to the plant's: DDS discovery


def launch_nodes(context, declared):
    """Build the nodes from the argument values, refused with one line if they are wrong."""
    def argument(name):
        return LaunchConfiguration(name).perform(context).strip()

    refuse_launch_arguments(context.argv, declared)
    clock = argument('clock')
    if clock not in CLOCKS:
        raise RuntimeError(f'clock:={clock} is not one of {", ".join(CLOCKS)}')
    lockstep = clock == 'lockstep'
    record = argument('record')
    namespace = argument('namespace')
    common = {'use_sim_time': lockstep}
    if argument('duration'):
        common['simulation.duration'] = launch_number('duration', argument('duration'))
    params_file = argument('params_file')
    port = launch_number('foxglove_port', argument('foxglove_port'), int)
    check_launch_parameters(params_file, {**common, 'foxglove_port': port,
                                          'controller_kind': argument('controller_kind')})
    nodes = []

    def node(executable, *overrides, **options):
        nodes.append(Node(package='crane_adaptive', executable=executable, name=executable,
                          namespace=namespace, output='screen',
                          parameters=[params_file, common, *overrides], **options))
        return nodes[-1]

    visualizer = argument('visualizer').lower() in ('true', '1', 'yes', 'on')
    plant_parameters = {'lockstep': lockstep}
    if record or visualizer:
        # joint_states subscribers: the controller, the recorder, the visualizer
        plant_parameters['min_subscribers'] = 1 + bool(record) + visualizer
    plant = node('plant', plant_parameters)
    actions = [
        node('reference'),
        node('controller', {'controller_kind': argument('controller_kind'),
                            'reference_sync': lockstep}),
        RegisterEventHandler(OnProcessExit(
            target_action=plant,
            on_exit=[EmitEvent(event=Shutdown(reason='simulation finished'))])),
    ]
    if visualizer:
        actions.append(node('visualizer', {'foxglove_port': port}))
    if not record:
        return [plant] + actions + end_on_failure(nodes)
    # The plant waits for the recorder's joint_states subscription, not for its others:
    # starting it once the recorder has discovered the other nodes records the first steps.
    recorder = Node(package='crane_adaptive', executable='recorder', name='recorder',
                    namespace=namespace, output='screen',
                    parameters=[{'use_sim_time': lockstep, 'output': record}])
    return [recorder, RegisterEventHandler(OnProcessStart(
        target_action=recorder,
        on_start=[TimerAction(period=RECORDER_HEAD_START, actions=[plant])]))] + actions \
        + end_on_failure(nodes + [recorder])


def generate_launch_description():
    """Declare the arguments; the nodes are built once their values are known."""
    arguments = [
        DeclareLaunchArgument(
            'params_file', description='ROS 2 params file for every node',
            default_value=PathJoinSubstitution(
                [FindPackageShare('crane_adaptive'), 'config', 'paper.yaml'])),
        DeclareLaunchArgument(
            'duration', default_value='',
            description="simulated seconds (simulation.duration); '' keeps the params file's"),
        DeclareLaunchArgument(
            'controller_kind', default_value='adaptive',
            description='adaptive, or a baseline: oracle, frozen, lqr, energy, zv, zvd, smc'),
        DeclareLaunchArgument(
            'clock', default_value='lockstep', choices=list(CLOCKS),
            description='lockstep: simulated time, deterministic; wall: the system clock'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of every node and its topics'),
        DeclareLaunchArgument(
            'record', default_value='',
            description="MCAP file to record every topic to ('' records nothing)"),
        DeclareLaunchArgument(
            'visualizer', default_value='true', choices=['true', 'false'],
            description='run the visualizer (crane/markers, recorded with the rest)'),
        DeclareLaunchArgument(
            'foxglove_port', default_value='0',
            description="the visualizer's live Foxglove WebSocket port (0: off; e.g. 8765)"),
    ]
    return LaunchDescription(arguments + [OpaqueFunction(
        function=launch_nodes, kwargs={'declared': [item.name for item in arguments]})])

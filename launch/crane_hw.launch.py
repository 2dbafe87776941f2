"""
Start the reference and the controller against a real crane's driver (wall clock).

    ros2 launch crane_adaptive crane_hw.launch.py [params_file:=FILE] [namespace:=NS]
        [joints:=trolley,pendulum] [joint_states_topic:=/joint_states]
        [command_topic:=/effort_controller/commands]

The driver (e.g. ros2_control's joint_state_broadcaster and a JointGroupEffortController on
the trolley joint) publishes the joint states and takes the effort commands; the controller's
``joint_states`` and ``effort_controller/commands`` are remapped to those topics. ``joints``
names the trolley and the swing joint, comma-separated or as a YAML list; the reference's
stamped set-point carries the first. Set DDS to reach the driver's host, e.g.
``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET ROS_DOMAIN_ID=0``.

The nodes load ``config/paper.yaml`` and then ``params_file``, by default ``config/crane.yaml``:
the safeguards of adaptation on, with the paper's crane as the data sheet
(docs/hardware.md says how to fill in your crane's). A misspelt argument or a missing or
refused params file is refused with one line before a node starts; a node that exits with a
non-zero status ends the launch with status 1.
"""

from crane_adaptive.nodes.launching import check_launch_parameters, end_on_failure
from crane_adaptive.nodes.launching import refuse_launch_arguments
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare
import yaml


def joint_names(text: str) -> list:
    """Parse 'a,b' or "['a', 'b']" into ['a', 'b']."""
    text = text.strip()
    names = yaml.safe_load(text) if text.startswith('[') else text.split(',')
    names = [str(name).strip() for name in names if str(name).strip()]
    if len(names) != 2:
        raise RuntimeError(f'joints:={text} must name two joints: the trolley, the swing')
    return names


def launch_nodes(context, declared):
    """Build the nodes from the argument values, refused with one line if they are wrong."""
    def argument(name):
        return LaunchConfiguration(name).perform(context).strip()

    refuse_launch_arguments(context.argv, declared)
    joints = joint_names(argument('joints'))
    namespace = argument('namespace')
    paper = PathJoinSubstitution([FindPackageShare('crane_adaptive'), 'config', 'paper.yaml'])
    params_files = [paper.perform(context), argument('params_file')]
    check_launch_parameters(params_files, {'joints': joints})
    wall_clock = {'use_sim_time': False}
    nodes = [
        Node(package='crane_adaptive', executable='reference', name='reference',
             namespace=namespace, output='screen',
             parameters=[*params_files, wall_clock, {'trolley_joint': joints[0]}]),
        Node(package='crane_adaptive', executable='controller', name='controller',
             namespace=namespace, output='screen',
             parameters=[*params_files, wall_clock, {'joints': joints}],
             remappings=[('joint_states', argument('joint_states_topic')),
                         ('effort_controller/commands', argument('command_topic'))]),
    ]
    return nodes + end_on_failure(nodes)


def generate_launch_description():
    """Declare the arguments; the nodes are built once their values are known."""
    arguments = [
        DeclareLaunchArgument(
            'params_file', description='ROS 2 params file on top of config/paper.yaml (the '
                                       'crane, its data sheet, the gains, the limits)',
            default_value=PathJoinSubstitution(
                [FindPackageShare('crane_adaptive'), 'config', 'crane.yaml'])),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of both nodes'),
        DeclareLaunchArgument(
            'joints', default_value='trolley_joint,payload_swing_joint',
            description="trolley and swing joint names: 'a,b' or \"['a', 'b']\""),
        DeclareLaunchArgument('joint_states_topic', default_value='/joint_states',
                              description="the driver's sensor_msgs/JointState topic"),
        DeclareLaunchArgument(
            'command_topic', default_value='/effort_controller/commands',
            description="the driver's std_msgs/Float64MultiArray effort command topic"),
    ]
    return LaunchDescription(arguments + [OpaqueFunction(
        function=launch_nodes, kwargs={'declared': [item.name for item in arguments]})])

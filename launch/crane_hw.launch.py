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
(docs/hardware.md says how to fill in your crane's).
"""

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


def launch_nodes(context):
    """Build the nodes from the argument values."""
    def argument(name):
        return LaunchConfiguration(name).perform(context).strip()

    joints = joint_names(argument('joints'))
    namespace = argument('namespace')
    paper = PathJoinSubstitution([FindPackageShare('crane_adaptive'), 'config', 'paper.yaml'])
    params_files = [paper.perform(context), argument('params_file')]
    wall_clock = {'use_sim_time': False}
    return [
        Node(package='crane_adaptive', executable='reference', name='reference',
             namespace=namespace, output='screen',
             parameters=[*params_files, wall_clock, {'trolley_joint': joints[0]}]),
        Node(package='crane_adaptive', executable='controller', name='controller',
             namespace=namespace, output='screen',
             parameters=[*params_files, wall_clock, {'joints': joints}],
             remappings=[('joint_states', argument('joint_states_topic')),
                         ('effort_controller/commands', argument('command_topic'))]),
    ]


def generate_launch_description():
    """Declare the arguments; the nodes are built once their values are known."""
    return LaunchDescription([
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
        OpaqueFunction(function=launch_nodes),
    ])

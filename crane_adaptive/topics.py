"""
Topic and joint names shared by the ROS nodes, the recordings and the figures.

They follow ros2_control: joint_state_broadcaster publishes ``joint_states``; a
JointGroupEffortController named ``effort_controller`` takes ``effort_controller/commands``.
The constants are the names as recorded (resolved in the root namespace); the nodes create
their publishers and subscriptions with :func:`relative` names, so that ``--ros-args -r`` and
namespaces apply to them.
"""

JOINT_STATES = '/joint_states'
REFERENCE = '/reference'
REFERENCE_STAMPED = '/reference_stamped'
EFFORT_COMMANDS = '/effort_controller/commands'
THETA_HAT = '/controller/theta_hat'
DISTURBANCE_ESTIMATE = '/controller/disturbance_estimate'
CONTROLLER_STATE = '/controller/state'
PLANT_DISTURBANCE = '/plant/disturbance'
DIAGNOSTICS = '/diagnostics'
CLOCK = '/clock'
ROSOUT = '/rosout'  # rcl_interfaces/Log: every node's log (rcl publishes it)
PARAMETER_EVENTS = '/parameter_events'  # rcl_interfaces/ParameterEvent (rclpy publishes it)
MARKERS = '/crane/markers'  # visualization_msgs/MarkerArray (the visualizer)
TRUE_THETA = '/crane/theta'  # the true masses [M, m] when known (the visualizer)
SCENE = '/crane/scene'  # foxglove.SceneUpdate, live over the Foxglove WebSocket only
# rosgraph_msgs/Clock: the newest /clock a recorder has recorded (the lockstep plant waits)
RECORDER_PROGRESS = '/recorder/progress'

TROLLEY_JOINT = 'trolley_joint'
PAYLOAD_JOINT = 'payload_swing_joint'
JOINT_NAMES = (TROLLEY_JOINT, PAYLOAD_JOINT)

THETA_HAT_LABELS = ('M_hat', 'm_hat')
TRUE_THETA_LABELS = ('M', 'm')
EFFORT_LABELS = (TROLLEY_JOINT,)


def relative(topic: str) -> str:
    """Return the node-relative name of a root-namespace topic: ``/a/b`` -> ``a/b``."""
    return topic.lstrip('/')

"""Topic and joint names shared by the simulator's recording, the figures and the ROS nodes.

They follow ros2_control: joint_state_broadcaster publishes ``/joint_states``;
a JointGroupEffortController named ``effort_controller`` takes ``/effort_controller/commands``.
"""

JOINT_STATES = '/joint_states'
REFERENCE = '/reference'
EFFORT_COMMANDS = '/effort_controller/commands'
THETA_HAT = '/controller/theta_hat'
DISTURBANCE_ESTIMATE = '/controller/disturbance_estimate'
CONTROLLER_STATE = '/controller/state'
PLANT_DISTURBANCE = '/plant/disturbance'

TROLLEY_JOINT = 'trolley'
PAYLOAD_JOINT = 'payload'
JOINT_NAMES = (TROLLEY_JOINT, PAYLOAD_JOINT)

THETA_HAT_LABELS = ('M_hat', 'm_hat')
EFFORT_LABELS = (TROLLEY_JOINT,)

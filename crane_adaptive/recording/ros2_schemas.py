"""
ROS 2 message definitions (``ros2msg`` schema texts) for the recorded message types.

The texts are embedded so that recordings can be written without a ROS installation.  The
per-type constants are verbatim copies of the Jazzy ``.msg`` files; the full schema texts are
concatenated exactly as rosbag2 (``rosbag2_cpp::LocalMessageDefinitionSource``) does it: the
top-level ``.msg`` text, then for every dependency (depth-first, each dependency set sorted,
each type once) a newline, a line of 80 ``=`` characters, a line ``MSG: pkg/Name`` and the
dependency's ``.msg`` text.
"""

# Verbatim copy of std_msgs/Float64.msg (ROS 2 Jazzy).
FLOAT64_MSG = """\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

float64 data
"""


# Verbatim copy of std_msgs/Float64MultiArray.msg (ROS 2 Jazzy).
FLOAT64_MULTIARRAY_MSG = """\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

# Please look at the MultiArrayLayout message definition for
# documentation on all multiarrays.

MultiArrayLayout  layout        # specification of data layout
float64[]         data          # array of data
"""


# Verbatim copy of std_msgs/MultiArrayLayout.msg (ROS 2 Jazzy).
MULTIARRAY_LAYOUT_MSG = """\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

# The multiarray declares a generic multi-dimensional array of a
# particular data type.  Dimensions are ordered from outer most
# to inner most.
#
# Accessors should ALWAYS be written in terms of dimension stride
# and specified outer-most dimension first.
#
# multiarray(i,j,k) = data[data_offset + dim_stride[1]*i + dim_stride[2]*j + k]
#
# A standard, 3-channel 640x480 image with interleaved color channels
# would be specified as:
#
# dim[0].label  = "height"
# dim[0].size   = 480
# dim[0].stride = 3*640*480 = 921600  (note dim[0] stride is just size of image)
# dim[1].label  = "width"
# dim[1].size   = 640
# dim[1].stride = 3*640 = 1920
# dim[2].label  = "channel"
# dim[2].size   = 3
# dim[2].stride = 3
#
# multiarray(i,j,k) refers to the ith row, jth column, and kth channel.

MultiArrayDimension[] dim # Array of dimension properties
uint32 data_offset        # padding bytes at front of data
"""


# Verbatim copy of std_msgs/MultiArrayDimension.msg (ROS 2 Jazzy).
MULTIARRAY_DIMENSION_MSG = """\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

string label   # label of given dimension
uint32 size    # size of given dimension (in type units)
uint32 stride  # stride of given dimension
"""


# Verbatim copy of sensor_msgs/JointState.msg (ROS 2 Jazzy).
JOINT_STATE_MSG = """\
# This is a message that holds data to describe the state of a set of torque controlled joints.
#
# The state of each joint (revolute or prismatic) is defined by:
#  * the position of the joint (rad or m),
#  * the velocity of the joint (rad/s or m/s) and
#  * the effort that is applied in the joint (Nm or N).
#
# Each joint is uniquely identified by its name
# The header specifies the time at which the joint states were recorded. All the joint states
# in one message have to be recorded at the same time.
#
# This message consists of a multiple arrays, one for each part of the joint state.
# The goal is to make each of the fields optional. When e.g. your joints have no
# effort associated with them, you can leave the effort array empty.
#
# All arrays in this message should have the same size, or be empty.
# This is the only way to uniquely associate the joint name with the correct
# states.

std_msgs/Header header

string[] name
float64[] position
float64[] velocity
float64[] effort
"""


# Verbatim copy of std_msgs/Header.msg (ROS 2 Jazzy).
HEADER_MSG = """\
# Standard metadata for higher-level stamped data types.
# This is generally used to communicate timestamped data
# in a particular coordinate frame.

# Two-integer timestamp that is expressed as seconds and nanoseconds.
builtin_interfaces/Time stamp

# Transform frame with which this data is associated.
string frame_id
"""


# Verbatim copy of builtin_interfaces/Time.msg (ROS 2 Jazzy).
TIME_MSG = """\
# This message communicates ROS Time defined here:
# https://design.ros2.org/articles/clock_and_time.html

# The seconds component, valid over all int32 values.
int32 sec

# The nanoseconds component, valid in the range [0, 1e9), to be added to the seconds component.\x20
# e.g.
# The time -1.7 seconds is represented as {sec: -2, nanosec: 3e8}
# The time 1.7 seconds is represented as {sec: 1, nanosec: 7e8}
uint32 nanosec
"""


SEPARATOR_LINE = '=' * 80

# Every .msg definition embedded here, keyed by its full ROS type name.
MSG_DEFINITIONS = {
    'std_msgs/msg/Float64': FLOAT64_MSG,
    'std_msgs/msg/Float64MultiArray': FLOAT64_MULTIARRAY_MSG,
    'std_msgs/msg/MultiArrayLayout': MULTIARRAY_LAYOUT_MSG,
    'std_msgs/msg/MultiArrayDimension': MULTIARRAY_DIMENSION_MSG,
    'sensor_msgs/msg/JointState': JOINT_STATE_MSG,
    'std_msgs/msg/Header': HEADER_MSG,
    'builtin_interfaces/msg/Time': TIME_MSG,
}


def concatenate_definitions(top_level_text, dependencies):
    """
    Concatenate a top-level definition and its dependencies the way rosbag2 does.

    :param top_level_text: the ``.msg`` text of the top-level type.
    :param dependencies: ``(name, msg_text)`` pairs in rosbag2 order, where ``name`` is the type
        name as rosbag2 prints it after ``MSG:`` (``pkg/Name``, without ``/msg/``).
    :return: the complete ``ros2msg`` schema text.
    """
    parts = [top_level_text]
    for name, text in dependencies:
        parts.append(f'\n{SEPARATOR_LINE}\nMSG: {name}\n{text}')
    return ''.join(parts)


FLOAT64_SCHEMA_NAME = 'std_msgs/msg/Float64'
FLOAT64_SCHEMA = FLOAT64_MSG

FLOAT64_MULTIARRAY_SCHEMA_NAME = 'std_msgs/msg/Float64MultiArray'
FLOAT64_MULTIARRAY_SCHEMA = concatenate_definitions(
    FLOAT64_MULTIARRAY_MSG,
    [
        ('std_msgs/MultiArrayLayout', MULTIARRAY_LAYOUT_MSG),
        ('std_msgs/MultiArrayDimension', MULTIARRAY_DIMENSION_MSG),
    ],
)

JOINT_STATE_SCHEMA_NAME = 'sensor_msgs/msg/JointState'
JOINT_STATE_SCHEMA = concatenate_definitions(
    JOINT_STATE_MSG,
    [
        ('std_msgs/Header', HEADER_MSG),
        ('builtin_interfaces/Time', TIME_MSG),
    ],
)

# Complete schema texts, keyed by schema name (the MCAP Schema record name).
SCHEMAS = {
    FLOAT64_SCHEMA_NAME: FLOAT64_SCHEMA,
    FLOAT64_MULTIARRAY_SCHEMA_NAME: FLOAT64_MULTIARRAY_SCHEMA,
    JOINT_STATE_SCHEMA_NAME: JOINT_STATE_SCHEMA,
}

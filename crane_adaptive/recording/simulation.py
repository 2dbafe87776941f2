"""Record a simulated run as the ROS 2 topics the nodes publish, stamped in simulation time."""

from pathlib import Path

import numpy as np

from .cdr import float64_messages, float64_multiarray_messages, joint_state_messages
from .mcap_writer import FixedSizeChannel, write_ros2_mcap
from .ros2_schemas import (
    FLOAT64_MULTIARRAY_SCHEMA, FLOAT64_MULTIARRAY_SCHEMA_NAME, FLOAT64_SCHEMA,
    FLOAT64_SCHEMA_NAME, JOINT_STATE_SCHEMA, JOINT_STATE_SCHEMA_NAME, NODE_QOS,
    rosbag2_qos_metadata)
from .. import topics
from ..core.control import DIAGNOSTIC_LABELS


def simulation_channels(result) -> list:
    """
    Build the seven topics of a run, one message per sample each.

    Every channel carries the metadata rosbag2 writes for the nodes' publishers
    (``NODE_QOS``: reliable, volatile, keep_last 10) and the type hash.
    """
    stamps = np.rint(result['t'] * 1e9).astype(np.int64)

    def channel(topic, schema_name, schema_text, payloads):
        return FixedSizeChannel(topic, schema_name, schema_text, stamps, payloads,
                                metadata=rosbag2_qos_metadata(NODE_QOS, schema_name))

    def scalar(topic, values):
        return channel(topic, FLOAT64_SCHEMA_NAME, FLOAT64_SCHEMA, float64_messages(values))

    def vector(topic, columns, labels):
        data = np.column_stack([result[column] for column in columns])
        return channel(topic, FLOAT64_MULTIARRAY_SCHEMA_NAME, FLOAT64_MULTIARRAY_SCHEMA,
                       float64_multiarray_messages(data, labels))

    joint_states = joint_state_messages(
        stamps, topics.JOINT_NAMES,
        position=np.column_stack([result['q1'], result['q2']]),
        velocity=np.column_stack([result['dq1'], result['dq2']]),
        effort=np.column_stack([result['force'], np.zeros(stamps.size)]))
    return [
        channel(topics.JOINT_STATES, JOINT_STATE_SCHEMA_NAME, JOINT_STATE_SCHEMA, joint_states),
        scalar(topics.REFERENCE, result['x1d']),
        vector(topics.EFFORT_COMMANDS, ('force',), topics.EFFORT_LABELS),
        vector(topics.THETA_HAT, topics.THETA_HAT_LABELS, topics.THETA_HAT_LABELS),
        scalar(topics.DISTURBANCE_ESTIMATE, result['disturbance_estimate']),
        vector(topics.CONTROLLER_STATE, DIAGNOSTIC_LABELS, DIAGNOSTIC_LABELS),
        scalar(topics.PLANT_DISTURBANCE, result['disturbance']),
    ]


def record_simulation(result, path) -> Path:
    """Write ``result`` to the ROS 2 MCAP file ``path``; return the path."""
    path = Path(path)
    write_ros2_mcap(path, simulation_channels(result))
    return path

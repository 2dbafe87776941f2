"""Record a simulated run as the ROS 2 topics the nodes publish, stamped in simulation time."""

from pathlib import Path

import numpy as np

from .mcap_writer import FixedSizeChannel, write_ros2_mcap
from .. import topics
from ..codec import (FLOAT64, float64_messages, FLOAT64_MULTIARRAY, float64_multiarray_messages,
                     JOINT_STATE, joint_state_messages)
from ..core.control import DIAGNOSTIC_LABELS


def simulation_channels(result) -> list:
    """Build the seven topics of a run, one message per sample each."""
    stamps = np.rint(result['t'] * 1e9).astype(np.int64)

    def scalar(topic, values):
        return FixedSizeChannel(topic, FLOAT64, stamps, float64_messages(values))

    def vector(topic, columns, labels):
        data = np.column_stack([result[column] for column in columns])
        return FixedSizeChannel(topic, FLOAT64_MULTIARRAY, stamps,
                                float64_multiarray_messages(data, labels))

    joint_states = joint_state_messages(
        stamps, topics.JOINT_NAMES,
        position=np.column_stack([result['q1'], result['q2']]),
        velocity=np.column_stack([result['dq1'], result['dq2']]),
        effort=np.column_stack([result['force'], np.zeros(stamps.size)]))
    return [
        FixedSizeChannel(topics.JOINT_STATES, JOINT_STATE, stamps, joint_states),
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

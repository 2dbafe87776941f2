"""
Rebuild the simulator's per-sample log from a recording of the ROS nodes.

Each control step puts one message on each per-step topic, so sample k of the log is message
k of every topic. The summary (``core.metrics.summarize``) and the figures then come from the
recording exactly as they come from ``crane-adaptive simulate``.
"""

import math

import numpy as np

from .read import read_topics
from .. import topics
from ..core.config import CraneConfig
from ..core.control import DIAGNOSTIC_LABELS
from ..core.reference import SetpointGenerator
from ..core.simulator import LOG_COLUMNS, SimulationResult

# The topics the log is rebuilt from (bringup's PER_STEP_TOPICS adds /clock and
# /reference_stamped, which it waits for but the log does not need).
LOG_TOPICS = (topics.JOINT_STATES, topics.REFERENCE, topics.EFFORT_COMMANDS, topics.THETA_HAT,
              topics.DISTURBANCE_ESTIMATE, topics.CONTROLLER_STATE, topics.PLANT_DISTURBANCE)


def result_from_recording(path, config: CraneConfig, joints=topics.JOINT_NAMES,
                          series=None) -> SimulationResult:
    """Rebuild the :class:`SimulationResult` of a recorded run; ``series``: its topics if read."""
    series = read_topics(path) if series is None else series
    missing = [topic for topic in LOG_TOPICS if topic not in series]
    if missing:
        raise ValueError(f'{path}: the recording lacks the topics {missing}')
    steps = min(len(series[topic]) for topic in LOG_TOPICS)
    joint_states = series[topics.JOINT_STATES]
    trolley, swing = joints
    t = joint_states.stamps_ns[:steps] / 1e9
    columns = {
        't': t,
        'q1': joint_states.joint(trolley)[:steps],
        'dq1': joint_states.joint(trolley, 'velocity')[:steps],
        'q2': joint_states.joint(swing)[:steps],
        'dq2': joint_states.joint(swing, 'velocity')[:steps],
        'x1d': series[topics.REFERENCE].values[:steps],
        'force': series[topics.EFFORT_COMMANDS].values[:steps, 0],
        'M_hat': series[topics.THETA_HAT].values[:steps, 0],
        'm_hat': series[topics.THETA_HAT].values[:steps, 1],
        'disturbance': series[topics.PLANT_DISTURBANCE].values[:steps],
        'filtered_disturbance': np.full(steps, math.nan),
        'disturbance_estimate': series[topics.DISTURBANCE_ESTIMATE].values[:steps],
        # joint_states' effort at k + 1 is the force applied over [t_k, t_k+1)
        'applied_force': np.append(joint_states.joint(trolley, 'effort')[1:steps + 1],
                                   np.full(max(0, steps + 1 - len(joint_states)), math.nan)),
        'mode': np.full(steps, math.nan),  # not recorded
        'safeguard': np.full(steps, math.nan),  # not recorded
    }
    generator = SetpointGenerator(config.reference)
    columns['square_wave'] = np.array([generator.target(float(time)) for time in t])
    state = series[topics.CONTROLLER_STATE]
    for label in DIAGNOSTIC_LABELS:
        columns[label] = state.column(label)[:steps]
    log = np.column_stack([columns[name] for name in LOG_COLUMNS]) if steps else \
        np.empty((0, len(LOG_COLUMNS)))
    return SimulationResult(log=log, config=config, wall_time=math.nan)

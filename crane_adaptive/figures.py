"""
Reproduction figures (Fig. 4.1 and Fig. 4.2) from a closed-loop MCAP recording.

Fig. 4.1 shows the parameter estimates theta_hat = [M_hat, m_hat] against their true values;
Fig. 4.2 shows tracking, tracking error, swing angle, the Assumption 2 term and the
disturbance with its estimate.
"""

from pathlib import Path

import matplotlib
from matplotlib.figure import Figure
import numpy as np

from .recording.read import read_topics
from .topics import (
    CONTROLLER_STATE as STATE_TOPIC, DISTURBANCE_ESTIMATE as DISTURBANCE_ESTIMATE_TOPIC,
    JOINT_NAMES, JOINT_STATES as JOINT_STATES_TOPIC, PLANT_DISTURBANCE as DISTURBANCE_TOPIC,
    REFERENCE as REFERENCE_TOPIC, THETA_HAT as THETA_HAT_TOPIC)
REQUIRED_TOPICS = (THETA_HAT_TOPIC, STATE_TOPIC, JOINT_STATES_TOPIC, REFERENCE_TOPIC,
                   DISTURBANCE_TOPIC, DISTURBANCE_ESTIMATE_TOPIC)

THETA_HAT_FIGURE = 'fig_4_1_theta_hat.png'
TRACKING_FIGURE = 'fig_4_2_tracking.png'

# More points than a figure has pixels gains nothing; series are decimated to about this.
MAX_PLOT_POINTS = 5000


def decimate(times, *series, max_points=MAX_PLOT_POINTS):
    """
    Keep every k-th sample (and the last one) so that at most about ``max_points`` remain.

    :param times: ``(N,)`` array.
    :param series: arrays with first dimension N.
    :return: the decimated ``times`` followed by the decimated ``series``.
    """
    count = len(times)
    if count <= max_points:
        return (times, *series)
    step = int(np.ceil(count / max_points))
    keep = np.arange(0, count, step)
    if keep[-1] != count - 1:
        keep = np.append(keep, count - 1)
    return (times[keep], *(values[keep] for values in series))


def _require_topics(topics, mcap_path):
    """Raise a ValueError naming the first required topic missing or empty in the recording."""
    for topic in REQUIRED_TOPICS:
        if topic not in topics:
            raise ValueError(f'required topic {topic!r} is missing from {mcap_path}')
        if len(topics[topic]) == 0:
            raise ValueError(f'required topic {topic!r} has no messages in {mcap_path}')


def _plot_theta_hat(topics, true_theta, out_path):
    """Write Fig. 4.1: M_hat and m_hat against time with their true values dashed."""
    theta_hat = topics[THETA_HAT_TOPIC]
    figure = Figure(figsize=(8, 6))
    axes = figure.subplots(2, 1, sharex=True)
    entries = (('M_hat', r'$\hat{M}$', r'$M$', true_theta[0]),
               ('m_hat', r'$\hat{m}$', r'$m$', true_theta[1]))
    for axis, (label, estimate_name, true_name, true_value) in zip(axes, entries):
        times, values = decimate(theta_hat.log_times_s, theta_hat.column(label))
        axis.plot(times, values, label=f'{estimate_name} (estimate)')
        axis.axhline(true_value, linestyle='--', color='k', label=f'{true_name} = {true_value:g}')
        axis.set_ylabel(f'{estimate_name} [kg]')
        axis.grid(True)
        axis.legend(loc='best')
    axes[-1].set_xlabel('time [s]')
    figure.suptitle(r'Fig. 4.1 (reproduction): parameter estimates $\hat{\theta}$')
    figure.tight_layout()
    figure.savefig(out_path, dpi=120)


def _plot_tracking(topics, out_path, joints):
    trolley_joint, swing_joint = joints
    """Write Fig. 4.2: tracking, error, swing angle, Assumption 2 term, disturbance."""
    joint_states = topics[JOINT_STATES_TOPIC]
    reference = topics[REFERENCE_TOPIC]
    state = topics[STATE_TOPIC]
    disturbance = topics[DISTURBANCE_TOPIC]
    disturbance_estimate = topics[DISTURBANCE_ESTIMATE_TOPIC]

    figure = Figure(figsize=(8, 12))
    axes = figure.subplots(5, 1, sharex=True)

    axis = axes[0]
    axis.plot(*decimate(joint_states.log_times_s, joint_states.joint(trolley_joint)),
              label=r'$x_1$')
    axis.plot(*decimate(reference.log_times_s, reference.values), linestyle='--',
              label=r'$x_{1d}$')
    axis.set_ylabel('trolley position [m]')
    axis.set_title('(a) trolley position and reference')

    axis = axes[1]
    tracking_error = state.column('xi1') - state.column('xi_ref1')
    axis.plot(*decimate(state.log_times_s, tracking_error),
              label=r'$\tilde{\xi}_1 = \xi_1 - \xi_{ref,1}$')
    axis.set_ylabel(r'$\tilde{\xi}_1$ [m]')
    axis.set_title('(b) tracking error')

    axis = axes[2]
    swing_degrees = np.degrees(joint_states.joint(swing_joint))
    axis.plot(*decimate(joint_states.log_times_s, swing_degrees), label=r'$x_3$')
    axis.set_ylabel(r'$x_3$ [deg]')
    axis.set_title('(c) swing angle')

    axis = axes[3]
    axis.plot(*decimate(state.log_times_s, state.column('assumption2_term')),
              label=r'$l\,\xi_3\,\xi_4^2/(g^2+\xi_3^2)^{3/2}$')
    axis.set_ylabel(r'term [m/s$^2$]')
    axis.set_title('(d) Assumption 2 term')

    axis = axes[4]
    axis.plot(*decimate(disturbance.log_times_s, disturbance.values), label=r'$\tau_d$')
    axis.plot(*decimate(disturbance_estimate.log_times_s, disturbance_estimate.values),
              linestyle='--', label=r'$\tau_{df}$')
    axis.set_ylabel('force [N]')
    axis.set_title('(e) disturbance and its estimate')
    axis.set_xlabel('time [s]')

    for axis in axes:
        axis.grid(True)
        axis.legend(loc='best')
    figure.suptitle('Fig. 4.2 (reproduction)')
    figure.tight_layout()
    figure.savefig(out_path, dpi=120)


def make_figures(mcap_path, out_dir, true_theta, joints=JOINT_NAMES, topics=None):
    """
    Read a closed-loop recording and write the Fig. 4.1 and Fig. 4.2 PNGs.

    :param mcap_path: ROS 2 MCAP recording with the topics in :data:`REQUIRED_TOPICS`.
    :param out_dir: output directory (created if needed).
    :param true_theta: true parameters ``(M, m)`` in kg, drawn as dashed lines in Fig. 4.1.
    :param joints: the JointState names of the trolley and the swing joint.
    :param topics: the recording's topics if already read (``read_topics(mcap_path)``).
    :return: the list of written PNG paths.
    :raises ValueError: naming the topic, if a required topic is missing or empty.
    """
    matplotlib.use('Agg')
    topics = read_topics(mcap_path) if topics is None else topics
    _require_topics(topics, mcap_path)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    theta_path = out_dir / THETA_HAT_FIGURE
    tracking_path = out_dir / TRACKING_FIGURE
    _plot_theta_hat(topics, tuple(float(value) for value in true_theta), theta_path)
    _plot_tracking(topics, tracking_path, joints)
    return [theta_path, tracking_path]

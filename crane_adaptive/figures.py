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

from . import topics as names
from .recording.read import read_topics

REQUIRED_TOPICS = (names.THETA_HAT, names.CONTROLLER_STATE, names.JOINT_STATES, names.REFERENCE,
                   names.PLANT_DISTURBANCE, names.DISTURBANCE_ESTIMATE)

# More points than a figure has pixels gains nothing; series are decimated to about this.
MAX_PLOT_POINTS = 5000


def decimate(times, *series, max_points=MAX_PLOT_POINTS):
    """Keep every k-th sample of ``times`` and ``series`` (and the last): ~max_points remain."""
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


def _plot(out_path, title, height, panels):
    """
    Write a figure of one panel per entry of ``panels``, sharing the time axis.

    A panel is (title or None, y label, curves); a curve is (times, values, plot keywords),
    or (None, y, keywords) for a horizontal line at y.
    """
    figure = Figure(figsize=(8, height))
    axes = figure.subplots(len(panels), 1, sharex=True)
    for axis, (panel_title, ylabel, curves) in zip(axes, panels):
        for times, values, style in curves:
            if times is None:
                axis.axhline(values, **style)
            else:
                axis.plot(*decimate(times, values), **style)
        axis.set_ylabel(ylabel)
        if panel_title:
            axis.set_title(panel_title)
        axis.grid(True)
        axis.legend(loc='best')
    axes[-1].set_xlabel('time [s]')
    figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(out_path, dpi=120)


def _plot_theta_hat(topics, true_theta, out_path):
    """Write Fig. 4.1: M_hat and m_hat against time with their true values dashed."""
    theta_hat = topics[names.THETA_HAT]
    entries = (('M_hat', r'$\hat{M}$', r'$M$', true_theta[0]),
               ('m_hat', r'$\hat{m}$', r'$m$', true_theta[1]))
    _plot(out_path, r'Fig. 4.1 (reproduction): parameter estimates $\hat{\theta}$', 6, [
        (None, f'{estimate} [kg]', [
            (theta_hat.log_times_s, theta_hat.column(label), {'label': f'{estimate} (estimate)'}),
            (None, true_value, {'linestyle': '--', 'color': 'k',
                                'label': f'{true_name} = {true_value:g}'})])
        for label, estimate, true_name, true_value in entries])


def _plot_tracking(topics, out_path, joints):
    """Write Fig. 4.2: tracking, error, swing angle, Assumption 2 term, disturbance."""
    trolley_joint, swing_joint = joints
    joint_states = topics[names.JOINT_STATES]
    reference = topics[names.REFERENCE]
    state = topics[names.CONTROLLER_STATE]
    disturbance = topics[names.PLANT_DISTURBANCE]
    estimate = topics[names.DISTURBANCE_ESTIMATE]
    dashed = {'linestyle': '--'}
    _plot(out_path, 'Fig. 4.2 (reproduction)', 12, [
        ('(a) trolley position and reference', 'trolley position [m]', [
            (joint_states.log_times_s, joint_states.joint(trolley_joint), {'label': r'$x_1$'}),
            (reference.log_times_s, reference.values, {**dashed, 'label': r'$x_{1d}$'})]),
        ('(b) tracking error', r'$\tilde{\xi}_1$ [m]', [
            (state.log_times_s, state.column('xi1') - state.column('xi_ref1'),
             {'label': r'$\tilde{\xi}_1 = \xi_1 - \xi_{ref,1}$'})]),
        ('(c) swing angle', r'$x_3$ [deg]', [
            (joint_states.log_times_s, np.degrees(joint_states.joint(swing_joint)),
             {'label': r'$x_3$'})]),
        ('(d) Assumption 2 term', r'term [m/s$^2$]', [
            (state.log_times_s, state.column('assumption2_term'),
             {'label': r'$l\,\xi_3\,\xi_4^2/(g^2+\xi_3^2)^{3/2}$'})]),
        ('(e) disturbance and its estimate', 'force [N]', [
            (disturbance.log_times_s, disturbance.values, {'label': r'$\tau_d$'}),
            (estimate.log_times_s, estimate.values, {**dashed, 'label': r'$\tau_{df}$'})]),
    ])


def make_figures(mcap_path, out_dir, true_theta, joints=names.JOINT_NAMES, topics=None):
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
    theta_path = out_dir / 'fig_4_1_theta_hat.png'
    tracking_path = out_dir / 'fig_4_2_tracking.png'
    _plot_theta_hat(topics, tuple(float(value) for value in true_theta), theta_path)
    _plot_tracking(topics, tracking_path, joints)
    return [theta_path, tracking_path]

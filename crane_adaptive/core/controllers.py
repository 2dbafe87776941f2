"""
The registry of control laws: every controller kind by name, and the supervised loop around one.

The controller node and the simulator build their laws here; the plant imports none of them.
"""

from dataclasses import replace

from .baselines import EnergyController, LqrController
from .config import CraneConfig
from .control import AdaptiveController, CraneController, IdealController
from .industrial import ShapedPidController, SlidingModeController
from .loop import ControlLoop

CONTROLLER_KINDS = ('adaptive', 'oracle', 'frozen', 'lqr', 'energy', 'zv', 'zvd', 'smc')
CONTROLLER_ALIASES = {'ideal': 'oracle'}  # the name before the baselines came
# the laws that estimate theta (the others' theta_hat is a constant: the truth, theta_hat(t0))
ADAPTIVE_KINDS = ('adaptive',)


def make_controller(kind: str, config: CraneConfig) -> CraneController:
    """
    Build the controller named ``kind`` (one of CONTROLLER_KINDS) for ``config``.

    adaptive: (3.31)-(3.32); oracle: (3.23) with the true theta; frozen: (3.23) with
    theta_hat(t0); lqr and energy: the baselines of :mod:`.baselines`; zv, zvd (input shaping
    around a trolley PID loop) and smc (sliding mode): the industrial ones of :mod:`.industrial`.
    """
    kind = CONTROLLER_ALIASES.get(kind, kind)
    crane, controller, safety = config.crane, config.controller, config.safety
    design = config.baselines  # the baselines' design (D27; the defaults are the paper's)
    if kind == 'adaptive':
        return AdaptiveController(crane, controller, safety, config.adaptation)
    if kind == 'oracle':
        return IdealController(crane, controller, safety)
    if kind == 'frozen':
        return IdealController(crane, controller, safety, controller.initial_estimate)
    if kind == 'lqr':
        return LqrController(crane, controller, safety, design.lqr_max_deviations,
                             design.lqr_max_force)
    if kind == 'energy':
        return EnergyController(crane, controller, safety, design.energy_position_gain,
                                design.energy_damping_gain, design.energy_swing_coupling)
    if kind in ('zv', 'zvd'):
        return ShapedPidController(crane, controller, safety, kind, design.pid_bandwidth)
    if kind == 'smc':
        return SlidingModeController(crane, controller, safety, design.smc_pole,
                                     design.smc_damping, design.smc_switching_gain,
                                     design.smc_boundary_layer, design.smc_reaching_gain)
    raise ValueError(f'controller kind {kind!r} is not one of {list(CONTROLLER_KINDS)}')


def make_loop(config: CraneConfig, controller_kind: str = 'adaptive', rate: float | None = None,
              reference_sync: bool = False) -> ControlLoop:
    """Build the supervised loop around ``make_controller(controller_kind, config)``."""
    frequency = config.simulation.rate if rate is None else rate
    # ControlLoop builds its first controller at once, so an unknown kind fails here.

    def factory(theta_0: tuple[float, float] | None) -> CraneController:
        if theta_0 is None:
            return make_controller(controller_kind, config)
        kept = replace(config, controller=replace(config.controller, initial_estimate=theta_0))
        return make_controller(controller_kind, kept)
    # the runaway detector's window: the pendulum period of the model
    return ControlLoop(factory, 1.0 / frequency, reference_sync=reference_sync,
                       safety=config.safety, swing_period=config.crane.swing_period)

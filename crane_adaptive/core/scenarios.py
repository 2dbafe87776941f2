"""
Named closed-loop scenarios: the paper's (4.33)-(4.36) and variations of it.

Each is a set of configuration changes on top of a base configuration (``config/paper.yaml``
by default), so the library simulator, the plant node and the benchmarks run exactly the same
case. The fault scenarios follow the HoistingToolbox crane benchmark (Mojallizadeh et al.
2023); docs/robustness.md and docs/benchmarks.md hold their measured results.
"""

from dataclasses import dataclass, field
import math
from typing import Any, Mapping

from .config import CraneConfig, load_config


@dataclass(frozen=True)
class Scenario:
    """A named change of the configuration: ``changes`` maps a section to its new fields."""

    name: str
    title: str
    changes: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)

    def config(self, base: CraneConfig | None = None) -> CraneConfig:
        """Return ``base`` (default: the paper's) with this scenario's changes."""
        base = load_config() if base is None else base
        return base.with_parameters(**{section: dict(values)
                                       for section, values in self.changes.items()})


# A 5 mm trolley encoder and a 0.5 deg swing sensor (one standard deviation).
NOISE = {'noise_std': (0.005, math.radians(0.5)), 'noise_seed': 1}
POSITIONS_ONLY = {'velocity_source': 'filtered_derivative'}
# Several payload changes after the first identification: lift, move, set down, lift.
PAYLOAD_CHANGE_TIMES = (800.0, 1600.0, 2400.0)
PAYLOAD_CHANGE_FACTORS = (1.5, 1.0 / 1.5, 1.5)

SCENARIOS = {scenario.name: scenario for scenario in (
    Scenario('paper', "the paper's Section 4: (4.33)-(4.36)"),
    Scenario('no_disturbance', 'tau_d = 0', {'disturbance': {'amplitude': 0.0, 'offset': 0.0}}),
    Scenario('heavy_payload', 'm = 2000 kg', {'crane': {'payload_mass': 2000.0}}),
    Scenario('noise', 'noise 5 mm on q1, 0.5 deg on q2; measured velocities',
             {'faults': NOISE}),
    Scenario('positions_only', 'no velocity sensor: filtered derivative of q1, q2',
             {'safety': POSITIONS_ONLY}),
    Scenario('positions_only_noise', 'positions only, with the noise',
             {'safety': POSITIONS_ONLY, 'faults': NOISE}),
    Scenario('dropout', 'sensor dropout of 1 s at t = 61 s (mid-move); safe command: zero',
             {'faults': {'dropout_start': 61.0, 'dropout_duration': 1.0}}),
    Scenario('dropout_brake', 'the same dropout; safe command: brake',
             {'faults': {'dropout_start': 61.0, 'dropout_duration': 1.0},
              'safety': {'safe_command': 'brake'}}),
    Scenario('sampling_50ms', 'control period 50 ms (20 Hz)', {'simulation': {'rate': 20.0}}),
    Scenario('delay_100ms', 'input delay 100 ms', {'faults': {'input_delay': 0.1}}),
    Scenario('saturation_3kN', 'actuator saturation at 3 kN, not known to the controller',
             {'faults': {'actuator_limit': 3000.0}}),
    Scenario('saturation_3kN_known', 'actuator saturation at 3 kN = safety.max_effort',
             {'faults': {'actuator_limit': 3000.0}, 'safety': {'max_effort': 3000.0}}),
    Scenario('payload_step', 'payload mass +50 % at t = 100 s',
             {'faults': {'payload_step_time': 100.0, 'payload_step_factor': 1.5}}),
    Scenario('payload_changes', 'lift (m +50 %) at 800 s, move, set down (back to m) at '
             '1600 s, lift again at 2400 s; 3200 s',
             {'faults': {'payload_step_times': PAYLOAD_CHANGE_TIMES,
                         'payload_step_factors': PAYLOAD_CHANGE_FACTORS},
              'simulation': {'duration': 3200.0}}),
    # The crane on which the paper's estimator drifts (docs/derivation.md, before D16) and swings
    # the load to 64 deg where the frozen law stays at 5 deg (docs/derivation.md, the drift).
    Scenario('drifting_crane', 'M 3088 kg, m 538 kg, l 2.4 m, a 2 kN disturbance at 0.063 Hz: '
             "the paper's estimator drifts", {
                 'crane': {'trolley_mass': 3088.29, 'payload_mass': 537.63,
                           'cable_length': 2.4},
                 'disturbance': {'amplitude': 1999.53, 'decay_rate': 0.0016181,
                                 'frequency': 0.0626688, 'offset': 130.073},
                 'reference': {'amplitude': 6.6934, 'period': 51.4875},
                 'controller': {'initial_estimate': (3604.14, 96.012)}}),
)}

# The realism scenarios: a fault each on the paper's run, in the order of docs/robustness.md.
ROBUSTNESS_SCENARIOS = ('paper', 'noise', 'positions_only', 'positions_only_noise', 'dropout',
                        'dropout_brake', 'sampling_50ms', 'delay_100ms', 'saturation_3kN',
                        'saturation_3kN_known', 'payload_step')


def scenario(name: str) -> Scenario:
    """Look a scenario up by name (a clear error for an unknown one)."""
    if name not in SCENARIOS:
        raise ValueError(f'unknown scenario {name!r}; known: {", ".join(SCENARIOS)}')
    return SCENARIOS[name]

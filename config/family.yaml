# The crane family of crane-adaptive evaluate / tune (crane_adaptive/study/family.py): the
# range [low, high] of every drawn quantity around the base configuration (--config, the
# paper's by default). These are the built-in defaults; `--family FILE` takes another file
# of this form (a missing entry keeps its default). Crane i of family seed s is drawn from
# numpy.random.default_rng([s, i]). A drawn crane that breaks the paper's assumptions is
# rejected with the reason and not run (see the module docstring).
family:
  # M [kg], log-uniform; sets crane.trolley_mass
  trolley_mass: [2000.0, 10000.0]
  # m [kg], log-uniform; sets crane.payload_mass
  payload_mass: [200.0, 3000.0]
  # l [m], log-uniform; sets crane.cable_length
  cable_length: [0.5, 5.0]
  # constant part of tau_d [N]; sets disturbance.offset
  disturbance_offset: [-1000.0, 1000.0]
  # A of the decaying sinusoid of tau_d [N]; sets disturbance.amplitude
  disturbance_amplitude: [0.0, 2000.0]
  # f [Hz], log-uniform; sets disturbance.frequency
  disturbance_frequency: [0.02, 0.5]
  # a [1/s], log-uniform; sets disturbance.decay_rate
  disturbance_decay_rate: [0.0005, 0.005]
  # square-wave amplitude [m]; sets reference.amplitude
  reference_amplitude: [2.0, 12.0]
  # square-wave period [s]; sets reference.period
  reference_period: [30.0, 120.0]
  # theta_hat(t0) = theta (1 + e), e drawn for M and m independently; sets controller.initial_estimate
  initial_estimate_error: [-0.9, 1.0]
  # the data sheet (adaptation.projection: datasheet): its trolley mass is M (1 + e); sets
  # adaptation.datasheet_trolley_mass
  datasheet_error: [-0.05, 0.05]
  # the rated load is m times this; sets adaptation.rated_load
  rated_load_factor: [1.0, 2.0]
  # rejection: max of l x4^2 / (g cos x3) along the reference model (Assumption 2, "<< 1")
  assumption2_limit: 0.05
  # rejection: square-wave hold after the ramp shorter than this [s]
  min_hold: 10.0

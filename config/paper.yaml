# The scenario of Section 4 of the paper: plant (4.33), disturbance (4.34), reference (4.35),
# controller (4.36). ROS 2 params-file format, so the nodes load this very file with
# `--ros-args --params-file config/paper.yaml`; crane-adaptive simulate reads it too.
/**:
  ros__parameters:
    crane:
      # (4.33). The controller knows only cable_length and gravity; the masses are the plant's.
      cable_length: 1.0
      gravity: 9.81
      trolley_mass: 4660.0
      payload_mass: 800.0
    disturbance:
      # (4.34): amplitude * exp(-decay_rate * (t - t0)) * sin(2 pi frequency t) + offset
      amplitude: 1000.0
      decay_rate: 0.001
      frequency: 0.1
      offset: 500.0
    reference:
      # (4.35): r = amplitude * sign(sin(2 pi t / period)), dx1d/dt = sat(gain (r - x1d), rate_limit)
      # profile: square_wave (4.35), or constant (r = setpoint, with the same rate limit)
      profile: square_wave
      setpoint: 0.0
      amplitude: 10.0
      period: 40.0
      gain: 100.0
      rate_limit: 2.0
      # the largest |d2x1d/dt2| [m/s^2]: x_1d moves to r in the least time within it and
      # rate_limit (docs/derivation.md, D24); 0: off, the paper's (4.35)
      acceleration_limit: 0.0
      # the largest |d3x1d/dt3| [m/s^3], with acceleration_limit: x_1d is that move averaged
      # over 2 acceleration_limit / jerk_limit s (D24); 0: off
      jerk_limit: 0.0
    controller:
      # (4.36); averaging_offset (F0) and initial_time (t0) are not given in the paper.
      gains: [-16.0, -32.0, -24.0, -8.0]
      filter_gain: 1.0
      window: 10.0
      averaging_power: 1.0
      averaging_offset: 1.0
      initial_time: 0.0
      adaptation_gain: 10000.0
      initial_estimate: [2330.0, 80.0]
      # Not in the paper (docs/derivation.md, D14, D15): forgetting 0 is (3.26) as printed;
      # ~/reset_estimate restarts the filters from the current theta_hat or initial_estimate.
      forgetting: 0.0
      reset_from: theta_hat
      # Not in the paper (D25, D26): the predictor over a known loop delay and drive lag,
      # integral action on the trolley error, the observer of a force on the payload; 0: off.
      known_delay: 0.0
      known_drive_lag: 0.0
      integral_pole: 0.0
      payload_force_filter: 0.0
    simulation:
      rate: 100.0
      duration: 200.0
      plant_max_step: 0.002
      initial_state: [0.0, 0.0, 0.0, 0.0]
      # payload_steps: reset the estimate at every payload change (an operator calling
      # ~/reset_estimate); none: never
      estimate_reset: none
    safety:
      # Not in the paper: what the controller refuses, limits, and does when it cannot
      # control (docs/robustness.md). None of it is active on the paper's run.
      max_effort: 20000.0
      swing_limit: 1.0  # the fault threshold [rad], below the pi/2 of Assumption 1
      velocity_source: measured
      velocity_cutoff: 20.0
      input_timeout: 0.5
      safe_command: zero
      brake_deceleration: 0.5
      theta_min: [100.0, 0.0]
      theta_max: [100000.0, 100000.0]
      position_limit: 1000.0
      velocity_limit: 100.0
      restart_jump: 1.0
      # the runaway detector (D23): armed, it never fires on the paper's run
      runaway_periods: 3
      runaway_growth: 1.15
      runaway_swing: 0.175
      runaway_rate: 2.0
    adaptation:
      # Not in the paper: the safeguards of adaptation (docs/derivation.md, D16-D19), all off
      # here, so this is the paper's estimator; config/crane.yaml turns them on for real cranes.
      projection: box  # box: safety.theta_min/theta_max; datasheet: the data sheet's masses
      datasheet_trolley_mass: 0.0
      trolley_mass_tolerance: 0.1
      rated_load: 0.0
      gate: 'off'
      gate_margin: 0.5
      trust_swing_error: 0.0
      fallback_swing: 0.0
      fallback_settle_swing: 0.035
      fallback_settle_time: 5.0
    faults:
      # Plant-side faults and realism (simulator and plant node only); all off.
      noise_std: [0.0, 0.0]
      noise_seed: 0
      dropout_start: 0.0
      dropout_duration: 0.0
      input_delay: 0.0
      actuator_limit: 0.0
      payload_step_time: 0.0
      payload_step_factor: 1.0
      # more payload changes (lift, set down): parallel lists, factor 1 = none
      payload_step_times: [0.0]
      payload_step_factors: [1.0]
    plant:
      # The simulated crane's structure beyond (2.1) (docs/derivation.md, D22; simulator and
      # plant node only; the controller's model stays (2.1)); all off: the paper's crane.
      cable_length: 0.0  # 0: crane.cable_length
      cable_mass: 0.0
      cable_links: 1
      rope_joint_damping: 0.0  # the heavy rope's bending; matters with cable_mass
      rope_joint_stiffness: 0.0
      hook_mass: 0.0  # 0: no hook
      hook_joint_damping: 0.0  # the rigging's rotation at the hook; matters with a hook
      rigging_length: 0.0
      drive_time_constant: 0.0
      drive_rate_limit: 0.0
      viscous_friction: 0.0
      coulomb_friction: 0.0
      static_friction: 0.0  # 0: coulomb_friction
      stick_velocity: 0.001
      wind_mean: 0.0
      wind_gust_std: 0.0
      wind_gust_time_constant: 2.0
      wind_seed: 0
      swing_sensor: rope_top  # or payload_chord: the payload's line, as a camera sees it

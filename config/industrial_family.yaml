# The industrial crane family of crane-adaptive evaluate / tune / margins
# (crane_adaptive/study/family.py, model industrial; docs/derivation.md, D24): every quantity of
# a real crane drawn at once. Use it with the structured plant it sets up and the crane's
# safeguards:  crane-adaptive evaluate --family config/industrial_family.yaml
#   --config config/crane.yaml
# Crane i of family seed s is point i of a Halton sequence scrambled by s (the same crane
# whatever the number of cranes asked for); each entry is the range [low, high] of one
# coordinate (log-uniform where marked). Derived, not drawn: the payload m and the hook from
# the suspended load and the hook fraction; crane.cable_length = rope + rigging (the
# controller's l: trolley to payload); the rope's mass from its diameter (6x36 IWRC, sized
# for the rated load and the hook with the safety factor) and the falls; the drive's force
# limit (faults.actuator_limit = safety.max_effort) from the moving mass; the friction from
# its weight; the moves' speed and acceleration limits within the drive; the period from the
# move's time and the hold. The paper's disturbance (4.34) is off: friction and wind instead.
family:
  model: industrial
  # hook and payload [kg], log-uniform
  suspended_load: [5000.0, 80000.0]
  # hook mass / payload mass
  hook_fraction: [0.1, 0.4]
  # M [kg], log-uniform, rank-correlated with the rated load (Gaussian copula, 0.6)
  trolley_mass: [5000.0, 30000.0]
  # rigging from hook to payload [m]
  rigging_length: [0.5, 3.0]
  # rope from trolley to hook [m], log-uniform; 19 links
  rope_length: [3.0, 30.0]
  # rated load / payload; sets adaptation.rated_load, sizes the rope
  rated_load_factor: [1.0, 1.5]
  # falls of the reeving: an even number in the range
  rope_falls: [2.0, 8.0]
  # Z_p of ISO 4308-1 (mechanism groups M3 to M7)
  rope_safety_factor: [3.55, 7.1]
  # the drive's first-order lag [s]
  drive_time_constant: [0.05, 0.3]
  # the drive's rate limit is its force limit over this [s]
  drive_ramp_time: [0.1, 0.5]
  # the drive's force limit / (g x the moving mass)
  drive_force_fraction: [0.1, 0.3]
  # the loop's period [s], log-uniform; sets simulation.rate
  sample_period: [0.01, 0.1]
  # dead time [s], a whole number of periods within the range
  loop_delay: [0.0, 0.15]
  # Coulomb friction / the moving mass's weight, log-uniform
  coulomb_friction: [0.005, 0.03]
  # static / Coulomb friction (the static friction kept within coulomb_friction's range)
  static_to_coulomb: [1.0, 1.5]
  # mean wind force / the weight of hook and payload
  wind_mean: [-0.01, 0.01]
  # std of the gusts / the weight of hook and payload
  wind_gust_std: [0.0, 0.01]
  # correlation time of the gusts [s]
  wind_gust_time_constant: [1.0, 5.0]
  # top speed of the moves [m/s]; sets reference.rate_limit
  trolley_speed: [0.5, 3.5]
  # the moves' acceleration / ((F_max - F_static) / moving mass); sets
  # reference.acceleration_limit
  acceleration_fraction: [0.3, 0.7]
  # length of the moves [m]; the square wave's amplitude is half of it
  move_length: [10.0, 30.0]
  # hold after each move [s]; the square wave's period is twice the move's time and the hold
  hold_time: [15.0, 40.0]
  # theta_hat(t0) = theta (1 + e), e drawn for M and m independently
  initial_estimate_error: [-0.5, 0.5]
  # the data sheet's trolley mass is M (1 + e) (adaptation.projection: datasheet)
  datasheet_error: [-0.05, 0.05]
  # rejection: max of l x4^2 / (g cos x3) along the reference model (Assumption 2, "<< 1")
  assumption2_limit: 0.05
  # rejection: square-wave hold after the move shorter than this [s]
  min_hold: 10.0

# The controller for a real crane: config/paper.yaml with the safeguards of adaptation on
# (docs/derivation.md, D16-D19; docs/hardware.md says how to fill in the data sheet).
# Load on top of the paper file: --params-file config/paper.yaml --params-file config/crane.yaml
# (or crane-adaptive simulate --config config/crane.yaml: a parameter it leaves out has the
# value of paper.yaml).
# The values below are the paper's crane (M 4660 kg, m 800 kg, rated for 1.5 t here): replace
# them with your crane's.
/**:
  ros__parameters:
    adaptation:
      # D16: theta_hat stays within what the data sheet says: M within +/- tolerance of the
      # data-sheet trolley mass (trolley, its drive and the hoist as they move together), m
      # between 0 and the rated load (hook and rigging included).
      projection: datasheet
      datasheet_trolley_mass: 4660.0
      trolley_mass_tolerance: 0.1
      rated_load: 1500.0
      # D17: adapt only on samples whose implied parameter Ycal/Delta is within the box
      # widened by half its width on each side.
      gate: consistency
      gate_margin: 0.5
      # D18: the law acts on the last trusted theta_hat while |x3 - x3_ref| > 1 deg.
      trust_swing_error: 0.0175
      # D19: beyond 10 deg of swing the frozen law with the trusted theta_hat takes over until
      # the swing has stayed below 2 deg for 5 s; safety.swing_limit stays the hard limit.
      fallback_swing: 0.1745
      fallback_settle_swing: 0.035
      fallback_settle_time: 5.0

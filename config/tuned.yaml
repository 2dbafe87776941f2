# Tuned for payload changes (docs/derivation.md, D14-D15), re-tuned with the safeguards of
# adaptation on (D16-D19). crane-adaptive tune --config config/crane.yaml, study crane-safe: 22 trials on 24
# cranes of family seed 1, 600 s at 100 Hz, each crane with its own data sheet, the constraints of
# crane_adaptive/study/tune.py: hold error within 1.1x the oracle's and the base settings' on
# every crane, max swing within max(10 deg, 1.5x the frozen law's) and 15 deg, a +50 % payload
# step re-identified within 600 s without a reset. No trial met all four. These values (the first
# tuning's, enqueued as trial 16) gave the study's best p90 identification score, 1194 s (the least
# infeasible trial, 14: 1708 s), and met three: vs oracle -0.083, max swing -0.470, payload step
# -0.448; against the base settings (the paper's gain, which identifies 2 of the 24 cranes in
# 600 s) one crane's hold error is 1.63x theirs.
# With the safeguards of config/crane.yaml (adaptation.*, below): fill in your crane's data sheet
# there. Load on top of config/paper.yaml: --params-file config/paper.yaml --params-file <this
# file>, or crane-adaptive simulate --config <this file>.
/**:
  ros__parameters:
    controller:
      window: 183.79799676152984
      adaptation_gain: 51020.27476810193
      averaging_power: 4.898521090491741
      averaging_offset: 0.012418924365043408
      filter_gain: 9.708886785668488
      forgetting: 0.002
    adaptation:
      projection: datasheet
      datasheet_trolley_mass: 4660.0
      trolley_mass_tolerance: 0.1
      rated_load: 1500.0
      gate: consistency
      gate_margin: 0.5
      trust_swing_error: 0.0175
      fallback_swing: 0.1745
      fallback_settle_swing: 0.035
      fallback_settle_time: 5.0

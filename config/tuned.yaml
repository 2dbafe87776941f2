# Tuned for payload changes (issue 11, part 4). crane-adaptive tune, study payload-seed1-600s,
# 40 trials on 24 cranes of family seed 1, 600 s at 100 Hz, with the constraints of
# crane_adaptive/study/tune.py (hold error within 1.1x the oracle's and the paper settings' on
# every crane, max swing 15 deg, a +50 % payload step re-identified within 600 s without a reset).
# No trial met all of them: on one crane of seed 1 every trial's hold error is 1.102-1.104x
# the paper settings' (the paper's unidentified theta_hat holds better than the oracle there).
# This is trial 33 (p90 identification score 1065 s; within the oracle, swing and payload
# constraints), with controller.forgetting raised from 0.000236 to 0.002 1/s so that theta_hat
# also follows the later changes of the payload_changes scenario without a reset (D14).
# Measured figures: docs/identification.md (make identification).
# Load on top of config/paper.yaml: --params-file config/paper.yaml --params-file <this file>, or crane-adaptive simulate --config <this file>.
/**:
  ros__parameters:
    controller:
      window: 183.79799676152984
      adaptation_gain: 51020.27476810193
      averaging_power: 4.898521090491741
      averaging_offset: 0.012418924365043408
      filter_gain: 9.708886785668488
      forgetting: 0.002

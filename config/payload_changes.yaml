# The payload_changes scenario (crane_adaptive.core.scenarios) as a params file to load on top
# of config/paper.yaml or a tuned file: lift (m +50 %) at 800 s, move, set down at 1600 s, lift
# again at 2400 s. crane-adaptive evaluate --settings ... --set faults.payload_step_times=...
# or --config config/payload_changes.yaml; docs/identification.md (make identification).
/**:
  ros__parameters:
    faults:
      payload_step_times: [800.0, 1600.0, 2400.0]
      payload_step_factors: [1.5, 0.6666666666666666, 1.5]
    simulation:
      duration: 3200.0

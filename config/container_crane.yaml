# A heavy container crane (docs/derivation.md, D24): a 10 t trolley, a 7 t hook and a 45 t payload on 2 m of
# rigging below a 10 m rope of 200 kg (8 falls of a 25 mm rope, about 2.5 kg/m; 19 links), a
# 0.1 s drive lag and a 100 kN drive, sampled at 20 Hz behind a 100 ms loop delay, moving 28 m
# at 3.5 m/s. Load it on top of config/crane.yaml (its safeguards) and config/paper.yaml:
# --params-file config/paper.yaml --params-file config/crane.yaml
# --params-file config/container_crane.yaml. The law keeps the paper's gains: this crane is
# where they fail (docs/derivation.md, D22 and D23).
/**:
  ros__parameters:
    crane:
      trolley_mass: 10000.0
      payload_mass: 45000.0
      cable_length: 12.0  # the rope and the rigging, as the controller knows it
    plant:
      cable_length: 10.0
      cable_mass: 200.0
      cable_links: 19
      hook_mass: 7000.0
      rigging_length: 2.0
      drive_time_constant: 0.1
    adaptation:
      datasheet_trolley_mass: 10000.0
      rated_load: 60000.0
    controller:
      initial_estimate: [10000.0, 30000.0]
    safety:
      max_effort: 1.0e5
    faults:
      input_delay: 0.1
    simulation:
      rate: 20.0
    reference:
      amplitude: 14.0
      rate_limit: 3.5
      period: 80.0

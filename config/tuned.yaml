# Tuned by crane-adaptive tune (study family-seed1-600s, trial 39 of 40) on 24 cranes of family seed 1, 600 s at 100 Hz:
# p90 identification score 1320 s, settled hold error within 1.1x the oracle's on every crane.
# Load on top of config/paper.yaml: --params-file config/paper.yaml --params-file <this file>, or crane-adaptive simulate --config <this file>.
/**:
  ros__parameters:
    controller:
      window: 56.666822996552426
      adaptation_gain: 11319.569870634483
      averaging_power: 2.0317159718216766
      averaging_offset: 0.16573932598702737
      filter_gain: 9.139875556713925

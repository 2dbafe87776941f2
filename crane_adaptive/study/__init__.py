"""
The identification study: how fast and how safely θ̂ identifies across a family of cranes.

- :mod:`.family`: the crane family (ranges, draws, the assumption checks that reject a draw);
- :mod:`.identification`: the identification-time metric;
- :mod:`.evaluate`: Monte Carlo runs of settings on a family (serial, process pool, Dask);
- :mod:`.tune`: the Optuna search of the estimator settings;
- :mod:`.payload_report`: the targets, payload changes and the cost of adaptation.
- :mod:`.margins`: each departure of the plant from (2.1) swept for every law; the margins.

It imports :mod:`crane_adaptive.core` only (an import-linter contract): no rclpy, no recording,
no CLI. The ``crane-adaptive`` commands on top of it are in :mod:`crane_adaptive.cli.study`.
"""

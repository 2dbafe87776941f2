"""
The ROS 2 layer: thin rclpy nodes around the core, the recorder and the lockstep bringup.

Nodes parse messages and parameters and run timers; the control math is in
:mod:`crane_adaptive.core`. They may import the core, :mod:`crane_adaptive.recording`, the
figures, the codec and the topic names; not the study or the CLI (import-linter contracts).
"""

"""
The nodes, one module and one class each: sim, recorder, swingup, view and replay.

Each is a :class:`dpend_ros.ros.node.DpendNode` run by the one ``main``; they use the
shared ROS modules of :mod:`dpend_ros.ros` and the floors below, never the harness.
"""

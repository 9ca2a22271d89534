"""
The simulation: the plant in time, as the sim node and the envs run it.

Owns :mod:`simulation` (the state, simulated time and the schedule of samples),
:mod:`commands` (a torque command's clamp, hold and timeout), :mod:`hardware` (sensors
and actuators that are not ideal, seeded per episode), :mod:`config` (a whole
configuration, validated together), :mod:`realtime` (the paced thread and the lockstep
gate), :mod:`fields` (a sample's fields: the data of the topic contracts and CSV
columns) and :mod:`controller` (what a simulation asks of a controller). Uses
:mod:`dpend_ros.core.model` and the validators.
"""

"""
The RealAIGym benchmark protocols, as the dfki double_pendulum leaderboards define them.

Owns :mod:`protocols` (the simulation protocols as data and their loop),
:mod:`trajectory` (a run in the dfki trajectory format), :mod:`scores` (the simulation
criteria and scores), :mod:`robustness` (the robustness batteries: cases, models,
success rule and scores) and :mod:`battery` (a battery batched on the ensemble core).
Uses :mod:`dpend_ros.core.model` and :mod:`dpend_ros.core.simulation`; runs a controller
through its interface only (:class:`dpend_ros.core.simulation.controller.Controller`),
and imports none (:mod:`dpend_ros.core.entries` pairs them).
"""

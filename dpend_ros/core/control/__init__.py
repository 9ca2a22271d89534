"""
The controllers: what answers a measured sample with torques, designed from a model.

Owns :mod:`swingup` (energy pumping and the upright LQR, also the ``swingup`` node's
law) and :mod:`tvlqr` (a planned swing-up tracked by a time-varying LQR, with its shipped
plans in ``plans/``). Each has the interface of
:class:`dpend_ros.core.simulation.controller.Controller`. Uses :mod:`dpend_ros.core.model`
and :mod:`dpend_ros.core.simulation`; never a protocol (:mod:`dpend_ros.core.benchmark`).
"""

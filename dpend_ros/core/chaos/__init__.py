"""
The chaos analysis: flip maps, Lyapunov exponents, Poincare sections, divergence.

Owns :mod:`analysis`, which steps grids of starts on the ensemble core. Uses
:mod:`dpend_ros.core.model` and :mod:`dpend_ros.core.simulation` (a sample's fields).
"""

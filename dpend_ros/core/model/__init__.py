"""
The model: the double pendulum's plant, one pendulum or N, in numpy and scipy.

Owns :mod:`physics` (Hamilton's equations in canonical coordinates, the integrators as
data, the parameters :class:`physics.Params`), :mod:`plant` (the dfki project's
identified designs, shipped in ``designs/``), :mod:`ensemble` (N pendulums as (N, 4)
arrays, bit for bit the scalar physics) and :mod:`ensemble_numba` (its optional compiled
RK4). Uses only :mod:`dpend_ros.core.validate`.
"""

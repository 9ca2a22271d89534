"""
The core of dpend_ros, in numpy and scipy only, with no ROS.

The physics, the simulation and its real-time loop, the controllers and the analysis.

Every quantity is in SI units and radians, named in each docstring. The modules, from the
bottom up: :mod:`validate` (every validator), :mod:`physics` (Hamilton's equations and the
integrators), :mod:`ensemble` and :mod:`ensemble_numba` (N pendulums in arrays),
:mod:`commands` (clamp, hold, timeout), :mod:`simulation` (state and schedule),
:mod:`config` (a validated configuration), :mod:`realtime` (the paced thread and the
lockstep gate), :mod:`swingup` (energy pumping and LQR), :mod:`analysis` (flip maps,
Lyapunov exponents, Poincare sections) and :mod:`fields` (the data of the topic
contracts). An import-linter contract (setup.cfg) keeps ROS out.
"""

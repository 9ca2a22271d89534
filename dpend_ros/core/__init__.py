"""
The core of dpend_ros, in numpy and scipy only, with no ROS: one subpackage a concept.

From the bottom up, each using only those below it (setup.cfg's import-linter contracts):

- :mod:`validate` every validator, one module (as scipy's ``integrate/_ivp/common.py``);
  :mod:`cli` what the commands share (pure Python);
- :mod:`model` the plant: Hamilton's equations, the integrators as data, the identified
  designs, and N pendulums as arrays (the ensemble);
- :mod:`simulation` the plant in time: the state and schedule of samples, commands,
  sensors and actuators, a whole configuration, the real-time loop, the fields of a
  sample, and the interface of a controller;
- :mod:`control` the controllers: energy pumping and the LQR, the TVLQR; they know no
  protocol;
- :mod:`benchmark` the RealAIGym protocols: their loop, trajectories, criteria, scores
  and robustness batteries; they run a controller through its interface only;
- :mod:`chaos` flip maps, Lyapunov exponents, Poincare sections;
- :mod:`entries` the shipped controllers tuned for each board, the one module that names
  a controller and a protocol together; :mod:`tvlqr` the ``python -m dpend_ros.core.tvlqr``
  command that plans them anew.

Every quantity is in SI units and radians, named in each docstring.
"""

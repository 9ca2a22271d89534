"""
The ROS floor: thin adapters between ROS and the floors below, with no logic of their own.

- what every node shares: :mod:`node` (the base class and the one ``main``, parameters,
  signals, another node's parameters), :mod:`describe` and :mod:`reference` (parameters
  as text), :mod:`topics` (each topic's name, QoS and encoding), :mod:`bag` and
  :mod:`runs` (rosbag2 bags and the recordings a replay reads), :mod:`processes`
  (starting and stopping the installed executables);
- :mod:`nodes`: one module a node, one class each;
- :mod:`harness`: what drives lockstep sims from outside them (the ``benchmark``
  command, the battery's lanes, the env over ROS), all through one lockstep driver.
"""

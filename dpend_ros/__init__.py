"""
dpend_ros: a double pendulum for ROS 2, exact to round-off and faithful to real time.

Four floors, each importing only from those below it (setup.cfg's import-linter contracts):

- :mod:`dpend_ros.core`: the physics, the simulation and its real-time loop, the
  controllers and the analysis, in numpy and scipy, with no ROS;
- :mod:`dpend_ros.web`: the web view's protocol and server, with no ROS;
- :mod:`dpend_ros.ros`: the nodes, thin adapters between ROS and the floors below;
- :mod:`dpend_ros.tools`: the plot and chaos commands, with no ROS.
"""

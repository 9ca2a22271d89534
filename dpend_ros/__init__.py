"""
dpend_ros: a double pendulum for ROS 2, exact to round-off and faithful to real time.

Four floors, each importing only from those below it (setup.cfg's import-linter contracts):

- :mod:`dpend_ros.core`: the physics, the simulation and its real-time loop, the
  controllers and the analysis, in numpy and scipy, with no ROS;
- :mod:`dpend_ros.web` and :mod:`dpend_ros.envs`: the web view's protocol and server,
  and the Gymnasium environments, with no ROS;
- :mod:`dpend_ros.ros`: the nodes, thin adapters between ROS and the floors below;
- :mod:`dpend_ros.tools`: the plot and chaos commands, with no ROS;

and on top :mod:`dpend_ros.backends`, the Gymnasium ids' entry point, which picks the
env in process or over ROS.
"""

import sys

if 'gymnasium' in sys.modules:
    # gymnasium.make('dpend_ros:dpend_ros/Pendubot-v0') imports this package: register
    # the ids then. Nothing is imported when gymnasium is not in use (a node's start).
    from dpend_ros.envs import register_envs
    register_envs()

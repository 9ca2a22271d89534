"""
The harness: lockstep sims driven from outside, over DDS.

:mod:`lockstep` is the one driver (a context and executor of its own, the started
processes watched, waits on progress with a deadline, atomic parameter sets and
services); :mod:`trial` runs one protocol on a ROS controller, :mod:`battery` the
robustness battery's lanes, :mod:`gym_env` the Gymnasium env over ROS, and
:mod:`benchmark` is the ``benchmark`` command. The nodes never import it.
"""

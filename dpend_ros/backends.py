"""
The entry point of the Gymnasium ids: the env in process, or the same env over ROS.

It sits above every floor of the house (setup.cfg's contracts), since the ROS backend
is a ROS adapter and the in-process env is not: ``gymnasium.make(ID)`` imports no rclpy,
``gymnasium.make(ID, backend='ros')`` does.
"""

#: The backends that ``gymnasium.make(ID, backend=...)`` takes.
BACKENDS = ('process', 'ros')


def make_env(backend='process', **options):
    """
    Return the env of ``options`` on ``backend``: process (default) or ros.

    ``ros`` takes ``node`` (a running dpend_sim's name; None starts one) and
    ``namespace`` besides the env's options
    (:class:`dpend_ros.ros.harness.gym_env.RosPendulumEnv`).
    """
    if backend == 'process':
        from dpend_ros.envs.pendulum import PendulumEnv
        return PendulumEnv(**options)
    if backend == 'ros':
        from dpend_ros.ros.harness.gym_env import RosPendulumEnv
        return RosPendulumEnv(**options)
    raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")

"""
Gymnasium environments on dpend_ros's physics: in process, vectorised, and over ROS.

Importing this package registers the ids of :data:`IDS` with Gymnasium::

    import gymnasium
    import dpend_ros.envs  # or gymnasium.make('dpend_ros.envs:dpend_ros/Pendubot-v0')
    env = gymnasium.make('dpend_ros/Pendubot-v0')

``dpend_ros`` itself registers them when it is imported after gymnasium, so that
``gymnasium.make('dpend_ros:dpend_ros/Pendubot-v0')`` works too; the package's
``gymnasium.envs`` entry point serves Gymnasium releases that still load plugins (before
1.0). ``backend='ros'`` gives the same env over ROS (:mod:`dpend_ros.ros.harness.gym_env`);
``gymnasium.make_vec(ID, num_envs=N, vectorization_mode='vector_entry_point')`` the
vector env (:mod:`dpend_ros.envs.vector`). The options are
:func:`dpend_ros.envs.options.make_options`'s.
"""

#: The registered ids and their robots.
IDS = {
    'dpend_ros/Pendubot-v0': 'pendubot',
    'dpend_ros/Acrobot-v0': 'acrobot',
    'dpend_ros/DoublePendulum-v0': 'double',
}


def register_envs():
    """Register :data:`IDS` with Gymnasium (again: a no-op for ids already there)."""
    from gymnasium.envs.registration import register, registry
    for env_id, robot in IDS.items():
        if env_id in registry:
            continue
        register(id=env_id, entry_point='dpend_ros.backends:make_env',
                 vector_entry_point='dpend_ros.envs.vector:PendulumVectorEnv',
                 kwargs={'robot': robot})


register_envs()

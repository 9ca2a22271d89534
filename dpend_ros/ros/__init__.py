"""
The ROS adapters: one class per node, thin, over :mod:`dpend_ros.core`.

:mod:`node` holds what every node shares (its base class and ``main``, parameters,
signals, another node's parameters); :mod:`topics` holds the topics' QoS and encodings.
"""

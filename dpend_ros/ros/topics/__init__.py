"""
The topics' contracts in ROS terms: name, QoS, and the encoding and decoding of messages.

Why std_msgs and not a message package of our own: an ament_python package cannot
generate messages (that takes rosidl and CMake), and a pip install has no rosidl either.
So phase_state, ghost_states and effort_commands are std_msgs/Float64MultiArray with a
labelled layout, which every ROS tool (ros2 topic echo, rosbag2, Foxglove, PlotJuggler)
reads as it is; each module here checks the label on the way in, so that a reader never
trusts an index. markers is visualization_msgs/MarkerArray. The field lists themselves
are core data (:mod:`dpend_ros.core.simulation.fields`), known to the tools without rclpy.
"""

"""What the command-line tools share, without rclpy."""


def without_ros_args(argv):
    """
    Return ``argv`` without its ROS sections: ``--ros-args ...`` up to ``--`` or the end.

    ``ros2 run`` and ``ros2 launch`` may append such a section (a remap, a log level) to
    any executable's arguments; the tools take none of them. This is rclpy's
    remove_ros_args, with no rclpy.
    """
    kept = []
    inside = False
    for arg in argv:
        if inside:
            inside = arg != '--'
        elif arg == '--ros-args':
            inside = True
        else:
            kept.append(arg)
    return kept

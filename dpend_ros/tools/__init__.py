"""The command-line tools on top of the core, ``plot`` and ``chaos``; they need no rclpy."""

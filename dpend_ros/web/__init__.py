"""
The web view without ROS: the WebSocket protocol and the aiohttp server.

:mod:`protocol` owns every message's shape and every size and type check; :mod:`server`
serves the page in ``static/`` and the WebSocket. The view node (dpend_ros.ros.nodes.view_node)
connects them to ROS.
"""

# The acrobot: only the elbow is actuated (Spong 1995); the shoulder is passive.
# ros2 run dpend_ros sim --ros-args --params-file config/acrobot.yaml
# Every other parameter keeps its default (config/params.yaml lists them all).
/**/dpend_sim:
  ros__parameters:
    max_effort: [0.0, 10.0]  # [shoulder, elbow], N m; a limit of 0 makes that joint passive
    initial_phi1: 0.0      # start hanging at rest
    initial_phi2: 0.0

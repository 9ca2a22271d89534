# The pendubot: only the shoulder is actuated; the elbow is passive.
# ros2 run dpend_ros sim --ros-args --params-file config/pendubot.yaml
# Every other parameter keeps its default (config/params.yaml lists them all).
/**/dpend_sim:
  ros__parameters:
    max_effort: [10.0, 0.0]  # [shoulder, elbow], N m; a limit of 0 makes that joint passive
    initial_phi1: 0.0      # start hanging at rest
    initial_phi2: 0.0

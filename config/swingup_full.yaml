# Swing-up and balance with both joints actuated (the full double pendulum).
# ros2 launch dpend_ros swingup.launch.py mode:=full
# The sim and the controller read this same file; in lockstep every sample waits for the
# controller's answer, so the run depends only on these values.
/**/dpend_sim:
  ros__parameters:
    max_effort: [30.0, 30.0]  # [shoulder, elbow], N m; both joints driven
    initial_phi1: 0.01     # hanging at rest, 0.01 rad off the bottom
    initial_phi2: 0.0
    initial_omega1: 0.0
    initial_omega2: 0.0
    publish_rate: 100.0    # the control period is 1 / publish_rate = 10 ms
    lockstep: true         # the sim waits for each command
/**/dpend_swingup:
  ros__parameters:
    mode: full
    energy_gain: 1.0       # k_E, N m per (J rad/s)
    catch_cost: 100000.0   # LQR cost-to-go below which the LQR balances
    lqr_q: [10.0, 10.0, 1.0, 1.0]  # weights of (phi1 - pi, phi2 - pi, p1, p2)
    lqr_r: 1.0             # weight of each torque

# dpend_ros parameters: ros2 run dpend_ros sim --ros-args --params-file params.yaml
# SI units and radians throughout. Every value here is also the built-in default.
/**/dpend_sim:
# The node keys match any namespace (/**), so -r __ns:=/left and the launch file's
# namespace argument keep these values.
  ros__parameters:
    m1: 1.0                # mass of the upper bob, kg (> 0)
    m2: 1.0                # mass of the lower bob, kg (> 0)
    l1: 1.0                # length of the upper rod, m (> 0)
    l2: 1.0                # length of the lower rod, m (> 0)
    g: 9.80665             # gravitational acceleration, m/s^2 (>= 0)
    b1: 0.0                # viscous damping at the shoulder, N m s/rad (>= 0)
    b2: 0.0                # viscous damping at the elbow, N m s/rad (>= 0)
    cf1: 0.0               # Coulomb friction at the shoulder, N m (>= 0)
    cf2: 0.0               # Coulomb friction at the elbow, N m (>= 0)
    friction_velocity: 0.01  # friction is cf tanh(w / friction_velocity), rad/s (> 0)
    initial_phi1: 2.0      # initial upper angle from the downward vertical, rad, CCW positive
    initial_phi2: 2.5      # initial lower angle, rad (these four apply at start and at reset)
    initial_omega1: 0.0    # initial upper angular velocity, rad/s
    initial_omega2: 0.0    # initial lower angular velocity, rad/s
    dt: 0.001              # integration step, s (> 0, at most 0.1)
    publish_rate: 100.0    # samples per simulated second, Hz (at most 1/dt)
    real_time_factor: 1.0  # simulated s per wall-clock s; 0 = as fast as possible
    integrator: rk4        # rk4 (classical Runge-Kutta) or gl4 (symplectic Gauss-Legendre)
    publish_clock: true    # publish simulated time on /clock for use_sim_time nodes
    joint_names: [joint1, joint2]  # names in joint_states, upper then lower
    frame_id: ""           # header.frame_id of joint_states
    max_effort: [10.0, 10.0]  # torque limits [shoulder, elbow], N m; 0 = passive joint
    command_timeout: 0.5   # s of simulated time a command holds; 0 = hold forever
    lockstep: false        # wait at each sample for one effort command (see README)
    lockstep_timeout: 1.0  # wall s without a command before a lockstep warning (> 0)
    paused: false          # freeze simulated time and publishing; resuming does not catch up
    fixed_frame: world     # frame of the markers topic (pivot at its origin, z up)
    trail_length: 2.0      # s of simulated time in the markers' trail of the lower bob
    ghosts: 0              # ghost pendulums beside this one, on ghost_states and in markers
    ghost_offset: 1.0e-06  # rad in phi2 between two ghosts at their start

/**/dpend_recorder:
  ros__parameters:
    output_path: ""        # CSV file; "" = dpend_YYYY_MM_DD-HH_MM_SS.csv in the working dir
    if_exists: error       # when output_path exists: error, overwrite or append
    topic: phase_state     # the sim's full-state topic (relative, follows the namespace)
    flush_period: 0.5      # s between flushes to the OS; a hard kill loses at most this
    queue_depth: 10000     # reliable subscription depth, samples

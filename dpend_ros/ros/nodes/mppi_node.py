"""
The dpend_mppi node: the global controller (sampled plans, the LQR at the top), over DDS.

It answers every joint_states sample with one effort command at once, and then makes the
plan that is due (:meth:`dpend_ros.core.control.mppi.Controller.think`): a plan is for
the next knot, so the time it takes delays no answer. In lockstep the trajectory is the
in-process controller's bit for bit.
"""

import dataclasses

from dpend_ros.core.control import mppi_numba
from dpend_ros.core.control.mppi import check_mode, Controller, Gains, MODES
from dpend_ros.ros import node
from dpend_ros.ros.node import descriptor, integer_descriptor
from dpend_ros.ros.nodes.controller import balance_parameters, ControllerNode, SIM_NODE

NODE_NAME = 'dpend_mppi'
DEFAULTS = Gains()
GAIN_NAMES = tuple(f.name for f in dataclasses.fields(Gains))
INTEGER_GAINS = ('samples', 'horizon', 'knot_periods', 'substeps', 'seed')
PARAMETERS = {
    'mode': ('pendubot', descriptor(
        'Actuated joint: pendubot (the shoulder) or acrobot (the elbow)',
        additional='one of: ' + ', '.join(MODES))),
    'sim_node': SIM_NODE,
    'samples': (DEFAULTS.samples, integer_descriptor(
        'Torque sequences sampled and rolled out a plan', 2, 100_000)),
    'horizon': (DEFAULTS.horizon, integer_descriptor(
        'Knots a planned sequence spans (horizon * knot_periods control periods)', 1,
        10_000)),
    'knot_periods': (DEFAULTS.knot_periods, integer_descriptor(
        'Control periods a knot holds its torque; a plan is made once a knot, for the next',
        1, 10_000)),
    'substeps': (DEFAULTS.substeps, integer_descriptor(
        "RK4 steps of a rollout a knot, on the nominal plant's joint state", 1, 1000)),
    'sigma': (DEFAULTS.sigma, descriptor(
        'Standard deviation of the sampled torques around the current plan, N m (> 0)',
        0.0, 1e3)),
    'temperature': (DEFAULTS.temperature, descriptor(
        'Temperature of the weights exp(-(S - S_min) / temperature), in cost units (> 0)',
        0.0, 1e9)),
    'w_up1': (DEFAULTS.w_up1, descriptor(
        'Cost weight of 1 + cos q1, the upper rod below the top, per knot (>= 0)', 0.0, 1e9)),
    'w_up2': (DEFAULTS.w_up2, descriptor(
        'Cost weight of 1 + cos(q1 + q2), the lower rod below the top, per knot (>= 0)',
        0.0, 1e9)),
    'w_speed': (DEFAULTS.w_speed, descriptor(
        'Cost weight of dq1^2 + dq2^2, per (rad/s)^2 a knot (>= 0)', 0.0, 1e9)),
    'w_torque': (DEFAULTS.w_torque, descriptor(
        'Cost weight of the torque squared, per (N m)^2 a knot (>= 0)', 0.0, 1e9)),
    'w_final': (DEFAULTS.w_final, descriptor(
        "Cost weight of the LQR's cost-to-go at the horizon's end over catch_cost (capped "
        'at 10), dimensionless (>= 0)', 0.0, 1e9)),
    **balance_parameters(DEFAULTS),
    'release_cost': (DEFAULTS.release_cost, descriptor(
        "LQR cost-to-go x'Sx above which the planner takes over again, dimensionless "
        '(>= catch_cost)', 0.0, 1e12)),
    'seed': (DEFAULTS.seed, integer_descriptor(
        "Seed of the samples' generator, restarted at each reset (~/reset)", 0, 2**31 - 1)),
}


def gains_of(values):
    """Return the Gains that parameter ``values`` describe (ValueError names a bad one)."""
    given = {name: values[name] for name in GAIN_NAMES}
    given['lqr_q'] = tuple(given['lqr_q'])
    return Gains(**given)


class MppiNode(ControllerNode):
    """Answers every joint_states sample of the sim with one effort command, then plans."""

    EXECUTABLE = 'mppi'
    PARAMETERS = PARAMETERS
    FLOATS = tuple(n for n in GAIN_NAMES if n not in INTEGER_GAINS)
    RESET_MEANS = 'no plan, its samples from the seed again'
    TIMED = True
    CONTROLLER = Controller
    check_mode = staticmethod(check_mode)
    gains_of = staticmethod(gains_of)

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        if not mppi_numba.available():
            # numpy's plan takes about a knot or longer (docs/control.md): say so once.
            self.get_logger().warning(
                'numba is not installed (pip install numba), or DPEND_ROS_NUMBA is 0: the '
                'rollouts run in numpy, whose plans may take longer than a knot, so that '
                'in real time the commands come late; in lockstep nothing changes')

    def describe(self, controller):
        """Return the log's line of a new design."""
        gains = controller.gains
        return (f'{controller.mode} at a {controller.period * 1e3:g} ms period, limit '
                f'{controller.limit:g} N m: plans of {gains.samples} samples over '
                f'{gains.horizon} knots of {controller.knot * 1e3:g} ms (rolled out in '
                f'{controller.backend}), the LQR at the top')


def main(args=None):
    """Run dpend_mppi (``ros2 run dpend_ros mppi``)."""
    node.main(MppiNode, NODE_NAME, args)


if __name__ == '__main__':
    main()

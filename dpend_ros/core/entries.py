"""
The shipped controllers as entries of the RealAIGym boards: their gains and plans.

The one module that names both a controller (:mod:`dpend_ros.core.control`) and a
protocol (:mod:`dpend_ros.core.benchmark`): each board's tuned swing-up gains
(:data:`SWINGUP_GAINS`), the TVLQR's plan and catch (:data:`TVLQR_SPECS`), and
:func:`make_controller`, which builds a shipped controller for a protocol by name. The
protocols run a controller through its interface only
(:class:`dpend_ros.core.simulation.controller.Controller`).
"""

from dataclasses import dataclass, replace
import functools
import os

from dpend_ros.core.benchmark import protocols
from dpend_ros.core.control import mppi, policy, swingup, tvlqr

#: The controllers shipped to run in process, by name.
#: swingup: energy pumping and the LQR (also a node); tvlqr: a trajectory-optimised
#: swing-up tracked by a time-varying LQR (dpend_ros.core.control.tvlqr), in process only;
#: mppi: the global controller, sampled plans on the nominal plant and the LQR at the top
#: (dpend_ros.core.control.mppi, also a node); policy: a network trained with PPO
#: (examples/train_ppo.py) and the LQR at the top, shipped as data and run by numpy
#: (dpend_ros.core.control.policy, also a node), on the boards of :data:`POLICIES`.
CONTROLLERS = ('swingup', 'tvlqr', 'mppi', 'policy')
#: The shipped controllers with a law over rows (``batch``), for the batched battery.
BATCHED = ('swingup', 'tvlqr', 'policy')
#: The shipped controllers that run as a ROS node too, by name: their executable.
NODES = {'swingup': 'swingup', 'mppi': 'mppi', 'policy': 'policy'}
#: The (board, robot) pairs a learned policy is shipped for (v3 runs v2's: one plant);
#: how each was trained: docs/gym.md.
POLICIES = (('v2', 'pendubot'), ('v2', 'acrobot'))
#: The shipped swing-up's gains on each leaderboard's plant (6 N m on one joint): the
#: best of bench/bench_leaderboard.py's grid on the simulation protocol (deterministic,
#: no seed), by (version, robot), on the protocol's integration (rk4_joint). Except on
#: v1's pendubot: the grid's best there (0.411, energy_gain 0.5, catch 100, no smoothing)
#: scores 0.06 on the robustness v1 battery of the tuning seed 0, these (0.371) 0.21.
#: v1's acrobot gains were the rk4 grid's best; on rk4_joint they do not swing up in 10 s.
SWINGUP_GAINS = {
    ('v1', 'pendubot'): swingup.Gains(energy_gain=2.0, catch_cost=1e3, start_torque=2.0,
                                      smoothing=0.05),
    ('v1', 'acrobot'): swingup.Gains(energy_gain=0.5, catch_cost=1e3, start_torque=0.5,
                                     elbow_stiffness=0.0, lqr_r=10.0, smoothing=0.05),
    ('v2', 'pendubot'): swingup.Gains(energy_gain=0.5, catch_cost=1e3, start_torque=2.0,
                                      lqr_r=10.0, smoothing=0.2),
    ('v2', 'acrobot'): swingup.Gains(energy_gain=0.5, catch_cost=1e3, start_torque=0.5,
                                     elbow_stiffness=0.0, lqr_r=10.0, smoothing=0.05),
}


@dataclass(frozen=True)
class TvlqrSpec:
    """
    The trajectory-optimised swing-up on one leaderboard (:mod:`dpend_ros.core.tvlqr`).

    :param duration: the plan's length (s), from hanging to the upright
    :param weights: the plan's cost weights (torque, joint speed, torque change)
    :param catch_cost: after the plan, the upright LQR's cost-to-go below which it
        balances (above, the energy pumping swings up again): the swing-up's gains
        otherwise
    :param lqr_r: the upright LQR's torque weight
    """

    duration: float = 2.0
    weights: tuple = (1.0, 1.0, 30.0)
    catch_cost: float = 1e6
    lqr_r: float = 10.0

    def gains(self, version, robot):
        """Return the upright controller's gains: the swing-up's, with this catch."""
        return replace(SWINGUP_GAINS[(version, robot)], catch_cost=self.catch_cost,
                       lqr_r=self.lqr_r)


#: The TVLQR swing-up on each leaderboard's plant, by (version, robot): a 2 s plan (of
#: 1.4 to 3 s, tried by hand on simulation v2, 2 s scored best) and the catch of
#: bench/bench_leaderboard.py's grid, the best for robustness v2 (the simulation score
#: does not depend on it); the acrobot's upright LQR weighs its torque 30 (of 0.3 to
#: 1000, tried by hand on robustness v2).
TVLQR_SPECS = {
    ('v1', 'pendubot'): TvlqrSpec(),
    ('v1', 'acrobot'): TvlqrSpec(),
    ('v2', 'pendubot'): TvlqrSpec(),
    ('v2', 'acrobot'): TvlqrSpec(catch_cost=1e7, lqr_r=30.0),
}


#: Boards that share another's plant, dt and torque limit, and so its gains and plans:
#: v3's design C.1 model 1.1 is model 1.0 less the motor inertia and the losses, which
#: v2 sets to 0 (test_entries checks that the two plants are equal).
SAME_PLANT = {'v3': 'v2'}


def tuned_on(version):
    """Return the board whose gains and plan the shipped controllers use on ``version``."""
    return SAME_PLANT.get(version, version)


#: The global controller's gains on each board, by (version, robot). v3's: the best by
#: hand of a few grids on knock seeds 1001 to 1003 (the reported ones are 1 to 5) over
#: catch and release costs, temperature, horizon, knot length and the speed weight, with
#: a plan that fits in its knot; finer knots over the same 0.8 s (5 periods, 80 knots)
#: scored a little more and took twice the compute. v1's and v2's are the defaults, not
#: tuned.
MPPI_GAINS = {
    ('v1', 'pendubot'): mppi.Gains(),
    ('v1', 'acrobot'): mppi.Gains(),
    ('v2', 'pendubot'): mppi.Gains(),
    ('v2', 'acrobot'): mppi.Gains(),
    ('v3', 'pendubot'): mppi.Gains(catch_cost=3e4),
    ('v3', 'acrobot'): mppi.Gains(),
}


def mppi_gains(proto):
    """Return the shipped global controller's :class:`~.mppi.Gains` on protocol ``proto``."""
    return MPPI_GAINS[(proto.version, proto.robot)]


def swingup_gains(proto):
    """Return the shipped swing-up's :class:`~.swingup.Gains` on protocol ``proto``."""
    return SWINGUP_GAINS[(tuned_on(proto.version), proto.robot)]


def shipped_controller(proto):
    """Return the shipped swing-up with its gains for ``proto`` (picklable, for workers)."""
    return swingup.Controller(proto.params, proto.robot, proto.dt, proto.limits,
                              swingup_gains(proto))


@functools.lru_cache(maxsize=None)
def _tvlqr(version, robot):
    """
    Return the TVLQR swing-up of a leaderboard on its shipped plan (once a process).

    :raises ValueError: naming the plan file when it cannot be read
    """
    proto = protocols.protocol(version, robot)
    board = tuned_on(version)
    plan = tvlqr.load_plan(tvlqr.plan_path(board, robot))
    return tvlqr.TvlqrController(proto.params, proto.robot, plan, proto.limits,
                                 TVLQR_SPECS[(board, robot)].gains(board, robot))


def offers(name, proto):
    """Return True when the shipped controller ``name`` has an entry on protocol ``proto``."""
    return name != 'policy' or (tuned_on(proto.version), proto.robot) in POLICIES


@functools.lru_cache(maxsize=None)
def shipped_policy(version, robot):
    """
    Return the shipped learned policy of a board (read once a process).

    :raises ValueError: for a board with none, or a file that cannot be read
    """
    board = tuned_on(version)
    if (board, robot) not in POLICIES:
        shipped = ', '.join(f'the {r} on simulation {b}' for b, r in POLICIES)
        raise ValueError(f'no learned policy is shipped for the {robot} on simulation '
                         f'{version}; there is one for {shipped} (and on v3, its plant)')
    return policy.load(policy.policy_path(board, robot))


def make_controller(name, proto):
    """
    Return a fresh in-process controller ``name`` for protocol ``proto``.

    :raises ValueError: naming the shipped controllers when ``name`` is none of them, or
        the plan file that cannot be read
    """
    if name == 'swingup':
        return shipped_controller(proto)
    if name == 'tvlqr':
        return _tvlqr(proto.version, proto.robot).fresh()
    if name == 'mppi':
        return mppi.Controller(proto.params, proto.robot, proto.dt, proto.limits,
                               mppi_gains(proto))
    if name == 'policy':
        return policy.PolicyController(shipped_policy(proto.version, proto.robot),
                                       proto.params, proto.dt, proto.limits)
    raise ValueError(f'no controller {name!r}; the shipped ones are '
                     f"{', '.join(CONTROLLERS)}")


#: The starts of a plan (:func:`make_plan`): the swing on the way up of
#: :func:`~dpend_ros.core.control.tvlqr.straight_guess`, rad, in the order tried.
PLAN_SWINGS = (0.0, -0.5, 0.5, -1.0, 1.0)


def plan_score(proto, plan):
    """Return the simulation score of the TVLQR on ``plan`` through protocol ``proto``."""
    spec = TVLQR_SPECS[(proto.version, proto.robot)]
    controller = tvlqr.TvlqrController(proto.params, proto.robot, plan, proto.limits,
                                       spec.gains(proto.version, proto.robot))
    return protocols.run_scored(controller, proto)[0]


def make_plan(version, robot, progress=None):
    """
    Return the shipped TVLQR plan of a leaderboard made anew, and its simulation score.

    The rule: the plan is optimised from each start of :data:`PLAN_SWINGS`, and the one
    whose TVLQR scores best on the simulation protocol (deterministic: the gains are
    computed in a fixed order) is kept, the first on a tie. SLSQP ends a start at its
    optimum to about 1e-8 on any machine, though its path there differs; keeping the best
    of several starts makes the rule stand when one start strays to another optimum.

    :param progress: ``progress(swing, score)`` after each start (score None when it did
        not converge), or None
    :raises ValueError: when no start converges
    """
    proto = protocols.protocol(version, robot)
    spec = TVLQR_SPECS[(version, robot)]
    best, errors = None, []
    for swing in PLAN_SWINGS:
        try:
            plan = tvlqr.make_plan(proto.params, robot, proto.dt, proto.limits,
                                   spec.duration, spec.weights, swing)
        except ValueError as error:
            errors.append(f'swing {swing} rad: {error}')
            if progress is not None:
                progress(swing, None)
            continue
        score = plan_score(proto, plan)
        if progress is not None:
            progress(swing, score)
        if best is None or score > best[1]:
            best = (plan, score)
    if best is None:
        raise ValueError(f'no start of the {version} {robot} plan converged: '
                         + '; '.join(errors))
    return best


def make_plans():
    """Plan the shipped TVLQR swing-ups anew, each into its file (:func:`tvlqr.plan_path`)."""
    os.makedirs(tvlqr.PLANS, exist_ok=True)
    for version, robot in sorted(TVLQR_SPECS):
        def progress(swing, score):
            outcome = 'did not converge' if score is None else f'simulation score {score:.4f}'
            print(f'{version} {robot}: from a swing of {swing:g} rad, {outcome}', flush=True)
        plan, score = make_plan(version, robot, progress)
        tvlqr.save_plan(plan, tvlqr.plan_path(version, robot))
        print(f'wrote {tvlqr.plan_path(version, robot)} (simulation score {score:.4f})')

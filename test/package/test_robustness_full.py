"""
core.benchmark.robustness at full size, against dfki's models and rules transcribed.

test/realaigym_battery.py is an independent reference for the battery, written from
dfki's simulator and benchmark code: the measurement (the state delay periods ago, then
Gaussian noise), the torque the plant takes (the response filter on the last applied
torque, noise, the clip, the pulse array, the plant's B), their success rules and
benchmark_scores' aggregation. Runs of every criterion of both versions go through our
battery; the reference takes each run's true states and commands and must give its
measurements and applied torques, draw for draw, and its success and scores.

The whole loop is compared too, run for run: the battery steps the protocol's own RK4
on the joint state (rk4_joint), so each run succeeds or fails as theirs does, and one
that balances ends where theirs ends (to 1e-6; their pulse array, read a step late at
some steps, and a run that tumbles, chaotic, part the two further).
"""

import dataclasses
import functools

from dpend_ros.core import entries
from dpend_ros.core.benchmark import protocols, robustness
from dpend_ros.core.simulation import hardware
import numpy as np
from pools import worker_pool
import pytest
from realaigym_battery import (criterion_score, joint_controller, Measurement, Motor,
                               plant_of, run, succeeded)

#: Our pulses end beyond 6 widths, theirs never: at most 5 N m x exp(-18) apart.
PULSE_TAIL = 1e-7


def picked(proto):
    """Return a few cases of every criterion of the battery: its two ends."""
    cases = robustness.robustness_cases(proto, points=2, repetitions=2, perturbation_runs=2,
                                        seed=20_000)
    return [c for c in cases
            if c.criterion != 'model' or c.name in ('m2', 'b1', 'cf2', 'I1')]


def check_models_and_success(proto, case):
    """Assert the run's measurements, torques and success are the reference's; its success."""
    params, sensor, actuator = robustness.case_models(proto, case)
    # The reference takes every pulse drawn, on both joints, as dfki's simulator does.
    _p, _s, pushed = robustness.case_models(
        dataclasses.replace(proto, pulses_on_passive=True), case)
    ours = robustness.run_case(entries.shipped_controller, proto, case)
    try:
        with np.errstate(over='ignore', invalid='ignore'):
            traj = protocols.run_trial(entries.shipped_controller(proto), proto, sensor,
                                       actuator, params)
    except (ArithmeticError, ValueError):
        # A plant that runs away (energy put in by b or cf < 0) leaves the finite
        # numbers: a failure by either rule.
        assert not ours, case
        return False
    seed = hardware.episode_seed(case.seed, 0)
    measure = Measurement(proto.dt, sensor.delay, sensor.noise, np.random.default_rng(seed))
    motor = Motor(proto.dt, proto.limits, proto.t_final, actuator.response, actuator.noise,
                  np.random.default_rng((seed, 1)),
                  [(p.time, p.width, p.amplitude, p.joint) for p in pushed.pulses])
    measured, applied = [], []
    for k in range(len(traj.t)):
        measured.append(measure.measure(traj.x[:k + 1]))
        # At step k: their time, summed step by step, reads the pulse array a step late
        # at some steps (int(t / dt) of 4.96 - 1e-15 is 2479); ours applies each pulse at
        # its time (docs/limits.md).
        applied.append(motor.apply(traj.u_con[k], traj.t[k], index=k)[1])
    # Compared at once (per step, the comparisons took a third of the test), naming the
    # first step that differs.
    for reference, got, atol in ((measured, traj.x_meas, 1e-12), (applied, traj.u, PULSE_TAIL)):
        reference = np.asarray(reference)
        far = np.flatnonzero(~np.all(np.abs(reference - got) <= atol, axis=1))  # NaN too
        assert far.size == 0, (f'{case} at step {far[0]}: theirs {reference[far[0]]}, '
                               f'ours {got[far[0]]}')
    states = np.vstack([traj.x, traj.x_final])
    only_final = proto.version == 'v2'
    assert bool(ours) == succeeded(states, only_final), case
    assert ours.final == tuple(float(v) for v in traj.x_final)  # the same run
    # Their whole loop, on their plant and RK4 with the same draws: the same success. A
    # run that balances ends where ours does; one that fails may tumble elsewhere.
    with np.errstate(over='ignore', invalid='ignore'):
        theirs = run(plant_of(params), joint_controller(entries.shipped_controller(proto)),
                     proto.limits, proto.t_final, proto.dt, sensor.delay, sensor.noise,
                     np.random.default_rng(seed), actuator.response, actuator.noise,
                     np.random.default_rng((seed, 1)),
                     [(p.time, p.width, p.amplitude, p.joint) for p in pushed.pulses])
    assert bool(ours) == (bool(np.isfinite(theirs).all()) and succeeded(theirs, only_final)), \
        case
    if ours:
        np.testing.assert_allclose(traj.x_final, theirs[-1], rtol=0.0, atol=1e-6,
                                   err_msg=str(case))
    return bool(ours)


@pytest.mark.parametrize('version, robot', [('v2', 'pendubot'), ('v1', 'acrobot')])
def test_every_criterions_runs_are_the_transcribed_protocols(version, robot):
    proto = protocols.protocol(version, robot)
    cases = picked(proto)
    assert {c.criterion for c in cases} == set(robustness.robustness_criteria(version))
    # The runs on both cores at once.
    with worker_pool() as pool:
        successes = dict(zip(cases, pool.map(functools.partial(check_models_and_success,
                                                               proto), cases)))
    assert any(successes.values()) and not all(successes.values())
    # The criteria's scores and their mean, as benchmark_scores.py aggregates them.
    scores, overall = robustness.robustness_scores(successes)
    for criterion, score in scores.items():
        points = {}
        for case in cases:
            if case.criterion == criterion:
                points.setdefault((case.name, case.value), []).append(successes[case])
        noisy = criterion in ('measurement_noise', 'u_noise')
        assert score == pytest.approx(criterion_score(points, noisy), abs=1e-12), criterion
    assert overall == pytest.approx(np.mean(list(scores.values())), abs=1e-12)


def test_a_pulse_on_the_passive_joint_does_nothing_in_their_loop():
    # Their plant's B zeroes the shoulder's pulses of the acrobot: the reference's own run
    # with every pulse drawn is its run with the elbow's only, to the bit.
    proto = protocols.protocol('v2', 'acrobot')
    case = next(c for c in robustness.robustness_cases(proto, seed=20_000)
                if c.criterion == 'perturbation')
    _params, _sensor, pushed = robustness.case_models(
        dataclasses.replace(proto, pulses_on_passive=True), case)
    pulses = [(p.time, p.width, p.amplitude, p.joint) for p in pushed.pulses]
    assert {p[3] for p in pulses} == {0, 1}
    runs = []
    for kept in (pulses, [p for p in pulses if p[3] == 1]):
        controller = entries.shipped_controller(proto)
        runs.append(run(plant_of(proto.params), joint_controller(controller), proto.limits,
                        proto.t_final, proto.dt, pulses=kept))
    assert np.array_equal(runs[0], runs[1])

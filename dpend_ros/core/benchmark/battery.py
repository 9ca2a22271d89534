"""
The robustness battery batched on the ensemble core: many runs stepped together.

:func:`run_batch` runs a list of :class:`~dpend_ros.core.benchmark.robustness.Case` as the rows
of one :class:`~dpend_ros.core.model.ensemble.Ensemble` with per-row plants, with the
controller's law over the rows (:class:`~dpend_ros.core.control.swingup.BatchController`,
:class:`~dpend_ros.core.control.tvlqr.BatchTvlqr`) and the sensor and actuator models of
:mod:`dpend_ros.core.simulation.hardware` over arrays. Each row is
the per-step loop of :func:`~dpend_ros.core.benchmark.robustness.run_case` bit for bit: the same
operations in the same order, each row's noise from its own Generator, drawn in the same
sequence (tested). Only the numpy work is shared between the rows, which is what makes
it fast: one step of 722 rows costs little more than one step of one.

Units: rad, rad/s, N m, s.
"""

from dpend_ros.core.benchmark import robustness
from dpend_ros.core.model import ensemble
from dpend_ros.core.simulation import hardware
from dpend_ros.core.simulation.commands import clamp_rows
import numpy as np


class _Models:
    """The sensors and actuators of N rows as arrays; each row's draws its own."""

    def __init__(self, sensors, actuators, steps, dt):
        n = len(sensors)
        self.lag = np.array([s.lag for s in sensors], dtype=int)
        self.depth = int(self.lag.max()) + 1
        self.history = np.zeros((self.depth, 4, n))
        self.rows = np.arange(n)
        # Each row's Generator draws what the per-step loop's normal(q, sigma) does, in
        # the same order: 4 standard normals a step (2 for the torques), and
        # normal(q, sigma) is q + sigma z, the same operations as here.
        self.noisy = np.array([i for i, s in enumerate(sensors) if any(s.noise)], dtype=int)
        self.sigma = np.array([sensors[i].noise for i in self.noisy]).reshape(-1, 4).T
        self.z = np.stack([sensors[i]._rng.standard_normal((steps, 4)) for i in self.noisy],
                          axis=2) if len(self.noisy) else None
        self.response = np.array([a.response for a in actuators])
        self.slow = self.response != 1.0
        self.torque_noisy = np.array([i for i, a in enumerate(actuators) if any(a.noise)],
                                     dtype=int)
        self.torque_sigma = np.array([actuators[i].noise for i in self.torque_noisy]) \
            .reshape(-1, 2).T
        self.zu = np.stack([actuators[i]._rng.standard_normal((steps, 2))
                            for i in self.torque_noisy], axis=2) \
            if len(self.torque_noisy) else None
        # The steps at which some pulse of a row is within the 6 widths that count.
        self.pulsed = []
        for i, a in enumerate(actuators):
            if a.pulses:
                t = np.arange(steps) * dt
                active = np.zeros(steps, dtype=bool)
                for p in a.pulses:
                    x = (t - p.time) / p.width
                    active |= (x > -6.0) & (x < 6.0)
                self.pulsed.append((i, a.pulses, active))
        self.limits = actuators[0].limits
        self.last = (np.zeros(n), np.zeros(n))

    def measure(self, k, true):
        """Return the measured (phi1, phi2, omega1, omega2) rows at step k of the true ones."""
        self.history[k % self.depth] = true
        seen = self.history[np.maximum(k - self.lag, 0) % self.depth, :, self.rows].T
        if len(self.noisy):
            phi1, phi2, w1, w2 = seen[:, self.noisy]
            q = hardware.to_joint(phi1, phi2, w1, w2)
            z = self.z[k]
            noisy = [q[j] + self.sigma[j] * z[j] for j in range(4)]
            seen[:, self.noisy] = np.stack(hardware.to_absolute(*noisy))
        return seen

    def apply(self, k, t, tau1, tau2):
        """Return the applied (tau1, tau2) rows for the clamped commands at step k, t (s)."""
        u = []
        for joint, tau in enumerate((tau1, tau2)):
            last = self.last[joint]
            filtered = np.where(self.slow, last + self.response * (tau - last), tau)
            if len(self.torque_noisy):
                rows = self.torque_noisy
                filtered[rows] = filtered[rows] + self.torque_sigma[joint] * self.zu[k, joint]
            limit = self.limits[joint]
            # Actuator's max(-lim, min(lim, v)) + 0.0, with Python's choice on ties.
            high = np.where(filtered < limit, filtered, limit)
            u.append(np.where(high > -limit, high, -limit) + 0.0)
        for i, pulses, active in self.pulsed:
            if active[k]:  # else the pulses add 0.0 to a torque that is not -0.0: nothing
                extra = hardware.pulse_torques(pulses, t)
                u[0][i] = u[0][i] + extra[0]
                u[1][i] = u[1][i] + extra[1]
        self.last = (u[0], u[1])
        return u[0], u[1]


def run_batch(controller, proto, cases):
    """
    Run ``cases`` together; return ``{case: CaseResult}``, each as run_case gives it.

    :param controller: a controller with a ``batch(n)`` law over rows (the shipped
        :class:`~dpend_ros.core.control.swingup.Controller`, or
        :class:`~dpend_ros.core.control.tvlqr.TvlqrController`), fresh, as
        ``make_controller(proto)`` for run_case: every row starts as it does
    :param proto: the :class:`~dpend_ros.core.benchmark.protocols.Protocol`
    :param cases: the :class:`~dpend_ros.core.benchmark.robustness.Case` list
    """
    results, rows = {}, []
    for case in cases:
        try:
            rows.append((case, *robustness.case_models(proto, case)))
        except ValueError:
            results[case] = robustness.CaseResult(False)  # no body
    if not rows:
        return results
    n, steps, dt = len(rows), proto.steps, proto.dt
    params = ensemble.EnsembleParams.of(r[1] for r in rows)
    zero = np.zeros(n)
    plants = ensemble.Ensemble(ensemble.states_from_omega(zero, zero, zero, zero, params),
                               params, dt, proto.integrator, backend='numpy')
    models = _Models([r[2] for r in rows], [r[3] for r in rows], steps, dt)
    law = controller.batch(n)
    limits = proto.limits
    rule = robustness.SUCCESS[proto.version]
    reached = np.zeros(n, dtype=bool)  # a state that the rule counts (v1's any state)
    lost = np.zeros(n, dtype=bool)  # a row that left the finite numbers
    with np.errstate(over='ignore', invalid='ignore'):
        for k in range(steps):
            y = plants.states
            w = ensemble.omegas(y, params)
            true = np.stack((y[:, 0], y[:, 1], w[:, 0], w[:, 1]))
            lost |= ~np.isfinite(true).all(axis=0)
            if rule.any_state:
                reached |= rule.reached(np.stack(hardware.to_joint(*true), axis=1))
            seen = models.measure(k, true)
            tau1, tau2 = law.torques(*seen)
            # run_trial's clamp(command, limits) before the actuator.
            applied = models.apply(k, k * dt, *clamp_rows((tau1, tau2), limits))
            plants.step(*applied)
        y = plants.states
        w = ensemble.omegas(y, params)
    finals = np.stack(hardware.to_joint(y[:, 0], y[:, 1], w[:, 0], w[:, 1]), axis=1)
    lost |= ~np.isfinite(finals).all(axis=1)
    for i, (case, *_models) in enumerate(rows):
        if lost[i]:
            results[case] = robustness.CaseResult(False)
            continue
        final = finals[i]
        results[case] = robustness.CaseResult(rule.decide(reached[i], final),
                                              tuple(float(v) for v in final))
    return results

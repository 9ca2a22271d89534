"""
The ensemble core's optional accelerator: its RK4 steps compiled by numba.

The free and forced RK4 on the canonical state, and the protocol's RK4 on the joint
state (:class:`~dpend_ros.core.model.physics.JointRK4`, rk4_joint), whose step the MPPI
controller's rollouts use too.

numba is an optional extra (``pip install numba``); without it, or with the environment
variable DPEND_ROS_NUMBA=0, :mod:`dpend_ros.core.model.ensemble` uses numpy and the scalar core,
which give the same numbers.
With it, RK4 over pendulums that share their parameters runs as one compiled loop: the
same operations in the same order as :mod:`dpend_ros.core.model.physics`, with numba's default
strict floating point (no fast-math, so no reassociation and no fused multiply-add) and
the C library's sin, cos, tanh and atan, so that the results stay bit for bit the scalar
core's (test_ensemble checks it). It pays where numpy's cost per call dominates: a few
pendulums stepped every millisecond (the sim's ghosts), and large grids.

Large calls (at least :data:`PARALLEL_WORK` row-steps) run on every core this process
may use, the rows split into one block a thread. Where numba has a thread-safe threading
layer (OpenMP, from Debian's libgomp1, or TBB), the blocks run on its threads: a
hand-over costs a few microseconds there, as its threads wait for the next one awake a
while. Elsewhere, and in a forked child (GNU OpenMP is not fork-safe), they run on the
caller's thread and a pool's, as the compiled loops release the GIL: a hand-over costs
some 80 us there, the waking of a sleeping thread on this VM (bench_gym's vector env
makes three a step). Each row is still the same operations on its own numbers, so the
results do not depend on the thread count or the path (test_ensemble_numba runs them
with DPEND_ROS_THREADS 1 and 2, on each path). DPEND_ROS_THREADS=1, or a process pinned
to one core, keeps every call on its calling thread.

Units as in :mod:`dpend_ros.core.model.physics`: rad, kg m^2/s, s, N m.
"""

from concurrent.futures import ThreadPoolExecutor
import functools
import importlib.util
import math
import os
import threading

from dpend_ros.core.model import physics

#: Set to 0 to use the numpy fallback even where numba is installed (to compare them).
SWITCH = 'DPEND_ROS_NUMBA'
#: The most threads a large call is split between (default: the cores this process may use).
THREADS = 'DPEND_ROS_THREADS'
#: Row-steps in a call from which it is split between threads: a hand-over to the pool
#: costs tens of microseconds, a row-step about a tenth of one.
PARALLEL_WORK = 2048
_pool = (None, 0)  # the threads beside the caller's, and how many: made when needed
#: How many of numba's threads may take the blocks (None: not looked at yet; 0 where none
#: may, as in a forked child).
_team = None
_team_lock = threading.Lock()
#: numba.prange in the compiled split loops, once numba is imported; range before.
_prange = range


@functools.lru_cache(maxsize=None)
def _installed():
    # Looked up, not imported: importing numba costs 0.4 s and tens of MB, which a sim
    # without ghosts should not pay.
    return importlib.util.find_spec('numba') is not None


def available():
    """Return True when numba is installed and DPEND_ROS_NUMBA is not 0."""
    return _installed() and os.environ.get(SWITCH, '1') != '0'


def _field(q1, q2, p1, p2, c, forced, tau1, tau2):
    d = q1 - q2
    s = math.sin(d)
    co = math.cos(d)
    m12 = c[2] * co + c[3]
    inv = 1.0 / (c[4] + c[5] * s * s - c[6] * co)
    w1 = (c[1] * p1 - m12 * p2) * inv
    w2 = (c[0] * p2 - m12 * p1) * inv
    coupling = c[2] * s * w1 * w2
    dp1 = c[7] * math.sin(q1) - coupling
    dp2 = c[8] * math.sin(q2) + coupling
    if forced:
        elbow = w2 - w1
        if c[14]:
            e1 = tau1 - c[9] * w1 - c[11] * math.atan(w1 * c[13])
            e2 = tau2 - c[10] * elbow - c[12] * math.atan(elbow * c[13])
        else:
            e1 = tau1 - c[9] * w1 - c[11] * math.tanh(w1 * c[13])
            e2 = tau2 - c[10] * elbow - c[12] * math.tanh(elbow * c[13])
        return w1, w2, dp1 + e1 - e2, dp2 + e2
    return w1, w2, dp1, dp2


def _rk4(q1, q2, p1, p2, dt, c, forced, tau1, tau2):
    """Return one RK4 step of dt from (q1, q2, p1, p2): the scalar core's, in its order."""
    half = 0.5 * dt
    sixth = dt / 6.0
    a1, a2, a3, a4 = _field(q1, q2, p1, p2, c, forced, tau1, tau2)
    b1, b2, b3, b4 = _field(q1 + half * a1, q2 + half * a2, p1 + half * a3,
                            p2 + half * a4, c, forced, tau1, tau2)
    c1, c2, c3, c4 = _field(q1 + half * b1, q2 + half * b2, p1 + half * b3,
                            p2 + half * b4, c, forced, tau1, tau2)
    d1, d2, d3, d4 = _field(q1 + dt * c1, q2 + dt * c2, p1 + dt * c3,
                            p2 + dt * c4, c, forced, tau1, tau2)
    return (q1 + sixth * (a1 + 2.0 * (b1 + c1) + d1),
            q2 + sixth * (a2 + 2.0 * (b2 + c2) + d2),
            p1 + sixth * (a3 + 2.0 * (b3 + c3) + d3),
            p2 + sixth * (a4 + 2.0 * (b4 + c4) + d4))


def _rk4_steps(lo, hi, y, steps, dt, c, forced, tau1, tau2):
    """Advance rows lo to hi of y (N, 4) by ``steps`` RK4 steps of dt, in place."""
    for i in range(lo, hi):
        q1, q2, p1, p2 = y[i, 0], y[i, 1], y[i, 2], y[i, 3]
        for _ in range(steps):
            q1, q2, p1, p2 = _rk4(q1, q2, p1, p2, dt, c, forced, tau1, tau2)
        y[i, 0], y[i, 1], y[i, 2], y[i, 3] = q1, q2, p1, p2


def _rk4_rows(lo, hi, y, dt, c, mode, tau1, tau2):
    """One RK4 step of dt for rows lo to hi of y (N, 4): mode 0 none, 1 free, 2 forced."""
    for i in range(lo, hi):
        if mode[i] != 0:
            y[i, 0], y[i, 1], y[i, 2], y[i, 3] = _rk4(
                y[i, 0], y[i, 1], y[i, 2], y[i, 3], dt, c, mode[i] == 2, tau1[i], tau2[i])


# The split twins (RowLoop): the loop over rows 0 to n, in ``parts`` blocks on numba's
# threads. One a loop, each at module level, so that numba caches its machine code.

def _rk4_steps_split(parts, n, y, steps, dt, c, forced, tau1, tau2):
    for j in _prange(parts):
        _rk4_steps(n * j // parts, n * (j + 1) // parts, y, steps, dt, c, forced, tau1,
                   tau2)


def _rk4_rows_split(parts, n, y, dt, c, mode, tau1, tau2):
    for j in _prange(parts):
        _rk4_rows(n * j // parts, n * (j + 1) // parts, y, dt, c, mode, tau1, tau2)


def _joint_field(q1, q2, dq1, dq2, tau1, tau2, k):
    # physics.make_joint_vector_field's f, without the work rate; k from joint_constants.
    k11, k12, delta, beta, det0, beta2, two_bg, neg_grav1, neg_grav2 = (
        k[0], k[1], k[2], k[3], k[4], k[5], k[6], k[7], k[8])
    b1, b2, cf1, cf2, inv_v, atan = k[9], k[10], k[11], k[12], k[13], k[14]
    s = math.sin(q2)
    c = math.cos(q2)
    m12 = k12 + beta * c
    m11 = k11 + 2.0 * beta * c
    inv = 1.0 / (det0 + beta2 * s * s - two_bg * c)
    h = beta * s
    gravity2 = neg_grav2 * math.sin(q1 + q2)
    e1 = tau1 - b1 * dq1
    e2 = tau2 - b2 * dq2
    if cf1 != 0.0:
        e1 = e1 - cf1 * (math.atan(dq1 * inv_v) if atan else math.tanh(dq1 * inv_v))
    if cf2 != 0.0:
        e2 = e2 - cf2 * (math.atan(dq2 * inv_v) if atan else math.tanh(dq2 * inv_v))
    f1 = neg_grav1 * math.sin(q1) + gravity2 + e1 + h * dq2 * (2.0 * dq1 + dq2)
    f2 = gravity2 + e2 - h * dq1 * dq1
    return dq1, dq2, (delta * f1 - m12 * f2) * inv, (m11 * f2 - m12 * f1) * inv


def _joint_rk4(q1, q2, dq1, dq2, tau1, tau2, h, k):
    # physics.JointRK4.advance: x + h ((a + 2 (b + c) + d) / 6), the torques held.
    half = 0.5 * h
    a1, a2, a3, a4 = _joint_field(q1, q2, dq1, dq2, tau1, tau2, k)
    b1, b2, b3, b4 = _joint_field(q1 + half * a1, q2 + half * a2, dq1 + half * a3,
                                  dq2 + half * a4, tau1, tau2, k)
    c1, c2, c3, c4 = _joint_field(q1 + half * b1, q2 + half * b2, dq1 + half * b3,
                                  dq2 + half * b4, tau1, tau2, k)
    d1, d2, d3, d4 = _joint_field(q1 + h * c1, q2 + h * c2, dq1 + h * c3, dq2 + h * c4,
                                  tau1, tau2, k)
    return (q1 + h * ((a1 + 2.0 * (b1 + c1) + d1) / 6.0),
            q2 + h * ((a2 + 2.0 * (b2 + c2) + d2) / 6.0),
            dq1 + h * ((a3 + 2.0 * (b3 + c3) + d3) / 6.0),
            dq2 + h * ((a4 + 2.0 * (b4 + c4) + d4) / 6.0))


def _joint_rows(lo, hi, x, y, made, dt, forced_k, free_k, mode, tau1, tau2):
    """One joint RK4 step of dt for rows lo to hi: x (4, N) joint states, y (N, 4)."""
    for i in range(lo, hi):
        if mode[i] == 0:
            continue
        if mode[i] == 2:
            q1, q2, dq1, dq2 = _joint_rk4(x[0, i], x[1, i], x[2, i], x[3, i], tau1[i],
                                          tau2[i], dt, forced_k)
        else:
            q1, q2, dq1, dq2 = _joint_rk4(x[0, i], x[1, i], x[2, i], x[3, i], 0.0, 0.0,
                                          dt, free_k)
        x[0, i], x[1, i], x[2, i], x[3, i] = q1, q2, dq1, dq2
        # JointRK4.to_canonical: physics.omega_to_momentum(q1, q1 + q2, dq1, dq1 + dq2).
        phi2 = q1 + q2
        omega2 = dq1 + dq2
        m12 = forced_k[3] * math.cos(q1 - phi2) + forced_k[16]
        y[i, 0], y[i, 1] = q1, phi2
        y[i, 2] = forced_k[15] * dq1 + m12 * omega2
        y[i, 3] = m12 * dq1 + forced_k[2] * omega2
        for j in range(4):
            made[i, j] = y[i, j]


def _joint_rows_split(parts, n, x, y, made, dt, forced_k, free_k, mode, tau1, tau2):
    for j in _prange(parts):
        _joint_rows(n * j // parts, n * (j + 1) // parts, x, y, made, dt, forced_k, free_k,
                    mode, tau1, tau2)


def _changed(y, made, fresh):
    """Set fresh[i] where row i of y is not the state made[i]; return how many are."""
    count = 0
    for i in range(y.shape[0]):
        fresh[i] = not (y[i, 0] == made[i, 0] and y[i, 1] == made[i, 1]
                        and y[i, 2] == made[i, 2] and y[i, 3] == made[i, 3])
        count += fresh[i]
    return count


def joint_constants(params, losses):
    """
    Return the plant's constants as the compiled joint field takes them (floats).

    :param params: physics.Params, shared by the rows
    :param losses: False leaves friction out, as the free step's field
    """
    k = physics.field_constants(params)
    k11, k12 = physics.joint_constants(params)
    b1, b2, cf1, cf2, inv_v = (k.b1, k.b2, k.cf1, k.cf2, k.inv_v) if losses else \
        (0.0, 0.0, 0.0, 0.0, 1.0)
    return tuple(float(v) for v in (
        k11, k12, k.delta, k.beta, k.det0, k.beta2, k.two_beta_gamma, k.neg_grav1,
        k.neg_grav2, b1, b2, cf1, cf2, inv_v, 1.0 if k.atan else 0.0, k.alpha, k.gamma))


@functools.lru_cache(maxsize=None)
def joint_kernels():
    """
    Compile the joint-state RK4 (or load it from numba's cache), once a process.

    Returns ``(step, rows, changed)``: ``step(q1, q2, dq1, dq2, tau1, tau2, h, k)`` for
    other compiled loops to call (inlined), the rows' loop behind :func:`joint_rows`, and
    :func:`changed_rows`'s.
    numpy's error model: a row that blows up gives inf or NaN, as numpy's columns do.
    """
    numba = import_numba()
    options = {'cache': True, 'error_model': 'numpy'}
    globals()['_joint_field'] = numba.njit(inline='always', **options)(_joint_field)
    step = numba.njit(inline='always', **options)(_joint_rk4)
    globals()['_joint_rk4'] = step  # what the compiled rows call
    return (step, RowLoop(_joint_rows, _joint_rows_split, options),
            numba.njit(**options)(_changed))


class RowLoop:
    """
    A loop over rows lo to hi, compiled, and its split twin, compiled when first needed.

    ``serial(lo, hi, *args)`` releases the GIL; the twin, a module-level function
    ``split(parts, n, *args)`` that calls the loop's global name on each of ``parts``
    blocks of rows 0 to n in a prange, runs them on numba's threads. The loop must not
    raise (numpy's error model): an exception in numba's threads is lost.
    """

    def __init__(self, loop, split, options):
        """Compile ``loop`` (a module-level function) with numba ``options``."""
        numba = self._numba = import_numba()
        self.serial = numba.njit(nogil=True, **options)(loop)
        # The twin calls the loop by its name: the compiled one.
        loop.__globals__[loop.__name__] = self.serial
        loop.__globals__['_prange'] = numba.prange
        self._split_source = split
        self._options = options
        self._split = None
        self._lock = threading.Lock()

    def split(self, parts, n, *args):
        """Run the loop over rows 0 to n in ``parts`` blocks on as many of numba's threads."""
        numba = self._numba
        if self._split is None:
            with self._lock:
                if self._split is None:
                    self._split = numba.njit(parallel=True, **self._options)(
                        self._split_source)
        before = numba.get_num_threads()  # this thread's, for its other parallel loops
        numba.set_num_threads(parts)
        try:
            self._split(parts, n, *args)
        finally:
            numba.set_num_threads(before)


def _probe(n):
    total = 0
    for i in _prange(n):
        total += i
    return total


def _team_threads():
    """
    Return how many of numba's threads may take blocks here, or 0 when none may.

    The first call runs a small parallel loop, which starts numba's threading layer: a
    layer that is not thread-safe (workqueue, numba's last resort) is not used, as two of
    the caller's threads could launch loops at once.
    """
    global _team
    if _team is None:
        with _team_lock:
            if _team is None:
                numba = import_numba()
                globals()['_prange'] = numba.prange
                try:
                    numba.njit(parallel=True, cache=True)(_probe)(2)
                    safe = numba.threading_layer() in ('omp', 'tbb')
                except (ValueError, ImportError):  # no threading layer could be loaded
                    safe = False
                _team = numba.config.NUMBA_NUM_THREADS if safe else 0
    return _team


def _parts(work, n):
    """Return how many threads a call of ``work`` row-steps over n rows is split between."""
    if work < PARALLEL_WORK or n < 2:
        return 1
    cores = len(os.sched_getaffinity(0))
    try:
        cores = min(cores, int(os.environ.get(THREADS, cores)))
    except ValueError:
        pass  # not a number: every core, as unset
    return max(1, min(cores, n))


def _forget_pool():
    # A forked child has none of the parent's threads: it makes a pool of its own, and
    # leaves numba's threads alone (GNU OpenMP hangs in a child of a process that used it).
    global _pool, _team
    _pool = (None, 0)
    _team = 0


os.register_at_fork(after_in_child=_forget_pool)


def threads_path(work, n):
    """
    Return where a call of ``work`` row-steps over n rows runs its blocks.

    ``'caller'``: on its calling thread alone; ``'numba'``: on numba's threads;
    ``'pool'``: on its calling thread and a pool's.
    """
    parts = _parts(work, n)
    if parts == 1:
        return 'caller'
    return 'numba' if parts <= _team_threads() else 'pool'


def run_rows(loop, n, work, *args):
    """
    Run ``loop`` over rows 0 to n, in blocks on threads when large.

    :param loop: a :class:`RowLoop`
    :param work: the row-steps of the call, to tell whether threads pay
    """
    global _pool
    parts = _parts(work, n)
    kernel = loop.serial
    if parts == 1:
        return kernel(0, n, *args)
    if parts <= _team_threads():
        return loop.split(parts, n, *args)
    pool, size = _pool
    if size < parts - 1:
        pool, size = _pool = (ThreadPoolExecutor(parts - 1, 'dpend_ros-rows'), parts - 1)
    bounds = [n * k // parts for k in range(parts + 1)]
    others = [pool.submit(kernel, bounds[k], bounds[k + 1], *args)
              for k in range(1, parts)]
    kernel(bounds[0], bounds[1], *args)
    for other in others:
        other.result()


def joint_rows(x, y, made, dt, forced_k, free_k, mode, tau1, tau2):
    """
    Advance each row by one step of dt (s) of the protocol's RK4 on the joint state.

    As :class:`~.physics.JointRK4`'s advance and to_canonical, row by row, in place:

    :param x: (4, N) the rows' joint states (rad, rad/s), carried from step to step
    :param y: (N, 4) C-ordered: their canonical states (rad, kg m^2/s), written, and
        to ``made`` (N, 4) as well (the states this step made, to tell a reset row)
    :param forced_k: :func:`joint_constants` with losses, for mode 2 (torques tau1[i],
        tau2[i], N m); ``free_k`` without, for mode 1; mode 0 leaves the row
    """
    n = y.shape[0]
    return run_rows(joint_kernels()[1], n, n, x, y, made, dt, forced_k, free_k, mode, tau1,
                    tau2)


def changed_rows(y, made, fresh):
    """
    Mark the rows of y (N, 4) that are not the states made (N, 4), as ``~(y == made).all(1)``.

    :param fresh: (N,) bool, written; returns how many rows are marked
    """
    return joint_kernels()[2](y, made, fresh)


def import_numba():
    """
    Import and return numba, with Intel's SVML off for the package's kernels.

    Where SVML is installed, numba vectorises sin and cos with it, whose results are not
    the C library's; off, a compiled loop gives the same bits on every machine.
    """
    os.environ.setdefault('NUMBA_DISABLE_INTEL_SVML', '1')
    import numba as module
    return module


@functools.lru_cache(maxsize=None)
def _compiled():
    numba = import_numba()
    # Compiled once per machine: cache=True keeps the machine code beside this module.
    # numpy's error model, as the numpy fallback's: a division by zero gives inf or NaN
    # (a raise would be lost on numba's threads).
    options = {'cache': True, 'error_model': 'numpy'}
    field = numba.njit(inline='always', **options)(_field)
    globals()['_field'] = field  # what the compiled step calls
    step = numba.njit(inline='always', **options)(_rk4)
    globals()['_rk4'] = step  # what the compiled loops call
    return (RowLoop(_rk4_steps, _rk4_steps_split, options),
            RowLoop(_rk4_rows, _rk4_rows_split, options))


def rk4_steps(y, steps, dt, c, forced, tau1, tau2):
    """
    Advance each row of y (N, 4) by ``steps`` RK4 steps of dt (s), in place.

    :param c: :func:`~.physics.field_constants` of the shared parameters, as a tuple
    :param forced: apply the torques tau1, tau2 (N m) and the losses
    """
    n = y.shape[0]
    return run_rows(_compiled()[0], n, n * steps, y, steps, dt, c, forced, tau1, tau2)


def rk4_rows(y, dt, c, mode, tau1, tau2):
    """
    Advance each row of y (N, 4) by one RK4 step of dt (s) in place, row by row.

    :param mode: (N,) int8: 0 leaves the row, 1 takes the free step, 2 the forced one
        with the row's torques tau1[i], tau2[i] (N m) and the losses
    """
    return run_rows(_compiled()[1], y.shape[0], y.shape[0], y, dt, c, mode, tau1, tau2)

"""
Benchmark of the Gymnasium environments against Gymnasium's Acrobot-v1, in the same run.

Run with `make bench`, or in the built environment `python bench/bench_gym.py`. The
in-process measurements are pinned to one core. Anchors: Acrobot-v1 (single, and
Gymnasium's SyncVectorEnv at 512 envs) for the envs; the row stepper alone for the
physical limit of the vector env; the bare rclpy ping-pong for the env over ROS.
"""

import cProfile
import functools
import math
import os
import pstats
import tempfile
import time

import benchlib  # noqa: E402, I100  (first: it puts the test helpers on sys.path)
import bench_ensemble  # noqa: E402, I100
from bench_lockstep import ROUNDS, share_of_floor  # noqa: E402, I100
from dpend_ros.core.model import ensemble, ensemble_numba, physics  # noqa: E402
import dpend_ros.envs  # noqa: E402, F401  (registers the ids)
from dpend_ros.envs.vector import PendulumVectorEnv  # noqa: E402
import gymnasium  # noqa: E402
import numpy as np  # noqa: E402

SECONDS = 3.0


#: Seconds a measurement of the tables' rounds (in_rounds).
ROUND_SECONDS = 1.0


def rate(step, batch=1, seconds=SECONDS):
    """Return calls of ``step()`` per second times ``batch``, over about ``seconds``."""
    step()
    count, began = 0, time.perf_counter()
    while time.perf_counter() - began < seconds:
        for _ in range(50):
            step()
        count += 50
    return count * batch / (time.perf_counter() - began)


def single(env, seconds=SECONDS):
    env.reset(seed=0)
    action = env.action_space.sample()

    def step():
        if env.step(action)[3]:
            env.reset()
    return rate(step, 1, seconds)


def vector(env, n, seconds=SECONDS):
    env.reset(seed=0)
    actions = np.stack([env.single_action_space.sample() for _ in range(n)])
    return rate(lambda: env.step(actions), n, seconds)


def in_rounds(measures):
    """
    Run each of ``measures`` ({name: measure()}) in turn, ROUNDS times; return the rates.

    {name: [rate of each round]}: a ratio of two of one round's is sound where the VM's
    speed drifts by half within minutes.
    """
    rates = {name: [] for name in measures}
    for _ in range(ROUNDS):
        for name, measure in measures.items():
            rates[name].append(measure())
    return rates


def ratio(rates, name, anchor):
    """Return the median over the rounds of one round's ``name`` / its ``anchor``."""
    return float(np.median(np.array(rates[name]) / np.array(rates[anchor])))


def without_numba(measure):
    """Return ``measure`` run with the numpy fallback (DPEND_ROS_NUMBA=0)."""
    def measured():
        os.environ[ensemble_numba.SWITCH] = '0'
        try:
            return measure()
        finally:
            del os.environ[ensemble_numba.SWITCH]
    return measured


def _six(m, out):
    # The velocities' cos and sin of phi1 - phi2, the observation's of phi1 and phi2.
    for i in range(m.shape[0]):
        d = m[i, 0] - m[i, 1]
        out[i] = (math.cos(d) + math.sin(d) + math.cos(m[i, 0]) + math.sin(m[i, 0])
                  + math.cos(m[i, 1]) + math.sin(m[i, 1]))


@functools.lru_cache(maxsize=None)
def _six_compiled():
    return ensemble_numba.import_numba().njit(_six)  # compiled once, not once a round


def trig_floor(n):
    """Return rows/s of the six libm calls a vector env's step makes a row, compiled."""
    six = _six_compiled()
    m = np.random.default_rng(0).uniform(-4.0, 4.0, (n, 4))
    out = np.empty(n)
    return rate(lambda: six(m, out), n)


def against_the_stepper(backend, n=4096):
    """Time the vector env, its row stepper alone and the trig it cannot skip, in rounds."""
    options = PendulumVectorEnv(num_envs=1).options
    stepper = ensemble.RowStepper(options.params, options.dt, options.integrator)
    y = np.zeros((n, 4))
    y[:, 0] = 0.1
    mode = np.full(n, 2, dtype=np.int8)
    tau = np.ones(n)
    env = gymnasium.make_vec('dpend_ros/Pendubot-v0', num_envs=n,
                             vectorization_mode='vector_entry_point')
    print(f'The vector env x {n} ({backend}) against its row stepper alone (the physical '
          "limit, every row forced) and the step's six libm calls a row (cos and sin of "
          'phi1 - phi2 for the velocities, of phi1 and phi2 for the observation), one core, '
          f'in {ROUNDS} rounds:')
    print()
    print('| round | vector env, env-steps/s | row stepper alone | the six calls alone | '
          'env / stepper | env / (stepper + six calls) |')
    print('|---|---|---|---|---|---|')
    shares, floors = [], []
    for k in range(ROUNDS):
        ours = vector(env, n)
        limit = rate(lambda: stepper.step(y, mode, tau, tau), n)
        trig = trig_floor(n)
        floor = 1.0 / (1.0 / limit + 1.0 / trig)
        shares.append(ours / limit)
        floors.append(ours / floor)
        print(f'| {k + 1} | {ours:,.0f} | {limit:,.0f} | {trig:,.0f} | {ours / limit:.0%} | '
              f'{ours / floor:.0%} |')
    share, of_floor = np.median(shares), np.median(floors)
    print()
    print(f'Median: the vector env steps at {share:.0%} of its row stepper, and at '
          f'{of_floor:.0%} of the stepper and the six calls together.')
    benchlib.figure('vector_share', f'{share:.0%}')
    benchlib.figure('vector_share_floor', f'{of_floor:.0%}')
    env.close()


#: The compiled loops of a vector-env step: those that split their rows between threads
#: (ensemble_numba.run_rows), and those that run on the calling thread.
THREADED = ('_joint_rows', '_rk4_rows', '_finish', '_observe')
ONE_THREAD = ('_prepare', '_modes', '_changed')


def where_a_step_goes(n=4096, steps=300):
    """Profile the vector env's steps on one thread: each compiled loop's share of a step."""
    os.environ[ensemble_numba.THREADS] = '1'
    try:
        env = gymnasium.make_vec('dpend_ros/Pendubot-v0', num_envs=n,
                                 vectorization_mode='vector_entry_point')
        env.reset(seed=0)
        actions = np.stack([env.single_action_space.sample() for _ in range(n)])
        for _ in range(20):
            env.step(actions)
        shares = {name: [] for name in THREADED + ONE_THREAD}
        for _ in range(ROUNDS):
            profile = cProfile.Profile()
            profile.enable()
            for _ in range(steps):
                env.step(actions)
            profile.disable()
            # Every function's own time (tottime): their sum is the steps' whole time.
            own = {}
            for (_file, _line, name), (_cc, _nc, tottime, _ct, _callers) in \
                    pstats.Stats(profile).stats.items():
                own[name] = own.get(name, 0.0) + tottime
            total = sum(own.values())
            for name in shares:
                shares[name].append(own.get(name, 0.0) / total)
        env.close()
    finally:
        del os.environ[ensemble_numba.THREADS]
    median = {name: float(np.median(values)) for name, values in shares.items()
              if max(values) > 0.0}
    print(f"Where a step of the vector env x {n} goes on one thread: each compiled loop's "
          f'share of the step (cProfile, median of {ROUNDS} rounds of {steps} steps); the '
          "rest is the step's Python around them:")
    print()
    print('| compiled loop | share of a step | on |')
    print('|---|---|---|')
    for name, share in median.items():
        where = 'every core' if name in THREADED else 'the calling thread'
        print(f'| `{name}` | {share:.1%} | {where} |')
    threaded = sum(share for name, share in median.items() if name in THREADED)
    print(f'| the rest (Python, numpy) | {1.0 - sum(median.values()):.1%} | '
          'the calling thread |')
    cores = len(os.sched_getaffinity(0))
    bound = 1.0 / ((1.0 - threaded) + threaded / cores)
    print()
    print(f'The loops that split their rows are {threaded:.0%} of a step: even split '
          f'perfectly, {cores} cores could make a step at most {bound:.2f} times as fast as '
          'one thread (Amdahl).')
    benchlib.figure('vector_threaded_share', f'{threaded:.0%}')
    benchlib.figure('vector_amdahl', f'{bound:.2f}')


def every_core(n=4096):
    """
    Time the vector env on one thread and on every core, in rounds (not pinned).

    Beside it in each round, what the machine's cores give a C loop of the same RK4
    (bench_ensemble's): split the same way, n rows in one block a thread, all waiting for
    all after each step of every row; and in one process a core, each on its own. The
    VM's second core is not always a whole one, and how much of one it is changes within
    minutes.
    """
    cores = len(os.sched_getaffinity(0))
    env = gymnasium.make_vec('dpend_ros/Pendubot-v0', num_envs=n,
                             vectorization_mode='vector_entry_point')
    directory = tempfile.TemporaryDirectory()
    lib = bench_ensemble.compile_c(directory.name)
    k = np.array(physics.field_constants(physics.Params())[:9])
    every_cpu = sorted(os.sched_getaffinity(0))
    path = {'numba': "numba's threads", 'pool': 'a pool of Python threads',
            'caller': 'its calling thread'}[ensemble_numba.threads_path(n, n)]
    print(f'The vector env x {n} on one thread (`{ensemble_numba.THREADS}=1`) and on its '
          f'{cores} cores (the default: its loops split on {path}), {ROUNDS} rounds in '
          'turn:')
    print()
    print(f'| round | one thread, env-steps/s | every core | speed-up | the C loop split the '
          f'same way over {n:,} rows, same round | the C loop in one process a core, same '
          "round | the env's speed-up / the split C loop's |")
    print('|---|---|---|---|---|---|---|')
    ups, splits, ceilings = [], [], []
    for r in range(ROUNDS):
        os.environ[ensemble_numba.THREADS] = '1'
        one = vector(env, n)
        del os.environ[ensemble_numba.THREADS]
        every = vector(env, n)
        split = bench_ensemble.c_split_speedup(lib, k, cores, n)
        ceiling = bench_ensemble.cores_ceiling(lib, k, every_cpu)
        ups.append(every / one)
        splits.append(split)
        ceilings.append(ceiling)
        print(f'| {r + 1} | {one:,.0f} | {every:,.0f} | {every / one:.2f}x | {split:.2f}x | '
              f'{ceiling:.2f}x | {every / one / split:.0%} |')
    print()
    up, split, ceiling = (float(np.median(v)) for v in (ups, splits, ceilings))
    of_split = float(np.median(np.array(ups) / np.array(splits)))
    print(f'Median speed-up on {cores} cores: {up:.2f}x (rounds {min(ups):.2f} to '
          f'{max(ups):.2f}), where the C loop split the same way got {split:.2f}x and in a '
          f'process a core {ceiling:.2f}x (the medians of the rounds): the env made '
          f"{of_split:.0%} of the split C loop's, round by round.")
    benchlib.figure('vector_cores', f'{up:.2f}')
    benchlib.figure('vector_cores_range', f'{min(ups):.2f} to {max(ups):.2f}')
    benchlib.figure('vector_cores_split', f'{split:.2f}')
    benchlib.figure('vector_cores_ceiling', f'{ceiling:.2f}')
    benchlib.figure('vector_cores_of_split', f'{of_split:.0%}')
    env.close()
    directory.cleanup()


def ros_env_rate(steps=3000):
    env = gymnasium.make('dpend_ros/Pendubot-v0', backend='ros')
    try:
        env.reset(seed=0)
        env.step([0.0])
        began = time.perf_counter()
        for _ in range(steps):
            if env.step([1.0])[3]:
                env.reset()
        return steps / (time.perf_counter() - began)
    finally:
        env.close()


def main():
    # numba sizes its thread pool by the cores it may use when it is imported: every core
    # here, before the pinning, for every_core's loops.
    os.environ.setdefault('NUMBA_NUM_THREADS', str(len(os.sched_getaffinity(0))))
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    print('## Gymnasium environments')
    print()
    print(f'One core; Acrobot-v1 and its SyncVectorEnv measured in the same run, each env '
          f'in turn for {ROUND_SECONDS:.0f} s in each of {ROUNDS} rounds: the medians of '
          "the rounds, and of each round's ratio to its anchor. Our envs on their defaults: "
          "design C.1, the protocol's RK4 on the joint state "
          f'(`{PendulumVectorEnv(num_envs=1).options.integrator}`) at dt = 2 ms, one step '
          'per action.')
    print()
    print('| environment | steps/s | us per step | against the anchor |')
    print('|---|---|---|---|')
    t = ROUND_SECONDS
    envs = {'Gymnasium Acrobot-v1, gymnasium.make (anchor)': gymnasium.make('Acrobot-v1'),
            'Gymnasium Acrobot-v1, unwrapped': gymnasium.make('Acrobot-v1').unwrapped,
            'dpend_ros/Pendubot-v0, gymnasium.make': gymnasium.make('dpend_ros/Pendubot-v0'),
            'dpend_ros/Pendubot-v0, unwrapped':
                gymnasium.make('dpend_ros/Pendubot-v0').unwrapped}
    rates = in_rounds({name: functools.partial(single, env, t) for name, env in envs.items()})
    theirs, theirs_raw, ours, ours_raw = envs
    for name, anchor in ((theirs, theirs), (theirs_raw, theirs_raw), (ours, theirs),
                         (ours_raw, theirs_raw)):
        value = float(np.median(rates[name]))
        print(f'| {name} | {value:,.0f} | {1e6 / value:.1f} | '
              f'{ratio(rates, name, anchor):.2f}x |')
    benchlib.figure('single_us', f'{1e6 / np.median(rates[ours]):.1f}')
    benchlib.figure('acrobot_us', f'{1e6 / np.median(rates[theirs]):.1f}')
    print()
    print('| vector environment | env-steps/s | against SyncVectorEnv(Acrobot-v1) x 512 |')
    print('|---|---|---|')
    backend = 'numba' if ensemble_numba.available() else 'numpy'
    sync = 'Gymnasium SyncVectorEnv, Acrobot-v1 x 512 (anchor)'
    measures = {sync: functools.partial(vector, gymnasium.make_vec(
        'Acrobot-v1', num_envs=512, vectorization_mode='sync'), 512, t)}
    for n in (512, 4096):
        measures[f'PendulumVectorEnv x {n} ({backend})'] = functools.partial(
            vector, gymnasium.make_vec('dpend_ros/Pendubot-v0', num_envs=n,
                                       vectorization_mode='vector_entry_point'), n, t)
    os.environ[ensemble_numba.SWITCH] = '0'
    numpy_env = PendulumVectorEnv(num_envs=4096)
    del os.environ[ensemble_numba.SWITCH]
    without = 'PendulumVectorEnv x 4096 (numpy, without numba)'
    measures[without] = without_numba(functools.partial(vector, numpy_env, 4096, t))
    rates = in_rounds(measures)
    for name in measures:
        value = float(np.median(rates[name]))
        print(f'| {name} | {value:,.0f} | {ratio(rates, name, sync):.0f}x |')
    ours = f'PendulumVectorEnv x 4096 ({backend})'
    benchlib.figure('vector_4096', f'{np.median(rates[ours]) / 1e6:.1f} M')
    benchlib.figure('vector_ratio', f'{ratio(rates, ours, sync):.0f}')
    print()
    against_the_stepper(backend)
    print()
    os.sched_setaffinity(0, set(range(os.cpu_count())))
    every_core()
    print()
    where_a_step_goes()
    print()
    median = share_of_floor('`gymnasium.make(..., backend="ros")`, steps/s', ros_env_rate)
    print()
    print(f'The env over ROS steps at {median:.0%} of the floor (the median of {ROUNDS} '
          'rounds).')
    benchlib.figure('ros_share', f'{median:.0%}')


if __name__ == '__main__':
    with benchlib.report('gym'):
        main()

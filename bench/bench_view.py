"""
Benchmark of the web view: its CPU beside the sim's, the page's frame rate and delay.

Run with `make bench`, or in the built environment `python bench/bench_view.py
[--screenshot docs/view.png]`. The sim runs at its defaults (100 samples/s, real time),
the view at its default 60 frames/s, with one headless Chromium (Debian's) showing the
page. The delay is the page's own report: from the sim's publishing of a frame's newest
sample (its DDS source timestamp) to the page's drawing of that frame.
"""

import argparse
import os
import shutil
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
import benchlib  # noqa: E402, I100  (first: it puts the test helpers on sys.path)
from bench_sim import cpu_seconds  # noqa: E402, I100
from processes import RosProcess  # noqa: E402
from sim_helpers import sim_args  # noqa: E402
from test_view_browser import CHROMIUM, CHROMIUM_ARGS  # noqa: E402
from view_helpers import URL  # noqa: E402

#: Rounds of WINDOW s each; the figures are their medians (the VM's speed drifts).
WINDOW = 10.0
ROUNDS = 5
#: What the view paid before it polled: the cheapest rclpy subscriber to the same samples
#: (the view's QoS, no QoS event handlers), woken for each one, which only counts them.
BARE_SUBSCRIBER = r"""
import sys
import rclpy
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray
rclpy.init()
node = rclpy.create_node('bench_bare_subscriber')
count = [0]
node.create_subscription(
    Float64MultiArray, sys.argv[1], lambda msg: count.__setitem__(0, count[0] + 1),
    QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT),
    event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
print(count[0])
"""
#: The floor: the frames alone. A bare aiohttp server that sends one frame's worth of JSON
#: (two samples and the readouts, as the view's frames at 100 samples/s and 60 frames/s)
#: to each WebSocket client, 60 times a second from a deadline, with nothing else to do.
#: Its page only counts them; it is opened in the same browser as the view's; like the
#: view's, its WebSocket refuses permessage-deflate, which aiohttp would grant. Given a
#: topic (argv[1]), it also takes that topic's queued samples at each frame, as the view
#: does, straight from a bare rclpy subscription that no executor waits on (raw, as the
#: view takes them, with the view's QoS): the floor of any view that shows every sample.
BARE_FRAMES = r"""
import asyncio, json, signal, sys, time
from aiohttp import web
take = None
if len(sys.argv) > 1:
    import rclpy
    from rclpy.event_handler import SubscriptionEventCallbacks
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray
    rclpy.init()
    node = rclpy.create_node('bench_bare_frames')
    reader = node.create_subscription(
        Float64MultiArray, sys.argv[1], lambda msg: None,
        QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT), raw=True,
        event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))

    def take():
        taken = 0
        with reader.handle:
            while reader.handle.take_message(Float64MultiArray, True) is not None:
                taken += 1
        return taken
PAGE = ('<script>window.frames_in = 0; const ws = new WebSocket(`ws://${location.host}/ws`);'
        'ws.onmessage = () => { window.frames_in += 1; };</script>')
names = ('t phi1 phi2 omega1 omega2 p1 p2 H W tau1 tau2 m1 m2 l1 l2 g episode '
         'energy_error real_time_factor').split()
clients, sent, taken = set(), [0], [0]
async def index(_request):
    return web.Response(text=PAGE, content_type='text/html')
async def socket(request):
    ws = web.WebSocketResponse(compress=False)
    await ws.prepare(request)
    clients.add(ws)
    async for _message in ws:
        pass
    clients.discard(ws)
    return ws
async def tick():
    loop, k = asyncio.get_running_loop(), 0
    due = loop.time()
    while True:
        k += 1
        t = k / 60.0
        if take is not None:
            taken[0] += take()
        frame = {'type': 'frame', 'stamp': time.time(),
                 'samples': [[t + i * 0.01, 0.1 * i, 0.2, 0.3, 0.4, 1e-12] for i in range(2)],
                 'state': {name: t + j for j, name in enumerate(names)}, 'ghosts': []}
        text = json.dumps(frame)
        for ws in list(clients):
            await ws.send_str(text)
            sent[0] += 1
        due = max(due + 1.0 / 60.0, loop.time())
        await asyncio.sleep(due - loop.time())
async def main():
    app = web.Application()
    app.router.add_get('/', index)
    app.router.add_get('/ws', socket)
    runner = web.AppRunner(app)
    await runner.setup()
    site = web.TCPSite(runner, '127.0.0.1', 0)
    await site.start()
    print(runner.addresses[0][1], flush=True)
    stop = asyncio.Event()
    asyncio.get_running_loop().add_signal_handler(signal.SIGINT, stop.set)
    task = asyncio.create_task(tick())
    await stop.wait()
    task.cancel()
    await runner.cleanup()
    print(sent[0], taken[0], flush=True)
asyncio.run(main())
"""


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--screenshot', help='save a PNG of the page here')
    args = parser.parse_args()
    if CHROMIUM is None:
        print('no Chromium (apt-get install chromium): the view benchmark is skipped')
        return
    from playwright.sync_api import sync_playwright
    os.environ.setdefault('ROS_DOMAIN_ID', str(os.getpid() % 100 + 1))
    sim = RosProcess('sim', *sim_args('/bench_view', publish_clock=False))
    view = RosProcess('view', '--ros-args', '-r', '__ns:=/bench_view', '-p', 'port:=0')
    bare = subprocess.Popen([sys.executable, '-c', BARE_SUBSCRIBER, '/bench_view/phase_state'],
                            stdout=subprocess.PIPE, text=True)
    frames_only = subprocess.Popen([sys.executable, '-c', BARE_FRAMES],
                                   stdout=subprocess.PIPE, text=True)
    frames_takes = subprocess.Popen([sys.executable, '-c', BARE_FRAMES,
                                     '/bench_view/phase_state'],
                                    stdout=subprocess.PIPE, text=True)
    try:
        bare_url = f'http://127.0.0.1:{int(frames_only.stdout.readline())}/'
        takes_url = f'http://127.0.0.1:{int(frames_takes.stdout.readline())}/'
        view.wait_for_output('following /bench_view/dpend_sim')
        url = URL.search(view.output()).group(1)
        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={'width': 1100, 'height': 900})
            page.goto(url)
            floor_page = browser.new_page()
            floor_page.goto(bare_url)
            takes_page = browser.new_page()
            takes_page.goto(takes_url)
            floor_page.wait_for_function('window.frames_in > 30')
            takes_page.wait_for_function('window.frames_in > 30')
            page.wait_for_function('window.dpendView.frames > 30')
            time.sleep(2.0)  # past start-up: the portraits have points, the trail a tail
            page.evaluate('window.dpendView.delays = []')
            pids = (sim.popen.pid, view.popen.pid, bare.pid, frames_only.pid,
                    frames_takes.pid)
            began, draws0 = time.monotonic(), page.evaluate('window.dpendView.draws')
            frames0 = page.evaluate('window.dpendView.frames')
            # (sim, view, bare subscriber, frames floor, frames and takes floor) CPU shares
            rounds = []
            for _ in range(ROUNDS):
                cpu0, wall0 = [cpu_seconds(pid) for pid in pids], time.monotonic()
                time.sleep(WINDOW)
                wall = time.monotonic() - wall0
                rounds.append([(cpu_seconds(pid) - c) / wall for pid, c in zip(pids, cpu0)])
            wall = time.monotonic() - began
            fps = (page.evaluate('window.dpendView.draws') - draws0) / wall
            frames = (page.evaluate('window.dpendView.frames') - frames0) / wall
            delays = np.array(page.evaluate('window.dpendView.delays')) * 1e3
            if args.screenshot:
                page.screenshot(path=args.screenshot, full_page=True)
            browser.close()
    finally:
        taken = {}  # samples that each floor took (its last number printed)
        for floor in (frames_only, frames_takes):
            floor.send_signal(2)
            try:
                taken[floor] = int(floor.communicate(timeout=20)[0].split()[-1])
            except (subprocess.TimeoutExpired, ValueError, IndexError):
                floor.kill()
        took = taken.get(frames_takes, 0)
        bare.send_signal(2)
        try:
            counted = int(bare.communicate(timeout=20)[0].strip() or 0)
        except (subprocess.TimeoutExpired, ValueError):
            bare.kill()
            counted = 0
        for process in (view, sim):
            try:
                process.stop()
            except AssertionError as error:
                print(error)
    p50, p99 = np.percentile(delays, [50, 99])
    sim_cpu, view_cpu, bare_cpu, floor_cpu, takes_cpu = np.median(np.array(rounds), axis=0)
    view_sim = np.median([v / s for s, v, _b, _f, _t in rounds])
    view_floor = np.median([v / f for _s, v, _b, f, _t in rounds])
    floor_sim = np.median([f / s for s, _v, _b, f, _t in rounds])
    woken_sim = np.median([b / s for s, _v, b, _f, _t in rounds])
    takes_sim = np.median([t / s for s, _v, _b, _f, t in rounds])
    view_takes = np.median([v / t for _s, v, _b, _f, t in rounds])
    print(f'web view, one headless Chromium, sim at 100 samples/s, {ROUNDS} rounds of '
          f'{WINDOW:.0f} s, each figure the median of the rounds ({shutil.which("chromium")}):')
    print('| figure | value |')
    print('|---|---|')
    print(f'| CPU of the view | {view_cpu:.1%} of a core |')
    print(f'| CPU of the sim, same run | {sim_cpu:.1%} of a core |')
    listed = ', '.join(f'{v / s:.2f}' for s, v, _b, _f, _t in rounds)
    print(f'| view / sim CPU (rounds: {listed}) | {view_sim:.2f} |')
    print(f'| CPU of a bare aiohttp server sending the same frames, 60 a second, to a page in '
          f'the same browser (the floor), same run | {floor_cpu:.1%} of a core |')
    print(f'| view / the floor | {view_floor:.2f} |')
    print(f'| the floor / sim CPU | {floor_sim:.2f} |')
    print(f'| CPU of the same server that also takes the same samples at each frame from a '
          f'bare rclpy subscription, raw, as the view takes them (the floor of a view that '
          f'shows every sample), same run | {takes_cpu:.1%} of a core ({took:,} samples) |')
    print(f'| that floor / sim CPU | {takes_sim:.2f} |')
    print(f'| view / that floor | {view_takes:.2f} |')
    print(f'| CPU of a bare rclpy subscriber woken for each of the same samples (what the '
          f'view paid before it polled), same run | {bare_cpu:.1%} of a core ({counted:,} '
          'samples) |')
    benchlib.figure('view_floor', f'{view_floor:.2f}')
    benchlib.figure('view_sim', f'{view_sim:.2f}')
    benchlib.figure('floor_sim', f'{floor_sim:.2f}')
    benchlib.figure('woken_sim', f'{woken_sim:.2f}')
    benchlib.figure('takes_sim', f'{takes_sim:.2f}')
    benchlib.figure('view_takes', f'{view_takes:.2f}')
    print(f'| frames drawn by Chromium | {fps:.1f} per s |')
    print(f'| frames received from the view | {frames:.1f} per s |')
    print(f'| delay, sample published to frame drawn | p50 {p50:.1f} ms, p99 {p99:.1f} ms '
          f'({len(delays)} frames) |')


if __name__ == '__main__':
    with benchlib.report('view'):
        main()

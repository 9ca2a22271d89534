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

WINDOW = 20.0
#: The floor: the cheapest rclpy subscriber to the same samples (the view's QoS, no QoS
#: event handlers), which only counts them. Its CPU is rclpy's own cost of waking for each.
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
    try:
        view.wait_for_output('following /bench_view/dpend_sim')
        url = URL.search(view.output()).group(1)
        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={'width': 1100, 'height': 900})
            page.goto(url)
            page.wait_for_function('window.dpendView.frames > 30')
            time.sleep(2.0)  # past start-up: the portraits have points, the trail a tail
            page.evaluate('window.dpendView.delays = []')
            cpu0 = (cpu_seconds(sim.popen.pid), cpu_seconds(view.popen.pid),
                    cpu_seconds(bare.pid))
            wall0, draws0 = time.monotonic(), page.evaluate('window.dpendView.draws')
            frames0 = page.evaluate('window.dpendView.frames')
            time.sleep(WINDOW)
            wall = time.monotonic() - wall0
            sim_cpu = (cpu_seconds(sim.popen.pid) - cpu0[0]) / wall
            view_cpu = (cpu_seconds(view.popen.pid) - cpu0[1]) / wall
            bare_cpu = (cpu_seconds(bare.pid) - cpu0[2]) / wall
            fps = (page.evaluate('window.dpendView.draws') - draws0) / wall
            frames = (page.evaluate('window.dpendView.frames') - frames0) / wall
            delays = np.array(page.evaluate('window.dpendView.delays')) * 1e3
            if args.screenshot:
                page.screenshot(path=args.screenshot, full_page=True)
            browser.close()
    finally:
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
    print(f'web view, one headless Chromium, sim at 100 samples/s, {WINDOW:.0f} s '
          f'({shutil.which("chromium")}):')
    print('| figure | value |')
    print('|---|---|')
    print(f'| CPU of the view | {view_cpu:.1%} of a core |')
    print(f'| CPU of the sim, same run | {sim_cpu:.1%} of a core |')
    print(f'| view / sim CPU | {view_cpu / sim_cpu:.2f} |')
    print(f'| CPU of a bare rclpy subscriber to the same samples (the floor), same run | '
          f'{bare_cpu:.1%} of a core ({counted:,} samples) |')
    print(f'| view / the floor | {view_cpu / bare_cpu:.2f} |')
    benchlib.figure('view_floor', f'{view_cpu / bare_cpu:.2f}')
    benchlib.figure('view_sim', f'{view_cpu / sim_cpu:.2f}')
    benchlib.figure('floor_sim', f'{bare_cpu / sim_cpu:.2f}')
    print(f'| frames drawn by Chromium | {fps:.1f} per s |')
    print(f'| frames received from the view | {frames:.1f} per s |')
    print(f'| delay, sample published to frame drawn | p50 {p50:.1f} ms, p99 {p99:.1f} ms '
          f'({len(delays)} frames) |')


if __name__ == '__main__':
    with benchlib.report('view'):
        main()

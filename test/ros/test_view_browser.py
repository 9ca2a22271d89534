"""The web view in a real browser (Debian's headless Chromium, driven by Playwright)."""

import csv
import math
import os
import shutil

from dpend_ros.core.simulation import fields
from needs import need
import pytest
from recordings import recorded_rows
from sim_helpers import get_parameter_values, set_parameters, wait_until
from std_msgs.msg import Float64MultiArray
from view_helpers import start_stack, start_view

CHROMIUM = shutil.which('chromium') or shutil.which('chromium-browser')
#: As the machine's notes say: no sandbox as root, and none of Chromium's own traffic.
CHROMIUM_ARGS = ['--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
                 '--disable-background-networking', '--disable-component-update',
                 '--disable-sync']
TIMEOUT_MS = 20000


@pytest.fixture(scope='module')
def browser():
    need(CHROMIUM is not None, 'no Chromium: apt-get install chromium to run the browser tests')
    from playwright.sync_api import sync_playwright
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            yield browser
        finally:
            browser.close()


class Page:
    """A page of the view, with every console error and page error it shows."""

    def __init__(self, browser, url):
        self.context = browser.new_context(viewport={'width': 1100, 'height': 900})
        self.page = self.context.new_page()
        self.page.set_default_timeout(TIMEOUT_MS)
        self.errors = []
        self.page.on('console', lambda m: m.type == 'error' and self.errors.append(m.text))
        self.page.on('pageerror', lambda e: self.errors.append(str(e)))
        self.page.goto(url)
        self.until('window.dpendView.frames > 5 && window.dpendView.params.m2 !== undefined')

    def until(self, expression, arg=None):
        self.page.wait_for_function(expression, arg=arg, timeout=TIMEOUT_MS)

    def value(self, expression):
        return self.page.evaluate(expression)

    def close(self):
        self.context.close()


@pytest.fixture
def stack(launch, namespace, tmp_path, browser):
    csv_path = tmp_path / 'run.csv'
    sim, recorder, view, url = start_stack(launch, namespace, csv=csv_path)
    page = Page(browser, url)
    yield {'sim': sim, 'view': view, 'url': url, 'page': page, 'csv': csv_path,
           'node': f'{namespace}/dpend_sim'}
    page.close()
    assert 'Traceback' not in view.output()


def test_page_loads_clean_and_the_pendulum_moves(stack):
    page = stack['page']
    canvas = page.page.locator('#pendulum')
    t0 = page.value('window.dpendView.state.t')
    first = canvas.screenshot()
    page.until('t => window.dpendView.state.t > t + 0.5', t0)
    second = canvas.screenshot()
    assert first != second
    # Readouts follow the state; the sim runs at real time, as the page reports.
    assert page.page.locator('#r_episode').text_content() == '0'
    page.until('Math.abs(window.dpendView.state.real_time_factor - 1) < 0.1')
    page.until('window.dpendView.fps > 0')
    assert page.errors == []


def test_m2_slider_sets_the_sim_and_the_csv_shows_the_switch(ros, stack):
    page = stack['page']
    slider = page.page.locator('#m2_range')
    slider.focus()
    slider.press('ArrowRight')  # one step of 0.1 kg, as a user's key press
    wait_until(lambda: get_parameter_values(ros, stack['node'], 'm2') == {'m2': 1.1},
               what='the sim to take m2 = 1.1')
    page.until("document.getElementById('m2_number').value === '1.1'")

    def masses():
        with open(stack['csv']) as f:
            return [float(row['m2']) for row in csv.DictReader(f)]
    wait_until(lambda: os.path.exists(stack['csv']) and 1.1 in masses(), 30.0,
               'the CSV to show m2 = 1.1')
    m2 = masses()
    switch = m2.index(1.1)
    assert switch > 0 and set(m2[:switch]) == {1.0} and set(m2[switch:]) == {1.1}
    assert page.errors == []


def test_a_refused_value_shows_the_sims_reason_and_springs_back(ros, stack):
    page = stack['page']
    # The reason the sim itself gives, asked directly.
    reason = set_parameters(ros, stack['node'], l2=-1.0)[0].reason
    assert reason
    box = page.page.locator('#l2_number')
    box.fill('-1')
    box.press('Enter')
    page.until("document.getElementById('message').textContent.startsWith('refused')")
    assert page.page.locator('#message').text_content() == f'refused: {reason}'
    page.until("document.getElementById('l2_number').value === '1'")
    assert page.page.locator('#l2_range').input_value() == '1'
    assert get_parameter_values(ros, stack['node'], 'l2') == {'l2': 1.0}
    assert page.errors == []


def test_reset_pause_and_changes_made_elsewhere(ros, stack):
    page = stack['page']
    page.page.locator('#reset').click()
    page.until("document.getElementById('r_episode').textContent === '1'")
    # The reply may come after the new episode's first sample.
    page.until("document.getElementById('message').textContent.startsWith('reset at t=')")

    # `ros2 param set` from elsewhere shows up on the page.
    assert set_parameters(ros, stack['node'], m1=2.5, initial_phi1=0.5)[0].successful
    page.until("document.getElementById('m1_number').value === '2.5'")
    page.until("document.getElementById('initial_phi1_number').value === '0.5'")

    page.page.locator('#pause').click()
    wait_until(lambda: get_parameter_values(ros, stack['node'], 'paused') == {'paused': True},
               what='the sim to pause')
    page.until("document.getElementById('pause').textContent === 'resume'")
    page.page.locator('#pause').click()
    wait_until(lambda: get_parameter_values(ros, stack['node'], 'paused') == {'paused': False},
               what='the sim to resume')
    assert page.errors == []


def test_torque_slider_pushes_the_sim(ros, stack, namespace):
    page = stack['page']
    phases = ros.subscribe(Float64MultiArray, f'{namespace}/phase_state')
    slider = page.page.locator('#tau2')
    slider.focus()
    for _ in range(5):
        slider.press('ArrowRight')  # +0.5 N m
    wait_until(lambda: phases.messages and math.isclose(phases.messages[-1].data[16], 0.5),
               what='tau2 = 0.5 N m in phase_state')
    page.page.locator('#release').click()
    wait_until(lambda: phases.messages[-1].data[16] == 0.0, what='tau2 back to 0')
    # The knock button: the sim's knock topic drives both joints (the *_applied fields)
    # whatever the commands, which stay 0.
    applied = [fields.PHASE_FIELDS.index(f) for f in ('tau1_applied', 'tau2_applied')]
    count = len(phases.messages)
    page.page.locator('#knock').click()
    wait_until(lambda: any(m.data[applied[0]] != 0.0 and m.data[applied[1]] != 0.0
                           for m in phases.messages[count:]), what='a knock on both joints')
    assert page.page.locator('#message').text_content().startswith('knocked towards')
    assert all(m.data[16] == 0.0 for m in phases.messages[count:])
    assert page.errors == []


def test_closing_a_browser_leaves_the_sim_and_the_other_pages_alone(
        ros, stack, namespace, browser):
    phases = ros.subscribe(Float64MultiArray, f'{namespace}/phase_state')
    other = Page(browser, stack['url'])

    def achieved(count):
        start = len(phases.messages)
        phases.wait_for(start + count)
        sent = phases.sent[start:start + count]
        t = [m.data[0] for m in phases.messages[start:start + count]]
        return (t[-1] - t[0]) / (sent[-1] - sent[0])

    with_pages = achieved(200)
    stack['page'].close()
    without = achieved(200)
    # The sim goes on after the close. Its rate is a fact of the machine (bench_view): two
    # pages drawing in software on two cores took it to 0.83 of real time here, and beside
    # the suite's other worker a 2 s window after the close once showed 0.65 against 1.04
    # before it (a window above 1 is the sim catching up a lag). So only a loose floor.
    assert with_pages > 0.3 and without > 0.3, (with_pages, without)
    frames = other.value('window.dpendView.frames')
    other.until('n => window.dpendView.frames > n + 30', frames)
    assert other.errors == []
    other.close()


def test_the_page_draws_the_ghosts(launch, namespace, browser):
    _sim, _recorder, view, url = start_stack(launch, namespace, ghosts=5)
    page = Page(browser, url)
    try:
        page.until('window.dpendView.ghosts.length === 5')
        assert page.errors == []
    finally:
        page.close()
    assert 'Traceback' not in view.output()


def test_the_page_follows_a_replay_and_hides_what_it_cannot_obey(
        ros, launch, namespace, tmp_path, browser):
    run = tmp_path / 'past_run.csv'
    with open(run, 'w', newline='') as f:
        writer = csv.writer(f)
        writer.writerow(fields.PHASE_FIELDS)
        for row in recorded_rows((2.0, 2.5, 0.0, 0.0), 10, 20000):
            writer.writerow([repr(row[name]) for name in fields.PHASE_FIELDS])
    view, url = start_view(launch, namespace)
    replay = launch('replay', str(run), '--loop', '--ros-args', '-r', f'__ns:={namespace}')
    view.wait_for_output('following the replay of')
    context = browser.new_context(viewport={'width': 1100, 'height': 900})
    try:
        page = context.new_page()
        errors = []
        page.on('pageerror', lambda e: errors.append(str(e)))
        page.goto(url)
        page.wait_for_function("window.dpendView.source === 'replay' && "
                               'window.dpendView.frames > 5', timeout=TIMEOUT_MS)
        assert page.locator('#sim').text_content() == 'replay past_run.csv'
        for hidden in ('#controls', '#torques', '#reset'):
            assert not page.locator(hidden).is_visible(), hidden
        assert page.locator('#pause').is_visible()
        t0 = page.evaluate('window.dpendView.state.t')
        page.wait_for_function('t => window.dpendView.state.t > t + 0.3', arg=t0,
                               timeout=TIMEOUT_MS)
        page.locator('#pause').click()
        wait_until(lambda: get_parameter_values(
            ros, f'{namespace}/dpend_replay', 'paused')['paused'] is True,
            what='the replay to pause from the page')
        page.wait_for_function('window.dpendView.params.paused === true', timeout=TIMEOUT_MS)
        assert errors == []
    finally:
        context.close()
    assert replay.stop() == 0
    assert 'Traceback' not in view.output()

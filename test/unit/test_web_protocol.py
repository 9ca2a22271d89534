"""The view's frames and the decoding of a page's requests, without ROS or a browser."""

import json
import math

from dpend_ros.core.simulation.fields import PHASE_FIELDS as FIELDS
from dpend_ros.web import protocol
from dpend_ros.web.protocol import decode_request, FrameBuilder, RequestError
from hypothesis import given, settings, strategies as st
import pytest


def sample(t, H, W=0.0, episode=0, m2=1.0):
    values = dict.fromkeys(FIELDS, 0.0)
    values.update(t=t, H=H, W=W, episode=episode, m1=1.0, m2=m2, l1=1.0, l2=1.0, g=9.8,
                  phi1=0.1 * t, phi2=0.2 * t)
    return values


def test_energy_error_restarts_with_the_sims_baseline():
    frames = FrameBuilder()
    frames.add(sample(0.0, H=5.0), sent=100.0)
    frames.add(sample(0.01, H=5.5, W=0.5), sent=100.01)
    frames.add(sample(0.02, H=5.5 + 1e-9, W=0.5), sent=100.02)
    frame = frames.frame(now=100.02)
    assert [s[-1] for s in frame['samples']] == [0.0, 0.0, pytest.approx(1e-9, abs=1e-15)]
    # A new episode, or new masses, lengths or g: a new baseline, as in the sim.
    frames.add(sample(0.03, H=2.0, episode=1), sent=100.03)
    frames.add(sample(0.04, H=2.0 + 2e-9, W=0.0, episode=1), sent=100.04)
    frames.add(sample(0.05, H=7.0, W=0.1, episode=1, m2=2.0), sent=100.05)
    frame = frames.frame(now=100.05)
    errors = [s[-1] for s in frame['samples']]
    assert errors[0] == 0.0 and errors[1] == pytest.approx(2e-9, abs=1e-15)
    assert errors[2] == pytest.approx(0.0, abs=1e-12)
    assert frame['state']['m2'] == 2.0 and frame['state']['episode'] == 1
    assert frame['stamp'] == 100.05
    assert frames.frame(now=100.06) is None  # nothing new


def test_a_row_makes_the_frame_its_fields_make():
    by_fields, by_rows = FrameBuilder(), FrameBuilder()
    for k, values in enumerate([sample(0.0, H=5.0), sample(0.01, H=5.5, W=0.5, episode=2),
                                sample(0.02, H=5.6, W=0.5, episode=2, m2=3.0)]):
        values['episode'] = int(values['episode'])  # as phase_state.decode gives it
        by_fields.add(values, sent=100.0 + k)
        by_rows.add_row(tuple(float(values[name]) for name in FIELDS), sent=100.0 + k)
    frame = by_rows.frame(now=103.0)
    assert protocol.encode(frame) == protocol.encode(by_fields.frame(now=103.0))
    assert '"episode":2,' in protocol.encode(frame)  # a count, as the page shows it
    row = [0.0] * len(FIELDS)
    row[FIELDS.index('omega2')] = math.nan
    with pytest.raises(ValueError, match='not finite: omega2'):
        by_rows.add_row(tuple(row), sent=104.0)
    assert by_rows.frame(now=104.0) is None  # what it had is kept; nothing new


def test_a_message_is_compact_strict_json():
    assert protocol.encode({'type': 'x', 'v': [1.5, 2]}) == '{"type":"x","v":[1.5,2]}'
    for bad in (math.nan, math.inf):
        with pytest.raises(ValueError):
            protocol.encode({'type': 'x', 'v': bad})  # the page's JSON.parse has no NaN


def test_real_time_factor_from_the_publishers_clock():
    frames = FrameBuilder()
    for k in range(301):  # 3 s of samples, published at half real time
        frames.add(sample(0.005 * k, H=1.0), sent=1000.0 + 0.01 * k)
    assert frames.real_time_factor(now=1003.0) == pytest.approx(0.5)
    assert frames.real_time_factor(now=1004.0) == 0.0  # no sample lately: stopped


def test_a_frame_carries_at_most_its_limit_of_samples():
    frames = FrameBuilder()
    for k in range(protocol.MAX_SAMPLES_PER_FRAME + 50):
        frames.add(sample(0.01 * k, H=1.0), sent=float(k))
    frame = frames.frame(now=0.0)
    assert len(frame['samples']) == protocol.MAX_SAMPLES_PER_FRAME
    assert frame['samples'][-1][0] == frame['state']['t']  # the newest are kept
    json.loads(protocol.encode(frame))


def test_good_requests():
    assert decode_request('{"op": "set", "name": "m2", "value": 2, "id": 3}') == (
        'set', {'name': 'm2', 'value': 2.0, 'id': 3})
    assert decode_request('{"op": "set", "name": "paused", "value": true}') == (
        'set', {'name': 'paused', 'value': True, 'id': None})
    assert decode_request('{"op": "reset", "id": 1}') == ('reset', {'id': 1})
    assert decode_request('{"op": "knock", "id": 2}') == ('knock', {'id': 2})
    assert decode_request('{"op": "effort", "tau": [1, -0.5]}') == (
        'effort', {'tau': (1.0, -0.5)})


@pytest.mark.parametrize('text, reason', [
    ('{', 'not JSON'),
    ('"set"', 'expected a JSON object, got str'),
    ('{"op": "fly"}', "unknown op 'fly'"),
    ('{"op": "set", "name": "integrator", "value": 1}', "cannot set 'integrator'"),
    ('{"op": "set", "name": "m1", "value": NaN}', 'm1 must be a finite number'),
    ('{"op": "set", "name": "m1", "value": true}', 'm1 must be a finite number'),
    ('{"op": "set", "name": "m1"}', 'm1 must be a finite number, got None'),
    ('{"op": "effort", "tau": [1, Infinity]}', 'tau must be two finite numbers'),
    ('{"op": "effort", "tau": "push"}', 'tau must be two finite numbers'),
    ('{"op": "reset", "id": 1.5}', 'id must be an integer'),
])
def test_bad_requests_name_the_problem(text, reason):
    with pytest.raises(RequestError, match=reason.replace('(', r'\(')):
        decode_request(text)


def test_ghosts_go_with_the_frames_while_they_are_published():
    frames = FrameBuilder()
    frames.set_ghosts([(0.1, 0.2), (0.3, 0.4)], now=10.0)
    frames.add(sample(0.0, H=1.0), sent=10.0)
    assert frames.frame(now=10.1)['ghosts'] == [(0.1, 0.2), (0.3, 0.4)]
    frames.add(sample(0.01, H=1.0), sent=11.0)
    assert frames.frame(now=11.0)['ghosts'] == []  # none for longer than their lifetime


# Every message that is not a valid request gets an error reply, never another exception.

@pytest.mark.full
@settings(max_examples=400, deadline=None)
@given(st.one_of(st.text(max_size=protocol.MAX_REQUEST), st.binary(max_size=200),
                 st.recursive(st.none() | st.booleans() | st.integers() | st.floats()
                              | st.text(max_size=10),
                              lambda inner: st.lists(inner, max_size=4)
                              | st.dictionaries(st.text(max_size=6), inner, max_size=4),
                              max_leaves=12).map(lambda v: json.dumps(v))))
def test_any_message_is_a_request_or_a_clean_refusal(data):
    try:
        op, fields = protocol.decode_message(data)
    except RequestError as error:
        assert str(error) and len(str(error)) < 400, 'the reason names the problem briefly'
    else:
        assert op in ('set', 'reset', 'knock', 'effort')
        protocol.encode({'type': 'result', **fields})  # whatever it took, it can answer


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(['set', 'effort']), st.one_of(
    st.integers(min_value=-10 ** 400, max_value=10 ** 400), st.floats(),
    st.lists(st.integers(min_value=-10 ** 400, max_value=10 ** 400), max_size=3)))
def test_any_value_in_a_request_is_taken_or_refused(op, value):
    text = json.dumps({'op': op, 'name': 'm1', 'value': value, 'tau': value, 'id': 1})
    try:
        _op, fields = protocol.decode_message(text)
    except RequestError:
        return
    for v in ([fields['value']] if op == 'set' else fields['tau']):
        assert math.isfinite(v)


@pytest.mark.parametrize('text', [
    '{"op": "set", "name": "m1", "value": ' + '9' * 400 + '}',
    '[' * 2000 + ']' * 2000,
    '{"op": "reset", "id": ' + '1' * 5000 + '}',
    '{"op": "reset", "id": ' + str(2 ** 60) + '}',
    '{"op": ' + '9' * 4000 + '}',
])
def test_the_messages_that_once_killed_the_handler_are_refused(text):
    with pytest.raises(RequestError):
        protocol.decode_message(text)

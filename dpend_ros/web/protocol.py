"""
The web view's WebSocket contract: what the page may ask, and the frames it is sent.

ROS-free. The view node feeds :class:`FrameBuilder` with phase_state samples and turns
:func:`decode_message` results into ROS calls; the page (web/static/view.js) speaks the
same JSON. This module owns every message's shape and every size and type check: the
node builds each message it sends with the functions below, never by hand.

Page to view, one JSON object per text message:

- ``{"op": "set", "name": NAME, "value": V, "id": N}``: SetParameters on the sim, for
  NAME in :data:`CONTROLS`;
- ``{"op": "reset", "id": N}``: the sim's ``reset`` service;
- ``{"op": "knock", "id": N}``: a knock of the sim to a random state, on its ``knock``
  topic (the view draws the target: both absolute angles uniform in [-pi, pi));
- ``{"op": "effort", "tau": [TAU1, TAU2]}``: torques in N m on ``effort_commands``, held
  (re-sent) by the view while this page stays connected, until it sends [0, 0].

View to page:

- ``{"type": "hello", "namespace": NS, "sim": NODE, "controls": [...]}`` on connect;
- ``{"type": "params", "values": {...}}``: the sim's parameters in force, on connect and
  whenever they change (from the page or from anywhere else: /parameter_events);
- ``{"type": "frame", ...}`` at the display rate (:meth:`FrameBuilder.frame`), with
  the ghost pendulums' angles where the sim has ghosts;
- ``{"type": "result", "id": N, "op": OP, "ok": BOOL, "reason": TEXT, ...}``: the answer
  to a set, a reset or a knock, with the sim's own reason when it refuses;
- ``{"type": "error", "reason": TEXT}`` for a message that could not be understood.
"""

import collections
import json
import math
import operator

from dpend_ros.core.simulation.fields import PHASE_FIELDS

#: Parameters of dpend_sim the page may set (the sliders, number boxes and pause).
NUMBERS = ('m1', 'm2', 'l1', 'l2', 'g',
           'initial_phi1', 'initial_phi2', 'initial_omega1', 'initial_omega2')
CONTROLS = NUMBERS + ('paused',)
#: Parameters the page shows but does not set (in lockstep it sends no torques).
SHOWN = CONTROLS + ('max_effort', 'publish_rate', 'real_time_factor', 'integrator',
                    'lockstep')
#: Largest request (bytes) a page may send; anything longer is refused by the server.
MAX_REQUEST = 4096
#: Largest request id: JavaScript's largest safe integer, so the page reads it back exact.
MAX_ID = 2 ** 53 - 1
#: Wall time (s) over which the achieved real-time factor is measured.
RATE_WINDOW = 2.0
#: Samples per frame at most: a page far behind gets the newest, not a flood.
MAX_SAMPLES_PER_FRAME = 200
#: Wall time (s) after which ghosts that are no longer published leave the page.
GHOST_LIFETIME = 0.5


class RequestError(ValueError):
    """A page's message that cannot be carried out; the text says why."""


def decode_message(data):
    """
    Parse one WebSocket message from a page: text of at most MAX_REQUEST bytes.

    :param data: the message as received, str for a text frame, bytes for a binary one
    :returns: as :func:`decode_request`
    :raises RequestError: naming what is wrong
    """
    if isinstance(data, (bytes, bytearray)):
        raise RequestError('expected a text message (JSON)')
    if len(data) > MAX_REQUEST:
        raise RequestError(f'message of {len(data)} bytes; at most {MAX_REQUEST}')
    return decode_request(data)


def decode_request(text):
    """
    Parse one message from a page into ``(op, fields)``.

    :param text: the WebSocket text message
    :returns: ``('set', {'name', 'value', 'id'})``, ``('reset', {'id'})``,
        ``('knock', {'id'})`` or ``('effort', {'tau': (tau1, tau2)})`` with tau in N m
    :raises RequestError: naming what is wrong
    """
    try:
        request = json.loads(text)
    except RecursionError:
        raise RequestError('not JSON this view reads: nested too deeply') from None
    except (ValueError, TypeError) as error:
        raise RequestError(f'not JSON: {error}') from None
    if not isinstance(request, dict):
        raise RequestError(f'expected a JSON object, got {type(request).__name__}')
    op = request.get('op')
    request_id = request.get('id')
    if request_id is not None and (not isinstance(request_id, int)
                                   or isinstance(request_id, bool)
                                   or abs(request_id) > MAX_ID):
        raise RequestError(f'id must be an integer within +-{MAX_ID}, got '
                           f'{_short(request_id)}')
    if op == 'set':
        name = request.get('name')
        value = request.get('value')
        if name not in CONTROLS:
            raise RequestError(f'cannot set {_short(name)}: the page may set only '
                               + ', '.join(CONTROLS))
        if name == 'paused':
            if not isinstance(value, bool):
                raise RequestError(f'paused must be true or false, got {_short(value)}')
        elif not _is_number(value):
            raise RequestError(f'{name} must be a finite number, got {_short(value)}')
        else:
            value = float(value)
        return 'set', {'name': name, 'value': value, 'id': request_id}
    if op in ('reset', 'knock'):
        return op, {'id': request_id}
    if op == 'effort':
        tau = request.get('tau')
        if not (isinstance(tau, list) and len(tau) == 2 and all(map(_is_number, tau))):
            raise RequestError(f'tau must be two finite numbers [tau1, tau2] in N m, '
                               f'got {_short(tau)}')
        return 'effort', {'tau': (float(tau[0]), float(tau[1]))}
    raise RequestError(f'unknown op {_short(op)}: expected set, reset, knock or effort')


def _short(value, limit=80):
    """Return repr(value), cut to ``limit`` characters: replies quote, never echo, input."""
    try:
        text = repr(value)
    except ValueError:  # an integer beyond Python's digit limit for str()
        return 'an integer too long to print'
    return text if len(text) <= limit else text[:limit - 3] + '...'


def _is_number(value):
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        return False
    try:
        return math.isfinite(float(value))
    except OverflowError:  # an integer of hundreds of digits
        return False


#: One encoder for every message: json.dumps with options makes a new one at each call,
#: a sixth of a frame's encoding, cold, at 60 frames a second (bench_view).
_ENCODER = json.JSONEncoder(allow_nan=False, separators=(',', ':'))


def encode(message):
    """Return the JSON text of a message to a page (finite floats only)."""
    return _ENCODER.encode(message)


def hello(namespace, sim):
    """Return the text of the greeting: the view's namespace, its sim and the controls."""
    return encode({'type': 'hello', 'namespace': namespace, 'sim': sim,
                   'controls': list(CONTROLS)})


def source(kind, name):
    """Return the text that says what the view follows: ``sim`` or ``replay``, and its name."""
    return encode({'type': 'source', 'kind': kind, 'name': name})


def params(values):
    """Return the text of the sim's parameters in force, ``{name: value}``."""
    return encode({'type': 'params', 'values': dict(values)})


def result(op, request_id, ok, reason, **fields):
    """Return the text of the answer to a set or a reset (``fields``: name, value)."""
    return encode({'type': 'result', 'op': op, 'id': request_id, 'ok': bool(ok),
                   'reason': reason, **fields})


def error(reason):
    """Return the text of the answer to a message that could not be understood."""
    return encode({'type': 'error', 'reason': reason})


_INDEX = {name: k for k, name in enumerate(PHASE_FIELDS)}
#: The fields whose change restarts the energy baseline H0, and those of a sample in a
#: frame's ``samples`` (its energy error follows them), by position in PHASE_FIELDS.
_BASELINE = operator.itemgetter(*(_INDEX[n] for n in ('episode', 'm1', 'm2', 'l1', 'l2', 'g')))
_POINT = operator.itemgetter(*(_INDEX[n] for n in ('t', 'phi1', 'phi2', 'omega1', 'omega2')))
_T, _H, _W = _INDEX['t'], _INDEX['H'], _INDEX['W']
#: The fields of a frame's readout, from its newest sample.
READOUT = ('t', 'phi1', 'phi2', 'omega1', 'omega2', 'p1', 'p2', 'H', 'W', 'tau1', 'tau2',
           'm1', 'm2', 'l1', 'l2', 'g', 'episode')
_READOUT = operator.itemgetter(*(_INDEX[n] for n in READOUT))


class FrameBuilder:
    """
    Collect phase_state samples and make a frame of them at the display rate.

    It tracks what the page shows but phase_state does not carry: the energy baseline
    H0 (restarted, as in the sim, at each episode and each change of m, l or g; the first
    sample seen stands for it when the view joins late) and the real-time factor the sim
    achieves, from the publishers' wall timestamps.
    """

    def __init__(self):
        self._pending = collections.deque(maxlen=MAX_SAMPLES_PER_FRAME)
        self._latest = None
        self._baseline_key = None
        self._h0 = 0.0
        self._window = collections.deque()
        self._ghosts = ([], -math.inf)

    def set_ghosts(self, ghosts, now):
        """Take the ghosts' angles, [(phi1, phi2), ...] in rad, received at wall ``now``."""
        self._ghosts = (list(ghosts), now)

    def add(self, values, sent):
        """
        Take one decoded phase_state sample, ``{field: value}``: see :meth:`add_row`.

        :param values: from :func:`dpend_ros.ros.topics.phase_state.decode`
        """
        self.add_row(tuple(values[name] for name in PHASE_FIELDS), sent)

    def add_row(self, row, sent):
        """
        Take one phase_state sample, its values in PHASE_FIELDS order.

        :param row: from :func:`dpend_ros.ros.topics.phase_state.decode_row`
        :param sent: the publisher's wall time of the sample (s since the epoch)
        :raises ValueError: for a sample with a value that is not finite, which no page
            could be sent (the frames are strict JSON); the builder keeps what it had
        """
        # One sum is finite only when every value is (NaN and inf carry through it); a
        # sum that overflows is looked at value by value.
        if not math.isfinite(sum(row)):
            bad = [name for name, value in zip(PHASE_FIELDS, row) if not math.isfinite(value)]
            if bad:
                raise ValueError(f"not finite: {', '.join(bad)}")
        # Fields by position, a C call a set (itemgetter): the view takes each sample
        # cold, where a dict of its fields cost more than the rest of it (bench_view).
        key = _BASELINE(row)
        if key != self._baseline_key:
            self._baseline_key = key
            # W counts from the baseline, so H - W is H0 at any sample after it.
            self._h0 = row[_H] - row[_W]
        error = row[_H] - self._h0 - row[_W]
        self._pending.append(_POINT(row) + (error,))
        self._latest = (row, sent, error)
        window = self._window
        window.append((sent, row[_T]))
        while window and window[0][0] < sent - RATE_WINDOW:
            window.popleft()

    def real_time_factor(self, now):
        """Return the achieved real-time factor over RATE_WINDOW; 0 if no recent sample."""
        window = self._window
        if len(window) < 2 or now - window[-1][0] > 0.5:
            return 0.0
        (wall0, t0), (wall1, t1) = window[0], window[-1]
        return (t1 - t0) / (wall1 - wall0) if wall1 > wall0 else 0.0

    def frame(self, now):
        """
        Return the next frame as a dict, or None when no sample came since the last one.

        The frame carries every sample since the last frame (for the portraits and the
        energy chart) and the readouts of the newest; ``stamp`` is that sample's
        publisher wall time, for the page to report its end-to-end delay.
        """
        if not self._pending:
            return None
        row, sent, error = self._latest
        samples = list(self._pending)
        self._pending.clear()
        readout = dict(zip(READOUT, _READOUT(row)))
        readout['episode'] = int(readout['episode'])
        readout['energy_error'] = error
        readout['real_time_factor'] = self.real_time_factor(now)
        ghosts, received = self._ghosts
        return {'type': 'frame', 'stamp': sent, 'samples': samples, 'state': readout,
                'ghosts': ghosts if now - received < GHOST_LIFETIME else []}

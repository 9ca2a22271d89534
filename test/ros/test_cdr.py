"""
dpend_ros.ros.cdr: spliced bytes against rclpy's own serializer, in this process.

CDR leaves its padding bytes unspecified, and rclpy's serializer leaves them as its buffer
held them (two serializations of one message can differ there). So each spliced message
is read back by rclpy's deserializer and compared field by field, every double by its
bits, and its size is that of rclpy's bytes.
"""

import struct

from dpend_ros.core.model import physics
from dpend_ros.core.simulation.fields import PHASE_FIELDS, PHASE_LABEL
from dpend_ros.core.simulation.simulation import InitialConditions, Simulation
from dpend_ros.ros import cdr
from dpend_ros.ros.nodes.sim_node import joint_states_splice
from dpend_ros.ros.topics import effort, joint_states, phase_state
from hypothesis import given, settings, strategies as st
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

pytestmark = pytest.mark.in_process

#: Every double, -0.0, subnormals and the largest ones included (the sim sends no
#: non-finite number, but the bytes of one are spliced as rclpy makes them too).
DOUBLES = st.floats(allow_nan=False, allow_infinity=True, width=64)
NAMES = st.text(st.characters(codec='utf-8', exclude_characters='\x00'), max_size=12)


def samples():
    """Return the samples of a run with a knock, a torque and a noisy sensor and actuator."""
    sim = Simulation(physics.Params(m1=1.3, m2=0.7, l1=0.9, l2=1.1, b1=0.01),
                     InitialConditions(1.0, -0.5, 0.3, -0.2))
    sim.set_actuator(0.5, (0.2, 0.1), [], 3)
    sim.set_sensor((1e-3, 1e-3, 1e-2, 1e-2), 0.0, 4)
    sim.set_effort((0.4, -0.3))
    sim.knock(2.0, -1.0, 0.3)
    return [sim.sample()] + list(sim.advance(2.0, 10 ** 6))


def fields_of(msg):
    """Return a message's fields as nested tuples, each double as its 8 bytes."""
    if isinstance(msg, float):
        return struct.pack('<d', msg)
    if isinstance(msg, (int, str)):
        return msg
    if hasattr(msg, 'get_fields_and_field_types'):
        return tuple((name, fields_of(getattr(msg, name)))
                     for name in msg.get_fields_and_field_types())
    return tuple(fields_of(item) for item in msg)


def check_same(data, msg):
    """Check that ``data`` reads back as ``msg`` and is as long as rclpy's bytes of it."""
    assert len(data) == len(serialize_message(msg))
    assert fields_of(deserialize_message(data, type(msg))) == fields_of(msg)


def test_phase_state_bytes_are_rclpys_for_every_sample_of_a_run():
    source = '/robot1/dpend_sim#1f2e.18c0ffee'
    encoder = phase_state.RawEncoder(source)
    msg = phase_state.make_message(source)
    run = samples()
    assert len(run) > 100
    for sample in run:
        data = encoder.encode(sample)
        assert isinstance(data, bytes)
        check_same(data, phase_state.encode(msg, sample))


@settings(max_examples=200, deadline=None)
@given(st.lists(DOUBLES, min_size=36, max_size=36), NAMES)
def test_a_slot_of_doubles_is_spliced_as_rclpy_serializes_it(values, label):
    template = Float64MultiArray()
    template.layout.dim = [phase_state.make_message(label).layout.dim[0]]
    splice = cdr.Splice(template, [(cdr.setter('data'), '36d')])
    msg = Float64MultiArray()
    msg.layout.dim = [phase_state.make_message(label).layout.dim[0]]
    msg.data = values
    check_same(splice.encode(tuple(values)), msg)


@settings(max_examples=200, deadline=None)
@given(st.lists(NAMES, min_size=0, max_size=3), NAMES,
       st.integers(-2 ** 31, 2 ** 31 - 1), st.integers(0, 2 ** 32 - 1),
       st.lists(DOUBLES, min_size=6, max_size=6))
def test_joint_states_are_spliced_as_rclpy_serializes_them(names, frame, sec, nanosec, v):
    splice = joint_states_splice(names, frame)
    msg = JointState()
    msg.name = names
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    msg.position, msg.velocity, msg.effort = v[:2], v[2:4], v[4:]
    check_same(splice.encode((sec, nanosec), v[:2], v[2:4], v[4:]), msg)


@settings(max_examples=300, deadline=None)
@given(st.lists(NAMES, max_size=3), NAMES, st.integers(-2 ** 31, 2 ** 31 - 1),
       st.integers(0, 2 ** 32 - 1), st.lists(DOUBLES, max_size=3),
       st.lists(DOUBLES, max_size=3), st.lists(DOUBLES, max_size=3))
def test_joint_states_bytes_read_as_rclpys_deserializer_reads_them(
        names, frame, sec, nanosec, position, velocity, efforts):
    msg = JointState()
    msg.name = names
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    msg.position, msg.velocity, msg.effort = position, velocity, efforts
    data = serialize_message(msg)
    # Twice: the second read is the remembered layout's, as a sim's every message after
    # its first. Then a message of the same length with other labels and numbers, which
    # that layout must not misread.
    other = JointState(name=[n[::-1] for n in names], position=list(reversed(position)))
    other.header.frame_id = frame[::-1]
    other.header.stamp.sec = -1 - sec
    other.velocity, other.effort = efforts, velocity
    for data in (data, data, serialize_message(other)):
        read = joint_states.decode_bytes(data)
        rclpys = deserialize_message(data, JointState)
        assert (read.sec, read.nanosec, read.frame_id, read.name) == \
            (rclpys.header.stamp.sec, rclpys.header.stamp.nanosec, rclpys.header.frame_id,
             tuple(rclpys.name))
        for mine, theirs in ((read.position, rclpys.position),
                             (read.velocity, rclpys.velocity), (read.effort, rclpys.effort)):
            assert fields_of(mine) == fields_of(list(theirs))
        assert read.stamp == rclpys.header.stamp.sec + rclpys.header.stamp.nanosec * 1e-9
        assert read.stamp_ns == rclpys.header.stamp.sec * 10 ** 9 + \
            rclpys.header.stamp.nanosec


def test_a_sims_joint_states_read_from_their_layout_as_rclpy_reads_them():
    splice = joint_states.splice(['shoulder', 'elbow'], 'base')
    for k, sample in enumerate(samples()):
        data = splice.encode(divmod(k * 10 ** 7, 10 ** 9), sample.measured[:2],
                             sample.measured[2:], sample.tau)
        read, rclpys = joint_states.decode_bytes(data), deserialize_message(data, JointState)
        assert (read.sec, read.nanosec) == (rclpys.header.stamp.sec,
                                            rclpys.header.stamp.nanosec)
        assert fields_of(read.position + read.velocity + read.effort) == \
            fields_of(list(rclpys.position) + list(rclpys.velocity) + list(rclpys.effort))


def test_bytes_that_are_not_joint_states_are_named():
    good = serialize_message(JointState(name=['a', 'b'], position=[1.0, 2.0]))
    from std_msgs.msg import String
    # Cut within position's first double (rclpy's bytes may end in unused bytes).
    for data, problem in ((good[:good.index(b'\xf0?')], 'the message ends at byte'),
                          (good[:2], 'not a CDR message'),
                          (serialize_message(String(data='joint1')), 'the message ends at byte')):
        with pytest.raises(ValueError, match=problem):
            joint_states.decode_bytes(data)


@settings(max_examples=100, deadline=None)
@given(DOUBLES, DOUBLES)
def test_an_effort_command_is_spliced_as_rclpy_serializes_it(tau1, tau2):
    check_same(effort.command_bytes(tau1, tau2), effort.make_command(tau1, tau2))


def test_a_slot_that_is_not_in_the_bytes_is_refused():
    with pytest.raises(ValueError, match='slot 0'):
        cdr.Splice(Float64MultiArray(), [(lambda m, v: None, '2d')])
    splice = joint_states_splice(['a', 'b'], 'base')
    with pytest.raises(struct.error):
        splice.encode((0, 0), (1.0,), (2.0, 3.0), (4.0, 5.0))  # one position, not two


def dims(labels):
    from std_msgs.msg import MultiArrayDimension
    return [MultiArrayDimension(label=label, size=k, stride=2 * k)
            for k, label in enumerate(labels)]


@settings(max_examples=300, deadline=None)
@given(st.lists(NAMES, max_size=4), st.integers(0, 2 ** 32 - 1),
       st.lists(DOUBLES, max_size=40))
def test_the_reader_reads_what_rclpys_deserializer_reads(labels, offset, values):
    msg = Float64MultiArray()
    msg.layout.dim = dims(labels)
    msg.layout.data_offset = offset
    msg.data = values
    reader = cdr.Reader(serialize_message(msg))
    read = []
    for _ in range(reader.uint32()):
        read.append((reader.string(), reader.uint32(), reader.uint32()))
    assert read == [(d.label, d.size, d.stride) for d in msg.layout.dim]
    assert reader.uint32() == offset
    assert [struct.pack('<d', v) for v in reader.doubles()] == \
        [struct.pack('<d', v) for v in values]


def test_phase_state_bytes_decode_as_the_message_does():
    source = '/robot1/dpend_sim#1f2e.18c0ffee'
    msg = phase_state.make_message(source)
    for sample in samples():
        phase_state.encode(msg, sample)
        values, read_source = phase_state.decode_bytes(serialize_message(msg))
        assert read_source == source == phase_state.source_of(msg)
        assert values == phase_state.decode(msg)
        assert [type(v) for v in values.values()] == \
            [type(v) for v in phase_state.decode(msg).values()]
    assert phase_state.decode_bytes(serialize_message(phase_state.encode(
        phase_state.make_message(), samples()[0])))[1] == ''


def test_phase_state_bytes_of_two_sims_of_one_length_read_each_as_its_own():
    """The layout remembered for one sim's bytes must not read another's of one length."""
    run = samples()[:20]
    messages = {source: phase_state.make_message(source)
                for source in ('/a/dpend_sim#1', '/b/dpend_sim#1')}
    for sample in run:
        for source, msg in messages.items():
            phase_state.encode(msg, sample)
            data = serialize_message(msg)
            values, read_source = phase_state.decode_bytes(data)
            assert read_source == source
            assert [struct.pack('<d', v) if isinstance(v, float) else v
                    for v in values.values()] == \
                [struct.pack('<d', v) if isinstance(v, float) else v
                 for v in phase_state.decode(msg).values()]
    assert len(serialize_message(messages['/a/dpend_sim#1'])) == \
        len(serialize_message(messages['/b/dpend_sim#1']))


def bits(values):
    return [struct.pack('<d', v) for v in values]


def test_phase_state_rows_are_the_messages_fields_in_their_order_bit_for_bit():
    source = '/robot1/dpend_sim#1f2e.18c0ffee'
    msg = phase_state.make_message(source)
    # The same fields in another order (another sim's label), and one field more.
    shuffled = phase_state.make_message(source)
    shuffled.layout.dim[0].label = ','.join(reversed(PHASE_FIELDS))
    newer = phase_state.make_message(source)
    newer.layout.dim[0].label = PHASE_LABEL + ',z_new'
    newer.layout.dim[0].size = newer.layout.dim[0].stride = len(PHASE_FIELDS) + 1
    for sample in samples()[:30]:
        phase_state.encode(msg, sample)
        expected = [float(phase_state.decode(msg)[name]) for name in PHASE_FIELDS]
        shuffled.data = list(reversed(msg.data))
        newer.data = list(msg.data) + [7.0]
        for other in (msg, shuffled, newer):
            row, read_source = phase_state.decode_row(serialize_message(other))
            assert read_source == source
            assert bits(row) == bits(expected)


def test_bytes_that_are_not_a_phase_state_sample_are_named():
    good = serialize_message(phase_state.encode(phase_state.make_message('s'), samples()[0]))
    from std_msgs.msg import String
    cases = [
        (good[:len(good) // 2], 'the message ends at byte'),
        (good[:3], 'not a CDR message'),
        (b'\x07' + good[1:], 'not a CDR message'),
        (serialize_message(String(data='phi1,phi2')), 'the message ends at byte'),
        (serialize_message(Float64MultiArray(data=[1.0, 2.0])), 'the layout names 0 fields'),
    ]
    short = phase_state.make_message('s')
    short.layout.dim[0].label = 't,phi1'
    short.data = [0.0, 1.0]
    cases.append((serialize_message(short), 'the layout lacks the field(s)'))
    bad_utf8 = bytearray(good)
    at = bad_utf8.index(b't,')
    bad_utf8[at] = 0xff
    cases.append((bytes(bad_utf8), 'is not UTF-8'))
    unterminated = bytearray(good)
    unterminated[at - 4 + struct.unpack_from('<I', good, at - 4)[0] + 3] = ord('x')
    cases.append((bytes(unterminated), 'does not end in NUL'))
    for data, problem in cases:
        for decode in (phase_state.decode_bytes, phase_state.decode_row):
            with pytest.raises(ValueError,
                               match=problem.replace('(', r'\(').replace(')', r'\)')):
                decode(data)

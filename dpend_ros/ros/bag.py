"""
rosbag2 bags in MCAP, written as `ros2 bag record -s mcap` writes them, on a pip install.

A bag is a directory: ``NAME_0.mcap`` (the messages) and ``metadata.yaml`` (what
`ros2 bag info` and `ros2 bag play` read first). :class:`BagWriter` writes both with the
`mcap` library:

- each topic is an MCAP channel with message encoding ``cdr``, its schema the
  ``ros2msg`` text of its type (the .msg file with each dependency appended after a line
  of ``=`` and ``MSG: pkg/Type``, as rosbag2 writes it, from the definitions the
  interface packages ship), and its QoS profile as ``offered_qos_profiles``;
- the messages are the serialized bytes as they came off the wire, with the receive
  time as log_time and the publisher's source timestamp as publish_time;
- :meth:`BagWriter.flush` closes the chunk in progress, writes it and rewrites
  metadata.yaml (atomically), so that a bag cut off by SIGKILL is whole up to its last
  flush: its MCAP lacks only the summary and the footer;
- :func:`recover` gives such a bag (cut off by SIGKILL, a full disk or a power cut, so
  perhaps ending in part of a chunk) its summary, footer and metadata.yaml again, keeping
  every message up to the last whole chunk, so that every reader opens it (rosbags'
  AnyReader and mcap's make_reader refuse a file with no footer). The recorder recovers
  a bag it finds at its output path before anything else; ``ros2 run dpend_ros
  recover BAG`` does it by hand, as ``mcap recover`` and ``ros2 bag reindex`` do.

Units: times in ns since the epoch, as rosbag2's.
"""

import argparse
import os
import re
import sys

from ament_index_python.packages import get_package_share_directory
from mcap.writer import CompressionType, Writer
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, ReliabilityPolicy

#: rosbag2's metadata version that Jazzy writes.
METADATA_VERSION = 9
#: The primitive types of the ROS interface language.
PRIMITIVES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'))
_SEPARATOR = '=' * 80
#: Chunks of this size (bytes) are closed and written even between flushes.
CHUNK_SIZE = 1 << 20
#: The bytes that open and close an MCAP file.
MAGIC = b'\x89MCAP0\r\n'


class BagError(Exception):
    """A bag that cannot be written: the message names the path and the reason."""


def _definition_file(type_name):
    package, _msg, name = type_name.split('/')
    return os.path.join(get_package_share_directory(package), 'msg', name + '.msg')


def _field_types(text, package):
    """Return the complex types (pkg/msg/Name) that a .msg text's fields use, in order."""
    found = []
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        kind = line.split()[0]
        if '=' in line.split(None, 1)[-1] and kind in PRIMITIVES:
            continue  # a constant
        kind = re.sub(r'\[.*\]$', '', kind)
        kind = re.sub(r'<=\d+$', '', kind)  # bounded strings
        if kind in PRIMITIVES:
            continue
        if kind == 'Header':
            kind = 'std_msgs/Header'
        pkg, name = kind.split('/') if '/' in kind else (package, kind)
        found.append(f'{pkg}/msg/{name}')
    return found


def message_definition(type_name):
    """
    Return the ros2msg schema text of ``type_name`` (``pkg/msg/Name``), as rosbag2 builds it.

    :raises BagError: when an interface package or definition is not installed
    """
    try:
        with open(_definition_file(type_name)) as f:
            text = f.read()
    except (LookupError, OSError) as error:
        raise BagError(f'no message definition for {type_name}: {error}') from None
    parts, seen = [text.rstrip('\n')], {type_name}
    queue = _field_types(text, type_name.split('/')[0])
    while queue:
        dependency = queue.pop(0)
        if dependency in seen:
            continue
        seen.add(dependency)
        try:
            with open(_definition_file(dependency)) as f:
                dep_text = f.read()
        except (LookupError, OSError) as error:
            raise BagError(f'no message definition for {dependency}: {error}') from None
        package, _msg, name = dependency.split('/')
        parts.append(f'{_SEPARATOR}\nMSG: {package}/{name}\n{dep_text.rstrip(chr(10))}')
        queue.extend(_field_types(dep_text, package))
    return '\n'.join(parts) + '\n'


def _duration(seconds):
    sec = int(seconds) if seconds < 2 ** 31 else 2147483647
    nsec = int(round((seconds - sec) * 1e9)) if seconds < 2 ** 31 else 4294967295
    return {'sec': sec, 'nsec': nsec}


def qos_profile(qos):
    """Return a QoSProfile as rosbag2 version 9 stores it: a dict of lowercase policies."""
    def policy(value, kind):
        return kind(value).name.lower()
    deadline = qos.deadline.nanoseconds / 1e9
    lifespan = qos.lifespan.nanoseconds / 1e9
    lease = qos.liveliness_lease_duration.nanoseconds / 1e9
    return {
        'history': policy(qos.history, HistoryPolicy),
        'depth': qos.depth,
        'reliability': policy(qos.reliability, ReliabilityPolicy),
        'durability': policy(qos.durability, DurabilityPolicy),
        'deadline': _infinite(deadline),
        'lifespan': _infinite(lifespan),
        'liveliness': policy(qos.liveliness, LivelinessPolicy),
        'liveliness_lease_duration': _infinite(lease),
        'avoid_ros_namespace_conventions': bool(qos.avoid_ros_namespace_conventions),
    }


def _infinite(seconds):
    # rclpy's default durations are 0 ("infinite" to rmw); rosbag2 writes them so too.
    return _duration(seconds) if seconds > 0 else {'sec': 0, 'nsec': 0}


def _yaml(value, indent=0):
    """Return ``value`` (dicts, lists, str, int, bool) as block YAML, as rosbag2's."""
    pad = ' ' * indent
    if isinstance(value, dict):
        if not value:
            return ' {}'
        out = []
        for key, item in value.items():
            text = _yaml(item, indent + 2)
            out.append(f'\n{pad}{key}:{text}')
        return ''.join(out)
    if isinstance(value, list):
        if not value:
            return ' []'
        out = []
        for item in value:
            text = _yaml(item, indent + 2).lstrip('\n')
            out.append(f'\n{pad}- {text.lstrip()}')
        return ''.join(out)
    if isinstance(value, bool):
        return ' true' if value else ' false'
    if isinstance(value, int):
        return f' {value}'
    return ' ' + _quote(str(value))


def _quote(text):
    if text == '' or re.search(r'[:#\n"\'{}\[\],&*!|>%@`]|^\s|\s$', text):
        return '"' + text.replace('\\', '\\\\').replace('"', '\\"').replace(
            '\n', '\\n') + '"'
    return text


def qos_yaml(profiles):
    """Return the ``offered_qos_profiles`` string of an MCAP channel: the profiles' YAML."""
    return _yaml(profiles).lstrip('\n')


class BagWriter:
    """One bag directory being written: topics registered first, then messages."""

    def __init__(self, path, if_exists='error', compression='zstd'):
        """
        Create the bag directory ``path`` and its MCAP file.

        :param if_exists: error (refuse an existing path) or overwrite (replace a bag
            there: a directory holding metadata.yaml and .mcap files only)
        :raises BagError: naming the path and what is wrong
        """
        self.path = os.path.abspath(path)
        self.name = os.path.basename(self.path.rstrip(os.sep))
        self.file_name = f'{self.name}_0.mcap'
        self._prepare(if_exists)
        try:
            self._stream = open(os.path.join(self.path, self.file_name), 'wb')
        except OSError as error:
            raise BagError(f'cannot write {self.path}: {error.strerror}') from None
        kind = CompressionType.ZSTD if compression == 'zstd' else CompressionType.NONE
        self._writer = Writer(self._stream, chunk_size=CHUNK_SIZE, compression=kind)
        self._writer.start(profile='ros2', library='dpend_ros')
        self._compression = compression
        self._topics = {}
        self._counts = {}
        self._first = None
        self._last = None
        self.closed = False

    def _prepare(self, if_exists):
        path = self.path
        if os.path.exists(path):
            if if_exists != 'overwrite':
                raise BagError(f'output_path {path} exists; refusing to overwrite it (set '
                               'if_exists to overwrite)')
            if not os.path.isdir(path):
                raise BagError(f'output_path {path} is a file, not a bag directory')
            foreign = [n for n in os.listdir(path)
                       if n != 'metadata.yaml' and not n.endswith('.mcap')]
            if foreign:
                raise BagError(f'output_path {path} holds {foreign[0]}, so it is not a bag; '
                               'refusing to overwrite it')
            for name in os.listdir(path):
                os.remove(os.path.join(path, name))
        else:
            try:
                os.makedirs(path)
            except OSError as error:
                raise BagError(f'cannot create {path}: {error.strerror}') from None

    def add_topic(self, name, type_name, qos):
        """Register a topic (its full name, ``pkg/msg/Type``, and its rclpy QoSProfile)."""
        schema = self._writer.register_schema(
            type_name, 'ros2msg', message_definition(type_name).encode())
        profiles = [qos_profile(qos)]
        channel = self._writer.register_channel(
            name, 'cdr', schema, {'offered_qos_profiles': qos_yaml(profiles)})
        self._topics[name] = (channel, type_name, profiles)
        self._counts[name] = 0

    def has_topic(self, name):
        """Return True once the topic ``name`` is registered."""
        return name in self._topics

    def write(self, topic, data, log_time, publish_time=None):
        """Add one serialized message of ``topic``, its times in ns since the epoch."""
        channel = self._topics[topic][0]
        count = self._counts[topic]
        self._writer.add_message(channel, log_time, bytes(data),
                                 log_time if publish_time is None else publish_time,
                                 sequence=count)
        self._counts[topic] = count + 1
        self._first = log_time if self._first is None else min(self._first, log_time)
        self._last = log_time if self._last is None else max(self._last, log_time)

    @property
    def message_count(self):
        """Return how many messages the bag holds so far."""
        return sum(self._counts.values())

    def flush(self):
        """
        Write the chunk in progress to the OS, then metadata.yaml.

        :raises OSError: from the file system (a full disk, for one)
        """
        self._writer.flush()
        os.fsync(self._stream.fileno())
        self._write_metadata()

    def close(self):
        """Finish the MCAP (its summary) and write the final metadata.yaml."""
        if self.closed:
            return
        self.closed = True
        try:
            self._writer.finish()
        finally:
            self._stream.close()
        self._write_metadata()

    def abandon(self):
        """Close the file after a write failed, keeping what reached the disk."""
        self.closed = True
        try:
            self._stream.close()
        except OSError:
            pass

    def metadata(self):
        """Return metadata.yaml's content: rosbag2_bagfile_information, version 9."""
        topics = [(name, type_name, profiles, self._counts[name])
                  for name, (_channel, type_name, profiles) in self._topics.items()]
        return metadata_text(self.file_name, topics, self._first, self._last)

    def _write_metadata(self):
        write_atomically(os.path.join(self.path, 'metadata.yaml'), self.metadata())


def metadata_text(file_name, topics, first, last):
    """
    Return a bag's metadata.yaml: rosbag2_bagfile_information, version 9.

    :param topics: ``(name, type name, offered QoS profiles, message count)`` of each
    :param first: the first message's log time, ns since the epoch (None: no message)
    :param last: the last message's log time, ns
    """
    first = first or 0
    duration = (last - first) if last is not None else 0
    count = sum(t[3] for t in topics)
    entries = [{'topic_metadata': {
        'name': name, 'type': type_name, 'serialization_format': 'cdr',
        'offered_qos_profiles': profiles, 'type_description_hash': ''},
        'message_count': n} for name, type_name, profiles, n in topics]
    info = {
        'version': METADATA_VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': first},
        'message_count': count,
        'topics_with_message_count': entries,
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [file_name],
        'files': [{'path': file_name,
                   'starting_time': {'nanoseconds_since_epoch': first},
                   'duration': {'nanoseconds': duration}, 'message_count': count}],
        'custom_data': {},
        'ros_distro': 'jazzy',
    }
    return _yaml({'rosbag2_bagfile_information': info}).lstrip('\n') + '\n'


def write_atomically(path, text):
    """Write ``text`` to ``path`` through a temporary file, synced, then renamed."""
    temporary = path + '.part'
    with open(temporary, 'w') as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(temporary, path)


def _mcap_files(path):
    if not os.path.isdir(path):
        raise BagError(f'{path} is not a bag directory')
    names = sorted(n for n in os.listdir(path) if n.endswith('.mcap'))
    if not names:
        raise BagError(f'{path} holds no .mcap file: not a bag in MCAP')
    return [os.path.join(path, n) for n in names]


def _is_whole(file_name):
    """Return True when an MCAP file ends in its footer and closing magic."""
    with open(file_name, 'rb') as f:
        f.seek(0, os.SEEK_END)
        if f.tell() < 2 * len(MAGIC):
            return False
        f.seek(-len(MAGIC), os.SEEK_END)
        return f.read() == MAGIC


def needs_recovery(path):
    """Return True when the bag directory ``path`` has an MCAP file cut off before its end."""
    if not os.path.isdir(path):
        return False
    return any(not _is_whole(os.path.join(path, n)) for n in os.listdir(path)
               if n.endswith('.mcap'))


def _read_whole_records(file_name):
    """Return the schemas, channels and messages up to the last whole record or chunk."""
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader
    schemas, channels, messages = {}, {}, []
    with open(file_name, 'rb') as f:
        try:
            for record in StreamReader(f, validate_crcs=True).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    messages.append(record)
        except Exception:  # noqa: B902 - a cut-off tail fails in many ways; it ends here
            pass
    return schemas, channels, messages


def recover(path):
    """
    Recover the bag directory ``path``: every message up to its last whole chunk.

    Its MCAP file, cut off before its end, is written anew (through a temporary file,
    renamed over it) with its summary and footer, and metadata.yaml is written from what
    it holds. A whole bag is left as it is.

    :returns: the number of messages the recovered bag holds, or None for a whole bag
    :raises BagError: for a path that is not a bag, or one that cannot be rewritten
    """
    import yaml
    files = _mcap_files(path)
    if all(_is_whole(n) for n in files):
        return None
    if len(files) > 1:
        raise BagError(f'{path} holds {len(files)} .mcap files; recover rewrites a bag of '
                       'one, as the recorder writes (ros2 bag reindex for the others)')
    file_name = files[0]
    schemas, channels, messages = _read_whole_records(file_name)
    channels = {i: c for i, c in channels.items() if c.schema_id in schemas}
    messages = [m for m in messages if m.channel_id in channels]
    temporary = file_name + '.recovering'
    try:
        with open(temporary, 'wb') as stream:
            writer = Writer(stream, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
            writer.start(profile='ros2', library='dpend_ros')
            schema_ids = {i: writer.register_schema(r.name, r.encoding, r.data)
                          for i, r in schemas.items()}
            channel_ids = {i: writer.register_channel(
                r.topic, r.message_encoding, schema_ids[r.schema_id], r.metadata)
                for i, r in channels.items()}
            for m in messages:
                writer.add_message(channel_ids[m.channel_id], m.log_time, m.data,
                                   m.publish_time, m.sequence)
            writer.finish()
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, file_name)
    except OSError as error:
        raise BagError(f'cannot recover {path}: {error.strerror}') from None
    topics = {}
    for m in messages:
        channel = channels[m.channel_id]
        if channel.topic not in topics:
            try:
                profiles = yaml.safe_load(channel.metadata.get('offered_qos_profiles', ''))
            except yaml.YAMLError:
                profiles = None
            topics[channel.topic] = [schemas[channel.schema_id].name, profiles or [], 0]
        topics[channel.topic][2] += 1
    times = [m.log_time for m in messages]
    entries = [(name, type_name, profiles, count)
               for name, (type_name, profiles, count) in topics.items()]
    try:
        write_atomically(os.path.join(path, 'metadata.yaml'), metadata_text(
            os.path.basename(file_name), entries, min(times, default=None),
            max(times, default=None)))
    except OSError as error:
        raise BagError(f'cannot recover {path}: {error.strerror}') from None
    return len(messages)


def main_recover(args=None):
    """Recover bags cut off before their end (``ros2 run dpend_ros recover BAG...``)."""
    parser = argparse.ArgumentParser(
        prog='recover', description='Give bags cut off before their end (SIGKILL, a full '
        'disk, a power cut) their summary, footer and metadata.yaml, keeping every message '
        'up to the last whole chunk, so that every reader opens them.')
    parser.add_argument('bags', nargs='+', metavar='BAG', help='a bag directory')
    options = parser.parse_args(sys.argv[1:] if args is None else args)
    status = 0
    for path in options.bags:
        try:
            count = recover(path)
        except BagError as error:
            print(f'recover: {error}', file=sys.stderr)
            status = 1
            continue
        if count is None:
            print(f'{path}: whole, left as it is')
        else:
            print(f'{path}: recovered, {count} messages')
    return status

# Copyright 2026 jerk_planner developers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
rosbag2-compatible MCAP bags, written and read without rclpy.

A bag is a directory with ``<name>_0.mcap`` and, once finalised, ``metadata.yaml``
(rosbag2 format 9), so ``ros2 bag info`` and rosbags read it. The MCAP file uses profile
``ros2``, schemas in ``ros2msg`` with the full concatenated definitions, ``cdr`` messages
and channel metadata with ``offered_qos_profiles``. Messages are encoded with the rosbags
Jazzy type store; raw CDR from a subscription is written as received.

The writer closes a chunk and flushes the file at least every ``flush_period`` seconds of
log time, so a writer killed with SIGKILL loses at most that much data: everything up to
the last flushed chunk is read back by :func:`read_messages` (with ``truncated`` set).
"""

from dataclasses import dataclass
from pathlib import Path
import struct
import sys

from mcap.exceptions import McapError
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer
from mcap_ros2.decoder import DecoderFactory
from rosbags.typesys import get_typestore, Stores
import yaml

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)

RELIABLE_VOLATILE = {'history': 'keep_last', 'depth': 10, 'reliability': 'reliable',
                     'durability': 'volatile'}
RELIABLE_LATCHED = {'history': 'keep_last', 'depth': 1, 'reliability': 'reliable',
                    'durability': 'transient_local'}
_ZERO = {'sec': 0, 'nsec': 0}
_INFINITE = {'sec': 2147483647, 'nsec': 4294967295}


def offered_qos(profile: dict) -> list:
    """One offered QoS profile as rosbag2 (format 9) writes it."""
    return [{**profile, 'deadline': _INFINITE, 'lifespan': _INFINITE, 'liveliness': 'automatic',
             'liveliness_lease_duration': _INFINITE, 'avoid_ros_namespace_conventions': False}]


class BagError(Exception):
    """A bag cannot be read or written; the message names the file and the reason."""


def remove_bag(directory) -> bool:
    """
    Remove the bag directory ``directory`` of an earlier run; return whether it existed.

    Only a folder that holds nothing but MCAP files and a ``metadata.yaml`` is removed, so a
    path that names anything else raises BagError instead of losing it.
    """
    directory = Path(directory)
    if not directory.exists():
        return False
    entries = list(directory.iterdir()) if directory.is_dir() else [directory]
    if not directory.is_dir() or any(
            not entry.is_file() or (entry.suffix != '.mcap' and entry.name != 'metadata.yaml')
            for entry in entries):
        raise BagError(f'{directory}: exists and is not a bag of an earlier run (only MCAP '
                       'files and metadata.yaml); remove it or choose another folder')
    for entry in entries:
        entry.unlink()
    directory.rmdir()
    return True


class BagWriter:
    """Write one rosbag2 MCAP bag into ``directory`` (created; must not exist yet)."""

    def __init__(self, directory, flush_period=0.25, chunk_size=256 * 1024):
        self.directory = Path(directory)
        try:
            self.directory.mkdir(parents=True, exist_ok=False)
        except OSError as error:
            raise BagError(f'{self.directory}: cannot create the bag directory '
                           f'({error.strerror})') from None
        self.path = self.directory / f'{self.directory.name}_0.mcap'
        self._file = self.path.open('wb')
        self._writer = Writer(self._file, chunk_size=chunk_size,
                              compression=CompressionType.ZSTD)
        self._writer.start(profile='ros2', library='jerk_planner')
        self._schemas = {}
        self._topics = {}
        self._flush_period_ns = int(flush_period * 1e9)
        self._last_flush_ns = None
        self._first_ns = None
        self._last_ns = None
        self._closed = False

    def add_topic(self, topic: str, typename: str, qos: dict = RELIABLE_VOLATILE,
                  profiles: list | None = None):
        """
        Register a topic of a ROS 2 type such as ``sensor_msgs/msg/JointState``.

        ``profiles`` (rosbag2 offered QoS profiles, as another bag recorded them) replace
        the ones made from ``qos``.
        """
        if typename not in self._schemas:
            definition, _ = TYPESTORE.generate_msgdef(typename, ros_version=2)
            self._schemas[typename] = self._writer.register_schema(
                typename, 'ros2msg', definition.encode())
        profiles = profiles if profiles is not None else offered_qos(qos)
        channel = self._writer.register_channel(
            topic, 'cdr', self._schemas[typename],
            {'offered_qos_profiles': yaml.safe_dump(profiles, sort_keys=False)})
        self._topics[topic] = _Topic(channel, typename, profiles,
                                     TYPESTORE.hash_rihs01(typename))

    def write(self, topic: str, message, log_time_ns: int):
        """Write a rosbags message object (see :data:`TYPESTORE`)."""
        self.write_raw(topic, TYPESTORE.serialize_cdr(message, self._topics[topic].typename),
                       log_time_ns)

    def write_raw(self, topic: str, data: bytes, log_time_ns: int):
        """
        Write serialized CDR as received from a subscription.

        A due flush happens before the message, so all messages of one log time (one servo
        step) land in the same chunk and a kill never splits them.
        """
        entry = self._topics[topic]
        if self._first_ns is None:
            self._first_ns = self._last_flush_ns = log_time_ns
        elif log_time_ns - self._last_flush_ns >= self._flush_period_ns:
            self.flush(log_time_ns)
        self._writer.add_message(entry.channel, log_time_ns, bytes(data), log_time_ns,
                                 entry.count)
        entry.count += 1
        self._last_ns = max(self._last_ns or log_time_ns, log_time_ns)

    def flush(self, log_time_ns=None):
        """Close the open chunk and flush the file (what SIGKILL cannot take back)."""
        self._writer.flush()
        if log_time_ns is not None:
            self._last_flush_ns = log_time_ns

    def close(self):
        """Finalise the MCAP file and write ``metadata.yaml``; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        self._writer.finish()
        self._file.close()
        start = self._first_ns or 0
        duration = (self._last_ns or start) - start
        count = sum(t.count for t in self._topics.values())
        info = {
            'version': 9,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': count,
            'topics_with_message_count': [
                {'topic_metadata': {'name': name, 'type': t.typename,
                                    'serialization_format': 'cdr',
                                    'offered_qos_profiles': t.profiles,
                                    'type_description_hash': t.type_hash},
                 'message_count': t.count} for name, t in self._topics.items()],
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [self.path.name],
            'files': [{'path': self.path.name,
                       'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration}, 'message_count': count}],
            'custom_data': {},
            'ros_distro': 'jazzy',
        }
        (self.directory / 'metadata.yaml').write_text(
            yaml.safe_dump({'rosbag2_bagfile_information': info}, sort_keys=False))


@dataclass
class _Topic:
    channel: int
    typename: str
    profiles: list
    type_hash: str
    count: int = 0


@dataclass(frozen=True)
class BagContents:
    """Decoded messages by topic, lists of (log_time_ns, message); ``truncated`` if cut short."""

    path: Path
    topics: dict
    types: dict
    truncated: bool


def mcap_file(path) -> Path:
    """Return the MCAP file of a bag directory, or the file itself."""
    path = Path(path)
    if path.is_dir():
        files = sorted(path.glob('*.mcap'))
        if not files:
            raise BagError(f'{path}: no .mcap file in the bag directory')
        return files[0]
    if not path.is_file():
        raise BagError(f'{path}: no such bag')
    return path


#: Files larger than this report their reading progress on stderr.
PROGRESS_BYTES = 16 * 1024 * 1024


def _records(file, on_schema, on_channel, on_message) -> bool:
    """
    Stream a MCAP file's records front to back; return whether it ended early.

    A file without a footer (its writer was killed) is read up to its last complete
    chunk. Large files report their progress on stderr every 10 %.
    """
    size = file.stat().st_size
    reported = 0
    channels = 0
    messages = 0
    with file.open('rb') as stream:
        try:
            for record in StreamReader(stream, skip_magic=False).records:
                if isinstance(record, Schema):
                    on_schema(record)
                elif isinstance(record, Channel):
                    channels += 1
                    on_channel(record)
                elif isinstance(record, Message):
                    if size > PROGRESS_BYTES and stream.tell() * 10 // size > reported:
                        reported = stream.tell() * 10 // size
                        print(f'{file.name}: {reported * 10} %', file=sys.stderr)
                    messages += 1
                    on_message(record)
        except (McapError, EOFError, ValueError, struct.error) as error:
            if not messages and not channels:
                raise BagError(f'{file}: not a readable MCAP file ({error})') from None
            return True
    return False


def read_messages(path, topics=None) -> BagContents:
    """Decode a bag's messages with mcap_ros2, record by record (see :func:`_records`)."""
    file = mcap_file(path)
    factory = DecoderFactory()
    schemas, channels, decoders = {}, {}, {}
    found, types = {}, {}

    def on_message(record):
        channel = channels[record.channel_id]
        if topics is not None and channel.topic not in topics:
            return
        if channel.id not in decoders:
            schema = schemas[channel.schema_id]
            decoders[channel.id] = factory.decoder_for('cdr', schema)
            types[channel.topic] = schema.name
        found.setdefault(channel.topic, []).append(
            (record.log_time, decoders[channel.id](record.data)))

    truncated = _records(file, lambda r: schemas.__setitem__(r.id, r),
                         lambda r: channels.__setitem__(r.id, r), on_message)
    return BagContents(file, found, types, truncated)


def recover_bag(path, out_dir) -> Path:
    """
    Copy what is readable of a bag whose writer was killed into a finalised bag.

    Like ``ros2 bag reindex``, but also rewrites the MCAP file, so that readers that need
    ``metadata.yaml`` and the MCAP summary (rosbags, ``ros2 bag info``) read it. Messages
    are copied as recorded (raw CDR, same topics, types and offered QoS). Returns the new
    bag's directory; where nothing is readable, BagError, and no new bag is left.
    """
    file = mcap_file(path)
    writer = BagWriter(out_dir)
    schemas, topics = {}, {}

    def on_channel(record):
        profiles = yaml.safe_load(record.metadata.get('offered_qos_profiles', '')) or None
        writer.add_topic(record.topic, schemas[record.schema_id].name, profiles=profiles)
        topics[record.id] = record.topic

    try:
        _records(file, lambda r: schemas.__setitem__(r.id, r), on_channel,
                 lambda r: writer.write_raw(topics[r.channel_id], r.data, r.log_time))
    except BaseException:
        writer.close()
        remove_bag(writer.directory)
        raise
    writer.close()
    return writer.directory

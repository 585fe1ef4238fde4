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
CDR encoding and decoding of ``trajectory_msgs/JointTrajectory`` straight from numpy arrays.

A 10 s plan at 1 ms has 10,001 points; building them as rclpy message objects and
serializing takes about 40 times as long as this (docs/benchmark.md). Reading one back
through rclpy (or rosbags) objects takes 3 ms for 300 points and 29 ms for 4,001, which
kept the mock servo's executor from its 1 kHz steps under a stream of plans; decoding
here reads the arrays in place. The layout is plain little-endian CDR (XCDR1, as
rmw_fastrtps and rosbag2 use): 4-byte encapsulation header, then each field aligned to
its own size relative to the start of the data. The tests check it byte for byte against
rosbags' serializer and read it back with rclpy and mcap_ros2.
"""

from dataclasses import dataclass
import struct

import numpy as np

_ENCAPSULATION = b'\x00\x01\x00\x00'


def _align(offset, size):
    return offset + (-offset) % size


def _string(buffer, offset, text):
    data = text.encode() + b'\x00'
    offset = _align(offset, 4)
    buffer += b'\x00' * (offset - len(buffer))
    buffer += np.uint32(len(data)).tobytes() + data
    return len(buffer)


def _point_layout(start, joints):
    """Field offsets of one point starting at ``start``, and where the next one starts."""
    offsets = []
    offset = start
    for _ in range(3):
        offset = _align(offset, 4)
        length = offset
        offset = _align(offset + 4, 8)
        offsets.append((length, offset))
        offset += 8 * joints
    effort = _align(offset, 4)
    duration = _align(effort + 4, 4)
    return offsets, effort, duration, duration + 8


def _point_starts(first, count, joints):
    """
    Return where each of ``count`` points starts, where the last ends (bytes), and layouts.

    The layouts are the :func:`_point_layout` of every start parity (offset modulo 8) the
    points use. A point's length depends only on its start parity (its doubles'
    alignment), so the lengths repeat with it: the cycle of at most 8 parities is found
    once and tiled over the points.
    """
    lengths, seen, layouts = [], {}, {}
    parity = first % 8
    while parity not in seen:
        seen[parity] = len(lengths)
        layouts[parity] = _point_layout(parity, joints)
        lengths.append(layouts[parity][3] - parity)
        parity = (parity + lengths[-1]) % 8
    prefix, cycle = lengths[:seen[parity]], lengths[seen[parity]:]
    repeats = -(-max(count - len(prefix), 0) // len(cycle))
    lengths = np.array(prefix + cycle * repeats, dtype=np.int64)[:count]
    ends = first + np.cumsum(lengths)
    starts = np.concatenate([[first], ends[:-1]]) if count else ends
    return starts, int(ends[-1]) if count else first, layouts


def encode_joint_trajectory(names, frame_id, stamp_ns, offsets_ns, positions, velocities,
                            accelerations) -> bytes:
    """
    Serialize a JointTrajectory with one point per row (effort empty).

    Parameters
    ----------
    names : sequence of str
        Joint names.
    frame_id : str
        Header frame.
    stamp_ns : int
        Header stamp, ns since the epoch.
    offsets_ns : ndarray of int, shape (k,)
        time_from_start of each point, ns.
    positions, velocities, accelerations : ndarray, shape (k, N)
        Point fields.

    """
    count, joints = np.shape(positions)
    head = bytearray()
    head += np.array([stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000],
                     dtype='<u4').tobytes()
    end = _string(head, len(head), frame_id)
    end = _align(end, 4)
    head += b'\x00' * (end - len(head))
    head += np.uint32(len(names)).tobytes()
    for name in names:
        _string(head, len(head), name)
    end = _align(len(head), 4)
    head += b'\x00' * (end - len(head))
    head += np.uint32(count).tobytes()
    starts, offset, layouts = _point_starts(len(head), count, joints)
    total = _align(offset, 8)
    body = np.zeros(total, dtype=np.uint8)
    body[:len(head)] = np.frombuffer(bytes(head), dtype=np.uint8)
    words = body.view('<u4')
    doubles = body.view('<f8')
    seconds, nanoseconds = np.divmod(np.asarray(offsets_ns, dtype=np.int64), 1_000_000_000)
    columns = np.arange(joints)
    for parity, (fields, effort, duration, _) in layouts.items():
        rows = np.flatnonzero(starts % 8 == parity)
        base = starts[rows] - parity
        for (length, first), values in zip(fields, (positions, velocities, accelerations)):
            words[(base + length) // 4] = joints
            doubles[((base + first) // 8)[:, None] + columns] = np.asarray(values)[rows]
        words[(base + effort) // 4] = 0
        words[(base + duration) // 4] = seconds[rows].astype('<i4').view('<u4')
        words[(base + duration) // 4 + 1] = nanoseconds[rows]
    return _ENCAPSULATION + body[:offset].tobytes()


@dataclass(frozen=True)
class DecodedTrajectory:
    """The fields of a JointTrajectory that a servo executes: arrays of shape (k, N)."""

    names: tuple
    frame_id: str
    stamp_ns: int
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray


def _read_string(data, offset):
    offset = _align(offset, 4)
    (length,) = struct.unpack_from('<I', data, offset)
    if length == 0 or offset + 4 + length > len(data):
        raise ValueError('string beyond the data')
    return bytes(data[offset + 4:offset + 3 + length]).decode(), offset + 4 + length


def decode_joint_trajectory(data: bytes):
    """
    Read a serialized JointTrajectory as arrays, without building message objects.

    Only the common layout: little-endian, every point with as many positions,
    velocities and accelerations as joint names and no effort. Returns a
    :class:`DecodedTrajectory`, or None for any other message (deserialize it in full).
    """
    if data[:4] != _ENCAPSULATION or len(data) < 16:
        return None
    body = memoryview(data)[4:]
    try:
        seconds, nanoseconds = struct.unpack_from('<iI', body, 0)
        frame_id, offset = _read_string(body, 8)
        offset = _align(offset, 4)
        (name_count,) = struct.unpack_from('<I', body, offset)
        names, offset = [], offset + 4
        for _ in range(name_count):
            name, offset = _read_string(body, offset)
            names.append(name)
        offset = _align(offset, 4)
        (count,) = struct.unpack_from('<I', body, offset)
    except (struct.error, ValueError, UnicodeDecodeError):
        return None
    joints, offset = len(names), offset + 4
    if count == 0 or joints == 0:
        return None
    # Points start 4-aligned and a point's layout depends only on its start modulo 8 (0 or
    # 4), so the parities of the starts repeat after at most two points.
    layouts = {parity: _point_layout(parity, joints) for parity in (0, 4)}
    steps = {parity: layout[3] - parity for parity, layout in layouts.items()}
    parities = [offset % 8]
    while (following := (parities[-1] + steps[parities[-1]]) % 8) not in parities:
        parities.append(following)
    repeat = parities.index(following)
    sequence = np.concatenate([parities[:repeat],
                               np.resize(parities[repeat:], max(count - repeat, 0))])[:count]
    sizes = np.where(sequence == 0, steps[0], steps[4]).astype(np.int64)
    starts = offset + np.concatenate([[0], np.cumsum(sizes[:-1])])
    if starts[-1] + sizes[-1] > len(body):
        return None
    # The last point's fields end 12 bytes before the data (effort count, time_from_start).
    usable = len(body) // 8 * 8
    words = np.frombuffer(body[:usable], dtype='<u4')
    doubles = np.frombuffer(body[:usable], dtype='<f8')
    fields = np.empty((3, count, joints))
    columns = np.arange(joints)
    for parity, (sequences, effort, _, _) in layouts.items():
        rows = np.flatnonzero(starts % 8 == parity)
        base = starts[rows] - parity
        if np.any(words[(base + effort) // 4] != 0):
            return None
        for field, (length, start) in zip(fields, sequences):
            if np.any(words[(base + length) // 4] != joints):
                return None
            field[rows] = doubles[((base + start) // 8)[:, None] + columns]
    return DecodedTrajectory(tuple(names), frame_id,
                             int(seconds) * 1_000_000_000 + int(nanoseconds), *fields)

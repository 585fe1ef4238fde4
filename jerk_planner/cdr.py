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
CDR encoding of ``trajectory_msgs/JointTrajectory`` straight from numpy arrays.

A 10 s plan at 1 ms has 10,001 points; building them as rclpy message objects and
serializing takes about 170 ms, this about 1 ms. The layout is plain little-endian CDR
(XCDR1, as rmw_fastrtps and rosbag2 use): 4-byte encapsulation header, then each field
aligned to its own size relative to the start of the data. The tests check it byte for
byte against rosbags' serializer and read it back with rclpy and mcap_ros2.
"""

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
    starts = np.empty(count, dtype=np.int64)
    layouts = {}
    offset = len(head)
    for index in range(count):
        starts[index] = offset
        parity = offset % 8
        if parity not in layouts:
            layouts[parity] = _point_layout(parity, joints)
        offset += layouts[parity][3] - parity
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

"""
trajectory_msgs/JointTrajectory as serialized bytes, without rclpy.

`Publisher.publish(bytes)` sends bytes as they are (rclpy's publish_raw), so a message encoded
here costs the publishing process no per-point Python objects and no conversion: the planner
process (which must not import rclpy) encodes ~/planned_trajectory with numpy, the stream
process overwrites the values of one template per tick (SetpointEncoder).

The encoding is the one rclpy.serialization.serialize_message produces for the rmw in use
(CDR, little-endian, XCDR1 alignment: a 4-byte encapsulation header, then every primitive
aligned to its size counted from the end of that header; a string is its uint32 length with
the terminating NUL, the bytes and the NUL; a sequence its uint32 length then its elements,
with no alignment for an empty float64 sequence). The tests check every encoding by
deserializing it with rclpy.
"""
from __future__ import annotations

import struct
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

_ENCAPSULATION = b'\x00\x01\x00\x00'  # CDR_LE
_ORIGIN = len(_ENCAPSULATION)  # alignment counts from here
_NS = 1_000_000_000
_STAMP = struct.Struct('<iI')


def _split_ns(nanoseconds: int) -> Tuple[int, int]:
    """Integer nanoseconds -> (sec, nanosec) of a builtin_interfaces Time or Duration."""
    return divmod(int(nanoseconds), _NS)


class _Writer:
    """Appends CDR primitives to a buffer, aligned from the end of the encapsulation header."""

    def __init__(self) -> None:
        self.buffer = bytearray(_ENCAPSULATION)

    def uint32(self, value: int) -> None:
        self.buffer += bytes(-(len(self.buffer) - _ORIGIN) % 4)
        self.buffer += _UINT32.pack(value)

    def string(self, text: str) -> None:
        data = text.encode('utf-8') + b'\x00'
        self.uint32(len(data))
        self.buffer += data

    def header(self, stamp_ns: int, frame_id: str) -> None:
        """std_msgs/Header: stamp (int32 sec, uint32 nanosec), frame_id."""
        self.buffer += bytes(-(len(self.buffer) - _ORIGIN) % 4)
        self.buffer += _STAMP.pack(*_split_ns(stamp_ns))
        self.string(frame_id)


_UINT32 = struct.Struct('<I')


def _point_layout(start: int, joints: int, fields_with_values: Sequence[str]
                  ) -> Tuple[Dict[str, int], int]:
    """
    Field offsets (relative to the point) and size of a JointTrajectoryPoint at `start`.

    `start` is the point's offset from the end of the encapsulation header; the fields named in
    `fields_with_values` have `joints` values, the others (effort at least) none.
    """
    offset = start
    fields: Dict[str, int] = {}

    def put(name: str, size: int, count: int = 1) -> None:
        nonlocal offset
        if count:
            offset += -offset % size
            fields[name] = offset - start
            offset += size * count

    for name in ('positions', 'velocities', 'accelerations', 'effort'):
        put(f'{name}_length', 4)
        put(name, 8, joints if name in fields_with_values else 0)
    put('sec', 4)
    put('nanosec', 4)
    return fields, offset - start


def _point_dtype(fields: Dict[str, int], size: int, joints: int) -> np.dtype:
    names = list(fields)
    formats = []
    for name in names:
        if name in ('positions', 'velocities', 'accelerations'):
            formats.append(('<f8', (joints,)))
        elif name == 'sec':
            formats.append('<i4')
        else:
            formats.append('<u4')
    return np.dtype({'names': names, 'formats': formats,
                     'offsets': [fields[name] for name in names], 'itemsize': size})


def encode_joint_trajectory(stamp_ns: int, joint_names: Sequence[str],
                            times_from_start_ns: np.ndarray, positions: np.ndarray,
                            velocities: np.ndarray, accelerations: Optional[np.ndarray],
                            frame_id: str = '') -> bytes:
    """
    Return the serialized JointTrajectory of these points (effort empty).

    `times_from_start_ns` (n,) are integer nanoseconds; `positions`, `velocities` and
    `accelerations` have shape (n, len(joint_names)); `accelerations` None leaves every
    point's accelerations empty (a controller then interpolates cubically). The header is
    stamped `stamp_ns`.
    """
    joints = len(joint_names)
    times = np.asarray(times_from_start_ns, dtype=np.int64)
    given = {name: np.asarray(values, dtype=float).reshape(len(times), joints)
             for name, values in (('positions', positions), ('velocities', velocities),
                                  ('accelerations', accelerations)) if values is not None}
    writer = _Writer()
    writer.header(stamp_ns, frame_id)
    writer.uint32(joints)
    for name in joint_names:
        writer.string(name)
    writer.uint32(len(times))
    if not len(times):
        return bytes(writer.buffer)
    # Every point has the same fields; their padding depends on where the point starts (mod 8).
    # After the first point the start (mod 8) is the same for every point: one layout for all
    # of them, filled with numpy at once.
    start = len(writer.buffer) - _ORIGIN
    chunks = []
    first = 0
    while first < len(times):
        fields, size = _point_layout(start, joints, tuple(given))
        following = _point_layout(start + size, joints, tuple(given))
        count = 1 if following[1] != size or following[0] != fields else len(times) - first
        points = np.zeros(count, dtype=_point_dtype(fields, size, joints))
        chosen = slice(first, first + count)
        for name in ('positions', 'velocities', 'accelerations', 'effort'):
            points[f'{name}_length'] = joints if name in given else 0
        for name, values in given.items():
            if joints:
                points[name] = values[chosen]
        seconds, nanoseconds = np.divmod(times[chosen], _NS)
        points['sec'] = seconds
        points['nanosec'] = nanoseconds
        chunks.append(points.tobytes())
        start += size * count
        first += count
    return bytes(writer.buffer) + b''.join(chunks)


def stamp_into(buffer: bytearray, stamp_ns: int) -> None:
    """Overwrite the header stamp (integer ns) of a serialized message that starts with one."""
    _STAMP.pack_into(buffer, _ORIGIN, *_split_ns(stamp_ns))


class SetpointEncoder:
    """
    One-point JointTrajectory (time_from_start 0): positions, velocities, accelerations.

    The message is encoded once; `encode` overwrites the stamp and the values in that
    template and returns the bytes (a few microseconds for a few joints).
    """

    def __init__(self, joint_names: Sequence[str]) -> None:
        joints = len(joint_names)
        zeros = np.zeros((1, joints))
        self._buffer = bytearray(encode_joint_trajectory(0, joint_names, np.zeros(1),
                                                         zeros, zeros, zeros))
        writer = _Writer()
        writer.header(0, '')
        writer.uint32(joints)
        for name in joint_names:
            writer.string(name)
        writer.uint32(1)
        start = len(writer.buffer)
        state = ('positions', 'velocities', 'accelerations')
        fields, _ = _point_layout(start - _ORIGIN, joints, state)
        self._values = struct.Struct(f'<{joints}d')
        self._at: List[int] = [start + fields[name] for name in state]

    def encode(self, stamp_ns: int, positions: Sequence[float], velocities: Sequence[float],
               accelerations: Sequence[float]) -> bytes:
        """Return the message stamped `stamp_ns` (integer ns) with these values."""
        buffer = self._buffer
        stamp_into(buffer, stamp_ns)
        values, (p, v, a) = self._values, self._at
        values.pack_into(buffer, p, *positions)
        values.pack_into(buffer, v, *velocities)
        values.pack_into(buffer, a, *accelerations)
        return bytes(buffer)

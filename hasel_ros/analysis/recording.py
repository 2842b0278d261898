# Copyright 2026 The hasel_ros authors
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
Recorded samples (time s, applied voltage V, stroke m, current A) from a CSV file or a bag.

- CSV: a header row naming at least the columns ``time,voltage,stroke``,
  and ``current`` (A) where the amplifier's current was monitored (others,
  such as the ``strain`` column that ``simulate`` writes, are ignored),
  UTF-8 with or without the byte-order mark that spreadsheet programs
  write; read row by row into float arrays (8 bytes a column and sample),
  never held whole as text;
- rosbag2: a bag directory (MCAP or sqlite3 storage, read with the
  ``rosbags`` library, no ROS needed) or a bare ``.mcap`` or ``.db3`` file.
  The samples are the sensor_msgs/JointState messages of one topic, by the
  interface contract: the entry named by the joint name, position = stroke,
  effort = applied voltage, header.stamp = sample time.  The current is the
  velocity of the joint's entry in the ``electrical_states`` JointStates
  beside that topic (``/ns/joint_states``: ``/ns/electrical_states``), where
  the bag has them, at the sample of the same header.stamp (NaN for a
  sample without one).

Samples keep the order of the file, as the observer would have received
them; the analysis deals with NaN, repeated and out-of-order stamps, but a
recording whose times mostly run backwards, or never advance, is refused.
A file that cannot be read whole raises RecordingError: nothing is half-read.
"""

from array import array
import csv
from dataclasses import dataclass
import math
from pathlib import Path

import numpy as np

CSV_COLUMNS = ('time', 'voltage', 'stroke')
"""Columns a CSV recording must have (s, V, m)."""

CURRENT_COLUMN = 'current'
"""The optional CSV column of the monitored current, A."""

ELECTRICAL_TOPIC = 'electrical_states'
"""The plant's JointStates of the monitored current (velocity, A), beside joint_states."""

DEFAULT_TOPIC = 'joint_states'
"""Topic of the samples in a bag, relative as in the interface contract."""

JOINT_STATE = 'sensor_msgs/msg/JointState'

BAG_FILE_SUFFIXES = ('.mcap', '.db3')
"""Suffixes of bare rosbag2 storage files."""

MCAP_MAGIC = b'\x89MCAP0\r\n'
"""The 8 bytes a closed MCAP file ends with, after its summary and footer."""


class RecordingError(ValueError):
    """A recording is missing, unreadable, truncated or lacks the samples asked for."""


@dataclass(frozen=True)
class Recording:
    """Samples in the order recorded; numpy arrays of equal length."""

    time: np.ndarray
    """Sample times, s."""

    voltage: np.ndarray
    """Applied voltage, V."""

    stroke: np.ndarray
    """Stroke (contraction), m."""

    source: str
    """Where the samples came from (file, and topic and joint for a bag)."""

    current: np.ndarray = None
    """The amplifier's monitored current at each sample, A (NaN where missing; None: none)."""

    def __len__(self):
        """Return the number of samples."""
        return self.time.size


def read_recording(path, topic=DEFAULT_TOPIC, joint_name=None):
    """Read a bag (directory, .mcap or .db3) or else a CSV file; see read_bag and read_csv."""
    path = Path(path)
    if path.is_dir() or path.suffix in BAG_FILE_SUFFIXES:
        return read_bag(path, topic, joint_name)
    return read_csv(path)


def read_csv(path):
    """Read a CSV file with a header row holding the columns time, voltage, stroke (current)."""
    path = Path(path)
    try:
        with path.open(newline='', encoding='utf-8-sig') as stream:
            reader = csv.reader(stream)
            header = next(reader, None)
            if header is None:
                raise RecordingError(f'{path} is empty; expected a header row with '
                                     f'{",".join(CSV_COLUMNS)}')
            header = [name.strip() for name in header]
            missing = [name for name in CSV_COLUMNS if name not in header]
            if missing:
                raise RecordingError(
                    f'{path} has no column(s) {", ".join(missing)}; the header must name '
                    f'{",".join(CSV_COLUMNS)} (got {",".join(header)})')
            names = CSV_COLUMNS + ((CURRENT_COLUMN,) if CURRENT_COLUMN in header else ())
            columns = [header.index(name) for name in names]
            values = [array('d') for _ in names]
            for row in reader:
                if row:
                    _append_row(values, row, columns, len(header), path, reader.line_num)
    except OSError as error:
        raise RecordingError(f'cannot read {path}: {error.strerror}')
    except (csv.Error, UnicodeDecodeError) as error:
        raise RecordingError(f'{path} is not a CSV file: {error}')
    if not values[0]:
        raise RecordingError(f'{path} has a header but no samples')
    time, voltage, stroke, *current = (np.frombuffer(column, dtype=float) for column in values)
    _check_time_order(time, str(path))
    return Recording(time=time, voltage=voltage, stroke=stroke, source=str(path),
                     current=current[0] if current else None)


def _append_row(values, row, columns, width, path, line):
    """Append one CSV row's time, voltage, stroke (and current) to the arrays ``values``."""
    if len(row) != width:
        raise RecordingError(f'{path}, line {line}: {len(row)} fields, the header has '
                             f'{width} (truncated file?)')
    try:
        numbers = [float(row[k]) for k in columns]
    except ValueError:
        raise RecordingError(f'{path}, line {line}: not a number in '
                             f'{",".join(row[k] for k in columns)!r}')
    for column, number in zip(values, numbers):
        column.append(number)


def _check_time_order(time, source):
    """Raise RecordingError if no more sample times advance than go back (NaN aside)."""
    intervals = np.diff(time)
    intervals = intervals[np.isfinite(intervals)]
    if not intervals.size:
        return
    forward = int(np.count_nonzero(intervals > 0.0))
    backward = int(np.count_nonzero(intervals < 0.0))
    if backward >= forward:
        raise RecordingError(
            f'{source}: the times are not increasing: of {intervals.size} intervals between '
            f'samples {forward} advance, {backward} go back and the rest repeat a time; the '
            'samples must be in time order (reversed or unsorted file?)')


def stamp_seconds(stamp):
    """Return a builtin_interfaces/Time (``sec``, ``nanosec``) as float seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def joint_sample(message, joint_name):
    """
    Return (time s, voltage V, stroke m) of ``joint_name`` in a JointState message.

    None if the message has no such joint; NaN for a value whose array is
    too short.  Works for rclpy and rosbags messages alike; the offline
    reader takes samples this way, and the observer with joint_arrays, so all
    read the interface contract the same way.
    """
    names = list(message.name)
    if joint_name not in names:
        return None
    time, stroke, _, voltage = joint_entry(message, names.index(joint_name))
    return time, voltage, stroke


def joint_arrays(message, missing=math.nan):
    """
    Return (stamp s, positions, velocities, efforts) of a JointState message, read once.

    Each is a list of floats with one value per name; ``missing`` stands for
    the values that an array too short lacks.  A node that takes every joint
    of a message reads it this way, not entry by entry (joint_entry).
    """
    count = len(message.name)
    return (stamp_seconds(message.header.stamp),
            *(_column(values, count, missing)
              for values in (message.position, message.velocity, message.effort)))


def _column(values, count, missing):
    """Return the first ``count`` of ``values`` as floats, ``missing`` for those it lacks."""
    column = list(map(float, values[:count]))
    return column + [missing] * (count - len(column))


def joint_entry(message, index, missing=math.nan):
    """
    Return (stamp s, position, velocity, effort) of entry ``index`` of a JointState message.

    ``missing`` stands for a value whose array is too short for ``index``.
    """
    position, velocity, effort = message.position, message.velocity, message.effort
    return (stamp_seconds(message.header.stamp),
            float(position[index]) if index < len(position) else missing,
            float(velocity[index]) if index < len(velocity) else missing,
            float(effort[index]) if index < len(effort) else missing)


class JointIndex:
    """Where each of some joints stands in JointState messages, found again when names change."""

    def __init__(self, joint_names):
        """Look for ``joint_names``, in this order."""
        self._joint_names = tuple(joint_names)
        self._names = None
        self._indices = []

    def indices(self, message):
        """Return each joint's index in ``message.name``, None for a joint it does not have."""
        names = tuple(message.name)
        if names != self._names:
            self._names = names
            self._indices = [names.index(name) if name in names else None
                             for name in self._joint_names]
        return self._indices


def _bag_library():
    try:
        from rosbags.rosbag2 import Reader
        from rosbags.typesys import get_typestore, Stores
    except ImportError:
        raise RecordingError('reading bags needs the rosbags library (pip install rosbags)')
    return Reader, get_typestore(Stores.ROS2_JAZZY)


def _choose_topic(topics, topic, path):
    """Return the bag topic that ``topic`` (absolute or relative) names in {name: type}."""
    wanted = topic if topic.startswith('/') else '/' + topic
    if wanted in topics:
        return wanted
    if topic in topics:
        return topic
    candidates = sorted(name for name in topics if name.endswith(wanted))
    if len(candidates) == 1:
        return candidates[0]
    if candidates:
        raise RecordingError(f'{path}: topic {topic!r} is ambiguous: '
                             f'{", ".join(candidates)}; give the full name')
    raise RecordingError(f'{path} has no topic {topic!r}; it has: {_listing(topics)}')


def _topic_types(connections):
    """Return {topic: its message type} of a bag's connections (types joined if several)."""
    types = {}
    for connection in connections:
        types.setdefault(connection.topic, set()).add(connection.msgtype)
    return {topic: ', '.join(sorted(names)) for topic, names in types.items()}


def _listing(topics):
    """Return 'name (type), ...' of ``topics`` ({name: type}), JointState topics first."""
    order = sorted(topics, key=lambda name: (topics[name] != JOINT_STATE, name))
    return ', '.join(f'{name} ({topics[name]})' for name in order) or 'no topics'


def read_bag(path, topic=DEFAULT_TOPIC, joint_name=None):
    """
    Read the JointState samples of ``topic`` from a rosbag2 bag (directory, .mcap or .db3).

    ``topic`` may be relative (``joint_states`` matches ``/joint_states`` or a
    single namespaced ``/ns/joint_states``).  Without ``joint_name`` the
    messages must hold exactly one joint.  The current comes from the
    ELECTRICAL_TOPIC beside it, if the bag has that topic.
    """
    reader_class, typestore = _bag_library()
    path = Path(path)
    if not path.exists():
        raise RecordingError(f'{path} does not exist')
    _check_closed(path)
    if path.is_dir() and not (path / 'metadata.yaml').is_file():
        raise RecordingError(f'{path} has no metadata.yaml: not a rosbag2 bag, or its '
                             'recording was not closed (ros2 bag reindex can rebuild it)')
    try:
        with reader_class(path) as reader:
            topics = _topic_types(reader.connections)
            chosen = _choose_topic(topics, topic, path)
            if topics[chosen] != JOINT_STATE:
                raise RecordingError(f'{path}: topic {chosen} carries {topics[chosen]}, not '
                                     f'{JOINT_STATE}; it has: {_listing(topics)}')
            samples, stamps, joint_name = _joint_samples(reader, typestore, path, chosen,
                                                         joint_name)
            electrical = chosen.rpartition('/')[0] + '/' + ELECTRICAL_TOPIC
            current = (_currents(reader, typestore, path, electrical, joint_name, stamps)
                       if electrical in topics and electrical != chosen else None)
    except RecordingError:
        raise
    except Exception as error:   # rosbags, sqlite, zstd and CDR errors alike
        raise RecordingError(f'cannot read bag {path} ({type(error).__name__}: {error}); '
                             'it may be truncated or corrupt') from error
    source = f'{path} {chosen} joint {joint_name}'
    time, voltage, stroke = np.array(samples, dtype=float).T
    for name, values in (('effort (voltage)', voltage), ('position (stroke)', stroke)):
        if np.all(np.isnan(values)):
            raise RecordingError(f'{source}: no message has a {name} for the joint')
    if np.all(time == 0.0):
        raise RecordingError(f'{source}: header.stamp is zero in every message')
    _check_time_order(time, source)
    return Recording(time=time, voltage=voltage, stroke=stroke, source=source, current=current)


def _messages(reader, typestore, path, topic):
    """Yield the JointState messages on ``topic``; RecordingError if fewer than the index lists."""
    connections = [c for c in reader.connections if c.topic == topic]
    types = {c.msgtype for c in connections}
    if types != {JOINT_STATE}:
        raise RecordingError(f'{path}: topic {topic} carries {", ".join(sorted(types))}, '
                             f'not {JOINT_STATE}')
    expected = sum(c.msgcount for c in connections)
    read = 0
    for connection, _, raw in reader.messages(connections=connections):
        read += 1
        yield typestore.deserialize_cdr(raw, connection.msgtype)
    if expected and read != expected:
        raise RecordingError(f'{path}: read {read} of the {expected} messages on {topic} that '
                             'its index lists; the bag is truncated or corrupt')


def _joint_samples(reader, typestore, path, topic, joint_name):
    """Return the (time, voltage, stroke) samples on ``topic``, their stamps (ns) and the joint."""
    samples, stamps, read, seen = [], [], 0, {}
    for message in _messages(reader, typestore, path, topic):
        read += 1
        if joint_name is None:
            joint_name = _only_joint(message, path, topic)
        sample = joint_sample(message, joint_name)
        if sample is not None:
            samples.append(sample)
            stamps.append(_nanoseconds(message.header.stamp))
        elif not samples:
            seen.update(dict.fromkeys(message.name))
    if not read:
        raise RecordingError(f'{path}: no message on {topic}')
    if not samples:
        raise RecordingError(f'{path}: no message on {topic} has joint {joint_name!r}; its '
                             f'joints: {", ".join(seen) or "none"} (--joint NAME chooses one)')
    return samples, stamps, joint_name


def _currents(reader, typestore, path, topic, joint_name, stamps):
    """Return the joint's current (velocity, A) on ``topic`` at ``stamps`` (ns; NaN: none)."""
    by_stamp = {}
    for message in _messages(reader, typestore, path, topic):
        names = list(message.name)
        if joint_name in names:
            by_stamp[_nanoseconds(message.header.stamp)] = joint_entry(
                message, names.index(joint_name))[2]
    return np.array([by_stamp.get(stamp, math.nan) for stamp in stamps], dtype=float)


def _nanoseconds(stamp):
    """Return a builtin_interfaces/Time as integer nanoseconds: a key that matches exactly."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _check_closed(path):
    """Raise RecordingError if an MCAP file of the bag ``path`` lacks its end: a cut recording."""
    files = sorted(path.glob('*.mcap')) if path.is_dir() else [path]
    for name in files:
        if name.suffix != '.mcap' or not name.is_file():
            continue
        with name.open('rb') as stream:
            stream.seek(max(name.stat().st_size - len(MCAP_MAGIC), 0))
            closed = stream.read() == MCAP_MAGIC
        if not closed:
            raise RecordingError(
                f'{path}: {name.name} ends without the MCAP summary and footer: the bag is '
                'truncated or corrupt, a recording cut before it was closed (a killed '
                'recorder?); only whole bags are read, `mcap recover` can rebuild a file from '
                'its complete chunks')


def _only_joint(message, path, topic):
    names = list(message.name)
    if len(names) != 1:
        raise RecordingError(f'{path}: messages on {topic} hold the joints '
                             f'{", ".join(names) or "(none)"}; say which one (joint name)')
    return names[0]

"""MCAP bag reading and writing (ROS 2 CDR messages), no DDS needed.

A bag is either a single ``.mcap`` file (what this package writes; ``ros2 bag play`` reads it) or
a rosbag2 directory (``metadata.yaml`` + ``.mcap``/``.db3``), read through rosbags. Messages are
kept as serialized CDR bytes; :func:`deserialize` turns them into rclpy message objects.

Every failure raises :class:`~semantic_vtr.errors.BagError` naming the problem (missing file,
truncated or corrupt data, unknown message type, missing topic). A bag is validated completely
before any message is handed out, so that a consumer never acts on half a bag.
"""
from __future__ import annotations

import functools

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
import importlib
import importlib.util
import logging
import os
from pathlib import Path
from typing import Any

from semantic_vtr.errors import BagError

__all__ = ['BagMessage', 'TopicInfo', 'BagInfo', 'BagReader', 'BagWriter', 'msg_class',
           'deserialize', 'serialize', 'read_info']

LOG = logging.getLogger(__name__)


@dataclass(frozen=True)
class BagMessage:
    """One serialized message of a bag."""

    topic: str
    typename: str  # e.g. 'sensor_msgs/msg/Image'
    log_time_ns: int
    data: bytes


@dataclass
class TopicInfo:
    """What a bag holds on one topic."""

    name: str
    typename: str
    count: int = 0
    first_ns: int | None = None
    last_ns: int | None = None

    @property
    def duration_s(self) -> float:
        if self.first_ns is None or self.last_ns is None:
            return 0.0
        return (self.last_ns - self.first_ns) / 1e9

    @property
    def rate_hz(self) -> float:
        """Mean message rate [Hz] (0 for fewer than two messages)."""
        d = self.duration_s
        return (self.count - 1) / d if self.count > 1 and d > 0 else 0.0


@dataclass
class BagInfo:
    """Summary of a whole bag."""

    path: Path
    storage: str
    size_bytes: int
    topics: dict[str, TopicInfo] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    @property
    def start_ns(self) -> int | None:
        starts = [t.first_ns for t in self.topics.values() if t.first_ns is not None]
        return min(starts) if starts else None

    @property
    def end_ns(self) -> int | None:
        ends = [t.last_ns for t in self.topics.values() if t.last_ns is not None]
        return max(ends) if ends else None

    @property
    def duration_s(self) -> float:
        s, e = self.start_ns, self.end_ns
        return (e - s) / 1e9 if s is not None and e is not None else 0.0

    def to_dict(self) -> dict[str, Any]:
        return {
            'path': str(self.path), 'storage': self.storage, 'size_bytes': self.size_bytes,
            'message_count': self.message_count, 'duration_s': round(self.duration_s, 6),
            'start_ns': self.start_ns, 'end_ns': self.end_ns,
            'topics': [{'name': t.name, 'type': t.typename, 'count': t.count,
                        'rate_hz': round(t.rate_hz, 3), 'duration_s': round(t.duration_s, 6)}
                       for t in sorted(self.topics.values(), key=lambda t: t.name)],
            'metadata': self.metadata,
        }

    def format(self) -> str:
        """Human-readable summary, like ``ros2 bag info``."""
        lines = [f'Files:       {self.path}', f'Storage:     {self.storage}',
                 f'Size:        {self.size_bytes / 1e6:.2f} MB',
                 f'Duration:    {self.duration_s:.3f} s', f'Messages:    {self.message_count}',
                 'Topics:']
        width = max((len(t) for t in self.topics), default=0)
        for t in sorted(self.topics.values(), key=lambda t: t.name):
            lines.append(f'  {t.name:<{width}}  {t.typename:<34} {t.count:>6} msgs  '
                         f'{t.rate_hz:7.2f} Hz')
        return '\n'.join(lines)


# ------------------------------------------------------------------------------ types
def msg_class(typename: str) -> type:
    """The rclpy message class for ``pkg/msg/Name`` (raises BagError when unknown)."""
    parts = typename.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or not all(parts):
        raise BagError(f'malformed message type name {typename!r}')
    pkg, kind, name = parts
    try:
        module = importlib.import_module(f'{pkg}.{kind}')
        return getattr(module, name)  # type: ignore[no-any-return]
    except (ImportError, AttributeError) as err:
        raise BagError(f'unknown message type {typename!r}: no Python module provides it '
                       f'(is the {pkg} package installed?)') from err


def deserialize(message: BagMessage) -> Any:
    """CDR bytes -> rclpy message object."""
    from rclpy.serialization import deserialize_message
    cls = msg_class(message.typename)
    try:
        return deserialize_message(message.data, cls)
    except Exception as err:  # rclpy raises a bare RuntimeError-like _rclpy error
        raise BagError(f'cannot deserialize a {message.typename} message on {message.topic} '
                       f'at {message.log_time_ns}: {err}') from err


def serialize(msg: Any) -> bytes:
    """rclpy message object -> CDR bytes."""
    from rclpy.serialization import serialize_message
    return bytes(serialize_message(msg))


def typename_of(msg: Any) -> str:
    """``'pkg/msg/Name'`` of an rclpy message object."""
    module = type(msg).__module__.split('.')
    return f'{module[0]}/msg/{type(msg).__name__}'


@functools.lru_cache(maxsize=1)
def _typestore() -> Any:
    from rosbags.typesys import get_typestore, Stores
    return get_typestore(Stores.ROS2_JAZZY)


def _register_package(store: Any, typename: str) -> None:
    """Add the messages of ``typename``'s package from its installed ``.msg`` files (a package
    rosbags' Jazzy store lacks, vision_msgs); nothing when it is not installed."""
    from rosbags.typesys import get_types_from_msg
    pkg = typename.split('/')[0]
    try:  # the ament index, else the prefix the package's Python module is installed in
        from ament_index_python.packages import get_package_share_directory
        share = Path(get_package_share_directory(pkg)) / 'msg'
    except (ImportError, LookupError, ValueError, OSError):
        spec = importlib.util.find_spec(pkg)
        if spec is None or spec.origin is None:
            return
        share = Path(spec.origin).parents[4] / 'share' / pkg / 'msg'
    types: dict[str, Any] = {}
    for path in sorted(share.glob('*.msg')):
        types.update(get_types_from_msg(path.read_text(), f'{pkg}/msg/{path.stem}'))
    store.register(types)


def _msgdef(typename: str) -> str:
    store = _typestore()
    if typename not in store.types:
        _register_package(store, typename)
    try:
        text, _ = store.generate_msgdef(typename, ros_version=2)  # the ros2msg dialect
    except Exception as err:  # rosbags raises its own TypesysError
        raise BagError(f'unknown message type {typename!r} for the bag schema: {err}') from err
    return text


# ------------------------------------------------------------------------------ writer
class BagWriter:
    """Write a single-file MCAP bag with ROS 2 CDR messages (``ros2msg`` schemas).

    The file is written as ``<path>.part`` and renamed only on a clean :meth:`close`; on error
    the partial file is removed, so a bag at ``path`` is always complete.

    >>> # with BagWriter('run.mcap') as bag:
    >>> #     bag.write('/odom', stamp_ns, odom_msg)
    """

    def __init__(self, path: str | os.PathLike[str], compression: str = 'zstd',
                 chunk_size: int = 4 * 1024 * 1024) -> None:
        from mcap.writer import CompressionType, Writer
        self.path = Path(path)
        if self.path.suffix != '.mcap':
            raise BagError(f'{self.path}: bag files written here must end in .mcap')
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = self.path.with_name(self.path.name + '.part')
        comp = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                'none': CompressionType.NONE}.get(compression)
        if comp is None:
            raise BagError(f'unknown compression {compression!r} (zstd, lz4, none)')
        self._file = open(self._tmp, 'wb')
        self._writer = Writer(self._file, compression=comp, chunk_size=chunk_size)
        self._writer.start(profile='ros2', library='semantic_vtr')
        self._channels: dict[str, tuple[int, str]] = {}
        self._schemas: dict[str, int] = {}
        self._closed = False
        self.count = 0

    def add_topic(self, topic: str, typename: str) -> None:
        """Declare a topic (done implicitly by :meth:`write` for message objects)."""
        if topic in self._channels:
            if self._channels[topic][1] != typename:
                raise BagError(f'topic {topic} already has type {self._channels[topic][1]}')
            return
        if typename not in self._schemas:
            self._schemas[typename] = self._writer.register_schema(
                name=typename, encoding='ros2msg', data=_msgdef(typename).encode())
        cid = self._writer.register_channel(topic=topic, message_encoding='cdr',
                                            schema_id=self._schemas[typename])
        self._channels[topic] = (cid, typename)

    def write(self, topic: str, log_time_ns: int, msg: Any, typename: str | None = None) -> None:
        """Append one message (an rclpy message object, or CDR bytes with ``typename``)."""
        if isinstance(msg, (bytes, bytearray, memoryview)):
            if typename is None and topic not in self._channels:
                raise BagError(f'raw bytes for new topic {topic} need a typename')
            data = bytes(msg)
        else:
            typename = typename or typename_of(msg)
            data = serialize(msg)
        if topic not in self._channels:
            assert typename is not None
            self.add_topic(topic, typename)
        cid = self._channels[topic][0]
        self._writer.add_message(channel_id=cid, log_time=int(log_time_ns), data=data,
                                 publish_time=int(log_time_ns), sequence=self.count)
        self.count += 1

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """An MCAP metadata record (string key/values: scenario, start pose, seed...)."""
        self._writer.add_metadata(name=name, data={str(k): str(v) for k, v in data.items()})

    def close(self) -> Path:
        """Finish the file and move it into place."""
        if not self._closed:
            self._writer.finish()
            self._file.close()
            os.replace(self._tmp, self.path)
            self._closed = True
        return self.path

    def abort(self) -> None:
        """Drop the partial file."""
        if not self._closed:
            self._file.close()
            self._tmp.unlink(missing_ok=True)
            self._closed = True

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


# ------------------------------------------------------------------------------ reader
class BagReader:
    """Read an MCAP file or a rosbag2 directory; validated on open.

    Args:
        path: ``.mcap`` file or rosbag2 directory.

    Raises:
        BagError: missing, truncated or corrupt bag.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise BagError(f'{self.path}: no such bag')
        if self.path.is_dir():
            self.storage = 'rosbag2'
            self.info = self._scan_rosbag2()
        else:
            self.storage = 'mcap'
            self.info = self._scan_mcap()

    # -------------------------------------------------------------- mcap
    def _scan_mcap(self) -> BagInfo:
        from mcap.exceptions import McapError
        from mcap.records import Channel, Footer, Message, Metadata, Schema
        from mcap.stream_reader import StreamReader
        info = BagInfo(self.path, 'mcap', self.path.stat().st_size)
        schemas: dict[int, str] = {}
        channels: dict[int, tuple[str, str]] = {}
        self._ordered = True
        last = -1
        saw_footer = False
        try:
            with open(self.path, 'rb') as handle:
                for record in StreamReader(handle, validate_crcs=True).records:
                    if isinstance(record, Schema):
                        schemas[record.id] = record.name
                    elif isinstance(record, Channel):
                        if record.message_encoding != 'cdr':
                            raise BagError(f'{self.path}: topic {record.topic} uses message '
                                           f'encoding {record.message_encoding!r}, not cdr')
                        if record.schema_id not in schemas:
                            raise BagError(f'{self.path}: channel {record.topic} refers to an '
                                           f'unknown schema {record.schema_id}')
                        typename = schemas[record.schema_id]
                        channels[record.id] = (record.topic, typename)
                        info.topics.setdefault(record.topic, TopicInfo(record.topic, typename))
                    elif isinstance(record, Message):
                        if record.channel_id not in channels:
                            raise BagError(f'{self.path}: message on unknown channel '
                                           f'{record.channel_id}')
                        t = info.topics[channels[record.channel_id][0]]
                        t.count += 1
                        t.first_ns = record.log_time if t.first_ns is None else min(
                            t.first_ns, record.log_time)
                        t.last_ns = record.log_time if t.last_ns is None else max(
                            t.last_ns, record.log_time)
                        if record.log_time < last:
                            self._ordered = False
                        last = max(last, record.log_time)
                    elif isinstance(record, Metadata):
                        info.metadata[record.name] = dict(record.metadata)
                    elif isinstance(record, Footer):
                        saw_footer = True
        except BagError:
            raise
        except (McapError, EOFError, OSError, ValueError, KeyError, IndexError) as err:
            raise BagError(f'{self.path}: corrupt or truncated MCAP file '
                           f'({type(err).__name__}: {err})') from err
        except Exception as err:  # zstd/lz4 decompression errors have library-specific types
            raise BagError(f'{self.path}: corrupt MCAP data ({type(err).__name__}: {err})') \
                from err
        if not saw_footer:
            raise BagError(f'{self.path}: truncated MCAP file (no footer: the recording was '
                           f'cut off)')
        self._channels = channels
        return info

    def _iter_mcap(self, topics: set[str] | None, start_ns: int | None) -> Iterator[BagMessage]:
        from mcap.records import Message
        from mcap.stream_reader import StreamReader
        if self._ordered:
            with open(self.path, 'rb') as handle:
                for record in StreamReader(handle, validate_crcs=True).records:
                    if isinstance(record, Message):
                        topic, typename = self._channels[record.channel_id]
                        if (topics is None or topic in topics) and (
                                start_ns is None or record.log_time >= start_ns):
                            yield BagMessage(topic, typename, record.log_time, record.data)
            return
        from mcap.reader import make_reader
        with open(self.path, 'rb') as handle:
            reader = make_reader(handle)
            for schema, channel, message in reader.iter_messages(
                    topics=list(topics) if topics is not None else None, starting_at=start_ns,
                    log_time_order=True):
                yield BagMessage(channel.topic, schema.name if schema else '', message.log_time,
                                 message.data)

    # -------------------------------------------------------------- rosbag2
    def _scan_rosbag2(self) -> BagInfo:
        from rosbags.rosbag2 import Reader, ReaderError
        size = sum(p.stat().st_size for p in self.path.iterdir() if p.is_file())
        info = BagInfo(self.path, 'rosbag2', size)
        try:
            with Reader(self.path) as reader:
                for conn in reader.connections:
                    info.topics.setdefault(conn.topic, TopicInfo(conn.topic, conn.msgtype))
                for conn, stamp, _ in reader.messages():
                    t = info.topics[conn.topic]
                    t.count += 1
                    t.first_ns = stamp if t.first_ns is None else min(t.first_ns, stamp)
                    t.last_ns = stamp if t.last_ns is None else max(t.last_ns, stamp)
        except ReaderError as err:
            raise BagError(f'{self.path}: cannot read rosbag2 directory: {err}') from err
        except Exception as err:
            raise BagError(f'{self.path}: corrupt rosbag2 data ({type(err).__name__}: {err})') \
                from err
        return info

    def _iter_rosbag2(self, topics: set[str] | None, start_ns: int | None
                      ) -> Iterator[BagMessage]:
        from rosbags.rosbag2 import Reader
        with Reader(self.path) as reader:
            conns = [c for c in reader.connections if topics is None or c.topic in topics]
            for conn, stamp, data in reader.messages(connections=conns, start=start_ns):
                yield BagMessage(conn.topic, conn.msgtype, stamp, bytes(data))

    # -------------------------------------------------------------- public
    @property
    def topics(self) -> dict[str, TopicInfo]:
        return self.info.topics

    def check_topics(self, topics: Iterable[str]) -> None:
        """Raise BagError naming every requested topic that the bag lacks."""
        missing = [t for t in topics if t not in self.info.topics]
        if missing:
            raise BagError(f'{self.path}: no topic(s) {", ".join(missing)} in the bag '
                           f'(it has: {", ".join(sorted(self.info.topics)) or "none"})')

    def check_types(self, topics: Iterable[str] | None = None) -> None:
        """Raise BagError when a message type of the (selected) topics is not importable."""
        for name in (topics if topics is not None else self.info.topics):
            msg_class(self.info.topics[name].typename)

    def messages(self, topics: Iterable[str] | None = None, start_ns: int | None = None
                 ) -> Iterator[BagMessage]:
        """Messages in log-time order, optionally of some topics and from ``start_ns`` on."""
        sel = None
        if topics is not None:
            sel = set(topics)
            self.check_topics(sel)
        if self.storage == 'mcap':
            yield from self._iter_mcap(sel, start_ns)
        else:
            yield from self._iter_rosbag2(sel, start_ns)

    def read_all(self, topics: Iterable[str] | None = None) -> list[Any]:
        """``[(topic, log_time_ns, rclpy message)]`` of the (selected) topics, deserialized."""
        return [(m.topic, m.log_time_ns, deserialize(m)) for m in self.messages(topics)]


def read_info(path: str | os.PathLike[str]) -> BagInfo:
    """Validate a bag completely and summarise it."""
    reader = BagReader(path)
    reader.check_types()
    return reader.info

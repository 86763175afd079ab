"""rosbag2 reading and writing for the CDPR tools (rosbags 0.11, no rclpy).

Writer: MCAP (default) or sqlite3 storage, metadata version 9 as rosbag2 Jazzy writes it, raw
CDR bytes in (no re-serialisation). Reader: any rosbag2 directory (or a bare ``.mcap`` /
``.db3`` file, or a directory whose recorder died before writing ``metadata.yaml``); yields
``(topic, type, stamp_ns, msg)``; decodes the Jazzy built-in types and the definitions embedded
in the bag, skips the rest with one warning per type; refuses a non-CDR bag; salvages what lies
before the damage in a truncated or corrupted file and then raises :class:`BagCorruptError`.

Stamps are int nanoseconds: the bag (receive) time from the reader, the message
``header.stamp`` from the array extraction.
"""

from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
import logging
import os
from pathlib import Path
import struct

from cdpr_msgs_py import wire
import numpy as np
from rosbags.interfaces import (
    Connection, Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
)
from rosbags.rosbag2 import Reader, ReaderError, StoragePlugin, Writer, WriterError
from rosbags.typesys import get_types_from_msg, get_typestore, Stores
import yaml

_LOG = logging.getLogger(__name__)

STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
METADATA_VERSION = 9
ROS_DISTRO = 'jazzy'
_STORAGE_SUFFIXES = ('.mcap', '.db3')
_MCAP_MAGIC = b'\x89MCAP0\r\n'
_YAML_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)    # libyaml: ~8x faster


class BagError(Exception):
    """Base of every error this module raises; the message names the bag."""


class BagFormatError(BagError):
    """Not a bag we can read (wrong serialisation format, unknown storage, bad metadata)."""


class EmptyBagError(BagError):
    """The bag holds no message."""


class BagCorruptError(BagError):
    """The bag is truncated or damaged; ``messages_read`` messages came before the damage."""

    def __init__(self, message: str, messages_read: int) -> None:
        super().__init__(message)
        self.messages_read = messages_read


def make_qos(reliable: bool = True, transient_local: bool = False, depth: int = 10,
             keep_all: bool = False) -> Qos:
    """Return an offered-QoS record for the metadata (durations unset = infinite)."""
    infinite = QosTime(0, 0)
    return Qos(
        history=QosHistory.KEEP_ALL if keep_all else QosHistory.KEEP_LAST,
        depth=int(depth),
        reliability=QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
        durability=(QosDurability.TRANSIENT_LOCAL if transient_local
                    else QosDurability.VOLATILE),
        deadline=infinite, lifespan=infinite, liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=infinite, avoid_ros_namespace_conventions=False)


def typestore():
    """Build a fresh ROS 2 Jazzy type store, with the built-in standard message types."""
    return get_typestore(Stores.ROS2_JAZZY)


class WriterContext:
    """A bag writer as a context manager.

    ``open()`` on entry; ``close()`` on a clean exit, ``abort()`` on an exception.
    """

    def __enter__(self):
        return self.open()

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


class BagWriter(WriterContext):
    """Write raw CDR messages into a new rosbag2 directory.

    ``add_topic`` once per topic, then ``write(topic, stamp_ns, raw)``; ``close`` writes the
    index and a Jazzy metadata v9 ``metadata.yaml`` (``ros_distro: jazzy``, ``custom_data``
    always a map). Use as a context manager; on an exception the storage is aborted.
    """

    def __init__(self, path: str | os.PathLike, storage: str = 'mcap',
                 custom_data: Mapping[str, str] | None = None) -> None:
        if storage not in STORAGES:
            raise BagFormatError(f'storage: expected one of {sorted(STORAGES)}, got {storage!r}')
        self.path = Path(path)
        self.storage = storage
        self._store = typestore()
        try:
            self._writer = Writer(self.path, version=METADATA_VERSION,
                                  storage_plugin=STORAGES[storage])
        except WriterError as err:
            raise BagError(f'{self.path}: {err}') from None
        self._writer.set_custom_data('writer', 'cdpr_bringup.bag_io')
        for key, value in (custom_data or {}).items():
            self._writer.set_custom_data(str(key), str(value))
        self._connections: dict[str, Connection] = {}
        self.counts: dict[str, int] = {}
        self._open = False

    def open(self) -> 'BagWriter':  # noqa: A003 (public API name)
        """Create the bag directory and storage file."""
        try:
            self._writer.open()
        except WriterError as err:
            raise BagError(f'{self.path}: {err}') from None
        self._open = True
        return self

    def add_topic(self, topic: str, msgtype: str, qos: Sequence[Qos] | Qos = ()) -> None:
        """Register ``topic`` of ``msgtype`` (e.g. ``sensor_msgs/msg/JointState``)."""
        if topic in self._connections:
            raise BagError(f'{self.path}: topic {topic!r} added twice')
        try:
            self._store.get_msgdef(msgtype)
        except Exception:  # rosbags raises its own TypesysError subclasses
            raise BagFormatError(f'{self.path}: topic {topic!r}: unknown message type '
                                 f'{msgtype!r} (not a ROS 2 Jazzy standard type)') from None
        profiles = [qos] if isinstance(qos, Qos) else list(qos)
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=self._store, offered_qos_profiles=profiles)
        self.counts[topic] = 0

    def write(self, topic: str, stamp_ns: int, raw: bytes | memoryview) -> None:
        """Append one serialised (CDR) message received at ``stamp_ns`` [ns]."""
        try:
            connection = self._connections[topic]
        except KeyError:
            raise BagError(f'{self.path}: topic {topic!r} was not added') from None
        self._writer.write(connection, int(stamp_ns), raw)
        self.counts[topic] += 1

    def close(self) -> None:
        """Finish the storage file and write ``metadata.yaml`` (idempotent)."""
        if not self._open:
            return
        self._open = False
        self._writer.close()
        _finish_metadata(self.path / 'metadata.yaml')

    def abort(self) -> None:
        """Drop the storage without index or metadata."""
        if self._open:
            self._open = False
            self._writer.abort()


def _finish_metadata(path: Path) -> None:
    """Set the fields rosbags fills differently from rosbag2 Jazzy, atomically."""
    meta = yaml.safe_load(path.read_text())
    info = meta['rosbag2_bagfile_information']
    info['ros_distro'] = ROS_DISTRO
    info['custom_data'] = info.get('custom_data') or {}
    tmp = path.with_suffix('.yaml.tmp')
    tmp.write_text(yaml.safe_dump(meta, sort_keys=False))
    os.replace(tmp, path)


# ----------------------------------------------------------------------------- reading


@dataclass
class BagInfo:
    """What a bag holds: topic -> type, message counts per topic (from the index)."""

    path: Path
    storage: str
    topics: dict[str, str]
    counts: dict[str, int]
    message_count: int
    start_ns: int
    end_ns: int
    notes: list[str] = field(default_factory=list)


class BagReader:
    """Read a rosbag2 bag; see the module docstring for what is accepted.

    ``raw_messages`` yields ``(topic, type, stamp_ns, raw_bytes)`` in bag order,
    ``messages`` the same with decoded messages (rosbags dataclasses); undecodable types are
    skipped with one warning each (``skipped_types``). Damage raises :class:`BagCorruptError`
    after everything before it was yielded.
    """

    def __init__(self, path: str | os.PathLike,
                 warn: Callable[[str], None] | None = None) -> None:
        self.path = Path(path)
        self.warn = warn or _LOG.warning
        self.store = typestore()
        self.skipped_types: dict[str, str] = {}
        self._decodable: dict[str, bool] = {}
        self._files, self._reader_path, notes = self._locate()
        self.info = self._read_info(notes)

    # -- opening
    def _locate(self) -> tuple[list[Path], Path, list[str]]:
        if not self.path.exists():
            raise BagError(f'{self.path}: no such bag')
        if self.path.is_file():
            if self.path.suffix not in _STORAGE_SUFFIXES:
                raise BagFormatError(f'{self.path}: not a rosbag2 storage file (.mcap or .db3)')
            return [self.path], self.path, []
        if (self.path / 'metadata.yaml').exists():
            return self._storage_files(), self.path, []
        files = sorted(p for p in self.path.iterdir() if p.suffix in _STORAGE_SUFFIXES)
        if not files:
            raise BagFormatError(f'{self.path}: no metadata.yaml and no .mcap/.db3 file: '
                                 'not a rosbag2 bag')
        note = (f'{self.path}: no metadata.yaml (recording not closed?); reading '
                f'{", ".join(p.name for p in files)} directly')
        return files, files[0], [note]

    def _read_info(self, notes: list[str]) -> BagInfo:
        try:
            with Reader(self._reader_path) as reader:
                return self._info_from(reader, notes)
        except ReaderError as err:
            text = str(err)
            if 'Serialization format' in text:
                raise BagFormatError(f'{self.path}: {text} Only CDR bags can be read.') from None
            if self._files[0].suffix == '.mcap' and self._files[0].exists():
                return self._salvage_info(text, notes)
            raise BagCorruptError(f'{self.path}: cannot open: {text}', 0) from None
        except (KeyError, TypeError, ValueError) as err:
            raise BagFormatError(f'{self.path}: invalid metadata: {err!r}') from None

    def _storage_files(self) -> list[Path]:
        try:
            info = metadata(self.path)
            names = info['relative_file_paths']
        except (yaml.YAMLError, KeyError, TypeError) as err:
            raise BagFormatError(f'{self.path}: unreadable metadata.yaml ({err!r})') from None
        if info.get('compression_mode'):
            raise BagFormatError(f'{self.path}: compressed bags '
                                 f'({info["compression_mode"]}) are not supported')
        if not names:
            raise BagFormatError(f'{self.path}: metadata.yaml lists no storage file')
        return [self.path / Path(name).name for name in names]

    def _info_from(self, reader: Reader, notes: list[str]) -> BagInfo:
        topics, counts = {}, {}
        for conn in reader.connections:
            topics[conn.topic] = conn.msgtype
            counts[conn.topic] = counts.get(conn.topic, 0) + conn.msgcount
        storage = 'mcap' if self._files[0].suffix == '.mcap' else 'sqlite3'
        return BagInfo(self.path, storage, topics, counts, reader.message_count,
                       reader.start_time if reader.message_count else 0,
                       reader.end_time if reader.message_count else 0, notes)

    def _salvage_info(self, error: str, notes: list[str]) -> BagInfo:
        notes.append(f'{self._files[0].name}: {error} (no index: scanning records)')
        topics, counts = {}, {}
        if (self.path / 'metadata.yaml').exists():
            for entry in metadata(self.path).get('topics_with_message_count') or []:
                topic = entry['topic_metadata']
                topics[topic['name']] = topic['type']
                counts[topic['name']] = entry.get('message_count', 0)
        return BagInfo(self.path, 'mcap', topics, counts, -1, 0, 0, notes)

    @property
    def is_empty(self) -> bool:
        """Return True when the index says the bag holds no message."""
        return self.info.message_count == 0

    # -- iteration
    def raw_messages(self, topics: Sequence[str] | None = None
                     ) -> Iterator[tuple[str, str, int, bytes]]:
        """Yield ``(topic, type, bag_stamp_ns, raw_cdr)``, optionally only ``topics``."""
        wanted = None if topics is None else set(topics)
        read = 0
        for path in self._files:
            try:
                for topic, msgtype, stamp, raw, msgdef in self._file_messages(path, wanted):
                    self._learn(msgtype, msgdef)
                    read += 1
                    yield topic, msgtype, stamp, raw
            except (ReaderError, _Damage) as err:
                raise BagCorruptError(f'{self.path}: {path.name} is truncated or corrupted '
                                      f'({err}); {read} messages were read before the damage',
                                      read) from None

    def messages(self, topics: Sequence[str] | None = None
                 ) -> Iterator[tuple[str, str, int, object]]:
        """Yield ``(topic, type, bag_stamp_ns, msg)`` for every decodable message."""
        for topic, msgtype, stamp, raw in self.raw_messages(topics):
            if not self._decodable.get(msgtype, False):
                continue
            try:
                msg = self.store.deserialize_cdr(raw, msgtype)
            except Exception as err:  # rosbags raises assorted errors on bad bytes
                self._skip(msgtype, f'could not be decoded ({err!r})')
                continue
            yield topic, msgtype, stamp, msg

    def _file_messages(self, path: Path, wanted: set[str] | None):
        try:
            reader = Reader(path)
            reader.open()
        except ReaderError:
            if path.suffix != '.mcap':
                raise
            yield from _scan_mcap(path, wanted)
            return
        try:
            conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
            if not conns:
                return
            for conn, stamp, raw in reader.messages(conns):
                yield conn.topic, conn.msgtype, stamp, raw, conn.msgdef.data
        finally:
            reader.close()

    def _learn(self, msgtype: str, msgdef: str) -> None:
        """Decide once per type whether it can be decoded; register embedded definitions."""
        if msgtype in self._decodable:
            return
        if msgtype in self.store.fielddefs:
            self._decodable[msgtype] = True
            return
        if msgdef:
            try:
                self.store.register(get_types_from_msg(msgdef, msgtype))
                self._decodable[msgtype] = True
                return
            except Exception as err:  # definition text rosbags cannot parse
                first_line = str(err).strip().splitlines()[0]
                self._skip(msgtype, f'has an embedded definition that does not parse '
                                    f'({first_line})')
                return
        self._skip(msgtype, 'is not a ROS 2 Jazzy standard type and the bag embeds no usable '
                            'definition')

    def _skip(self, msgtype: str, why: str) -> None:
        self._decodable[msgtype] = False
        if msgtype not in self.skipped_types:
            self.skipped_types[msgtype] = why
            self.warn(f'{self.path}: skipping messages of type {msgtype}: it {why}')


class _Damage(Exception):
    """A record of a truncated MCAP file ends early or is malformed."""


def _scan_mcap(path: Path, wanted: set[str] | None):
    """Yield ``(topic, type, stamp, raw, msgdef)`` from an MCAP file without a usable index.

    Walks the records from the start (schemas 0x03, channels 0x04, messages 0x05, chunks
    0x06 uncompressed or zstd) and raises :class:`_Damage` where the file ends early.
    """
    data = path.read_bytes()
    if data[:8] != _MCAP_MAGIC:
        raise _Damage('file magic is invalid')
    schemas: dict[int, tuple[str, str]] = {}
    channels: dict[int, tuple[str, str, str]] = {}
    yield from _scan_records(memoryview(data), 8, schemas, channels, wanted, top_level=True)


def _scan_records(buf: memoryview, pos: int, schemas, channels, wanted, top_level: bool):
    end = len(buf)
    while pos < end:
        if end - pos < 9:
            raise _Damage(f'record header cut at byte {pos}')
        opcode = buf[pos]
        (length,) = struct.unpack_from('<Q', buf, pos + 1)
        body_start, body_end = pos + 9, pos + 9 + length
        if body_end > end:
            if opcode == 0x06 and top_level:
                yield from _scan_partial_chunk(buf[body_start:end], schemas, channels, wanted)
            raise _Damage(f'record 0x{opcode:02x} at byte {pos} needs {length} bytes, '
                          f'{end - body_start} left')
        body = buf[body_start:body_end]
        if opcode == 0x02 and top_level:  # footer: the data section is over
            return
        if opcode == 0x03:
            (sid,) = struct.unpack_from('<H', body, 0)
            name, off = _mcap_string(body, 2)
            _, off = _mcap_string(body, off)
            msgdef, _ = _mcap_string(body, off)
            schemas[sid] = (name, msgdef)
        elif opcode == 0x04:
            cid, sid = struct.unpack_from('<HH', body, 0)
            topic, off = _mcap_string(body, 4)
            encoding, _ = _mcap_string(body, off)
            name, msgdef = schemas.get(sid, ('', ''))
            if encoding != 'cdr':
                raise BagFormatError(f'channel {topic!r}: message encoding {encoding!r} is not '
                                     'CDR')
            channels[cid] = (topic, name, msgdef)
        elif opcode == 0x05:
            cid, _, log_time = struct.unpack_from('<HIQ', body, 0)
            topic, msgtype, msgdef = channels.get(cid, ('', '', ''))
            if topic and (wanted is None or topic in wanted):
                yield topic, msgtype, log_time, bytes(body[22:]), msgdef
        elif opcode == 0x06 and top_level:
            yield from _scan_records(_chunk_payload(body), 0, schemas, channels, wanted, False)
        pos = body_end


def _scan_partial_chunk(body: memoryview, schemas, channels, wanted):
    """Salvage the complete records of an uncompressed chunk cut by the end of the file."""
    if len(body) < 40:
        return
    (compression, off) = _mcap_string(body, 28)
    if compression:
        return
    payload = body[off + 8:]
    try:
        yield from _scan_records(payload, 0, schemas, channels, wanted, top_level=False)
    except _Damage:
        return


def _chunk_payload(body: memoryview) -> memoryview:
    (uncompressed_size,) = struct.unpack_from('<Q', body, 16)
    compression, off = _mcap_string(body, 28)
    (size,) = struct.unpack_from('<Q', body, off)
    payload = body[off + 8:off + 8 + size]
    if compression == 'zstd':
        import zstandard  # rosbags' own dependency
        return memoryview(zstandard.ZstdDecompressor().decompress(
            bytes(payload), max_output_size=uncompressed_size))
    if compression:
        raise _Damage(f'unsupported chunk compression {compression!r}')
    return payload


def _mcap_string(buf: memoryview, off: int) -> tuple[str, int]:
    (size,) = struct.unpack_from('<I', buf, off)
    if off + 4 + size > len(buf):
        raise _Damage('string runs past its record')
    return bytes(buf[off + 4:off + 4 + size]).decode(), off + 4 + size


def open_bag(path: str | os.PathLike, warn: Callable[[str], None] | None = None,
             require_messages: bool = True) -> BagReader:
    """Open a bag for reading; an empty bag raises :class:`EmptyBagError` unless asked not."""
    reader = BagReader(path, warn=warn)
    if require_messages and reader.is_empty:
        raise EmptyBagError(f'{reader.path}: the bag is empty (0 messages on '
                            f'{len(reader.info.topics)} topics)')
    return reader


# ----------------------------------------------------------------------------- arrays

RawMessages = Sequence[bytes] | np.ndarray
"""Raw CDR messages of one topic: a sequence of bytes, or an (N, L) uint8 array of N messages
of L bytes each (what the array extraction stacks a sequence into)."""


@dataclass(frozen=True)
class JointArrays:
    """A JointState topic as arrays: header stamps (N,) [ns], names, (N, J) fields."""

    stamps_ns: np.ndarray
    names: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


@dataclass(frozen=True)
class PoseArrays:
    """A PoseStamped topic as arrays.

    Header stamps (N,) [ns], position (N, 3) [m], quaternion (N, 4) as (x, y, z, w).
    """

    stamps_ns: np.ndarray
    position: np.ndarray
    quaternion: np.ndarray


def _first_layout(raws: RawMessages, topic: str, read):
    """``read`` (a ``wire.read_*``) of the first message; every other must have its layout."""
    if len(raws) == 0:
        raise EmptyBagError(f'{topic}: no message')
    try:
        return read(bytes(raws[0]))
    except wire.WireError as err:
        raise BagFormatError(f'{topic}: {err}') from None


def _rows(raws: RawMessages, layout: wire.Layout, topic: str, what: str) -> np.ndarray:
    """Return the messages as (N, L) uint8 rows, each checked to have ``layout``."""
    if isinstance(raws, np.ndarray):                # already stacked
        rows = raws
    elif len(set(map(len, raws))) == 1:
        rows = np.frombuffer(b''.join(raws), dtype=np.uint8).reshape(len(raws), len(raws[0]))
    else:
        rows = None
    if rows is None or not layout.matches_rows(rows):
        raise BagError(f'{topic}: messages do not share one layout ({what}); cannot extract '
                       'arrays')
    return rows


def joint_arrays(raws: RawMessages, topic: str = 'JointState',
                 joints: int | None = None) -> JointArrays:
    """Decode raw JointState CDR messages (see ``RawMessages``) into arrays, vectorised.

    All messages of one recording share one layout (``wire.read_joint_state`` of the first:
    same frame id, joint names and array lengths), so the fields sit at fixed byte offsets:
    one pass of NumPy slicing, no per-message decoding. Empty ``velocity`` / ``effort`` give
    (N, 0) arrays; ``joints`` checks the width. Raises :class:`BagError` naming the topic when
    layouts differ.
    """
    layout, names, counts = _first_layout(raws, topic, wire.read_joint_state)
    rows = _rows(raws, layout, topic, 'frame id, joint names or array lengths change')
    fields = [wire.float64_rows(rows, layout.doubles.get(field, 0), counts[field])
              for field in wire.JOINT_STATE_FIELDS]
    if joints is not None and fields[0].shape[1] != joints and fields[2].shape[1] != joints:
        raise BagError(f'{topic}: expected {joints} joints, got {len(names)}')
    return JointArrays(wire.stamps_ns(rows), names, *fields)


def _stamped_pair(raws: RawMessages, topic: str, field: str, second: int):
    """Return stamps (N,) [ns] and the two float64 vectors after the header, vectorised.

    The vectors (N, 3), (N, ``second``) follow the header of a raw stamped CDR message
    (``wire.stamped``; PoseStamped: position, quaternion; WrenchStamped: force, torque); vectorised
    as ``joint_arrays``.
    """
    layout = _first_layout(raws, topic, lambda raw: wire.read_stamped(raw, field, 3 + second))
    rows = _rows(raws, layout, topic, 'the frame id changes')
    offset = layout.doubles[field]
    return (wire.stamps_ns(rows), wire.float64_rows(rows, offset, 3),
            wire.float64_rows(rows, offset + 24, second))


def pose_arrays(raws: RawMessages, topic: str = 'PoseStamped') -> PoseArrays:
    """Decode raw PoseStamped CDR messages into arrays, vectorised (see ``joint_arrays``)."""
    return PoseArrays(*_stamped_pair(raws, topic, 'pose', 4))


def wrench_arrays(raws: RawMessages, topic: str = 'WrenchStamped') -> dict:
    """Raw WrenchStamped messages -> {'t': (N,) [s], 'force': (N, 3) [N], 'torque': (N, 3)}."""
    stamps, force, torque = _stamped_pair(raws, topic, 'wrench', 3)
    return {'t': stamps * 1e-9, 'force': force, 'torque': torque}


def read_topics_raw(reader: BagReader, topics: Sequence[str]
                    ) -> tuple[dict[str, list[bytes]], BagCorruptError | None]:
    """Collect the raw messages of ``topics``; returns them and the damage error, if any."""
    out: dict[str, list[bytes]] = {t: [] for t in topics}
    try:
        for topic, _, _, raw in reader.raw_messages(topics):
            out[topic].append(raw)
    except BagCorruptError as err:
        return out, err
    return out, None


def serialize(msg: object, msgtype: str, store=None) -> bytes:
    """CDR bytes of a rosbags message object (for tools and tests that synthesise bags)."""
    return bytes((store or typestore()).serialize_cdr(msg, msgtype))


def metadata(path: str | os.PathLike) -> dict:
    """Return the ``rosbag2_bagfile_information`` map of a bag directory."""
    return yaml.load((Path(path) / 'metadata.yaml').read_text(), Loader=_YAML_LOADER)[
        'rosbag2_bagfile_information']

"""
rosbag2 bags (MCAP storage, metadata version 9) read and written through rosbags and mcap.

Writing goes through rosbags' rosbag2 Writer, which produces the metadata.yaml that Jazzy's
rosbag2 reads, with its MCAP storage replaced by the ``mcap`` library's writer so that chunks are
zstd-compressed and carry CRCs (rosbags writes CRC 0). Message payloads are plain CDR bytes:
either given raw, or serialised from rclpy message objects.
"""
import importlib
import tempfile
from dataclasses import dataclass
from pathlib import Path

from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as McapFileWriter
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.typesys import Stores, get_typestore

from omni_common.safe_files import SafeFileError, load_yaml_file

MCAP_LIBRARY = 'omni_common.bag_io'
CHUNK_SIZE = 4 * 1024 * 1024


class BagError(Exception):
    """A bag that cannot be read or written; the message is one line for the user."""


@dataclass(frozen=True)
class TopicInfo:
    msgtype: str
    count: int
    qos: tuple  # rosbags Qos profiles offered by the recorded publishers


def _typestore():
    if not hasattr(_typestore, 'cache'):
        _typestore.cache = get_typestore(Stores.ROS2_JAZZY)
    return _typestore.cache


def message_class(msgtype):
    """'sensor_msgs/msg/Image' -> the rclpy message class."""
    package, kind, name = msgtype.split('/')
    return getattr(importlib.import_module('%s.%s' % (package, kind)), name)


def msgtype_of(msg_class_or_instance):
    """Map an rclpy message class (or instance) to 'pkg/msg/Name'."""
    cls = msg_class_or_instance
    if not isinstance(cls, type):
        cls = type(cls)
    package = cls.__module__.split('.')[0]
    return '%s/msg/%s' % (package, cls.__name__)


# -- QoS conversion between rclpy and the bag's metadata ------------------------------------------

def _duration_to_time(duration):
    nanoseconds = duration.nanoseconds
    return QosTime(sec=int(nanoseconds // 10**9), nsec=int(nanoseconds % 10**9))


def qos_to_bag(profile):
    """Convert an rclpy QoSProfile to a rosbags Qos (for metadata.yaml / MCAP channel metadata)."""
    return Qos(history=QosHistory(int(profile.history)), depth=int(profile.depth),
               reliability=QosReliability(int(profile.reliability)),
               durability=QosDurability(int(profile.durability)),
               deadline=_duration_to_time(profile.deadline),
               lifespan=_duration_to_time(profile.lifespan),
               liveliness=QosLiveliness(int(profile.liveliness)),
               liveliness_lease_duration=_duration_to_time(profile.liveliness_lease_duration),
               avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


def qos_from_bag(bag_qos, depth=None):
    """Convert rosbags Qos to rclpy QoSProfile (unknown/system-default policies keep defaults)."""
    from rclpy.duration import Duration
    from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                           ReliabilityPolicy)

    def policy(enum, value, fallback):
        try:
            return enum(value)
        except ValueError:
            return fallback
    profile = QoSProfile(depth=depth or max(1, int(bag_qos.depth) or 10))
    profile.history = policy(HistoryPolicy, bag_qos.history.value, HistoryPolicy.KEEP_LAST)
    if profile.history not in (HistoryPolicy.KEEP_LAST, HistoryPolicy.KEEP_ALL):
        profile.history = HistoryPolicy.KEEP_LAST
    profile.reliability = policy(ReliabilityPolicy, bag_qos.reliability.value,
                                 ReliabilityPolicy.RELIABLE)
    profile.durability = policy(DurabilityPolicy, bag_qos.durability.value,
                                DurabilityPolicy.VOLATILE)
    if profile.reliability not in (ReliabilityPolicy.RELIABLE, ReliabilityPolicy.BEST_EFFORT):
        profile.reliability = ReliabilityPolicy.RELIABLE
    if profile.durability not in (DurabilityPolicy.VOLATILE, DurabilityPolicy.TRANSIENT_LOCAL):
        profile.durability = DurabilityPolicy.VOLATILE
    profile.liveliness = policy(LivelinessPolicy, bag_qos.liveliness.value,
                                LivelinessPolicy.AUTOMATIC)
    if profile.liveliness not in (LivelinessPolicy.AUTOMATIC, LivelinessPolicy.MANUAL_BY_TOPIC):
        profile.liveliness = LivelinessPolicy.AUTOMATIC
    for field in ('deadline', 'lifespan', 'liveliness_lease_duration'):
        value = getattr(bag_qos, field)
        nanoseconds = int(value.sec) * 10**9 + int(value.nsec)
        # 0 and the rmw "infinite" sentinel both mean "not set" for replay purposes.
        if 0 < nanoseconds < 10**18:
            setattr(profile, field, Duration(nanoseconds=nanoseconds))
    return profile


# -- writing --------------------------------------------------------------------------------------

def serialize_canonical(msg):
    """
    CDR bytes of an rclpy message with zeroed alignment padding.

    rclpy's serializer leaves padding bytes uninitialised, so the same message can serialise to
    different bytes; re-encoding through rosbags' serializer makes bag generation reproducible.
    """
    from rclpy.serialization import serialize_message
    msgtype = msgtype_of(msg)
    store = _typestore()
    return bytes(store.serialize_cdr(store.deserialize_cdr(serialize_message(msg), msgtype),
                                     msgtype))


class _CrcZstdMcapStorage:
    """rosbags storage plugin: MCAP through the ``mcap`` writer (zstd chunks with CRCs)."""

    def __init__(self, path, compression):
        del compression  # chunk compression is always zstd here
        self.path = path / ('%s_0.mcap' % path.name)
        self._file = self.path.open('xb')
        self._writer = McapFileWriter(self._file, chunk_size=CHUNK_SIZE,
                                      compression=CompressionType.ZSTD, index_types=IndexType.ALL,
                                      enable_crcs=True, enable_data_crcs=True)
        self._writer.start(profile='ros2', library=MCAP_LIBRARY)
        self._schema_ids = {}
        self._channel_ids = {}
        self._sequence = {}

    def add_msgtype(self, connection):
        encoding = 'ros2msg' if connection.msgdef.format.name == 'MSG' else 'ros2idl'
        self._schema_ids[connection.msgtype] = self._writer.register_schema(
            name=connection.msgtype, encoding=encoding, data=connection.msgdef.data.encode())

    def add_connection(self, connection, offered_qos_profiles):
        self._channel_ids[connection.id] = self._writer.register_channel(
            topic=connection.topic, message_encoding=connection.ext.serialization_format,
            schema_id=self._schema_ids[connection.msgtype],
            metadata={'offered_qos_profiles': offered_qos_profiles})
        self._sequence[connection.id] = 0

    def write(self, connection, timestamp, data):
        self._sequence[connection.id] += 1
        self._writer.add_message(channel_id=self._channel_ids[connection.id], log_time=timestamp,
                                 data=bytes(data), publish_time=timestamp,
                                 sequence=self._sequence[connection.id])

    def close(self, version, metadata):
        del version
        self._writer.add_metadata('rosbag2', {'serialized_metadata': metadata})
        self._writer.finish()
        self._file.close()


class _Rosbag2Writer(Writer):
    STORAGE_PLUGINS = {StoragePlugin.MCAP: _CrcZstdMcapStorage}


class BagWriter:
    """
    Write a rosbag2 MCAP bag directory. Refuses an existing path unless ``overwrite``.

    Use as a context manager; ``add_topic`` once per topic, then ``write`` in time order.
    """

    def __init__(self, path, overwrite=False):
        self.path = Path(path)
        self._staging = None   # the new bag is written here when the old folder keeps other files
        if self.path.exists():
            if not overwrite:
                raise BagError('%s already exists; not overwriting it (choose another path or '
                               'pass the overwrite option)' % self.path)
            if not _remove_bag_files(self.path):
                self._staging = Path(tempfile.mkdtemp(prefix='.%s.' % self.path.name,
                                                      dir=self.path.parent))
        if not self.path.parent.is_dir():
            raise BagError('cannot write %s: folder %s does not exist'
                           % (self.path, self.path.parent))
        target = self.path if self._staging is None else self._staging / self.path.name
        self._writer = _Rosbag2Writer(target, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self._connections = {}
        self._open = False

    def __enter__(self):
        self.open()
        return self

    def __exit__(self, *exc):
        self.close()

    def open(self):
        if not self._open:
            self._writer.open()
            self._open = True

    def add_topic(self, name, msgtype, qos=None):
        """
        Register a topic. ``msgtype``: 'pkg/msg/Name' or an rclpy message class.

        ``qos``: an rclpy QoSProfile, a rosbags Qos, or a list of either (one per publisher).
        """
        self.open()
        if not isinstance(msgtype, str):
            msgtype = msgtype_of(msgtype)
        profiles = [] if qos is None else (list(qos) if isinstance(qos, (list, tuple)) and
                                           not isinstance(qos, Qos) else [qos])
        profiles = [p if isinstance(p, Qos) else qos_to_bag(p) for p in profiles]
        try:
            self._connections[name] = self._writer.add_connection(
                name, msgtype, typestore=_typestore(), offered_qos_profiles=profiles)
        except KeyError:
            raise BagError("message type '%s' is unknown to the Jazzy type store"
                           % msgtype) from None
        return self._connections[name]

    def write(self, topic, timestamp_ns, msg):
        """Append one message: raw CDR bytes, or an rclpy message object (serialised here)."""
        if isinstance(msg, (bytes, bytearray, memoryview)):
            data = bytes(msg)  # recorded bytes stay byte-identical
        else:
            data = serialize_canonical(msg)
        if topic not in self._connections:
            if isinstance(msg, (bytes, bytearray, memoryview)):
                raise BagError("topic '%s' was not added before writing raw bytes" % topic)
            self.add_topic(topic, msgtype_of(msg))
        self._writer.write(self._connections[topic], int(timestamp_ns), data)

    def close(self):
        """Finish the bag (its metadata.yaml) and move it into place if it was staged."""
        if self._open:
            self._writer.close()
            self._open = False
            if self._staging is not None:
                _move_files(self._staging / self.path.name, self.path)
                self._staging.rmdir()
                self._staging = None


def _bag_files(path):
    """List the bag's files in folder ``path``: metadata.yaml and the storage files it names."""
    metadata = path / 'metadata.yaml'
    if not metadata.is_file():
        raise BagError('%s exists and is not a rosbag2 bag (no metadata.yaml); refusing to '
                       'replace it' % path)
    try:
        info = load_yaml_file(str(metadata))['rosbag2_bagfile_information']
        listed = [str(name) for name in info.get('relative_file_paths') or []]
    except SafeFileError as exc:
        raise BagError('%s; refusing to replace the bag' % exc) from None
    except (KeyError, TypeError, AttributeError):
        raise BagError('%s: metadata.yaml is not a rosbag2 bag description; refusing to replace '
                       'it' % path) from None
    for name in listed:
        if Path(name).name != name or name in ('.', '..'):
            raise BagError('%s: metadata.yaml lists %r outside the bag folder; refusing to '
                           'replace it' % (path, name))
    return [metadata] + [path / name for name in listed]


def _remove_bag_files(path):
    """Delete the previous bag in ``path`` and nothing else; True when the folder went too."""
    for entry in _bag_files(path):
        if entry.is_file() or entry.is_symlink():
            entry.unlink()
    if any(path.iterdir()):
        return False  # the user's other files stay, and so does their folder
    path.rmdir()
    return True


def _move_files(source, target):
    for entry in source.iterdir():
        destination = target / entry.name
        if destination.exists():
            raise BagError('cannot finish %s: %s is in the way' % (target, destination))
        entry.rename(destination)
    source.rmdir()


# -- reading --------------------------------------------------------------------------------------

class BagReader:
    """
    Read a rosbag2 bag directory (or its .mcap file, when metadata.yaml sits beside it).

    Every failure (missing path, not a bag, truncated or corrupt data) becomes a one-line BagError.
    """

    def __init__(self, path):
        self.path = Path(path)
        if not self.path.exists():
            raise BagError('%s: no such file or folder' % self.path)
        bag_dir = self.path if self.path.is_dir() else self.path.parent
        if not (bag_dir / 'metadata.yaml').is_file():
            raise BagError('%s is not a rosbag2 bag (no metadata.yaml)' % self.path)
        self.bag_dir = bag_dir
        try:
            # rosbags' own YAML reading would hang on a FIFO and recurse on deep nesting
            load_yaml_file(bag_dir / 'metadata.yaml')
        except SafeFileError as exc:
            raise BagError('%s is not a readable bag: %s' % (self.path, exc)) from None
        try:
            self._reader = Reader(bag_dir)
            self._reader.open()
        except Exception as exc:  # rosbags raises several types for corrupt input
            raise BagError('%s: cannot open bag: %s' % (self.path, _one_line(exc))) from None
        self.topics = {}
        for name, info in self._reader.topics.items():
            qos = ()
            for connection in info.connections:
                qos += tuple(getattr(connection.ext, 'offered_qos_profiles', ()) or ())
            self.topics[name] = TopicInfo(info.msgtype, info.msgcount, qos)

    @property
    def message_count(self):
        return self._reader.message_count

    @property
    def start_time_ns(self):
        return self._reader.start_time

    def close(self):
        self._reader.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def messages(self, topics=None):
        """Yield (topic, timestamp_ns, raw_cdr_bytes, msgtype) in time order."""
        connections = [c for c in self._reader.connections if topics is None or c.topic in topics]
        try:
            for connection, timestamp, data in self._reader.messages(connections=connections):
                yield connection.topic, timestamp, bytes(data), connection.msgtype
        except BagError:
            raise
        except Exception as exc:
            raise BagError('%s: corrupt or truncated bag data: %s'
                           % (self.path, _one_line(exc))) from None

    def decoded(self, topics=None):
        """Yield (topic, timestamp_ns, rclpy message) in time order."""
        from rclpy.serialization import deserialize_message
        classes = {}
        for topic, timestamp, data, msgtype in self.messages(topics):
            if msgtype not in classes:
                classes[msgtype] = message_class(msgtype)
            try:
                msg = deserialize_message(data, classes[msgtype])
            except Exception as exc:
                raise BagError('%s: undecodable %s message on %s: %s'
                               % (self.path, msgtype, topic, _one_line(exc))) from None
            yield topic, timestamp, msg


def _one_line(exc):
    text = ' '.join(str(exc).split())
    return text or type(exc).__name__


def image_frames(bag_path, topic, progress=True):
    """
    Yield (bgr, stamp ns) of every decodable image on ``topic``; others are skipped.

    A tqdm bar counts the frames when ``progress``. BagError when the bag cannot be read.
    """
    from tqdm import tqdm
    from omni_common.image_codec import ImageDecodeError, image_to_bgr
    from omni_common.stamps import stamp_to_ns
    with BagReader(bag_path) as reader:
        total = reader.topics[topic].count if topic in reader.topics else None
        for _, _, msg in tqdm(reader.decoded([topic]), total=total, desc='frames', unit='frame',
                              disable=not progress, leave=False):
            try:
                bgr = image_to_bgr(msg)
            except ImageDecodeError:
                continue
            yield bgr, stamp_to_ns(msg.header.stamp)

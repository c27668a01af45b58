"""SessionReader: read a session file back, in log-time order, up to any damage.

A recording cut by a crash or power loss has no summary or footer, and may end inside a record; a
corrupted one has a chunk whose CRC fails. mcap's seeking reader needs the footer, so this reader
walks the records itself (framing checked against the file size, chunk CRCs checked, records parsed
by ``mcap.records``) and stops at the first damage: every message before it is yielded, then the
damage is raised as a :class:`RecordingError` naming the file and the byte offset (or, with
``errors="ignore"``, logged and kept in :attr:`SessionReader.damage`).

Order: messages come in ``log_time`` order (ties in file order). A first pass reads only record
headers, so the start time of every chunk is known; a message is released once no later chunk can
start before it. That is exact, and holds in memory only as much as the writer's disorder needs.
"""

from __future__ import annotations

import hashlib
import heapq
import io
import json
import logging
import os
import struct
import tempfile
import tomllib
import zlib
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk
from mcap.well_known import MessageEncoding
from mcap_ros2.decoder import DecoderFactory

from hal.errors import RecordingError
from hal.recording import schemas as sch
from hal.recording.clock import CLOCK_KEY, ClockMap

if TYPE_CHECKING:
    from hal.calibration import Calibration

log = logging.getLogger(__name__)

_MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEAD = struct.Struct("<BQ")
_CHUNK_TIMES = struct.Struct("<QQ")
_KNOWN_OPCODES = frozenset(int(op) for op in Opcode)
_ERROR_POLICIES = ("raise", "ignore")


@dataclass(frozen=True, slots=True)
class SessionMessage:
    """One message of a session.

    Attributes
    ----------
    topic
        Channel topic, e.g. ``/imu/data_raw``.
    schema
        Schema name (``sensor_msgs/msg/Imu``, ``omnihelm/Json``...), "" when schemaless.
    log_time
        The sample's time on the stream's timebase, ns (``t_host_ns``).
    publish_time
        ``header.stamp``: format 2, when the sample was taken, on the same base; format 1,
        ``t_device_ns`` when the device had a clock, else ``t_host_ns``.
    sequence
        Frame counter for frames, per-topic counter otherwise (uint32).
    device_time
        The device's own time of the sample, ns (given back through the channel's clock
        mapping, :mod:`hal.recording.clock`), or None when it is on the host clock.
    message
        The decoded message: a ROS 2 message object (attribute access) for CDR channels, a dict
        for JSON channels; None when read with ``decode=False``.
    data
        The raw message bytes.
    """

    topic: str
    schema: str
    log_time: int
    publish_time: int
    sequence: int
    device_time: int | None
    message: Any
    data: bytes


@dataclass(frozen=True, slots=True)
class _ChunkRef:
    offset: int  # of the record's opcode byte
    length: int  # of the record body
    start_time: int


class _DamageError(Exception):
    def __init__(self, offset: int, reason: str) -> None:
        super().__init__(reason)
        self.offset = offset
        self.reason = reason


class SessionReader:
    """Read a session file written by :class:`hal.recording.writer.SessionWriter` (or any MCAP
    file with ROS 2 CDR or JSON channels).

    Parameters
    ----------
    path
        The ``.mcap`` file.

    Attributes
    ----------
    attachments
        Attachment name -> bytes (``calibration.toml``, ``device.json``, ``rig-mask.png``).
    metadata
        Metadata record name -> key/value strings.
    complete
        True when the file ends with its footer (it was closed cleanly).
    damage
        The first damage found so far (by the first pass, or by an iteration with
        ``errors="ignore"``), else None. A file without a footer counts as damaged.
    start_time
        Smallest log time of any chunk, ns (None when there is none).

    Raises
    ------
    RecordingError
        The file cannot be opened or is not an MCAP file.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self.attachments: dict[str, bytes] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self.complete = False
        self.damage: RecordingError | None = None
        self._damage: _DamageError | None = None
        self._chunks: list[_ChunkRef] = []
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        try:
            self._fd = os.open(self.path, os.O_RDONLY)
        except OSError as exc:
            raise RecordingError(
                f"session {self.path}: cannot open: {exc.strerror}", errno=exc.errno
            ) from exc
        try:
            self._size = os.fstat(self._fd).st_size
            if self._pread(len(_MAGIC), 0) != _MAGIC:
                raise RecordingError(f"session {self.path}: not an MCAP file (bad magic bytes)")
            self._scan()
        except BaseException:
            self.close()
            raise
        if self._damage is not None:
            self.damage = self._error(self._damage)
        starts = [c.start_time for c in self._chunks]
        self.start_time: int | None = min(starts) if starts else None

    # ---------------------------------------------------------------- public
    def messages(
        self,
        topics: Iterable[str] | None = None,
        *,
        errors: str = "raise",
        decode: bool = True,
    ) -> Iterator[SessionMessage]:
        """Yield the messages in log-time order, up to the first damage.

        Parameters
        ----------
        topics
            Only these topics (None: all). Skipped messages are not decoded.
        errors
            ``"raise"``: after the last readable message, raise the damage as a
            :class:`RecordingError`; ``"ignore"``: log it, keep it in :attr:`damage`, and stop.
        decode
            Decode each message (CDR or JSON); False leaves ``message`` None.

        Raises
        ------
        RecordingError
            With ``errors="raise"``, once every message before the damage has been yielded:
            truncated file, missing footer, bad CRC, malformed record; the message names the file
            and the byte offset.
        """
        if errors not in _ERROR_POLICIES:
            raise ValueError(f"errors={errors!r}: expected one of {', '.join(_ERROR_POLICIES)}")
        wanted = None if topics is None else frozenset(topics)
        schemas = dict(self._schemas)
        channels = dict(self._channels)
        decoders: dict[int, Callable[[bytes], Any]] = {}
        clocks: dict[int, ClockMap | None] = {}
        factory = DecoderFactory()
        # a message may go out once no later chunk can start before it
        suffix_min = [2**64] * (len(self._chunks) + 1)
        for i in range(len(self._chunks) - 1, -1, -1):
            suffix_min[i] = min(suffix_min[i + 1], self._chunks[i].start_time)
        heap: list[tuple[int, int, SessionMessage]] = []
        count = 0
        damage = None
        for i, ref in enumerate(self._chunks):
            try:
                for record in self._read_chunk(ref):
                    if isinstance(record, Schema):
                        schemas[record.id] = record
                    elif isinstance(record, Channel):
                        channels[record.id] = record
                    elif isinstance(record, Message):
                        msg = self._message(record, ref, channels, schemas, wanted, decode,
                                            decoders, factory, clocks)  # fmt: skip
                        if msg is not None:
                            heapq.heappush(heap, (msg.log_time, count, msg))
                            count += 1
            except _DamageError as exc:
                damage = exc
                break
            while heap and heap[0][0] <= suffix_min[i + 1]:
                yield heapq.heappop(heap)[2]
        while heap:
            yield heapq.heappop(heap)[2]
        if damage is None:
            damage = self._damage
        if damage is not None:
            error = self._error(damage, count)
            self.damage = error
            if errors == "raise":
                raise error
            log.warning("%s", error)

    @property
    def format_version(self) -> str | None:
        """The file's format version (``omnihelm.session`` metadata), None when it has none."""
        return self.metadata.get("omnihelm.session", {}).get("format_version")

    @property
    def calibration_toml(self) -> str | None:
        """The calibration attachment as TOML text, or None."""
        data = self.attachments.get("calibration.toml")
        return None if data is None else data.decode("utf-8")

    def calibration(self, cache_dir: str | os.PathLike | None = None) -> Calibration | None:
        """The recorded calibration, or None; its rig mask, if it names one, from the recording.

        A recording carries its calibration's rig mask as the attachment the calibration names
        (``rig-mask.png``, :data:`hal.recording.writer.RIG_MASK_ATTACHMENT`): its bytes are
        written once to ``cache_dir`` (default :func:`rig_mask_cache_dir`) as ``SHA256.png`` and
        the calibration names that file, so its :meth:`~hal.calibration.Calibration.fingerprint`
        (which hashes the mask's contents) is the recorded calibration's. A recording written
        before masks were attached names the file's absolute path: used as it is when the file
        is there.

        Raises
        ------
        CalibrationError
            The attachment does not load, or its rig mask is neither attached nor a file here,
            or is not a mask of the calibration's size: one line naming it. The frames, IMU and
            GPS stay readable.
        """
        from hal.calibration import Calibration
        from hal.errors import CalibrationError

        text = self.calibration_toml
        if text is None:
            return None
        source = f"session {self.path}: calibration attachment"
        calib = Calibration.loads(text, source=source)
        mirror = calib.mirror
        if mirror is None or mirror.rig_mask is None:
            return calib
        name = tomllib.loads(text)["mirror"]["rig_mask"]  # as written (loads resolved it)
        data = self.attachments.get(name)
        if data is not None:
            try:
                path = _cached_mask(data, cache_dir)
            except OSError as exc:
                raise CalibrationError(
                    f"{source}: key 'mirror.rig_mask': cannot write the attached {name} to "
                    f"the cache: {exc.strerror or exc}"
                ) from None
            calib = calib.with_mirror(replace(mirror, rig_mask=str(path)))
        elif not (os.path.isabs(name) and os.path.isfile(name)):
            raise CalibrationError(
                f"{source}: key 'mirror.rig_mask': the rig mask {name} is not attached to "
                "the recording (nor a file here): give the calibration with its mask"
            )
        try:
            calib.mirror.rig_scene(calib.size)
        except ValueError as exc:
            raise CalibrationError(f"{source}: key 'mirror.rig_mask': {exc}") from None
        return calib

    @property
    def device(self) -> dict | None:
        """The device description (``device.json``), or None."""
        data = self.attachments.get("device.json")
        return None if data is None else json.loads(data)

    def close(self) -> None:
        """Close the file; safe to call twice."""
        fd, self._fd = getattr(self, "_fd", -1), -1
        if fd >= 0:
            os.close(fd)

    def __enter__(self) -> SessionReader:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "complete" if self.complete else "cut"
        return f"<SessionReader {str(self.path)!r} {state} {len(self._chunks)} chunks>"

    # ---------------------------------------------------------------- first pass
    def _scan(self) -> None:
        """Walk the record headers: chunk offsets and times, attachments, metadata, footer."""
        pos = len(_MAGIC)
        while True:
            if pos == self._size:
                self._damage = _DamageError(
                    pos,
                    "ends without the MCAP summary and footer: the recording was cut "
                    "(crash, power loss, full disk)",
                )
                return
            head = self._pread(_RECORD_HEAD.size, pos)
            if len(head) < _RECORD_HEAD.size:
                self._damage = _DamageError(pos, "ends inside a record header (file truncated)")
                return
            opcode, length = _RECORD_HEAD.unpack(head)
            if opcode not in _KNOWN_OPCODES and opcode < 0x80:  # 0x80+: user records, skipped
                self._damage = _DamageError(
                    pos, f"unknown record opcode 0x{opcode:02x} (corrupted)"
                )
                return
            name = Opcode(opcode).name if opcode in _KNOWN_OPCODES else f"user 0x{opcode:02x}"
            body_at = pos + _RECORD_HEAD.size
            if body_at + length > self._size:
                self._damage = _DamageError(
                    pos,
                    f"{name} record of {length} bytes runs past the end of the file "
                    f"({self._size - body_at} bytes left: file truncated or length corrupted)",
                )
                return
            try:
                if opcode == Opcode.CHUNK:
                    if length < _CHUNK_TIMES.size:
                        raise ValueError("chunk record too short")
                    start, _end = _CHUNK_TIMES.unpack(self._pread(_CHUNK_TIMES.size, body_at))
                    self._chunks.append(_ChunkRef(pos, length, start))
                elif opcode == Opcode.ATTACHMENT:
                    self._read_attachment(self._pread(length, body_at))
                elif opcode == Opcode.METADATA:
                    meta = Metadata.read(_stream(self._pread(length, body_at)))
                    self.metadata[meta.name] = dict(meta.metadata)
                elif opcode == Opcode.SCHEMA:
                    schema = Schema.read(_stream(self._pread(length, body_at)))
                    self._schemas.setdefault(schema.id, schema)
                elif opcode == Opcode.CHANNEL:
                    channel = Channel.read(_stream(self._pread(length, body_at)))
                    self._channels.setdefault(channel.id, channel)
                elif opcode == Opcode.FOOTER:
                    end = body_at + length
                    if self._pread(len(_MAGIC), end) != _MAGIC or end + len(_MAGIC) != self._size:
                        raise ValueError("footer not followed by the closing magic bytes")
                    self.complete = True
                    return
            except _DamageError as exc:
                self._damage = exc
                return
            except Exception as exc:  # any parse failure of a record is damage, not a crash
                self._damage = _DamageError(pos, f"malformed {name} record ({exc})")
                return
            pos = body_at + length

    def _read_attachment(self, body: bytes) -> None:
        attachment = Attachment.read(_stream(body))
        crc = struct.unpack_from("<I", body, len(body) - 4)[0]
        if crc != 0 and crc != zlib.crc32(body[:-4]):
            raise ValueError(f"attachment {attachment.name!r}: CRC mismatch")
        self.attachments[attachment.name] = attachment.data

    # ---------------------------------------------------------------- second pass
    def _read_chunk(self, ref: _ChunkRef) -> list:
        body = self._pread(ref.length, ref.offset + _RECORD_HEAD.size)
        if len(body) != ref.length:
            raise _DamageError(
                ref.offset, "chunk shorter than its length (file changed while read)"
            )
        try:
            chunk = Chunk.read(_stream(body))
            records = breakup_chunk(chunk, validate_crc=True)
        except Exception as exc:  # CRC mismatch, zstd error, short or malformed record
            raise _DamageError(ref.offset, f"corrupted chunk ({exc})") from None
        for record in records:
            if isinstance(record, Message) and not (
                chunk.message_start_time <= record.log_time <= chunk.message_end_time
            ):
                raise _DamageError(ref.offset, "corrupted chunk (its time range misses a message)")
        return records

    def _message(
        self,
        record: Message,
        ref: _ChunkRef,
        channels: dict[int, Channel],
        schemas: dict[int, Schema],
        wanted: frozenset[str] | None,
        decode: bool,
        decoders: dict[int, Callable[[bytes], Any]],
        factory: DecoderFactory,
        clocks: dict[int, ClockMap | None],
    ) -> SessionMessage | None:
        channel = channels.get(record.channel_id)
        if channel is None:
            raise _DamageError(ref.offset, f"message on unknown channel {record.channel_id}")
        if wanted is not None and channel.topic not in wanted:
            return None
        schema = schemas.get(channel.schema_id)
        value = None
        if decode:
            try:
                decoder = decoders.get(channel.id)
                if decoder is None:
                    decoder = _decoder(channel, schema, factory)
                    decoders[channel.id] = decoder
                value = decoder(record.data)
            except Exception as exc:
                raise _DamageError(
                    ref.offset, f"message on {channel.topic} does not decode ({exc})"
                ) from None
        try:
            device_time = _device_time(channel, record.publish_time, clocks)
        except ValueError as exc:
            raise _DamageError(ref.offset, f"channel {channel.topic}: {exc}") from None
        return SessionMessage(
            topic=channel.topic,
            schema="" if schema is None else schema.name,
            log_time=record.log_time,
            publish_time=record.publish_time,
            sequence=record.sequence,
            device_time=device_time,
            message=value,
            data=record.data,
        )

    # ---------------------------------------------------------------- helpers
    def _pread(self, n: int, offset: int) -> bytes:
        return os.pread(self._fd, n, offset)

    def _error(self, damage: _DamageError, count: int | None = None) -> RecordingError:
        read = "" if count is None else f"; the {count} messages before it were read"
        return RecordingError(
            f"session {self.path}: {damage.reason} at byte {damage.offset} of {self._size}{read}"
        )


def rig_mask_cache_dir(env: Mapping[str, str] | None = None) -> Path:
    """Where recorded rig masks are written: ``$CACHE_DIRECTORY`` (systemd's) or
    ``$XDG_CACHE_HOME/omnihelm`` (``~/.cache/omnihelm``), folder ``rig-masks``."""
    env = os.environ if env is None else env
    if env.get("CACHE_DIRECTORY"):
        base = Path(env["CACHE_DIRECTORY"].split(":")[0])
    else:
        home = env.get("HOME", "/tmp")
        base = Path(env.get("XDG_CACHE_HOME") or Path(home) / ".cache") / "omnihelm"
    return base / "rig-masks"


def _cached_mask(data: bytes, cache_dir: str | os.PathLike | None) -> Path:
    """The file of a recorded mask's bytes in the cache, named by their SHA-256 (written
    atomically when it is not there with these bytes)."""
    folder = Path(cache_dir) if cache_dir is not None else rig_mask_cache_dir()
    path = folder / f"{hashlib.sha256(data).hexdigest()}.png"
    try:
        if path.read_bytes() == data:
            return path
    except OSError:
        pass
    folder.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=folder)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _stream(body: bytes) -> ReadDataStream:
    return ReadDataStream(io.BytesIO(body))


def _device_time(
    channel: Channel, publish_time: int, clocks: dict[int, ClockMap | None]
) -> int | None:
    """The device time of a message: format 2 maps its stamp back; format 1 (and files without a
    version) kept it as the stamp where ``omnihelm.device_clock`` is "true"."""
    meta = channel.metadata
    if CLOCK_KEY in meta:
        if channel.id not in clocks:
            clocks[channel.id] = ClockMap.from_metadata(meta)
        clock = clocks[channel.id]
        return None if clock is None else clock.to_device(publish_time)
    return publish_time if meta.get(sch.DEVICE_CLOCK_KEY_V1) == "true" else None


def _decoder(channel: Channel, schema: Schema | None, factory: DecoderFactory) -> Callable:
    if channel.message_encoding == MessageEncoding.JSON:
        return json.loads
    decoder = factory.decoder_for(channel.message_encoding, schema)
    if decoder is None:
        raise ValueError(
            f"no decoder for encoding {channel.message_encoding!r} "
            f"(schema {schema.name if schema else None!r})"
        )
    return decoder

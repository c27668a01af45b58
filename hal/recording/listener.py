"""What a :class:`hal.recording.SessionWriter` writes, shown to a listener as the file gets it.

The writer's registrations (``_channel``) and messages (``_add``) go to mcap's Writer; with a
listener, :class:`Tee` stands in front of it and shows each schema'd channel and each message to
the listener too (the same bytes, log and publish times); :class:`NoFile` is the file and the
Writer of a writer without a file (``path=None``: only the listener sees the session).
"""

from __future__ import annotations

from typing import Any, Protocol


class RecordingListener(Protocol):
    """Sees what a :class:`SessionWriter` writes, as the file holds it (the live view).

    Called from the writer's thread: it must return at once (queue, never wait).
    """

    def on_channel(
        self,
        channel_id: int,
        topic: str,
        message_encoding: str,
        schema_name: str,
        schema_encoding: str,
        schema_data: bytes,
        metadata: dict[str, str],
    ) -> None:
        """A new channel (``message_encoding`` ``cdr`` or ``json``; ``schema_encoding``
        ``ros2msg`` or ``jsonschema``)."""

    def on_message(self, channel_id: int, log_time: int, publish_time: int, data: bytes) -> None:
        """One message (times in ns) on a channel given before."""


class Tee:
    """mcap's Writer as :class:`SessionWriter` drives it, every channel and message shown to a
    listener too: the writer's registrations (``_channel``) and messages (``_add``) pass here."""

    def __init__(self, writer: Any, listener: RecordingListener) -> None:
        self._writer = writer
        self._listener = listener
        self._schemas: dict[int, tuple[str, str, bytes]] = {}

    def __getattr__(self, name: str) -> Any:  # start, add_metadata, flush, finish...
        return getattr(self._writer, name)

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema_id = self._writer.register_schema(name, encoding, data)
        self._schemas[schema_id] = (name, encoding, bytes(data))
        return schema_id

    def register_channel(
        self, topic: str, message_encoding: str, schema_id: int, metadata: dict | None = None
    ) -> int:
        channel_id = self._writer.register_channel(topic, message_encoding, schema_id, metadata)
        name, encoding, data = self._schemas[schema_id]
        self._listener.on_channel(
            channel_id, topic, message_encoding, name, encoding, data, dict(metadata or {})
        )
        return channel_id

    def add_message(
        self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0
    ) -> None:
        self._writer.add_message(
            channel_id=channel_id,
            log_time=log_time,
            data=data,
            publish_time=publish_time,
            sequence=sequence,
        )
        self._listener.on_message(channel_id, log_time, publish_time, data)


class NoFile:
    """The file and mcap Writer of a writer with ``path=None``: nothing is kept (ids counted)."""

    def __init__(self) -> None:
        self._schemas = 0
        self._channels = 0

    def register_schema(self, *_: Any) -> int:
        self._schemas += 1
        return self._schemas

    def register_channel(self, *_: Any) -> int:
        self._channels += 1
        return self._channels

    def _nothing(self, *_: Any, **__: Any) -> None:
        return None

    start = add_metadata = add_attachment = add_message = finish = _nothing
    write = flush = sync = truncate_to = close = _nothing

    def tell(self) -> int:
        return 0

"""The live view: the recording's channels served over the Foxglove WebSocket protocol.

``omnihelm run --live [HOST:]PORT`` (``[live] listen``) starts a Foxglove WebSocket server
(``foxglove-sdk``, the ``live`` extra) and hooks :class:`LiveView` into the session writer as its
:class:`hal.recording.writer.RecordingListener`: every channel the recording registers (topic,
schema, encodings, metadata) is advertised, every message is sent with the same bytes and log
time, so what Foxglove shows live is what a recording holds. Without ``--record`` the writer has
no file and only feeds the live view.

Never slowing the pipeline: the writer's thread only appends to a bounded queue per channel (the
oldest dropped when full, counted per topic) and returns; one sender thread hands the messages to
the SDK, whose server keeps at most ``[live] client_backlog`` messages per client (the oldest
dropped: a slow link loses data, it never holds the sender). Images go first: at most
``[live] max_image_hz`` per second and image topic (the rest are skipped before they are even
encoded when there is no file), none while no client subscribes to them, and their queues are
``[live] image_queue`` short.

The protocol has no authentication: the server binds ``127.0.0.1`` unless a host is given, and
says so in a warning when it is not a loopback address (docs/live.md: watch through ``ssh -L``).
"""

from __future__ import annotations

import collections
import json
import logging
import re
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from device.listen_address import is_loopback, split_listen
from device.recorder import TOPIC_FLOOR, TOPIC_LAYOUT, TOPIC_PLACE
from hal.recording.schemas import TOPIC_IMAGE

log = logging.getLogger(__name__)

INSTALL_HINT = "pip install 'omnihelm[live]'"
#: schemas whose messages are images (the big ones: throttled and dropped first)
IMAGE_SCHEMAS = frozenset(
    {
        "sensor_msgs/msg/CompressedImage",
        "sensor_msgs/msg/Image",
        "foxglove.CompressedImage",
        "foxglove.RawImage",
    }
)
#: topics whose last message is the session's state until the next one (the place, the layout, its
#: floor: each sent only when it changes): a client that subscribes later gets the last one at once
#: (ROS's latched topics), not an empty panel until the wearer's next change
LATCHED_TOPICS = frozenset({TOPIC_PLACE, TOPIC_LAYOUT, TOPIC_FLOOR})
_UNKNOWN_CHANNEL = re.compile(r"[Uu]nknown channel(?: ID)?:\s*(\d+)")


@dataclass
class _Channel:
    topic: str
    image: bool
    queue: collections.deque
    fox: Any = None  # the SDK's channel, made by the sender thread
    last: tuple[int, bytes] | None = None  # a latched topic's last message (log time, data)


class ChannelQueues:
    """A bounded queue per channel (the oldest dropped when full, counted per topic) and the
    oldest message over all of them first (the recording's order). Not locked: the caller's."""

    def __init__(self) -> None:
        self.channels: dict[int, _Channel] = {}
        #: messages dropped by a full queue, per topic
        self.dropped: collections.Counter[str] = collections.Counter()
        self._seq = 0

    def add(self, channel_id: int, topic: str, image: bool, size: int) -> _Channel:
        channel = _Channel(topic, image, collections.deque(maxlen=int(size)))
        self.channels[channel_id] = channel
        return channel

    def put(self, channel_id: int, log_time: int, data: bytes) -> None:
        channel = self.channels[channel_id]
        if channel.topic in LATCHED_TOPICS:
            channel.last = (log_time, data)
        if len(channel.queue) == channel.queue.maxlen:
            self.dropped[channel.topic] += 1  # the deque drops its oldest
        self._seq += 1
        channel.queue.append((self._seq, log_time, data))

    def __bool__(self) -> bool:
        return any(c.queue for c in self.channels.values())

    def pop(self) -> tuple[_Channel, int, bytes] | None:
        """The oldest queued message over all channels: (channel, log time, data)."""
        heads = [c for c in self.channels.values() if c.queue]
        if not heads:
            return None
        channel = min(heads, key=lambda c: c.queue[0][0])
        _, log_time, data = channel.queue.popleft()
        return channel, log_time, data


class LiveView:
    """A Foxglove WebSocket server fed by the session writer (a ``RecordingListener``).

    Parameters
    ----------
    listen
        ``[HOST:]PORT`` (:func:`device.listen_address.parse_listen`); port 0: any free port
        (:attr:`port` says which).
    max_image_hz
        Images per second and image topic at most (the others are skipped, counted).
    image_queue, queue
        Messages waiting per image topic / per other topic before the oldest is dropped.
    client_backlog
        Messages the SDK's server buffers per client (the oldest dropped when a link is slow).
    clock
        Monotonic seconds, for the image rate (tests inject one).

    Raises
    ------
    ValueError
        ``listen`` is not ``[HOST:]PORT``; foxglove-sdk is missing (the install line); the
        server cannot listen there (address in use, not this machine's).
    """

    def __init__(
        self,
        listen: str,
        *,
        max_image_hz: float = 5.0,
        image_queue: int = 2,
        queue: int = 1000,
        client_backlog: int = 256,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        host, port = split_listen(listen)
        try:
            import foxglove
        except ImportError:
            raise ValueError(
                f"live view ({listen}): foxglove-sdk is not installed; {INSTALL_HINT}"
            ) from None
        self._foxglove = foxglove
        self._period = 1.0 / float(max_image_hz)
        self._sizes = (int(image_queue), int(queue))
        self._clock = clock
        self._context = foxglove.Context()
        self._lock = threading.Lock()
        self._wake = threading.Condition(self._lock)
        self._queues = ChannelQueues()
        self._subscribed: collections.Counter[int] = collections.Counter()  # SDK channel id
        try:
            self._server = foxglove.start_server(
                name="omnihelm",
                host=host,
                port=port,
                context=self._context,
                server_listener=_Subscriptions(self),
                message_backlog_size=int(client_backlog),
            )
        except Exception as exc:  # the SDK raises its own error types (address in use...)
            raise ValueError(f"live view: cannot listen on {listen}: {exc}") from None
        self.host = host
        #: the port served (the one asked for, or the free one picked for port 0)
        self.port = int(self._server.port)
        if not is_loopback(host):
            log.warning(
                "live view on %s:%d: the Foxglove WebSocket protocol has no authentication, "
                "anyone who reaches this address sees the camera; prefer 127.0.0.1 and an SSH "
                "tunnel (docs/live.md)",
                host,
                self.port,
            )
        else:
            log.info("live view on ws://%s:%d (Foxglove WebSocket)", host, self.port)
        self._channels = self._queues.channels
        self._new: list[tuple[int, tuple]] = []  # channels the sender still has to create
        self._last_image: dict[str, float] = {}
        self._closing = False
        self._busy = False  # the sender holds a message outside the lock
        #: CPU seconds of the sender thread, once closed
        self.sender_cpu_s = 0.0
        #: what the SDK refused (an advertisement, a message), counted and logged
        self.errors = 0
        #: messages handed to the SDK for its subscribed clients, per topic
        self.sent: collections.Counter[str] = collections.Counter()
        #: messages no client subscribed to when their turn came, per topic
        self.unwatched: collections.Counter[str] = collections.Counter()
        #: messages dropped by a full queue (the sender behind), per topic
        self.dropped = self._queues.dropped
        #: messages not made or not queued: images beyond the rate limit, topics no client
        #: subscribes to (:meth:`wants`), per topic
        self.skipped: collections.Counter[str] = collections.Counter()
        self._sender = threading.Thread(target=self._send_loop, name="live-sender", daemon=True)
        self._sender.start()

    # ------------------------------------------------------------ RecordingListener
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
        """A channel of the recording: advertised by the sender thread."""
        image = schema_name in IMAGE_SCHEMAS
        size = self._sizes[0] if image else self._sizes[1]
        spec = (topic, message_encoding, schema_name, schema_encoding, schema_data, metadata)
        with self._wake:
            self._queues.add(channel_id, topic, image, size)
            self._new.append((channel_id, spec))
            self._wake.notify()

    def on_message(self, channel_id: int, log_time: int, publish_time: int, data: bytes) -> None:
        """Queue one message (never waits; an image beyond the rate limit is skipped)."""
        channel = self._channels[channel_id]
        if channel.image:
            if not self.image_due(channel.topic):
                self.skipped[channel.topic] += 1
                return
            self._last_image[channel.topic] = self._clock()
        with self._wake:
            self._queues.put(channel_id, log_time, data)
            self._wake.notify()

    def image_due(self, topic: str) -> bool:
        """True when an image on ``topic`` now would be sent: a client subscribes to it (or it is
        not advertised yet) and the last one is at least ``1 / max_image_hz`` old."""
        last = self._last_image.get(topic)
        if last is not None and self._clock() - last < self._period:
            return False
        return self._watched(topic)

    def _watched(self, topic: str) -> bool:
        """A client subscribes to ``topic``, or it is not advertised yet (its first message)."""
        foxes = [c.fox for c in self._channels.values() if c.topic == topic]
        return not foxes or any(f is None or f.has_sinks() for f in foxes)

    def wants(self, topic: str) -> bool:
        """Whether a message on ``topic`` is worth making now, asked before it is encoded when
        there is no file (:class:`device.recorder.ResultsRecorder`): an image when
        :meth:`image_due`, another topic while a client subscribes to it; a False is counted in
        :attr:`skipped`."""
        is_image = any(c.image for c in self._channels.values() if c.topic == topic)
        due = self.image_due(topic) if is_image or topic == TOPIC_IMAGE else self._watched(topic)
        if not due:
            self.skipped[topic] += 1
        return due

    # ------------------------------------------------------------ the sender
    def _send_loop(self) -> None:
        try:
            self._send_all()
        finally:
            self.sender_cpu_s = time.thread_time()  # this thread's CPU (the bench reports it)

    def _send_all(self) -> None:
        while True:
            with self._wake:
                while not self._closing and not self._new and not self._queues:
                    self._wake.wait()
                if self._closing:
                    return
                new, self._new = self._new, []
                item = None if new else self._queues.pop()
                self._busy = True
            try:  # outside the lock: the writer never waits for the SDK
                for channel_id, spec in new:
                    self._advertise(channel_id, *spec)
                if item is not None:
                    channel, log_time, data = item
                    if channel.fox is not None and channel.fox.has_sinks():
                        self.sent[channel.topic] += 1  # counted first: a client may be quicker
                        channel.fox.log(data, log_time=log_time)
                    else:  # no client subscribes: the SDK would drop it
                        self.unwatched[channel.topic] += 1
            except Exception as exc:  # the live view is a window on the run, never its end
                self.errors += 1
                if self.errors in (1, 10, 100) or self.errors % 1000 == 0:
                    log.warning("live view: %s (%d so far)", exc, self.errors)
            with self._wake:
                self._busy = False
                if not self._queues and not self._new:
                    self._wake.notify_all()  # drained: for wait_drained

    def wait_drained(self, timeout: float) -> bool:
        """Wait until every message queued so far is handed to the SDK (the end of a run: a
        test's or the bench's client then waits for them); False after ``timeout`` seconds."""
        with self._wake:
            return self._wake.wait_for(
                lambda: not self._queues and not self._new and not self._busy, timeout
            )

    def _advertise(
        self,
        channel_id: int,
        topic: str,
        message_encoding: str,
        schema_name: str,
        schema_encoding: str,
        schema_data: bytes,
        metadata: dict[str, str],
    ) -> None:
        fox = self._foxglove
        schema = fox.Schema(name=schema_name, encoding=schema_encoding, data=schema_data)
        channel = fox.Channel(
            topic,
            message_encoding=message_encoding,
            schema=schema,
            context=self._context,
            metadata=metadata,
        )
        with self._wake:
            self._channels[channel_id].fox = channel
            self._wake.notify_all()

    # ------------------------------------------------------------ clients
    def _on_subscribe(self, fox_id: int, topic: str, delta: int) -> None:
        with self._wake:
            self._subscribed[fox_id] += delta
            if delta > 0:  # a latched topic's last message again, for the new client
                for channel_id, channel in self._channels.items():
                    if channel.last is not None and channel.fox is not None:
                        if channel.fox.id() == fox_id:
                            self._queues.put(channel_id, *channel.last)
            self._wake.notify_all()
        log.info("live view: %s %s", "subscribed" if delta > 0 else "unsubscribed", topic)

    def wait_subscribed(self, timeout: float) -> bool:
        """Wait until every channel made so far is advertised and has a subscriber (a client
        connected: the bench's, a test's); False after ``timeout`` seconds."""

        def all_subscribed() -> bool:
            return all(
                c.fox is not None and self._subscribed[c.fox.id()] > 0
                for c in self._channels.values()
            )

        with self._wake:
            return self._wake.wait_for(all_subscribed, timeout)

    # ------------------------------------------------------------ life cycle
    def summary(self) -> str:
        """One line: where it served, what it sent, skipped and dropped."""
        dropped = ", ".join(f"{t} {n}" for t, n in sorted(self.dropped.items())) or "none"
        return (
            f"served on ws://{self.host}:{self.port}: {sum(self.sent.values())} messages sent, "
            f"{sum(self.skipped.values())} images skipped (rate, no subscriber), "
            f"dropped (link behind): {dropped}"
        )

    def close(self) -> None:
        """Stop the sender and the server (what is still queued is not sent); safe twice."""
        with self._wake:
            if self._closing:
                return
            self._closing = True
            self._wake.notify()
        self._sender.join(timeout=5.0)
        for channel in self._channels.values():
            if channel.fox is not None:
                channel.fox.close()
        self._server.stop()

    def __enter__(self) -> LiveView:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()


class _Subscriptions:
    """The SDK's server listener: who subscribes to what (called from the server's thread)."""

    def __init__(self, view: LiveView) -> None:
        self._view = view

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self._view._on_subscribe(channel.id, channel.topic, +1)

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        self._view._on_subscribe(channel.id, channel.topic, -1)


def open_live(config: Any) -> LiveView | None:
    """The live view of ``[live]`` (:class:`device.config.LiveConfig`), or None when it is off."""
    if config.listen is None:
        return None
    return LiveView(
        config.listen,
        max_image_hz=config.max_image_hz,
        image_queue=config.image_queue,
        queue=config.queue,
        client_backlog=config.client_backlog,
    )


class LiveClient:
    """A Foxglove WebSocket client on its own thread: subscribes to every channel advertised and
    counts (or keeps) the messages (``omnihelm bench --live``, the tests). Needs ``websockets``.

    Parameters
    ----------
    url
        ``ws://HOST:PORT``.
    keep
        Keep every message (``messages``: (channel id, log time ns, payload bytes)); False:
        only count them (``count``, ``bytes``).
    timeout
        Seconds to wait for the connection.

    Attributes
    ----------
    channels
        Channel id -> the advertisement (``topic``, ``encoding``, ``schemaName``, ``schema``,
        ``schemaEncoding``, ``metadata``), as the server sent it.
    """

    #: what it offers: the SDK's server (0.30) speaks ``foxglove.sdk.v1``, the successor of
    #: ``foxglove.websocket.v1`` (the same messages); the server picks
    SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")

    def __init__(self, url: str, *, keep: bool = True, timeout: float = 10.0) -> None:
        try:
            from websockets.sync.client import connect
        except ImportError:
            raise ValueError(
                "the live view's client needs websockets: pip install 'omnihelm[test]'"
            ) from None
        self.channels: dict[int, dict[str, Any]] = {}
        self.messages: list[tuple[int, int, bytes]] = []
        self.count = 0
        self.bytes = 0
        self.error: BaseException | None = None
        #: CPU seconds of the client's thread, once closed
        self.cpu_s = 0.0
        #: the server's status messages (warnings, errors), as sent
        self.status: list[dict[str, Any]] = []
        self._keep = keep
        self._changed = threading.Condition()
        connection = connect(
            url, subprotocols=list(self.SUBPROTOCOLS), open_timeout=timeout, max_size=None
        )
        self._ws = connection.__enter__()  # websockets 17: a connection is a context manager
        self.server_info = json.loads(self._ws.recv(timeout=timeout))  # the server's first word
        self._thread = threading.Thread(target=self._run, name="live-client", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        import struct

        from websockets.exceptions import ConnectionClosed

        retries: collections.Counter[int] = collections.Counter()
        try:
            while True:
                frame = self._ws.recv()
                if isinstance(frame, str):
                    message = json.loads(frame)
                    if message.get("op") == "status":
                        self.status.append(message)
                    if message.get("op") == "status" and message.get("level") == 2:
                        # the server may refuse a subscription that crossed the channel's own
                        # advertisement (seen with foxglove-sdk 0.30): ask again, up to 5 times
                        found = _UNKNOWN_CHANNEL.search(str(message.get("message", "")))
                        i = int(found.group(1)) if found else -1
                        retries[i] += 1
                        if i in self.channels and retries[i] <= 5:
                            sub = {"op": "subscribe", "subscriptions": [{"id": i, "channelId": i}]}
                            self._ws.send(json.dumps(sub))
                    if message.get("op") == "advertise":
                        subscriptions = []
                        with self._changed:
                            for channel in message["channels"]:
                                self.channels[int(channel["id"])] = channel
                                subscriptions.append(
                                    {"id": channel["id"], "channelId": channel["id"]}
                                )
                            self._changed.notify_all()
                        # subscription id = channel id: a message names its channel
                        self._ws.send(
                            json.dumps({"op": "subscribe", "subscriptions": subscriptions})
                        )
                elif frame[:1] == b"\x01":  # MessageData: opcode, subscription u32, log time u64
                    sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
                    with self._changed:
                        self.count += 1
                        self.bytes += len(frame) - 13
                        if self._keep:
                            self.messages.append((sub_id, log_time, bytes(frame[13:])))
                        self._changed.notify_all()
        except ConnectionClosed:
            pass
        except Exception as exc:  # kept for the caller: a protocol error fails its wait
            self.error = exc
        finally:
            self.cpu_s = time.thread_time()
            with self._changed:
                self._changed.notify_all()

    def wait(self, predicate: Callable[[LiveClient], bool], timeout: float) -> bool:
        """Wait until ``predicate(self)`` holds (checked on each message); False on timeout."""
        with self._changed:
            return self._changed.wait_for(lambda: predicate(self), timeout)

    def close(self) -> None:
        self._ws.__exit__(None, None, None)
        self._thread.join(timeout=5.0)

    def __enter__(self) -> LiveClient:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

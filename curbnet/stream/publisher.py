"""MQTT publishing that never makes the detector wait: a bounded drop-oldest queue and paho's own loop.

`MqttPublisher.publish(topic, payload)` only appends to a deque (maxlen = queue_size; when full
the oldest message goes and is counted in `dropped`). A sender thread hands messages to paho,
at most `max_inflight` unacknowledged at a time, and only while connected; paho's network thread
(`loop_start`) keeps the connection, reconnects with exponential backoff (reconnect_delay_set)
and re-sends unacknowledged QoS 1 messages after a reconnect. So the messages held are bounded
by queue_size + max_inflight, whatever the broker does.

paho-mqtt 2.x: the client is always built with CallbackAPIVersion.VERSION2, or it silently takes
the old callback signatures.
"""
from __future__ import annotations

import collections
import logging
import threading
import time
import uuid
from dataclasses import dataclass

from ..config import require
from ..errors import CurbnetInputError

log = logging.getLogger(__name__)


@dataclass
class PublisherConfig:
    queue_size: int = 1000          # messages waiting for the broker; beyond it the oldest are dropped
    max_inflight: int = 20          # messages handed to paho and not yet acknowledged (QoS 1)
    qos: int = 1
    keepalive_s: int = 10           # s, MQTT keepalive: a dead broker is noticed within ~1.5x this
    reconnect_min_s: float = 0.1    # s, first reconnect delay; doubles each failed try...
    reconnect_max_s: float = 5.0    # s, ...up to this
    close_timeout_s: float = 10.0   # s, at the end of a run, wait this long for the queue to drain

    def check(self) -> None:
        require(self.queue_size >= 1 and self.max_inflight >= 1, "stream.publisher", "queue_size, max_inflight >= 1")
        require(self.qos in (0, 1, 2), "stream.publisher", "qos is 0, 1 or 2")
        require(0 < self.reconnect_min_s <= self.reconnect_max_s, "stream.publisher",
                "0 < reconnect_min_s <= reconnect_max_s (s)")
        require(self.keepalive_s >= 1 and self.close_timeout_s >= 0, "stream.publisher", "keepalive_s >= 1, close_timeout_s >= 0")


def parse_hostport(spec: str) -> tuple[str, int]:
    """"HOST:PORT" -> (host, port); CurbnetInputError naming --mqtt otherwise."""
    host, sep, port = str(spec).rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise CurbnetInputError("--mqtt", f"want HOST:PORT (e.g. 127.0.0.1:1883), got {spec!r}")
    return host.strip("[]"), int(port)


class MqttPublisher:
    """Publish to one broker from any thread without blocking; see the module doc.

    Parameters
    ----------
    host, port : the broker
    cfg : PublisherConfig
    client_id : MQTT client id (default: curbnet-<random>)
    """

    def __init__(self, host: str, port: int, cfg: PublisherConfig | None = None, client_id: str | None = None):
        import paho.mqtt.client as mqtt
        from paho.mqtt.enums import CallbackAPIVersion
        self.cfg = cfg or PublisherConfig()
        self.host, self.port = host, port
        self._queue: collections.deque = collections.deque()         # (topic, payload) waiting, oldest left
        self._cond = threading.Condition()
        self._connected = False
        self._stopping = False
        self.enqueued = self.handed = self.acked = self.dropped = 0
        self.connects = self.disconnects = 0
        self.max_queued = 0
        self.client = mqtt.Client(CallbackAPIVersion.VERSION2, client_id=client_id or f"curbnet-{uuid.uuid4().hex[:12]}",
                                  protocol=mqtt.MQTTv311, clean_session=True)
        self.client.max_inflight_messages_set(self.cfg.max_inflight)
        self.client.reconnect_delay_set(self.cfg.reconnect_min_s, self.cfg.reconnect_max_s)
        self.client.on_connect = self._on_connect
        self.client.on_disconnect = self._on_disconnect
        self.client.on_publish = self._on_publish
        self.client.connect_async(host, port, keepalive=self.cfg.keepalive_s)
        self.client.loop_start()                                      # paho's network thread: (re)connects
        self._sender = threading.Thread(target=self._send_loop, name="curbnet-mqtt-sender", daemon=True)
        self._sender.start()

    # paho callbacks (VERSION2 signatures), on paho's network thread
    def _on_connect(self, client, userdata, flags, reason_code, properties) -> None:
        with self._cond:
            if reason_code.is_failure:
                log.warning("MQTT broker %s:%d refused the connection: %s", self.host, self.port, reason_code)
                return
            self._connected = True
            self.connects += 1
            self._cond.notify_all()
        log.info("MQTT connected to %s:%d", self.host, self.port)

    def _on_disconnect(self, client, userdata, flags, reason_code, properties) -> None:
        with self._cond:
            was = self._connected
            self._connected = False
            if was:
                self.disconnects += 1
        if was and not self._stopping:
            log.warning("MQTT connection to %s:%d lost (%s): reconnecting with backoff", self.host, self.port, reason_code)

    def _on_publish(self, client, userdata, mid, reason_code, properties) -> None:
        with self._cond:
            self.acked += 1
            self._cond.notify_all()

    def publish(self, topic: str, payload: bytes) -> None:
        """Queue one message; never blocks on the network. A full queue drops its oldest message."""
        with self._cond:
            if len(self._queue) >= self.cfg.queue_size:
                self._queue.popleft()
                self.dropped += 1
            self._queue.append((topic, payload))
            self.enqueued += 1
            self.max_queued = max(self.max_queued, len(self._queue))
            self._cond.notify_all()

    def _send_loop(self) -> None:
        while True:
            with self._cond:
                # hand over only while connected and below max_inflight: paho then holds no more
                while not (self._stopping and not self._queue) and not (
                        self._connected and self._queue and self.handed - self.acked < self.cfg.max_inflight):
                    self._cond.wait(0.2)
                if self._stopping and not self._queue:
                    return
                topic, payload = self._queue.popleft()
                self.handed += 1
            self.client.publish(topic, payload, qos=self.cfg.qos)     # paho keeps it until PUBACK, re-sends after a reconnect

    @property
    def queued(self) -> int:
        """Messages waiting in the queue, plus those handed to paho and not yet acknowledged."""
        with self._cond:
            return len(self._queue) + self.handed - self.acked

    def flush(self, timeout: float) -> bool:
        """Wait up to `timeout` s until every queued message is acknowledged; True if so."""
        end = time.monotonic() + timeout
        with self._cond:
            while len(self._queue) + self.handed - self.acked > 0:
                left = end - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(min(left, 0.2))
        return True

    def stats(self) -> dict:
        """Counters for summary.json: enqueued = acked + dropped + unsent (at close)."""
        with self._cond:
            return {"broker": f"{self.host}:{self.port}", "enqueued": self.enqueued, "acked": self.acked,
                    "dropped": self.dropped, "unsent": len(self._queue) + self.handed - self.acked,
                    "max_queued": self.max_queued, "queue_size": self.cfg.queue_size,
                    "connects": self.connects, "disconnects": self.disconnects, "connected": self._connected}

    def close(self, timeout: float | None = None) -> dict:
        """Drain for up to `timeout` s (default close_timeout_s), disconnect, stop the threads; returns stats()."""
        self.flush(self.cfg.close_timeout_s if timeout is None else timeout)
        stats = self.stats()
        with self._cond:
            self._stopping = True
            self._queue.clear()                                        # what is left now stays unsent (counted above)
            self._cond.notify_all()
        self._sender.join(timeout=2.0)
        self.client.disconnect()
        self.client.loop_stop()
        return stats

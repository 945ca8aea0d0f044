"""A subscriber that collects what a run publishes, with the receive time: for the bench and the tests."""
from __future__ import annotations

import json
import threading
import time
import uuid


class Collector:
    """Subscribe to `topics` (MQTT wildcards allowed) and keep every message as (receive unix s, topic, dict).

    It re-subscribes on every (re)connect, so it follows a broker that restarts (clean session).
    """

    def __init__(self, host: str, port: int, topics: list[str] | tuple[str, ...], qos: int = 1):
        import paho.mqtt.client as mqtt
        from paho.mqtt.enums import CallbackAPIVersion
        self.topics, self.qos = tuple(topics), qos
        self.messages: list[tuple[float, str, dict]] = []
        self._cond = threading.Condition()
        self._subscribed = threading.Event()
        self.connects = 0
        self.client = mqtt.Client(CallbackAPIVersion.VERSION2, client_id=f"curbnet-sub-{uuid.uuid4().hex[:12]}",
                                  protocol=mqtt.MQTTv311, clean_session=True)
        self.client.reconnect_delay_set(0.1, 1.0)
        self.client.on_connect = self._on_connect
        self.client.on_subscribe = self._on_subscribe
        self.client.on_message = self._on_message
        self.client.connect_async(host, port, keepalive=10)
        self.client.loop_start()

    def _on_connect(self, client, userdata, flags, reason_code, properties) -> None:
        if not reason_code.is_failure:
            self.connects += 1
            self._subscribed.clear()
            client.subscribe([(t, self.qos) for t in self.topics])

    def _on_subscribe(self, client, userdata, mid, reason_codes, properties) -> None:
        self._subscribed.set()

    def _on_message(self, client, userdata, message) -> None:
        now = time.time()
        msg = json.loads(message.payload)
        with self._cond:
            self.messages.append((now, message.topic, msg))
            self._cond.notify_all()

    def wait_subscribed(self, timeout: float, connects: int = 1) -> bool:
        """Wait up to `timeout` s until subscribed on the `connects`-th connection (or a later one)."""
        end = time.monotonic() + timeout
        while self.connects < connects and time.monotonic() < end:
            time.sleep(0.02)
        return self.connects >= connects and self._subscribed.wait(max(end - time.monotonic(), 0.0))

    def wait_for(self, predicate, timeout: float) -> bool:
        """Wait up to `timeout` s until predicate(messages) holds; True if it did."""
        end = time.monotonic() + timeout
        with self._cond:
            while not predicate(self.messages):
                left = end - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(min(left, 0.2))
        return True

    def on(self, topic: str) -> list[tuple[float, dict]]:
        """(receive unix s, message) of one topic, in arrival order."""
        with self._cond:
            return [(t, m) for t, tp, m in self.messages if tp == topic]

    def close(self) -> None:
        self.client.disconnect()
        self.client.loop_stop()


def main(argv: list[str] | None = None) -> int:
    """`python -m curbnet.stream.subscriber HOST PORT OUT TOPIC... --count N --timeout S`: a subscriber in
    its own process (so it shares no interpreter lock with the publisher) for the bench. Prints
    "subscribed" once it is, then writes [receive unix s, topic, message] JSON lines to OUT when
    N messages arrived on the first topic or S seconds passed."""
    import argparse
    import sys
    p = argparse.ArgumentParser()
    p.add_argument("host")
    p.add_argument("port", type=int)
    p.add_argument("out")
    p.add_argument("topics", nargs="+")
    p.add_argument("--count", type=int, required=True)
    p.add_argument("--timeout", type=float, required=True)
    a = p.parse_args(argv)
    coll = Collector(a.host, a.port, a.topics)
    try:
        if not coll.wait_subscribed(min(10.0, a.timeout)):
            return 1
        print("subscribed", flush=True)
        coll.wait_for(lambda ms: sum(tp == a.topics[0] for _, tp, _ in ms) >= a.count, a.timeout)
    finally:
        coll.close()
    with open(a.out, "w") as fh:
        for rec in list(coll.messages):
            fh.write(json.dumps(rec) + "\n")
    sys.stdout.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Transport numbers on a broker: publish throughput, and latency from detector output to subscriber.

Latency is a message's receive time at a subscriber minus its `wall_time` (stamped when the
detector's result was turned into the message), both on this machine's clock.
"""
from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from .message import encode
from .publisher import MqttPublisher, PublisherConfig


def latency_ms(received: list[tuple[float, dict]]) -> dict[str, float]:
    """p50, p99 and max of receive - wall_time (ms) over (receive unix s, message) pairs."""
    lat = np.array([(t - m["wall_time"]) * 1e3 for t, m in received])   # (n,) ms
    if not lat.size:
        return {"n": 0}
    return {"n": int(lat.size), "p50_ms": round(float(np.percentile(lat, 50)), 3),
            "p99_ms": round(float(np.percentile(lat, 99)), 3), "max_ms": round(float(lat.max()), 3)}


class ExternalCollector:
    """curbnet.stream.subscriber in a child process: a subscriber that shares no interpreter lock
    with the publisher and detector (as a real consumer would not). `start` returns once it is
    subscribed; `result()` waits (bounded by the child's own timeout) and returns Collector.on(topic)."""

    def __init__(self, host: str, port: int, topics: list[str], count: int, timeout: float):
        self.topic = topics[0]
        self._dir = tempfile.TemporaryDirectory(prefix="curbnet-bench-")
        self.out = Path(self._dir.name) / "received.jsonl"
        self.timeout = timeout
        self.proc = subprocess.Popen([sys.executable, "-m", "curbnet.stream.subscriber", host, str(port), str(self.out),
                                      *topics, "--count", str(count), "--timeout", str(timeout)],
                                     stdout=subprocess.PIPE, text=True)
        line = self.proc.stdout.readline()                            # bounded: the child gives up after 10 s
        if line.strip() != "subscribed":
            self.proc.kill()
            raise RuntimeError(f"bench subscriber could not subscribe on {host}:{port}")

    def result(self, topic: str | None = None) -> list[tuple[float, dict]]:
        try:
            self.proc.wait(timeout=self.timeout + 15.0)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        recs = [json.loads(line) for line in self.out.read_text().splitlines()] if self.out.exists() else []
        self._dir.cleanup()
        return [(t, m) for t, tp, m in recs if tp == (topic or self.topic)]


def burst(host: str, port: int, messages: list[dict], n: int, topic: str, rate_hz: float | None = None,
          timeout: float = 60.0) -> dict:
    """Publish n messages (cycling `messages`, each restamped with frame and wall_time) through an
    MqttPublisher whose queue holds them all; a subscriber in another process receives them.

    rate_hz None: back to back, for throughput (latency then is mostly time waiting in the queue);
    a rate: paced, for latency without a backlog.
    Returns messages/s acknowledged by the broker (first publish to last PUBACK) and received
    (to the last receipt), latency percentiles of what was received, and the counts. The broker
    drops QoS 1 messages for a subscriber that falls more than its max_queued_messages (1000)
    behind: `received` < `acked` then says the subscriber, not the publisher, was the limit.
    """
    coll = ExternalCollector(host, port, [topic], n, timeout + 10.0)
    pub = MqttPublisher(host, port, PublisherConfig(queue_size=n))
    try:
        t0 = time.time()
        for i in range(n):
            if rate_hz:
                time.sleep(max(t0 + i / rate_hz - time.time(), 0.0))
            msg = dict(messages[i % len(messages)], frame=i, wall_time=time.time())
            pub.publish(topic, encode(msg))
        pub.flush(timeout)
        t_acked = time.time()                                           # the broker has taken them all
    finally:
        stats = pub.close(timeout=1.0)
    got = coll.result()
    span = (got[-1][0] - t0) if got else float("nan")
    return {"messages": n, "rate_hz": rate_hz, "acked": stats["acked"], "dropped": stats["dropped"],
            "publish_s": round(t_acked - t0, 3), "acked_per_s": round(stats["acked"] / (t_acked - t0), 1),
            "received": len(got), "received_per_s": round(len(got) / span, 1) if got else 0.0,
            "bytes_per_msg": int(np.mean([len(encode(m)) for m in messages])), **latency_ms(got)}

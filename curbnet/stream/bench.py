"""Transport numbers on a broker: publish throughput, and latency from detector output to subscriber.

Latency is a message's receive time at a subscriber minus its `wall_time` (stamped when the
detector's result was turned into the message), both on this machine's clock.
"""
from __future__ import annotations

import time

import numpy as np

from .message import encode
from .publisher import MqttPublisher, PublisherConfig
from .subscriber import Collector


def latency_ms(received: list[tuple[float, dict]]) -> dict[str, float]:
    """p50, p99 and max of receive - wall_time (ms) over (receive unix s, message) pairs."""
    lat = np.array([(t - m["wall_time"]) * 1e3 for t, m in received])   # (n,) ms
    if not lat.size:
        return {"n": 0}
    return {"n": int(lat.size), "p50_ms": round(float(np.percentile(lat, 50)), 3),
            "p99_ms": round(float(np.percentile(lat, 99)), 3), "max_ms": round(float(lat.max()), 3)}


def burst(host: str, port: int, messages: list[dict], n: int, topic: str, timeout: float = 60.0) -> dict:
    """Publish n messages (cycling `messages`, each restamped with frame and wall_time) back to back
    through an MqttPublisher whose queue holds them all; a subscriber receives them.

    Returns messages/s from the first publish to the last receipt, latency percentiles, and the
    counts received and dropped.
    """
    coll = Collector(host, port, [topic])
    try:
        if not coll.wait_subscribed(10.0):
            raise RuntimeError(f"no subscription on {host}:{port} within 10 s")
        pub = MqttPublisher(host, port, PublisherConfig(queue_size=n))
        try:
            t0 = time.time()
            for i in range(n):
                msg = dict(messages[i % len(messages)], frame=i, wall_time=time.time())
                pub.publish(topic, encode(msg))
            coll.wait_for(lambda ms: len(ms) >= n, timeout)
            got = coll.on(topic)
        finally:
            stats = pub.close(timeout=1.0)
    finally:
        coll.close()
    span = (got[-1][0] - t0) if got else float("nan")
    return {"messages": n, "received": len(got), "dropped": stats["dropped"], "seconds": round(span, 3),
            "msgs_per_s": round(len(got) / span, 1) if got else 0.0,
            "bytes_per_msg": int(np.mean([len(encode(m)) for m in messages])), **latency_ms(got)}

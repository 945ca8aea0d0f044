"""Replay at sensor rate (--realtime)."""
from __future__ import annotations

from types import SimpleNamespace


def test_paced_replay_follows_the_timestamps():
    import time

    from curbnet.stream.realtime import Paced
    scans = [SimpleNamespace(timestamp=t) for t in (10.0, 10.05, 10.10, 30.0, 30.05)]   # a 20 s gap
    t0 = time.monotonic()
    seen = [(s.timestamp, time.monotonic() - t0) for s in Paced(scans, max_wait_s=0.2)]
    assert [s for s, _ in seen] == [10.0, 10.05, 10.10, 30.0, 30.05] and len(Paced(scans)) == 5
    at = [t for _, t in seen]
    assert at[1] >= 0.045 and at[2] >= 0.095                            # not before their time
    assert 0.25 <= at[3] < 5.0 and at[4] - at[3] >= 0.045               # the gap waits only max_wait_s, then re-anchors

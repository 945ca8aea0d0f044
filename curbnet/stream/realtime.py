"""Replay a sequence at sensor rate: each scan is handed on at its timestamp, relative to the first."""
from __future__ import annotations

import time


class Paced:
    """Iterate `seq` (anything with len() and iteration over Scans) no faster than its timestamps.

    A scan whose turn has passed (the detector is slower than the sensor) goes at once; a time
    step longer than `max_wait_s` (a gap or a broken timestamp) waits only that long.
    """

    def __init__(self, seq, speed: float = 1.0, max_wait_s: float = 1.0):
        self.seq, self.speed, self.max_wait_s = seq, speed, max_wait_s

    def __len__(self) -> int:
        return len(self.seq)

    def __iter__(self):
        start = first = None
        for scan in self.seq:
            now = time.monotonic()
            if start is None:
                start, first = now, float(scan.timestamp)
            else:
                due = start + (float(scan.timestamp) - first) / self.speed    # s, monotonic clock
                wait = min(due - now, self.max_wait_s)
                if wait > 0:
                    time.sleep(wait)
                if due - now > self.max_wait_s:                                # re-anchor after a gap
                    start, first = time.monotonic(), float(scan.timestamp)
            yield scan

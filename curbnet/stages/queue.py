"""The candidate queue: the curb foot points of the last few frames, kept in the
current frame's coordinates (moved by each new ego motion) so that one fit sees a longer stretch
of curb than one scan shows."""
from __future__ import annotations

import collections

import numpy as np

from .registration import transform_points


class CandidateQueue:
    """Bounded queue of (M_i, 3) metres candidates (latest sensor frame) with (M_i,) weights."""

    def __init__(self, frames: int):
        self._items: collections.deque = collections.deque(maxlen=frames)

    def __len__(self) -> int:
        return len(self._items)

    @property
    def maxlen(self) -> int:
        """Frames kept at most."""
        return self._items.maxlen

    def clear(self) -> None:
        self._items.clear()

    def add(self, xyz: np.ndarray, weights: np.ndarray) -> None:
        """Append this frame's candidates; the oldest frame's fall out when the queue is full."""
        self._items.append((xyz, weights))

    def move(self, back: np.ndarray) -> None:
        """Carry every queued point into the new frame: `back` (4, 4) previous -> current frame."""
        for i, (xyz, w) in enumerate(self._items):
            self._items[i] = (transform_points(back, xyz), w)

    def points(self) -> tuple[np.ndarray, np.ndarray]:
        """(sum M_i, 3) metres and (sum M_i,) weights, oldest frame first, the latest last."""
        return (np.concatenate([q[0] for q in self._items]), np.concatenate([q[1] for q in self._items]))

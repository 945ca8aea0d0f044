"""Metric windows along lines (rings, or columns across the rings) for the height-step test.

Entries are points ordered line by line with their horizontal arc length s (sorted; lines lie
LINE_BREAK apart, see ring_continuity.line_arc). A window [s + lo, s + hi) of every entry is a range
of entries [E(lo), E(hi)) found by `WindowEdges`; sums over it are differences of prefix sums.
Columns across the rings are sparse, so their steps are only computed at the entries that can
fill a window (`window_rows`); subsets that hold most entries are computed whole (`DENSE`).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from .kernels import window_edges

if TYPE_CHECKING:
    from .config import FeatureConfig


DENSE = 0.8  # a subset holding more than this share of its entries is computed whole (gathers cost)


class WindowEdges:
    """Window entry indices np.searchsorted(s, s + d) along sorted arc lengths s, for entries `rows`.

    A 1e-9 m ramp makes s strictly increasing (collapsed steps repeat s); the compiled
    `kernels.window_edges` finds each query's interval from the previous one's (queries come
    sorted) and takes the ceiling of np.interp's fractional position, the left insertion
    index (it repeats np.interp's arithmetic, as the NumPy version did with np.interp itself).
    Each query is answered on its own, so the entries of a subset are exactly those of the
    whole line. Results are cached per offset d.
    """

    def __init__(self, s: np.ndarray, rows: np.ndarray | None = None, ramp: np.ndarray | None = None):
        m = s.shape[0]
        self.s = s                                              # (M,) m, sorted arc length
        # (M,) m, strictly increasing (ramp: given, from kernels.arc_tables)
        self.ramp = s + np.arange(m) * 1e-9 if ramp is None else ramp
        self.q = s if rows is None else s[rows]                 # (R,) m, the entries' arc lengths
        self._all: dict[float, np.ndarray] = {}                 # d -> (R,) int64 entries

    def restrict(self, rows: np.ndarray) -> "WindowEdges":
        """The same line's edges for entries rows only (the ramp is shared, the cache is not)."""
        out = WindowEdges.__new__(WindowEdges)
        out.s, out.ramp, out.q, out._all = self.s, self.ramp, self.s[rows], {}
        return out

    def _search(self, q: np.ndarray, d: float) -> np.ndarray:
        return window_edges(self.ramp, q, np.array([d], dtype=np.float64))[0]

    def at(self, d: float, sub: np.ndarray | None = None) -> np.ndarray:
        """(R,) int64 entry index of s + d for every entry, or (len(sub),) for entries sub of them."""
        if sub is None:
            if d not in self._all:
                self._all[d] = self._search(self.q, d)
            return self._all[d]
        if d in self._all:
            return self._all[d][sub]
        return self._search(self.q[sub], d)


def window_rows(s: np.ndarray, ramp: np.ndarray, cfg: FeatureConfig) -> np.ndarray | None:
    """(R,) entries that may hold min_side_points in both side windows; None: all.

    A column across the rings holds a point every few tenths of a metre (none beyond ~20 m), so
    most of its entries have too few neighbours for any window and their steps are 0. Exact: with
    side_near above the ramp, entry i's after window starts past i, so it holds n points only if
    entry i + n lies within the window (and likewise before i).
    """
    m, n = s.shape[0], cfg.min_side_points
    if n < 1 or cfg.side_near <= m * 1e-9:
        return None
    if m <= 2 * n:
        return np.zeros(0, dtype=np.int64)
    far = cfg.side_far + 1e-6                                   # m, with slack
    ok = np.zeros(m, dtype=bool)
    mid = s[n:m - n]                                            # (M-2n,) m
    ok[n:m - n] = (ramp[2 * n:] < mid + far) & (ramp[:m - 2 * n] >= mid - far)
    return None if ok.mean() > DENSE else np.flatnonzero(ok)


def thinned(rows: np.ndarray, m: int) -> np.ndarray | None:
    """The entries to evaluate from a thinning's rows (R,) of m entries (kernels.arc_tables: the
    first of each spacing-metre bin of sorted arc length): None, all of them, when the thinning
    would keep more than DENSE."""
    return None if rows.size / m > DENSE else rows


class SideWindows(NamedTuple):
    """The side windows [s - side_far, s - side_near) and [s + side_near, s + side_far) of Q entries."""

    b0: np.ndarray        # (Q,) int64, before window entries [b0, b1)
    b1: np.ndarray
    a0: np.ndarray        # (Q,) int64, after window entries [a0, a1)
    a1: np.ndarray
    nb: np.ndarray        # (Q,) int64, points in the before window, at least 1 (a divisor)
    na: np.ndarray        # (Q,) int64, likewise after
    # The z sums and means: None where nothing reads them (height_step.road_line_windows, whose
    # compiled step takes them from the prefix sums itself).
    zb: np.ndarray | None  # (Q,) m, z summed over the before window
    za: np.ndarray | None  # (Q,) m, likewise after
    mb: np.ndarray | None  # (Q,) m, mean z before
    ma: np.ndarray | None  # (Q,) m, mean z after
    enough: np.ndarray    # (Q,) bool, both windows hold min_side_points

    @classmethod
    def build(cls, edges: "WindowEdges", cz: np.ndarray, cfg: FeatureConfig) -> "SideWindows":
        """The windows of the entries `edges` was made for; cz (M+1,) prefix sums of z."""
        b0, b1 = edges.at(-cfg.side_far), edges.at(-cfg.side_near)
        a0, a1 = edges.at(cfg.side_near), edges.at(cfg.side_far)
        nb, na = b1 - b0, a1 - a0
        enough = (nb >= cfg.min_side_points) & (na >= cfg.min_side_points)
        nb, na = np.maximum(nb, 1), np.maximum(na, 1)
        zb, za = window_sum(cz, b0, b1), window_sum(cz, a0, a1)
        return cls(b0, b1, a0, a1, nb, na, zb, za, zb / nb, za / na, enough)

    def take(self, sub: np.ndarray | None) -> "SideWindows":
        """The windows of entries sub (positions; None: all)."""
        return self if sub is None else SideWindows(*(None if v is None else v[sub] for v in self))




def subset(mask: np.ndarray) -> np.ndarray | None:
    """Entries of a mostly-false mask, or None (all entries) when most are true."""
    return None if mask.mean() > DENSE else np.flatnonzero(mask)


def window_sum(c: np.ndarray, i0: np.ndarray, i1: np.ndarray) -> np.ndarray:
    """Sums over entries [i0, i1) from (M+1,) prefix sums c (take: twice as fast as c[i])."""
    return c.take(i1, mode="clip") - c.take(i0, mode="clip")


def column_sum(c: np.ndarray, k: int, i0: np.ndarray, i1: np.ndarray) -> np.ndarray:
    """Sums over entries [i0, i1) from column k of (M+1, K) entry-major prefix sums c.

    Gathers the two columns' entries (take on a column view would copy the whole column first)."""
    return c[i1, k] - c[i0, k]


def prefix_sums(v: np.ndarray) -> np.ndarray:
    """(M+1,) prefix sums of (M,) v, starting at 0."""
    c = np.empty(v.shape[0] + 1)
    c[0] = 0.0
    np.cumsum(v, out=c[1:])
    return c

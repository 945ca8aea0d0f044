"""Stage 4d: continuity by line agreement: a curb crossing needs neighbours that lie on one line with it.

A curb is a line on the ground that many rings and columns cross; a road bump, a car's shadow
or a pothole is a step that one line sees alone, or a blob that several see in a heap. Each
crossing (its foot, in XY) gathers the crossings within agree_m of it, from any ring or column;
it is kept when there are at least agree_min of them (itself included), at least agree_other
from other lines, and they lie on a line: the smaller principal std of their positions is at
most agree_tol (plus agree_tol_per_m per metre of range beyond agree_tol_from) while the larger
one reaches agree_extent. This replaces the old "a candidate in
the adjacent ring within 2.5 m" test, which a ring grazing a curb (no adjacent ring crosses it
within 2.5 m) always failed and a blob of noise steps always passed.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .kernels import neighbour_sums

if TYPE_CHECKING:
    from .config import FeatureConfig


def principal_stds(n: np.ndarray, sx: np.ndarray, sy: np.ndarray, sxx: np.ndarray, sxy: np.ndarray,
                   syy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(Q,) m larger and smaller principal std of point sets from their sums (count, x, y, x^2, xy, y^2).

    The eigenvalues of the 2 x 2 covariance [[a, b], [b, c]] are (a + c)/2 +- sqrt(((a - c)/2)^2 + b^2).
    """
    mx, my = sx / n, sy / n
    a, b, c = sxx / n - mx * mx, sxy / n - mx * my, syy / n - my * my
    half, root = 0.5 * (a + c), np.sqrt(0.25 * (a - c) ** 2 + b * b)
    return np.sqrt(np.maximum(half + root, 0.0)), np.sqrt(np.maximum(half - root, 0.0))


def line_agreement(xy: np.ndarray, line: np.ndarray, cfg: FeatureConfig) -> np.ndarray:
    """(P,) bool, the crossings whose neighbourhood agrees on a line (see the module docstring).

    Parameters
    ----------
    xy : (P, 2) float64 metres, sensor frame, one point per crossing (its foot)
    line : (P,) int64, the line each crossing lies on (rings and columns numbered apart)
    """
    p = xy.shape[0]
    if p == 0 or cfg.agree_m <= 0:
        return np.ones(p, dtype=bool)
    from scipy.spatial import cKDTree
    pairs = cKDTree(xy).query_pairs(cfg.agree_m, output_type="ndarray")   # (E, 2) i < j
    # Over each crossing's neighbours, itself included: count, count on other lines, x, y, x^2, xy, y^2.
    n, other, *sums = neighbour_sums(pairs, np.ascontiguousarray(xy, dtype=np.float64), np.asarray(line, np.int64))
    big, small = principal_stds(n, *sums)
    # Far crossings lie farther apart and their feet scatter more (a column's foot lies anywhere in
    # a ring gap of a metre at 25 m): the line tolerance grows with range beyond agree_tol_from.
    tol = cfg.agree_tol + cfg.agree_tol_per_m * np.maximum(np.hypot(xy[:, 0], xy[:, 1]) - cfg.agree_tol_from, 0.0)
    return (n >= cfg.agree_min) & (other >= cfg.agree_other) & (small <= tol) & (big >= cfg.agree_extent)

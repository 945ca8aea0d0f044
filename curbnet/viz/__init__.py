"""Pictures: a scan's bird's-eye view and range image (`bev`), and a run's world-frame map (`sequence_map`)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..scan import Scan
from .bev import class_legend, draw_bev, point_colors, save_bev_png, save_range_png

__all__ = ["render_scan", "save_bev_png", "save_range_png", "draw_bev", "class_legend", "point_colors"]


def render_scan(scan: Scan, out: Path, tag: str = "", curb: np.ndarray | None = None) -> list[Path]:
    """OUT/<tag><name>_bev.png and _range.png; curb truth from the labels unless given (the simulator's exact truth)."""
    from ..truth import curb_truth
    if curb is None and scan.labels is not None:
        curb = curb_truth(scan)
    stem = f"{tag}{scan.name}"
    bev, rng = Path(out) / f"{stem}_bev.png", Path(out) / f"{stem}_range.png"
    n = int(curb.sum()) if curb is not None else 0
    save_bev_png(bev, scan, curb, title=f"{stem}: classes, curb truth red ({n} points)")
    save_range_png(rng, scan, curb, title=stem)
    return [bev, rng]

"""Pictures: the bird's-eye view (classes coloured, curb highlighted, curves drawn) and range images."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..classes import COLORS, NAMES  # noqa: E402
from ..io.atomic import atomic_path  # noqa: E402
from ..scan import Scan  # noqa: E402

CURB_RGB = (1.0, 0.0, 0.0)


def _save(fig, path: str | Path, dpi: int = 110) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, bbox_inches="tight", format="png")
    plt.close(fig)


def point_colors(scan: Scan) -> np.ndarray:
    """(H, W, 3) float RGB in [0, 1]: class colours, or intensity grey without labels."""
    if scan.labels is not None:
        return COLORS[scan.labels].astype(np.float32) / 255.0
    # canonical reflectivity 0..1; scaled to the scan's 99th percentile, so dim sensors show too
    g = np.clip(scan.intensity / max(float(np.percentile(scan.intensity[scan.valid], 99)), 1e-3), 0, 1)
    return np.repeat(g[..., None], 3, axis=-1) * 0.8 + 0.2


def draw_bev(ax, scan: Scan, curb: np.ndarray | None = None, extent: float = 30.0,
             curves: Sequence[tuple[np.ndarray, str, str]] = (), title: str = "") -> None:
    """Draw a bird's-eye view on `ax`: x forward is up, y left is left.

    curves: (coefficients (3,) of y = a x^2 + b x + c, matplotlib colour, label) per curve.
    """
    m = scan.valid & (np.abs(scan.xyz[..., 0]) < extent) & (np.abs(scan.xyz[..., 1]) < extent)
    rgb = point_colors(scan)
    ax.set_facecolor("black")
    ax.scatter(-scan.xyz[..., 1][m], scan.xyz[..., 0][m], c=rgb[m], s=0.6, linewidths=0)
    if curb is not None and (curb & scan.valid).any():
        c = curb & scan.valid
        ax.scatter(-scan.xyz[..., 1][c], scan.xyz[..., 0][c], color=CURB_RGB, s=4, linewidths=0, label="curb")
    x = np.linspace(-extent, extent, 200)
    for coef, colour, label in curves:
        if coef is not None and np.all(np.isfinite(coef)):
            y = np.polyval(coef, x)
            ok = np.abs(y) < extent
            ax.plot(-y[ok], x[ok], color=colour, lw=1.5, label=label)
    ax.plot([0], [0], marker="^", color="white", ms=6)
    ax.set_xlim(-extent, extent)
    ax.set_ylim(-extent, extent)
    ax.set_aspect("equal")
    ax.set_xlabel("-y (m, right is positive)")
    ax.set_ylabel("x (m, forward)")
    if title:
        ax.set_title(title)


def class_legend(ax, ids: Sequence[int] | None = None) -> None:
    from matplotlib.patches import Patch
    ids = list(NAMES) if ids is None else ids
    handles = [Patch(color=COLORS[i] / 255.0, label=NAMES[i]) for i in ids]
    handles.append(Patch(color=CURB_RGB, label="curb"))
    ax.legend(handles=handles, loc="upper left", fontsize=6, framealpha=0.6, ncol=2)


def save_bev_png(path: str | Path, scan: Scan, curb: np.ndarray | None = None, extent: float = 30.0,
                 curves: Sequence[tuple[np.ndarray, str, str]] = (), title: str = "") -> None:
    """Write a bird's-eye PNG of one scan (classes coloured, curb points red, curves drawn)."""
    fig, ax = plt.subplots(figsize=(8, 8))
    draw_bev(ax, scan, curb, extent, curves, title or scan.name)
    class_legend(ax)
    _save(fig, path)


def save_range_png(path: str | Path, scan: Scan, curb: np.ndarray | None = None, title: str = "") -> None:
    """Write the range image, the class image and (optionally) the curb cells, one panel each."""
    rows = 3 if scan.labels is not None else 2
    fig, axes = plt.subplots(rows, 1, figsize=(18, 2.4 * rows), constrained_layout=True)
    rng = np.where(scan.valid, scan.range, np.nan)
    ax = axes[0]
    im = ax.imshow(rng, cmap="turbo", vmin=0, vmax=60, aspect="auto", interpolation="nearest")
    fig.colorbar(im, ax=ax, pad=0.01, label="range (m)")
    ax.set_title(f"{title or scan.name}: range, rows = lasers (top = highest), columns = azimuth (centre = forward)")
    ax = axes[1]
    top = max(float(np.percentile(scan.intensity[scan.valid], 99)), 1e-3) if scan.valid.any() else 1.0
    ax.imshow(np.where(scan.valid, scan.intensity, np.nan), cmap="gray", vmin=0, vmax=top, aspect="auto",
              interpolation="nearest")
    ax.set_title(f"intensity (canonical reflectivity, grey scale to the 99th percentile {top:.2f})")
    if scan.labels is not None:
        ax = axes[2]
        rgb = COLORS[scan.labels].astype(np.float32) / 255.0
        if curb is not None:
            rgb[curb & scan.valid] = CURB_RGB
        ax.imshow(rgb, aspect="auto", interpolation="nearest")
        ax.set_title("classes" + (" (curb truth red)" if curb is not None else ""))
    for ax in axes:
        ax.set_yticks([0, 16, 32, 48, 63])
    _save(fig, path)

"""A renewed curb map: the run's curb lines in the world frame (GeoJSON), compared with a previous map.

Every frame, each side's curve (the tracked one where there is a track, else the fit) is sampled
over the x range its fit rests on (clipped to 0..max_x ahead: beyond it the curve is extrapolated),
where this frame has inlier cells near (observed_m), and the samples, moved to the world frame by
the scan's pose, vote for cells of a grid. A cell
seen in `min_hits` frames is curb; the centroids of those cells, ordered along the ego's path and
split where they leave a gap, are the map's lines. Frames where a side has no fit add nothing
(a coasting track is a prediction, not an observation).

`compare_maps(new, previous)` finds where they disagree by more than `tolerance_m`, over stretches
of at least `min_change_m`, and only where both runs could see (within corridor_m of each run's
path, from its start to max_x beyond its end): a curb in
the new map with none in the previous one near it is `new`; a previous curb this run drove past
without seeing is `missing`. A moved curb shows as both. This is the paper's "renewing maps".

GeoJSON here carries world-frame metres (the poses' frame), not WGS84 longitude/latitude: the
FeatureCollection's `properties` say so (frame "world", units "m").
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from ..config import require
from ..errors import CurbnetInputError
from ..io.atomic import atomic_path

MAP_SCHEMA, MAP_VERSION = "curbnet.curbmap", 1
SIDES = ("left", "right")


@dataclass
class CurbMapConfig:
    cell_m: float = 0.5           # m, grid cell the curve samples vote for
    step_m: float = 0.25          # m, along-x sampling step of each frame's curve
    max_x: float = 20.0           # m ahead of the sensor that is mapped (the range fits are judged on)
    min_hits: int = 3             # frames a cell must be seen in to be curb
    observed_m: float = 1.0       # m, a curve sample counts only this close (in x) to one of the
                                  # frame's own inlier cells: fits bridge openings (intersections,
                                  # driveways) with queued points, the map must not
    gap_m: float = 2.0            # m, a line is split where consecutive cells lie farther apart
    tolerance_m: float = 0.3      # m, a curb farther than this from the other map's curbs has changed
    min_change_m: float = 2.0     # m, shorter stretches of change are not reported
    corridor_m: float = 15.0      # m, only curbs this close to both runs' paths are compared

    def check(self) -> None:
        require(self.cell_m > 0 and self.step_m > 0 and self.max_x > 0 and self.gap_m > 0, "stream.curb_map",
                "cell_m, step_m, max_x, gap_m > 0 m")
        require(self.observed_m > 0, "stream.curb_map", "observed_m > 0 m")
        require(int(self.min_hits) >= 1 and self.tolerance_m > 0 and self.min_change_m >= 0 and self.corridor_m > 0,
                "stream.curb_map", "min_hits >= 1, tolerance_m > 0 m, min_change_m >= 0 m, corridor_m > 0 m")


def curve_samples(coef: np.ndarray, support: np.ndarray, cfg: CurbMapConfig) -> np.ndarray:
    """(n, 2) m sensor-frame XY of y = a x^2 + b x + c over support clipped to [0, max_x]; empty if none."""
    if not (np.isfinite(coef).all() and np.isfinite(support).all()):
        return np.zeros((0, 2))
    x0, x1 = max(float(support[0]), 0.0), min(float(support[1]), cfg.max_x)
    if x1 <= x0:
        return np.zeros((0, 2))
    x = np.arange(x0, x1 + 1e-9, cfg.step_m)                       # (n,) m ahead
    return np.stack([x, np.polyval(coef, x)], axis=1)


def _near_sorted(x: np.ndarray, xs: np.ndarray, tol: float) -> np.ndarray:
    """(n,) bool: x within tol of any of the sorted (k,) xs (k >= 1)."""
    i = np.clip(np.searchsorted(xs, x), 1, len(xs) - 1) if len(xs) > 1 else np.zeros(len(x), dtype=int)
    nearest = np.minimum(np.abs(x - xs[i]), np.abs(x - xs[i - 1])) if len(xs) > 1 else np.abs(x - xs[0])
    return nearest <= tol


def _path_coords(path: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Along-path s (m), lateral distance (m) of (n, 2) points to the (P, 2) path, and its length (m).

    The path is densified to 0.25 m so its nearest vertex stands for its nearest point. Beyond the
    path's ends it runs on straight along the end tangents: s keeps growing (below 0 before the
    start, above the length past the end) and the distance is taken across that line.
    """
    if len(path) == 1 or np.allclose(path, path[0]):
        d = np.hypot(*(pts - path[0]).T)
        return np.zeros(len(pts)), d, 0.0
    seg_len = np.hypot(*np.diff(path, axis=0).T)                    # (P-1,) m
    s_vert = np.concatenate([[0.0], np.cumsum(seg_len)])            # (P,) m along the path
    s_dense = np.arange(0.0, s_vert[-1] + 1e-9, 0.25)               # (D,) m
    dense = np.stack([np.interp(s_dense, s_vert, path[:, k]) for k in (0, 1)], axis=1)   # (D, 2) m
    _, idx = cKDTree(dense).query(pts)
    tangent = np.gradient(dense, axis=0) if len(dense) > 1 else np.array([[1.0, 0.0]])   # (D, 2)
    tangent /= np.maximum(np.hypot(*tangent.T), 1e-9)[:, None]
    rel = pts - dense[idx]                                          # (n, 2) m from the nearest vertex
    along = np.einsum("ij,ij->i", rel, tangent[idx])                # m along its tangent
    across = np.abs(rel[:, 0] * tangent[idx, 1] - rel[:, 1] * tangent[idx, 0])   # m across it
    return s_dense[idx] + along, across, float(s_dense[-1])


@dataclass
class MapLine:
    side: str
    xy: np.ndarray                # (n, 2) m world, ordered along the ego's path
    hits: np.ndarray              # (n,) frames each point's cell was seen in


class CurbMap:
    """Accumulates a run's curb lines (`add`), then gives them (`lines`) and writes GeoJSON (`save`)."""

    def __init__(self, cfg: CurbMapConfig | None = None):
        self.cfg = cfg or CurbMapConfig()
        # side -> cell (i, j) -> [hits, sum x, sum y]; each frame votes once per cell
        self.cells: dict[str, dict[tuple[int, int], list[float]]] = {s: {} for s in SIDES}
        self.path: list[np.ndarray] = []                             # (2,) m world XY of the sensor
        self.frames = 0

    def add(self, scan, result) -> None:
        """Add one frame's curves (sensor frame) at the scan's pose."""
        pose = np.asarray(scan.pose, dtype=np.float64)               # (4, 4) sensor -> world
        self.path.append(pose[:2, 3].copy())
        self.frames += 1
        for side in SIDES:
            fit, tracked = getattr(result, side), getattr(result, f"{side}_tracked")
            curve = tracked if np.isfinite(tracked).all() else fit
            xy = curve_samples(curve, getattr(result, f"{side}_support"), self.cfg)   # (n, 2) m sensor
            inliers = getattr(result, f"{side}_inliers", None)        # (H, W) bool, this frame's cells on the fit
            if inliers is not None and len(xy):
                xs = np.sort(scan.xyz[inliers][:, 0].astype(np.float64))   # (k,) m, sensor frame
                xy = xy[_near_sorted(xy[:, 0], xs, self.cfg.observed_m)] if len(xs) else xy[:0]
            if not len(xy):
                continue
            world = xy @ pose[:2, :2].T + pose[:2, 3]                # (n, 2) m world (z dropped: a map in XY)
            key = np.floor(world / self.cfg.cell_m).astype(np.int64)  # (n, 2) cell index
            uniq, inv = np.unique(key, axis=0, return_inverse=True)
            inv = inv.reshape(-1)
            sums = np.zeros((len(uniq), 2))
            np.add.at(sums, inv, world)
            counts = np.bincount(inv, minlength=len(uniq))
            cells = self.cells[side]
            for k, (i, j) in enumerate(map(tuple, uniq)):
                c = cells.setdefault((int(i), int(j)), [0.0, 0.0, 0.0])
                c[0] += 1.0                                           # one vote per frame
                c[1] += sums[k, 0] / counts[k]
                c[2] += sums[k, 1] / counts[k]

    def lines(self) -> list[MapLine]:
        """The map's curb lines: cells seen in >= min_hits frames, ordered along the path, split at gaps."""
        out: list[MapLine] = []
        path = np.array(self.path) if self.path else np.zeros((1, 2))
        for side in SIDES:
            kept = [(v[1] / v[0], v[2] / v[0], v[0]) for v in self.cells[side].values() if v[0] >= self.cfg.min_hits]
            if not kept:
                continue
            arr = np.array(kept)                                      # (n, 3) world x, y, hits
            s, _, _ = _path_coords(path, arr[:, :2])
            arr = arr[np.argsort(s, kind="stable")]
            step = np.hypot(*np.diff(arr[:, :2], axis=0).T)          # (n-1,) m between neighbours
            for part in np.split(arr, np.flatnonzero(step > self.cfg.gap_m) + 1):
                if len(part) >= 2:
                    out.append(MapLine(side, part[:, :2], part[:, 2]))
        return out

    def to_geojson(self, **properties: Any) -> dict[str, Any]:
        """A GeoJSON FeatureCollection: one LineString per curb line, and the ego's path."""
        feats = [{"type": "Feature", "geometry": {"type": "LineString", "coordinates": np.round(ln.xy, 3).tolist()},
                  "properties": {"kind": "curb", "side": ln.side, "min_hits": int(ln.hits.min()),
                                 "length_m": round(_length(ln.xy), 2)}} for ln in self.lines()]
        if self.path:
            path = np.round(np.array(self.path), 3)
            geom = ({"type": "LineString", "coordinates": path.tolist()} if len(path) > 1
                    else {"type": "Point", "coordinates": path[0].tolist()})
            feats.append({"type": "Feature", "geometry": geom, "properties": {"kind": "ego_path"}})
        props = {"schema": MAP_SCHEMA, "version": MAP_VERSION, "frame": "world", "units": "m",
                 "frames": self.frames, "config": {k: getattr(self.cfg, k) for k in self.cfg.__dataclass_fields__}}
        props.update(properties)
        return {"type": "FeatureCollection", "properties": props, "features": feats}

    def save(self, path: str | Path, **properties: Any) -> dict[str, Any]:
        """Write the GeoJSON atomically; returns it."""
        gj = self.to_geojson(**properties)
        with atomic_path(path) as tmp:
            tmp.write_text(json.dumps(gj, indent=1))
        return gj


def _length(xy: np.ndarray) -> float:
    return float(np.hypot(*np.diff(xy, axis=0).T).sum()) if len(xy) > 1 else 0.0


def read_map(path: str | Path) -> dict[str, Any]:
    """A curb map GeoJSON written by `CurbMap.save`; CurbnetInputError naming the file otherwise."""
    path = Path(path)
    if not path.is_file():
        raise CurbnetInputError(path, "curb map not found")
    try:
        gj = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CurbnetInputError(path, f"not JSON ({exc})") from None
    props = gj.get("properties") if isinstance(gj, dict) else None
    if not isinstance(props, dict) or props.get("schema") != MAP_SCHEMA or gj.get("type") != "FeatureCollection":
        raise CurbnetInputError(path, f"not a curbnet curb map (a GeoJSON FeatureCollection with properties.schema {MAP_SCHEMA!r})")
    if props.get("version") != MAP_VERSION:
        raise CurbnetInputError(path, f"curb map version {props.get('version')!r}, this curbnet reads {MAP_VERSION}")
    for f in gj.get("features", []):
        coords = (f.get("geometry") or {}).get("coordinates")
        arr = np.asarray(coords, dtype=float) if coords is not None else None
        if arr is None or arr.shape[-1] != 2 or not np.isfinite(arr).all():
            raise CurbnetInputError(path, "a feature without finite [x, y] coordinates")
    return gj


def _features(gj: dict[str, Any]) -> tuple[list[tuple[str, np.ndarray]], np.ndarray]:
    """(side, (n, 2) m) curb lines and the (P, 2) m ego path of a map GeoJSON."""
    curbs, path = [], np.zeros((0, 2))
    for f in gj["features"]:
        xy = np.asarray(f["geometry"]["coordinates"], dtype=float).reshape(-1, 2)
        if f["properties"].get("kind") == "ego_path":
            path = xy
        elif f["properties"].get("kind") == "curb":
            curbs.append((f["properties"].get("side"), xy))
    return curbs, path


def _densify(xy: np.ndarray, step: float = 0.1) -> np.ndarray:
    """(m, 2) points every `step` m along the polyline (n, 2)."""
    if len(xy) < 2:
        return xy
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    t = np.arange(0.0, s[-1] + 1e-9, step)
    return np.stack([np.interp(t, s, xy[:, 0]), np.interp(t, s, xy[:, 1])], axis=1)


def _one_way(src: list[tuple[str, np.ndarray]], ref: list[tuple[str, np.ndarray]], src_path: np.ndarray,
             ref_path: np.ndarray, kind: str, cfg: CurbMapConfig) -> list[dict[str, Any]]:
    """Stretches of `src` lines farther than tolerance from every `ref` line, where both paths saw."""
    ref_pts = np.concatenate([_densify(xy) for _, xy in ref]) if ref else np.zeros((0, 2))
    tree = cKDTree(ref_pts) if len(ref_pts) else None
    out = []
    for side, xy in src:
        pts = _densify(xy, cfg.cell_m)                               # (m, 2) m world
        off = tree.query(pts)[0] if tree is not None else np.full(len(pts), np.inf)   # (m,) m to the other map
        seen = np.ones(len(pts), dtype=bool)
        for path in (src_path, ref_path):     # both runs could see it: beside the path or up to max_x ahead of its end
            if len(path) == 0:
                seen[:] = False
                continue
            s, across, length = _path_coords(path, pts)
            seen &= (s >= 0.0) & (s <= length + cfg.max_x) & (across <= cfg.corridor_m)
        changed = seen & (off > cfg.tolerance_m)
        # runs of consecutive changed points
        edges = np.diff(np.concatenate([[0], changed.astype(np.int8), [0]]))
        for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
            seg = pts[a:b]
            length = _length(seg)
            if length < cfg.min_change_m:
                continue
            worst = float(off[a:b].max())
            out.append({"kind": kind, "side": side, "length_m": round(length, 2),
                        "max_offset_m": round(worst, 3) if np.isfinite(worst) else None,
                        "start": np.round(seg[0], 2).tolist(), "end": np.round(seg[-1], 2).tolist()})
    return out


def compare_maps(new: dict[str, Any], previous: dict[str, Any], cfg: CurbMapConfig | None = None) -> list[dict[str, Any]]:
    """Where two curb maps (GeoJSON dicts) disagree: a list of change records (see the module doc).

    Each record: kind ("new" | "missing"), side, length_m, max_offset_m (m to the other map's nearest
    curb; None if it has none), start and end [x, y] m world.
    """
    cfg = cfg or CurbMapConfig()
    new_curbs, new_path = _features(new)
    old_curbs, old_path = _features(previous)
    return (_one_way(new_curbs, old_curbs, new_path, old_path, "new", cfg)
            + _one_way(old_curbs, new_curbs, old_path, new_path, "missing", cfg))

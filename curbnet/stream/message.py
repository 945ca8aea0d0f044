"""The JSON messages `curbnet stream` publishes: one per frame on PREFIX/curbs, events on PREFIX/events.

Both carry `schema` and `version`. The JSON schemas beside this module (schemas/*.json) are the
contract; README "Streaming" explains it. A consumer must ignore fields it does not know: later
producers add optional fields (extra curb segments, a per-side confidence) without a version bump.
A version bump means a field changed meaning or went away.

JSON has no NaN: "no fit" / "not tracked" is null.
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

CURBS_SCHEMA, EVENTS_SCHEMA = "curbnet.curbs", "curbnet.event"
VERSION = 1
SCHEMA_DIR = Path(__file__).resolve().parent / "schemas"
SCHEMA_FILES = {CURBS_SCHEMA: SCHEMA_DIR / "curbs.v1.schema.json", EVENTS_SCHEMA: SCHEMA_DIR / "events.v1.schema.json"}
SIDES = ("left", "right")


def _vec(a: np.ndarray) -> list[float] | None:
    """A finite array as nested lists of floats; None where any entry is NaN (no fit, not tracked)."""
    a = np.asarray(a, dtype=float)
    return a.tolist() if a.size and np.isfinite(a).all() else None


def curb_message(frame: int, scan, result, wall_time: float | None = None, **extra: Any) -> dict[str, Any]:
    """The PREFIX/curbs message of one frame (see schemas/curbs.v1.schema.json).

    Parameters
    ----------
    frame : index of the frame in the run (0, 1, ...)
    scan : the Scan (name, timestamp, pose)
    result : its CurbResult
    wall_time : unix s when the result was ready (default: now); subscribers measure latency by it
    extra : optional top-level fields (e.g. `segments` from another stage); must be JSON-ready
    """
    sides = {}
    for side in SIDES:
        inliers = getattr(result, f"{side}_inliers")
        sides[side] = {
            "fit": _vec(getattr(result, side)),                   # (a, b, c) of y = a x^2 + b x + c, sensor frame
            "tracked": _vec(getattr(result, f"{side}_tracked")),
            "cov": _vec(getattr(result, f"{side}_cov")),          # (3, 3) of tracked (a, b, c)
            "support": _vec(getattr(result, f"{side}_support")),  # [x_min, x_max] m, sensor frame
            "inliers": int(np.count_nonzero(inliers)),
            # chance the tracked curve lies within TrackConfig.confidence_m (0: not tracking)
            "confidence": round(float(getattr(result, f"{side}_conf")), 4),
        }
    msg = {
        "schema": CURBS_SCHEMA, "version": VERSION,
        "frame": int(frame), "name": str(scan.name),
        "timestamp": float(scan.timestamp),
        "wall_time": float(time.time() if wall_time is None else wall_time),
        "pose": np.asarray(scan.pose, dtype=float).tolist(),     # (4, 4) sensor -> world
        "tracking": str(result.tracking),
        "left": sides["left"], "right": sides["right"],
        "counts": {"curb_points": int(np.count_nonzero(result.curb)),
                   "roads_ahead": int(result.n_ahead), "roads_behind": int(result.n_behind)},
        "ms": {k: round(float(v), 3) for k, v in result.timings.items()},
    }
    msg["ms"]["total"] = round(float(sum(result.timings.values())), 3)
    # curbs beyond the ego road's two quadratics (cross streets, medians, corners): polylines, m, sensor frame
    msg["segments"] = [{"points": np.round(np.asarray(seg, dtype=float), 3).tolist()}
                       for seg in result.segments]
    msg.update(extra)
    return msg


def event_message(kind: str, frame: int, name: str, timestamp: float, side: str | None = None,
                  detail: dict[str, Any] | None = None, wall_time: float | None = None) -> dict[str, Any]:
    """A PREFIX/events message (see schemas/events.v1.schema.json)."""
    return {"schema": EVENTS_SCHEMA, "version": VERSION, "type": kind, "frame": int(frame), "name": str(name),
            "timestamp": float(timestamp), "wall_time": float(time.time() if wall_time is None else wall_time),
            "side": side, "detail": detail or {}}


def encode(msg: dict[str, Any]) -> bytes:
    """Compact UTF-8 JSON; refuses NaN/inf (they are not JSON) rather than writing them."""
    return json.dumps(msg, separators=(",", ":"), allow_nan=False).encode()


def load_schema(name: str) -> dict[str, Any]:
    """The JSON schema (a dict) of CURBS_SCHEMA or EVENTS_SCHEMA."""
    return json.loads(SCHEMA_FILES[name].read_text())


def finite_or_none(x: float) -> float | None:
    """A float for JSON: None for NaN or inf."""
    return float(x) if math.isfinite(x) else None

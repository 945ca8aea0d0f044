"""When each step of the feature stage runs, on which thread: the timeline speed work starts from.

    .venv/bin/python tools/feature_lanes.py DATA [--labels gt|none|model] [--frames 40] [--frame 0]
        [--threads 2]

Runs the detector on one frame of DATA (any layout `curbnet detect` reads) again and again, time
moving forward as `curbnet bench` moves it (so the queue, the memory and registration hold what a
sequence gives them), and prints for each step of `stages.features` (its passes and the kernels
of `height_step`) the thread it ran on, its median start (ms after the stage began) and its median
duration, over the last two thirds of the frames. Two threads: `main` runs the ring search and the
stage's last steps, `second` (curbnet.worker) the face runs and the column search; the thread whose
work ends later holds the stage up. The wrappers cost a few microseconds a call; the timeline, not
the totals, is what this tool is for (totals: `curbnet bench`, A/B: `tools/ab_bench.py`).
"""
from __future__ import annotations

import argparse
import sys
import threading
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import curbnet.detector as detector_mod  # noqa: E402
import curbnet.stages.features as features_mod  # noqa: E402
import curbnet.stages.features.height_step as height_step_mod  # noqa: E402

PASSES = ("line_entries", "face_runs", "line_candidates", "line_agreement", "spread_cells")
KERNELS = ("line_arc", "arc_tables", "window_rows", "line_sums_kernel", "class_edges", "road_line_windows",
           "sampled_resid", "line_noise", "_peaks", "find_feet", "foot_points", "window_stats")


class Timeline:
    """Calls of wrapped functions: (thread, name) -> [(start, end)] in ms from the stage's start."""

    def __init__(self) -> None:
        self.calls: dict[tuple[str, str], list[tuple[float, float]]] = defaultdict(list)
        self.t0 = 0.0
        self.frames = 0
        self.originals: list[tuple[object, str, object]] = []   # (module, name, function) wrapped

    def restore(self) -> None:
        """Put every wrapped function back (this tool may run inside another process's session)."""
        for module, name, fn in reversed(self.originals):
            setattr(module, name, fn)
        self.originals.clear()

    def wrap(self, module, name: str) -> None:
        fn = getattr(module, name)
        self.originals.append((module, name, fn))

        def timed(*args, **kwargs):
            start = time.perf_counter()
            out = fn(*args, **kwargs)
            end = time.perf_counter()
            lane = "main" if threading.current_thread() is threading.main_thread() else "second"
            self.calls[(lane, name)].append(((start - self.t0) * 1e3, (end - self.t0) * 1e3))
            return out
        setattr(module, name, timed)

    def wrap_stage(self) -> None:
        """Time the stage as the detector calls it (its start is every other call's zero)."""
        stage = detector_mod.curb_features
        self.originals.append((detector_mod, "curb_features", stage))

        def timed(*args, **kwargs):
            self.t0 = time.perf_counter()
            out = stage(*args, **kwargs)
            self.calls[("main", "curb_features")].append((0.0, (time.perf_counter() - self.t0) * 1e3))
            self.frames += 1
            return out
        detector_mod.curb_features = timed

    def rows(self, skip_frames: int) -> list[tuple[str, str, float, float, float]]:
        """(thread, name, calls a frame, median start, median duration), ordered by thread, then start."""
        out = []
        kept = max(self.frames - skip_frames, 1)
        for (lane, name), calls in self.calls.items():
            per = max(len(calls) // max(self.frames, 1), 1)     # calls a frame
            calls = calls[skip_frames * per:]
            if not calls:
                continue
            starts = [a for a, _ in calls[::per]]               # each frame's first call
            out.append((lane, name, len(calls) / kept, float(np.median(starts)),
                        float(np.median([b - a for a, b in calls]))))
        return sorted(out, key=lambda r: (r[0] != "main", r[3]))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", type=Path)
    ap.add_argument("--labels", choices=("gt", "none", "model"), default="gt")
    ap.add_argument("--frames", type=int, default=40, help="runs of the frame (the first third is not counted)")
    ap.add_argument("--frame", type=int, default=0, help="which frame of DATA")
    ap.add_argument("--threads", type=int, default=2, choices=(1, 2))
    a = ap.parse_args(argv)
    from curbnet.detector import DetectorConfig
    from curbnet.errors import CurbnetInputError
    from curbnet.io import load_sequence
    from curbnet.runner import make_detector
    try:
        scans = list(load_sequence(a.data))
    except CurbnetInputError as err:
        raise SystemExit(f"feature_lanes: {err}") from None
    if not 0 <= a.frame < len(scans):
        raise SystemExit(f"feature_lanes: {a.data}: no frame {a.frame} (it holds {len(scans)})")
    if a.labels == "gt" and scans[a.frame].labels is None:
        raise SystemExit(f"feature_lanes: {a.data}: --labels gt needs a labelled frame")
    tl = Timeline()
    try:
        for name in PASSES:
            tl.wrap(features_mod, name)
        for name in KERNELS:
            if hasattr(height_step_mod, name):
                tl.wrap(height_step_mod, name)
        tl.wrap_stage()
        det = make_detector(a.labels, DetectorConfig(threads=a.threads), None, a.threads)
        scan = scans[a.frame]
        for k in range(a.frames):
            scan.timestamp = (k + 1) * 0.1      # time runs forward, as in `curbnet bench`
            det.process(scan)
    finally:
        tl.restore()
    print(f"feature_lanes: {a.data} frame {a.frame}, labels {a.labels}, {a.threads} thread(s), "
          f"medians of {max(a.frames - a.frames // 3, 1)} frames (ms from the stage's start)")
    print(f"  {'thread':7s}{'step':22s}{'calls':>6s}{'start':>9s}{'takes':>9s}{'ends':>9s}")
    for lane, name, per, start, dur in tl.rows(a.frames // 3):
        print(f"  {lane:7s}{name:22s}{per:6.0f}{start:9.2f}{dur:9.2f}{start + dur:9.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

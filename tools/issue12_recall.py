"""Issue 12's recall diagnosis: why the geometric detector (true labels) misses sequence-truth points on 002.

    .venv/bin/python tools/issue12_recall.py [--data ../shared/data] [--config configs/default.yaml]
                                              [--json OUT.json]

Every missed point (sequence truth, `curbnet.truth.SequenceTruth`, within 30 m, not in the
detector's `curb`) of a frame goes to the first case that holds:
  (a) not scoreable: outside the ROI or not an on-road cell (the features never see it);
  (b) within NEAR_M (XY) of the foot of a crossing the agreement test kept (the marking missed
      it): split into points above the foot by more than ABOVE_M (face / top edge) and at road level;
  (c) within NEAR_M of a crossing the agreement test (`features.agreement`) dropped;
  (d) no crossing within NEAR_M at all, split into (d1) no raised-class (Sidewalk / Ground) point
      within RAISED_M (XY) in this frame: the curb's raised side is hidden (a parked car, an object
      the labels call off-road) or out of sight, so no step can be measured; and (d2) the raised side
      is seen but no step was found (too low, limit too high, windows unfilled).
Shares are given per part: tuning (frames 00-44), validation (45-49), test (50-79, reported only,
never used to choose anything). The detector runs over the whole sequence in order (its queue and
tracker keep state), exactly as in tools/issue12_table.py.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import curbnet.stages.features as features  # noqa: E402
from curbnet import config as config_mod  # noqa: E402
from curbnet.detector import CurbDetector, DetectorConfig  # noqa: E402
from curbnet.io import data_root, load_sequence  # noqa: E402
from curbnet.metrics import scored_cells  # noqa: E402
from curbnet.classes import GROUND, SIDEWALK  # noqa: E402
from curbnet.stages.roi import class_mask, roi_mask, split_from_labels  # noqa: E402
from curbnet.truth import SequenceTruth  # noqa: E402

MAX_RANGE_M = 30.0
NEAR_M = 0.5     # m, XY: a missed point this close to a crossing's foot is that crossing's
ABOVE_M = 0.03   # m, a missed point this far above the nearest foot is on the face / top edge
RAISED_M = 1.0   # m, XY: a raised side farther than this from a missed point is not seen
PARTS = {"tuning 00-44": (0, 45), "validation 45-49": (45, 50), "test 50-79": (50, 80)}


class Recorder:
    """Wraps the feature stage's line_candidates / line_agreement to keep every crossing's foot (3-D)."""

    def __init__(self):
        self.feet, self.keep = [], None
        self._lc, self._la = features.line_candidates, features.line_agreement

    def line_candidates(self, p, *a, **k):
        out = self._lc(p, *a, **k)
        self.feet.append(np.asarray(p)[out.foot])
        return out

    def line_agreement(self, xy, line, cfg):
        self.keep = self._la(xy, line, cfg)
        return self.keep

    def __enter__(self):
        features.line_candidates, features.line_agreement = self.line_candidates, self.line_agreement
        return self

    def __exit__(self, *exc):
        features.line_candidates, features.line_agreement = self._lc, self._la

    def frame(self) -> tuple[np.ndarray, np.ndarray]:
        """(P, 3) m feet of this frame's crossings and (P,) bool kept; resets."""
        feet = np.concatenate(self.feet) if self.feet else np.zeros((0, 3))
        keep = self.keep if self.keep is not None and len(self.keep) == len(feet) else np.ones(len(feet), bool)
        self.feet, self.keep = [], None
        return feet, keep


def diagnose(cfg: DetectorConfig, scans: list, seq_truth: list[np.ndarray]) -> dict:
    det = CurbDetector(cfg)
    cases = {p: dict.fromkeys(("truth", "found", "a", "b_above", "b_road", "c", "d1", "d2"), 0) for p in PARTS}
    with Recorder() as rec:
        for scan, st in zip(scans, seq_truth):
            r = det.process(scan)
            feet, keep = rec.frame()
            part = next(p for p, (lo, hi) in PARTS.items() if lo <= int(scan.name) < hi)
            c = cases[part]
            cells = scored_cells(scan.xyz, scan.valid, MAX_RANGE_M)
            truth = st & cells
            miss = truth & ~r.curb
            c["truth"] += int(truth.sum())
            c["found"] += int((truth & r.curb).sum())
            on_road = split_from_labels(scan.labels, roi_mask(scan.xyz, scan.valid, cfg.roi)).on_road
            c["a"] += int((miss & ~on_road).sum())
            q = scan.xyz[miss & on_road].astype(np.float64)            # (N, 3) m, missed scoreable points
            left = np.ones(len(q), bool)
            for kept, names in ((True, ("b_above", "b_road")), (False, ("c",))):
                f = feet[keep == kept]
                if len(f) == 0 or len(q) == 0:
                    continue
                d, j = cKDTree(f[:, :2]).query(q[:, :2])
                near = left & (d <= NEAR_M)
                if kept:
                    above = near & (q[:, 2] - f[np.minimum(j, len(f) - 1), 2] > ABOVE_M)
                    c["b_above"] += int(above.sum())
                    c["b_road"] += int((near & ~above).sum())
                else:
                    c["c"] += int(near.sum())
                left &= ~near
            up = scan.xyz[on_road & class_mask(scan.labels, (GROUND, SIDEWALK))][:, :2].astype(np.float64)
            seen = (cKDTree(up).query(q[left, :2])[0] <= RAISED_M) if len(up) else np.zeros(int(left.sum()), bool)
            c["d1"] += int((~seen).sum())
            c["d2"] += int(seen.sum())
    return cases


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=None)
    ap.add_argument("--config", type=Path, default=ROOT / "configs" / "default.yaml")
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    cfg = config_mod.load(DetectorConfig, a.config)
    scans = list(load_sequence((a.data or data_root()) / "pandaset" / "002"))
    seq = SequenceTruth()
    own = [seq.add(s) for s in scans]
    st = [seq.mark(s, t) for s, t in zip(scans, own)]
    cases = diagnose(cfg, scans, st)
    print(f"missed sequence-truth points (30 m) by case; NEAR_M {NEAR_M} m, ABOVE_M {ABOVE_M} m")
    print(f"{'part':18s} {'truth':>6s} {'found':>6s} {'missed':>6s} {'(a)':>6s} {'(b)top':>6s} {'(b)road':>7s} "
          f"{'(c)':>6s} {'(d1)':>6s} {'(d2)':>6s}")
    for p, c in cases.items():
        m = c["truth"] - c["found"]
        sh = {k: c[k] / m if m else float("nan") for k in ("a", "b_above", "b_road", "c", "d1", "d2")}
        print(f"{p:18s} {c['truth']:6d} {c['found']:6d} {m:6d} {sh['a']:6.1%} {sh['b_above']:6.1%} "
              f"{sh['b_road']:7.1%} {sh['c']:6.1%} {sh['d1']:6.1%} {sh['d2']:6.1%}")
    if a.json:
        a.json.write_text(json.dumps(cases, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

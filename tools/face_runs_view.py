"""Pictures of the face runs (issue 12): a PandaSet sequence's frames, true labels, with and without them.

    .venv/bin/python tools/face_runs_view.py [--data ../shared/data/pandaset/002] [--out runs/face_runs.png]
                                             [--box -10 10 -8 0] FRAME [FRAME ...]

One row per frame, bird's-eye over the box (x0 x1 y0 y1, metres, sensor frame): every return in grey,
the sequence truth (`curbnet.truth.SequenceTruth`: the single-frame rule's curb points of all frames,
gathered in the world frame) as black rings, the detector's curb cells in red; left without face
runs (`features.face_runs: false`), right with them. The picture shows real data: do not commit it.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from curbnet import config as C  # noqa: E402
from curbnet.detector import CurbDetector, DetectorConfig  # noqa: E402
from curbnet.io import load_sequence  # noqa: E402
from curbnet.truth import SequenceTruth  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    data_root = Path(os.environ.get("CURBNET_DATA", ROOT.parent / "shared" / "data"))
    ap.add_argument("frames", nargs="+", help="frame names, e.g. 48 70")
    ap.add_argument("--data", type=Path, default=data_root / "pandaset" / "002")
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / "face_runs.png")
    ap.add_argument("--box", type=float, nargs=4, default=[-10.0, 10.0, -8.0, 0.0], metavar=("X0", "X1", "Y0", "Y1"))
    a = ap.parse_args()
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scans = list(load_sequence(a.data))
    missing = sorted(set(a.frames) - {s.name for s in scans})
    if missing:
        print(f"curbnet: error: {a.data}: no frame {', '.join(missing)}", file=sys.stderr)
        return 2
    seq = SequenceTruth()
    single = [seq.add(s) for s in scans]                      # every frame first: the truth is the sequence's
    x0, x1, y0, y1 = a.box
    fig, axs = plt.subplots(len(a.frames), 2, figsize=(16, 5.5 * len(a.frames)), dpi=80, squeeze=False)
    for k, name in enumerate(a.frames):
        i = [s.name for s in scans].index(name)
        scan = scans[i]
        truth = seq.mark(scan, single[i])                     # (H, W) bool
        xyz = scan.xyz                                        # (H, W, 3) m, sensor frame
        box = scan.valid & (xyz[..., 0] > x0) & (xyz[..., 0] < x1) & (xyz[..., 1] > y0) & (xyz[..., 1] < y1)
        for j, face in enumerate((False, True)):
            d = C.to_dict(DetectorConfig())
            d["features"]["face_runs"] = face
            curb = CurbDetector(C.from_dict(DetectorConfig, d)).process(scan).curb & box   # one frame, no queue
            t = truth & box
            ax = axs[k, j]
            ax.scatter(xyz[box][:, 0], xyz[box][:, 1], s=0.3, c="0.7")
            ax.scatter(xyz[t][:, 0], xyz[t][:, 1], s=14, facecolors="none", edgecolors="k", lw=0.5, label="sequence truth")
            ax.scatter(xyz[curb][:, 0], xyz[curb][:, 1], s=3, c="r", label="curb found")
            ax.set_aspect("equal")
            ax.set_xlabel("x (m, forward)")
            ax.set_ylabel("y (m, left)")
            ax.set_title(f"{a.data.name} frame {name}, true labels, face_runs={face}: "
                         f"{int((curb & t).sum())}/{int(t.sum())} truth found, {int((curb & ~t).sum())} other")
            ax.legend(loc="lower right", markerscale=3)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = a.out.with_name(a.out.stem + ".tmp.png")
    fig.savefig(tmp, bbox_inches="tight")
    tmp.replace(a.out)                                        # whole or not at all
    print(a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""report.md: the table, tolerance sweeps, drift, smoothness, runtime per stage and the figures."""
from __future__ import annotations

from pathlib import Path

from ..io.atomic import atomic_path
from ..metrics import TOLERANCES_M
from .figures import fig6, fig7, fig8
from .methods import METHODS, PAPER_DRIFT_MAX
from .table import drift_cell, fmt, markdown_table

def write_report(report_dir: Path, results: dict, figs: dict) -> Path:
    """report_dir/report.md and the Fig. 6 / 7 / 8 analogues (PNG) per dataset; returns the .md path."""
    report_dir = Path(report_dir)
    report_dir.mkdir(parents=True, exist_ok=True)
    md = ["# curbnet evaluation", "",
          f"One pass over the data, every method on the same scans and truth ({results['seconds']:.0f} s so far). "
          f"Precision / recall / F1 count exact cells within {results['config']['max_range']:.0f} m; P@tau / R@tau "
          "are CurbNet's tolerance scores (a detection is right if a truth point lies within tau horizontally, "
          "a truth point is found if a detection lies within tau). Reported columns are the CurbNet paper's "
          "numbers on SemanticKITTI / 3D-Curb, not ours: a different sensor, data and truth.", "",
          "## Table", "", results["table"], ""]
    for name, ds in results["datasets"].items():
        slug = "".join(c if c.isalnum() else "_" for c in name.lower())
        meths = ds["methods"]
        md += [f"## {name}", "", ds["describe"], "", "### Tolerance precision / recall", ""]
        head = ["method"] + [f"P@{t:.2f}" for t in TOLERANCES_M] + [f"R@{t:.2f}" for t in TOLERANCES_M] + ["accuracy", "truth pts", "pred pts"]
        rows = [[METHODS[m][0]] + [fmt(s["scores"][f"tol_p@{t:.2f}"], 3) for t in TOLERANCES_M]
                + [fmt(s["scores"][f"tol_r@{t:.2f}"], 3) for t in TOLERANCES_M]
                + [fmt(s["scores"]["accuracy"], 4), str(s["scores"]["truth_points"]), str(s["scores"]["pred_points"])]
                for m, s in meths.items()]
        md += [markdown_table(head, rows), ""]
        if ds["lines"]:
            md += ["### Lateral drift against the true curb lines (x = 0-30 m)", "",
                   f"mean / max |dy| in m over all frames and samples; coverage = share of frames with a curve "
                   f"where the side has a curb. The paper reports a max of {PAPER_DRIFT_MAX['left']} m left and "
                   f"{PAPER_DRIFT_MAX['right']} m right (its data).", ""]
            head = ["method", "left fit", "left tracked", "right fit", "right tracked"]
            rows = [[METHODS[m][0]] + [drift_cell(s["drift"][k]) for k in ("left_fit", "left_tracked", "right_fit", "right_tracked")]
                    for m, s in meths.items()]
            md += [markdown_table(head, rows), ""]
        md += ["### Smoothness", "",
               "tangent: mean |theta_{i+1} - theta_i| / ds of the curve sampled every 0.5 m over x = 0-30 m (deg/m; 0 "
               "for a straight line); jitter: mean |dy| between this frame's curve and the previous frame's moved by "
               "the poses (m), what the Kalman filter smooths.", ""]
        head = ["method", "tangent fit", "tangent tracked", "jitter L fit", "jitter L tracked", "jitter R fit", "jitter R tracked"]
        rows = [[METHODS[m][0], fmt(s["tangent_deg_per_m"]["fit"], 3), fmt(s["tangent_deg_per_m"]["tracked"], 3)]
                + [fmt(s["jitter_m"][k]["mean"], 3) for k in ("left_fit", "left_tracked", "right_fit", "right_tracked")]
                for m, s in meths.items()]
        md += [markdown_table(head, rows), "", "### Runtime per stage (median ms per frame)", ""]
        stages = list(dict.fromkeys(k for s in meths.values() for k in s["ms"] if k != "total"))
        rows = [[METHODS[m][0]] + [fmt(s["ms"].get(k), 1) for k in stages] + [fmt(s["ms"]["total"], 1)] for m, s in meths.items()]
        md += [markdown_table(["method"] + stages + ["total"], rows), ""]
        fig = figs.get(name)
        if fig and fig["frames"]:
            for tag, fn in (("fig6", fig6), ("fig7", fig7), ("fig8", fig8)):
                png = report_dir / f"{tag}_{slug}.png"
                if fn(png, fig, ds):
                    md += [f"![{tag} {name}]({png.name})", ""]
            md += [f"Figures: Fig. 6 analogue (input, off-road and on-road clouds, frame {fig['frames'][len(fig['frames']) // 2]['scan'].name}), "
                   f"Fig. 7 analogue (candidate and tracked curb points over sequence '{fig['seq']}', world frame), "
                   "Fig. 8 analogue (drift and jitter along x, filtered = tracked against unfiltered = fitted; synthetic only).", ""]
    md += ["## Methods", "",
           "- seed: `curbnet.detector.CurbDetector` on ground-truth labels.",
           "- Zhang 2018 / Wang 2021 / Sun 2019: `curbnet/baselines/` (each module docstring says what is reduced or assumed).",
           "- learned only: the CNN's curb probability >= 0.5; hybrid: `curbnet.hybrid.HybridDetector`.",
           "- ablations: hybrid without the CNN curb score (`use_score=False`), without tracking (the fitted "
           "curves instead of the tracked ones: the points are the hybrid's), with `queue_frames=1`.",
           "- 3D U-Net, Cylinder3D: `curbnet/baselines/unet3d.py`, `cylinder3d.py` (`curbnet.model3d`, dense Conv3d at "
           "CPU scale, weights `curbnet/weights/<name>.pt`): curb probability >= 0.5 per cell, RANSAC fits, no tracking.", ""]
    path = report_dir / "report.md"
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(md))
    return path

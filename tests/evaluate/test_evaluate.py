"""curbnet.evaluate: a tiny synthetic run writes the table, results and the report; CLI; no checkpoint."""
import json

import numpy as np
import pytest

from curbnet import cli
from curbnet.evaluate import METHODS, NOT_RUN, REPORTED, EvaluateConfig, format_table, run


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("evaluate")
    cfg = EvaluateConfig(data="synthetic", sim_scenarios=("straight",), sim_frames=2, out_dir=str(out),
                         methods=("seed", "wang2021", "learned", "hybrid", "hybrid_no_tracking"),
                         checkpoint=str(out / "missing.pt"), progress=False)
    return out, run(cfg)


def test_tiny_run_writes_table_and_report(tiny):
    out, res = tiny
    for name in ("table.txt", "results.json", "config.yaml", "report/report.md",
                 "report/fig6_synthetic.png", "report/fig7_synthetic.png", "report/fig8_synthetic.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 100, name
    table = (out / "table.txt").read_text()
    assert REPORTED in table and "0.8782" in table and "0.7209" in table
    for label in ("3D U-Net", "Cylinder3D"):
        assert label in table and "not run (not in methods)" in table
    # Without a checkpoint the CNN rows say so instead of crashing.
    for m in ("learned", "hybrid", "hybrid_no_tracking"):
        assert res["status"][m] == "no checkpoint"
        assert METHODS[m][0] in table
    assert table.count("no checkpoint") == 3
    saved = json.loads((out / "results.json").read_text())
    seed = saved["datasets"]["synthetic"]["methods"]["seed"]
    assert seed["scores"]["frames"] == 2 and seed["scores"]["truth_points"] > 1000
    assert 0 < seed["scores"]["precision"] <= 1 and seed["ms"]["total"] > 0
    assert "features" in seed["ms"] and "left_tracked" in seed["drift"]
    assert "![fig8 synthetic](fig8_synthetic.png)" in (out / "report/report.md").read_text()


def test_table_rows_in_paper_order():
    res = {"status": {}, "datasets": {"d": {"describe": "d: 1 frame", "lines": False, "methods": {
        "seed": {"scores": {"precision": 0.5, "recall": 0.25, "f1": 1 / 3, "tol_p@0.15": 0.75, "tol_r@0.15": 0.5},
                 "ms": {"total": 12.0}}}}}}
    t = format_table(res)
    rows = [r for r in t.splitlines() if r.startswith("| ")]
    assert rows[2].split("|")[2].strip() == "0.5000" and rows[2].split("|")[7].strip() == "12.0"
    assert [r.split("|")[1].strip() for r in rows[3:]] == list(NOT_RUN)


def test_cli_evaluate(tmp_path, capsys):
    cfg = tmp_path / "ev.yaml"
    cfg.write_text("sim_scenarios: [straight]\nmethods: [sun2019, zhang2018]\nprogress: false\n")
    rc = cli.main(["evaluate", "--data", "synthetic", "--sim-frames", "1", "--no-report", "--config", str(cfg),
                   "--out", str(tmp_path / "run")])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "Sun 2019 style" in printed and "Zhang 2018 style" in printed
    assert (tmp_path / "run" / "table.txt").is_file() and not (tmp_path / "run" / "report").exists()


def test_cli_bad_input(tmp_path, capsys):
    assert cli.main(["evaluate", "--data", str(tmp_path / "nowhere"), "--out", str(tmp_path / "r")]) == 2
    assert "no sequence here" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("methods: [seed, nonsense]\n")
    assert cli.main(["evaluate", "--config", str(bad), "--out", str(tmp_path / "r")]) == 2


@pytest.mark.slow
def test_demo_table(tmp_path):
    from curbnet.evaluate import demo_table
    t = demo_table(tmp_path)
    assert "hybrid" in t and (tmp_path / "report" / "report.md").is_file()
    assert np.isfinite([float(x) for x in t.splitlines()[3].split("|")[2:4]]).all()


def test_generalization_sets_and_ratio_table(tmp_path):
    from curbnet import config
    from curbnet.evaluate.datasets import datasets
    from curbnet.evaluate.table import generalization_table
    from pathlib import Path
    cfg = config.load(EvaluateConfig, Path(__file__).resolve().parents[2] / "configs" / "evaluate_generalization.yaml")
    assert cfg.sim_variation == "unseen" and cfg.sim_seed >= 90000 and cfg.kitti and cfg.split == "test"
    assert {"seed", "hybrid", "hybrid_no_score", "hybrid_no_ground", "hybrid_no_classes"} <= set(cfg.methods)
    syn = config.from_dict(EvaluateConfig, {**config.to_dict(cfg), "data": "synthetic", "kitti": False, "sim_frames": 1})
    sets = datasets(syn)
    assert [d["name"] for d in sets] == [f"synthetic {s} (unseen)" for s in cfg.sim_scenarios]
    scan, truth = next(iter(sets[0]["sequences"][0][1]()))
    assert scan.source == "sim:curve" and truth.curb.any() and "outside the training ranges" in sets[0]["describe"]
    sc = lambda f, p, r: {"scores": {"f1": f, "tol_p@0.15": p, "tol_r@0.15": r}}   # noqa: E731
    res = {"datasets": {"a": {"methods": {"seed": sc(0.5, 0.8, 0.6), "hybrid": sc(0.47, 0.8, 0.5)}},
                        "b": {"methods": {"seed": sc(0.5, 0.8, 0.6)}}}}
    t = generalization_table(res)
    rows = [r for r in t.splitlines() if r.startswith("| a")]
    assert len(rows) == 1 and "(0.94)" in rows[0] and "(0.83)" in rows[0] and rows[0].rstrip(" |").endswith("no")
    assert "| b" not in t

"""The evaluation's typed config (`configs/evaluate.yaml`), checked in one place."""
from __future__ import annotations

from dataclasses import dataclass

from .. import config as config_mod
from .methods import METHODS

@dataclass
class EvaluateConfig:
    data: str = ""                 # "" = $CURBNET_DATA (default ../shared/data): pandaset/002 if present;
                                   # a sequence folder; or "synthetic" (synthetic set only)
    split: str = "test"            # test: PandaSet frames test_frames only; all: every frame
    test_frames: str = "50-79"     # PandaSet 002 frames never used to train the CNN (00-49 train / validate)
    synthetic: bool = True         # also evaluate the synthetic set
    sim_scenarios: tuple = ("straight", "curve", "intersection", "parked-cars")
    sim_frames: int = 15           # frames per synthetic sequence
    sim_seed: int = 61000          # scenario i uses seed sim_seed + i; the CNN trains on 0-10001, is
                                   # validated (epoch, calibration) on 50000-53000
    sim_variation: str = "default"  # curbnet.sim.scenarios.VARIATIONS; "unseen" lies outside the training ranges
    sim_per_scenario: bool = False  # each synthetic scenario its own table block (else one "synthetic" block)
    kitti: bool = False            # also score $CURBNET_DATA/semantickitti (every .bin with its .label)
    methods: tuple = tuple(METHODS)
    checkpoint: str = ""           # RangeNet checkpoint; "" = curbnet/weights/rangenet.pt
    detector_config: str = ""      # DetectorConfig YAML for seed / hybrid; "" = defaults (configs/default.yaml)
    max_range: float = 30.0        # m, horizontal; cells farther away are not scored (curb truth range)
    threads: int = 2               # torch CPU threads
    out_dir: str = "runs/evaluate"  # run folder: table.txt, results.json, config.yaml, report/
    sim_cache: str = ""            # synthetic sequences rendered once, read by every task: "" = out_dir/sim_cache;
                                   # "memory" = rendered inside each task (no shared folder; slower)
    report: bool = True
    progress: bool = True

    def check(self) -> None:
        config_mod.require(self.split in ("test", "all"), "evaluate", "split must be 'test' or 'all'")
        unknown = set(self.methods) - set(METHODS)
        config_mod.require(not unknown, "evaluate", f"unknown methods {sorted(unknown)}; known: {list(METHODS)}")
        config_mod.require(self.sim_frames > 0 and self.max_range > 0, "evaluate", "sim_frames > 0, max_range > 0 m")
        from ..sim.scenarios import VARIATIONS
        config_mod.require(self.sim_variation in VARIATIONS, "evaluate", f"sim_variation must be one of {list(VARIATIONS)}")

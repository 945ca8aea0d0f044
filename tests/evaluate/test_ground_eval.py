"""evaluate.ground: the ground model scored against the labels (the data behind ground.method)."""
from __future__ import annotations

import numpy as np

from synthetic_scan import make_scan
from curbnet.classes import on_road_mask
from curbnet.evaluate.ground import score_ground
from curbnet.metrics import scored_cells
from curbnet.stages.ground import GroundConfig, GroundModeller


def test_score_ground_counts_against_the_on_road_labels():
    scan = make_scan()
    near = scored_cells(scan.xyz, scan.valid)
    curb = on_road_mask(scan.labels) & near & (np.arange(scan.shape[1]) % 50 == 0)[None]   # some on-road cells
    res = score_ground(GroundModeller(GroundConfig()), [(scan, curb)])
    assert res["frames"] == 1 and res["precision"] > 0.9 and res["recall"] > 0.8 and res["ms_median"] > 0

    class Everything:                                       # calls every cell ground
        def __call__(self, xyz, valid):
            from curbnet.stages.ground import GroundModel
            z = np.zeros(valid.shape, np.float32)
            return GroundModel(valid.copy(), np.zeros_like(valid), z, 1.8)
    all_in = score_ground(Everything(), [(scan, curb)])
    on = on_road_mask(scan.labels) & near
    assert all_in["recall"] == 1.0 and all_in["curb_recall"] == 1.0
    assert np.isclose(all_in["precision"], on.sum() / near.sum())

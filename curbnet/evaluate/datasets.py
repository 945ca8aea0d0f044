"""The data every method is scored on: the PandaSet 002 test frames (truth by `curbnet.truth`), and
synthetic sequences of seeds the CNN never trained on (exact truth and curb lines)."""
from __future__ import annotations

from pathlib import Path

from ..errors import CurbnetInputError
from ..io import data_root
from .config import EvaluateConfig

def datasets(cfg: EvaluateConfig) -> list[dict]:
    """The data to score: dicts with name, sequences (list of frame iterables factories), frames, lines."""
    out = []
    root = Path(cfg.data) if cfg.data else data_root()
    if cfg.data != "synthetic":
        from ..io import sequence_kind
        seq_dir = root / "pandaset" / "002" if (root / "pandaset" / "002" / "lidar").is_dir() else root
        if sequence_kind(seq_dir) is not None:
            out.append(_real_dataset(seq_dir, cfg))
        elif cfg.data:
            raise CurbnetInputError(root, "no sequence here (expected a sequence folder, or pandaset/002/lidar/ under it)")
    if cfg.synthetic or cfg.data == "synthetic":
        from .. import sim
        seqs = [(f"{s} seed {cfg.sim_seed + i}", (lambda s=s, i=i: sim.simulate(s, cfg.sim_frames, cfg.sim_seed + i)))
                for i, s in enumerate(cfg.sim_scenarios)]
        out.append({"name": "synthetic", "sequences": seqs, "frames": cfg.sim_frames * len(seqs), "lines": True,
                    "describe": f"synthetic: {', '.join(cfg.sim_scenarios)} x {cfg.sim_frames} frames, "
                                f"seeds {cfg.sim_seed}-{cfg.sim_seed + len(seqs) - 1} (the CNN never trained on them)"})
    return out


def _real_dataset(seq_dir: Path, cfg: EvaluateConfig) -> dict:
    from ..io import load_sequence, sequence_kind
    from ..config import parse_frames
    from ..truth import CurbTruthRule, curb_truth
    seq = load_sequence(seq_dir)
    names = list(seq.names) if hasattr(seq, "names") else [str(i) for i in range(len(seq))]
    sim_truth = (seq_dir / "truth").is_dir()
    idx = list(range(len(seq)))
    # the test split is PandaSet 002's frame list (also in an organized copy); other data is scored whole
    pandaset = sequence_kind(seq_dir) in ("pandaset", "organized")
    if cfg.split == "test" and not sim_truth and pandaset:
        keep = set(parse_frames(cfg.test_frames))
        idx = [i for i in idx if names[i].isdigit() and int(names[i]) in keep]
    if sim_truth:
        from ..sim import read_truth

        def frames():
            for i in idx:
                scan = seq[i]
                yield scan, read_truth(seq_dir, scan.name, scan)
    else:
        def frames():
            for i in idx:
                scan = seq[i]
                yield scan, curb_truth(scan, rule=CurbTruthRule(max_range_m=cfg.max_range))
    label = "PandaSet 002" if seq_dir.parts[-2:] == ("pandaset", "002") else str(seq_dir)
    return {"name": label, "sequences": [(label, frames)], "frames": len(idx), "lines": sim_truth,
            "describe": f"{label}: {len(idx)} frames" + (f" ({cfg.test_frames}, the CNN's test split)"
                                                          if cfg.split == "test" and not sim_truth and pandaset else "")}

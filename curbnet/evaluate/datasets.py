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
        seq_dir = root / "pandaset" / "002" if (root / "pandaset" / "002" / "lidar").is_dir() else root
        if (seq_dir / "lidar").is_dir():
            out.append(_real_dataset(seq_dir, cfg))
        elif cfg.data:
            raise CurbnetInputError(root, "no sequence here (expected lidar/, or pandaset/002/lidar/ under it)")
    if cfg.synthetic or cfg.data == "synthetic":
        from .. import sim
        var = cfg.sim_variation
        seqs = [(f"{s} seed {cfg.sim_seed + i}", (lambda s=s, i=i: sim.simulate(s, cfg.sim_frames, cfg.sim_seed + i, variation=var)))
                for i, s in enumerate(cfg.sim_scenarios)]
        what = "" if var == "default" else f", variation {var!r}" + (
            " (every parameter outside the training ranges)" if var == "unseen" else "")
        if cfg.sim_per_scenario:
            for (seq_name, frames), sc in zip(seqs, cfg.sim_scenarios):
                name = f"synthetic {sc}" + ("" if var == "default" else f" ({var})")
                out.append({"name": name, "sequences": [(seq_name, frames)], "frames": cfg.sim_frames, "lines": True,
                            "describe": f"{name}: {cfg.sim_frames} frames, {seq_name}{what} (never trained or tuned on)"})
        else:
            out.append({"name": "synthetic", "sequences": seqs, "frames": cfg.sim_frames * len(seqs), "lines": True,
                        "describe": f"synthetic: {', '.join(cfg.sim_scenarios)} x {cfg.sim_frames} frames, "
                                    f"seeds {cfg.sim_seed}-{cfg.sim_seed + len(seqs) - 1}{what} (the CNN never trained on them)"})
    if cfg.kitti:
        kitti = _kitti_dataset(root / "semantickitti", cfg)
        if kitti is not None:
            out.append(kitti)
    return out


def _kitti_dataset(folder: Path, cfg: EvaluateConfig) -> dict | None:
    """Every labelled SemanticKITTI scan in `folder` (.bin with its .label), each a sequence of one frame."""
    from ..io.kitti import read_kitti
    from ..truth import CurbTruthRule, curb_truth
    bins = sorted(b for b in folder.glob("*.bin") if b.with_suffix(".label").is_file()) if folder.is_dir() else []
    if not bins:
        return None

    def frames_of(b: Path):
        def frames():
            scan = read_kitti(b, b.with_suffix(".label"))
            yield scan, curb_truth(scan, rule=CurbTruthRule(max_range_m=cfg.max_range))
        return frames
    return {"name": "SemanticKITTI", "sequences": [(b.stem, frames_of(b)) for b in bins], "frames": len(bins),
            "lines": False, "describe": f"SemanticKITTI: {len(bins)} frame(s) of {folder} (HDL-64E, another sensor; "
                                        "never trained or tuned on)"}


def _real_dataset(seq_dir: Path, cfg: EvaluateConfig) -> dict:
    from ..io import load_sequence
    from ..config import parse_frames
    from ..truth import CurbTruthRule, curb_truth
    seq = load_sequence(seq_dir)
    names = list(seq.names) if hasattr(seq, "names") else [str(i) for i in range(len(seq))]
    sim_truth = (seq_dir / "truth").is_dir()
    idx = list(range(len(seq)))
    if cfg.split == "test" and not sim_truth:
        keep = set(parse_frames(cfg.test_frames))
        idx = [i for i in idx if names[i].isdigit() and int(names[i]) in keep]
    if sim_truth:
        from ..sim import read_truth

        def frames():
            for i in idx:
                scan = seq[i]
                yield scan, read_truth(seq_dir, scan.name)
    else:
        def frames():
            for i in idx:
                scan = seq[i]
                yield scan, curb_truth(scan, rule=CurbTruthRule(max_range_m=cfg.max_range))
    label = "PandaSet 002" if seq_dir.parts[-2:] == ("pandaset", "002") else str(seq_dir)
    return {"name": label, "sequences": [(label, frames)], "frames": len(idx), "lines": sim_truth,
            "describe": f"{label}: {len(idx)} frames" + (f" ({cfg.test_frames}, the CNN's test split)" if cfg.split == "test" and not sim_truth else "")}

"""The data every method is scored on: the PandaSet 002 test frames (truth by `curbnet.truth`), and
synthetic sequences of seeds the CNN never trained on (exact truth and curb lines).

A dataset's sequences are frame sources: picklable callables yielding (Scan, truth) pairs, so an
evaluation task can load them wherever it runs (curbnet.evaluate.run; curbnet.fleet).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..errors import CurbnetInputError
from ..io import data_root
from .config import EvaluateConfig


@dataclass(frozen=True)
class RecordedFrames:
    """The frames of a sequence folder (PandaSet devkit or organized) with their truth: the
    simulator's truth/ if the folder has one, else `curb_truth` of the labels within max_range."""

    path: str
    keep: tuple[int, ...] | None    # indices of the frames scored; None: all
    max_range: float                # m, the curb truth's range (labels only)

    def __call__(self):
        from ..io import load_sequence
        seq = load_sequence(self.path)
        idx = range(len(seq)) if self.keep is None else self.keep
        if (Path(self.path) / "truth").is_dir():
            from ..sim import read_truth
            for i in idx:
                scan = seq[i]
                yield scan, read_truth(self.path, scan.name, scan)
        else:
            from ..truth import CurbTruthRule, curb_truth
            rule = CurbTruthRule(max_range_m=self.max_range)
            for i in idx:
                scan = seq[i]
                yield scan, curb_truth(scan, rule=rule)


@dataclass(frozen=True)
class SimulatedFrames:
    """A synthetic sequence rendered in memory (`curbnet.sim.simulate`) as it is read."""

    scenario: str
    frames: int
    seed: int
    variation: str = "default"      # curbnet.sim.scenarios.VARIATIONS

    def __call__(self):
        from .. import sim
        yield from sim.simulate(self.scenario, self.frames, self.seed, variation=self.variation)

    def cache_name(self) -> str:
        """Its folder name in a cache of rendered sequences (the simulator's code is part of it)."""
        from ..sim import source_key
        var = "" if self.variation == "default" else f"_{self.variation}"
        return f"{self.scenario}_seed{self.seed}_{self.frames}f{var}_{source_key()}"


@dataclass(frozen=True)
class KittiFrame:
    """One SemanticKITTI scan (.bin with its .label) and its curb truth within max_range."""

    path: str                       # the .bin
    max_range: float                # m

    def __call__(self):
        from ..io.kitti import read_kitti
        from ..truth import CurbTruthRule, curb_truth
        scan = read_kitti(self.path, str(Path(self.path).with_suffix(".label")))
        yield scan, curb_truth(scan, rule=CurbTruthRule(max_range_m=self.max_range))


def datasets(cfg: EvaluateConfig) -> list[dict]:
    """The data to score: dicts with name, sequences (list of (name, frame source)), frames, lines."""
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
        var = cfg.sim_variation
        seqs = [(f"{s} seed {cfg.sim_seed + i}", SimulatedFrames(s, cfg.sim_frames, cfg.sim_seed + i, var))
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
        folder = root / "semantickitti"
        bins = sorted(b for b in folder.glob("*.bin") if b.with_suffix(".label").is_file()) if folder.is_dir() else []
        if bins:
            out.append({"name": "SemanticKITTI", "sequences": [(b.stem, KittiFrame(str(b), cfg.max_range)) for b in bins],
                        "frames": len(bins), "lines": False,
                        "describe": f"SemanticKITTI: {len(bins)} frame(s) of {folder} (HDL-64E: another sensor, "
                                    "mounting and intensity unit; never trained or tuned on)"})
    return out


def _real_dataset(seq_dir: Path, cfg: EvaluateConfig) -> dict:
    from ..io import load_sequence, sequence_kind
    from ..config import parse_frames
    seq = load_sequence(seq_dir)
    names = list(seq.names) if hasattr(seq, "names") else [str(i) for i in range(len(seq))]
    sim_truth = (seq_dir / "truth").is_dir()
    idx = list(range(len(seq)))
    # the test split is PandaSet 002's frame list (also in an organized copy); other data is scored whole
    pandaset = sequence_kind(seq_dir) in ("pandaset", "organized")
    if cfg.split == "test" and not sim_truth and pandaset:
        keep = set(parse_frames(cfg.test_frames))
        idx = [i for i in idx if names[i].isdigit() and int(names[i]) in keep]
    label = "PandaSet 002" if seq_dir.parts[-2:] == ("pandaset", "002") else str(seq_dir)
    frames = RecordedFrames(str(seq_dir), tuple(idx), cfg.max_range)
    return {"name": label, "sequences": [(label, frames)], "frames": len(idx), "lines": sim_truth,
            "describe": f"{label}: {len(idx)} frames" + (f" ({cfg.test_frames}, the CNN's test split)"
                                                          if cfg.split == "test" and not sim_truth and pandaset else "")}

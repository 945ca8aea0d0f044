"""Alternated `curbnet bench` runs of another commit and of this checkout: the only speed comparison
this project quotes (the host's speed drifts by up to 1.5x within the hour, so one run of each says
little).

    .venv/bin/python tools/ab_bench.py REV DATA [--labels model] [--frames 60] [--rounds 3]
        [--stages cnn,features,geometric,total]

REV is checked out into a temporary git worktree (removed at the end). Each round runs the bench
of REV, then of this checkout, each as `python -m curbnet.cli bench` with `PYTHONPATH` set to its
tree and the working directory *outside both trees*: `python -m` puts the working directory first
on `sys.path`, ahead of `PYTHONPATH`, so a bench started inside a checkout imports that checkout
whatever `PYTHONPATH` says (2026-12-18: both arms of an A/B ran the same code that way). Each run
checks which `curbnet` it imported. Prints every round's medians and, per arm, the range.
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STAGE_LINE = re.compile(r"^\s+([a-z_0-9]+)\s+([0-9.]+) ms\s+([0-9.]+) ms\s*$")


def parse_bench(text: str) -> dict[str, float]:
    """{stage: median ms} from `curbnet bench` output."""
    out = {}
    for line in text.splitlines():
        m = STAGE_LINE.match(line)
        if m:
            out[m.group(1)] = float(m.group(2))
    return out


def imported_from(tree: Path, cwd: Path) -> Path:
    """The folder `curbnet` is imported from by this interpreter with PYTHONPATH=tree, run in cwd."""
    code = "import curbnet, pathlib; print(pathlib.Path(curbnet.__file__).resolve().parent.parent)"
    res = subprocess.run([sys.executable, "-c", code], cwd=cwd, env=_env(tree), capture_output=True, text=True)
    if res.returncode != 0:
        raise SystemExit(f"ab_bench: {tree}: curbnet does not import ({res.stderr.strip().splitlines()[-1:]})")
    return Path(res.stdout.strip())


def _env(tree: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(tree)
    return env


def bench(tree: Path, cwd: Path, data: str, labels: str, frames: int) -> dict[str, float]:
    """One `curbnet bench` of the code in `tree`, started in `cwd`; its medians per stage."""
    got = imported_from(tree, cwd)
    if got != tree.resolve():
        raise SystemExit(f"ab_bench: with PYTHONPATH={tree} curbnet imports from {got}: not an A/B")
    res = subprocess.run([sys.executable, "-m", "curbnet.cli", "bench", data, "--labels", labels, "--frames", str(frames)],
                         cwd=cwd, env=_env(tree), capture_output=True, text=True)
    if res.returncode != 0:
        raise SystemExit(f"ab_bench: bench of {tree} failed: {res.stderr.strip().splitlines()[-1:]}")
    return parse_bench(res.stdout)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("rev", help="the other commit (any git revision)")
    ap.add_argument("data", help="what `curbnet bench` reads (a sequence folder)")
    ap.add_argument("--labels", default="model", choices=("gt", "model", "none"))
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--stages", default="cnn,features,geometric,total", help="comma-separated stages to print")
    a = ap.parse_args(argv)
    if a.rounds < 1 or a.frames < 1:
        raise SystemExit("ab_bench: --rounds and --frames must be >= 1")
    data = str(Path(a.data).resolve())
    stages = [s for s in a.stages.split(",") if s]
    with tempfile.TemporaryDirectory(prefix="ab_bench_") as tmp:
        base = Path(tmp) / "base"
        add = subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(base), a.rev],
                             capture_output=True, text=True)
        if add.returncode != 0:
            raise SystemExit(f"ab_bench: {a.rev}: {add.stderr.strip().splitlines()[-1] if add.stderr.strip() else 'no such revision'}")
        try:
            runs: dict[str, list[dict[str, float]]] = {a.rev: [], "this checkout": []}
            for k in range(a.rounds):
                for name, tree in ((a.rev, base), ("this checkout", ROOT)):
                    med = bench(tree, Path(tmp), data, a.labels, a.frames)
                    runs[name].append(med)
                    print(f"round {k + 1} {name:14s} " + "  ".join(f"{s} {med.get(s, float('nan')):.2f}" for s in stages),
                          flush=True)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)], capture_output=True)
    print(f"\nmedian ms per run, range over {a.rounds} alternated rounds ({a.labels}, {a.frames} frames, {data}):")
    for name, meds in runs.items():
        print(f"  {name:14s} " + "  ".join(
            f"{s} {min(m.get(s, float('nan')) for m in meds):.2f}-{max(m.get(s, float('nan')) for m in meds):.2f}"
            for s in stages))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

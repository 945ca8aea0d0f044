"""Run a curbnet command on a corrupted input and check the house rule for bad input.

The rule (README, issue 14): exit code 2, exactly one line on stderr naming the problem, no
traceback, and the output folder exactly as it was (same names, same bytes; absent if it was
absent), with nothing left beside it (no temp folder, no lock file).

Most cases run in this process through `curbnet.cli.main` (a subprocess costs 1-2 s of imports);
stderr, log records and warnings are all captured as they would reach a terminal. A sample runs
through real subprocesses to prove that what a user sees holds too.
"""
from __future__ import annotations

import contextlib
import hashlib
import io
import logging
import os
import subprocess
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def snapshot(folder: Path) -> dict[str, str]:
    """{relative path: sha256 of the bytes, or 'dir' / 'link -> target'} of everything under `folder`."""
    out: dict[str, str] = {}
    if not folder.exists():
        return out
    for p in sorted(folder.rglob("*")):
        rel = str(p.relative_to(folder))
        if p.is_symlink():
            out[rel] = f"link -> {os.readlink(p)}"
        elif p.is_dir():
            out[rel] = "dir"
        else:
            out[rel] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


@dataclass
class Outcome:
    code: int
    stderr: str
    stdout: str


def run_inprocess(argv: list[str]) -> Outcome:
    """`curbnet ARGV` in this process; everything that would reach stderr is captured."""
    from curbnet.cli import main
    err, out = io.StringIO(), io.StringIO()

    def show(message, category, filename, lineno, file=None, line=None):
        err.write(warnings.formatwarning(message, category, filename, lineno, line))

    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out), warnings.catch_warnings():
        warnings.simplefilter("always")  # a warning seen in an earlier case still counts
        warnings.showwarning = show
        handler = logging.StreamHandler(err)  # what the CLI's own handler would print
        handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
        logging.getLogger().addHandler(handler)
        try:
            code = main([str(a) for a in argv])
        except SystemExit as exc:  # main should return, but count an exit as one
            code = exc.code if isinstance(exc.code, int) else 2
        except BaseException as exc:  # a traceback, as the user would see it
            import traceback
            err.write("Traceback (most recent call last):\n" + "".join(traceback.format_exception(exc)))
            code = 1
        finally:
            logging.getLogger().removeHandler(handler)
    return Outcome(code, err.getvalue(), out.getvalue())


def run_subprocess(argv: list[str], timeout: float = 120, **kw) -> Outcome:
    """`python -m curbnet.cli ARGV` in a fresh interpreter (the real stderr)."""
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONWARNINGS="default")
    r = subprocess.run([sys.executable, "-m", "curbnet.cli", *map(str, argv)], capture_output=True, text=True,
                       env=env, timeout=timeout, cwd=REPO, **kw)
    return Outcome(r.returncode, r.stderr, r.stdout)


def refusal_problems(o: Outcome, command: str, before: dict[str, str] | None = None,
                     after: dict[str, str] | None = None) -> list[str]:
    """What breaks the bad-input rule in this outcome (empty: the input was refused properly)."""
    problems = []
    lines = [ln for ln in o.stderr.splitlines() if ln.strip()]
    if o.code == 0:
        problems.append("accepted (exit 0)")
    elif o.code != 2:
        problems.append(f"exit code {o.code}")
    if "Traceback" in o.stderr:
        problems.append("traceback")
    if len(lines) != 1:
        problems.append(f"{len(lines)} stderr lines")
    elif not (lines[0].startswith(f"curbnet {command}: error: ".replace(" :", ":"))
              or lines[0].startswith("curbnet: error: ")):  # argparse's own, for arguments no command knows
        problems.append(f"stderr line is not curbnet's error line: {lines[0][:100]!r}")
    if before is not None and after != before:
        added = sorted(set(after) - set(before))
        gone = sorted(set(before) - set(after))
        changed = sorted(k for k in set(before) & set(after) if before[k] != after[k])
        problems.append(f"output changed (added {added[:3]}, removed {gone[:3]}, changed {changed[:3]})")
    return problems


def make_readonly(folder):
    """A folder nobody can write, root included (chattr +i), or skip. Returns the undo."""
    if os.geteuid() != 0:
        folder.chmod(0o555)
        return lambda: folder.chmod(0o755)
    if subprocess.run(["chattr", "+i", str(folder)], capture_output=True).returncode != 0:
        pytest.skip("cannot make a folder read-only for root here (no chattr +i)")
    return lambda: subprocess.run(["chattr", "-i", str(folder)], check=True)

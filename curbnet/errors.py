"""One exception type for bad input: its message is the one line a user sees."""
from __future__ import annotations

from pathlib import Path


class CurbnetInputError(ValueError):
    """Bad input data: a missing or corrupt file, a wrong shape or dtype, an empty scan."""

    def __init__(self, source: str | Path | None, problem: str):
        self.source = str(source) if source is not None else "<array>"
        self.problem = problem
        super().__init__(f"{self.source}: {problem}")

    def __reduce__(self):
        # picklable whole (BaseException pickles its args, the one-line message, not `source` and
        # `problem`): a process-pool or Dask worker's input error reaches the caller as itself
        return type(self), (self.source, self.problem)

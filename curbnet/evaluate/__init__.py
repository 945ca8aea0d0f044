"""`curbnet evaluate` / `python evaluate.py`: the paper's table measured on our data, baselines,
ablations, drift and smoothness, and a markdown + PNG report.

- `methods`: the rows (detectors) and the numbers the CurbNet paper reports for them;
- `datasets`: the scans and truth they are scored on;
- `table`: the scores per method and the table;
- `figures`, `report`: the report's Fig. 6 / 7 / 8 analogues and report.md;
- `run`: one pass over the data, every method in lockstep (`run(cfg) -> results`).
"""
from __future__ import annotations

from .config import EvaluateConfig
from .methods import METHODS, NOT_RUN, REPORTED
from .run import demo_table, run
from .table import format_table

__all__ = ["EvaluateConfig", "run", "demo_table", "format_table", "METHODS", "NOT_RUN", "REPORTED"]

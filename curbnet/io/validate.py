"""Checks the readers share: JSON values that must be finite numbers, JSON files read whole."""
from __future__ import annotations

import json
import math
from pathlib import Path

from ..errors import CurbnetInputError


def finite_number(value, source: str | Path, where: str) -> float:
    """`value` as float if it is a finite JSON number (not a bool, string, list, null or 1e400)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise CurbnetInputError(source, f"{where} must be a number, got {type(value).__name__} {str(value)[:40]!r}")
    try:
        out = float(value)
    except OverflowError:
        out = math.inf
    if not math.isfinite(out):
        raise CurbnetInputError(source, f"{where} is {str(value)[:40]}, not a finite number")
    return out


def read_json(path: Path, what: str = "JSON"):
    """The parsed content of a JSON file; a missing, undecodable or too deeply nested file is one error."""
    if not path.is_file():
        raise CurbnetInputError(path, "file not found")
    try:
        return json.loads(path.read_bytes())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CurbnetInputError(path, f"corrupt {what} ({getattr(exc, 'msg', type(exc).__name__)})") from None
    except RecursionError:
        raise CurbnetInputError(path, f"corrupt {what} (nested too deeply)") from None

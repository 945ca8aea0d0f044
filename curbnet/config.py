"""Typed configs: nested dataclasses, read from YAML, checked in one place, saved beside every run.

Each stage module defines its own dataclass; `DetectorConfig` (in detector.py) nests them. This
module only holds the generic machinery, so every config in curbnet loads and dumps the same way.
"""
from __future__ import annotations

import dataclasses
import typing
from pathlib import Path
from typing import Any, TypeVar

import yaml

from .errors import CurbnetInputError
from .io.atomic import atomic_path

T = TypeVar("T")


def from_dict(cls: type[T], data: dict[str, Any] | None, where: str = "") -> T:
    """Build dataclass `cls` from a (possibly partial) dict; unknown keys are an error."""
    data = dict(data or {})
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = set(data) - set(fields)
    if unknown:
        raise CurbnetInputError(where or cls.__name__, f"unknown config keys {sorted(unknown)}; known: {sorted(fields)}")
    kwargs = {}
    for name, value in data.items():
        hint = hints[name]
        if dataclasses.is_dataclass(hint):
            kwargs[name] = from_dict(hint, value, f"{where}.{name}" if where else name)
        elif isinstance(value, list):
            kwargs[name] = tuple(value)
        else:
            kwargs[name] = value
    obj = cls(**kwargs)
    check = getattr(obj, "check", None)
    if callable(check):
        check()
    return obj


def to_dict(obj: Any) -> dict[str, Any]:
    """A plain dict (tuples as lists) fit for YAML/JSON."""
    def plain(v):
        if isinstance(v, tuple):
            return [plain(x) for x in v]
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items()}
        return v
    return plain(dataclasses.asdict(obj))


def load(cls: type[T], path: str | Path | None = None) -> T:
    """Load `cls` from a YAML file (missing keys keep their defaults); defaults when `path` is None."""
    if path is None:
        return from_dict(cls, {})
    path = Path(path)
    if not path.is_file():
        raise CurbnetInputError(path, "config file not found")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise CurbnetInputError(path, f"invalid YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise CurbnetInputError(path, "config must be a mapping at top level")
    return from_dict(cls, data, str(path))


def save(obj: Any, path: str | Path) -> None:
    """Write the resolved config as YAML, atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(yaml.safe_dump(to_dict(obj), sort_keys=False))


def require(cond: bool, section: str, message: str) -> None:
    """Validation helper for `check()` methods."""
    if not cond:
        raise CurbnetInputError(f"config {section}", message)


def parse_frames(spec: str) -> list[int]:
    """Frame numbers from "0-44,47,50-79" (inclusive ranges)."""
    out: list[int] = []
    for part in str(spec).replace(" ", "").split(","):
        if not part:
            continue
        a, _, b = part.partition("-")
        if not a.isdigit() or (b and not b.isdigit()):
            raise CurbnetInputError("frame list", f"cannot read {part!r} in {spec!r} (use e.g. 0-44,47)")
        out.extend(range(int(a), int(b or a) + 1))
    return sorted(set(out))

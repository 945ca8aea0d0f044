"""Typed configs: nested dataclasses, read from YAML, checked in one place, saved beside every run.

Each stage module defines its own dataclass; `DetectorConfig` (in detector.py) nests them. This
module only holds the generic machinery, so every config in curbnet loads and dumps the same way.
"""
from __future__ import annotations

import dataclasses
import math
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

import yaml

from .errors import CurbnetInputError
from .io.atomic import atomic_path

T = TypeVar("T")


def from_dict(cls: type[T], data: dict[str, Any] | None, where: str = "") -> T:
    """Build dataclass `cls` from a (possibly partial) dict, checked in one place.

    Unknown keys are an error; every value must match its field's type (float: a finite number,
    int: an integer, bool, str, tuple[...]: a list of those, a nested dataclass: a mapping); then
    each dataclass's `check()` tests ranges. Errors name `where` (the file) and the key path.
    """
    return _build(cls, data, where, "")


def _build(cls: type[T], data: Any, where: str, prefix: str) -> T:
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise CurbnetInputError(where or cls.__name__, f"{prefix.rstrip('.') or 'config'} must be a mapping of keys, "
                                                       f"got {type(data).__name__} {str(data)[:40]!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = set(map(str, data)) - set(fields)
    if unknown:
        raise CurbnetInputError(where or cls.__name__, f"unknown config keys {sorted(f'{prefix}{k}' for k in unknown)}; "
                                                       f"known: {sorted(fields)}")
    kwargs = {}
    for name, value in data.items():
        hint, key = hints[name], f"{prefix}{name}"
        if dataclasses.is_dataclass(hint):
            kwargs[name] = _build(hint, value, where, f"{key}.")
        else:
            kwargs[name] = _typed(value, hint, _default(fields[name]), where or cls.__name__, key)
    obj = cls(**kwargs)
    check = getattr(obj, "check", None)
    if callable(check):
        try:
            check()
        except CurbnetInputError as exc:
            if not where:
                raise
            raise CurbnetInputError(where, f"{exc.source}: {exc.problem}") from None
        except (TypeError, ValueError, ArithmeticError) as exc:  # a check() tripping over a value
            raise CurbnetInputError(where or cls.__name__, f"{prefix.rstrip('.') or 'config'}: invalid values ({exc})") from None
    return obj


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
        return f.default_factory()  # type: ignore[misc]
    return None


_KIND = {float: "a finite number", int: "an integer", bool: "true or false", str: "a string"}


def _typed(value: Any, hint: Any, default: Any, where: str, key: str) -> Any:
    """`value` if it matches `hint` (lists become tuples); else one CurbnetInputError naming `key`."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        for h in args:
            try:
                return _typed(value, h, default, where, key)
            except CurbnetInputError:
                pass
        raise CurbnetInputError(where, f"{key}: expected {' or '.join(_KIND.get(h, str(h)) for h in args)}, got {_shown(value)}")
    if hint is tuple or origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise CurbnetInputError(where, f"{key}: expected a list, got {_shown(value)}")
        if args and args[-1] is Ellipsis:
            kinds = [args[0]] * len(value)
        elif args:
            if len(value) != len(args):
                raise CurbnetInputError(where, f"{key}: expected a list of {len(args)}, got {len(value)} entries")
            kinds = list(args)
        else:  # a bare `tuple`: entries of the default's entry type
            first = type(default[0]) if isinstance(default, tuple) and default else None
            kinds = [first] * len(value)
        return tuple(v if k is None else _typed(v, k, None, where, f"{key}[{i}]") for i, (v, k) in enumerate(zip(value, kinds)))
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not _finite(value):
            raise CurbnetInputError(where, f"{key}: expected {_KIND[float]}, got {_shown(value)}")
        return value
    if hint is int or hint is bool or hint is str:
        if type(value) is not hint and not (hint is int and isinstance(value, int) and not isinstance(value, bool)):
            raise CurbnetInputError(where, f"{key}: expected {_KIND[hint]}, got {_shown(value)}")
        return value
    if hint is dict or origin is dict:
        if not isinstance(value, dict):
            raise CurbnetInputError(where, f"{key}: expected a mapping, got {_shown(value)}")
        return value
    return value


def _finite(value: int | float) -> bool:
    try:
        return math.isfinite(value)
    except OverflowError:  # an integer beyond float range
        return False


def _shown(value: Any) -> str:
    text = str(value)
    return f"{type(value).__name__} {text[:40]!r}" if not isinstance(value, (int, float)) or isinstance(value, bool) else text[:40]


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


def require_above(obj: Any, section: str, bound: float, *names: str, inclusive: bool = False) -> None:
    """Each named field (every entry, for a tuple) must be > bound (>= with `inclusive`); names the first that is not."""
    for name in names:
        value = getattr(obj, name)
        entries = value if isinstance(value, tuple) else (value,)
        if not all((v >= bound) if inclusive else (v > bound) for v in entries):
            raise CurbnetInputError(f"config {section}", f"{name} must be {'>=' if inclusive else '>'} {bound:g}, got {value}")


def require_positive(obj: Any, section: str, *names: str) -> None:
    """Each named field must be > 0 (a length, a rate, a noise level)."""
    require_above(obj, section, 0, *names)


def require_non_negative(obj: Any, section: str, *names: str) -> None:
    """Each named field must be >= 0 (a tolerance, a count, an optional length where 0 means off)."""
    require_above(obj, section, 0, *names, inclusive=True)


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

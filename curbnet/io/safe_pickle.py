"""Gzipped pickles read without running code: only the globals pandas DataFrames and numpy arrays need.

A pickle is a program: every global it names is imported and may be called. `load_gzip_pickle`
refuses all globals but the allow-list below, so a hostile `lidar/00.pkl.gz` cannot reach
`os.system`, `builtins.eval` or any other callable; it is refused with one line naming the global.

Both pickle generations of PandaSet load: the re-saved shared files (numpy 2 / pandas 2+) name
`numpy._core.*` and `pandas.DataFrame`; original downloads (numpy 1 / pandas 1) name
`numpy.core.multiarray._reconstruct`, `pandas.core.frame.DataFrame`, `pandas.core.indexes.*` and
so on. Each old name maps to today's object (as pandas' own pickle_compat does).

The file is decompressed whole before unpickling, so a flipped byte fails the gzip CRC instead of
reaching the data; the opcode stream is then walked once (`pickletools.genops`, which allocates
nothing) so a declared length beyond the data (a 2^62-byte string) is refused before the real
unpickler would try to allocate it.
"""
from __future__ import annotations

import _compat_pickle
import gzip
import importlib
import io
import pickle
import pickletools
import zlib
from pathlib import Path
from typing import Any

from ..errors import CurbnetInputError

MAX_UNCOMPRESSED = 256 << 20   # bytes; a full PandaSet frame (both lidars) unpacks to about 8 MB

# (module, name) as a pickle spells it -> (module, name) of the object it gets. Nothing else loads.
_NEW = {
    ("builtins", "slice"): ("builtins", "slice"),
    ("numpy", "dtype"): ("numpy", "dtype"),
    ("numpy", "ndarray"): ("numpy", "ndarray"),
    ("numpy._core.multiarray", "_reconstruct"): ("numpy._core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "scalar"): ("numpy._core.multiarray", "scalar"),
    ("numpy._core.numeric", "_frombuffer"): ("numpy._core.numeric", "_frombuffer"),
    ("pandas", "DataFrame"): ("pandas", "DataFrame"),
    ("pandas", "Index"): ("pandas", "Index"),
    ("pandas", "RangeIndex"): ("pandas", "RangeIndex"),
    ("pandas._libs.internals", "_unpickle_block"): ("pandas._libs.internals", "_unpickle_block"),
    ("pandas.core.indexes.base", "_new_Index"): ("pandas.core.indexes.base", "_new_Index"),
    ("pandas.core.indexes.base", "Index"): ("pandas", "Index"),
    ("pandas.core.indexes.range", "RangeIndex"): ("pandas", "RangeIndex"),
    ("pandas.core.internals.managers", "BlockManager"): ("pandas.core.internals.managers", "BlockManager"),
    # pandas 3 column names: a StringArray (python storage) rebuilt by its Cython unpickle helper,
    # which only creates subclasses of NDArrayBacked (so only the StringArray allowed here)
    ("pandas._libs.arrays", "__pyx_unpickle_NDArrayBacked"): ("pandas._libs.arrays", "__pyx_unpickle_NDArrayBacked"),
    ("pandas.arrays", "StringArray"): ("pandas.arrays", "StringArray"),
    ("pandas.core.arrays.string_", "StringArray"): ("pandas.arrays", "StringArray"),
    ("pandas", "StringDtype"): ("pandas", "StringDtype"),
    ("pandas.core.arrays.string_", "StringDtype"): ("pandas", "StringDtype"),
    # Python 3 pickles at protocol 2 spell bytes as _codecs.encode(str, "latin1")
    ("_codecs", "encode"): ("_codecs", "encode"),
}
_OLD = {  # numpy 1 / pandas 1 spellings (original PandaSet downloads)
    ("numpy.core.multiarray", "_reconstruct"): ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"): ("numpy._core.multiarray", "scalar"),
    ("numpy.core.numeric", "_frombuffer"): ("numpy._core.numeric", "_frombuffer"),
    ("pandas.core.frame", "DataFrame"): ("pandas", "DataFrame"),
    ("pandas.core.indexes.numeric", "Int64Index"): ("pandas", "Index"),
    ("pandas.core.indexes.numeric", "UInt64Index"): ("pandas", "Index"),
    ("pandas.core.indexes.numeric", "Float64Index"): ("pandas", "Index"),
    ("pandas.core.internals.blocks", "new_block"): ("pandas._libs.internals", "_unpickle_block"),
}
ALLOWED_GLOBALS = {**_NEW, **_OLD}


class RefusedGlobal(pickle.UnpicklingError):
    """The pickle names a global outside the allow-list."""


class _Restricted(pickle.Unpickler):
    def find_class(self, module: str, name: str) -> Any:
        # Python 2 spellings a protocol-0..2 pickle may use (__builtin__.slice), as pickle maps them
        module, name = _compat_pickle.NAME_MAPPING.get((module, name), (module, name))
        module = _compat_pickle.IMPORT_MAPPING.get(module, module)
        target = ALLOWED_GLOBALS.get((module, name))
        if target is None:  # named as written, control characters escaped (the message is one line)
            raise RefusedGlobal(f"{module}.{name}".encode("unicode_escape").decode("ascii")[:120])
        return getattr(importlib.import_module(target[0]), target[1])


def read_gzip(path: Path, limit: int = MAX_UNCOMPRESSED) -> bytes:
    """The whole decompressed content of a gzip file; the CRC and length trailer are checked."""
    try:
        with gzip.open(path, "rb") as f:
            data = f.read(limit + 1)
            if len(data) > limit:
                raise CurbnetInputError(path, f"unpacks to more than {limit >> 20} MB: not a lidar frame")
            f.read(1)  # at EOF: makes sure the trailer (CRC-32, length) was read and checked
    except CurbnetInputError:
        raise
    except FileNotFoundError:
        raise CurbnetInputError(path, "file not found") from None
    except (OSError, EOFError, zlib.error) as exc:  # BadGzipFile is an OSError; CRC errors land here
        raise CurbnetInputError(path, f"corrupt or truncated gzip ({_brief(exc)})") from None
    return data


def loads_restricted(data: bytes, path: Path | str | None = None) -> Any:
    """Unpickle `data` with only ALLOWED_GLOBALS; any other global or malformed stream is an error."""
    try:
        end = None
        for op, _arg, pos in pickletools.genops(data):  # checks every declared length against the data
            end = pos
            if op.name == "STOP":
                break
        if end is None or data[end:end + 1] != b".":
            raise CurbnetInputError(path, "corrupt pickle (no STOP opcode)")
        if end + 1 != len(data):
            raise CurbnetInputError(path, f"corrupt pickle ({len(data) - end - 1} bytes after its end)")
    except CurbnetInputError:
        raise
    except Exception as exc:  # genops raises ValueError on bad opcodes and short data
        raise CurbnetInputError(path, f"corrupt or truncated pickle ({_brief(exc)})") from None
    try:
        return _Restricted(io.BytesIO(data), encoding="latin1").load()
    except RefusedGlobal as exc:
        raise CurbnetInputError(path, f"refused: the pickle wants {exc}, which is not a pandas DataFrame or "
                                      "numpy array part (curbnet never runs code from a data file)") from None
    except MemoryError:
        raise CurbnetInputError(path, "corrupt pickle (declares an object too large for memory)") from None
    except RecursionError:
        raise CurbnetInputError(path, "corrupt pickle (nested too deeply)") from None
    except Exception as exc:  # any failure of an allowed constructor on garbage arguments
        raise CurbnetInputError(path, f"corrupt pickle ({_brief(exc)})") from None


def load_gzip_pickle(path: str | Path) -> Any:
    """The object in a gzipped pickle, decompressed whole (CRC checked), unpickled with the allow-list."""
    path = Path(path)
    if not path.is_file():
        raise CurbnetInputError(path, "file not found")
    return loads_restricted(read_gzip(path), path)


def _brief(exc: BaseException) -> str:
    """One line: the exception's type and the first line of its message (short)."""
    msg = str(exc).splitlines()[0][:120] if str(exc) else ""
    return f"{type(exc).__name__}: {msg}" if msg else type(exc).__name__

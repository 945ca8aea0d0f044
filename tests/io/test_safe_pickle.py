"""The restricted unpickler reads both PandaSet pickle generations, and Scans come out the same."""
from __future__ import annotations

import gzip
import pickle
import pickletools
import shutil
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from curbnet.errors import CurbnetInputError
from curbnet.io.pandaset import PandasetSequence
from curbnet.io.safe_pickle import load_gzip_pickle, loads_restricted

sys.path.insert(0, str(Path(__file__).resolve().parent))
from scan_digests import scan_digest  # noqa: E402

# numpy 2 / pandas 2+ names -> the names numpy 1 / pandas 1 (original PandaSet downloads) wrote
OLD_NAMES = {
    ("numpy._core.multiarray", "_reconstruct"): ("numpy.core.multiarray", "_reconstruct"),
    ("pandas", "DataFrame"): ("pandas.core.frame", "DataFrame"),
    ("pandas", "Index"): ("pandas.core.indexes.base", "Index"),
    ("pandas", "RangeIndex"): ("pandas.core.indexes.range", "RangeIndex"),
    ("pandas._libs.internals", "_unpickle_block"): ("pandas.core.internals.blocks", "new_block"),
}


def globals_of(stream: bytes) -> set[tuple[str, str]]:
    return {tuple(arg.split(" ", 1)) for op, arg, _ in pickletools.genops(stream) if op.name == "GLOBAL"}


def old_generation(df: pd.DataFrame) -> bytes:
    """`df` pickled at protocol 2 (GLOBAL opcodes spell module and name) under the old names."""
    stream = pickle.dumps(df, protocol=2)
    for (m, n), (om, on) in OLD_NAMES.items():
        stream = stream.replace(f"c{m}\n{n}\n".encode(), f"c{om}\n{on}\n".encode())
    return stream


def test_old_generation_stream_loads_equal(pandaset_root):
    df = pd.read_pickle(pandaset_root / "lidar" / "00.pkl.gz").iloc[::50]
    old = old_generation(df)
    names = globals_of(old)
    assert ("numpy.core.multiarray", "_reconstruct") in names and ("pandas.core.frame", "DataFrame") in names
    assert ("__builtin__", "slice") in names and not any(m.startswith("numpy._core") for m, _ in names)
    back = loads_restricted(old, "old.pkl")
    assert type(back) is pd.DataFrame and back.equals(df) and list(back.dtypes) == list(df.dtypes)


def test_real_original_generation_file_loads_equal(pandaset_root):
    """002's cuboid tables were never re-saved: they are original-download pickles (numpy 1 names)."""
    p = pandaset_root / "annotations" / "cuboids" / "00.pkl.gz"
    with gzip.open(p) as f:
        raw = f.read()
    assert ("numpy.core.multiarray", "_reconstruct") in globals_of(raw)
    assert ("pandas.core.frame", "DataFrame") in globals_of(raw)
    with gzip.open(p) as f:
        plain = pickle.load(f)  # trusted here: the shared data set itself
    assert load_gzip_pickle(p).equals(plain)


def test_old_generation_frames_give_identical_scans(pandaset_root, tmp_path):
    """A sequence whose lidar and semseg frames are old-generation pickles gives bit-identical Scans."""
    new = PandasetSequence(pandaset_root)
    (tmp_path / "lidar").mkdir()
    (tmp_path / "annotations" / "semseg").mkdir(parents=True)
    for f in ("poses.json", "timestamps.json"):
        shutil.copy(pandaset_root / "lidar" / f, tmp_path / "lidar" / f)
    for sub in ("lidar", "annotations/semseg"):
        df = pd.read_pickle(pandaset_root / sub / "30.pkl.gz")
        (tmp_path / sub / "30.pkl.gz").write_bytes(gzip.compress(old_generation(df)))
    old = PandasetSequence(tmp_path)
    assert scan_digest(old[0]) == scan_digest(new[new.names.index("30")])


def test_anything_else_is_refused():
    class Evil:
        def __reduce__(self):
            return (print, ("hello",))
    with pytest.raises(CurbnetInputError, match="refused: the pickle wants builtins.print"):
        loads_restricted(pickle.dumps(Evil()), "evil.pkl")
    with pytest.raises(CurbnetInputError, match="refused: the pickle wants collections.OrderedDict"):
        loads_restricted(pickle.dumps(__import__("collections").OrderedDict()), "x.pkl")


def test_crc_is_checked_before_unpickling(tmp_path):
    """A byte of the compressed stream flipped: the gzip CRC fails, whatever the pickle would say."""
    raw = bytearray(gzip.compress(pickle.dumps(pd.DataFrame({"x": np.arange(1000.0)}), protocol=5), mtime=0))
    raw[-8] ^= 0x01   # the CRC-32 itself
    p = tmp_path / "f.pkl.gz"
    p.write_bytes(bytes(raw))
    with pytest.raises(CurbnetInputError, match="corrupt or truncated gzip"):
        load_gzip_pickle(p)

"""Generated corruptions of every input curbnet reads, each run under a command (seeded).

A case copies a valid base input (bases.py), corrupts one thing in it, and names the command to
run on it. Every corruption here changes what the reader would use (mutations that leave the
data as it was, such as a flip in the gzip header's timestamp, are re-drawn), so each one must be
refused. What no reader can detect is not generated: a float in a PCD or pickle payload changed to
another plausible float, under a valid checksum, is just other data.

Families (see FAMILIES): PandaSet lidar pkl bytes, pickle structure and DataFrame contents;
semseg pkl; PandaSet poses.json / timestamps.json; organized PCD header and data; label PNG;
organized poses.json; SemanticKITTI sequence (.bin, .label, times, poses, calib); config YAML;
CLI arguments. `python tests/fuzz/cases.py` prints the counts.
"""
from __future__ import annotations

import gzip
import io
import json
import pickle
import pickletools
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

SEED = 14                    # the number; every case's generator is seeded from it
DEFAULT_SHARE = 0.3          # share of each family in the default (not slow) suite
SUBPROCESS_EVERY = 17        # every 17th case of the slow set runs in a real subprocess...
DEFAULT_SUBPROCESSES = 3     # ...and this many of the default set (each costs 1-2 s of imports, idle)

Mutate = Callable[[Path, np.random.Generator], "str | None"]


@dataclass
class Case:
    family: str
    name: str
    base: str                                   # "pandaset", "organized" (input copied) or "none"
    command: str                                # the curbnet command to run
    mutate: Mutate | None = None                # corrupts the copied input; returns the frame it hit
    argv: Callable[[Path, Path, Path], list] | None = None   # (src, out, work) -> argv, else by command
    index: int = 0                              # seeds the case's generator
    subprocess: bool = False
    default: bool = False
    extra: dict = field(default_factory=dict)

    @property
    def id(self) -> str:
        return f"{self.family}-{self.index:03d}-{self.name}"

    def rng(self) -> np.random.Generator:
        return np.random.default_rng([SEED, zlib.crc32(self.family.encode()), self.index])


# ---------------------------------------------------------------------------------------------
# PandaSet helpers

def pkl_path(src: Path, kind: str, frame: str) -> Path:
    return src / "lidar" / f"{frame}.pkl.gz" if kind == "lidar" else src / "annotations" / "semseg" / f"{frame}.pkl.gz"


def load_frame(src: Path, kind: str, frame: str):
    import pandas as pd
    return pd.read_pickle(pkl_path(src, kind, frame))  # our own valid base file


def save_obj(path: Path, obj) -> None:
    path.write_bytes(gzip.compress(pickle.dumps(obj, protocol=5), mtime=0))


def _frame(rng) -> str:
    return ("00", "01")[int(rng.integers(2))]


def gz_flip(kind: str) -> Mutate:
    """One bit flipped in the deflate stream or trailer (re-drawn until the content is hit)."""
    def mutate(src, rng):
        frame = _frame(rng)
        p = pkl_path(src, kind, frame)
        raw = p.read_bytes()
        plain = gzip.decompress(raw)
        while True:
            m = bytearray(raw)
            at = int(rng.integers(10, len(raw)))  # 10: after the header (magic, flags, mtime, OS)
            m[at] ^= 1 << int(rng.integers(8))
            try:
                if gzip.decompress(bytes(m)) == plain:
                    continue  # a flip in the last byte's padding bits: nothing changed
            except Exception:
                pass
            p.write_bytes(bytes(m))
            return frame
    return mutate


def raw_edit(kind: str, fn: Callable[[bytes, np.random.Generator], bytes]) -> Mutate:
    """The frame file's bytes replaced by fn(bytes, rng)."""
    def mutate(src, rng):
        frame = _frame(rng)
        p = pkl_path(src, kind, frame)
        p.write_bytes(fn(p.read_bytes(), rng))
        return frame
    return mutate


def gz_truncate(kind: str) -> Mutate:
    return raw_edit(kind, lambda raw, rng: raw[:int(rng.integers(0, len(raw) - 1))])


def gz_append(kind: str) -> Mutate:
    return raw_edit(kind, lambda raw, rng: raw + rng.integers(1, 256, int(rng.integers(1, 64))).astype(np.uint8).tobytes())


def gz_replace(kind: str, what: str) -> Mutate:
    def mutate(src, rng):
        frame = _frame(rng)
        p = pkl_path(src, kind, frame)
        if what == "empty":
            p.write_bytes(b"")
        elif what == "random":
            p.write_bytes(rng.integers(0, 256, 5000).astype(np.uint8).tobytes())
        elif what == "plain-pickle":  # not gzipped at all
            p.write_bytes(gzip.decompress(p.read_bytes()))
        elif what == "gzip-of-garbage":
            p.write_bytes(gzip.compress(rng.integers(0, 256, 5000).astype(np.uint8).tobytes(), mtime=0))
        elif what == "huge-string":  # a pickle declaring a 2^62-byte string / bytearray
            op = (b"\x8e", b"\x96", b"\x8d")[int(rng.integers(3))]
            p.write_bytes(gzip.compress(b"\x80\x05" + op + struct.pack("<Q", 1 << 62) + b"abc.", mtime=0))
        elif what == "deep-nesting":
            p.write_bytes(gzip.compress(b"\x80\x04" + b"]" * 200_000 + b".", mtime=0))
        elif what == "trailing-pickle-bytes":
            p.write_bytes(gzip.compress(gzip.decompress(p.read_bytes()) + b"N.", mtime=0))
        elif what == "gzip-bomb":  # unpacks to far more than any lidar frame: 300 members of 1 MB zeros
            p.write_bytes(gzip.compress(b"\0" * (1 << 20), mtime=0) * 300)
        return frame
    return mutate


def _payload_spans(plain: bytes) -> list[tuple[int, int]]:
    """Byte ranges of large array payloads inside a pickle (floats a flip would just change)."""
    spans = []
    ops = list(pickletools.genops(plain))
    for (op, arg, pos), nxt in zip(ops, ops[1:] + [(None, None, len(plain))]):
        if isinstance(arg, (bytes, bytearray)) and len(arg) > 256:
            spans.append((nxt[2] - len(arg), nxt[2]))
    return spans


def _same_frame(a, b) -> bool:
    import pandas as pd
    if type(a) is not type(b) or not isinstance(a, pd.DataFrame):
        return False
    if list(map(str, a.columns)) != list(map(str, b.columns)) or list(a.dtypes) != list(b.dtypes) or a.shape != b.shape:
        return False
    return all(np.array_equal(a[c].to_numpy(), b[c].to_numpy(), equal_nan=a[c].dtype.kind == "f") for c in a.columns)


def pickle_flip(kind: str) -> Mutate:
    """A byte of the pickle's structure (opcodes, names, dtypes, shapes) changed, re-gzipped with a
    valid CRC; re-drawn until the DataFrame it gives differs from the original."""
    def mutate(src, rng):
        from curbnet.errors import CurbnetInputError
        from curbnet.io.safe_pickle import loads_restricted
        frame = _frame(rng)
        p = pkl_path(src, kind, frame)
        plain = gzip.decompress(p.read_bytes())
        original = loads_restricted(plain)
        spans = _payload_spans(plain)
        structure = np.array([i for i in range(len(plain)) if not any(a <= i < b for a, b in spans)]) \
            if len(plain) < 20000 else None
        if structure is None:  # large file: structure = outside the payload spans, built by ranges
            edges = [0] + [x for s in spans for x in s] + [len(plain)]
            structure = np.concatenate([np.arange(a, b) for a, b in zip(edges[::2], edges[1::2])])
        for _ in range(200):
            m = bytearray(plain)
            at = int(structure[int(rng.integers(structure.size))])
            m[at] = (m[at] + int(rng.integers(1, 256))) % 256
            try:
                if _same_frame(loads_restricted(bytes(m)), original):
                    continue
            except CurbnetInputError:
                pass
            p.write_bytes(gzip.compress(bytes(m), mtime=0))
            return frame
        raise RuntimeError("no effective pickle flip found")
    return mutate


def df_mutation(kind: str, fn: Callable) -> Mutate:
    """The frame's DataFrame (or what replaces it) changed by `fn(df, rng)`, pickled and gzipped validly."""
    def mutate(src, rng):
        frame = _frame(rng)
        df = load_frame(src, kind, frame)
        save_obj(pkl_path(src, kind, frame), fn(df, rng))
        return frame
    return mutate


def _set(col: str, values) -> Callable:
    def fn(df, rng):
        df = df.copy()
        v = values(df, rng) if callable(values) else values
        df[col] = v
        return df
    return fn


def _set_some(col: str, value, share: float = 0.01) -> Callable:
    def fn(df, rng):
        df = df.copy()
        a = df[col].to_numpy().copy()
        idx = rng.choice(len(a), max(1, int(share * len(a))), replace=False)
        a = a.astype(np.float64) if isinstance(value, float) and a.dtype.kind != "f" else a
        a[idx] = value
        df[col] = a
        return df
    return fn


def _lidar_mutations() -> list[tuple[str, Callable]]:
    import pandas as pd
    muts: list[tuple[str, Callable]] = []
    for c in "xyzitd":
        muts.append((f"drop-{c}", lambda df, rng, c=c: df.drop(columns=[c])))
        muts.append((f"string-{c}", _set(c, lambda df, rng, c=c: df[c].astype(str))))
        muts.append((f"none-{c}", _set(c, lambda df, rng: [None] * len(df))))
        muts.append((f"duplicate-{c}", lambda df, rng, c=c: pd.concat([df, df[[c]]], axis=1)))
    muts += [
        ("rename-x", lambda df, rng: df.rename(columns={"x": "X"})),
        ("t-one-nan", _set_some("t", np.nan, 0.0)),
        ("t-some-nan", _set_some("t", np.nan, 0.05)),
        ("t-all-nan", _set("t", np.nan)),
        ("t-inf", _set_some("t", np.inf, 0.0)),
        ("t-all-equal", _set("t", lambda df, rng: np.full(len(df), df["t"].iloc[0]))),
        ("t-zero", _set("t", 0.0)),
        ("t-one-zero", _set_some("t", 0.0, 0.0)),
        ("t-one-1e300", _set_some("t", 1e300, 0.0)),
        ("t-all-1e300", _set("t", 1e300)),
        ("t-shift-100s", _set("t", lambda df, rng: df["t"] + 100.0)),
        ("t-span-10s", _set("t", lambda df, rng: df["t"].min() + (df["t"] - df["t"].min()) * 100)),
        ("t-int", _set("t", lambda df, rng: df["t"].astype(np.int64))),
        ("one-row", lambda df, rng: df.iloc[:1]),
        ("fifty-rows", lambda df, rng: df.iloc[:50]),
        ("zero-rows", lambda df, rng: df.iloc[:0]),
        ("d-two", _set_some("d", 2, 0.01)),
        ("d-all-gt", _set("d", np.int8(1))),
        ("d-float", _set("d", lambda df, rng: df["d"].astype(np.float64))),
        ("d-nan", _set_some("d", np.nan, 0.01)),
        ("x-huge", _set_some("x", 1e30, 0.0)),
        ("z-inf", _set_some("z", np.inf, 0.001)),
        ("xyz-all-nan", lambda df, rng: df.assign(x=np.nan, y=np.nan, z=np.nan)),
        ("xyz-int", lambda df, rng: df.astype({"x": np.int64, "y": np.int64, "z": np.int64})),
        ("x-complex", _set("x", lambda df, rng: df["x"].astype(np.complex128))),
        ("y-bool", _set("y", lambda df, rng: df["y"] > 0)),
        ("i-negative", _set_some("i", -5.0, 0.01)),
        ("i-1e6", _set_some("i", 1e6, 0.01)),
        ("i-nan", _set_some("i", np.nan, 0.01)),
        ("multiindex-columns", lambda df, rng: df.set_axis(pd.MultiIndex.from_tuples([(c, c) for c in df.columns]), axis=1)),
        ("int-column-names", lambda df, rng: df.set_axis(range(df.shape[1]), axis=1)),
        ("a-series", lambda df, rng: df["x"]),
        ("a-dict", lambda df, rng: {c: df[c].to_numpy() for c in df.columns}),
        ("an-ndarray", lambda df, rng: df.to_numpy()),
        ("a-list", lambda df, rng: [1, 2, 3]),
        ("none", lambda df, rng: None),
    ]
    return muts


def _semseg_mutations() -> list[tuple[str, Callable]]:
    import pandas as pd
    return [
        ("class-float", _set("class", lambda df, rng: df["class"].astype(np.float64))),
        ("class-nan", _set_some("class", np.nan, 0.01)),
        ("class-string", _set("class", lambda df, rng: df["class"].astype(str))),
        ("class-none", _set("class", lambda df, rng: [None] * len(df))),
        ("class-bool", _set("class", lambda df, rng: df["class"] > 7)),
        ("class-43", _set_some("class", 43, 0.001)),
        ("class-0", _set_some("class", 0, 0.001)),
        ("class-minus-1", _set_some("class", -1, 0.001)),
        ("class-255", _set_some("class", 255, 0.001)),
        ("class-1000", _set_some("class", 1000, 0.001)),
        ("class-uint64-max", _set("class", lambda df, rng: np.full(len(df), 2**64 - 1, np.uint64))),
        ("rows-fewer", lambda df, rng: df.iloc[:-3]),
        ("rows-more", lambda df, rng: pd.concat([df, df.iloc[:3]], ignore_index=True)),
        ("rows-none", lambda df, rng: df.iloc[:0]),
        ("drop-class", lambda df, rng: df.rename(columns={"class": "label"})),
        ("duplicate-class", lambda df, rng: pd.concat([df, df], axis=1)),
        ("a-series", lambda df, rng: df["class"]),
        ("an-ndarray", lambda df, rng: df.to_numpy()),
        ("a-string", lambda df, rng: "class"),
    ]


# ---------------------------------------------------------------------------------------------
# PandaSet poses.json / timestamps.json

def json_edit(name: str, fn: Callable, raw: bool = False) -> Mutate:
    def mutate(src, rng):
        p = src / "lidar" / name
        if raw:
            p.write_bytes(fn(p.read_bytes(), rng))
        else:
            p.write_text(json.dumps(fn(json.loads(p.read_text()), rng)))
        return None
    return mutate


def _at(rng, n: int) -> int:
    return int(rng.integers(0, 2)) if rng.random() < 0.5 else int(rng.integers(0, n))  # often frames 00/01


def _ts_mutations() -> list[tuple[str, Callable, bool]]:
    def put(value):
        def fn(t, rng):
            t = list(t)
            t[_at(rng, len(t))] = value
            return t
        return fn

    def swap(t, rng):
        t = list(t)
        k = _at(rng, len(t) - 1)
        t[k], t[k + 1] = t[k + 1], t[k]
        return t

    def dup(t, rng):
        t = list(t)
        k = _at(rng, len(t) - 1)
        t[k + 1] = t[k]
        return t

    return [
        ("swap", swap, False), ("duplicate", dup, False),
        ("nan", put(float("nan")), False), ("inf", put(float("inf")), False), ("minus-inf", put(float("-inf")), False),
        ("string", lambda t, rng: [str(v) for v in t], False), ("one-string", put("1557539956.5"), False),
        ("null", put(None), False), ("bool", put(True), False), ("nested", lambda t, rng: [t], False),
        ("nested-entry", put([1.0]), False), ("empty", lambda t, rng: [], False), ("dict", lambda t, rng: {"t": t}, False),
        ("number", lambda t, rng: 1.5, False), ("fewer", lambda t, rng: t[:1], False),
        ("more", lambda t, rng: t + [t[-1] + 0.1], False), ("reversed", lambda t, rng: t[::-1], False),
        ("huge-int", lambda t, rng: t, "1e400"),
        ("truncated", lambda b, rng: b[:len(b) // 2], True), ("not-utf8", lambda b, rng: b"\xff\xfe" + b, True),
        ("deep", lambda b, rng: b"[" * 100_000 + b"]" * 100_000, True),
    ]


def _pose_mutations() -> list[tuple[str, Callable, bool]]:
    def edit(path, value):
        def fn(poses, rng):
            e = poses[_at(rng, len(poses))]
            *keys, last = path
            for k in keys:
                e = e[k]
            e[last] = value
            return poses
        return fn

    def scale_q(poses, rng):
        e = poses[_at(rng, len(poses))]["heading"]
        for k in "wxyz":
            e[k] *= 2.0
        return poses

    def zero_q(poses, rng):
        poses[_at(rng, len(poses))]["heading"] = {"w": 0.0, "x": 0.0, "y": 0.0, "z": 0.0}
        return poses

    def drop(path):
        def fn(poses, rng):
            e = poses[_at(rng, len(poses))]
            *keys, last = path
            for k in keys:
                e = e[k]
            del e[last]
            return poses
        return fn

    return [
        ("q-nan", edit(("heading", "w"), float("nan")), False), ("q-zero", zero_q, False), ("q-scaled", scale_q, False),
        ("q-inf", edit(("heading", "z"), float("inf")), False), ("q-string", edit(("heading", "x"), "0.1"), False),
        ("q-null", edit(("heading", "y"), None), False), ("q-list", edit(("heading",), [1, 0, 0, 0]), False),
        ("p-nan", edit(("position", "x"), float("nan")), False), ("p-inf", edit(("position", "z"), float("-inf")), False),
        ("p-string", edit(("position", "y"), "north"), False), ("p-bool", edit(("position", "x"), False), False),
        ("p-nested", edit(("position", "x"), [0.0]), False), ("no-heading", drop(("heading",)), False),
        ("no-position-x", drop(("position", "x")), False), ("entry-string", lambda p, rng: p[:1] + ["pose"] + p[2:], False),
        ("entry-list", lambda p, rng: [[1, 2, 3]] + p[1:], False), ("empty", lambda p, rng: [], False),
        ("dict", lambda p, rng: {"poses": p}, False), ("fewer", lambda p, rng: p[:1], False),
        ("more", lambda p, rng: p + p[-1:], False), ("huge-int", lambda p, rng: p, "1e400"),
        ("truncated", lambda b, rng: b[:len(b) - 7], True), ("garbage", lambda b, rng: b"\x00\x01binary", True),
    ]


def json_huge(name: str) -> Mutate:
    """A number beyond float range (1e400 parses as inf; 10**400 as a huge int)."""
    def mutate(src, rng):
        p = src / "lidar" / name
        text = p.read_text()
        if name == "timestamps.json":
            t = json.loads(text)
            t[_at(rng, len(t))] = "__HUGE__"
            text = json.dumps(t)
        else:
            poses = json.loads(text)
            poses[_at(rng, len(poses))]["position"]["x"] = "__HUGE__"
            text = json.dumps(poses)
        huge = "1e400" if rng.random() < 0.5 else "1" + "0" * 400
        p.write_text(text.replace('"__HUGE__"', huge))
        return None
    return mutate


# ---------------------------------------------------------------------------------------------
# Organized layout: PCD, label PNG, poses.json

def _split_pcd(raw: bytes) -> tuple[list[str], bytes]:
    at = raw.index(b"\nDATA ")
    end = raw.index(b"\n", at + 1) + 1
    return raw[:end].decode("ascii").splitlines(), raw[end:]


def pcd_edit(fn: Callable[[list[str], bytes, np.random.Generator], tuple[list[str], bytes]]) -> Mutate:
    def mutate(src, rng):
        frame = ("000", "001")[int(rng.integers(2))]
        p = src / "lidar" / f"{frame}.pcd"
        head, body = _split_pcd(p.read_bytes())
        head, body = fn(head, body, rng)
        p.write_bytes(("\n".join(head) + "\n").encode("latin1") + body)
        return frame
    return mutate


def _hline(head: list[str], key: str, value: str) -> list[str]:
    return [f"{key} {value}" if ln.split()[0] == key else ln for ln in head]


def _field_col(head, field_name, key, value):
    fields = next(ln for ln in head if ln.startswith("FIELDS")).split()[1:]
    k = fields.index(field_name)
    row = next(ln for ln in head if ln.startswith(key)).split()[1:]
    row[k] = value
    return _hline(head, key, " ".join(row))


def _pcd_header_mutations() -> list[tuple[str, Callable]]:
    def keep(body):
        return body

    def hdr(fn):
        return lambda h, b, rng: (fn(h, rng), b)

    def width_of(h):
        return int(next(ln for ln in h if ln.startswith("WIDTH")).split()[1])

    def height_of(h):
        return int(next(ln for ln in h if ln.startswith("HEIGHT")).split()[1])

    return [
        ("type-u-x", hdr(lambda h, rng: _field_col(h, "x", "TYPE", "U"))),
        ("type-u-all", hdr(lambda h, rng: _hline(h, "TYPE", "U U U U"))),
        ("type-i-z", hdr(lambda h, rng: _field_col(h, "z", "TYPE", "I"))),
        ("type-x-intensity", hdr(lambda h, rng: _field_col(h, "intensity", "TYPE", "X"))),
        ("size-8-all", hdr(lambda h, rng: _hline(h, "SIZE", "8 8 8 8"))),
        ("size-8-x", hdr(lambda h, rng: _field_col(h, "x", "SIZE", "8"))),
        ("size-2-y", hdr(lambda h, rng: _field_col(h, "y", "SIZE", "2"))),
        ("size-0", hdr(lambda h, rng: _field_col(h, "x", "SIZE", "0"))),
        ("count-2-x", hdr(lambda h, rng: _field_col(h, "x", "COUNT", "2"))),
        ("count-0", hdr(lambda h, rng: _field_col(h, "z", "COUNT", "0"))),
        ("points-plus-1", hdr(lambda h, rng: _hline(h, "POINTS", str(width_of(h) * height_of(h) + 1)))),
        ("points-minus-1", hdr(lambda h, rng: _hline(h, "POINTS", str(width_of(h) * height_of(h) - 1)))),
        ("points-double", hdr(lambda h, rng: _hline(h, "POINTS", str(2 * width_of(h) * height_of(h))))),
        ("points-text", hdr(lambda h, rng: _hline(h, "POINTS", "many"))),
        ("width-minus-1", hdr(lambda h, rng: _hline(h, "WIDTH", str(width_of(h) - 1)))),
        ("height-double", hdr(lambda h, rng: _hline(h, "HEIGHT", str(2 * height_of(h))))),
        ("width-and-points", hdr(lambda h, rng: _hline(_hline(h, "WIDTH", "1000"), "POINTS", str(1000 * height_of(h))))),
        ("height-1", hdr(lambda h, rng: _hline(_hline(h, "HEIGHT", "1"), "WIDTH", str(width_of(h) * height_of(h))))),
        ("fields-rename", hdr(lambda h, rng: _hline(h, "FIELDS", "x y z i"))),
        ("fields-repeat", hdr(lambda h, rng: _hline(h, "FIELDS", "x y z z"))),
        ("fields-three", hdr(lambda h, rng: _hline(h, "FIELDS", "x y z"))),
        ("data-ascii", hdr(lambda h, rng: _hline(h, "DATA", "ascii"))),
        ("data-compressed", hdr(lambda h, rng: _hline(h, "DATA", "binary_compressed"))),
        ("data-unknown", hdr(lambda h, rng: _hline(h, "DATA", "zip"))),
        ("no-size-line", hdr(lambda h, rng: [ln for ln in h if not ln.startswith("SIZE")])),
        ("no-data-line", lambda h, b, rng: ([ln for ln in h if not ln.startswith("DATA")], b)),
        ("line-twice", hdr(lambda h, rng: h[:3] + h[2:])),
        ("non-ascii", hdr(lambda h, rng: [h[0] + "\u00e9"] + h[1:])),
        ("eleven-lines", hdr(lambda h, rng: h[:-1] + ["EXTRA 1"] + h[-1:])),
        ("empty-file", lambda h, b, rng: ([], b"")),
    ]


def _pcd_data_mutations() -> list[tuple[str, Callable]]:
    def cells(body):
        return np.frombuffer(body, np.float32).reshape(-1, 4).copy()

    def edit(fn):
        def go(h, b, rng):
            a = cells(b)
            fn(a, rng)
            return h, a.tobytes()
        return go

    def valid_rows(a, rng, k=1):
        v = np.flatnonzero(np.isfinite(a[:, :3]).all(1))
        return rng.choice(v, k, replace=False)

    def set_cols(cols, value, k=1):
        def fn(a, rng):
            a[np.ix_(valid_rows(a, rng, k), cols)] = value
        return edit(fn)

    def all_nan(a, rng):
        a[:] = np.nan

    def all_zero(a, rng):
        a[:] = 0

    def random_bits(a, rng):
        a.view(np.uint32)[:] = rng.integers(0, 2**32, a.size, dtype=np.uint64).astype(np.uint32).reshape(a.shape)

    return [
        ("truncate-1", lambda h, b, rng: (h, b[:-1])),
        ("truncate-half", lambda h, b, rng: (h, b[:len(b) // 2])),
        ("truncate-all", lambda h, b, rng: (h, b"")),
        ("append-4", lambda h, b, rng: (h, b + b"\0\0\0\0")),
        ("append-row", lambda h, b, rng: (h, b + b[:16])),
        ("all-zero", edit(all_zero)),
        ("all-nan", edit(all_nan)),
        ("random-bits", edit(random_bits)),
        ("cell-at-origin", set_cols([0, 1, 2], 0.0)),
        ("cells-at-origin", set_cols([0, 1, 2], 0.0, 500)),
        ("partial-nan-x", set_cols([0], np.nan)),
        ("partial-nan-yz", set_cols([1, 2], np.nan, 20)),
        ("inf-z", set_cols([2], np.inf)),
        ("minus-inf-x", set_cols([0], -np.inf, 3)),
        ("huge-x", set_cols([0], 1e30)),
        ("far-2km", set_cols([1], 2000.0)),
        ("intensity-negative", set_cols([3], -1.0, 10)),
        ("intensity-nan", set_cols([3], np.nan, 10)),
        ("intensity-inf", set_cols([3], np.inf)),
    ]


def png_edit(fn: Callable[[bytes, np.random.Generator], bytes]) -> Mutate:
    def mutate(src, rng):
        frame = ("000", "001")[int(rng.integers(2))]
        p = src / "labels" / f"{frame}.png"
        p.write_bytes(fn(p.read_bytes(), rng))
        return frame
    return mutate


def _png_mutations() -> list[tuple[str, Callable]]:
    from PIL import Image

    def decoded(raw):
        with Image.open(io.BytesIO(raw)) as im:
            return np.asarray(im)

    def resave(fn, mode=None):
        def go(raw, rng):
            a = fn(decoded(raw), rng)
            b = io.BytesIO()
            Image.fromarray(a, mode=mode).save(b, format="PNG") if mode else Image.fromarray(a).save(b, format="PNG")
            return b.getvalue()
        return go

    def flip(raw, rng):
        m = bytearray(raw)
        at = int(rng.integers(8, len(raw)))
        m[at] ^= 1 << int(rng.integers(8))
        return bytes(m)

    def put_id(value):
        def fn(a, rng):
            a = a.copy()
            a[int(rng.integers(a.shape[0])), int(rng.integers(a.shape[1]))] = value
            return a
        return fn

    def jpeg(raw, rng):
        b = io.BytesIO()
        Image.fromarray(decoded(raw)).save(b, format="JPEG")
        return b.getvalue()

    return [
        ("truncate", lambda raw, rng: raw[:int(rng.integers(8, len(raw) - 1))]),
        ("flip-1", flip), ("flip-2", flip), ("flip-3", flip), ("flip-4", flip), ("flip-5", flip), ("flip-6", flip),
        ("empty", lambda raw, rng: b""),
        ("random", lambda raw, rng: rng.integers(0, 256, 4000).astype(np.uint8).tobytes()),
        ("trailing-bytes", lambda raw, rng: raw + b"extra"),
        ("jpeg", jpeg),
        ("narrower", resave(lambda a, rng: a[:, :-1].copy())),
        ("shorter", resave(lambda a, rng: a[:-2].copy())),
        ("rgb", resave(lambda a, rng: np.repeat(a[..., None], 3, axis=2))),
        ("16-bit", resave(lambda a, rng: a.astype(np.uint16) * 300)),
        ("id-14", resave(put_id(14))),
        ("id-255", resave(put_id(255))),
    ]


def org_poses_edit(fn: Callable, raw: bool = False) -> Mutate:
    def mutate(src, rng):
        p = src / "poses.json"
        if raw:
            p.write_bytes(fn(p.read_bytes(), rng))
        else:
            p.write_text(json.dumps(fn(json.loads(p.read_text()), rng)))
        return None
    return mutate


def _org_pose_mutations() -> list[tuple[str, Callable, bool]]:
    def entry(fn):
        def go(body, rng):
            fn(body[int(rng.integers(len(body)))], rng)
            return body
        return go

    def set_key(key, value):
        return entry(lambda e, rng: e.__setitem__(key, value))

    def pose_cell(r, c, value):
        return entry(lambda e, rng: e["pose"][r].__setitem__(c, value))

    def scale_rot(e, rng):
        e["pose"] = [[v * (2.0 if i < 3 and j < 3 else 1.0) for j, v in enumerate(row)] for i, row in enumerate(e["pose"])]

    def reflect(e, rng):
        e["pose"][2] = [-v if j < 3 else v for j, v in enumerate(e["pose"][2])]

    def shear(e, rng):
        e["pose"][0][1] += 0.1

    def swap_ts(body, rng):
        body[0]["timestamp"], body[1]["timestamp"] = body[1]["timestamp"], body[0]["timestamp"]
        return body

    def dup_ts(body, rng):
        body[1]["timestamp"] = body[0]["timestamp"]
        return body

    def dup_name(body, rng):
        body[1]["name"] = body[0]["name"]
        return body

    return [
        ("ts-nan", set_key("timestamp", float("nan")), False), ("ts-string", set_key("timestamp", "0.1"), False),
        ("ts-null", set_key("timestamp", None), False), ("ts-bool", set_key("timestamp", True), False),
        ("ts-swap", swap_ts, False), ("ts-duplicate", dup_ts, False),
        ("name-int", set_key("name", 7), False), ("name-duplicate", dup_name, False),
        ("pose-3x4", entry(lambda e, rng: e.__setitem__("pose", e["pose"][:3])), False),
        ("pose-flat", entry(lambda e, rng: e.__setitem__("pose", sum(e["pose"], []))), False),
        ("pose-nan", pose_cell(0, 3, float("nan")), False), ("pose-inf", pose_cell(1, 1, float("inf")), False),
        ("pose-string", pose_cell(2, 2, "1"), False), ("pose-null", pose_cell(0, 0, None), False),
        ("pose-scaled", entry(scale_rot), False), ("pose-reflected", entry(reflect), False),
        ("pose-sheared", entry(shear), False), ("pose-last-row", pose_cell(3, 0, 0.5), False),
        ("no-pose-key", entry(lambda e, rng: e.pop("pose")), False),
        ("missing-frame", lambda body, rng: body[:1], False), ("empty-list", lambda body, rng: [], False),
        ("dict", lambda body, rng: {"frames": body}, False), ("entry-number", lambda body, rng: [1] + body[1:], False),
        ("truncated", lambda b, rng: b[:len(b) // 3], True), ("not-json", lambda b, rng: b"poses: yes", True),
    ]


# ---------------------------------------------------------------------------------------------
# SemanticKITTI sequence folder: velodyne/*.bin, labels/*.label, times.txt, calib.txt, poses.txt

def kitti_edit(kind: str, fn: Callable) -> Mutate:
    """kind "bin" / "label": fn(array, rng) -> array or bytes for one frame; "times" / "poses" /
    "calib": fn(list of lines, rng) -> list of lines (or bytes) of that text file."""
    def mutate(src, rng):
        if kind in ("bin", "label"):
            frame = ("000000", "000001")[int(rng.integers(2))]
            p = src / ("velodyne" if kind == "bin" else "labels") / f"{frame}.{kind}"
            a = np.fromfile(p, np.float32).reshape(-1, 4) if kind == "bin" else np.fromfile(p, np.uint32)
            out = fn(a.copy(), rng)
            p.write_bytes(out if isinstance(out, bytes) else out.tobytes())
            return frame
        p = src / f"{kind}.txt"
        out = fn(p.read_text().splitlines(), rng)
        p.write_bytes(out if isinstance(out, bytes) else ("\n".join(out) + "\n").encode())
        return None
    return mutate


def _kitti_mutations() -> list[tuple[str, str, Callable]]:
    def pts(cols, value, k=1):
        def fn(a, rng):
            a[np.ix_(rng.choice(len(a), k, replace=False), cols)] = value
            return a
        return fn

    def lab(value, k=1):
        def fn(a, rng):
            a[rng.choice(len(a), k, replace=False)] = value
            return a
        return fn

    def line_put(text):
        def fn(lines, rng):
            lines[int(rng.integers(len(lines)))] = text
            return lines
        return fn

    def scale_pose(lines, rng):
        v = [float(x) for x in lines[1].split()]
        lines[1] = " ".join(str(x * (1.5 if k % 4 != 3 else 1)) for k, x in enumerate(v))
        return lines

    return [
        ("bin", "truncate-3", lambda a, rng: a.tobytes()[:-3]), ("bin", "empty", lambda a, rng: b""),
        ("bin", "append-5", lambda a, rng: a.tobytes() + b"12345"), ("bin", "nan-x", pts([0], np.nan)),
        ("bin", "nan-all", pts([0, 1, 2, 3], np.nan, 500)), ("bin", "inf-z", pts([2], np.inf)),
        ("bin", "huge-y", pts([1], 1e30)), ("bin", "far-2km", pts([0], 2000.0)),
        ("bin", "remission-negative", pts([3], -0.5, 10)), ("bin", "remission-nan", pts([3], np.nan)),
        ("bin", "all-zero", lambda a, rng: np.zeros_like(a)), ("bin", "all-nan", lambda a, rng: np.full_like(a, np.nan)),
        ("bin", "random-bits", lambda a, rng: rng.integers(0, 2**32, a.size, dtype=np.uint64).astype(np.uint32)),
        ("label", "truncate-2", lambda a, rng: a.tobytes()[:-2]), ("label", "one-fewer", lambda a, rng: a[:-1]),
        ("label", "one-more", lambda a, rng: np.append(a, a[:1])), ("label", "empty", lambda a, rng: b""),
        ("label", "id-5000", lab(5000)), ("label", "id-300", lab(300)), ("label", "id-2", lab(2, 50)),
        ("label", "random-bits", lambda a, rng: rng.integers(0, 2**32, a.size, dtype=np.uint64).astype(np.uint32)),
        ("times", "swap", lambda ln, rng: ln[::-1]), ("times", "duplicate", lambda ln, rng: [ln[0]] * len(ln)),
        ("times", "nan", line_put("nan")), ("times", "inf", line_put("inf")), ("times", "string", line_put("noon")),
        ("times", "two-numbers", line_put("0.1 0.2")), ("times", "empty", lambda ln, rng: []),
        ("times", "fewer", lambda ln, rng: ln[:1]), ("times", "binary", lambda ln, rng: b"\xff\xfe\x00"),
        ("poses", "eleven-numbers", lambda ln, rng: [" ".join(ln[0].split()[:11])] + ln[1:]),
        ("poses", "nan", lambda ln, rng: [ln[0].replace(ln[0].split()[3], "nan", 1)] + ln[1:]),
        ("poses", "string", line_put("identity")), ("poses", "fewer", lambda ln, rng: ln[:1]),
        ("poses", "scaled-rotation", scale_pose), ("poses", "empty", lambda ln, rng: []),
        ("calib", "no-tr", lambda ln, rng: ["P0: " + " ".join(["0"] * 12)]),
        ("calib", "tr-eleven", lambda ln, rng: [" ".join(ln[0].split()[:12])]),
        ("calib", "tr-not-rotation", lambda ln, rng: ["Tr: " + " ".join(["1"] * 12)]),
        ("calib", "garbage", lambda ln, rng: b"\x00\x01\x02"),
    ]


# ---------------------------------------------------------------------------------------------
# Config YAML and CLI arguments

# (yaml text, what it breaks); every one must be refused when detect loads it
CONFIG_TEXTS = [
    ("roi:\n  x_max: fast\n", "string-for-float"), ("roi:\n  x_max: [1, 2]\n", "list-for-float"),
    ("roi:\n  x_max: {a: 1}\n", "mapping-for-float"), ("roi:\n  x_max: true\n", "bool-for-float"),
    ("roi:\n  x_max: null\n", "null-for-float"), ("roi:\n  x_max: .nan\n", "nan"), ("roi:\n  x_max: .inf\n", "inf"),
    ("roi:\n  x_min: -.inf\n", "minus-inf"), ("roi:\n  x_max: 1" + "0" * 400 + "\n", "huge-int"),
    ("roi:\n  x_max: -40\n", "max-below-min"), ("roi:\n  min_range: -1\n", "negative-range"),
    ("roi: 5\n", "section-scalar"), ("roi: [1, 2]\n", "section-list"), ("- 1\n- 2\n", "top-list"),
    ("42\n", "top-scalar"), ("roi:\n  x_maxx: 3\n", "unknown-key"), ("bogus: 1\n", "unknown-section"),
    ("roi:\n  x_max: [1\n", "bad-yaml"), ("roi:\n\tx_max: 3\n", "tab-indent"), ("\x00\x01\x02\x03", "binary"),
    ("!!python/object/apply:os.system ['echo pwned']\n", "python-tag"),
    ("roi: !!python/object/new:dict {}\n", "python-tag-nested"),
    ("queue_frames: 2.5\n", "float-for-int"), ("queue_frames: '3'\n", "string-for-int"), ("queue_frames: 0\n", "zero-frames"),
    ("max_gap_s: -0.1\n", "negative-gap"), ("registration:\n  enabled: 1\n", "int-for-bool"),
    ("registration:\n  enabled: 'yes please'\n", "string-for-bool"), ("registration:\n  voxel: 0\n", "zero-voxel"),
    ("registration:\n  thin: 0\n", "zero-thin"), ("registration:\n  max_iterations: -3\n", "negative-iterations"),
    ("registration:\n  min_fitness: 1.5\n", "fitness-above-1"), ("road_angles:\n  sector_deg: 7\n", "sector-not-dividing"),
    ("road_angles:\n  median_size: 0\n", "zero-median"), ("road_angles:\n  open_fraction: 2\n", "fraction-above-1"),
    ("features:\n  side_near: 2\n  side_far: 1\n", "near-beyond-far"), ("features:\n  window_m: 0\n", "zero-window"),
    ("features:\n  agree_min: 0\n", "zero-agree"), ("features:\n  raised_share: 1.5\n", "share-above-1"),
    ("features:\n  agree_tol: fast\n", "string-for-tolerance"), ("features:\n  continuity_k: -2\n", "negative-k"),
    ("features:\n  score_min: 0.95\n  score_confident: 0.9\n", "score-order"),
    ("features:\n  max_window_points: 0\n", "zero-window-points"), ("fitting:\n  iterations: 0\n", "zero-iterations"),
    ("fitting:\n  min_inliers: 2\n", "too-few-inliers"), ("fitting:\n  seed: -1\n", "negative-seed"),
    ("fitting:\n  max_points: 0\n", "zero-points"), ("fitting:\n  inner_bin: -2\n", "negative-bin"),
    ("tracking:\n  meas_std: [1, 2]\n", "tuple-too-short"), ("tracking:\n  meas_std: [0, 0.1, 0.1]\n", "zero-noise"),
    ("tracking:\n  dt: 0\n", "zero-dt"), ("tracking:\n  init_std: [1, 1, 1, 1]\n", "tuple-too-long"),
    ("tracking:\n  accel_std: [-1, 0.1, 1]\n", "negative-noise"), ("tracking:\n  pause_after: 0\n", "zero-pause"),
    ("tracking:\n  max_coast: -1\n", "negative-coast"), ("support_points: -3\n", "negative-support"),
]


def cli_cases() -> list[tuple[str, str, Callable[[Path, Path, Path], list]]]:
    """(name, command, argv(src, out, work)) for bad arguments; src is the organized base."""
    return [
        ("threads-0", "detect", lambda s, o, w: ["detect", s, "--out", o, "--threads", "0"]),
        ("threads-minus", "detect", lambda s, o, w: ["detect", s, "--out", o, "--threads", "-1"]),
        ("threads-text", "detect", lambda s, o, w: ["detect", s, "--out", o, "--threads", "two"]),
        ("bench-frames-minus-5", "bench", lambda s, o, w: ["bench", s, "--frames", "-5"]),
        ("bench-warmup-minus-2", "bench", lambda s, o, w: ["bench", s, "--warmup", "-2"]),
        ("bench-frames-float", "bench", lambda s, o, w: ["bench", s, "--frames", "2.5"]),
        ("bench-threads-0", "bench", lambda s, o, w: ["bench", s, "--threads", "0"]),
        ("labels-bogus", "detect", lambda s, o, w: ["detect", s, "--out", o, "--labels", "truth"]),
        ("unknown-flag", "detect", lambda s, o, w: ["detect", s, "--out", o, "--fast"]),
        ("no-out", "detect", lambda s, o, w: ["detect", s]),
        ("data-missing", "detect", lambda s, o, w: ["detect", w / "nope", "--out", o, "--labels", "gt"]),
        ("data-is-a-file", "detect", lambda s, o, w: ["detect", s / "poses.json", "--out", o, "--labels", "gt"]),
        ("data-empty-folder", "detect", lambda s, o, w: ["detect", w, "--out", o, "--labels", "gt"]),
        ("out-is-a-file", "detect", lambda s, o, w: ["detect", s, "--out", s / "poses.json", "--labels", "gt"]),
        ("out-is-the-input", "detect", lambda s, o, w: ["detect", s, "--out", s, "--labels", "gt"]),
        ("out-inside-input", "detect", lambda s, o, w: ["detect", s, "--out", s / "lidar" / "out", "--labels", "gt"]),
        ("out-contains-input", "detect", lambda s, o, w: ["detect", s, "--out", s.parent, "--labels", "gt"]),
        ("out-not-a-run", "detect", lambda s, o, w: ["detect", s, "--out", s / "lidar", "--labels", "gt"]),
        ("config-missing", "detect", lambda s, o, w: ["detect", s, "--out", o, "--config", w / "none.yaml"]),
        ("config-is-a-folder", "detect", lambda s, o, w: ["detect", s, "--out", o, "--config", w]),
        ("checkpoint-missing", "detect", lambda s, o, w: ["detect", s, "--out", o, "--checkpoint", w / "x.pt"]),
        ("checkpoint-garbage", "detect", lambda s, o, w: ["detect", s, "--out", o, "--checkpoint", s / "poses.json"]),
        ("show-frame-999", "show", lambda s, o, w: ["show", s, "--frame", "999", "--out", o]),
        ("show-frame-name", "show", lambda s, o, w: ["show", s, "--frame", "nope", "--out", o]),
        ("show-out-file", "show", lambda s, o, w: ["show", s, "--out", s / "poses.json"]),
        ("show-unknown-file-type", "show", lambda s, o, w: ["show", s / "poses.json", "--out", o]),
        ("simulate-frames-0", "simulate", lambda s, o, w: ["simulate", o, "--frames", "0"]),
        ("simulate-seed-minus", "simulate", lambda s, o, w: ["simulate", o, "--seed", "-4"]),
        ("simulate-scenario", "simulate", lambda s, o, w: ["simulate", o, "--scenario", "moon"]),
        ("demo-frames-0", "demo", lambda s, o, w: ["demo", "--out", o, "--frames", "0"]),
        ("evaluate-sim-frames-0", "evaluate", lambda s, o, w: ["evaluate", "--sim-frames", "0", "--out", o]),
        ("evaluate-split", "evaluate", lambda s, o, w: ["evaluate", "--split", "train", "--out", o]),
        ("train-config-missing", "train", lambda s, o, w: ["train", "--config", w / "none.yaml"]),
        ("convert-organized-src", "convert", lambda s, o, w: ["convert", s, o]),
        ("convert-missing-src", "convert", lambda s, o, w: ["convert", w / "nope", o]),
        ("no-command", "", lambda s, o, w: []),
        ("unknown-command", "", lambda s, o, w: ["detcet", s]),
    ]


# ---------------------------------------------------------------------------------------------

PANDASET_COMMANDS = ("detect", "convert", "show", "bench")   # also for KITTI (convert reads it too)
ORGANIZED_COMMANDS = ("detect", "show", "bench")


def all_cases() -> list[Case]:
    cases: list[Case] = []

    def add(family, name, base, mutate=None, argv=None, command=None, **extra):
        cmds = ORGANIZED_COMMANDS if base == "organized" else PANDASET_COMMANDS
        n = sum(c.family == family for c in cases)
        cases.append(Case(family, name, base, cmds[n % len(cmds)] if command is None else command, mutate, argv, n,
                          extra=extra))

    for kind in ("lidar", "semseg"):
        fam = f"{kind}-pkl-bytes"
        for k in range(12 if kind == "lidar" else 8):
            add(fam, "gzip-bit-flip", "pandaset", gz_flip(kind))
        for k in range(6 if kind == "lidar" else 4):
            add(fam, "gzip-truncated", "pandaset", gz_truncate(kind))
        for k in range(2):
            add(fam, "gzip-trailing-garbage", "pandaset", gz_append(kind))
        for what in ("empty", "random", "plain-pickle", "gzip-of-garbage", "huge-string", "huge-string",
                     "huge-string", "deep-nesting", "trailing-pickle-bytes", "gzip-bomb"):
            add(fam, what, "pandaset", gz_replace(kind, what))
        for k in range(18 if kind == "lidar" else 10):
            add(f"{kind}-pkl-structure", "pickle-byte", "pandaset", pickle_flip(kind))
    for name, fn in _lidar_mutations():
        add("lidar-dataframe", name, "pandaset", df_mutation("lidar", fn))
    for name, fn in _semseg_mutations():
        add("semseg-dataframe", name, "pandaset", df_mutation("semseg", fn))
    for name, fn, raw in _ts_mutations():
        mut = json_huge("timestamps.json") if raw == "1e400" else json_edit("timestamps.json", fn, raw)
        add("pandaset-timestamps-json", name, "pandaset", mut)
    for name, fn, raw in _pose_mutations():
        mut = json_huge("poses.json") if raw == "1e400" else json_edit("poses.json", fn, raw)
        add("pandaset-poses-json", name, "pandaset", mut)
    for name, fn in _pcd_header_mutations():
        add("pcd-header", name, "organized", pcd_edit(fn))
    for name, fn in _pcd_data_mutations():
        add("pcd-data", name, "organized", pcd_edit(fn))
    for name, fn in _png_mutations():
        add("label-png", name, "organized", png_edit(fn))
    for name, fn, raw in _org_pose_mutations():
        add("organized-poses-json", name, "organized", org_poses_edit(fn, raw))
    for kind, name, fn in _kitti_mutations():
        add("kitti-sequence", f"{kind}-{name}", "kitti", kitti_edit(kind, fn))
    for text, name in CONFIG_TEXTS:
        add("config-yaml", name, "organized", None,
            lambda s, o, w, text=text: _config_argv(s, o, w, text), command="detect")
    for name, command, argv in cli_cases():
        add("cli-arguments", name, "organized", None, argv, command=command)

    # the sampled default subset (seeded, a share of every family) and the subprocess sample
    rng = np.random.default_rng(SEED)
    for fam in sorted({c.family for c in cases}):
        members = [c for c in cases if c.family == fam]
        for c in rng.choice(members, max(1, round(DEFAULT_SHARE * len(members))), replace=False):
            c.default = True
    for i, c in enumerate(cases):  # the slow set: every 17th case; the default: 3 seeded picks
        c.subprocess = not c.default and i % SUBPROCESS_EVERY == 0
    for c in rng.choice([c for c in cases if c.default], DEFAULT_SUBPROCESSES, replace=False):
        c.subprocess = True
    return cases


def _config_argv(src: Path, out: Path, work: Path, text: str) -> list:
    cfg = work / "config.yaml"
    cfg.write_bytes(text.encode("utf-8", "surrogateescape"))
    return ["detect", src, "--out", out, "--labels", "gt", "--no-map", "--config", cfg]


FAMILIES = sorted({c.family for c in all_cases()})


if __name__ == "__main__":
    import collections
    cases = all_cases()
    counts = collections.Counter(c.family for c in cases)
    default = collections.Counter(c.family for c in cases if c.default)
    for fam in FAMILIES:
        print(f"{fam:28s} {counts[fam]:4d} cases, {default[fam]:3d} in the default suite")
    print(f"{'total':28s} {len(cases):4d} cases, {sum(default.values()):3d} in the default suite, "
          f"{sum(c.subprocess for c in cases)} of them in subprocesses")

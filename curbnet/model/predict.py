"""LabelPredictor: per-cell classes and curb probability for a raw scan, from a shipped checkpoint.

Inference only: plain torch, no Lightning. The forward is `infer.InferenceNet` (BatchNorm folded,
channels-last, fused ops; bfloat16 on CPUs with AMX), or, where onnxruntime is installed and the
checkpoint has a matching ONNX export beside it, ONNX Runtime (`onnx_backend.OrtNet`): in float32
about a quarter faster than torch on CPUs without AMX, and in int8 with the head in float32
(`rangenet.int8.onnx`, the default there since 2026-12-18: another 6-8 ms off the forward on 2
cores; 98.5 % of classes as float32's on random input, the hybrid's F1 within 0.007 of float32's
on every generalization set, docs/results.md). Besides that forward:

- Rows that look above the horizon are not run. Rows come highest beam first; the leading rows
  whose returns mostly lie above `skip_above_deg` (measured on the scan) cannot see the road
  from a roof-mounted sensor: a beam at +0.1 deg from 1.9 m meets the road within 30 m only
  where the road climbs 1.95 m (6.5 %) over those 30 m relative to the sensor. On the Pandar64
  that is rows 0-16 (+14.9 .. +0.17 deg), 27 % of the cells; row 17 (0.0 deg) is run. Their valid
  cells get Unlabelled, which is off-road, so to the detector they stay what they are (obstacles
  for the road angles, off-road points for registration), and curb score 0. RangeNet downsamples
  width only, so a row crop is a legal input (it was trained on crops).
- The network runs at most at the column pitch it was trained on. It saw only Pandar64 rings
  (1856 columns, 0.194 deg); a scan with more columns per ring (the HDL-64E's 2240, 0.161 deg) is
  resampled to `columns` by nearest column, and every scan column takes the class and curb score
  of the network column that holds its centre (`column_maps`). Objects then span as many columns
  as in training, and the forward runs on fewer cells (HDL-64E: 17 % fewer; on the SemanticKITTI
  frame the prediction took 27.5 instead of 31.3 ms, and the hybrid's F1 rose 0.249 -> 0.262,
  docs/results.md). Narrower scans run on their own columns (upsampling was measured on nothing);
  `columns=None` runs every scan on its own columns.
- The input buffer is reused between frames; normalize and decode are a few whole-array torch ops.

A predictor is not thread-safe (it reuses its input buffer): use one per thread.
"""
from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from .. import classes, pandar64
from ..errors import CurbnetInputError
from ..scan import Scan
from ..stages.ground import GroundModel
from ..worker import in_halves, second_thread
from .checkpoint import DEFAULT_CHECKPOINT, curb_calibration, load_checkpoint
from .infer import InferenceNet, bf16_is_fast
from .inputs import CHANNELS, NormStats, class_confidence, decode_rows, first_row_below, scan_to_tensor
from .net import fuse_bn

SKIP_ABOVE_DEG = 0.1      # deg, sensor frame: leading rows looking higher are not run (see the module docstring)
RUN_COLUMNS = pandar64.W  # columns per ring the network runs on at most: the Pandar64's, all it trained on
SKIPPED_LABEL = classes.UNLABELLED
PRECISIONS = ("auto", "fp32", "bf16", "int8")
BACKENDS = ("auto", "torch", "onnxruntime")


@dataclass
class Prediction:
    """What the network says about one scan."""

    labels: np.ndarray       # (H, W) uint8 curbnet ids 1..13, 0 where there is no return
    curb: np.ndarray         # (H, W) float32 calibrated curb probability, 0 where there is no return
    confidence: np.ndarray   # (H, W) float32 probability of the label (at the cells asked for; 0 elsewhere)


def column_maps(width: int, run: int) -> tuple[np.ndarray, np.ndarray]:
    """Nearest-column resampling between a scan's `width` columns per ring and the network's `run`.

    Returns
    -------
    take : (run,) int64, the scan column at the centre of each network column
    back : (width,) int64, the network column that holds each scan column's centre; with
        run <= width, back[take] is the identity (each network column reads back its own)
    """
    take = ((np.arange(run) + 0.5) * (width / run)).astype(np.int64)
    back = ((np.arange(width) + 0.5) * (run / width)).astype(np.int64)
    return take, back


def trained_columns(train_config: dict | None) -> int | None:
    """The columns per ring a checkpoint's network trained on: RUN_COLUMNS when all its scans were
    Pandar64 rings (002 and the simulator's Pandar64, `data.sim_sensors`; checkpoints from before
    that option had nothing else), None when it saw other sensors' pitches too (then every scan runs
    on its own columns)."""
    sensors = ((train_config or {}).get("data") or {}).get("sim_sensors") or ["pandar64"]
    return RUN_COLUMNS if list(sensors) == ["pandar64"] else None


class LabelPredictor:
    """Runs RangeNet on scans. Build with `from_checkpoint`; call `predict(scan)`.

    Parameters
    ----------
    model : a RangeNet (BatchNorm is folded in place)
    stats : the input normalization it was trained with
    info : checkpoint metadata, kept for reference
    skip_above_deg : leading rows whose returns mostly lie above this elevation (deg, sensor frame)
        are not run and come out Unlabelled with curb score 0; None runs every row
    precision : "fp32"; "bf16" (bfloat16 convolutions: ~3x faster on CPUs with AMX, slower on
        others; on PandaSet 002 test frames 99.8 % of the classes equal fp32's, mIoU and curb
        scores unchanged to 3 decimals); "int8" (ONNX Runtime on `onnx_int8`, the int8 export with
        the head in float32, `onnx_backend.quantize`); "auto" picks bf16 where the CPU has AMX,
        else int8 where `onnx_int8` holds this model's int8 export and onnxruntime imports, else fp32
    threads : torch intra-op threads for the forward (set for the call, then restored); None
        leaves torch's process-wide setting alone. On a machine whose cores are busy with other
        work, 1 thread is far safer than 2: waiting OpenMP threads stall every layer. ONNX
        Runtime's session gets the same count (None: torch's current one).
    backend : "torch" (`InferenceNet`); "onnxruntime" (`onnx_backend.OrtNet`, float32 or int8; in
        float32 it exports the model in memory when `onnx_model` is missing or stale, which needs the
        onnx package); "auto" takes onnxruntime where the precision is int8, or fp32 with onnxruntime
        importing and `onnx_model` holding this model's float32 export (its weights digest matches),
        else torch
    onnx_model : path or bytes of the model's ONNX export (`onnx_backend.export`); None: none
    onnx_int8 : path or bytes of its int8 export (`onnx_backend.quantize`); None: none
    compiled : build the input and decode the logits with the numba kernels (curbnet.model.kernels);
        False: the NumPy / torch reference passes (equal labels; probabilities to float32 rounding)
    columns : columns per ring the network runs on at most (wider scans are resampled to it, see
        the module docstring); None: every scan's own. `from_checkpoint` takes the pitch the
        checkpoint trained on (`trained_columns`)
    """

    def __init__(self, model: torch.nn.Module, stats: NormStats, info: dict | None = None,
                 skip_above_deg: float | None = SKIP_ABOVE_DEG, precision: str = "auto",
                 threads: int | None = None, calibration: tuple[float, float] = (1.0, 0.0),
                 backend: str = "auto", onnx_model: str | Path | bytes | None = None, compiled: bool = True,
                 columns: int | None = RUN_COLUMNS, onnx_int8: str | Path | bytes | None = None):
        if backend not in BACKENDS:
            raise CurbnetInputError("predictor", f"backend must be one of {BACKENDS}, got {backend!r}")
        if precision not in PRECISIONS:
            raise CurbnetInputError("predictor", f"precision must be one of {PRECISIONS}, got {precision!r}")
        if threads is not None and threads < 1:
            raise CurbnetInputError("predictor", f"threads must be >= 1 or None, got {threads}")
        if columns is not None and columns < 1:
            raise CurbnetInputError("predictor", f"columns must be >= 1 or None, got {columns}")
        from . import onnx_backend
        self.weights_digest = onnx_backend.weights_digest(model)   # of the weights as trained (not folded)
        self.model = fuse_bn(model.eval()).to(memory_format=torch.channels_last)  # the reference forward
        self.stats = stats
        self.calibration = (float(calibration[0]), float(calibration[1]))   # curb: sigmoid(a * logit + b)
        self.info = info or {}
        self.skip_above_deg = skip_above_deg
        self.threads = threads
        self.compiled = compiled
        int8 = self._int8(precision, backend, onnx_int8)      # OrtNet of the int8 export, or None
        if precision == "auto":
            precision = "bf16" if bf16_is_fast() else "int8" if int8 is not None else "fp32"
        self.precision = precision
        self.net = int8 if precision == "int8" else self._ort(backend, onnx_model)
        self.backend = "onnxruntime" if self.net is not None else "torch"
        if self.net is None:
            self.net = InferenceNet(self.model, torch.bfloat16 if self.precision == "bf16" else torch.float32)
        self.col_multiple = 2 ** len(self.model.downs)   # width must divide by this (else padded circularly)
        self.columns = columns
        self._maps: dict[int, tuple[np.ndarray | None, np.ndarray]] = {}   # scan width -> (take, back)
        self._buf = torch.empty(0)                  # (rows * W * C,) float32 input buffer, grown as needed

    def _int8(self, precision: str, backend: str, onnx_int8):
        """An `OrtNet` of the int8 export where precision asks for it (or "auto" may take it), else None."""
        from . import onnx_backend
        if precision not in ("int8", "auto") or backend == "torch" or (precision == "auto" and bf16_is_fast()):
            if precision == "int8":
                raise CurbnetInputError("predictor", "precision int8 runs on the onnxruntime backend only")
            return None
        if onnx_int8 is None or not onnx_backend.available():
            if precision == "int8":
                raise CurbnetInputError("predictor", "precision int8 needs onnxruntime and the int8 export beside the "
                                        "checkpoint (python -m curbnet.model.int8 CHECKPOINT)")
            return None
        net = onnx_backend.OrtNet(onnx_int8, self.threads or torch.get_num_threads())
        if net.digest == self.weights_digest and net.precision == "int8":
            return net
        if precision == "int8":
            raise CurbnetInputError(onnx_int8 if not isinstance(onnx_int8, bytes) else "int8 export",
                                    "is not the int8 export of these weights (export it again: "
                                    "python -m curbnet.model.int8 CHECKPOINT)")
        return None   # auto: an export of other weights is never used

    def _ort(self, backend: str, onnx_model):
        """An `OrtNet` of this model as `backend` asks (see the class docstring), or None for torch."""
        from . import onnx_backend
        if backend == "torch" or (backend == "auto" and (self.precision != "fp32" or onnx_model is None
                                                          or not onnx_backend.available())):
            return None
        if backend == "onnxruntime" and self.precision != "fp32":
            raise CurbnetInputError("predictor", "the onnxruntime backend runs float32 or int8 (precision 'fp32' or 'int8')")
        if backend == "onnxruntime" and not onnx_backend.available():
            raise CurbnetInputError("predictor", "backend onnxruntime needs onnxruntime (pip install onnxruntime==1.31.1)")
        threads = self.threads or torch.get_num_threads()
        net = onnx_backend.OrtNet(onnx_model, threads) if onnx_model is not None else None
        # The float32 export of these weights only: an int8 file given as onnx_model would run int8 as fp32.
        if net is not None and net.digest == self.weights_digest and net.precision == "fp32":
            return net
        if backend == "auto":   # an export of other weights (a retrained checkpoint): torch, never a stale model
            return None
        return onnx_backend.OrtNet(onnx_backend.export(self.model, digest=self.weights_digest), threads)

    @classmethod
    def from_checkpoint(cls, path: str | Path | None = None, **kwargs) -> "LabelPredictor":
        """Load a checkpoint; None means the one shipped in curbnet/weights/rangenet.pt.
        Keyword arguments go to the constructor (skip_above_deg, precision, threads, backend, columns); its
        ONNX exports are taken from beside it (`onnx_backend.onnx_path`, `int8_path`) when there are."""
        from .onnx_backend import int8_path, onnx_path
        path = DEFAULT_CHECKPOINT if path is None else path
        model, stats, blob = load_checkpoint(path)
        info = {k: blob.get(k) for k in ("code_version", "model", "metrics", "train_config", "calibration")}
        kwargs.setdefault("calibration", curb_calibration(blob, str(path)))
        kwargs.setdefault("columns", trained_columns(blob.get("train_config")))
        if "onnx_model" not in kwargs and onnx_path(path).is_file():
            kwargs["onnx_model"] = onnx_path(path)
        if "onnx_int8" not in kwargs and int8_path(path).is_file():
            kwargs["onnx_int8"] = int8_path(path)
        return cls(model, stats, info, **kwargs)

    @contextmanager
    def _threads(self):
        before = torch.get_num_threads()
        if self.threads is None or self.threads == before:
            yield
            return
        torch.set_num_threads(self.threads)
        try:
            yield
        finally:
            torch.set_num_threads(before)

    def first_row(self, scan: Scan) -> int:
        """The first row the network runs on (0 with skip_above_deg None)."""
        return 0 if self.skip_above_deg is None else first_row_below(scan, self.skip_above_deg)

    def column_map(self, width: int) -> tuple[np.ndarray | None, np.ndarray]:
        """(take, back) of `column_maps` for scans `width` columns wide; take None where the network
        runs on the scan's own columns (back then the identity)."""
        if width not in self._maps:
            if self.columns is None or width <= self.columns:
                self._maps[width] = (None, np.arange(width, dtype=np.int64))
            else:
                self._maps[width] = column_maps(width, self.columns)
        return self._maps[width]

    def _run(self, x: torch.Tensor) -> tuple[torch.Tensor, np.ndarray]:
        """(C, h, W) normalized input -> (h, W', K+1) logits at the network's columns, and back (W,)."""
        take, back = self.column_map(x.shape[-1])
        if take is not None:   # cell-major (h, W', C) copy of the network's columns, as the forward takes it
            x = torch.index_select(x.permute(1, 2, 0), 1, torch.from_numpy(take)).permute(2, 0, 1)
        return self._forward(x), back

    def _forward(self, x: torch.Tensor) -> torch.Tensor:
        """(C, h, W) normalized input -> (h, W, K+1) float32 logits; pads the width circularly if needed."""
        if x.ndim != 3 or x.shape[0] != len(self.stats.mean):
            raise CurbnetInputError("network input", f"expected ({len(self.stats.mean)}, H, W), got {tuple(x.shape)}")
        w = x.shape[-1]
        pad = (-w) % self.col_multiple
        x = x[None]
        if pad:  # the ring is circular: wrap the first columns round
            x = F.pad(x, (0, pad), mode="circular")
        with self._threads():
            y = self.net(x)
        return y[:, :w] if pad else y

    def logits(self, x: torch.Tensor) -> torch.Tensor:
        """(C, H, W) normalized input -> (K+1, H, W) float32 logits (a view of cell-major memory)."""
        return self._forward(x).permute(2, 0, 1)

    def predict(self, scan: Scan, ground: GroundModel | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Classes and curb likelihood of every cell.

        ground : the scan's ground model (an input channel); computed with the default
            GroundConfig when None

        Returns labels (H, W) uint8 curbnet ids 1..13, 0 where there is no return, and
        curb_score (H, W) float32 calibrated probability in [0, 1], 0 where there is no return.
        Rows above `first_row(scan)` are Unlabelled with score 0 wherever they have a return.
        """
        p = self.predict_all(scan, ground)
        return p.labels, p.curb

    def predict_all(self, scan: Scan, ground: GroundModel | None = None,
                    confidence_at: np.ndarray | None = None) -> Prediction:
        """`predict`, plus the probability of the predicted class at the `confidence_at` cells
        ((H, W) bool; None: none), which the hybrid's split refinement asks for."""
        r0 = self.first_row(scan)
        h, w = scan.shape
        want = np.zeros(scan.shape, bool) if confidence_at is None else confidence_at
        if r0 >= h:  # nothing at or below the horizon: no network run
            labels, curb = decode_rows(torch.zeros(0, w, 1), scan.valid, r0, SKIPPED_LABEL)
            return Prediction(labels, curb, np.zeros(scan.shape, np.float32))
        n = (h - r0) * w * len(CHANNELS)
        if self._buf.numel() < n:
            self._buf = torch.empty(n)
        pool = second_thread() if (self.threads or torch.get_num_threads()) > 1 else None
        x = scan_to_tensor(scan, self.stats, r0, self._buf[:n].view(h - r0, w, len(CHANNELS)), ground,
                           compiled=self.compiled, pool=pool)
        hwk, back = self._run(x)                                         # (h - r0, W', K + 1), (W,)
        if not self.compiled:   # the torch reference of kernels.decode
            if hwk.shape[1] != w:
                hwk = hwk[:, torch.from_numpy(back)]
            labels, curb = decode_rows(hwk, scan.valid, r0, SKIPPED_LABEL, self.calibration)
            return Prediction(labels, curb, class_confidence(hwk, want & scan.valid, r0))
        from .kernels import decode
        labels = np.zeros((h, w), np.uint8)                             # (H, W) curbnet ids
        labels[:r0] = scan.valid[:r0] * np.uint8(SKIPPED_LABEL)
        curb = np.zeros((h, w), np.float32)                             # (H, W) calibrated probability
        confidence = np.zeros((h, w), np.float32)                       # (H, W) probability of the label
        a, b = np.float32(self.calibration[0]), np.float32(self.calibration[1])
        cells = hwk.numpy()                                             # (H - r0, W', K + 1) logits
        # The rows in two halves, the second on the stages' thread (each cell on its own: same bits).
        in_halves(pool, r0, h, decode, cells, back, scan.valid, want, r0, a, b, labels, curb, confidence)
        return Prediction(labels, curb, confidence)

    def logits_of(self, scan: Scan, ground: GroundModel | None = None) -> tuple[torch.Tensor, int]:
        """(H - r0, W, K+1) float32 logits of a scan's rows r0.. and r0 (calibration and skipped rows left to the caller)."""
        r0 = self.first_row(scan)
        h, w = scan.shape
        if r0 >= h:
            return torch.zeros(0, w, classes.NUM_CLASSES + 1), r0
        hwk, back = self._run(scan_to_tensor(scan, self.stats, r0, None, ground))
        return (hwk.clone() if hwk.shape[1] == w else hwk[:, torch.from_numpy(back)]), r0


def bench(n: int = 50, threads: int = 2, path: str | Path | None = None, precision: str = "auto",
          skip_above_deg: float | None = SKIP_ABOVE_DEG, backend: str = "auto") -> dict[str, float]:
    """Median CNN forward and whole-`predict` time in ms on a synthetic 64 x 1856 scan; prints them.

    The forward is timed on the rows `predict` runs (47 of 64 on the Pandar64 by default).
    """
    torch.set_num_threads(threads)
    pred = LabelPredictor.from_checkpoint(path, skip_above_deg=skip_above_deg, precision=precision,
                                          backend=backend, threads=threads)
    rng = np.random.default_rng(0)
    h, w = pandar64.H, pandar64.W
    rng_m = rng.uniform(2, 60, (h, w)).astype(np.float32)                  # (H, W) m
    az = np.deg2rad(pandar64.column_azimuth_deg(w))[None, :]
    el = np.deg2rad(pandar64.ELEVATION_DEG)[:, None]
    xyz = np.stack([rng_m * np.cos(el) * np.cos(az), rng_m * np.cos(el) * np.sin(az),
                    rng_m * np.sin(el)], -1).astype(np.float32)            # (H, W, 3) m, sensor frame
    valid = rng.random((h, w)) > 0.1                                       # (H, W) bool
    scan = Scan(np.where(valid[..., None], xyz, 0).astype(np.float32), rng.uniform(0, 1, (h, w)).astype(np.float32), valid)
    r0 = pred.first_row(scan)
    x = scan_to_tensor(scan, pred.stats, r0)
    for _ in range(5):
        pred.predict(scan)
    fwd, full = [], []
    for _ in range(n):
        t0 = time.perf_counter()
        pred.logits(x)
        t1 = time.perf_counter()
        pred.predict(scan)
        full.append(time.perf_counter() - t1)
        fwd.append(t1 - t0)
    out = {"forward_ms": 1000 * float(np.median(fwd)), "predict_ms": 1000 * float(np.median(full)),
           "forward_min_ms": 1000 * float(np.min(fwd)), "rows": h - r0}
    print(f"RangeNet on {h - r0} of {h} rows x {w}, {pred.precision}, {pred.backend}, {threads} threads, median of {n}: "
          f"CNN forward {out['forward_ms']:.1f} ms (fastest {out['forward_min_ms']:.1f} ms), "
          f"predict (normalize + forward + decode) {out['predict_ms']:.1f} ms")
    return out


def main(argv: list[str] | None = None) -> int:
    import argparse
    ap = argparse.ArgumentParser(description="time RangeNet inference on a synthetic 64 x 1856 scan")
    ap.add_argument("--threads", type=int, default=2, help="torch threads")
    ap.add_argument("--frames", type=int, default=50, help="timed runs")
    ap.add_argument("--precision", choices=PRECISIONS, default="auto")
    ap.add_argument("--all-rows", action="store_true", help="run every row (no skipping above the horizon)")
    ap.add_argument("--checkpoint", default=None)
    ap.add_argument("--backend", choices=BACKENDS, default="auto")
    a = ap.parse_args(argv)
    bench(a.frames, a.threads, a.checkpoint, a.precision, None if a.all_rows else SKIP_ABOVE_DEG, a.backend)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

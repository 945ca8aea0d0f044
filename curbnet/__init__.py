"""curbnet: road-curb detection and tracking in organized lidar scans.

Public API: `Scan`, `load_sequence`, `curb_truth`, `CurbDetector`, `CurbResult`, `HybridDetector`.
Heavy modules (the detector pulls in open3d and filterpy, the hybrid torch) load on first use.
"""
from __future__ import annotations

from . import config
from .errors import CurbnetInputError
from .io import load_sequence
from .scan import Scan

__version__ = "0.1.0"
_LAZY = {"CurbDetector": "curbnet.detector", "CurbResult": "curbnet.detector", "DetectorConfig": "curbnet.detector",
         "HybridDetector": "curbnet.hybrid", "curb_truth": "curbnet.truth"}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'curbnet' has no attribute {name!r}")


__all__ = ["Scan", "load_sequence", "curb_truth", "CurbDetector", "CurbResult", "DetectorConfig", "HybridDetector",
           "CurbnetInputError", "__version__"]

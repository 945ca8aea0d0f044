"""The learned part: RangeNet, a small range-image CNN giving per-cell classes and a curb likelihood.

Inference (`LabelPredictor`) needs only torch; training (`curbnet.model.train`)
needs Lightning, imported only there.
"""
from .checkpoint import ModelConfig, load_checkpoint, save_checkpoint
from .inputs import CHANNELS, NormStats
from .net import RangeNet

def __getattr__(name: str):
    # predict is imported on first use, so `python -m curbnet.model.predict` runs it only once
    if name in ("LabelPredictor", "DEFAULT_CHECKPOINT"):
        from . import predict
        return getattr(predict, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["RangeNet", "ModelConfig", "NormStats", "CHANNELS", "LabelPredictor", "DEFAULT_CHECKPOINT",
           "load_checkpoint", "save_checkpoint"]

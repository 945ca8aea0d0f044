"""RangeNet's forward pass for inference: the same weights and function, fewer passes over memory.

`RangeNet.forward` is written for training. For one frame on a CPU this runs the same network with
the BatchNorms folded into the convolutions and every activation channels-last (NHWC) end to end.
Each decoder step's nearest upsample is fused into its skip addition: the lateral 1x1 weights are
stacked twice, so one product writes both output columns of a cell side by side, which is exactly
the upsampled NHWC layout. The head (1x1) is a matrix product on the NHWC rows, in float32.

Where torch has oneDNN's fused convolution ops (`torch.ops.mkldnn._convolution_pointwise`, what
torch.compile emits on x86), the ReLU, the residual add and the skip add run inside the
convolution instead of as separate passes; elsewhere the same sums run as plain torch ops.

`dtype=torch.bfloat16` runs the convolutions in bfloat16: on CPUs with AMX (Intel Sapphire Rapids
and later) oneDNN runs them about 3x faster than float32.
"""
from __future__ import annotations

import copy

import torch
import torch.nn.functional as F
from torch import nn

from .net import ConvBNReLU, RangeNet, ResBlock, fuse_bn


def bf16_is_fast() -> bool:
    """True where oneDNN has native bfloat16 matrix units (AMX); elsewhere bfloat16 is emulated, slower."""
    probe = getattr(torch.cpu, "_is_amx_tile_supported", None)   # private in torch 2.x: absent means unknown
    try:
        return bool(probe and probe())
    except Exception:  # a probe that fails is a CPU we know nothing about: stay in float32
        return False


class _Conv:
    """A folded convolution (weight, bias in the run dtype) with an optional ReLU and an optional
    tensor added before the ReLU: relu(conv(x) + other)."""

    def __init__(self, weight: torch.Tensor, bias: torch.Tensor, conv: nn.Conv2d, relu: bool,
                 dtype: torch.dtype, fused: bool):
        self.w = weight.detach().to(dtype).contiguous(memory_format=torch.channels_last)  # (Cout, Cin, k, k)
        self.b = bias.detach().to(dtype).contiguous()                                      # (Cout,)
        self.stride, self.padding, self.dilation = list(conv.stride), list(conv.padding), list(conv.dilation)
        self.relu, self.fused = relu, fused

    @classmethod
    def of(cls, m: ConvBNReLU, dtype: torch.dtype, fused: bool, stack: int = 1, relu: bool | None = None) -> "_Conv":
        """From a folded ConvBNReLU; `stack` repeats the output channels (the lateral's upsample);
        `relu` overrides the module's own."""
        conv = m[0]
        return cls(torch.cat([conv.weight] * stack), torch.cat([conv.bias] * stack), conv,
                   isinstance(m[2], nn.ReLU) if relu is None else relu, dtype, fused)

    def __call__(self, x: torch.Tensor, other: torch.Tensor | None = None) -> torch.Tensor:
        if self.fused:
            mk = torch.ops.mkldnn
            if other is None:
                return mk._convolution_pointwise(x, self.w, self.b, self.padding, self.stride, self.dilation, 1,
                                                 "relu" if self.relu else "none", [], "")
            return mk._convolution_pointwise.binary(x, other, self.w, self.b, self.padding, self.stride, self.dilation,
                                                    1, "add", None, "relu" if self.relu else None, [], "")
        y = F.conv2d(x, self.w, self.b, self.stride, self.padding, self.dilation)
        if other is not None:
            y = y.add_(other)
        return y.relu_() if self.relu else y


def _fused_ops_work(dtype: torch.dtype) -> bool:
    """Whether oneDNN's fused convolution ops run here and agree with the plain ones (a tiny probe)."""
    try:
        g = torch.Generator().manual_seed(0)
        conv = nn.Conv2d(4, 4, 3, padding=1)
        x = torch.randn(1, 4, 3, 8, generator=g).to(dtype).contiguous(memory_format=torch.channels_last)
        w, b = torch.randn(4, 4, 3, 3, generator=g), torch.randn(4, generator=g)
        with torch.inference_mode():
            got = _Conv(w, b, conv, True, dtype, True)(x, x)
            want = _Conv(w, b, conv, True, dtype, False)(x, x)
        return bool(torch.allclose(got.float(), want.float(), atol=0.1, rtol=0.05))
    except Exception:  # no oneDNN, or ops renamed in another torch version: plain ops
        return False


class InferenceNet:
    """Inference-only forward of a RangeNet; call with a (1, C, H, W) float32 input.

    Parameters
    ----------
    net : a RangeNet (copied, then BatchNorm folded; the original is not changed)
    dtype : torch.float32, or torch.bfloat16 for the convolutions (see the module docstring)
    fused : use oneDNN's fused ops; None: where they work (probed once)

    Returns (H, W, K + 1) float32 logits, NHWC: class logits, then the curb logit last.
    """

    def __init__(self, net: RangeNet, dtype: torch.dtype = torch.float32, fused: bool | None = None):
        if dtype not in (torch.float32, torch.bfloat16):
            raise ValueError(f"dtype must be float32 or bfloat16, got {dtype}")
        net = fuse_bn(copy.deepcopy(net).eval())
        self.dtype = dtype
        self.fused = _fused_ops_work(dtype) if fused is None else fused
        self.num_out = net.num_out
        self.col_multiple = 2 ** len(net.downs)             # the input width must divide by this
        self.levels = []                                    # per level: (down conv, [(block a, block b), ...])
        for down in net.downs:
            # the block's ReLU comes after its residual add: b's relu(conv(.) + x)
            blocks = [(_Conv.of(b.a, dtype, self.fused), _Conv.of(b.b, dtype, self.fused, relu=True))
                      for b in down[1:] if isinstance(b, ResBlock)]
            self.levels.append((_Conv.of(down[0], dtype, self.fused), blocks))
        # lateral i maps C_{i+1} -> 2 C_i channels, each output twice: the width-upsampled result;
        # its ReLU is the decoder's relu(skip + upsampled lateral)
        self.lats = [_Conv.of(lat, dtype, self.fused, stack=2, relu=True) for lat in net.lats]
        self.ups = [_Conv.of(up, dtype, self.fused) for up in net.ups]
        self.head = (net.head.weight[:, :, 0, 0].detach().float().clone(), net.head.bias.detach().float().clone())

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        with torch.inference_mode():
            x = x.to(self.dtype).contiguous(memory_format=torch.channels_last)
            feats = []
            for down, blocks in self.levels:
                x = down(x)
                for a, b in blocks:
                    x = b(a(x), x)                          # relu(b(a(x)) + x), the residual block
                feats.append(x)                             # level i: (1, C_i, H, W / 2**(i+1)), NHWC in memory
            y = feats[-1]
            for i in range(len(feats) - 2, -1, -1):
                n, ci, h, wi = feats[i].shape
                # level i's (1, H, W_i, C_i) memory seen as (1, 2 C_i, H, W_i / 2) channels-last: the
                # layout of the lateral's stacked output, so relu(skip + upsampled lateral) is one op
                skip = feats[i].permute(0, 2, 3, 1).reshape(n, h, wi // 2, 2 * ci).permute(0, 3, 1, 2)
                merged = self.lats[i](y, skip)              # (1, 2 C_i, H, W_i / 2) channels-last
                y = self.ups[i](merged.permute(0, 2, 3, 1).reshape(n, h, wi, ci).permute(0, 3, 1, 2))
            w, b = self.head
            out = F.linear(y.permute(0, 2, 3, 1).float(), w, b)  # (1, H, W/2, 2K): columns 2c, 2c+1 of each cell
            _, h, w2, _ = out.shape
            return out.reshape(h, 2 * w2, self.num_out)

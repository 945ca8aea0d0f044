"""Compiled per-cell passes of inference (numba): the network input built and normalized in one pass
over the scan, and the logits decoded (class, curb probability, class confidence) in one pass.

The NumPy / torch versions (`inputs.input_rows` + `normalize`, `inputs.decode_rows` +
`inputs.class_confidence`) stay the reference: tests/model/test_model_kernels.py cross-checks them.
Labels are identical; inputs, curb probabilities and confidences agree to float32 rounding (a few
1e-7: torch's vectorized exp, softmax and multiply-add round differently from scalar code).
"""
from __future__ import annotations

import numpy as np
from numba import njit, types
from numba.core.extending import intrinsic


@njit(cache=True, nogil=True, error_model="numpy")
def build_input(xyz, valid, height, ground, weak, intensity, first_row, inv_unit, slope_dr, slope_max,
                intensity_max, scale, shift, out, row_start, row_end):
    """Normalized CHANNELS (range, height, slope, ground, intensity, valid) of rows first_row.., cell-major.

    Parameters
    ----------
    xyz : (H, W, 3) float32 m, sensor frame; valid : (H, W) bool
    height : (H, W) float32 m above the ground model; ground, weak : (H, W) bool (the ground model)
    intensity : (H, W) float32 canonical reflectivity; inv_unit : float32, 1 / the scan's ground median
    slope_dr, slope_max, intensity_max : float32, inputs.SLOPE_DR_M, SLOPE_MAX, INTENSITY_MAX
    scale, shift : (C,) float32, 1 / std and -mean / std of the checkpoint's normalization
    out : (H - first_row, W, C) float32, filled: raw * scale + shift where valid; 0, and the valid
        channel's shift, where not (what `inputs.scan_to_tensor` writes)
    row_start, row_end : only rows row_start .. row_end - 1 of the scan (first_row <= row_start) are
        filled, so two threads can each build a part (each cell reads only its own and the next row's data)
    """
    h, w = valid.shape
    c = out.shape[2]
    zero = np.float32(0.0)
    for i in range(row_start, row_end):
        k = i - first_row
        for j in range(w):
            o = out[k, j]
            if not valid[i, j]:
                for q in range(c - 1):
                    o[q] = zero
                o[c - 1] = shift[c - 1]
                continue
            x = xyz[i, j, 0]
            y = xyz[i, j, 1]
            z = xyz[i, j, 2]
            r2 = x * x
            r2 = r2 + y * y                                    # m^2, horizontal
            rng = np.sqrt(r2 + z * z)                          # m
            hg = min(max(height[i, j], np.float32(-3.0)), np.float32(5.0))
            slope = zero
            if i + 1 < h and valid[i + 1, j]:                  # the next beam down
                xb = xyz[i + 1, j, 0]
                yb = xyz[i + 1, j, 1]
                d = (z - xyz[i + 1, j, 2]) / (abs(np.sqrt(r2) - np.hypot(xb, yb)) + slope_dr)
                slope = min(max(d, -slope_max), slope_max)
            g = np.float32(1.0) if ground[i, j] else zero
            if weak[i, j]:
                g = g - np.float32(0.5)
            inten = min(max(intensity[i, j] * inv_unit, zero), intensity_max)
            o[0] = rng * scale[0] + shift[0]
            o[1] = hg * scale[1] + shift[1]
            o[2] = slope * scale[2] + shift[2]
            o[3] = g * scale[3] + shift[3]
            o[4] = inten * scale[4] + shift[4]
            o[5] = np.float32(1.0) * scale[5] + shift[5]


@intrinsic
def _int_bits_as_float32(typingctx, v):
    """The float32 whose IEEE bits are those of the int32 v (a bit cast: no conversion)."""
    sig = types.float32(types.int32)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], context.get_value_type(types.float32))
    return sig, codegen


@njit(cache=True, inline="always", error_model="numpy")
def exp_nonpositive(x):
    """e^x of a float32 x <= 0 (Cephes' expf; below -87 taken as -87, e^-87 ~ 1.6e-38).

    Plain arithmetic and a bit cast, so a loop of it vectorizes (numba's np.exp calls libm's scalar
    expf: this CPU has no SVML for it). Within 1.4 ulp of e^x (libm's expf: 1.0); on 1.1 M values
    0.67 against 3.1 ms. Used for the softmax denominator only, whose terms e^(z - max z) are <= 1.
    """
    x = max(x, np.float32(-87.0))
    n = np.float32(np.floor(x * np.float32(1.44269504088896341) + np.float32(0.5)))   # round(x / ln 2)
    r = x - n * np.float32(0.693359375) - n * np.float32(-2.12194440e-4)   # x - n ln 2, |r| <= ln 2 / 2
    y = np.float32(1.9875691500e-4)
    y = y * r + np.float32(1.3981999507e-3)
    y = y * r + np.float32(8.3334519073e-3)
    y = y * r + np.float32(4.1665795894e-2)
    y = y * r + np.float32(1.6666665459e-1)
    y = y * r + np.float32(5.0000001201e-1)
    y = y * (r * r) + r + np.float32(1.0)                                  # e^r
    return y * _int_bits_as_float32((np.int32(n) + np.int32(127)) << np.int32(23))   # times 2^n


@njit(cache=True, nogil=True, error_model="numpy")
def decode(hwk, src, valid, want, first_row, a, b, labels, curb, confidence, row_start, row_end):
    """Class ids, calibrated curb probability and class confidence of rows row_start .. row_end - 1
    (first_row <= row_start) from the logits of rows first_row.. (two threads may each take a part).

    Parameters
    ----------
    hwk : (H - first_row, W', K + 1) float32 logits, cell-major, the curb logit last
    src : (W,) int64, the logits' column of each scan column (`predict.column_maps`; the identity
        when the network ran on the scan's own columns)
    valid, want : (H, W) bool; the confidence is computed at valid `want` cells only
    a, b : float32, the curb calibration sigmoid(a * logit + b)
    labels : (H, W) uint8 out, argmax + 1 (the first of equal maxima, as torch), 0 where invalid
    curb : (H, W) float32 out, 0 where invalid; confidence : (H, W) float32 out, the softmax
        probability of the label, 0 where not computed. Rows above first_row are left as they are.

    The confidence is 1 / sum_q e^(z_q - max z), summed in class order; its K exponentials of a row's
    wanted cells are taken in one flat pass (`exp_nonpositive`, which vectorizes: on the SemanticKITTI
    frame's 84k ground cells the whole decode took 5.7 ms on one thread with libm's expf, 4.1 of
    them in those exponentials).
    """
    w, k1 = src.shape[0], hwk.shape[2]
    k = k1 - 1
    one = np.float32(1.0)
    d = np.empty((k, w), np.float32)          # a row's z_q - max z, then e^ of it: class-major, wanted cells
    s = np.empty(w, np.float32)               # their sums
    at = np.empty(w, np.int64)                # their columns
    for r in range(row_start, row_end):
        i = r - first_row
        n = 0
        for j in range(w):
            if not valid[r, j]:
                labels[r, j] = 0
                curb[r, j] = 0
                confidence[r, j] = 0
                continue
            z = hwk[i, src[j]]
            best = 0
            m = z[0]
            for q in range(1, k):
                if z[q] > m:
                    m = z[q]
                    best = q
            labels[r, j] = best + 1
            curb[r, j] = one / (one + np.exp(-(z[k] * a + b)))
            confidence[r, j] = 0
            if want[r, j]:
                for q in range(k):
                    d[q, n] = z[q] - m
                at[n] = j
                n += 1
        # Class-major, so each pass runs along the cells (the sums in class order, cell by cell).
        for q in range(k):
            for c in range(n):
                d[q, c] = exp_nonpositive(d[q, c])
        for c in range(n):
            s[c] = 0
        for q in range(k):
            for c in range(n):
                s[c] += d[q, c]
        for c in range(n):
            confidence[r, at[c]] = one / s[c]

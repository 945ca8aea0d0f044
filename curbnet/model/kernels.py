"""Compiled per-cell passes of inference (numba): the network input built and normalized in one pass
over the scan, and the logits decoded (class, curb probability, class confidence) in one pass.

The NumPy / torch versions (`inputs.input_rows` + `normalize`, `inputs.decode_rows` +
`inputs.class_confidence`) stay the reference: tests/model/test_model_kernels.py cross-checks them.
Labels are identical; inputs, curb probabilities and confidences agree to float32 rounding (a few
1e-7: torch's vectorized exp, softmax and multiply-add round differently from scalar code).
"""
from __future__ import annotations

import numpy as np
from numba import njit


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
    """
    w, k1 = src.shape[0], hwk.shape[2]
    k = k1 - 1
    one = np.float32(1.0)
    for r in range(row_start, row_end):
        i = r - first_row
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
            if want[r, j]:
                s = np.float32(0.0)
                for q in range(k):
                    s += np.exp(z[q] - m)
                confidence[r, j] = one / s
            else:
                confidence[r, j] = 0


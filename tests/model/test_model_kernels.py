"""The compiled inference passes (curbnet.model.kernels) against their NumPy / torch references."""
from __future__ import annotations

import numpy as np
import torch

from curbnet.model.inputs import CHANNELS, class_confidence, compute_stats, decode_rows, input_channels, scan_to_tensor
from curbnet.model.kernels import decode
from curbnet.scan import Scan


def test_decode_equals_the_torch_reference_ties_and_strides():
    rng = np.random.default_rng(0)
    h, w, k, r0 = 12, 40, 13, 3
    logits = rng.normal(0, 3, (h - r0, w + 8, k + 1)).astype(np.float32)
    logits[0, :5, :k] = 2.0                                            # ties: the first maximum wins, as torch
    hwk = torch.from_numpy(logits)[:, :w]                              # a strided view (the padded forward's)
    valid = rng.random((h, w)) > 0.2
    want = rng.random((h, w)) > 0.5
    ref_labels, ref_curb = decode_rows(hwk, valid, r0, 1, (3.9, 3.7))
    ref_conf = class_confidence(hwk, want & valid, r0)
    labels = np.full((h, w), 99, np.uint8)
    curb = np.full((h, w), -1, np.float32)
    conf = np.full((h, w), -1, np.float32)
    decode(hwk.numpy(), np.arange(w), valid, want, r0, np.float32(3.9), np.float32(3.7), labels, curb, conf, r0, h)
    np.testing.assert_array_equal(labels[r0:], ref_labels[r0:])
    np.testing.assert_allclose(curb[r0:], ref_curb[r0:], atol=2e-6)
    np.testing.assert_allclose(conf[r0:], ref_conf[r0:], atol=2e-6)
    assert (labels[:r0] == 99).all()                                   # rows above first_row are the caller's
    assert (labels[r0:][~valid[r0:]] == 0).all() and (conf[r0:][~(want & valid)[r0:]] == 0).all()

    # A column map: each scan column reads its network column's logits (the resampled forward's).
    src = ((np.arange(w) + 0.5) * (31 / w)).astype(np.int64)            # (w,) of 31 network columns
    net = torch.from_numpy(logits)[:, :31]
    ref_labels, ref_curb = decode_rows(net[:, torch.from_numpy(src)], valid, r0, 1, (3.9, 3.7))
    decode(np.ascontiguousarray(net.numpy()), src, valid, want, r0, np.float32(3.9), np.float32(3.7), labels, curb, conf, r0, h)
    np.testing.assert_array_equal(labels[r0:], ref_labels[r0:])
    np.testing.assert_allclose(curb[r0:], ref_curb[r0:], atol=2e-6)


def test_build_input_equals_the_numpy_reference_with_garbage_in_invalid_cells():
    from curbnet.sim import simulate
    scan, _ = next(iter(simulate("parked-driveways", 1, 5, variation="train")))
    stats = compute_stats([input_channels(scan)], channels=CHANNELS)
    dirty = scan.xyz.copy()
    dirty[~scan.valid] = np.nan                                        # allowed where there is no return
    inten = np.where(scan.valid, scan.intensity, 1e6).astype(np.float32)
    s = Scan(dirty, inten, scan.valid)
    for r0 in (0, 17):
        a = scan_to_tensor(s, stats, r0, compiled=True)
        b = scan_to_tensor(s, stats, r0, compiled=False)
        assert torch.isfinite(a).all() and a.shape == b.shape
        np.testing.assert_allclose(a.numpy(), b.numpy(), atol=1e-5)
        assert (a == b).float().mean() > 0.5                           # mostly bit-equal, else rounding


def test_build_input_in_two_halves_on_a_second_thread_is_bit_equal():
    from concurrent.futures import ThreadPoolExecutor
    from curbnet.sim import simulate
    scan, _ = next(iter(simulate("curve", 1, 6)))
    stats = compute_stats([input_channels(scan)], channels=CHANNELS)
    with ThreadPoolExecutor(1) as pool:
        for r0 in (0, 17, 63):
            one = scan_to_tensor(scan, stats, r0).clone()
            out = torch.full((scan.shape[0] - r0, scan.shape[1], len(CHANNELS)), float("nan"))
            two = scan_to_tensor(scan, stats, r0, out, pool=pool)
            assert torch.equal(one, two)                               # every row written, to the bit


def test_the_vectorizable_exp_is_within_two_float32_steps_of_e_to_the_x():
    from numba import njit
    from curbnet.model.kernels import exp_nonpositive

    @njit
    def many(x):
        out = np.empty_like(x)
        for i in range(x.size):
            out[i] = exp_nonpositive(x[i])
        return out

    x = np.concatenate([-np.abs(np.random.default_rng(0).normal(0, 8, 200_000)),
                        np.linspace(-87.0, 0.0, 10_001)]).astype(np.float32)
    got = many(x).astype(np.float64)
    ref = np.exp(x.astype(np.float64))
    step = np.spacing(ref.astype(np.float32)).astype(np.float64)        # one float32 step at e^x
    assert np.all(np.abs(got - ref) <= 2 * step)
    assert many(np.array([0.0], np.float32))[0] == 1.0
    # Below -87 the value is e^-87's (~1.6e-38), far under a softmax term that matters.
    low = many(np.array([-87.0, -100.0, -1e30], np.float32))
    assert np.all(low == low[0]) and 0 < low[0] < 2e-38

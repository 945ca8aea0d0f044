"""Training data: per-class intensity matching of synthetic scans onto real ones; synthetic sequences by sensor."""
import numpy as np

from curbnet.model.train.data import Sample, match_intensity


def _sample(rng, labels, intensity_by_class):
    raw = np.zeros((6, *labels.shape), np.float32)
    for c, (mu, sd) in intensity_by_class.items():
        m = labels == c
        raw[4][m] = rng.normal(mu, sd, m.sum())
    raw[5] = labels > 0
    return Sample(raw, labels, np.zeros(labels.shape, bool))


def test_match_intensity_maps_each_class_and_keeps_order():
    rng = np.random.default_rng(0)
    labels = rng.choice(np.array([4, 5, 7], np.uint8), size=(16, 200))
    sim = [_sample(rng, labels, {4: (7, 1), 5: (40, 5), 7: (14, 2)}) for _ in range(3)]
    real_labels = np.where(labels == 7, 4, labels).astype(np.uint8)          # no cars in "real"
    real = [_sample(rng, real_labels, {4: (7, 2), 5: (4, 1)}) for _ in range(3)]
    out = match_intensity(sim, real)
    marking = np.concatenate([s.raw[4][s.labels == 5] for s in out])
    real_marking = np.concatenate([s.raw[4][s.labels == 5] for s in real])
    assert abs(np.median(marking) - np.median(real_marking)) < 0.2            # 40 -> ~4
    cars_in, cars_out = (np.concatenate([s.raw[4][s.labels == 7] for s in ss]) for ss in (sim, out))
    assert np.array_equal(cars_in, cars_out)                                   # no real cars: unchanged
    a, b = sim[0].raw[4][sim[0].labels == 5], out[0].raw[4][out[0].labels == 5]
    assert np.array_equal(np.argsort(a, kind="stable"), np.argsort(b, kind="stable"))  # order kept
    assert np.array_equal(sim[0].raw[:4], out[0].raw[:4]) and sim[0].raw[4].max() > 30  # input untouched


def test_synthetic_training_sequences_take_the_sensors_in_turn(tmp_path):
    # data.sim_sensors: sequence q of each scenario entry is seen by sensors[q % n], so a network
    # trains on the HDL-64E's geometry (another beam table, ring width) as well as the Pandar64's.
    from curbnet.model.train.data import load_sim
    from curbnet.sensors import load_profile
    samples = load_sim(("straight",), 2, 2, 2, 7, tmp_path, "rangenet", "default", ("pandar64", "hdl64"))
    assert [s.name for s in samples] == ["sim-straight-7-0", "sim-straight-8_hdl64-0"]
    widths = [s.raw.shape[-1] for s in samples]
    assert widths == [load_profile("pandar64").columns, load_profile("hdl64").columns] and widths[0] != widths[1]
    assert all(s.curb.any() for s in samples)
    again = load_sim(("straight",), 2, 2, 2, 7, tmp_path, "rangenet", "default", ("pandar64", "hdl64"))   # from the cache
    assert all((a.raw == b.raw).all() for a, b in zip(samples, again))
    assert len(list(tmp_path.glob("*_hdl64.npz"))) == 1

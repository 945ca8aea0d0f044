"""The geometric stages on two threads (curbnet.worker) give what they give in line, bit for bit."""
from dataclasses import replace

import numpy as np
import pytest

from curbnet import worker
from curbnet.classes import ON_ROAD_IDS
from curbnet.errors import CurbnetInputError
from curbnet.detector import CurbDetector, DetectorConfig, LabelFreeDetector
from curbnet.stages.features import FeatureConfig, curb_features
import curbnet.stages.features as features_mod
from synthetic_scan import make_scan

sim = pytest.importorskip("curbnet.sim")

RESULT_ARRAYS = ("curb", "curb_points", "left", "right", "left_inliers", "right_inliers", "left_tracked",
                 "right_tracked", "left_cov", "right_cov")


def _run(detector_cls, threads: int, scans):
    det = detector_cls(replace(DetectorConfig(), threads=threads))
    return [det.process(s) for s in scans]


@pytest.mark.parametrize("detector_cls", [CurbDetector, LabelFreeDetector])
def test_two_threads_give_the_outputs_of_one(detector_cls):
    # Parked cars: column crossings, the memory and the queue all take part.
    scans = [s for s, _ in sim.simulate("parked-cars", 8, 1)]
    one, two = _run(detector_cls, 1, scans), _run(detector_cls, 2, scans)
    assert sum(int(r.curb.sum()) for r in one) > 100      # a test that can fail: there is work to compare
    for a, b in zip(one, two):
        for name in RESULT_ARRAYS:
            assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name
        assert len(a.segments) == len(b.segments)
        assert all(np.array_equal(p, q) for p, q in zip(a.segments, b.segments))


def test_a_failing_ring_search_ends_the_column_search_too(monkeypatch):
    scan = make_scan(noise=0.01)
    on_road = scan.valid & np.isin(scan.labels, ON_ROAD_IDS)
    orig = features_mod.line_candidates

    def ring_fails(p, line, col, width, ring, *args, **kwargs):
        if ring:
            raise RuntimeError("ring search failed")
        return orig(p, line, col, width, ring, *args, **kwargs)

    monkeypatch.setattr(features_mod, "line_candidates", ring_fails)
    pool = worker.second_thread()
    with pytest.raises(RuntimeError, match="ring search failed"):
        curb_features(scan.xyz, on_road, FeatureConfig(), pool=pool)
    # The column job did not hang on the rings' noise: the worker takes new work at once.
    assert pool.submit(lambda: 7).result(timeout=10) == 7


def test_the_worker_thread_does_not_submit_to_itself():
    pool = worker.second_thread()
    assert pool is worker.second_thread()
    assert pool.submit(worker.second_thread).result(timeout=10) is None


def test_threads_is_one_or_two():
    with pytest.raises(CurbnetInputError, match="threads"):
        replace(DetectorConfig(), threads=3).check()


def _detect_in_child(queue):
    from synthetic_scan import make_scan as mk
    r = CurbDetector().process(mk(noise=0.01))
    queue.put(int(r.curb.sum()))


def test_a_forked_child_gets_a_thread_of_its_own():
    import multiprocessing as mp
    worker.second_thread().submit(lambda: None).result(timeout=10)   # the parent's thread exists
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    child = ctx.Process(target=_detect_in_child, args=(q,))
    child.start()
    child.join(60)
    alive = child.is_alive()
    if alive:
        child.kill()
    assert not alive, "the child hung on the parent's worker thread"
    assert q.get(timeout=5) == int(CurbDetector().process(make_scan(noise=0.01)).curb.sum())


def test_the_cnn_decodes_the_same_on_one_thread_and_two():
    from curbnet.hybrid import HybridDetector
    det = HybridDetector()
    pred = det.predictor
    scan, _ = next(iter(sim.simulate("curve", 1, 3)))
    ground = det.detector.ground_of(scan)
    out = {}
    for threads in (1, 2):
        pred.threads = threads
        out[threads] = pred.predict_all(scan, ground, scan.valid)
    assert (out[1].labels > 0).sum() > 1000
    for name in ("labels", "curb", "confidence"):
        assert np.array_equal(getattr(out[1], name), getattr(out[2], name)), name


def test_in_halves_covers_the_range_once_in_line_or_on_the_pool():
    from concurrent.futures import ThreadPoolExecutor
    from curbnet.worker import in_halves

    def fill(out, tag, a, b):
        out[a:b] += tag
    for pool in (None, ThreadPoolExecutor(1)):
        for start, stop in ((0, 9), (3, 4), (5, 5)):
            out = np.zeros(10)
            in_halves(pool, start, stop, fill, out, 1.0)
            assert out.tolist() == [1.0 if start <= i < stop else 0.0 for i in range(10)]


def test_a_deferred_job_hands_its_result_or_its_error_to_the_waiter():
    job, fut = worker.deferred(lambda a, b: a + b, 2, 3)
    assert not fut.done()
    job()
    assert fut.result() == 5
    job, fut = worker.deferred(lambda: 1 / 0)
    job()                                                  # the job itself does not raise...
    with pytest.raises(ZeroDivisionError):
        fut.result()                                       # ...its waiter does


@pytest.mark.parametrize("threads", [1, 2])
def test_the_feature_stage_runs_its_then_job_once_on_the_worker_or_in_line(threads):
    import threading
    scan = next(iter(sim.simulate("straight", 1, 3)))[0]
    on_road = np.isin(scan.labels, ON_ROAD_IDS) & scan.valid
    where = []
    job, fut = worker.deferred(lambda: where.append(threading.current_thread().name) or 7)
    pool = worker.second_thread() if threads == 2 else None
    curb_features(scan.xyz, on_road, FeatureConfig(), pool=pool, then=job)
    assert fut.result(timeout=10) == 7 and len(where) == 1
    assert where[0].startswith(worker.NAME) == (threads == 2)
    # A scan with no on-road line still runs it (the early return).
    job, fut = worker.deferred(lambda: 8)
    curb_features(scan.xyz, np.zeros_like(on_road), FeatureConfig(), pool=pool, then=job)
    assert fut.result(timeout=10) == 8
    # Two on-road cells several rows apart: the column job has started before the ring entries
    # are listed (too few), and it ends too (no wait on the rings' noise), the then job once.
    few = np.zeros_like(on_road)
    few[10, 5] = few[14, 9] = True
    job, fut = worker.deferred(lambda: 9)
    got = curb_features(scan.xyz, few, FeatureConfig(), pool=pool, then=job)
    assert fut.result(timeout=10) == 9 and not got.curb.any() and got.cross_xy.shape == (0, 2)
    if pool is not None:
        assert pool.submit(lambda: 6).result(timeout=10) == 6


def test_in_halves_at_any_split_writes_what_one_pass_writes():
    # The split (halfway, or given: where the work divides evenly) changes only who writes which rows.
    from curbnet.worker import in_halves, second_thread
    seen = []

    def fill(out, r0, r1):
        seen.append((r0, r1))
        out[r0:r1] = np.arange(r0, r1) * 2 + 1

    for mid in (None, 0, 3, 9, 10, -5, 99):
        for pool in (None, second_thread()):
            out, seen[:] = np.zeros(10, np.int64), []
            in_halves(pool, 0, 10, fill, out, mid=mid)
            assert np.array_equal(out, np.arange(10) * 2 + 1)
            cut = 5 if mid is None else min(max(mid, 0), 10)
            assert sorted(seen) == ([(0, 10)] if pool is None else [(0, cut), (cut, 10)])
    # A busy worker: the second half is done here, once, and the worker's later work is unaffected.
    import threading
    gate, out = threading.Event(), np.zeros(10, np.int64)
    pool = second_thread()
    busy = pool.submit(gate.wait, 5)
    seen[:] = []
    in_halves(pool, 0, 10, fill, out, mid=4)
    assert np.array_equal(out, np.arange(10) * 2 + 1) and sorted(seen) == [(0, 4), (4, 10)]
    assert not busy.done()
    gate.set()
    assert busy.result() is True and seen == [(0, 4), (4, 10)]            # the cancelled half never ran

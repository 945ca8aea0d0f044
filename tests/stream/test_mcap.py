"""MCAP logs in Foxglove's schemas, read back with the `mcap` reader (and decoded with its protobuf support)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from curbnet.cli import main

pytest.importorskip("foxglove")
from mcap.reader import make_reader  # noqa: E402

SCHEMAS = {"/curbnet/scan": "foxglove.PointCloud", "/curbnet/curbs": "foxglove.SceneUpdate",
           "/tf": "foxglove.FrameTransform", "/curbnet/ego_pose": "foxglove.PoseInFrame"}


def test_detect_mcap_reads_back(sim_run, tmp_path):
    folder, results = sim_run
    out, log = tmp_path / "out", tmp_path / "logs" / "run.mcap"
    assert main(["detect", str(folder), "--labels", "gt", "--out", str(out), "--no-map", "--mcap", str(log)]) == 0
    n = len(results)
    with open(log, "rb") as fh:
        reader = make_reader(fh)
        summ = reader.get_summary()
        channels = {c.topic: c for c in summ.channels.values()}
        counts = {c.topic: summ.statistics.channel_message_counts.get(c.id, 0) for c in summ.channels.values()}
        assert set(SCHEMAS) <= set(channels)
        for topic, schema in SCHEMAS.items():
            c = channels[topic]
            assert c.message_encoding == "protobuf" and summ.schemas[c.schema_id].name == schema
            assert counts[topic] == n, (topic, counts)
        assert counts.get("/curbnet/events", 0) == 0                    # detect raises no events
    summary = json.loads((out / "summary.json").read_text())
    assert summary["mcap"]["messages"]["/curbnet/scan"] == n

    from mcap_protobuf.decoder import DecoderFactory
    with open(log, "rb") as fh:
        decoded = list(make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
            topics=["/curbnet/scan", "/curbnet/curbs", "/tf"], log_time_order=True))
    clouds = [m for _, ch, _, m in decoded if ch.topic == "/curbnet/scan"]
    updates = [m for _, ch, _, m in decoded if ch.topic == "/curbnet/curbs"]
    tfs = [m for _, ch, _, m in decoded if ch.topic == "/tf"]
    for (scan, r), cloud, upd, tf in zip(results, clouds, updates, tfs):
        assert cloud.frame_id == "lidar" and [f.name for f in cloud.fields] == ["x", "y", "z", "intensity", "curb"]
        pts = np.frombuffer(cloud.data, dtype=np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"),
                                                        ("intensity", "<f4"), ("curb", "u1")]))
        assert len(pts) == int(scan.valid.sum()) and cloud.point_stride == 17
        assert int(pts["curb"].sum()) == int(r.curb[scan.valid].sum()) > 0    # the per-point curb flag
        assert np.allclose(pts["x"], scan.xyz[scan.valid][:, 0])
        drawn = {e.id for e in upd.entities}
        assert drawn == {k for k in ("left", "right", "left_tracked", "right_tracked") if np.isfinite(getattr(r, k)).all()}
        assert {d.id for d in upd.deletions} == {"left", "right", "left_tracked", "right_tracked"} - drawn
        assert np.allclose([tf.translation.x, tf.translation.y, tf.translation.z], scan.pose[:3, 3])
        assert tf.parent_frame_id == "world" and tf.child_frame_id == "lidar"


def test_stream_mcap_has_events_and_a_failed_run_leaves_no_file(sim_run, tmp_path, broker):
    folder, _ = sim_run
    log = tmp_path / "s.mcap"
    assert main(["stream", str(folder), "--labels", "gt", "--mqtt", broker.address, "--out", str(tmp_path / "o"),
                 "--no-map", "--mcap", str(log)]) == 0
    with open(log, "rb") as fh:
        summ = make_reader(fh).get_summary()
    events = json.loads((tmp_path / "o" / "summary.json").read_text())["stream"]["events"]
    ch = next(c for c in summ.channels.values() if c.topic == "/curbnet/events")
    assert summ.schemas[ch.schema_id].name == "foxglove.Log"
    assert summ.statistics.channel_message_counts[ch.id] == sum(events.values()) > 0

    from curbnet.stream.mcap_log import McapSink
    scan, r = sim_run[1][0]
    sink = McapSink(tmp_path / "failed.mcap")
    sink.add(scan, r)
    sink.abort()
    assert list(tmp_path.glob("*failed*")) == [] and list(tmp_path.glob(".failed*")) == []

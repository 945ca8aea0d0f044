"""Publishing through a real broker (mosquitto on 127.0.0.1): intact and in order, through a broker
restart, and the whole `curbnet stream` command. Every wait is bounded."""
from __future__ import annotations

import json
import time

import numpy as np
import pytest

from curbnet.cli import main
from curbnet.errors import CurbnetInputError
from curbnet.stream.message import curb_message, encode
from curbnet.stream.publisher import MqttPublisher, PublisherConfig, parse_hostport
from curbnet.stream.subscriber import Collector


def frames_of(results, n: int) -> list[dict]:
    """n messages: the simulated run's results cycled, frames 0..n-1 (the transport is under test)."""
    return [json.loads(encode(curb_message(i, *results[i % len(results)]))) for i in range(n)]


def test_thousand_frames_received_intact_in_order(broker, sim_run):
    msgs = frames_of(sim_run[1], 1000)
    coll = Collector(broker.host, broker.port, ["t/curbs"])
    pub = None
    try:
        assert coll.wait_subscribed(10.0)
        pub = MqttPublisher(broker.host, broker.port)
        for m in msgs:
            pub.publish("t/curbs", encode(m))
        assert pub.flush(30.0), pub.stats()
        assert coll.wait_for(lambda got: len(got) >= 1000, 30.0), len(coll.messages)
        got = [m for _, m in coll.on("t/curbs")]
    finally:
        stats = pub.close(timeout=5.0) if pub else None
        coll.close()
    assert got == msgs                                                   # intact, in order, none twice
    assert stats["acked"] == 1000 and stats["dropped"] == 0 and stats["unsent"] == 0


def test_broker_killed_and_restarted_stream_goes_on_drops_counted(broker, sim_run):
    msgs = frames_of(sim_run[1], 600)
    coll = Collector(broker.host, broker.port, ["t/curbs"])
    cfg = PublisherConfig(queue_size=50, reconnect_min_s=0.1, reconnect_max_s=0.5, close_timeout_s=10.0)
    pub = MqttPublisher(broker.host, broker.port, cfg)
    slowest = 0.0
    try:
        assert coll.wait_subscribed(10.0)
        for i, m in enumerate(msgs):
            if i == 200:
                assert pub.flush(10.0)
                broker.kill()
                end = time.monotonic() + 10.0
                while pub.stats()["connected"] and time.monotonic() < end:   # the client notices
                    time.sleep(0.01)
                assert not pub.stats()["connected"]
            if i == 400:                                                 # 200 frames while away: 150 dropped
                broker.start()
                assert coll.wait_subscribed(10.0, connects=2)
                end = time.monotonic() + 10.0
                while not pub.stats()["connected"] and time.monotonic() < end:
                    time.sleep(0.01)
            t0 = time.perf_counter()
            pub.publish("t/curbs", encode(m))
            slowest = max(slowest, time.perf_counter() - t0)
            time.sleep(0.002)
        assert pub.flush(15.0), pub.stats()
        coll.wait_for(lambda got: any(m["frame"] == 599 for _, _, m in got), 10.0)
    finally:
        stats = pub.close(timeout=5.0)
        coll.close()
    frames = [m["frame"] for _, m in coll.on("t/curbs")]
    assert stats["disconnects"] >= 1 and stats["connects"] >= 2
    assert stats["dropped"] > 0 and stats["unsent"] == 0
    assert stats["acked"] + stats["dropped"] == 600
    assert stats["max_queued"] <= cfg.queue_size
    assert frames[-1] == 599 and frames == sorted(frames)               # went on after the restart, in order
    assert set(range(400, 600)) <= set(frames)                          # everything after the restart arrived
    assert slowest < 0.5                                                 # publish never waited on the network


def test_unreachable_broker_never_blocks_and_counts_unsent():
    from helpers import free_port
    pub = MqttPublisher("127.0.0.1", free_port(), PublisherConfig(queue_size=10, reconnect_min_s=0.1, reconnect_max_s=0.2))
    t0 = time.perf_counter()
    for i in range(100):
        pub.publish("t/x", b"{}")
    assert time.perf_counter() - t0 < 1.0
    stats = pub.close(timeout=0.5)
    assert stats["dropped"] == 90 and stats["unsent"] == 10 and stats["acked"] == 0 and stats["connects"] == 0


def test_parse_hostport():
    assert parse_hostport("127.0.0.1:1883") == ("127.0.0.1", 1883)
    assert parse_hostport("[::1]:1883") == ("::1", 1883)
    for bad in ("127.0.0.1", ":1883", "host:0", "host:http"):
        with pytest.raises(CurbnetInputError, match="--mqtt"):
            parse_hostport(bad)


def test_stream_command_end_to_end(broker, sim_run, tmp_path, capsys):
    folder, results = sim_run
    coll = Collector(broker.host, broker.port, ["run/#"])
    try:
        assert coll.wait_subscribed(10.0)
        out = tmp_path / "out"
        rc = main(["stream", str(folder), "--labels", "gt", "--mqtt", broker.address, "--topic", "run",
                   "--out", str(out), "--no-map"])
        assert rc == 0
        n = len(results)
        assert coll.wait_for(lambda got: sum(t == "run/curbs" for _, t, _ in got) >= n, 10.0)
        curbs = [m for _, m in coll.on("run/curbs")]
        events = [m for _, m in coll.on("run/events")]
    finally:
        coll.close()
    assert [m["frame"] for m in curbs] == list(range(n))
    for m, (scan, r) in zip(curbs, results):                          # the same detector, the same answers
        assert m["name"] == scan.name and m["tracking"] == r.tracking
    summary = json.loads((out / "summary.json").read_text())
    st = summary["stream"]
    assert st["publisher"]["acked"] == n + len(events) and st["publisher"]["dropped"] == 0
    assert st["events"] == {k: sum(e["type"] == k for e in events) for k in {e["type"] for e in events}}
    assert [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()] == events
    kinds = [(e["type"], e["side"]) for e in events]
    assert kinds.count(("intersection_ahead", None)) == 1 and ("curb_found", "left") in kinds
    assert (out / "curb_map.geojson").is_file() and st["map"]["lines"] >= 2
    assert "published to" in capsys.readouterr().out

    # The same street again against that map: nothing changed. Against a map with the left curb
    # moved 1 m: map_change events.
    again = tmp_path / "again"
    assert main(["stream", str(folder), "--labels", "gt", "--mqtt", broker.address, "--topic", "run",
                 "--out", str(again), "--no-map", "--map", str(out / "curb_map.geojson")]) == 0
    assert json.loads((again / "summary.json").read_text())["stream"]["map"] == {
        "path": str(again / "curb_map.geojson"), "lines": st["map"]["lines"], "compared": True, "changes": 0}
    prev = json.loads((out / "curb_map.geojson").read_text())
    path = np.array(next(f for f in prev["features"] if f["properties"]["kind"] == "ego_path")["geometry"]["coordinates"])
    heading = (path[-1] - path[0]) / np.linalg.norm(path[-1] - path[0])
    normal = np.array([-heading[1], heading[0]])                        # to the left of the path
    for f in prev["features"]:
        if f["properties"].get("side") == "left":
            f["geometry"]["coordinates"] = (np.array(f["geometry"]["coordinates"]) + normal).tolist()
    moved = tmp_path / "moved.geojson"
    moved.write_text(json.dumps(prev))
    coll = Collector(broker.host, broker.port, ["run/events"])
    try:
        assert coll.wait_subscribed(10.0)
        third = tmp_path / "third"
        assert main(["stream", str(folder), "--labels", "gt", "--mqtt", broker.address, "--topic", "run",
                     "--out", str(third), "--no-map", "--map", str(moved)]) == 0
        coll.wait_for(lambda got: any(m["type"] == "map_change" for _, _, m in got), 10.0)
        changes = [m for _, m in coll.on("run/events") if m["type"] == "map_change"]
    finally:
        coll.close()
    assert changes and {c["side"] for c in changes} == {"left"}
    assert len(changes) == json.loads((third / "summary.json").read_text())["stream"]["map"]["changes"]


def test_stream_bad_input_is_one_line(tmp_path, sim_run, capsys):
    folder, _ = sim_run
    assert main(["stream", str(folder), "--labels", "gt", "--mqtt", "nohost", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--mqtt" in err[0]
    bad = tmp_path / "bad.geojson"
    bad.write_text("[]")
    assert main(["stream", str(folder), "--labels", "gt", "--mqtt", "127.0.0.1:1", "--out", str(tmp_path / "o"),
                 "--map", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.geojson" in err[0]
    assert not (tmp_path / "o").exists()


def test_stream_bench_reports_latency_and_throughput(broker, sim_run, tmp_path):
    folder, results = sim_run
    out = tmp_path / "b"
    assert main(["stream", str(folder), "--labels", "gt", "--mqtt", broker.address, "--out", str(out),
                 "--no-map", "--bench", "50"]) == 0
    bench = json.loads((out / "bench.json").read_text())
    assert bench["live"]["received"] == bench["live"]["n"] == len(results)
    assert 0 < bench["live"]["p50_ms"] <= bench["live"]["p99_ms"]
    for key in ("burst", "paced_100hz"):
        b = bench[key]
        assert b["acked"] == b["messages"] == 50 and b["dropped"] == 0 and b["received"] == 50
        assert b["acked_per_s"] > 0 and b["n"] == 50

"""`curbnet stream DATA --mqtt HOST:PORT --out OUT`: detect over a sequence and publish each frame live.

PREFIX/curbs gets one JSON message per frame (QoS 1), PREFIX/events the hazard and map-change
events; OUT gets what `curbnet detect` writes plus curb_map.geojson and events.jsonl, and
summary.json the publisher's counters (sent, dropped, unsent). See curbnet.stream.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from .. import config as config_mod
from ..detector import DetectorConfig
from ..errors import CurbnetInputError
from ..io import load_sequence
from ..io.atomic import atomic_path
from ..io.atomic import check_output_folder
from ..label_modes import LABEL_MODES
from ..runner import RUN_MARKER, detect_sequence, make_detector
from .args import positive_int
from .detect import THREADS_HELP, default_threads


def add_parser(sub) -> None:
    p = sub.add_parser("stream", help="detect over a sequence and publish each frame's curbs and hazard events over MQTT",
                       description="Publishes PREFIX/curbs (one JSON message a frame, schema curbnet.curbs v1) and "
                                   "PREFIX/events (curb found/lost, intersection ahead/passed, curb near/clear, map "
                                   "change), QoS 1. The detector never waits on the broker: messages wait in a bounded "
                                   "queue that drops its oldest, and a lost broker is reconnected with backoff.")
    p.add_argument("data", type=Path, help="PandaSet sequence folder or organized folder")
    p.add_argument("--mqtt", required=True, metavar="HOST:PORT", help="MQTT broker")
    p.add_argument("--out", type=Path, required=True, help="run folder: <frame>.npz, summary.json, curb_map.geojson, events.jsonl")
    p.add_argument("--topic", default="curbnet", metavar="PREFIX", help="topic prefix (default: curbnet)")
    p.add_argument("--realtime", action="store_true", help="replay at sensor rate (the scans' timestamps); default: as fast as it runs")
    p.add_argument("--labels", choices=LABEL_MODES, default="model", help="as for detect (default: model, the hybrid on raw scans)")
    p.add_argument("--config", type=Path, default=None, help="detector config YAML (configs/default.yaml)")
    p.add_argument("--stream-config", type=Path, default=None,
                   help="stream config YAML: hazards, curb_map, publisher sections (curbnet.stream.sink.StreamConfig)")
    p.add_argument("--checkpoint", type=Path, default=None, help="RangeNet checkpoint for --labels model (default: shipped)")
    p.add_argument("--threads", type=positive_int, default=None, help=THREADS_HELP)
    p.add_argument("--map", type=Path, default=None, metavar="PREV",
                   help="previous curb map (a curb_map.geojson): changes beyond the tolerance are published as map_change events")
    p.add_argument("--mcap", type=Path, default=None, metavar="FILE", help="also log the run to an MCAP file (Foxglove schemas)")
    p.add_argument("--near-m", type=float, default=None, help="m, gap from the ego's side to a curb that raises curb_near (default 0.5)")
    p.add_argument("--queue", type=positive_int, default=None, help="messages held while the broker is slow or away (default 1000; oldest dropped)")
    p.add_argument("--no-map", action="store_true", help="skip OUT/map.png")
    p.add_argument("--bench", type=positive_int, nargs="?", const=5000, default=None, metavar="N",
                   help="measure: subscribe on the same broker, report latency from detector output to subscriber for "
                        "the run, then publish N (default 5000) of its messages back to back (throughput) and up to 1000 "
                        "at 100 Hz (latency without a backlog); OUT/bench.json")
    p.set_defaults(func=run)


def stream_config(args: argparse.Namespace):
    """The StreamConfig of --stream-config, with --near-m and --queue on top."""
    from ..stream.sink import StreamConfig
    scfg = config_mod.load(StreamConfig, args.stream_config)
    if args.near_m is not None:
        scfg.hazards.near_m = args.near_m
    if args.queue is not None:
        scfg.publisher.queue_size = args.queue
    try:
        scfg.check()
    except CurbnetInputError as exc:   # name the flag the user typed
        raise CurbnetInputError("--near-m/--queue", exc.problem) from None
    return scfg


def run_with_sinks(seq, det, args, cfg, sinks) -> dict:
    """detect_sequence with `sinks`; a failure aborts them (no partial MCAP, publisher threads stopped)."""
    try:
        return detect_sequence(seq, det, args.out, args.labels, cfg, str(args.data), not args.no_map, sinks=sinks)
    except BaseException:
        for s in sinks:
            s.abort()
        raise


def run(args: argparse.Namespace) -> int:
    from ..stream.curb_map import read_map
    from ..stream.publisher import MqttPublisher, parse_hostport
    from ..stream.realtime import Paced
    from ..stream.sink import StreamSink, topics
    check_output_folder(args.out, [args.data], RUN_MARKER)  # before the broker and the model
    host, port = parse_hostport(args.mqtt)
    scfg = stream_config(args)
    previous = read_map(args.map) if args.map is not None else None
    cfg = config_mod.load(DetectorConfig, args.config)
    seq = load_sequence(args.data)
    det = make_detector(args.labels, cfg, args.checkpoint, args.threads or default_threads())
    collector = None
    if args.bench is not None:
        from ..stream.bench import ExternalCollector
        try:
            collector = ExternalCollector(host, port, [topics(args.topic)["curbs"]], len(seq), 60.0 + 2.0 * len(seq))
        except RuntimeError as exc:
            raise CurbnetInputError("--mqtt", f"--bench: {exc}") from None
    sinks = []
    try:
        if args.mcap is not None:
            from ..stream.mcap_log import McapSink
            sinks.append(McapSink(args.mcap))
        sinks.insert(0, StreamSink(MqttPublisher(host, port, scfg.publisher), args.topic, args.out, scfg, previous,
                                   event_sinks=sinks[:]))
        summary = run_with_sinks(Paced(seq) if args.realtime else seq, det, args, cfg, sinks)
    except BaseException:
        if collector is not None:
            collector.proc.kill()
        raise
    st = summary["stream"]
    pub = st["publisher"]
    print(f"{summary['frames']} frames -> {args.out}; published to {pub['broker']} {st['topics']['curbs']}: "
          f"{pub['acked']} acknowledged, {pub['dropped']} dropped, {pub['unsent']} unsent, {pub['disconnects']} disconnects; "
          f"events {st['events'] or 'none'}; curb map {st['map']['lines']} lines"
          + (f", {st['map']['changes']} changes against {args.map}" if previous is not None else "")
          + (f"; MCAP {args.mcap}" if args.mcap is not None else ""))
    if pub["connects"] == 0:
        print(f"curbnet stream: warning: never connected to the broker at {host}:{port}")
    if collector is not None:
        report_bench(collector, summary, host, port, args)
    return 0


def report_bench(collector, summary: dict, host: str, port: int, args) -> None:
    """Latency of the run just published, then a back-to-back burst of its messages and a paced
    run; OUT/bench.json. The subscriber runs in its own process."""
    from ..stream.bench import burst, latency_ms
    from ..stream.sink import topics
    curbs = topics(args.topic)["curbs"]
    n = summary["stream"]["frames_published"]
    live = collector.result(curbs)
    result = {"live": {"frames": n, "received": len(live), **latency_ms(live),
                       "detector_total_ms_median": summary["median_ms"]["total"]}}
    print(f"bench live: {len(live)}/{n} frames received, latency detector output -> subscriber "
          f"p50 {result['live'].get('p50_ms', float('nan')):.2f} ms, p99 {result['live'].get('p99_ms', float('nan')):.2f} ms")
    if args.bench > 0 and live:
        topic = curbs.rsplit("/", 1)[0] + "/bench"
        for key, rate in (("burst", None), ("paced_100hz", 100.0)):
            b = burst(host, port, [m for _, m in live], args.bench if rate is None else min(args.bench, 1000), topic, rate)
            result[key] = b
            print(f"bench {key}: {b['acked']}/{b['messages']} messages of ~{b['bytes_per_msg']} B acknowledged in "
                  f"{b['publish_s']:.2f} s = {b['acked_per_s']:.0f} msg/s; {b['received']} received "
                  f"({b['received_per_s']:.0f} msg/s), latency p50 {b.get('p50_ms', float('nan')):.2f} ms, "
                  f"p99 {b.get('p99_ms', float('nan')):.2f} ms")
    with atomic_path(args.out / "bench.json") as tmp:
        tmp.write_text(json.dumps(result, indent=1))

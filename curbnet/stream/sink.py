"""The run sink `curbnet stream` hands to `detect_sequence`: per frame, the curbs message, the hazard
events and the curb map; at the end, the map (and its changes against a previous one) and the
publisher's counters in summary.json.
"""
from __future__ import annotations

import json
import logging
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .. import config as config_mod
from ..io.atomic import atomic_path
from .curb_map import CurbMap, CurbMapConfig, compare_maps
from .events import HazardConfig, HazardMonitor
from .message import curb_message, encode, event_message
from .publisher import PublisherConfig

log = logging.getLogger(__name__)
MAP_FILE, EVENTS_FILE = "curb_map.geojson", "events.jsonl"


@dataclass
class StreamConfig:
    hazards: HazardConfig = field(default_factory=HazardConfig)
    curb_map: CurbMapConfig = field(default_factory=CurbMapConfig)
    publisher: PublisherConfig = field(default_factory=PublisherConfig)

    def check(self) -> None:
        for part in (self.hazards, self.curb_map, self.publisher):
            part.check()


def topics(prefix: str) -> dict[str, str]:
    """The topics of a run under PREFIX: curbs (one message a frame) and events."""
    prefix = prefix.rstrip("/")
    return {"curbs": f"{prefix}/curbs", "events": f"{prefix}/events"}


class StreamSink:
    """Publish a run live (see the module doc).

    Parameters
    ----------
    publisher : anything with publish(topic, payload) and close() -> dict (an MqttPublisher)
    prefix : topic prefix (PREFIX/curbs, PREFIX/events)
    out : the run folder: curb_map.geojson and events.jsonl go there
    cfg : StreamConfig
    previous_map : a previous curb map (GeoJSON dict, `read_map`) to compare this run's with
    event_sinks : objects with event(msg) that also get every event (e.g. the MCAP log)
    """

    def __init__(self, publisher, prefix: str, out: Path, cfg: StreamConfig | None = None,
                 previous_map: dict | None = None, event_sinks=()):
        self.publisher, self.topics, self.out = publisher, topics(prefix), Path(out)
        self.run_folder = self.out  # where the files are written: runner.detect_sequence points it at its temp run folder
        self.cfg = cfg or StreamConfig()
        self.hazards = HazardMonitor(self.cfg.hazards)
        self.curb_map = CurbMap(self.cfg.curb_map)
        self.previous_map = previous_map
        self.event_sinks = tuple(event_sinks)
        self.events: list[dict[str, Any]] = []
        self.frame = 0
        self._last = (0, "", 0.0)                                      # frame, name, timestamp of the last frame

    def _raise(self, kind: str, side: str | None, detail: dict) -> None:
        frame, name, ts = self._last
        msg = event_message(kind, frame, name, ts, side, detail)
        self.events.append(msg)
        self.publisher.publish(self.topics["events"], encode(msg))
        for s in self.event_sinks:
            s.event(msg)

    def add(self, scan, result) -> None:
        """One frame: publish its result, raise its events, add it to the map."""
        self._last = (self.frame, scan.name, float(scan.timestamp))
        self.publisher.publish(self.topics["curbs"], encode(curb_message(self.frame, scan, result)))
        for kind, side, detail in self.hazards.update(result):
            self._raise(kind, side, detail)
        self.curb_map.add(scan, result)
        self.frame += 1

    def close(self, summary: dict) -> None:
        """Write the map, raise its changes, drain and close the publisher, fill summary["stream"]."""
        gj = self.curb_map.save(self.run_folder / MAP_FILE, data=summary.get("data"))
        changes = compare_maps(gj, self.previous_map, self.cfg.curb_map) if self.previous_map is not None else []
        for ch in changes:
            self._raise("map_change", ch["side"], ch)
        if changes:
            log.warning("curb map: %d change(s) against the previous map", len(changes))
        with atomic_path(self.run_folder / EVENTS_FILE) as tmp:
            tmp.write_text("".join(json.dumps(e) + "\n" for e in self.events))
        stats = self.publisher.close()
        summary["stream"] = {
            "topics": self.topics, "frames_published": self.frame, "publisher": stats,
            "events": dict(Counter(e["type"] for e in self.events)),
            "map": {"path": str(self.out / MAP_FILE), "lines": sum(f["properties"]["kind"] == "curb" for f in gj["features"]),
                    "compared": self.previous_map is not None, "changes": len(changes)},
            "config": config_mod.to_dict(self.cfg),
        }

    def abort(self) -> None:
        """A failed run: stop the publisher's threads (what is queued is lost)."""
        self.publisher.close(timeout=0.0)

"""An MCAP log of a run in Foxglove's message schemas (foxglove-sdk, offline), so the run opens in Foxglove.

Channels (all protobuf, schemas foxglove.*):

    /curbnet/scan      PointCloud       the scan's valid cells in frame "lidar": x, y, z (float32, m),
                                        intensity (float32, the reader's units), curb (uint8, 1 = curb)
    /curbnet/curbs     SceneUpdate      the fits and tracked curves in frame "lidar" (lines, 0..max_x m
                                        ahead within each fit's support); a side without one is deleted
    /tf                FrameTransform   world -> lidar, the scan's pose
    /curbnet/ego_pose  PoseInFrame      the sensor's pose in frame "world"
    /curbnet/events    Log              hazard and map events (when the run raises them)

Log and publish times are the scans' timestamps. The file is written beside its target and renamed
onto it when the run ends, so a failed run leaves no half-written log.
"""
from __future__ import annotations

import json
import os
import uuid
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

TOPICS = {"scan": "/curbnet/scan", "curbs": "/curbnet/curbs", "tf": "/tf", "pose": "/curbnet/ego_pose",
          "events": "/curbnet/events"}
LIDAR_FRAME, WORLD_FRAME = "lidar", "world"
CURVES = {"left": (0.0, 1.0, 1.0), "right": (1.0, 0.0, 1.0),              # RGB: fits cyan / magenta,
          "left_tracked": (1.0, 1.0, 0.0), "right_tracked": (1.0, 0.6, 0.0)}   # tracks yellow / orange
POINT_DTYPE = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4"), ("curb", "u1")])


def _ns(t: float) -> int:
    """Seconds -> integer nanoseconds (MCAP times are unsigned: clipped at 0)."""
    return max(int(round(float(t) * 1e9)), 0)


def _stamp(t_ns: int):
    from foxglove.messages import Timestamp
    return Timestamp(sec=t_ns // 1_000_000_000, nsec=t_ns % 1_000_000_000)


def _curve_x(support: np.ndarray, max_x: float) -> np.ndarray:
    """(n,) m ahead where a curve is drawn: its fit's support within 0..max_x, all of it when unsupported."""
    lo, hi = (0.0, max_x) if not np.isfinite(support).all() else (max(float(support[0]), 0.0), min(float(support[1]), max_x))
    return np.linspace(lo, hi, 21) if hi > lo else np.zeros(0)


class McapSink:
    """A run sink (`add(scan, result)`, `close(summary)`, `abort()`) writing one MCAP file.

    Parameters
    ----------
    path : the .mcap file (replaced when the run ends)
    max_x : m ahead to which curves are drawn
    """

    def __init__(self, path: str | Path, max_x: float = 20.0):
        import foxglove
        from foxglove import channels as ch
        self.path, self.max_x = Path(path), max_x
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = self.path.with_name(f".{self.path.stem}.{uuid.uuid4().hex[:8]}.mcap")
        self.ctx = foxglove.Context()                                  # own context: no other sink sees these channels
        self.writer = foxglove.open_mcap(self._tmp, context=self.ctx)
        self.channels = {"scan": ch.PointCloudChannel(TOPICS["scan"], context=self.ctx),
                         "curbs": ch.SceneUpdateChannel(TOPICS["curbs"], context=self.ctx),
                         "tf": ch.FrameTransformChannel(TOPICS["tf"], context=self.ctx),
                         "pose": ch.PoseInFrameChannel(TOPICS["pose"], context=self.ctx),
                         "events": ch.LogChannel(TOPICS["events"], context=self.ctx)}
        self.counts = {k: 0 for k in self.channels}
        self._last_time = 0

    def _log(self, key: str, msg, t_ns: int) -> None:
        self.channels[key].log(msg, log_time=t_ns)
        self.counts[key] += 1

    def add(self, scan, result) -> None:
        """Log one frame: point cloud with curb flags, curves, transform and pose."""
        from foxglove import messages as fm
        t_ns = _ns(scan.timestamp)
        self._last_time = t_ns
        stamp = _stamp(t_ns)
        valid = scan.valid                                             # (H, W) bool
        pts = np.empty(int(valid.sum()), dtype=POINT_DTYPE)            # (N,) one per valid cell
        xyz = scan.xyz[valid]                                          # (N, 3) m, sensor frame
        pts["x"], pts["y"], pts["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
        pts["intensity"] = scan.intensity[valid]
        pts["curb"] = result.curb[valid]
        F = fm.PackedElementFieldNumericType
        fields = [fm.PackedElementField(name=n, offset=POINT_DTYPE.fields[n][1], type=t) for n, t in
                  (("x", F.Float32), ("y", F.Float32), ("z", F.Float32), ("intensity", F.Float32), ("curb", F.Uint8))]
        self._log("scan", fm.PointCloud(timestamp=stamp, frame_id=LIDAR_FRAME, point_stride=POINT_DTYPE.itemsize,
                                        fields=fields, data=pts.tobytes()), t_ns)

        pose = np.asarray(scan.pose, dtype=np.float64)                 # (4, 4) sensor -> world
        qx, qy, qz, qw = Rotation.from_matrix(pose[:3, :3]).as_quat()
        tr = fm.Vector3(x=float(pose[0, 3]), y=float(pose[1, 3]), z=float(pose[2, 3]))
        rot = fm.Quaternion(x=float(qx), y=float(qy), z=float(qz), w=float(qw))
        self._log("tf", fm.FrameTransform(timestamp=stamp, parent_frame_id=WORLD_FRAME, child_frame_id=LIDAR_FRAME,
                                          translation=tr, rotation=rot), t_ns)
        self._log("pose", fm.PoseInFrame(timestamp=stamp, frame_id=WORLD_FRAME,
                                         pose=fm.Pose(position=tr, orientation=rot)), t_ns)

        entities, deletions = [], []
        for key, (r, g, b) in CURVES.items():
            coef = getattr(result, key)
            side = key.split("_")[0]
            x = _curve_x(getattr(result, f"{side}_support"), self.max_x) if np.isfinite(coef).all() else np.zeros(0)
            if not len(x):
                deletions.append(fm.SceneEntityDeletion(timestamp=stamp, type=fm.SceneEntityDeletionType.MatchingId, id=key))
                continue
            y = np.polyval(coef, x)
            line = fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineStrip, thickness=0.15 if "tracked" in key else 0.08,
                                    points=[fm.Point3(x=float(a), y=float(c), z=0.0) for a, c in zip(x, y)],
                                    color=fm.Color(r=r, g=g, b=b, a=1.0))
            entities.append(fm.SceneEntity(timestamp=stamp, frame_id=LIDAR_FRAME, id=key, lines=[line],
                                           metadata=[fm.KeyValuePair(key="coef", value=json.dumps(np.asarray(coef).tolist()))]))
        self._log("curbs", fm.SceneUpdate(deletions=deletions, entities=entities), t_ns)

    def event(self, msg: dict) -> None:
        """Log one event message (see curbnet.stream.message.event_message) as a foxglove Log."""
        from foxglove import messages as fm
        t_ns = max(_ns(msg.get("timestamp", 0.0)), self._last_time)   # map changes come after the last frame
        level = fm.LogLevel.Warning if msg["type"] in ("curb_near", "curb_lost", "map_change") else fm.LogLevel.Info
        text = msg["type"] + (f" ({msg['side']})" if msg.get("side") else "") + (f" {json.dumps(msg['detail'])}" if msg.get("detail") else "")
        self._log("events", fm.Log(timestamp=_stamp(t_ns), level=level, message=text, name="curbnet"), t_ns)

    def close(self, summary: dict | None = None) -> None:
        """Finish the file, move it onto its target, put the message counts in `summary["mcap"]`."""
        self.writer.close()
        os.replace(self._tmp, self.path)
        if summary is not None:
            summary["mcap"] = {"path": str(self.path), "messages": {TOPICS[k]: n for k, n in self.counts.items()}}

    def abort(self) -> None:
        """A failed run: close and remove the partial file."""
        try:
            self.writer.close()
        finally:
            self._tmp.unlink(missing_ok=True)

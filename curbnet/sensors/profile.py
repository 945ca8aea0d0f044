"""SensorProfile: what curbnet needs to know about a spinning lidar, and how it organizes its scans.

A profile names the beams (rows, highest first, with their nominal elevations), the columns of
the range image (azimuth bins over 360 deg), the mounting height above the road, and the unit of
its raw intensity. Shipped profiles live beside this file as YAML (`pandar64.yaml`,
`hdl64.yaml`); a user's own is a small YAML file of the same keys (see `load_profile`).

Column geometry, the same for every sensor: column 0 looks backwards (azimuth 180 deg) and the
azimuth decreases with the column index, the order in which a clockwise head sweeps, so forward
(0 deg) sits at column W/2.

Intensity: every reader hands the detector *canonical reflectivity*, a float in 0..1, by
`canonical = raw / intensity_max` (PandaSet's 0..255 / 255; KITTI remission is already 0..1).
Sensors do not agree on what their numbers mean even then (road is ~0.03 on the Pandar64 and
~0.2 on KITTI's HDL-64E), but the range at least is the same.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np
import yaml

from ..errors import CurbnetInputError

PROFILE_DIR = Path(__file__).resolve().parent
SHIPPED = ("pandar64", "hdl64")
ALIASES = {"pandar64": "pandar64", "hesai-pandar64": "pandar64", "hdl64": "hdl64", "hdl-64e": "hdl64",
           "hdl64e": "hdl64", "velodyne-hdl64e": "hdl64", "kitti": "hdl64"}


def column_azimuth_deg(width: int) -> np.ndarray:
    """(W,) degrees, the azimuth at the centre of each column, counter-clockwise from forward."""
    return 180.0 - (np.arange(width) + 0.5) * 360.0 / width


def azimuth_to_column(azimuth_deg: np.ndarray, width: int) -> np.ndarray:
    """Column index (int64, same shape) of azimuths in degrees, CCW from forward."""
    u = np.mod(180.0 - np.asarray(azimuth_deg, dtype=np.float64), 360.0)  # [0, 360) clockwise from behind
    return np.minimum((u * (width / 360.0)).astype(np.int64), width - 1)


@dataclass(frozen=True)
class SimEffects:
    """How the simulator fires this sensor's rays and what it returns (curbnet.sim)."""

    firings: int = 0                # ray azimuths per beam per revolution; 0: one ray per column centre
    azimuth_slip_deg: float = 0.0   # deg, peak-to-peak sawtooth error of the firing azimuths...
    slip_period: float = 0.0        # ...repeating every this many firings (KITTI: packet timing)
    max_range_m: float = 200.0      # m, farthest return
    mount_offset_m: float = 0.0     # m, added to the scenario's mounting height (drawn 1.8-2.0 m)
    # mean raw intensity (the sensor's unit) of Road, Road Marking, Sidewalk, Ground
    ground_intensity: tuple[float, ...] = (7.0, 40.0, 11.0, 7.0)
    object_gain: float = 1.0        # objects' scenario reflectivity (PandaSet-like 0..255) is scaled to
                                    # the sensor's unit and then multiplied by this

    def check(self, where: str) -> None:
        if self.firings < 0 or (self.firings and self.firings < 64):
            raise CurbnetInputError(where, f"sim.firings must be 0 or at least 64, got {self.firings}")
        if self.azimuth_slip_deg < 0 or (self.azimuth_slip_deg > 0 and self.slip_period <= 1):
            raise CurbnetInputError(where, "sim.azimuth_slip_deg must be >= 0, with slip_period > 1 firings")
        if not self.max_range_m > 0 or self.object_gain < 0:
            raise CurbnetInputError(where, "sim.max_range_m must be > 0 m and sim.object_gain >= 0")
        if len(self.ground_intensity) != 4 or not all(v >= 0 for v in self.ground_intensity):
            raise CurbnetInputError(where, "sim.ground_intensity needs 4 values >= 0 (road, marking, sidewalk, ground)")


@dataclass(frozen=True)
class SensorProfile:
    """A spinning lidar as curbnet organizes it: `beams` rows by `columns` columns."""

    name: str
    beams: int                      # rows of the range image, one per laser
    elevation_deg: tuple[float, ...]  # (beams,) deg, nominal elevation of each row, highest first
    columns: int                    # azimuth bins over 360 deg
    mount_height_m: float           # m, optical centre above the road (typical mounting)
    intensity_max: float            # raw intensity of reflectivity 1.0: canonical = raw / intensity_max
    frame_period_s: float = 0.1     # s, one revolution
    description: str = ""
    sim: SimEffects = field(default_factory=SimEffects)

    def check(self, where: str = "") -> None:
        where = where or f"sensor profile {self.name!r}"
        if self.beams < 2 or len(self.elevation_deg) != self.beams:
            raise CurbnetInputError(where, f"needs beams >= 2 and one elevation per beam, got {self.beams} beams "
                                           f"and {len(self.elevation_deg)} elevations")
        el = np.asarray(self.elevation_deg, float)
        if not np.isfinite(el).all() or np.any(np.diff(el) >= 0) or np.abs(el).max() >= 90:
            raise CurbnetInputError(where, "elevation_deg must be finite, within +-90 deg and strictly "
                                           "decreasing (highest beam first)")
        if self.columns < 16:
            raise CurbnetInputError(where, f"columns must be at least 16, got {self.columns}")
        if not (0 < self.mount_height_m < 10) or not self.intensity_max > 0 or not self.frame_period_s > 0:
            raise CurbnetInputError(where, "mount_height_m must be in (0, 10) m, intensity_max > 0, frame_period_s > 0 s")
        self.sim.check(where)

    @property
    def shape(self) -> tuple[int, int]:
        return (self.beams, self.columns)

    @property
    def elevation(self) -> np.ndarray:
        """(H,) float64 degrees, the elevation table, highest beam first."""
        return np.asarray(self.elevation_deg, dtype=np.float64)

    def column_azimuth_deg(self) -> np.ndarray:
        return column_azimuth_deg(self.columns)

    def azimuth_to_column(self, azimuth_deg: np.ndarray) -> np.ndarray:
        return azimuth_to_column(azimuth_deg, self.columns)

    def nearest_row(self, elevation_deg: np.ndarray) -> np.ndarray:
        """Row (int64, same shape) of the table entry nearest each elevation (degrees)."""
        table = self.elevation
        mids = (table[:-1] + table[1:]) / 2                       # (H-1,) boundaries, descending
        return np.searchsorted(-mids, -np.asarray(elevation_deg, dtype=np.float64))

    def to_canonical(self, raw: np.ndarray) -> np.ndarray:
        """float32 canonical reflectivity (0..1) of raw intensities in this sensor's unit.

        A division, not a multiplication by 1/max: integer 0..255 values come back exactly
        when multiplied by 255 again (what the shipped CNN sees, curbnet.model.inputs)."""
        return (np.asarray(raw, dtype=np.float32) / np.float32(self.intensity_max)).astype(np.float32, copy=False)

    def from_canonical(self, canonical: np.ndarray) -> np.ndarray:
        """float32 raw intensities in this sensor's unit."""
        return (np.asarray(canonical, dtype=np.float32) * np.float32(self.intensity_max)).astype(np.float32, copy=False)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["elevation_deg"] = [float(v) for v in self.elevation_deg]
        d["sim"]["ground_intensity"] = [float(v) for v in self.sim.ground_intensity]
        return d

    def save(self, path: str | Path) -> None:
        """Write the profile as YAML, atomically (reads back with `load_profile`)."""
        from ..io.atomic import atomic_path
        with atomic_path(path) as tmp:
            tmp.write_text(yaml.safe_dump(self.to_dict(), sort_keys=False))


def profile_from_dict(data: dict, where: str = "sensor profile") -> SensorProfile:
    """Build and check a profile from a plain dict (YAML); unknown keys are an error."""
    if not isinstance(data, dict):
        raise CurbnetInputError(where, "a sensor profile must be a mapping")
    data = dict(data)
    known = {f.name for f in dataclasses.fields(SensorProfile)}
    unknown = set(data) - known
    missing = {"name", "beams", "elevation_deg", "columns", "mount_height_m", "intensity_max"} - set(data)
    if unknown or missing:
        raise CurbnetInputError(where, f"unknown keys {sorted(unknown)}, missing keys {sorted(missing)}; "
                                       f"known: {sorted(known)}")
    sim = data.pop("sim", None) or {}
    sim_known = {f.name for f in dataclasses.fields(SimEffects)}
    if not isinstance(sim, dict) or set(sim) - sim_known:
        raise CurbnetInputError(where, f"sim: unknown keys; known: {sorted(sim_known)}")
    try:
        sim = SimEffects(**{k: tuple(float(x) for x in v) if isinstance(v, list) else v for k, v in sim.items()})
        prof = SensorProfile(name=str(data.pop("name")), beams=int(data.pop("beams")),
                             elevation_deg=tuple(float(v) for v in data.pop("elevation_deg")),
                             columns=int(data.pop("columns")), mount_height_m=float(data.pop("mount_height_m")),
                             intensity_max=float(data.pop("intensity_max")), sim=sim,
                             **{k: (float(v) if k == "frame_period_s" else str(v)) for k, v in data.items()})
    except (TypeError, ValueError) as exc:
        raise CurbnetInputError(where, f"bad value ({exc})") from None
    prof.check(where)
    return prof


@lru_cache(maxsize=None)
def _shipped(name: str) -> SensorProfile:
    path = PROFILE_DIR / f"{name}.yaml"
    return profile_from_dict(yaml.safe_load(path.read_text()), str(path))


def load_profile(spec: "str | Path | SensorProfile | None", default: str = "pandar64") -> SensorProfile:
    """A profile by shipped name (pandar64, hdl64; aliases such as hdl-64e, kitti), by YAML path,
    or passed through; None gives `default`."""
    if isinstance(spec, SensorProfile):
        return spec
    if spec is None or spec == "":
        spec = default
    key = str(spec).lower()
    if key in ALIASES:
        return _shipped(ALIASES[key])
    path = Path(spec)
    if not path.is_file():
        raise CurbnetInputError(spec, f"no such sensor profile: give one of {', '.join(SHIPPED)} or a YAML file")
    try:
        data = yaml.safe_load(path.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise CurbnetInputError(path, f"invalid YAML ({str(exc).splitlines()[0]})") from None
    return profile_from_dict(data, str(path))

"""The shapes data takes between mission stages: flight lines and flown routes.

A FlightLine is a run of photo waypoints flown in one go (a grid line, a bench centreline, a
face pass); the tour may fly it either way. A Route is what a sortie actually flies: take-off,
photo and via points, landing, with the speed of each segment.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

FloatArray = np.ndarray


@dataclass
class FlightLine:
    """Photo waypoints (x, y, z in the DEM CRS) with camera heading / gimbal pitch (deg)."""

    xyz: FloatArray
    kind: str  # "grid", "bench" or "face"
    speed: float  # m/s while photographing
    heading: FloatArray | None = None  # fixed camera heading, or None: follow the line
    pitch: FloatArray | None = None  # gimbal pitch (-90 = nadir)
    target_agl: float = 0.0  # height above ground (or range to the face) asked for

    def __post_init__(self) -> None:
        self.xyz = np.asarray(self.xyz, dtype=float).reshape(-1, 3)
        n = len(self.xyz)
        self.pitch = np.full(n, -90.0) if self.pitch is None else np.asarray(self.pitch, float)

    def __len__(self) -> int:
        return len(self.xyz)

    def reversed(self) -> FlightLine:
        h = None if self.heading is None else self.heading[::-1].copy()
        return FlightLine(self.xyz[::-1].copy(), self.kind, self.speed, h,
                          self.pitch[::-1].copy(), self.target_agl)

    def headings(self) -> FloatArray:
        """Heading at each waypoint: the fixed one, or the direction of travel."""
        if self.heading is not None:
            return np.asarray(self.heading, float)
        d = np.diff(self.xyz[:, :2], axis=0)
        if len(d) == 0:
            return np.zeros(1)
        az = np.degrees(np.arctan2(d[:, 0], d[:, 1])) % 360
        return np.append(az, az[-1])

    def to_dict(self) -> dict:
        return {"xyz": self.xyz.round(4).tolist(), "kind": self.kind, "speed": self.speed,
                "heading": None if self.heading is None else np.round(self.heading, 3).tolist(),
                "pitch": np.round(self.pitch, 3).tolist(), "target_agl": self.target_agl}

    @classmethod
    def from_dict(cls, d: dict) -> FlightLine:
        h = d.get("heading")
        return cls(np.asarray(d["xyz"], float), d["kind"], float(d["speed"]),
                   None if h is None else np.asarray(h, float), np.asarray(d["pitch"], float),
                   float(d.get("target_agl", 0.0)))


ROLES = ("takeoff", "photo", "via", "land")


@dataclass
class Route:
    """One sortie's points in flight order; speed[i] is for the segment i -> i + 1."""

    xyz: FloatArray
    role: list[str]
    heading: FloatArray
    pitch: FloatArray
    speed: FloatArray
    sortie: int = 1
    stats: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.xyz)

    @property
    def photo(self) -> np.ndarray:
        return np.array([r == "photo" for r in self.role], dtype=bool)

    def to_dict(self) -> dict:
        return {"xyz": self.xyz.round(4).tolist(), "role": list(self.role),
                "heading": np.round(self.heading, 3).tolist(),
                "pitch": np.round(self.pitch, 3).tolist(),
                "speed": np.round(self.speed, 4).tolist(), "sortie": self.sortie,
                "stats": self.stats}

    @classmethod
    def from_dict(cls, d: dict) -> Route:
        return cls(np.asarray(d["xyz"], float), list(d["role"]), np.asarray(d["heading"], float),
                   np.asarray(d["pitch"], float), np.asarray(d["speed"], float),
                   int(d["sortie"]), dict(d.get("stats", {})))

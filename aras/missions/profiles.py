"""Drone and camera profiles from the makers' published specifications.

Wind: the maker's "max wind speed resistance" (its spec sheet; a range gives its lower end).
Battery energy: the maker's Wh figure (capacity x nominal voltage where only those are
given). Power: the dissertation's Mavic Pro regression is the default; other airframes scale
it by their rated mean power (battery energy / rated flight time, relative to the Mavic Pro's)
until a model is fitted from their own telemetry (`energy.fit_power_model`).
"""

from __future__ import annotations

from dataclasses import dataclass

from aras.errors import ArasError
from aras.missions.camera import Camera

MAVIC_PRO_CAMERA = Camera("Mavic Pro 1/2.3in 12 MP", 6.17, 4.55, 4.73, 4000, 3000, 2.0)
P4P_CAMERA = Camera("Phantom 4 Pro 1in 20 MP", 13.2, 8.8, 8.8, 5472, 3648, 2.0)
M3E_CAMERA = Camera("Mavic 3E 4/3 20 MP", 17.3, 13.0, 12.29, 5280, 3956, 0.7)
P1_35MM = Camera("Zenmuse P1 35 mm 45 MP", 35.9, 24.0, 35.0, 8192, 5460, 0.7)


@dataclass(frozen=True)
class Drone:
    """An airframe with its camera, battery and speed limits."""

    key: str
    name: str
    camera: Camera
    battery_wh: float
    rated_flight_min: float
    mass_kg: float
    max_speed_mps: float
    max_climb_mps: float
    max_descent_mps: float
    max_wind_mps: float  # the maker's "max wind speed resistance"
    max_accel_mps2: float = 2.0
    yaw_rate_dps: float = 90.0
    wpml_enum: tuple[int, int] | None = None  # DJI WPML droneEnumValue, droneSubEnumValue
    wpml_payload: int | None = None  # payloadEnumValue

    @property
    def battery_j(self) -> float:
        return self.battery_wh * 3600.0

    @property
    def power_scale(self) -> float:
        """Rated mean power relative to the Mavic Pro's, to scale its regression."""
        mp = DRONES["mavic-pro"]
        return (self.battery_j / self.rated_flight_min) / (mp.battery_j / mp.rated_flight_min)


DRONES: dict[str, Drone] = {
    d.key: d
    for d in (
        Drone("mavic-pro", "DJI Mavic Pro", MAVIC_PRO_CAMERA, 3.830 * 11.4, 27, 0.734,
              18.0, 5.0, 3.0, 8.0),  # wind: 29 to 38 km/h, the lower bound
        Drone("phantom-4-pro", "DJI Phantom 4 Pro", P4P_CAMERA, 5.870 * 15.2, 30, 1.388,
              20.0, 6.0, 4.0, 10.0),
        Drone("mavic-3-enterprise", "DJI Mavic 3 Enterprise", M3E_CAMERA, 5.000 * 15.4, 45,
              0.915, 21.0, 6.0, 6.0, 12.0, wpml_enum=(77, 0), wpml_payload=66),
        # M300 / M350: 55 min is DJI's figure *without payload* ("The maximum flight time is
        # measured without payloads in a windless environment", developer.dji.com Payload SDK,
        # "Hardware Platform" table: M300 RTK 55 min, M350 RTK 55 min). No DJI figure with the
        # P1 was found to replace it, so the rated power (and energy per sortie) is low: see the
        # README limits.
        Drone("matrice-300", "DJI Matrice 300 RTK + Zenmuse P1", P1_35MM, 2 * 274.0,
              55, 6.3, 23.0, 6.0, 5.0, 15.0, wpml_enum=(60, 0), wpml_payload=50),
        Drone("matrice-350", "DJI Matrice 350 RTK + Zenmuse P1", P1_35MM, 2 * 5.880 * 44.76,
              55, 6.47, 23.0, 6.0, 5.0, 12.0, wpml_enum=(89, 0), wpml_payload=50),
    )
}


def get_drone(key: str) -> Drone:
    """Look a profile up by key, with the list of keys in the error."""
    try:
        return DRONES[key]
    except KeyError:
        raise ArasError(f"unknown drone {key!r}; choose one of {', '.join(DRONES)}") from None

"""Mission files pilots load: QGC .plan, QGC WPL 110, DJI WPML .kmz, Litchi CSV, GeoJSON, KML.

Altitudes. The terrain following is already in our waypoint heights (from the survey DEM, far
finer than the 30 m SRTM an autopilot's terrain frame would use), so:
- QGC .plan and .waypoints use frame 3 (MAV_FRAME_GLOBAL_RELATIVE_ALT): metres above the
  planned home, which PX4 and ArduPilot both fly; frame 10 (terrain) would re-apply a coarse
  terrain model on top. plannedHomePosition / the WPL home line carry the home's EGM96 (AMSL)
  height. The vehicle must take off from the planned home.
- DJI WPML: WGS84 lon/lat; template.kml heightMode EGM96 (with wpml:ellipsoidHeight), and
  waylines.wpml executeHeightMode WGS84 with ellipsoidal heights, so the flight does not depend
  on where the aircraft was switched on.
- Litchi CSV: altitudemode 0 (above take-off), as Litchi Mission Hub writes.
- GeoJSON: lon, lat, height above the WGS84 ellipsoid (RFC 7946), EGM96 as a property.
- KML: lon, lat, EGM96 height (altitudeMode absolute: above mean sea level).

Litchi photos. The battery plan flies through the photos at line speed, so the CSV does not stop
at them: every waypoint of a photo line is kept (they carry the terrain following), each one
but the last sets photo_distinterval to the line's photo spacing, and those inside the line get
a curve size (0.4 of the shorter leg beside it: DJI wants neighbouring corner radii to sum to
less than the leg) so Litchi's "Curved Turns" path flies through them. No take-photo actions:
DJI's waypoint engine does not pass through a waypoint with a corner radius nor run waypoint
actions on a curved path (DJI Mobile SDK DJIWaypoint.cornerRadiusInMeters; dji-sdk/Mobile-SDK-
iOS#346). Line ends, transits and via points get curve size 0, flown exactly (they hold the
clearance). Assumed, not documented: Litchi shoots at a waypoint that starts an interval (after
none, or after another value) and then every interval of path, across waypoints that keep the
same value, until one without; a photo on no line gets an interval longer than its leg (one
shot, at it). The path mode, heading mode ("Custom", or the heading column is
ignored) and finish action are mission settings a Litchi CSV cannot hold: see README.md.
A sortie over 99 Litchi waypoints is written in parts, each a flight from home and back
(`sorties.route_pieces`).

Camera heading and pitch in the .plan / .waypoints. Neither autopilot flies NAV_WAYPOINT's yaw
(param4, still written as the plan's heading): ArduPilot Copter drops it when it stores the
mission, and PX4 points the nose as MIS_YAWMODE says (by default at the next waypoint). What
both fly in a mission is MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW: a face photo's gimbal gets its
pitch and, with GIMBAL_MANAGER_FLAGS_YAW_LOCK, its heading as a yaw from North (earth frame),
so the camera looks at the face whatever the nose does; a nadir photo's yaw is 0 from the nose.
It is given right after the photo before (or the take-off), so it has settled when the capture
runs on reaching the photo's waypoint. This needs a gimbal with pan (yaw) travel under MAVLink
gimbal control (PX4 MNT_MODE_IN 4, ArduPilot MNTx_TYPE with yaw). For ArduPilot (the
.waypoints, and the .plan with --firmware ardupilot) an absolute MAV_CMD_CONDITION_YAW on the
leg into each face photo also turns the nose to that heading (ArduPilot holds it until the
next waypoint starts), so a gimbal with little pan travel reaches the face too; PX4 refuses a
mission that holds CONDITION_YAW, so its .plan has none.

A drone with no DJI WPML enum (Mavic Pro, Phantom 4 Pro) cannot fly a .kmz: none is written, and
`write_all` says so under "skipped".

Every file is written to a temporary name and renamed, so a failure leaves nothing half-written.
"""

from __future__ import annotations

import csv
import json
import math
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np

from aras.atomic import atomic_path
from aras.missions.dem import Dem, Geodesy
from aras.missions.model import Route
from aras.missions.profiles import Drone
from aras.missions.sorties import line_legs, route_pieces

FloatArray = np.ndarray
WPML_NS = "http://www.dji.com/wpmz/1.0.2"
KML_NS = "http://www.opengis.net/kml/2.2"
LITCHI_MAX_WAYPOINTS = 99
LITCHI_ALTITUDE_M = (-200.0, 500.0)  # Mission Hub's altitude range, above the take-off point
LITCHI_CURVE_FRACTION = 0.4  # of the shorter leg beside a waypoint: two radii stay under a leg
LITCHI_MIN_CURVE_M = 0.2  # DJI's smallest corner radius; a shorter leg is flown to a stop
LITCHI_COLUMNS = (
    ["latitude", "longitude", "altitude(m)", "heading(deg)", "curvesize(m)", "rotationdir",
     "gimbalmode", "gimbalpitchangle"]
    + [f"action{k}{i}" for i in range(1, 16) for k in ("type", "param")]
    + ["altitudemode", "speed(m/s)", "poi_latitude", "poi_longitude", "poi_altitude(m)",
       "poi_altitudemode", "photo_timeinterval", "photo_distinterval"]
)

MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_CONDITION_YAW = 115
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW = 1000
GIMBAL_MANAGER_FLAGS_YAW_LOCK = 16  # the gimbal's yaw is a heading from North (earth frame)
NADIR_PITCH_DEG = -89.9  # a photo pitched at or under this looks straight down
GIMBAL_PITCH_STEP_DEG = 0.1  # a new gimbal command where the next photo's pitch moves more,
GIMBAL_YAW_STEP_DEG = 1.0  # or its yaw (along a curved face the heading turns every photo)
MAV_CMD_IMAGE_START_CAPTURE = 2000
FRAME_GLOBAL = 0
FRAME_MISSION = 2
FRAME_GLOBAL_RELATIVE_ALT = 3


@dataclass(frozen=True)
class GeoRoute:
    """A route's points in WGS84 with the heights each format needs."""

    route: Route
    lon: FloatArray
    lat: FloatArray
    h_ellipsoid: FloatArray
    h_egm96: FloatArray
    rel_home: FloatArray  # above the take-off point
    agl: FloatArray
    home: tuple[float, float, float, float]  # lon, lat, EGM96 height, ellipsoidal height


# DJI Pilot 2's "curved route, aircraft continues": along a line of photos the curve is the line
TURN_MODE = "toPointAndPassWithContinuityCurvature"


def georeference(route: Route, dem: Dem, geo: Geodesy) -> GeoRoute:
    """WGS84 coordinates and heights of a route (home = its first point, on the ground)."""
    x, y, z = route.xyz.T
    lon, lat, h_ell, h_egm = geo.to_wgs84(x, y, z)
    rel = z - z[0]
    agl = z - dem.sample(x, y)
    return GeoRoute(route, lon, lat, h_ell, h_egm, rel, agl,
                    (float(lon[0]), float(lat[0]), float(h_egm[0]), float(h_ell[0])))


def _heading180(h: float) -> float:
    return float((h + 180.0) % 360.0 - 180.0)


GimbalSetting = tuple[float, float, int]  # pitch, yaw (deg), GIMBAL_MANAGER_FLAGS


def gimbal_setting(r: Route, i: int) -> GimbalSetting:
    """(pitch, yaw, flags) of MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW for photo i. A nadir photo's
    yaw follows the nose (0, body frame: the footprint's long side stays across the line);
    an oblique (face) photo's yaw is its heading from North, locked (YAW_LOCK), so the
    camera looks at the face whatever the nose does (see the module docstring)."""
    pitch = round(float(r.pitch[i]), 2)
    if pitch <= NADIR_PITCH_DEG:
        return pitch, 0.0, 0
    return pitch, round(_heading180(r.heading[i]), 1), GIMBAL_MANAGER_FLAGS_YAW_LOCK


def _gimbal_changed(a: GimbalSetting | None, b: GimbalSetting) -> bool:
    return (a is None or a[2] != b[2] or abs(a[0] - b[0]) > GIMBAL_PITCH_STEP_DEG
            or abs(_heading180(a[1] - b[1])) > GIMBAL_YAW_STEP_DEG)


def _aim_items(r: Route, nxt: int | None, given: GimbalSetting | None
               ) -> tuple[list[dict], GimbalSetting | None]:
    """The gimbal command for the next photo `nxt`, given as soon as the previous photo is
    taken (or the take-off climb is), so it has settled when the capture runs on reaching
    `nxt`; none where the setting in force already fits."""
    if nxt is None:
        return [], given
    want = gimbal_setting(r, nxt)
    if not _gimbal_changed(given, want):
        return [], given
    pitch, yaw, flags = want
    return [{"command": MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, "frame": FRAME_MISSION,
             "params": [pitch, yaw, float("nan"), float("nan"), flags, 0, 0]}], want


def _nose_items(r: Route, i: int, firmware: str) -> list[dict]:
    """ArduPilot only: an absolute CONDITION_YAW on the leg into an oblique photo, so the nose
    faces the face too (a gimbal with little pan travel still reaches it). PX4 refuses a
    mission holding CONDITION_YAW, so its .plan gets none."""
    if firmware != "ardupilot" or r.role[i] != "photo" or r.pitch[i] <= NADIR_PITCH_DEG:
        return []
    return [{"command": MAV_CMD_CONDITION_YAW, "frame": FRAME_MISSION,
             "params": [round(float(r.heading[i]) % 360, 2), 0, 0, 0, 0, 0, 0]}]


def _nav_item(g: GeoRoute, i: int, first: int) -> dict:
    """The take-off (to the first airborne point) or the waypoint at point i."""
    if i == first:
        return {"command": MAV_CMD_NAV_TAKEOFF, "frame": FRAME_GLOBAL_RELATIVE_ALT,
                "params": [0, 0, 0, None, g.lat[i], g.lon[i], g.rel_home[i]]}
    return {"command": MAV_CMD_NAV_WAYPOINT, "frame": FRAME_GLOBAL_RELATIVE_ALT,
            "params": [0, 0, 0, round(_heading180(g.route.heading[i]), 2),
                       g.lat[i], g.lon[i], round(float(g.rel_home[i]), 3)]}


def mavlink_items(g: GeoRoute, firmware: str = "px4") -> list[dict]:
    """Mission items (command, frame, params 1-7) shared by the .plan and WPL writers, for
    the firmware that flies them ("px4" or "ardupilot"). Items after a waypoint run on
    reaching it: its capture, the speed of the leg out, then the gimbal for the next photo."""
    r = g.route
    air = [i for i, role in enumerate(r.role) if role not in ("takeoff", "land")]
    photos = [i for i in air if r.role[i] == "photo"]
    upcoming = iter(photos + [None])  # the next photo after each airborne point
    nxt = next(upcoming)
    items: list[dict] = []
    given, last_speed = None, None
    for i in air:
        items += _nose_items(r, i, firmware) + [_nav_item(g, i, air[0])]
        if r.role[i] == "photo":
            items.append({"command": MAV_CMD_IMAGE_START_CAPTURE, "frame": FRAME_MISSION,
                          "params": [0, 0, 1, 0, 0, 0, 0]})
        # a speed change runs when it is reached: after waypoint i, for the leg i -> i + 1
        speed = float(r.speed[i]) if i < len(r.speed) else float(r.speed[-1])
        if last_speed is None or abs(speed - last_speed) > 1e-3:
            items.append({"command": MAV_CMD_DO_CHANGE_SPEED, "frame": FRAME_MISSION,
                          "params": [1, round(speed, 2), -1, 0, 0, 0, 0]})
            last_speed = speed
        if nxt == i:
            nxt = next(upcoming)
        aim, given = _aim_items(r, nxt, given)
        items += aim
    items.append({"command": MAV_CMD_NAV_LAND, "frame": FRAME_GLOBAL_RELATIVE_ALT,
                  "params": [0, 0, 0, None, g.home[1], g.home[0], 0]})
    return items


def _json_num(v: float | None) -> float | None:
    if v is None or (isinstance(v, float) and np.isnan(v)):
        return None
    return float(v)


def write_qgc_plan(g: GeoRoute, path: Path, drone: Drone, firmware: str = "px4") -> Path:
    """A QGroundControl .plan: explicit SimpleItems in frame 3, as QGC writes them."""
    items = []
    for k, it in enumerate(mavlink_items(g, firmware), start=1):
        d: dict = {"autoContinue": True, "command": it["command"], "doJumpId": k,
                   "frame": it["frame"], "params": [_json_num(p) for p in it["params"]],
                   "type": "SimpleItem"}
        if it["frame"] == FRAME_GLOBAL_RELATIVE_ALT:
            d = {"AMSLAltAboveTerrain": None, "Altitude": float(it["params"][6]),
                 "AltitudeMode": 1, **d}
        items.append(d)
    photo = g.route.speed[np.flatnonzero(g.route.photo).clip(max=len(g.route.speed) - 1)]
    plan = {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "QGroundControl",
        "mission": {
            "cruiseSpeed": float(np.max(g.route.speed)),
            "firmwareType": 12 if firmware == "px4" else 3,
            "globalPlanAltitudeMode": 1,
            "hoverSpeed": float(np.min(photo)) if len(photo) else 5.0,
            "items": items,
            "plannedHomePosition": [g.home[1], g.home[0], round(g.home[2], 3)],
            "vehicleType": 2,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(plan, indent=4))
    return path


def write_wpl(g: GeoRoute, path: Path) -> Path:
    """QGC WPL 110 text (Mission Planner / ArduPilot): home line 0 in AMSL, then the items
    ArduPilot flies."""
    lines = ["QGC WPL 110",
             f"0\t1\t{FRAME_GLOBAL}\t{MAV_CMD_NAV_WAYPOINT}\t0\t0\t0\t0\t"
             f"{g.home[1]:.9f}\t{g.home[0]:.9f}\t{g.home[2]:.3f}\t1"]
    for k, it in enumerate(mavlink_items(g, "ardupilot"), start=1):
        p = [0.0 if v is None or (isinstance(v, float) and np.isnan(v)) else float(v)
             for v in it["params"]]
        lines.append(f"{k}\t0\t{it['frame']}\t{it['command']}\t{p[0]:.6f}\t{p[1]:.6f}\t"
                     f"{p[2]:.6f}\t{p[3]:.6f}\t{p[4]:.9f}\t{p[5]:.9f}\t{p[6]:.3f}\t1")
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    return path


def _mission_config(drone: Drone, g: GeoRoute) -> str:
    info = ""
    if drone.wpml_enum is not None:
        info = (f"<wpml:droneInfo><wpml:droneEnumValue>{drone.wpml_enum[0]}</wpml:droneEnumValue>"
                f"<wpml:droneSubEnumValue>{drone.wpml_enum[1]}</wpml:droneSubEnumValue>"
                "</wpml:droneInfo>")
        if drone.wpml_payload is not None:
            info += (f"<wpml:payloadInfo><wpml:payloadEnumValue>{drone.wpml_payload}"
                     "</wpml:payloadEnumValue><wpml:payloadPositionIndex>0"
                     "</wpml:payloadPositionIndex></wpml:payloadInfo>")
    first_air = next(i for i, r in enumerate(g.route.role) if r not in ("takeoff", "land"))
    return ("<wpml:missionConfig><wpml:flyToWaylineMode>pointToPoint</wpml:flyToWaylineMode>"
            "<wpml:finishAction>autoLand</wpml:finishAction>"
            "<wpml:exitOnRCLost>executeLostAction</wpml:exitOnRCLost>"
            "<wpml:executeRCLostAction>hover</wpml:executeRCLostAction>"
            f"<wpml:takeOffSecurityHeight>{max(g.rel_home[first_air], 2.0):.1f}"
            "</wpml:takeOffSecurityHeight>"
            f"<wpml:globalTransitionalSpeed>{float(np.max(g.route.speed)):.1f}"
            "</wpml:globalTransitionalSpeed>" + info + "</wpml:missionConfig>")


def _placemark(g: GeoRoute, i: int, index: int, template: bool, group: int) -> str:
    r = g.route
    speed = float(r.speed[min(i, len(r.speed) - 1)])
    heading = _heading180(r.heading[i])
    coords = f"<Point><coordinates>{g.lon[i]:.9f},{g.lat[i]:.9f}</coordinates></Point>"
    if template:
        height = (f"<wpml:ellipsoidHeight>{g.h_ellipsoid[i]:.3f}</wpml:ellipsoidHeight>"
                  f"<wpml:height>{g.h_egm96[i]:.3f}</wpml:height>"
                  "<wpml:useGlobalHeight>0</wpml:useGlobalHeight>"
                  "<wpml:useGlobalSpeed>0</wpml:useGlobalSpeed>"
                  "<wpml:useGlobalHeadingParam>0</wpml:useGlobalHeadingParam>"
                  "<wpml:useGlobalTurnParam>0</wpml:useGlobalTurnParam>")
    else:
        height = f"<wpml:executeHeight>{g.h_ellipsoid[i]:.3f}</wpml:executeHeight>"
    actions = ""
    if r.role[i] == "photo":
        actions = (f"<wpml:actionGroup><wpml:actionGroupId>{group}</wpml:actionGroupId>"
                   f"<wpml:actionGroupStartIndex>{index}</wpml:actionGroupStartIndex>"
                   f"<wpml:actionGroupEndIndex>{index}</wpml:actionGroupEndIndex>"
                   "<wpml:actionGroupMode>sequence</wpml:actionGroupMode>"
                   "<wpml:actionTrigger><wpml:actionTriggerType>reachPoint"
                   "</wpml:actionTriggerType></wpml:actionTrigger>"
                   "<wpml:action><wpml:actionId>0</wpml:actionId>"
                   "<wpml:actionActuatorFunc>gimbalRotate</wpml:actionActuatorFunc>"
                   "<wpml:actionActuatorFuncParam>"
                   "<wpml:gimbalRotateMode>absoluteAngle</wpml:gimbalRotateMode>"
                   "<wpml:gimbalPitchRotateEnable>1</wpml:gimbalPitchRotateEnable>"
                   f"<wpml:gimbalPitchRotateAngle>{r.pitch[i]:.1f}</wpml:gimbalPitchRotateAngle>"
                   "<wpml:gimbalRollRotateEnable>0</wpml:gimbalRollRotateEnable>"
                   "<wpml:gimbalRollRotateAngle>0</wpml:gimbalRollRotateAngle>"
                   "<wpml:gimbalYawRotateEnable>0</wpml:gimbalYawRotateEnable>"
                   "<wpml:gimbalYawRotateAngle>0</wpml:gimbalYawRotateAngle>"
                   "<wpml:gimbalRotateTimeEnable>0</wpml:gimbalRotateTimeEnable>"
                   "<wpml:gimbalRotateTime>0</wpml:gimbalRotateTime>"
                   "<wpml:payloadPositionIndex>0</wpml:payloadPositionIndex>"
                   "</wpml:actionActuatorFuncParam></wpml:action>"
                   "<wpml:action><wpml:actionId>1</wpml:actionId>"
                   "<wpml:actionActuatorFunc>takePhoto</wpml:actionActuatorFunc>"
                   "<wpml:actionActuatorFuncParam>"
                   "<wpml:payloadPositionIndex>0</wpml:payloadPositionIndex>"
                   "</wpml:actionActuatorFuncParam></wpml:action></wpml:actionGroup>")
    return (f"<Placemark>{coords}<wpml:index>{index}</wpml:index>{height}"
            f"<wpml:waypointSpeed>{speed:.2f}</wpml:waypointSpeed>"
            "<wpml:waypointHeadingParam><wpml:waypointHeadingMode>smoothTransition"
            f"</wpml:waypointHeadingMode><wpml:waypointHeadingAngle>{heading:.1f}"
            "</wpml:waypointHeadingAngle><wpml:waypointHeadingPathMode>followBadArc"
            "</wpml:waypointHeadingPathMode></wpml:waypointHeadingParam>"
            # fly through the photos, as the battery plan assumes (aras.missions.energy: only
            # changes of velocity cost); "...Stop..." modes halt the drone at every photo
            f"<wpml:waypointTurnParam><wpml:waypointTurnMode>{TURN_MODE}</wpml:waypointTurnMode>"
            "<wpml:waypointTurnDampingDist>0</wpml:waypointTurnDampingDist>"
            "</wpml:waypointTurnParam><wpml:useStraightLine>0</wpml:useStraightLine>"
            f"{actions}</Placemark>")


def wpml_documents(g: GeoRoute, drone: Drone) -> tuple[str, str]:
    """The two XML documents of a DJI WPML mission: template.kml and waylines.wpml."""
    air = [i for i, r in enumerate(g.route.role) if r not in ("takeoff", "land")]
    now = int(time.time() * 1000)
    head = f'<?xml version="1.0" encoding="UTF-8"?>\n<kml xmlns="{KML_NS}" xmlns:wpml="{WPML_NS}">'
    cfg = _mission_config(drone, g)
    tpl_marks = "".join(_placemark(g, i, k, True, k) for k, i in enumerate(air))
    exe_marks = "".join(_placemark(g, i, k, False, k) for k, i in enumerate(air))
    speed = float(np.median(g.route.speed))
    template = (f"{head}<Document><wpml:author>ARAS</wpml:author>"
                f"<wpml:createTime>{now}</wpml:createTime><wpml:updateTime>{now}"
                f"</wpml:updateTime>{cfg}<Folder><wpml:templateType>waypoint"
                "</wpml:templateType><wpml:templateId>0</wpml:templateId>"
                "<wpml:waylineCoordinateSysParam><wpml:coordinateMode>WGS84"
                "</wpml:coordinateMode><wpml:heightMode>EGM96</wpml:heightMode>"
                "</wpml:waylineCoordinateSysParam>"
                f"<wpml:autoFlightSpeed>{speed:.2f}</wpml:autoFlightSpeed>"
                "<wpml:gimbalPitchMode>usePointSetting</wpml:gimbalPitchMode>"
                "<wpml:globalWaypointHeadingParam><wpml:waypointHeadingMode>followWayline"
                "</wpml:waypointHeadingMode></wpml:globalWaypointHeadingParam>"
                f"<wpml:globalWaypointTurnMode>{TURN_MODE}"
                "</wpml:globalWaypointTurnMode><wpml:globalUseStraightLine>0"
                f"</wpml:globalUseStraightLine>{tpl_marks}</Folder></Document></kml>\n")
    ev = g.route.stats
    waylines = (f"{head}<Document>{cfg}<Folder><wpml:templateId>0</wpml:templateId>"
                "<wpml:executeHeightMode>WGS84</wpml:executeHeightMode>"
                "<wpml:waylineId>0</wpml:waylineId>"
                f"<wpml:distance>{ev.get('distance_m', 0.0):.1f}</wpml:distance>"
                f"<wpml:duration>{ev.get('time_s', 0.0):.1f}</wpml:duration>"
                f"<wpml:autoFlightSpeed>{speed:.2f}</wpml:autoFlightSpeed>"
                f"{exe_marks}</Folder></Document></kml>\n")
    return template, waylines


def write_wpml_kmz(g: GeoRoute, path: Path, drone: Drone) -> Path:
    """DJI WPML mission (DJI Pilot 2 / FlightHub 2): wpmz/template.kml + wpmz/waylines.wpml."""
    template, waylines = wpml_documents(g, drone)
    with atomic_path(path) as tmp:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as z:
            z.writestr("wpmz/template.kml", template)
            z.writestr("wpmz/waylines.wpml", waylines)
    return path


def _runs(legs: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) point of each run of consecutive photo legs."""
    edges = np.diff(np.concatenate([[0], legs.astype(int), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def litchi_photo_intervals(r: Route) -> FloatArray:
    """photo_distinterval per point (m, -1: none): a line's mean horizontal photo spacing,
    rounded down to the cm so the last shot falls before its last waypoint, at each of its
    points but the last; a photo on no line an interval longer than its leg (one shot) and
    unlike the next point's (a new value starts a new run of shots)."""
    legs = line_legs(r)
    step = np.hypot(*np.diff(r.xyz[:, :2], axis=0).T)
    leg3d = np.linalg.norm(np.diff(r.xyz, axis=0), axis=1)
    out = np.full(len(r), -1.0)
    covered = np.zeros(len(r), bool)
    for a, b in _runs(legs):
        out[a:b] = max(math.floor(100 * float(step[a:b].mean())) / 100, 0.01)
        covered[a:b + 1] = True
    for i in np.flatnonzero(r.photo & ~covered):
        one = math.ceil(float(leg3d[min(i, len(leg3d) - 1)])) + 1.0
        out[i] = one + 1.0 if i + 1 < len(r) and out[i + 1] == one else one
    return out


def litchi_curve_sizes(r: Route) -> FloatArray:
    """Curve size per point (m): inside a photo line a fraction of the shorter leg beside it,
    so the drone flies through; 0 (flown exactly) at line ends, transits and via points."""
    legs = line_legs(r)
    leg3d = np.linalg.norm(np.diff(r.xyz, axis=0), axis=1)
    out = np.zeros(len(r))
    inner = np.flatnonzero(legs[:-1] & legs[1:]) + 1
    c = LITCHI_CURVE_FRACTION * np.minimum(leg3d[inner - 1], leg3d[inner])
    out[inner] = np.where(c >= LITCHI_MIN_CURVE_M, np.floor(c * 100) / 100, 0.0)
    return out


def litchi_rows(g: GeoRoute) -> list[list]:
    """Litchi Mission Hub rows, one per airborne point: photos by distance interval along
    the lines, curved turns through them, no waypoint actions (see the module docstring)."""
    r = g.route
    interval = litchi_photo_intervals(r)
    curve = litchi_curve_sizes(r)
    rows = []
    for i, role in enumerate(r.role):
        if role in ("takeoff", "land"):
            continue
        speed = float(r.speed[min(i, len(r.speed) - 1)])
        rows.append([f"{g.lat[i]:.9f}", f"{g.lon[i]:.9f}", f"{g.rel_home[i]:.2f}",
                     f"{r.heading[i] % 360:.1f}", f"{curve[i]:.2f}", 0, 2, f"{r.pitch[i]:.1f}",
                     *([-1, 0] * 15), 0, f"{speed:.2f}", 0, 0, 0, 0, -1,
                     f"{interval[i]:.2f}" if interval[i] > 0 else -1])
    return rows


def write_litchi(g: GeoRoute, path: Path, dem: Dem, geo: Geodesy) -> list[Path]:
    """Litchi CSV; a sortie over 99 waypoints (Litchi's limit) in parts, each a flight of its
    own from home and back (`sorties.route_pieces`)."""
    pieces = route_pieces(g.route, dem, LITCHI_MAX_WAYPOINTS)
    paths = []
    for k, piece in enumerate(pieces, start=1):
        p = path if len(pieces) == 1 else path.with_name(f"{path.stem}_part{k}{path.suffix}")
        rows = litchi_rows(g if len(pieces) == 1 else georeference(piece, dem, geo))
        with atomic_path(p) as tmp:
            with tmp.open("w", newline="") as f:
                w = csv.writer(f)
                w.writerow(LITCHI_COLUMNS)
                w.writerows(rows)
        paths.append(p)
    return paths


def write_geojson(routes: list[GeoRoute], path: Path) -> Path:
    """GeoJSON with every point and each sortie's path: lon, lat and, as RFC 7946 says,
    the height above the WGS84 ellipsoid (the EGM96 height is a property of each point)."""
    feats = []
    for g in routes:
        r = g.route
        feats.append({"type": "Feature", "properties": {"sortie": r.sortie, "kind": "path",
                                                        **{k: v for k, v in r.stats.items()}},
                      "geometry": {"type": "LineString", "coordinates": [
                          [round(float(a), 9), round(float(b), 9), round(float(c), 3)]
                          for a, b, c in zip(g.lon, g.lat, g.h_ellipsoid, strict=True)]}})
        for i in range(len(r)):
            feats.append({"type": "Feature", "properties": {
                "sortie": r.sortie, "index": i, "role": r.role[i],
                "x": round(float(r.xyz[i, 0]), 4), "y": round(float(r.xyz[i, 1]), 4),
                "z": round(float(r.xyz[i, 2]), 4), "h_egm96": round(float(g.h_egm96[i]), 3),
                "h_ellipsoid": round(float(g.h_ellipsoid[i]), 3),
                "rel_home_m": round(float(g.rel_home[i]), 3), "agl_m": round(float(g.agl[i]), 3),
                "heading_deg": round(float(r.heading[i]), 2),
                "gimbal_pitch_deg": round(float(r.pitch[i]), 2),
                "speed_mps": round(float(r.speed[min(i, len(r.speed) - 1)]), 3)},
                "geometry": {"type": "Point", "coordinates": [
                    round(float(g.lon[i]), 9), round(float(g.lat[i]), 9),
                    round(float(g.h_ellipsoid[i]), 3)]}})
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    return path


def write_kml(routes: list[GeoRoute], path: Path, name: str = "ARAS mission") -> Path:
    """KML for review in Google Earth / QGIS: one folder per sortie, path and photo points."""
    parts = [f'<?xml version="1.0" encoding="UTF-8"?>\n<kml xmlns="{KML_NS}"><Document>'
             f"<name>{escape(name)}</name>"]
    for g in routes:
        r = g.route
        coords = " ".join(f"{a:.9f},{b:.9f},{c:.3f}" for a, b, c in
                          zip(g.lon, g.lat, g.h_egm96, strict=True))
        parts.append(f"<Folder><name>Sortie {r.sortie}</name><Placemark><name>path</name>"
                     "<LineString><altitudeMode>absolute</altitudeMode>"
                     f"<coordinates>{coords}</coordinates></LineString></Placemark>")
        for i in np.flatnonzero(r.photo):
            parts.append(f"<Placemark><name>{r.sortie}-{i}</name><Point><altitudeMode>absolute"
                         f"</altitudeMode><coordinates>{g.lon[i]:.9f},{g.lat[i]:.9f},"
                         f"{g.h_egm96[i]:.3f}</coordinates></Point></Placemark>")
        parts.append("</Folder>")
    parts.append("</Document></kml>\n")
    with atomic_path(path) as tmp:
        tmp.write_text("".join(parts))
    return path


def wpml_skip_reason(drone: Drone) -> str | None:
    """Why no .kmz is written for this drone, or None: DJI Pilot 2 / FlightHub 2 fly WPML on
    the aircraft with a WPML drone enum only (an older DJI drone flies the Litchi CSV)."""
    if drone.wpml_enum is not None:
        return None
    return (f"not written: the {drone.name} cannot fly DJI WPML missions (DJI Pilot 2 / "
            "FlightHub 2 aircraft only); fly the Litchi CSV")


def litchi_skip_reason(geos: list[GeoRoute]) -> str | None:
    """Why no Litchi CSV is written, or None: a point above or below the take-off point
    beyond the altitudes Litchi takes (a deep pit flown from its rim)."""
    low, high = LITCHI_ALTITUDE_M
    for g in geos:
        air = [i for i, role in enumerate(g.route.role) if role not in ("takeoff", "land")]
        alt = g.rel_home[air]
        if alt.size and (alt.min() < low or alt.max() > high):
            return (f"not written: sortie {g.route.sortie} flies from {alt.min():.1f} to "
                    f"{alt.max():.1f} m relative to take-off, beyond Litchi's {low:g} to "
                    f"{high:g} m; take off nearer the work's height (--home)")
    return None


# each sortie's files: `sortie_NN` and these endings (a Litchi CSV in parts: `_litchi_partK.csv`)
SORTIE_FILES = {"plan": ".plan", "waypoints": ".waypoints", "kmz": ".kmz", "litchi": "_litchi.csv"}


def sortie_file_globs() -> tuple[str, ...]:
    """Globs of every file `write_all` names after a sortie (2- and 3-digit numbers), and no
    other: an earlier mission's are removed by them, never a user's `sortie_notes.txt`."""
    ends = [*SORTIE_FILES.values(), "_litchi_part[0-9]*.csv"]
    return tuple(f"sortie_{digits}{end}" for digits in ("[0-9]" * 2, "[0-9]" * 3) for end in ends)


def write_all(routes: list[Route], dem: Dem, drone: Drone, out: Path,
              firmware: str = "px4", litchi_refused: str | None = None) -> dict[str, list[str]]:
    """Every export this drone can fly, for every sortie, into `out`; returns the file names
    by format, and under "skipped" each format left out and why (`litchi_refused`: why the
    Litchi flights cannot be flown, from their costing)."""
    geo = Geodesy(dem.crs, dem.vertical_datum)
    geos = [georeference(r, dem, geo) for r in routes]
    skipped = {"kmz": wpml_skip_reason(drone),
               "litchi": litchi_skip_reason(geos) or litchi_refused}
    files: dict[str, list[str]] = {"plan": [], "waypoints": [], "kmz": [], "litchi": []}
    for g in geos:
        name = {kind: f"sortie_{g.route.sortie:02d}{end}" for kind, end in SORTIE_FILES.items()}
        files["plan"].append(write_qgc_plan(g, out / name["plan"], drone, firmware).name)
        files["waypoints"].append(write_wpl(g, out / name["waypoints"]).name)
        if skipped["kmz"] is None:
            files["kmz"].append(write_wpml_kmz(g, out / name["kmz"], drone).name)
        if skipped["litchi"] is None:
            files["litchi"] += [p.name for p in write_litchi(g, out / name["litchi"], dem, geo)]
    files["geojson"] = [write_geojson(geos, out / "mission.geojson").name]
    files["kml"] = [write_kml(geos, out / "mission.kml").name]
    for name, why in skipped.items():
        if why is not None:
            del files[name]
            files.setdefault("skipped", []).append(f"{name}: {why}")
    return files

"""Block size: Terzaghi-corrected spacing along a scanline, and block volume and shape.

Spacing seen along a scanline is apparent: a set whose normal makes an angle theta with the
line shows spacings s / |cos theta|. Terzaghi's correction multiplies the apparent spacing
by |cos theta| (equivalently weights each intersection by 1 / |cos theta|); near-parallel
sets (|cos theta| < sin 20 deg, the blind zone) are flagged, since few of their planes cross
the line.

Block volume for each combination of three sets (Cai et al. 2004, DOMAIN.md):
Vb = s1 s2 s3 / (sin a12 sin a23 sin a13), with a the angles between set normals. The exact
volume of the parallelepiped the three sets cut, s1 s2 s3 / |det[n1 n2 n3]|, is kept beside
it, as are the block's edge lengths (each along the intersection of two sets), from which the
shape is named (ISRM 1978: blocky, tabular, columnar, rhombohedral) and Palmstrom's shape
factor beta = 20 + 7 a3 / a1 is computed (a3 longest, a1 shortest edge).
"""

from __future__ import annotations

from itertools import combinations

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from aras.orientation import axial_angle_deg, dip_and_direction, unit

TERZAGHI_COLUMNS = ["set_id", "scan_azimuth_deg", "scan_plunge_deg", "angle_to_planes_deg",
                    "terzaghi_weight", "blind_zone", "n_planes", "n_intersections",
                    "apparent_mean_m", "corrected_mean_m", "corrected_median_m", "normal_mean_m"]
BLOCK_COLUMNS = ["set_a", "set_b", "set_c", "spacing_a_m", "spacing_b_m", "spacing_c_m",
                 "spacing_source", "angle_ab_deg", "angle_bc_deg", "angle_ac_deg", "volume_m3",
                 "volume_parallelepiped_m3", "edge_short_m", "edge_mid_m", "edge_long_m", "shape",
                 "shape_factor", "principal"]
BLIND_ZONE_COS = float(np.sin(np.radians(20.0)))


def scan_direction(azimuth_deg: float, plunge_deg: float = 0.0) -> NDArray[np.float64]:
    """Unit vector of a scanline (azimuth clockwise from North, plunge down from horizontal)."""
    az, pl = np.radians(azimuth_deg), np.radians(plunge_deg)
    return np.array([np.sin(az) * np.cos(pl), np.cos(az) * np.cos(pl), -np.sin(pl)])


def face_strike_azimuth(xyz: NDArray, max_points: int = 200_000) -> float:
    """Azimuth (0..180) of the cloud's longest horizontal extent: a face's strike, where a
    scanline on a bench runs."""
    step = max(1, len(xyz) // max_points)
    xy = xyz[::step, :2] - xyz[::step, :2].mean(axis=0)
    _, vecs = np.linalg.eigh(xy.T @ xy)
    major = vecs[:, -1]
    return float(np.degrees(np.arctan2(major[0], major[1])) % 180.0)


def terzaghi_spacing(planes: pd.DataFrame, sets: pd.DataFrame, direction: NDArray,
                     reference: NDArray, normal_spacing: dict[int, float] | None = None) -> pd.DataFrame:
    """Apparent and corrected spacing of each set along the scanline reference + t direction.

    `planes` has set_id, normal_x/y/z and d (n . p + d = 0), one row per plane (exposures of
    one plane merged), in the same coordinates as `reference`.
    """
    direction = unit(direction)
    az = float(np.degrees(np.arctan2(direction[0], direction[1])) % 360.0)
    plunge = float(np.degrees(np.arcsin(-direction[2])))
    rows = []
    for s in sets["set_id"].to_numpy():
        g = planes[planes["set_id"] == s]
        mean = sets.loc[sets["set_id"] == s, ["normal_x", "normal_y", "normal_z"]].to_numpy(float)[0]
        cos = abs(float(unit(mean) @ direction))
        n = g[["normal_x", "normal_y", "normal_z"]].to_numpy(float)
        d = g["d"].to_numpy(float)
        denom = n @ direction
        crossing = np.abs(denom) > 1e-9
        t = np.sort(-(n[crossing] @ reference + d[crossing]) / denom[crossing])
        apparent = np.diff(t)
        corrected = apparent * cos
        rows.append({
            "set_id": int(s), "scan_azimuth_deg": az, "scan_plunge_deg": plunge,
            "angle_to_planes_deg": float(np.degrees(np.arcsin(min(cos, 1.0)))),
            "terzaghi_weight": 1.0 / max(cos, 1e-9), "blind_zone": cos < BLIND_ZONE_COS,
            "n_planes": len(g), "n_intersections": int(crossing.sum()),
            "apparent_mean_m": float(apparent.mean()) if len(apparent) else np.nan,
            "corrected_mean_m": float(corrected.mean()) if len(corrected) else np.nan,
            "corrected_median_m": float(np.median(corrected)) if len(corrected) else np.nan,
            "normal_mean_m": (normal_spacing or {}).get(int(s), np.nan),
        })
    out = pd.DataFrame(rows, columns=TERZAGHI_COLUMNS)
    out["set_id"] = out["set_id"].astype(np.int32)
    return out


def block_shape(edges: NDArray, min_angle_deg: float) -> str:
    """ISRM (1978) block shape from the three edge lengths and the smallest inter-set angle."""
    a1, a2, a3 = np.sort(edges)
    if min_angle_deg < 60.0:
        return "rhombohedral"
    if a3 / a1 < 2.0:
        return "blocky"
    if a2 / a1 >= 2.0 and a3 / a2 < 2.0:
        return "tabular"
    if a3 / a2 >= 2.0 and a2 / a1 < 2.0:
        return "columnar"
    return "irregular"


def block_volume(normals: NDArray, spacings: NDArray) -> dict:
    """Volume (Cai et al. and exact), edges and shape of the block three sets cut."""
    n = unit(np.asarray(normals, dtype=float))
    s = np.asarray(spacings, dtype=float)
    a12, a23, a13 = (float(axial_angle_deg(n[i], n[j])) for i, j in ((0, 1), (1, 2), (0, 2)))
    sines = np.sin(np.radians([a12, a23, a13]))
    det = abs(float(np.linalg.det(n)))
    cai = float(np.prod(s) / np.prod(sines)) if np.all(sines > 1e-9) else np.inf
    exact = float(np.prod(s) / det) if det > 1e-9 else np.inf
    # edge i lies along the intersection of the other two sets; its length spans spacing i
    edges = np.empty(3)
    for i, (j, k) in enumerate(((1, 2), (0, 2), (0, 1))):
        e = np.cross(n[j], n[k])
        norm = np.linalg.norm(e)
        edges[i] = s[i] / abs(float(n[i] @ (e / norm))) if norm > 1e-9 else np.inf
    sorted_edges = np.sort(edges)
    finite = np.all(np.isfinite(edges))
    return {"angle_ab_deg": a12, "angle_bc_deg": a23, "angle_ac_deg": a13, "volume_m3": cai,
            "volume_parallelepiped_m3": exact, "edge_short_m": sorted_edges[0],
            "edge_mid_m": sorted_edges[1], "edge_long_m": sorted_edges[2],
            "shape": block_shape(edges, min(a12, a23, a13)) if finite else "unbounded",
            "shape_factor": 20.0 + 7.0 * sorted_edges[2] / sorted_edges[0] if finite else np.inf}


def block_volumes(sets: pd.DataFrame, spacing_m: dict[int, float], source: str = "",
                  weight_column: str = "n_points") -> pd.DataFrame:
    """One row per combination of three sets with a spacing; the principal block is the one
    of the three sets with the most weight (points, by default)."""
    with_spacing = np.array([np.isfinite(spacing_m.get(int(s), np.nan)) for s in sets["set_id"]],
                            dtype=bool)  # a mask even when there is no set
    usable = sets[with_spacing]
    rows = []
    for trio in combinations(usable["set_id"].astype(int).tolist(), 3):
        sub = usable.set_index("set_id").loc[list(trio)]
        normals = sub[["normal_x", "normal_y", "normal_z"]].to_numpy(float)
        sp = np.array([spacing_m[s] for s in trio])
        rows.append({"set_a": trio[0], "set_b": trio[1], "set_c": trio[2], "spacing_a_m": sp[0],
                     "spacing_b_m": sp[1], "spacing_c_m": sp[2], "spacing_source": source,
                     **block_volume(normals, sp),
                     "weight": float(sub[weight_column].sum()) if weight_column in sub else 0.0})
    out = pd.DataFrame(rows, columns=[*BLOCK_COLUMNS[:-1], "weight"])
    out["principal"] = False
    if len(out):
        out.loc[out["weight"].idxmax(), "principal"] = True
    for c in ("set_a", "set_b", "set_c"):
        out[c] = out[c].astype(np.int32)
    return out.drop(columns="weight")[BLOCK_COLUMNS]


def block_size(planes: pd.DataFrame, sets: pd.DataFrame, spacing: pd.DataFrame, xyz: NDArray,
               origin: NDArray, scan_azimuth_deg: float | None = None,
               scan_plunge_deg: float = 0.0) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Terzaghi spacing along a scanline (default: along the face's strike through the cloud's
    centre) and block volumes from the corrected spacings (the set-normal FP spacing where
    the scanline is in a set's blind zone or crosses too few planes)."""
    az = face_strike_azimuth(xyz - origin) if scan_azimuth_deg is None else scan_azimuth_deg
    direction = scan_direction(az, scan_plunge_deg)
    local = planes.copy()
    normals = local[["normal_x", "normal_y", "normal_z"]].to_numpy(float)
    local["d"] = local["d"].to_numpy(float) + normals @ origin
    step = max(1, len(xyz) // 200_000)
    reference = (xyz[::step] - origin).mean(axis=0)  # the scanline crosses the face's middle
    fp = spacing[spacing["kind"] == "FP"].set_index("set_id")["mean_m"].to_dict() if len(spacing) else {}
    fp = {int(k): float(v) for k, v in fp.items()}
    terz = terzaghi_spacing(local, sets, direction, reference, fp)
    chosen, source = {}, []
    for r in terz.itertuples():
        use_scan = (not r.blind_zone) and r.n_intersections >= 3 and np.isfinite(r.corrected_mean_m)
        chosen[int(r.set_id)] = r.corrected_mean_m if use_scan else fp.get(int(r.set_id), np.nan)
        source.append("terzaghi" if use_scan else "set_normal")
    terz["block_spacing_m"] = [chosen[int(s)] for s in terz["set_id"]]
    terz["block_spacing_source"] = source
    blocks = block_volumes(sets, chosen, "terzaghi scanline, set-normal FP where blind")
    return terz, blocks


def set_normals_table(normals: NDArray, set_ids: NDArray | None = None) -> pd.DataFrame:
    """A minimal sets table (set_id, normal, dip) for volumes of given set normals."""
    n = unit(np.atleast_2d(normals))
    dip, dd = dip_and_direction(n)
    ids = np.arange(len(n)) if set_ids is None else np.asarray(set_ids)
    return pd.DataFrame({"set_id": ids.astype(np.int32), "dip_deg": dip, "dip_direction_deg": dd,
                         "normal_x": n[:, 0], "normal_y": n[:, 1], "normal_z": n[:, 2],
                         "n_points": np.ones(len(n))})

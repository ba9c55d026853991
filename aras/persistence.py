"""Persistence of joints: how far each discontinuity extends in its own plane (ISRM).

Exposures of one plane (coplanar clusters of one set) are merged first, since a plane broken
by a rock bridge or a bush is one discontinuity. Each merged plane is measured on its joints'
points only: the extraction has already grown them to their rims (`aras.pipeline`), and points
merely inside a band of the plane are mostly other surfaces crossing it (measured: 40 % of
such points belonged to the plane's joint). The points are taken into plane coordinates (u
along strike, v down dip, `aras.orientation.plane_basis`) and measured: extent along strike
and along dip (ranges of u and v), convex-hull area and the area of its concave outline
(Delaunay triangles whose edges are no longer than a few point spacings: the surface actually
exposed, gaps between exposures excluded).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from aras.grouping import join_within_sets, members_of, pair_components
from aras.orientation import axial_mean, dip_and_direction, plane_basis, plane_uv
from aras.pipeline import has_north, mark_not_georeferenced
from aras.planes import attach_to_larger_planes, coplanar_links
from aras.tables import typed_frame

PLANE_COLUMNS = ["plane_id", "set_id", "joint_ids", "n_joints", "n_points", "dip_deg",
                 "dip_direction_deg", "normal_x", "normal_y", "normal_z", "d", "strike_extent_m",
                 "dip_extent_m", "trace_length_m", "area_convex_m2", "area_m2", "outline"]
PLANE_TYPES = {"plane_id": "int64", "set_id": "int64", "joint_ids": "str", "n_joints": "int64",
               "n_points": "int64", "outline": "str"}
SET_STAT_COLUMNS = ["set_id", "n_planes", "strike_extent_mean_m", "strike_extent_median_m",
                    "strike_extent_max_m", "dip_extent_mean_m", "dip_extent_median_m",
                    "dip_extent_max_m", "trace_length_median_m", "trace_length_max_m",
                    "area_mean_m2", "area_median_m2", "area_total_m2"]


@dataclass
class PersistenceParams:
    """Tunables of the measurement, recorded with its results."""

    coplanar_gap_m: float = 0.1  # centroid of one exposure within this of the other's plane
    coplanar_angle_deg: float = 5.0  # and normals within this angle
    outline: str = "concave"  # the outline exported and its area in `area_m2`: concave | convex
    edge_spacings: float = 2.0  # concave outline: longest edge kept, x the median triangle's

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class Persistence:
    planes: pd.DataFrame  # PLANE_COLUMNS; normal and d in the input's coordinates
    sets: pd.DataFrame  # SET_STAT_COLUMNS
    joint_plane: NDArray[np.int64]  # merged plane id of each joint
    outlines: list[NDArray[np.float64]] = field(default_factory=list)  # per plane: rings, 3D

    def point_plane(self, point_joint: NDArray) -> NDArray[np.int64]:
        """Merged plane id of each point (-1 for a point in no joint)."""
        point_joint = np.asarray(point_joint)
        return np.where(point_joint >= 0, self.joint_plane[np.maximum(point_joint, 0)], -1) \
            if len(self.joint_plane) else np.full(len(point_joint), -1, dtype=np.int64)


def _collinear(uv: NDArray) -> bool:
    """Fewer than three points, or points on a line: no outline. Judged relative to their
    extent: points on a line taken through UTM coordinates and back are off it by rounding,
    and would give sliver polygons of 1e-9 m^2."""
    if len(uv) < 3:
        return True
    spread = np.linalg.svd(uv - uv.mean(axis=0), compute_uv=False)
    return bool(spread[-1] <= 1e-6 * max(spread[0], 1e-300))


def concave_triangles(uv: NDArray, edge_spacings: float) -> tuple[NDArray, NDArray, float]:
    """Delaunay triangles of the points whose longest edge is at most `edge_spacings` times
    the median longest edge, and the longer ones enclosed in too small a gap to be one
    (`_fill_sampling_holes`); returns triangles (vertex indices), their areas and the longest
    edge allowed.

    The scale is the median triangle's longest edge, not the nearest-neighbour spacing: a
    joint seen at a grazing angle is sampled far more sparsely along one direction than the
    other, and a nearest-neighbour scale would cut its surface into strips.
    """
    from scipy.spatial import Delaunay

    if _collinear(uv):
        return np.empty((0, 3), dtype=np.int64), np.empty(0), 0.0
    try:
        delaunay = Delaunay(uv)
    except Exception:  # noqa: BLE001 - collinear points have no triangles
        return np.empty((0, 3), dtype=np.int64), np.empty(0), 0.0
    tri, tri_neighbours = delaunay.simplices, delaunay.neighbors
    a, b, c = uv[tri[:, 0]], uv[tri[:, 1]], uv[tri[:, 2]]
    longest = np.max(np.stack([np.linalg.norm(a - b, axis=1), np.linalg.norm(b - c, axis=1),
                               np.linalg.norm(c - a, axis=1)]), axis=0)
    max_edge = edge_spacings * float(np.median(longest))
    cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    area = 0.5 * np.abs(cross)
    keep = _fill_sampling_holes(longest <= max_edge, tri_neighbours, area, max_edge)
    keep &= area > 1e-12 * max_edge**2
    return tri[keep], area[keep], max_edge


def _fill_sampling_holes(keep: NDArray[np.bool_], neighbours: NDArray[np.int64], area: NDArray,
                         max_edge: float) -> NDArray[np.bool_]:
    """The long triangles enclosed by kept ones and covering less than a disc of radius
    `max_edge` kept after all: random sampling leaves empty circles a little wider than the
    longest edge allowed, and dropping them cut 3 to 110 holes into a complete 4 x 2 m
    surface and 6 to 12 % off its area. A gap wider than that, or open to the outline's
    edge, is not the sampling's and stays out."""
    dropped = np.flatnonzero(~keep)
    if not len(dropped):
        return keep
    rows = np.repeat(dropped, 3)
    cols = neighbours[dropped].ravel()
    inner = cols >= 0
    inner[inner] = ~keep[cols[inner]]
    labels = pair_components(np.column_stack([rows[inner], cols[inner]]), len(keep))[dropped]
    open_to_edge = np.zeros(labels.max() + 1, dtype=bool)
    open_to_edge[labels[(neighbours[dropped] < 0).any(axis=1)]] = True
    hole_area = np.bincount(labels, weights=area[dropped])
    fill = ~open_to_edge & (hole_area < np.pi * max_edge**2)
    out = keep.copy()
    out[dropped[fill[labels]]] = True
    return out


def convex_outline(uv: NDArray) -> tuple[NDArray, float]:
    """The convex hull ring (closed) and its area."""
    from scipy.spatial import ConvexHull

    if _collinear(uv):
        return uv[:0], 0.0
    try:
        hull = ConvexHull(uv)
    except Exception:  # noqa: BLE001 - degenerate (collinear) points
        return uv[:0], 0.0
    ring = uv[hull.vertices]
    return np.vstack([ring, ring[:1]]), float(hull.volume)


def concave_outline(uv: NDArray, tri: NDArray) -> list[list[NDArray]]:
    """The union of the kept triangles as polygons, each a list of closed rings (exterior
    first, then holes), largest polygon first."""
    import shapely

    if len(tri) == 0:
        return []
    centre = uv.mean(axis=0)  # union near zero: fewer rounding overlaps at UTM magnitudes
    polys = shapely.polygons(uv[tri] - centre)
    try:
        merged = shapely.coverage_union_all(polys)
    except shapely.errors.GEOSException:  # slivers that overlap by rounding: the general union
        merged = shapely.union_all(polys, grid_size=1e-6)
    parts = list(getattr(merged, "geoms", [merged]))
    parts.sort(key=lambda g: -g.area)
    return [[np.asarray(p.exterior.coords) + centre] + [np.asarray(r.coords) + centre for r in p.interiors]
            for p in parts if not p.is_empty and p.geom_type == "Polygon"]


def to_3d(rings_uv: NDArray, normal: NDArray, d_local: float, origin: NDArray) -> NDArray:
    """Plane coordinates back to the input's coordinates: p = u s + v t - d n + origin."""
    strike, dip_vec = plane_basis(normal)
    return (rings_uv[:, :1] * strike + rings_uv[:, 1:2] * dip_vec - d_local * normal) + origin


@dataclass
class Outline:
    strike_extent_m: float
    dip_extent_m: float
    area_convex_m2: float
    area_m2: float  # of the chosen outline
    polygons: list[list[NDArray]]  # in plane coordinates


def measure_outline(points: NDArray, normal: NDArray, params: PersistenceParams) -> Outline:
    """Extents, areas and outline of one surface's points on the plane with this normal."""
    if params.outline not in ("concave", "convex"):
        raise ValueError(f"unknown outline '{params.outline}' (concave or convex)")
    uv = plane_uv(points, normal)
    extent = np.ptp(uv, axis=0) if len(uv) else np.zeros(2)
    ring, area_convex = convex_outline(uv)
    tri, tri_area, _ = concave_triangles(uv, params.edge_spacings)
    if params.outline == "concave" and len(tri):
        polys, area = concave_outline(uv, tri), float(tri_area.sum())
    else:
        polys, area = ([[ring]] if len(ring) else []), area_convex
    return Outline(float(extent[0]), float(extent[1]), area_convex, area, polys)


def connected_exposures(uv: NDArray, max_gap_m: float, min_points: int) -> NDArray[np.bool_]:
    """Points in patches of at least `min_points` whose points are within `max_gap_m` of a
    neighbour: a surface's fragments too small to be found as joints are dropped."""
    from scipy.spatial import cKDTree

    if len(uv) == 0:
        return np.zeros(0, dtype=bool)
    labels = pair_components(cKDTree(uv).query_pairs(max_gap_m, output_type="ndarray"), len(uv))
    return np.bincount(labels)[labels] >= min_points


def merge_coplanar(normals: NDArray, d_local: NDArray, centroids: NDArray, set_ids: NDArray,
                   areas: NDArray, params: PersistenceParams) -> NDArray[np.int64]:
    """Merged-plane id per joint, numbered in order of first joint.

    Exposures of one plane (normals within an angle, each centroid within a distance of the
    other's plane, as `aras.planes.coplanar_groups`, then small tilted exposures that lie on
    a larger one's plane) merge when they are of one set, or when one of them is in no set: a
    piece the set clustering left out is still part of the plane. Exposures of two different
    sets never merge, not even through joints in no set.
    """
    if len(normals) == 0:
        return np.zeros(0, dtype=np.int64)
    same, angle = coplanar_links(normals, d_local, centroids, max_gap_m=params.coplanar_gap_m,
                                 max_angle_deg=params.coplanar_angle_deg)
    pairs = np.argwhere(np.triu(same, 1))  # the closest pairs (smallest angle) join first
    groups = join_within_sets(pairs[np.argsort(angle[pairs[:, 0], pairs[:, 1]], kind="stable")],
                              set_ids)
    groups = attach_to_larger_planes(groups, normals, d_local, centroids, areas,
                                     max_gap_m=params.coplanar_gap_m, set_ids=set_ids)
    first = np.unique(groups, return_index=True)[1]
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(first)] = np.arange(len(first))
    return rank[groups]


def joint_arrays(joints: pd.DataFrame, origin: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """Normals, plane offsets and centroids of the joints table in local coordinates."""
    normals = joints[["normal_x", "normal_y", "normal_z"]].to_numpy(dtype=float)
    d_local = joints["d"].to_numpy(dtype=float) + normals @ origin
    centroids = joints[["centroid_x", "centroid_y", "centroid_z"]].to_numpy(dtype=float) - origin
    return normals, d_local, centroids


def measure_persistence(xyz: NDArray, point_joint: NDArray, joints: pd.DataFrame,
                        origin: NDArray | None = None,
                        params: PersistenceParams | None = None) -> Persistence:
    """Extent and area of every merged joint plane, and their statistics per set.

    `xyz` are the input's points, `point_joint` the joint id of each (-1 none), `joints` the
    joints table (normals and d in the input's coordinates).
    """
    params = params or PersistenceParams()
    origin = np.floor(xyz.min(axis=0)) if origin is None else np.asarray(origin, dtype=float)
    local = xyz - origin
    normals, d_local, centroids = joint_arrays(joints, origin)
    set_ids = joints["set_id"].to_numpy(dtype=np.int64)
    weights = joints["n_points"].to_numpy(dtype=float)
    joint_plane = merge_coplanar(normals, d_local, centroids, set_ids,
                                 joints["area_m2"].to_numpy(dtype=float), params)
    members = members_of(point_joint, len(joints))
    rows, outlines = [], []
    for p in range(int(joint_plane.max()) + 1 if len(joint_plane) else 0):
        jids = np.flatnonzero(joint_plane == p)
        idx = np.concatenate([members[j] for j in jids])
        normal = axial_mean(normals[jids], weights[jids])
        d_p = float(-np.mean(local[idx] @ normal)) if len(idx) else float(np.mean(d_local[jids]))
        m = measure_outline(local[idx], normal, params)
        outlines.append([[to_3d(r, normal, d_p, origin) for r in poly] for poly in m.polygons])
        extent = np.array([m.strike_extent_m, m.dip_extent_m])
        area, area_convex = m.area_m2, m.area_convex_m2
        dip, dd = dip_and_direction(normal)
        rows.append({
            "plane_id": p, "set_id": _plane_set(set_ids[jids], weights[jids]),
            "joint_ids": ",".join(str(j) for j in jids), "n_joints": len(jids),
            "n_points": len(idx), "dip_deg": float(dip),
            "dip_direction_deg": float(dd),
            "normal_x": normal[0], "normal_y": normal[1], "normal_z": normal[2],
            "d": d_p - float(normal @ origin), "strike_extent_m": float(extent[0]),
            "dip_extent_m": float(extent[1]), "trace_length_m": float(extent.max()),
            "area_convex_m2": area_convex, "area_m2": area, "outline": params.outline,
        })
    planes = typed_frame(rows, PLANE_COLUMNS, PLANE_TYPES)
    sets = set_statistics(planes)
    if not has_north(joints):  # the GeoPackage's fields come from these planes too
        mark_not_georeferenced(planes, sets)
    return Persistence(planes, sets, joint_plane, outlines)


def _plane_set(set_ids: NDArray, weights: NDArray) -> int:
    """The set of a merged plane: that of its assigned exposures (one set by construction)."""
    assigned = set_ids >= 0
    if not assigned.any():
        return -1
    return int(set_ids[assigned][np.argmax(weights[assigned])])


def set_statistics(planes: pd.DataFrame) -> pd.DataFrame:
    """Persistence per set: extents along strike and dip, trace length, area."""
    rows = []
    for s, g in planes[planes["set_id"] >= 0].groupby("set_id"):
        rows.append({
            "set_id": int(s), "n_planes": len(g),
            "strike_extent_mean_m": g["strike_extent_m"].mean(),
            "strike_extent_median_m": g["strike_extent_m"].median(),
            "strike_extent_max_m": g["strike_extent_m"].max(),
            "dip_extent_mean_m": g["dip_extent_m"].mean(),
            "dip_extent_median_m": g["dip_extent_m"].median(),
            "dip_extent_max_m": g["dip_extent_m"].max(),
            "trace_length_median_m": g["trace_length_m"].median(),
            "trace_length_max_m": g["trace_length_m"].max(),
            "area_mean_m2": g["area_m2"].mean(), "area_median_m2": g["area_m2"].median(),
            "area_total_m2": g["area_m2"].sum(),
        })
    return typed_frame(rows, SET_STAT_COLUMNS, {"set_id": "int32", "n_planes": "int64"})

"""Synthetic survey photos of a generated rock slope, so tests and the demo need no downloads.

The slope comes from `aras.synthetic.slope`. Its mesh is triangulated surface by surface:
each joint exposure in its own plane, floors and debris over the horizontal, broken rock over
the face; a cloud triangulated as one height field over the face turns the walls steep to the
face into curtains of orientations no surface has (measured: 2 phantom sets on one scene).
The mesh is textured with the cloud's colours, a 3D value-noise pattern (fixed to the rock,
so every view sees the same features, as SIFT needs) and sun shading, and rendered with
open3d's CPU ray caster from a planned facade flight. Each JPEG carries EXIF GPS with drone-
grade error and DJI-style XMP gimbal attitude; the exact poses and GCPs are written as truth.
"""

from __future__ import annotations

import io
import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from aras.lasout import write_las
from aras.orientation import normal_from_dip, plane_basis
from aras.photogrammetry.exif import dji_xmp, exif_bytes, insert_xmp
from aras.synthetic.slope import (
    DEBRIS,
    FLOOR,
    SCENE_CRS,
    SyntheticScene,
    generate_slope,
    random_spec,
)

# The generator's origin (612000 E, 4212000 N) lies in Nevada: UTM zone 11 north.
SENSOR_WIDTH_MM = 6.17  # a 1/2.3" sensor, as on a Mavic Pro


@dataclass
class SurveyCamera:
    """One planned photo: where the drone is (scene-local metres) and where the gimbal points."""

    name: str
    position: tuple[float, float, float]
    yaw_deg: float  # clockwise from north, DJI convention
    pitch_deg: float  # 0 level, -90 nadir
    roll_deg: float
    width: int
    height: int
    focal_px: float


def world_from_camera(yaw_deg: float, pitch_deg: float, roll_deg: float) -> NDArray[np.float64]:
    """Rotation whose columns are the camera's right, down and forward axes in ENU."""
    y, p, r = np.radians([yaw_deg, pitch_deg, roll_deg])
    fwd = np.array([np.sin(y) * np.cos(p), np.cos(y) * np.cos(p), np.sin(p)])
    right = np.array([np.cos(y), -np.sin(y), 0.0])
    down = np.cross(fwd, right)
    right_r = np.cos(r) * right + np.sin(r) * down
    down_r = -np.sin(r) * right + np.cos(r) * down
    return np.column_stack([right_r, down_r, fwd])


def up_in_camera(pitch_deg: float, roll_deg: float) -> NDArray[np.float64]:
    """World up in the camera frame from gimbal pitch and roll alone (no yaw needed)."""
    return world_from_camera(0.0, pitch_deg, roll_deg).T @ np.array([0.0, 0.0, 1.0])


def _plane_axes(points: NDArray) -> tuple[NDArray, NDArray]:
    """Two axes spanning the plane that fits the points best."""
    _, _, vt = np.linalg.svd(points - points.mean(axis=0), full_matrices=False)
    return vt[0], vt[1]


def _surface_mesh(local: NDArray, idx: NDArray, axes: tuple[NDArray, NDArray], cell_m: float,
                  max_edge_m: float) -> tuple[NDArray, NDArray]:
    """The points `idx`, thinned to one per cell of the plane the two axes span, triangulated
    there (Delaunay), without triangles whose edges are longer than `max_edge_m` in that
    plane (gaps between exposures stay open). Returns the kept point indices and the
    triangles over them."""
    from scipy.spatial import Delaunay

    empty = (np.empty(0, dtype=np.int64), np.empty((0, 3), dtype=np.int64))
    if len(idx) < 3:
        return empty
    uv = np.column_stack([local[idx] @ axes[0], local[idx] @ axes[1]])
    cells = np.floor(uv / cell_m).astype(np.int64)
    _, first = np.unique(cells[:, 0] * 1_000_003 + cells[:, 1], return_index=True)
    first = np.sort(first)
    if len(first) < 3 or np.linalg.matrix_rank(uv[first] - uv[first].mean(axis=0)) < 2:
        return empty
    tri = Delaunay(uv[first]).simplices
    return idx[first], tri[_longest_edge(uv[first], tri) < max_edge_m]


def _longest_edge(p: NDArray, tri: NDArray) -> NDArray:
    return np.max([np.linalg.norm(p[tri[:, a]] - p[tri[:, b]], axis=1)
                   for a, b in ((0, 1), (1, 2), (2, 0))], axis=0)


class SlopeMesh:
    """A textured triangle mesh of the scene, in scene-local coordinates, ready to ray cast."""

    def __init__(self, scene: SyntheticScene, cell_m: float = 0.04, max_edge_m: float = 0.3,
                 seed: int = 0, max_wall_m: float = 2.0) -> None:
        import open3d as o3d

        self.origin = np.asarray(scene.truth["origin_local_to_real"], dtype=np.float64)
        face = scene.truth["face"]
        self.face_n = normal_from_dip(face["dip"], face["dip_direction"])
        local = scene.xyz - self.origin
        parts = []
        # each joint exposure in its own plane: a wall steep to the face (a block's side, a
        # joint dipping into the slope) has no extent in face-plane coordinates, and meshed
        # there it became curtains of orientations no surface has
        for j in np.unique(scene.joint_id[scene.joint_id >= 0]):
            idx = np.flatnonzero(scene.joint_id == j)
            if len(idx) >= 3:
                parts.append(_surface_mesh(local, idx, _plane_axes(local[idx]), cell_m, max_edge_m))
        # floors and heaps over the horizontal, broken rock and bushes over the face; a
        # triangle long in 3D is a curtain across a step that no surface fills (short ones are
        # the rock's own step walls)
        flat = np.isin(scene.cls, (FLOOR, DEBRIS))
        strike, down_dip = plane_basis(self.face_n)
        for members, axes in ((flat, (np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))),
                              (~flat, (strike, -down_dip))):
            idx, tri = _surface_mesh(local, np.flatnonzero(members & (scene.joint_id < 0)), axes,
                                     cell_m, max_edge_m)
            parts.append((idx, tri[_longest_edge(local[idx], tri) < max_wall_m]))
        keep = np.concatenate([k for k, _ in parts])
        offsets = np.cumsum([0] + [len(k) for k, _ in parts[:-1]])
        tri = np.vstack([t + o for (_, t), o in zip(parts, offsets, strict=True)])
        verts = local[keep]
        self.vertices = verts
        self.triangles = tri.astype(np.uint32)
        self.colours = scene.rgb[keep].astype(np.float64) / 65535.0
        n = np.cross(verts[tri[:, 1]] - verts[tri[:, 0]], verts[tri[:, 2]] - verts[tri[:, 0]])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        n *= np.where(n @ self.face_n < 0, -1.0, 1.0)[:, None]
        self.tri_normals = n
        rng = np.random.default_rng(seed)
        self._noise_keys = rng.integers(1, 2**31, size=4).astype(np.uint64)
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(o3d.core.Tensor(verts.astype(np.float32)),
                                 o3d.core.Tensor(self.triangles))
        self._o3d = o3d

    def cast(self, origins: NDArray, directions: NDArray) -> dict[str, NDArray]:
        rays = np.hstack([origins, directions]).astype(np.float32)
        ans = self.scene.cast_rays(self._o3d.core.Tensor(rays))
        return {k: v.numpy() for k, v in ans.items()}

    def _value_noise(self, p: NDArray, cell: float, key: np.uint64) -> NDArray:
        """Smooth lattice noise in [0, 1) fixed to the rock (the same in every view)."""
        q = p / cell
        i0 = np.floor(q).astype(np.int64)
        f = q - i0
        f = f * f * (3 - 2 * f)
        out = np.zeros(len(p))
        for dx in (0, 1):
            for dy in (0, 1):
                for dz in (0, 1):
                    k = ((i0[:, 0] + dx) * 73856093) ^ ((i0[:, 1] + dy) * 19349663) ^ \
                        ((i0[:, 2] + dz) * 83492791)
                    h = _hash01(k.astype(np.uint64) ^ key)
                    w = (f[:, 0] if dx else 1 - f[:, 0]) * (f[:, 1] if dy else 1 - f[:, 1]) * \
                        (f[:, 2] if dz else 1 - f[:, 2])
                    out += w * h
        return out

    def shade(self, points: NDArray, prim: NDArray, uvs: NDArray) -> NDArray:
        tri = self.triangles[prim]
        w = np.column_stack([1 - uvs[:, 0] - uvs[:, 1], uvs[:, 0], uvs[:, 1]])
        base = np.einsum("nk,nkc->nc", w, self.colours[tri])
        tex = (0.45 * self._value_noise(points, 0.035, self._noise_keys[0])
               + 0.3 * self._value_noise(points, 0.11, self._noise_keys[1])
               + 0.25 * self._value_noise(points, 0.4, self._noise_keys[2]))
        sun = normal_from_dip(50.0, 0.0)  # one fixed light, 40 deg above the northern horizon
        lambert = 0.45 + 0.55 * np.clip(self.tri_normals[prim] @ sun, 0, 1)
        return np.clip(base * (0.35 + 1.1 * tex)[:, None] * lambert[:, None] * 1.5, 0, 1)


def _hash01(keys: NDArray[np.uint64]) -> NDArray[np.float64]:
    z = keys + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return (z >> np.uint64(11)).astype(np.float64) / float(1 << 53)


def camera_rays(cam: SurveyCamera) -> tuple[NDArray, NDArray]:
    """One ray per pixel centre (COLMAP's convention: pixel (0, 0) spans [0, 1) x [0, 1))."""
    u, v = np.meshgrid(np.arange(cam.width) + 0.5, np.arange(cam.height) + 0.5)
    d_cam = np.stack([(u - cam.width / 2) / cam.focal_px, (v - cam.height / 2) / cam.focal_px,
                      np.ones_like(u)], axis=-1).reshape(-1, 3)
    d = d_cam @ world_from_camera(cam.yaw_deg, cam.pitch_deg, cam.roll_deg).T
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return np.broadcast_to(np.asarray(cam.position), d.shape), d


def render(mesh: SlopeMesh, cam: SurveyCamera, rng: np.random.Generator) -> NDArray[np.uint8]:
    """Ray cast one photo: textured rock where rays hit, a plain sky/haze where they miss."""
    o, d = camera_rays(cam)
    ans = mesh.cast(o, d)
    t = ans["t_hit"]
    hit = np.isfinite(t)
    img = np.empty((len(t), 3))
    img[:] = (0.72, 0.78, 0.85)
    p = o[hit] + t[hit, None] * d[hit]
    img[hit] = mesh.shade(p, ans["primitive_ids"][hit], ans["primitive_uvs"][hit])
    img = img * 255 + rng.normal(scale=1.5, size=img.shape)
    return np.clip(img, 0, 255).astype(np.uint8).reshape(cam.height, cam.width, 3)


def plan_facade_survey(scene: SyntheticScene, *, n_cols: int = 12, n_rows: int = 3,
                       standoff_m: float = 11.0, width: int = 800, height: int = 600,
                       hfov_deg: float = 70.0,
                       row_yaw_offsets_deg: tuple[float, ...] = (0.0, 20.0, -20.0),
                       span_m: float | None = None,
                       up_row_pitch_deg: float | None = None) -> list[SurveyCamera]:
    """A facade flight: rows of photos parallel to the face, serpentine, gimbal at the face.

    Rows after the first look obliquely along the face (yaw offsets), as facade surveys do,
    so that joint faces turned away from the face's own direction are seen too. With
    `up_row_pitch_deg`, one more row flies low (1.5 m above the toe) with the gimbal raised
    by that much: the only view of the undersides of overhangs.
    """
    truth = scene.truth
    origin = np.asarray(truth["origin_local_to_real"])
    face_n = normal_from_dip(truth["face"]["dip"], truth["face"]["dip_direction"])
    strike, _ = plane_basis(face_n)
    out = np.array([face_n[0], face_n[1], 0.0])
    out /= np.linalg.norm(out)
    centre = np.asarray(truth["spacing_reference_point"]) - origin
    spec = truth["spec"]
    half = (spec["width_m"] + 2.0 if span_m is None else span_m) / 2
    focal = width / 2 / np.tan(np.radians(hfov_deg / 2))
    target_z = centre[2] - spec["bench_height_m"] / 2 + 3.5
    cams = []
    for r in range(n_rows):
        z = centre[2] - spec["bench_height_m"] / 2 + 3.5 + 4.0 * r
        off = np.radians(row_yaw_offsets_deg[r % len(row_yaw_offsets_deg)])
        view = -out * np.cos(off) + np.cross([0.0, 0.0, 1.0], -out) * -np.sin(off)
        yaw = float(np.degrees(np.arctan2(view[0], view[1])))
        reach = standoff_m / np.cos(off)
        pitch = -float(np.degrees(np.arctan2(z - target_z, reach)))
        cols = range(n_cols) if r % 2 == 0 else range(n_cols - 1, -1, -1)
        for c in cols:
            s = -half + 2 * half * c / max(n_cols - 1, 1)
            pos = centre + strike * s - view * reach
            pos[2] = z
            cams.append(SurveyCamera(f"IMG_{len(cams) + 1:04d}.JPG", tuple(pos.tolist()), yaw,
                                     pitch, 0.0, width, height, float(focal)))
    if up_row_pitch_deg is not None:
        view = -out
        yaw = float(np.degrees(np.arctan2(view[0], view[1])))
        for c in range(n_cols - 1, -1, -1) if n_rows % 2 else range(n_cols):
            s = -half + 2 * half * c / max(n_cols - 1, 1)
            pos = centre + strike * s - view * standoff_m
            pos[2] = centre[2] - spec["bench_height_m"] / 2 + 1.5
            cams.append(SurveyCamera(f"IMG_{len(cams) + 1:04d}.JPG", tuple(pos.tolist()), yaw,
                                     float(up_row_pitch_deg), 0.0, width, height, float(focal)))
    return cams


@dataclass
class RenderedSurvey:
    images_dir: Path
    truth_path: Path
    gcp_path: Path
    truth: dict


def render_survey(out_dir: str | Path, *, seed: int = 0, n_cols: int = 12, n_rows: int = 3,
                  width: int = 800, height: int = 600, gps_sigma_h_m: float = 1.0,
                  gps_sigma_v_m: float = 1.5, gimbal_sigma_deg: float = 0.3,
                  compass_sigma_deg: float = 3.0, n_gcps: int = 6, with_gps: bool = True,
                  span_m: float | None = None, scene_overrides: dict | None = None,
                  up_row_pitch_deg: float | None = None) -> RenderedSurvey:
    """Render a survey into `out_dir/images` with `truth.json` and `gcp.csv` beside it.

    GPS error is independent per photo, Gaussian, `gps_sigma_h_m` per horizontal axis and
    `gps_sigma_v_m` vertical (consumer GNSS without RTK); a flight-long bias is not modelled,
    which is what GCPs remove in a real survey. Gimbal pitch/roll carry `gimbal_sigma_deg`
    and yaw the compass error `compass_sigma_deg`.
    """
    from PIL import Image
    from pyproj import Transformer

    out_dir = Path(out_dir)
    images = out_dir / "images"
    images.mkdir(parents=True, exist_ok=True)
    overrides = {"n_benches": 1, "n_bushes": 0, "density_pts_m2": 700.0}
    overrides.update(scene_overrides or {})
    scene = generate_slope(random_spec(seed, **overrides))
    mesh = SlopeMesh(scene, seed=seed)
    cams = plan_facade_survey(scene, n_cols=n_cols, n_rows=n_rows, width=width, height=height,
                              up_row_pitch_deg=up_row_pitch_deg,
                              span_m=span_m)
    rng = np.random.default_rng(seed + 7001)
    to_geo = Transformer.from_crs(SCENE_CRS, "EPSG:4326", always_xy=True)
    origin = mesh.origin
    cam_truth = []
    for k, cam in enumerate(cams):
        img = render(mesh, cam, rng)
        real = np.asarray(cam.position) + origin
        noisy = real + rng.normal(size=3) * [gps_sigma_h_m, gps_sigma_h_m, gps_sigma_v_m]
        lon, lat = to_geo.transform(noisy[0], noisy[1])
        pitch = cam.pitch_deg + rng.normal(scale=gimbal_sigma_deg)
        roll = cam.roll_deg + rng.normal(scale=gimbal_sigma_deg)
        yaw = (cam.yaw_deg + rng.normal(scale=compass_sigma_deg) + 180) % 360 - 180
        focal_mm = cam.focal_px * SENSOR_WIDTH_MM / width
        stamp = f"2026:06:01 10:{k // 60:02d}:{k % 60:02d}"
        buf = io.BytesIO()
        kwargs = {}
        if with_gps:
            kwargs["exif"] = exif_bytes(lat, lon, float(noisy[2]), focal_mm=focal_mm,
                                        focal_35mm=cam.focal_px * 36.0 / width, timestamp=stamp)
        Image.fromarray(img).save(buf, format="JPEG", quality=93, **kwargs)
        data = insert_xmp(buf.getvalue(), dji_xmp(
            pitch=pitch, roll=roll, yaw=yaw, relative_altitude=float(cam.position[2]
                                                                     + rng.normal(scale=0.1)),
            absolute_altitude=float(noisy[2])))
        (images / cam.name).write_bytes(data)
        cam_truth.append({**asdict(cam), "position_real": real.tolist(),
                          "gps_real": noisy.tolist(),
                          "cam_from_world": world_from_camera(cam.yaw_deg, cam.pitch_deg,
                                                              cam.roll_deg).T.tolist()})
    gcp_rows = _gcp_observations(mesh, cams, n_gcps, rng)
    gcp_path = out_dir / "gcp.csv"
    with open(gcp_path, "w", encoding="utf-8") as fh:
        fh.write("name,easting,northing,elevation,image,x,y\n")
        for row in gcp_rows:
            fh.write(",".join(str(v) for v in row) + "\n")
    truth = {"crs": SCENE_CRS, "origin_local_to_real": origin.tolist(), "cameras": cam_truth,
             "sets": scene.truth["sets"], "face": scene.truth["face"], "seed": seed,
             "gps_sigma_h_m": gps_sigma_h_m, "gps_sigma_v_m": gps_sigma_v_m,
             "gimbal_sigma_deg": gimbal_sigma_deg, "mesh_triangles": int(len(mesh.triangles))}
    # the generator's own cloud of the same scene: a baseline for what the joint pipeline
    # reaches without photogrammetry in between
    write_las(out_dir / "scene.laz", scene.xyz, rgb=scene.rgb, classification=scene.cls,
              crs_wkt=SCENE_CRS)
    truth_path = out_dir / "truth.json"
    truth_path.write_text(json.dumps(truth, indent=1))
    return RenderedSurvey(images, truth_path, gcp_path, truth)


def _gcp_observations(mesh: SlopeMesh, cams: list[SurveyCamera], n_gcps: int,
                      rng: np.random.Generator) -> list[tuple]:
    """Targets on the rock and road with surveyed coordinates (2 cm RTK) and clicked pixels."""
    if n_gcps <= 0:
        return []
    v = mesh.vertices
    strike, down_dip = plane_basis(mesh.face_n)
    uv = np.column_stack([v @ strike, v @ -down_dip])
    lo, hi = np.percentile(uv, 10, axis=0), np.percentile(uv, 90, axis=0)
    targets = []
    for k in range(n_gcps):
        frac = np.array([(k % 3 + 0.5) / 3, 0.25 + 0.5 * ((k // 3) % 2)])
        goal = lo + frac * (hi - lo)
        targets.append(v[int(np.argmin(np.linalg.norm(uv - goal, axis=1)))])
    rows = []
    for g, p in enumerate(targets):
        surveyed = p + mesh.origin + rng.normal(scale=0.02, size=3)
        for cam in cams:
            c = np.asarray(cam.position)
            r_wc = world_from_camera(cam.yaw_deg, cam.pitch_deg, cam.roll_deg)
            pc = r_wc.T @ (p - c)
            if pc[2] <= 0:
                continue
            x = cam.focal_px * pc[0] / pc[2] + cam.width / 2 + rng.normal(scale=0.5)
            y = cam.focal_px * pc[1] / pc[2] + cam.height / 2 + rng.normal(scale=0.5)
            if not (20 <= x < cam.width - 20 and 20 <= y < cam.height - 20):
                continue
            d = (p - c) / np.linalg.norm(p - c)
            t = mesh.cast(c[None], d[None])["t_hit"][0]
            if abs(t - np.linalg.norm(p - c)) > 0.05:
                continue  # hidden behind rock
            rows.append((f"GCP{g + 1}", f"{surveyed[0]:.3f}", f"{surveyed[1]:.3f}",
                         f"{surveyed[2]:.3f}", cam.name, f"{x:.2f}", f"{y:.2f}"))
    return rows


def turn_photos_portrait(images: Path, out: Path) -> None:
    """The survey's photos as a camera rolled a quarter turn takes them (pixels turned by
    `np.rot90`, gimbal roll +90 deg, EXIF kept): neighbours side by side in the flight are
    then above and below each other in the photos, as in a nadir strip flown forward."""
    from PIL import Image

    from aras.photogrammetry.exif import read_photo_meta, survey_photo_pixels

    out.mkdir(parents=True)
    for src in sorted(Path(images).iterdir()):
        meta = read_photo_meta(src)  # its size checked, as any survey photo's
        with survey_photo_pixels(), Image.open(src) as im:
            exif, pixels = im.info["exif"], np.rot90(np.asarray(im))
        buf = io.BytesIO()
        Image.fromarray(np.ascontiguousarray(pixels)).save(buf, format="JPEG", quality=93,
                                                           exif=exif)
        (out / src.name).write_bytes(insert_xmp(buf.getvalue(), dji_xmp(
            pitch=meta.gimbal_pitch, roll=meta.gimbal_roll + 90.0, yaw=meta.gimbal_yaw,
            relative_altitude=meta.relative_altitude, absolute_altitude=meta.alt)))

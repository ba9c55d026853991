"""A synthetic jointed rock slope with exact ground truth.

The rock mass is cut into blocks by the joint planes of every set. Each block is excavated
back to a random depth behind the design face, so the exposed surface is made of block walls
(facets lying on joint planes) and blast-broken cuts (rough, not joints). The cloud is sampled
as rays cast into the face, so it is a height field over each bench face, like a drone survey.
Bench floors (planar and horizontal, not joints), debris at the toe and vegetation are added,
then photogrammetric noise and a density variation. Deterministic from the seed.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
from numpy.typing import NDArray

from aras.orientation import axial_mean, dip_and_direction, normal_from_dip, plane_basis, upward

# Class codes: the same as the evaluation scenes use, and the ones `aras extract` writes.
OTHER_ROCK, JOINT, VEGETATION, DEBRIS, FLOOR = 0, 1, 2, 3, 4
CLASS_NAMES = {OTHER_ROCK: "other_rock", JOINT: "joint", VEGETATION: "vegetation",
               DEBRIS: "debris", FLOOR: "road_bench"}
GENERATOR = "aras.synthetic.slope"  # named in every truth.json this module makes
SCENE_CRS = "EPSG:32611"  # WGS 84 / UTM 11N, the zone of the default origin (612000, 4212000)


@dataclass
class JointSetSpec:
    dip: float
    dip_direction: float
    kappa: float = 80.0
    spacing_mean_m: float = 1.5
    spacing_cv: float = 0.4
    persistence: float = 1.0


@dataclass
class SlopeSpec:
    sets: list[JointSetSpec]
    face_dip: float = 75.0
    face_dip_direction: float = 160.0
    width_m: float = 24.0
    bench_height_m: float = 8.0
    n_benches: int = 1
    bench_width_m: float = 5.0
    road_width_m: float = 6.0
    density_pts_m2: float = 600.0
    density_variation: float = 0.3
    noise_m: float = 0.005
    joint_roughness_m: float = 0.003
    rough_amp_m: float = 0.08
    protrusion_m: float = 0.8  # rock stands at most this far in front of the design face
    pluck_depth_m: float = 1.5  # and is excavated at most this far behind it
    stand_depth_m: tuple[float, float] = (-0.4, 0.8)  # a block stands if its centre is deeper
    rough_fraction: float = 0.35  # blocks broken through by the blast (rough, not joints)
    # survey views: (name, yaw deg, pitch deg (down), weight), like a photogrammetric flight
    views: tuple = (("front", 0.0, 0.0, 0.45), ("above", 0.0, 35.0, 0.2),
                    ("below", 0.0, -25.0, 0.08), ("left", 30.0, 10.0, 0.135),
                    ("right", -30.0, 10.0, 0.135))
    n_bushes: int = 3
    debris_height_m: float = 1.2
    origin: tuple[float, float, float] = (612000.0, 4212000.0, 1320.0)
    seed: int = 0
    bridge_cell_m: float = 2.0


@dataclass
class SyntheticScene:
    xyz: NDArray[np.float64]
    rgb: NDArray[np.uint16]
    cls: NDArray[np.int32]
    joint_id: NDArray[np.int32]
    set_id: NDArray[np.int32]
    truth: dict = field(default_factory=dict)


def random_spec(seed: int, n_sets: int | None = None, **overrides) -> SlopeSpec:
    """A varied scene for training and tests: set and face orientations drawn at random."""
    if seed < 0:  # numpy's generator refused it with a traceback
        from aras.errors import ParameterError

        raise ParameterError(f"the scene's seed must be 0 or more, not {seed}")
    rng = np.random.default_rng(seed)
    n_sets = int(rng.integers(3, 6)) if n_sets is None else n_sets
    face_dd = float(rng.uniform(0, 360))
    sets: list[JointSetSpec] = []
    normals: list[np.ndarray] = []
    while len(sets) < n_sets:
        if not sets and rng.random() < 0.5:
            dip = float(rng.uniform(2, 20))
        else:
            dip = float(rng.uniform(40, 89))
        dd = float(rng.uniform(0, 360))
        n = normal_from_dip(dip, dd)
        # keep sets apart and not parallel to the face, which would hide them
        if any(abs(n @ m) > np.cos(np.radians(30)) for m in normals):
            continue
        sets.append(JointSetSpec(dip, dd, kappa=float(rng.uniform(40, 150)),
                                 spacing_mean_m=float(rng.uniform(0.9, 2.2)),
                                 persistence=float(rng.choice([1.0, 0.8, 0.6]))))
        normals.append(n)
    spec = SlopeSpec(sets=sets, face_dip=float(rng.uniform(60, 85)), face_dip_direction=face_dd,
                     noise_m=float(rng.uniform(0.002, 0.012)), seed=seed,
                     n_bushes=int(rng.integers(1, 6)), n_benches=int(rng.integers(1, 3)))
    for k, v in overrides.items():
        setattr(spec, k, v)
    return spec


def _fisher_sample(mean: np.ndarray, kappa: float, n: int, rng: np.random.Generator) -> np.ndarray:
    u = rng.random(n)
    w = 1.0 + np.log(u + (1.0 - u) * np.exp(-2.0 * kappa)) / kappa
    phi = rng.uniform(0, 2 * np.pi, n)
    r = np.sqrt(np.clip(1 - w * w, 0, None))
    e1, e2 = plane_basis(mean)
    return (w[:, None] * mean + (r * np.cos(phi))[:, None] * e1
            + (r * np.sin(phi))[:, None] * e2)


def _hash_uniform(keys: np.ndarray) -> np.ndarray:
    """splitmix64 of integer keys mapped to [0, 1): a random value that is a function of a key."""
    z = keys.astype(np.uint64) + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return (z >> np.uint64(11)).astype(np.float64) / float(1 << 53)


class _WaveField:
    """A smooth random scalar field in 3D: a sum of sines over a band of wavelengths."""

    def __init__(self, rng: np.random.Generator, amp: float, wl: tuple[float, float], n: int = 12):
        wavelengths = np.exp(rng.uniform(np.log(wl[0]), np.log(wl[1]), n))
        dirs = rng.normal(size=(n, 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        self.k = dirs * (2 * np.pi / wavelengths)[:, None]
        self.phase = rng.uniform(0, 2 * np.pi, n)
        weights = wavelengths**0.8
        self.a = amp * weights / np.sqrt((weights**2).sum() / 2)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return np.sin(x @ self.k.T + self.phase) @ self.a


def generate_slope(spec: SlopeSpec, chunk: int = 40000, *, joint_areas: bool = True
                   ) -> SyntheticScene:
    """The scene of `spec`. `joint_areas` False leaves the truth joints' `area_m2` None: the
    outlines are a third of a scene's time, and a training set reads only the labels."""
    rng = np.random.default_rng(spec.seed)
    face_n = normal_from_dip(spec.face_dip, spec.face_dip_direction)
    strike, down_dip = plane_basis(face_n)
    up_face = -down_dip
    horiz_out = np.array([face_n[0], face_n[1], 0.0])
    horiz_out /= np.linalg.norm(horiz_out)
    face_len = spec.bench_height_m / np.sin(np.radians(spec.face_dip))
    run = spec.bench_height_m / np.tan(np.radians(spec.face_dip))
    toes = [b * spec.bench_height_m * np.array([0, 0, 1.0])
            - b * (spec.bench_width_m + run) * horiz_out for b in range(spec.n_benches)]
    centre = (toes[0] + toes[-1]) / 2 + strike * spec.width_m / 2 + up_face * face_len / 2
    extent = np.hypot(spec.width_m, spec.n_benches * (face_len + spec.bench_width_m)) + 6.0

    # --- joint planes -------------------------------------------------------------------
    plane_n, plane_d, plane_set, plane_offset = [], [], [], []
    for s, js in enumerate(spec.sets):
        mean = normal_from_dip(js.dip, js.dip_direction)
        sigma = np.sqrt(np.log(1 + js.spacing_cv**2))
        mu = np.log(js.spacing_mean_m) - sigma**2 / 2
        t = -extent / 2 + rng.uniform(0, js.spacing_mean_m)
        offsets = []
        while t < extent / 2:
            offsets.append(t)
            t += max(rng.lognormal(mu, sigma), 0.1)
        offsets = np.array(offsets)
        normals = _fisher_sample(mean, js.kappa, len(offsets), rng)
        points = centre + offsets[:, None] * mean
        plane_n.append(normals)
        plane_d.append(-np.sum(normals * points, axis=1))
        plane_set.append(np.full(len(offsets), s))
        plane_offset.append(offsets)
    pn = np.vstack(plane_n)
    pd = np.concatenate(plane_d)
    pset = np.concatenate(plane_set)
    poffset = np.concatenate(plane_offset)
    persistence = np.array([spec.sets[s].persistence for s in pset])
    basis = np.array([np.vstack(plane_basis(n)) for n in pn])  # (P, 2, 3)

    cut_field = _WaveField(rng, spec.rough_amp_m, (0.08, 2.5))
    joint_field = _WaveField(rng, spec.joint_roughness_m, (0.05, 1.0))
    density_field = _WaveField(rng, 1.0, (3.0, 12.0), n=6)
    order_sets = [np.sort(poffset[pset == k]) for k in range(len(spec.sets))]
    means = np.array([normal_from_dip(js.dip, js.dip_direction) for js in spec.sets])
    mass = _RockMass(pn, pd, pset, basis, persistence, order_sets, means, centre, spec,
                     np.uint64(spec.seed * 1000003 + 17))

    xyz_parts, cls_parts, jid_parts = [], [], []
    step = 1.0 / np.sqrt(spec.density_pts_m2)
    total_weight = sum(w for _, _, _, w in spec.views)
    az0 = np.arctan2(-face_n[0], -face_n[1])
    el0 = np.arcsin(-face_n[2])
    for toe in toes:
        nu, nv = int(spec.width_m / step), int(face_len / step)
        uu, vv = np.meshgrid((np.arange(nu) + 0.5) * step, (np.arange(nv) + 0.5) * step)
        for _, yaw, pitch, weight in spec.views:
            az, el = az0 + np.radians(yaw), el0 - np.radians(pitch)
            direction = np.array([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)])
            rate = float(-face_n @ direction)
            if rate < 0.2:
                continue
            take = rng.random(uu.size) < weight / total_weight
            u = uu.ravel()[take] + rng.uniform(-0.5, 0.5, take.sum()) * step
            v = vv.ravel()[take] + rng.uniform(-0.5, 0.5, take.sum()) * step
            on_face = toe + u[:, None] * strike + v[:, None] * up_face
            origins = on_face - direction * (spec.protrusion_m + 0.5) / rate
            origins = origins[_density_keep(on_face, density_field, spec.density_variation, rng)]
            for start in range(0, len(origins), chunk):
                pts, jid = mass.cast(origins[start:start + chunk], direction, face_n, toe,
                                     cut_field)
                xyz_parts.append(pts)
                jid_parts.append(jid)
                cls_parts.append(np.where(jid >= 0, JOINT, OTHER_ROCK))
    xyz = np.vstack(xyz_parts)
    jid = np.concatenate(jid_parts)
    cls = np.concatenate(cls_parts).astype(np.int32)
    on_joint = jid >= 0
    xyz[on_joint] += pn[jid[on_joint]] * joint_field(xyz[on_joint])[:, None]

    # --- floors: the road at the toe, bench floors, the top --------------------------------
    floors = []
    for b in range(spec.n_benches + 1):
        z = b * spec.bench_height_m
        width = spec.road_width_m if b == 0 else spec.bench_width_m
        if b == 0:
            inner = toes[0]
        elif b < spec.n_benches:
            inner = toes[b]
        else:
            inner = toes[-1] + up_face * face_len - horiz_out * spec.bench_width_m
        inner = inner.copy()
        inner[2] = z
        floors.append((inner, width))
    floor_pts = []
    for inner, width in floors:
        nu, nw = int(spec.width_m / step), int(width / step)
        uu, ww = np.meshgrid((np.arange(nu) + 0.5) * step, (np.arange(nw) + 0.5) * step)
        p = inner + uu.ravel()[:, None] * strike + ww.ravel()[:, None] * horiz_out
        p[:, :2] += rng.uniform(-0.5, 0.5, (len(p), 2)) * step
        p[:, 2] += 0.01 * cut_field(p * 3.0) / max(spec.rough_amp_m, 1e-6) * 0.2
        floor_pts.append(p[_density_keep(p, density_field, spec.density_variation, rng)])
    floor_xyz = np.vstack(floor_pts)

    # --- debris at the toe: a lens-shaped heap over the road --------------------------------
    heap_u0 = rng.uniform(0.2, 0.5) * spec.width_m
    heap_len = rng.uniform(0.3, 0.5) * spec.width_m
    heap_w = 0.6 * spec.road_width_m

    def heap_height(p: np.ndarray) -> np.ndarray:
        rel = p - toes[0]
        a = (rel @ strike - heap_u0 - heap_len / 2) / (heap_len / 2)
        w = (rel @ horiz_out) / heap_w
        return spec.debris_height_m * np.clip(1 - a**2 - w**2, 0, None)

    fh = heap_height(floor_xyz)
    fh[(np.abs(floor_xyz[:, 2] - toes[0][2]) > 0.5) | ((floor_xyz - toes[0]) @ horiz_out < 0)] = 0
    debris_xyz = floor_xyz[fh > 0.02].copy()
    debris_xyz[:, 2] += fh[fh > 0.02] + np.abs(cut_field(debris_xyz * 4.0)) * 0.5
    floor_xyz = floor_xyz[fh <= 0.02]
    # rock hidden behind the heap
    rock_h = heap_height(xyz)
    hidden = (xyz[:, 2] - toes[0][2]) < rock_h
    xyz, cls, jid = xyz[~hidden], cls[~hidden], jid[~hidden]

    # --- vegetation: bushes on the face and floors ------------------------------------------
    veg = []
    for _ in range(spec.n_bushes):
        c = xyz[rng.integers(len(xyz))] + face_n * 0.2
        r = rng.uniform(0.3, 0.8)
        n_pts = int(spec.density_pts_m2 * 4 * r * r * rng.uniform(1.5, 3.0))
        d = rng.normal(size=(n_pts, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        veg.append(c + d * (r * rng.random(n_pts) ** 0.3)[:, None])
        inside = np.linalg.norm(xyz - c, axis=1) < r
        xyz, cls, jid = xyz[~inside], cls[~inside], jid[~inside]
        inside_f = np.linalg.norm(floor_xyz - c, axis=1) < r
        floor_xyz = floor_xyz[~inside_f]
    veg_xyz = np.vstack(veg) if veg else np.empty((0, 3))

    all_xyz = np.vstack([xyz, floor_xyz, debris_xyz, veg_xyz])
    all_cls = np.concatenate([cls, np.full(len(floor_xyz), FLOOR), np.full(len(debris_xyz), DEBRIS),
                              np.full(len(veg_xyz), VEGETATION)]).astype(np.int32)
    all_jid = np.concatenate([jid, np.full(len(all_xyz) - len(jid), -1)]).astype(np.int32)
    all_xyz = all_xyz + rng.normal(scale=spec.noise_m, size=all_xyz.shape)
    order = rng.permutation(len(all_xyz))
    all_xyz, all_cls, all_jid = all_xyz[order], all_cls[order], all_jid[order]
    all_set = np.where(all_jid >= 0, pset[np.maximum(all_jid, 0)], -1).astype(np.int32)
    rgb = _colours(all_xyz, all_cls, rng)

    origin = np.asarray(spec.origin, dtype=np.float64)
    truth = _truth(spec, pn, pd, pset, poffset, all_xyz, all_jid, face_n, centre, origin,
                   joint_areas)
    truth["class_counts"] = {CLASS_NAMES[c]: int(n)
                             for c, n in enumerate(np.bincount(all_cls, minlength=5))}
    return SyntheticScene(all_xyz + origin, rgb, all_cls, all_jid, all_set, truth)


def _density_keep(p: np.ndarray, fld: _WaveField, variation: float,
                  rng: np.random.Generator) -> np.ndarray:
    keep_prob = 1.0 - variation * (0.5 + 0.5 * np.tanh(fld(p)))
    return rng.random(len(p)) < keep_prob


@dataclass
class _RockMass:
    """Joint planes and the blocks between them; a block's fate is a function of the block.

    A block is identified by how many planes of each set lie below it. Its centre is where
    the mid-planes of its intervals meet; it stands when that centre lies deeper behind the
    design face than a threshold of its own, so every view of the scene sees one solid.
    """

    pn: np.ndarray
    pd: np.ndarray
    pset: np.ndarray
    basis: np.ndarray
    persistence: np.ndarray
    offsets: list[np.ndarray]  # sorted plane offsets per set, along the set mean
    set_means: np.ndarray
    centre: np.ndarray
    spec: SlopeSpec
    seed_key: np.uint64

    def cast(self, o: np.ndarray, direction: np.ndarray, face_n: np.ndarray, toe: np.ndarray,
             cut_field: _WaveField) -> tuple[np.ndarray, np.ndarray]:
        """First surface point along each ray and the joint plane it lies on (-1: broken rock)."""
        spec, n_sets = self.spec, len(self.offsets)
        rate = float(-face_n @ direction)  # depth gained per metre along the ray
        depth0 = -(o - toe) @ face_n  # (R,)
        max_t = (spec.pluck_depth_m + spec.protrusion_m + 1.0) / rate
        denom = self.pn @ direction
        value0 = o @ self.pn.T + self.pd
        with np.errstate(divide="ignore"):
            t = -value0 / denom
        valid = (t > 0) & (t < max_t)
        t = np.where(valid, t, np.inf)
        order = np.argsort(t, axis=1)
        ts = np.take_along_axis(t, order, axis=1)
        n_cross = int(np.isfinite(ts).sum(axis=1).max()) if len(ts) else 0
        order, ts = order[:, :n_cross], ts[:, :n_cross]
        onehot = np.eye(n_sets, dtype=np.int64)[self.pset]
        counts0 = (value0 > 0).astype(np.int64) @ onehot
        toggle = np.where(np.isfinite(ts), np.sign(denom[order]).astype(np.int64), 0)
        counts = np.concatenate([counts0[:, None, :], counts0[:, None, :]
                                 + np.cumsum(onehot[order] * toggle[:, :, None], axis=1)], axis=1)
        primes = np.array([73856093, 19349663, 83492791, 2654435761, 97531, 31337],
                          dtype=np.uint64)[:n_sets]
        keys = (counts.astype(np.uint64) * primes).sum(axis=2) ^ self.seed_key
        # block centres: where the mid-planes of the block's interval in each set meet
        mids = np.stack([_interval_mid(self.offsets[k], counts[:, :, k]) for k in range(n_sets)],
                        axis=2)
        centres = self.centre + mids @ np.linalg.pinv(self.set_means).T
        centre_depth = -(centres - toe) @ face_n
        threshold = spec.stand_depth_m[0] + _hash_uniform(keys) * np.ptp(spec.stand_depth_m)
        standing = centre_depth >= threshold
        broken = _hash_uniform(keys ^ np.uint64(0x5DEECE66D)) < spec.rough_fraction
        cut_depth = centre_depth + (_hash_uniform(keys ^ np.uint64(0xB5297A4D)) - 0.5)
        t_start = np.concatenate([np.zeros((len(o), 1)), ts], axis=1)
        t_end = np.concatenate([ts, np.full((len(o), 1), np.inf)], axis=1)
        front = (-spec.protrusion_m - depth0) / rate  # where the ray crosses the front cap
        t_enter = np.maximum(t_start, front[:, None])
        t_cut = np.where(broken, np.maximum(t_enter, (cut_depth - depth0[:, None]) / rate), t_enter)
        hits = standing & (t_cut < t_end) & (t_start < max_t)
        any_hit = hits.any(axis=1)
        first = np.argmax(hits, axis=1)
        rows = np.arange(len(o))
        t_hit = np.where(any_hit, t_cut[rows, first], max_t)
        on_wall = any_hit & (first > 0) & (t_hit <= t_start[rows, first])
        wall = order[rows, np.maximum(first - 1, 0)]
        on_wall &= self._persists(o + t_hit[:, None] * direction, wall)
        jid = np.where(on_wall, wall, -1)
        pts = o + t_hit[:, None] * direction
        rough = ~on_wall
        pts[rough] += direction * cut_field(pts[rough])[:, None]
        return pts, jid


    def _persists(self, points: np.ndarray, plane: np.ndarray) -> np.ndarray:
        """Whether the joint exists at these points of its plane, or a rock bridge broke there.

        Blocks are cut by whole planes, so every view sees the same solid; a wall that falls on
        a rock bridge of its plane is broken rock, not a joint surface.
        """
        keep = self.persistence[plane]
        if np.all(keep >= 1.0):
            return np.ones(len(points), dtype=bool)
        a = np.einsum("rk,rk->r", points, self.basis[plane, 0])
        c = np.einsum("rk,rk->r", points, self.basis[plane, 1])
        cell = (np.floor(a / self.spec.bridge_cell_m).astype(np.int64) * 1000003
                + np.floor(c / self.spec.bridge_cell_m).astype(np.int64) * 7919 + plane * 104729)
        return _hash_uniform(cell.astype(np.uint64) ^ self.seed_key) < keep


def _interval_mid(offsets: np.ndarray, count: np.ndarray) -> np.ndarray:
    """Middle of the interval between the count-th and the next plane of one set."""
    gap = np.diff(offsets).mean() if len(offsets) > 1 else 1.0
    padded = np.concatenate([[offsets[0] - gap], offsets, [offsets[-1] + gap]])
    c = np.clip(count, 0, len(offsets))
    return (padded[c] + padded[c + 1]) / 2


def _colours(xyz: np.ndarray, cls: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    base = {OTHER_ROCK: (120, 112, 104), JOINT: (128, 118, 100), VEGETATION: (60, 110, 45),
            DEBRIS: (140, 128, 110), FLOOR: (150, 138, 118)}
    rgb = np.array([base[c] for c in range(5)], dtype=np.float64)[cls]
    rgb += rng.normal(scale=12.0, size=rgb.shape)
    veg = cls == VEGETATION  # leaves shade into branches and dry or shaded leaves
    rgb[veg] += rng.beta(2.0, 2.0, veg.sum())[:, None] * (np.array([100, 90, 72.0])
                                                          - base[VEGETATION])
    return (np.clip(rgb, 0, 255) * 257).astype(np.uint16)


def _truth(spec, pn, pd, pset, poffset, xyz, jid, face_n, centre, origin,
           joint_areas: bool = True) -> dict:
    from aras.persistence import PersistenceParams, measure_outline  # it imports the pipeline

    n_up, d_up = upward(pn, pd)
    counts = np.bincount(jid[jid >= 0], minlength=len(pn))
    min_points = 30
    joints = []
    outline = PersistenceParams()
    for k in np.flatnonzero(counts >= min_points):
        pts = xyz[jid == k]
        # the area its exposed points cover on its plane, as persistence measures it: the
        # points per m^2 of a frontal view (the face's density over the incidence) was 0.5 to
        # 4.6 times it, most for walls seen edge-on and where the density varies
        area = measure_outline(pts, n_up[k], outline).area_m2 if joint_areas else None
        dip, dd = dip_and_direction(n_up[k])
        joints.append({
            "joint_id": int(k), "set_id": int(pset[k]), "normal": n_up[k].tolist(),
            "d": float(d_up[k] - n_up[k] @ origin), "d_local": float(d_up[k]),
            "dip": float(dip), "dip_direction": float(dd), "n_points": int(counts[k]),
            "area_m2": None if area is None else float(area),
            "centroid": (pts.mean(axis=0) + origin).tolist(),
        })
    sets = []
    for s, js in enumerate(spec.sets):
        gen = normal_from_dip(js.dip, js.dip_direction)
        members = [j for j in joints if j["set_id"] == s]
        offs = np.sort(poffset[pset == s])
        exposed = np.sort([poffset[j["joint_id"]] for j in members])
        if members:
            nrm = np.array([j["normal"] for j in members])
            w = np.array([j["n_points"] for j in members], dtype=float)
            exposed_mean = axial_mean(nrm, w)
            plain_mean = axial_mean(nrm)
        else:
            exposed_mean = plain_mean = gen
        dip, dd = dip_and_direction(exposed_mean)
        sets.append({
            "set_id": s, "dip": float(dip), "dip_direction": float(dd),
            "normal": exposed_mean.tolist(), "normal_generating": gen.tolist(),
            "normal_exposed_planes_mean": plain_mean.tolist(), "kappa": js.kappa,
            "spacing_mean_m": float(np.diff(offs).mean()) if len(offs) > 1 else None,
            "spacing_exposed_mean_m": float(np.diff(exposed).mean()) if len(exposed) > 1 else None,
            "n_exposed_joints": len(members), "persistence": js.persistence,
        })
    return {
        "generator": GENERATOR, "crs": SCENE_CRS, "spec": asdict(spec),
        "conventions": "x=East, y=North, z=Up; upward normals; n . X + d = 0 in real coordinates",
        "origin_local_to_real": origin.tolist(), "n_points": int(len(xyz)),
        "spacing_reference_point": (centre + origin).tolist(),
        "face": {"dip": spec.face_dip, "dip_direction": spec.face_dip_direction,
                 "normal": face_n.tolist()},
        "sets": sets, "joints": joints, "min_joint_points": min_points,
    }

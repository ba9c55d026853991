"""Joint roughness from the cloud: Z2 and JRC (Tse and Cruden 1979) along dip and strike.

Each joint's points are taken into plane coordinates (u along strike, v down dip, w off the
fitted plane). A profile is a strip `strip_m` wide; along it the heights w are averaged in
cells `sample_m` long (the stated sampling interval), each profile is detrended (its own
least-squares line removed, so residual tilt and joint-scale waviness do not count), and
Z2 = sqrt(mean((dz/dx)^2)) over all steps between neighbouring cells of all profiles.

Point noise is the confounder: it adds var_a/m_a + var_b/m_b to each squared step (cell means
of m points with within-cell variance var). That noise term is estimated from the cells
themselves and subtracted from the mean squared step before the square root; the raw value
is kept beside it. The rms height gets the same correction, less the share of each cell's
noise that the profile's fitted line absorbed (its leverage h: E[resid^2] = var/m (1 - h)),
which a plain subtraction took twice and so read a rough surface smoother than it is.

The asperity amplitude `asperity_ptv_m` is the peak-to-valley of the sinusoid with that
noise-corrected rms height, 2 sqrt(2) rms, not the extremes of the profile: the extremes are
what noise inflates most (the range of n noisy cell means grows like 2 sqrt(2 ln n) times
their noise: 18 mm on a flat joint with 8 mm of point noise at 300 points per m^2) and no
estimate of the noise corrects an extreme, while the noise's share of the mean square is
known, cell by cell. For a wavy joint it is the wave's peak-to-valley; a rough surface whose
heights are not sinusoidal has taller single asperities than this (about 4 rms over 30 cells
of a Gaussian surface).

JRC = 32.2 + 32.47 log10(Z2), reported within Barton's 0 to 20 range. The formula is
calibrated on Barton's profiles sampled every 1.27 mm (0.05 in, `TSE_CRUDEN_SAMPLE_M`); Z2
falls as the sampling interval grows, so at cloud scale (0.1 m) Z2 is far below the formula's
range (Z2 < `Z2_FLOOR`, JRC 0) even on a rough joint: JRC 0 there is not "smooth planar". The
set table counts such joints (`n_jrc_floor`) and the ISRM summary says so.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from aras.grouping import members_of
from aras.orientation import plane_basis
from aras.persistence import joint_arrays
from aras.pipeline import has_north, mark_not_georeferenced
from aras.tables import typed_frame

JOINT_COLUMNS = ["joint_id", "set_id", "n_points", "sample_m", "n_profiles_dip", "n_profiles_strike",
                 "z2_dip", "z2_strike", "jrc_dip", "jrc_strike", "z2_dip_raw", "z2_strike_raw",
                 "asperity_rms_m", "asperity_ptv_m", "noise_m"]
SET_COLUMNS = ["set_id", "n_joints", "z2_dip_median", "z2_strike_median", "jrc_dip_median",
               "jrc_strike_median", "jrc_median", "jrc_p25", "jrc_p75", "n_jrc_floor",
               "asperity_rms_median_m", "asperity_ptv_median_m", "noise_median_m"]
TSE_CRUDEN_SAMPLE_M = 0.00127  # the sampling interval the JRC formula was fitted at (0.05 in)
Z2_FLOOR = 10.0 ** (-32.2 / 32.47)  # below this Z2 the formula gives JRC < 0, reported as 0
SINE_PTV_PER_RMS = 2.0 * np.sqrt(2.0)  # peak-to-valley of a sinusoid of unit rms


@dataclass
class RoughnessParams:
    """Sampling of the profiles; recorded with the results."""

    sample_m: float = 0.1  # sampling interval along a profile
    strip_m: float = 0.0  # profile width across; 0: the sampling interval
    min_cell_points: int = 2  # a cell needs 2 points for its own noise estimate
    min_profile_cells: int = 5
    noise_correction: bool = True

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class Roughness:
    joints: pd.DataFrame  # JOINT_COLUMNS
    sets: pd.DataFrame  # SET_COLUMNS


def jrc_from_z2(z2: NDArray | float) -> NDArray:
    """Tse and Cruden: JRC = 32.2 + 32.47 log10(Z2), held within 0..20 (Barton's scale): 0 for
    any Z2 below `Z2_FLOOR`."""
    z = np.asarray(z2, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        jrc = 32.2 + 32.47 * np.log10(z)
    return np.where(np.isfinite(z), np.clip(np.nan_to_num(jrc, nan=0.0, neginf=0.0), 0.0, 20.0),
                    np.nan)


@dataclass
class ProfileStats:
    z2: float
    z2_raw: float
    n_profiles: int
    rms: float  # noise-corrected rms height of the detrended profiles
    ptv: float  # peak-to-valley of the sinusoid of that rms (module docstring)
    noise_var: float  # mean within-cell variance


NO_PROFILE = ProfileStats(np.nan, np.nan, 0, np.nan, np.nan, np.nan)


@dataclass
class _Cells:
    """The cells of the profiles long enough to measure, in profile then cell order."""

    profile: NDArray  # 0..P-1
    cell: NDArray  # position along the profile, in cells (float)
    mean: NDArray
    var: NDArray  # within-cell variance of the heights
    count: NDArray


def _cells(along: NDArray, across: NDArray, w: NDArray, params: RoughnessParams) -> _Cells | None:
    """Cell means and within-cell variances of heights `w`, profiles along `along`."""
    strip = params.strip_m or params.sample_m
    prof = np.floor((across - across.min()) / strip).astype(np.int64)
    cell = np.floor((along - along.min()) / params.sample_m).astype(np.int64)
    span = int(cell.max()) + 2
    keys, inv, count = np.unique(prof * span + cell, return_inverse=True, return_counts=True)
    s1, s2 = np.bincount(inv, weights=w), np.bincount(inv, weights=w * w)
    mean = s1 / count
    var = np.maximum((s2 - count * mean**2) / np.maximum(count - 1, 1), 0.0)
    ok = count >= params.min_cell_points
    keys, mean, var, count = keys[ok], mean[ok], var[ok], count[ok]
    _, p_dense, p_cells = np.unique(keys // span, return_inverse=True, return_counts=True)
    good = p_cells[p_dense] >= params.min_profile_cells
    if not good.any():
        return None
    profile = np.unique(p_dense[good], return_inverse=True)[1]
    return _Cells(profile, (keys[good] % span).astype(float), mean[good], var[good], count[good])


def _detrend(c: _Cells) -> tuple[NDArray, NDArray]:
    """Each profile's cell means less its least-squares line, and each cell's leverage in
    that fit (1/n + (x - mean x)^2 / Sxx), vectorised by bincount."""
    p, x = c.profile, c.cell
    n = np.bincount(p).astype(float)
    sx, sy = np.bincount(p, weights=x), np.bincount(p, weights=c.mean)
    sxx, sxy = np.bincount(p, weights=x**2), np.bincount(p, weights=x * c.mean)
    sxx_c = sxx - sx**2 / n  # > 0: a profile has min_profile_cells (>= 3, validated) cells
    slope = (sxy - sx * sy / n) / sxx_c
    icpt = (sy - slope * sx) / n
    resid = c.mean - (icpt[p] + slope[p] * x)
    leverage = 1.0 / n[p] + (x - sx[p] / n[p]) ** 2 / sxx_c[p]
    return resid, leverage


def profile_stats(along: NDArray, across: NDArray, w: NDArray, params: RoughnessParams) -> ProfileStats:
    """Z2, rms height and asperity amplitude of profiles running along `along`, stacked
    across `across`, with heights `w`; point noise removed (module docstring)."""
    dx = params.sample_m
    if len(w) < params.min_profile_cells * params.min_cell_points:
        return NO_PROFILE
    c = _cells(along, across, w, params)
    if c is None:
        return NO_PROFILE
    resid, leverage = _detrend(c)
    # steps between neighbouring cells of one profile (sorted: profile, then cell)
    step = (c.profile[1:] == c.profile[:-1]) & (np.diff(c.cell) == 1)
    if not step.any():
        return NO_PROFILE
    noise = c.var / c.count  # the noise variance of each cell mean
    raw = float(np.mean(np.diff(resid)[step] ** 2))
    rms2 = float(np.mean(resid**2))
    if params.noise_correction:
        corrected = max(raw - float(np.mean(noise[1:][step] + noise[:-1][step])), 0.0)
        rms2 -= float(np.mean(noise * (1.0 - leverage)))
    else:
        corrected = raw
    rms = float(np.sqrt(max(rms2, 0.0)))
    return ProfileStats(float(np.sqrt(corrected)) / dx, float(np.sqrt(raw)) / dx,
                        int(c.profile.max() + 1), rms, SINE_PTV_PER_RMS * rms,
                        float(np.mean(c.var)))


def joint_roughness(points: NDArray, normal: NDArray, d: float, params: RoughnessParams) -> dict:
    """Z2, JRC and asperity amplitude of one joint, along dip and along strike."""
    strike, dip_vec = plane_basis(normal)
    u, v, w = points @ strike, points @ dip_vec, points @ normal + d
    along_dip = profile_stats(v, u, w, params)
    along_strike = profile_stats(u, v, w, params)
    return {
        "n_points": len(points), "sample_m": params.sample_m,
        "n_profiles_dip": along_dip.n_profiles, "n_profiles_strike": along_strike.n_profiles,
        "z2_dip": along_dip.z2, "z2_strike": along_strike.z2,
        "jrc_dip": float(jrc_from_z2(along_dip.z2)), "jrc_strike": float(jrc_from_z2(along_strike.z2)),
        "z2_dip_raw": along_dip.z2_raw, "z2_strike_raw": along_strike.z2_raw,
        # a wave along one direction is flat along the other: the larger is the amplitude
        "asperity_rms_m": float(np.nanmax([along_dip.rms, along_strike.rms]))
        if np.isfinite([along_dip.rms, along_strike.rms]).any() else np.nan,
        "asperity_ptv_m": float(np.nanmax([along_dip.ptv, along_strike.ptv]))
        if np.isfinite([along_dip.ptv, along_strike.ptv]).any() else np.nan,
        "noise_m": float(np.sqrt(np.nanmean([along_dip.noise_var, along_strike.noise_var])))
        if np.isfinite([along_dip.noise_var, along_strike.noise_var]).any() else np.nan,
    }


def measure_roughness(xyz: NDArray, point_joint: NDArray, joints: pd.DataFrame,
                      origin: NDArray | None = None,
                      params: RoughnessParams | None = None) -> Roughness:
    """Roughness of every joint of the joints table, and its statistics per set."""
    params = params or RoughnessParams()
    origin = np.floor(xyz.min(axis=0)) if origin is None else np.asarray(origin, dtype=float)
    normals, d_local, _ = joint_arrays(joints, origin)
    members = members_of(point_joint, len(joints))
    rows = []
    for j, idx in enumerate(members):
        row = joint_roughness(xyz[idx] - origin, normals[j], d_local[j], params)
        rows.append({"joint_id": int(joints["joint_id"].iloc[j]),
                     "set_id": int(joints["set_id"].iloc[j]), **row})
    table = typed_frame(rows, JOINT_COLUMNS, {c: "int64" for c in (
        "joint_id", "set_id", "n_points", "n_profiles_dip", "n_profiles_strike")})
    sets = set_statistics(table)
    if not has_north(joints):
        mark_not_georeferenced(table, sets)
    return Roughness(table, sets)


def at_jrc_floor(table: pd.DataFrame) -> pd.Series:
    """Joints whose Z2 along dip or strike is below the formula's range (JRC clipped to 0)."""
    return (table["z2_dip"] < Z2_FLOOR) | (table["z2_strike"] < Z2_FLOOR)


def set_statistics(table: pd.DataFrame) -> pd.DataFrame:
    """Median roughness per set (joints with measurable profiles only), and how many of its
    joints have a JRC at the formula's floor (`n_jrc_floor`: their JRC 0 says only that Z2 is
    below the formula's range, which at cloud scale every joint's may be)."""
    rows = []
    for s, g in table[table["set_id"] >= 0].groupby("set_id"):
        jrc = np.concatenate([g["jrc_dip"].dropna(), g["jrc_strike"].dropna()])
        if not len(jrc):
            continue
        rows.append({
            "set_id": int(s), "n_joints": int((g["z2_dip"].notna() | g["z2_strike"].notna()).sum()),
            "z2_dip_median": g["z2_dip"].median(), "z2_strike_median": g["z2_strike"].median(),
            "jrc_dip_median": g["jrc_dip"].median(), "jrc_strike_median": g["jrc_strike"].median(),
            "jrc_median": float(np.median(jrc)), "jrc_p25": float(np.percentile(jrc, 25)),
            "jrc_p75": float(np.percentile(jrc, 75)), "n_jrc_floor": int(at_jrc_floor(g).sum()),
            "asperity_rms_median_m": g["asperity_rms_m"].median(),
            "asperity_ptv_median_m": g["asperity_ptv_m"].median(),
            "noise_median_m": g["noise_m"].median(),
        })
    return typed_frame(rows, SET_COLUMNS, {"set_id": "int32", "n_joints": "int64",
                                           "n_jrc_floor": "int64"})

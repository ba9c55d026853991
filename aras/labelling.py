"""Labellers: the slot that decides, per analysis point, joint or not.

A labeller is any callable `(xyz, features) -> LabelResult`. The geometric labeller below
needs no training; the PointNet labeller (aras.pointnet) fills the same slot.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from aras.features import Features
from aras.synthetic.slope import JOINT, OTHER_ROCK, VEGETATION


@dataclass
class LabelResult:
    cls: NDArray[np.int32]  # class codes of aras.synthetic.slope (JOINT, OTHER_ROCK, ...)
    labeller: str  # name and version, recorded with every survey it labels
    in_bush: NDArray[np.bool_] | None = None  # `GreenVegetation.in_bush`, with colour
    labeller_sha256: str | None = None  # of the weights (`aras.fingerprint`); None: none

    @property
    def is_joint(self) -> NDArray[np.bool_]:
        return self.cls == JOINT


class Labeller(Protocol):
    name: str

    def __call__(self, xyz: NDArray[np.float64], features: Features) -> LabelResult: ...


@dataclass
class GeometricLabeller:
    """Joint points lie on surfaces that are planar at two scales with one normal.

    Thresholds adapt to the cloud: the curvature of its flattest surfaces (a low percentile)
    measures the noise, and a point counts as planar up to `noise_factor` times that.
    (Green vegetation is marked for every labeller by `label_voxels`.)
    """

    noise_factor: float = 2.6
    min_curvature: float = 0.012
    max_curvature: float = 0.05
    min_agreement_deg: float = 15.0
    name: str = "geometric-v2"

    def curvature_threshold(self, features: Features) -> float:
        floor = float(np.percentile(features.curv_small, 10))
        return float(np.clip(self.noise_factor * floor, self.min_curvature, self.max_curvature))

    def __call__(self, xyz: NDArray[np.float64], features: Features) -> LabelResult:
        threshold = self.curvature_threshold(features)
        planar = (features.curv_small < threshold) & (features.curv_large < 2.0 * threshold)
        agree = features.normal_agreement > np.cos(np.radians(self.min_agreement_deg))
        cls = np.where(planar & agree, JOINT, OTHER_ROCK).astype(np.int32)
        return LabelResult(cls, self.name)


@dataclass
class GreenVegetation:
    """Vegetation by colour: `vegetation` is what the label becomes; `in_bush` the tinted
    voxels (at least half as green as green) amid green ones, which no fitted plane may
    claim (a lone green voxel on rock, a lichen spot or colour noise, may still be a
    joint's)."""

    vegetation: NDArray[np.bool_]
    in_bush: NDArray[np.bool_]


GREEN_EXCESS = 0.15  # excess green over which a voxel is leaf-coloured
TINT_EXCESS = GREEN_EXCESS / 2  # at least half as green: a branch, a dry or shaded leaf


def green_vegetation(features: Features, xyz: NDArray[np.float64], voxel_m: float,
                     min_excess_green: float = GREEN_EXCESS, radius_m: float = 0.25,
                     min_green_share: float = 0.5) -> GreenVegetation | None:
    """Voxels that are vegetation by their colour, whatever their shape: a flat canopy or
    lawn is planar, but rock is never green. Green voxels (excess green over
    `min_excess_green`) are; so are voxels at least half as green (a branch, a dry or shaded
    leaf) where most voxels within `radius_m` (at least 3 voxels of `voxel_m`) are green: a
    bush is a green blob. None for a cloud without colour."""
    from scipy.spatial import cKDTree

    exg = features.excess_green
    if exg is None:
        return None
    radius_m = max(radius_m, 3.0 * voxel_m)
    green = exg > min_excess_green
    in_bush = np.zeros(len(exg), dtype=bool)
    tinted = np.flatnonzero(exg > min_excess_green / 2)
    if green.any():
        n_green = cKDTree(xyz[green]).query_ball_point(xyz[tinted], radius_m,
                                                       return_length=True, workers=-1)
        n_all = cKDTree(xyz).query_ball_point(xyz[tinted], radius_m, return_length=True,
                                              workers=-1)
        in_bush[tinted[n_green > min_green_share * n_all]] = True
    return GreenVegetation(green | in_bush, in_bush)


def mark_green_vegetation(labels: LabelResult, features: Features,
                          xyz: NDArray[np.float64], voxel_m: float) -> LabelResult:
    """The labeller's classes with vegetation by colour (`green_vegetation`) on top."""
    green = green_vegetation(features, xyz, voxel_m)
    if green is None:
        return labels
    cls = labels.cls.copy()
    cls[green.vegetation] = VEGETATION
    return replace(labels, cls=cls, in_bush=green.in_bush)


def label_voxels(labeller: Labeller, xyz: NDArray[np.float64], features: Features,
                 voxel_m: float) -> LabelResult:
    """The labelling stage on analysis voxels of `voxel_m`: the labeller's classes, then the
    colour rule for vegetation. A labeller trained at another voxel says how far off this
    one is (`voxel_mismatch`, PointNet's)."""
    check = getattr(labeller, "voxel_mismatch", None)
    note = check(voxel_m) if check is not None else None
    if note is not None:
        warnings.warn(note, stacklevel=2)
    return mark_green_vegetation(labeller(xyz, features), features, xyz, voxel_m)


LABELLERS = ("auto", "geometric", "pointnet")


def check_labeller_name(name: str | None) -> None:
    """A mistyped name ("Geometric", "none") silently meant PointNet."""
    if name is not None and name not in LABELLERS:
        from aras.errors import ParameterError

        raise ParameterError(f"labeller '{name}' is none of {', '.join(LABELLERS)}")


def make_labeller(name: str | None = None, weights=None,  # noqa: ANN001 - a path
                  device: str = "cpu") -> Labeller:
    """`geometric`, `pointnet`, or None / `auto`: PointNet when its weights are available,
    on `device` (cpu, cuda or auto: `aras.pointnet.device.resolve_device`)."""
    check_labeller_name(name)
    if name == "geometric":
        if weights is not None:
            from aras.errors import ParameterError

            raise ParameterError(f"--weights {weights} is for the pointnet labeller; the "
                                 "geometric labeller has none (drop one of the two)")
        return GeometricLabeller()
    try:
        from aras.pointnet.labeller import default_labeller
    except ImportError:
        if name == "pointnet":
            from aras.errors import ArasError

            raise ArasError("the PointNet labeller is not available in this installation") from None
        return GeometricLabeller()
    return default_labeller(weights, required=name == "pointnet", device=device)

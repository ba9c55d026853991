import numpy as np
import pytest

from aras.orientation import (
    axial_angle_deg,
    axial_mean,
    dip_and_direction,
    fisher_statistics,
    normal_from_dip,
    plane_basis,
    upward,
)
from aras.planes import fit_plane


def plane_points(dip, dip_dir, n=2000, seed=0, noise=0.002, origin=(700000.0, 4350000.0, 1500.0)):
    """Points on a plane of known orientation, at UTM-sized coordinates."""
    rng = np.random.default_rng(seed)
    nrm = normal_from_dip(dip, dip_dir)
    a, b = plane_basis(nrm)
    uv = rng.uniform(-2, 2, (n, 2))
    pts = uv[:, :1] * a + uv[:, 1:] * b + rng.normal(scale=noise, size=(n, 1)) * nrm
    return pts + np.asarray(origin) - np.floor(np.asarray(origin))


@pytest.mark.parametrize("dip,dip_dir", [
    (30, 45), (60, 135), (45, 225), (75, 315),  # the four quadrants
    (70, 359.5), (70, 0.5), (88, 1.0), (89.5, 180.0),  # across 0/360, near vertical
    (3, 133), (0.5, 270),  # sub-horizontal
])
def test_fitted_plane_recovers_dip_and_direction(dip, dip_dir):
    fit = fit_plane(plane_points(dip, dip_dir), threshold=0.01)
    got_dip, got_dd = dip_and_direction(fit.normal)
    assert fit.normal[2] >= 0
    assert abs(got_dip - dip) < 0.3
    assert axial_angle_deg(fit.normal, normal_from_dip(dip, dip_dir)) < 0.3
    if dip > 5:  # dip direction is ill-defined for sub-horizontal planes
        assert abs((got_dd - dip_dir + 180) % 360 - 180) < 0.5


def test_dip_direction_is_azimuth_of_the_upward_normal():
    # a plane dipping due East has its upward normal leaning East: dip direction 90
    dip, dd = dip_and_direction(np.array([np.sin(np.radians(40)), 0, np.cos(np.radians(40))]))
    assert dip == pytest.approx(40) and dd == pytest.approx(90)
    # the downward normal of the same plane gives the same answer
    dip2, dd2 = dip_and_direction(-np.array([np.sin(np.radians(40)), 0, np.cos(np.radians(40))]))
    assert dip2 == pytest.approx(40) and dd2 == pytest.approx(90)


def test_upward_flips_plane_offset_with_normal():
    n, d = upward(np.array([[0, 0, -1.0]]), np.array([5.0]))
    assert n[0, 2] == 1 and d[0] == -5


def test_axial_mean_of_a_steep_set_straddling_the_horizontal():
    # poles of a vertical set point both ways; a vector mean would cancel out
    normals = np.array([normal_from_dip(88, 90), normal_from_dip(88, 270), normal_from_dip(89, 92)])
    mean = axial_mean(normals)
    assert axial_angle_deg(mean, normal_from_dip(90, 90)) < 2.5
    _, kappa, a95 = fisher_statistics(normals)
    assert kappa > 100 and a95 < 10

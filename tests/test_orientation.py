import numpy as np
import pytest

from aras.orientation import (
    axial_angle_deg,
    axial_mean,
    dip_and_direction,
    fisher_statistics,
    normal_from_dip,
    upward,
)
from aras.planes import fit_plane

# Upward normals written out by hand from the convention of DOMAIN.md (x East, y North, z Up;
# dip direction clockwise from North), not from the module under test: a plane dipping due
# North leans its upward normal North (+y), one dipping South-East leans it +x and -y.
HAND_NORMALS = {
    (30, 45): (0.353553, 0.353553, 0.866025),  # NE quadrant
    (60, 135): (0.612372, -0.612372, 0.5),  # SE
    (45, 225): (-0.5, -0.5, 0.707107),  # SW
    (75, 315): (-0.683013, 0.683013, 0.258819),  # NW
    (50, 0): (0.0, 0.766044, 0.642788),  # due North
    (50, 90): (0.766044, 0.0, 0.642788),  # due East
    (50, 180): (0.0, -0.766044, 0.642788),  # due South
    (50, 270): (-0.766044, 0.0, 0.642788),  # due West
    (70, 359.5): (-0.0082, 0.939657, 0.34202),  # either side of 0/360
    (70, 0.5): (0.0082, 0.939657, 0.34202),
    (88, 1.0): (0.017442, 0.999239, 0.034899),  # near vertical
    (89.5, 180.0): (0.0, -0.999962, 0.008727),
    (3, 133): (0.038276, -0.035693, 0.99863),  # sub-horizontal
    (0.5, 270): (-0.008727, 0.0, 0.999962),
}
UTM = np.array([700123.25, 4350456.75, 1512.5])


def plane_points(normal, n=2000, seed=0, noise=0.002, origin=UTM):
    """Points on the plane with this upward normal, at UTM coordinates."""
    rng = np.random.default_rng(seed)
    nrm = np.asarray(normal) / np.linalg.norm(normal)
    a = np.cross(nrm, [0.0, 0.0, 1.0] if abs(nrm[2]) < 0.9 else [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(nrm, a)
    uv = rng.uniform(-2, 2, (n, 2))
    pts = uv[:, :1] * a + uv[:, 1:] * b + rng.normal(scale=noise, size=(n, 1)) * nrm
    return pts + origin


@pytest.mark.parametrize("dip,dip_dir", list(HAND_NORMALS))
def test_fitted_plane_recovers_dip_and_direction(dip, dip_dir):
    hand = np.array(HAND_NORMALS[dip, dip_dir])
    fit = fit_plane(plane_points(hand), threshold=0.01)
    got_dip, got_dd = dip_and_direction(fit.normal)
    assert fit.normal[2] >= 0
    assert abs(got_dip - dip) < 0.3
    assert np.degrees(np.arccos(min(1.0, abs(fit.normal @ hand)))) < 0.3
    if dip > 5:  # dip direction is ill-defined for sub-horizontal planes
        assert abs((got_dd - dip_dir + 180) % 360 - 180) < 0.5
    assert abs(fit.normal @ UTM + fit.d) < 0.01  # the plane passes where the points are


@pytest.mark.parametrize("dip,dip_dir", list(HAND_NORMALS))
def test_conventions_match_the_hand_written_normals(dip, dip_dir):
    hand = np.array(HAND_NORMALS[dip, dip_dir])
    np.testing.assert_allclose(normal_from_dip(dip, dip_dir), hand, atol=2e-6)
    got_dip, got_dd = dip_and_direction(-hand)  # the downward normal names the same plane
    assert got_dip == pytest.approx(dip, abs=1e-3)
    assert (got_dd - dip_dir + 180) % 360 - 180 == pytest.approx(0, abs=0.05)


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


def test_a_dip_direction_a_hair_west_of_north_is_0_not_360():
    """A tiny negative azimuth is 360.0 after the modulo in floating point."""
    dip, direction = dip_and_direction(np.array([-1e-17, 1.0, 1.0]))
    assert dip == pytest.approx(45.0) and direction == 0.0


def test_a_vertical_mean_has_one_dip_direction_whatever_the_round_off():
    """The mean axis of 85/090 and 85/270 is vertical; its eigenvector's nz of 1e-18 made it
    90/270 where the exactly horizontal normal gives 90/090."""
    from aras.orientation import axial_mean, normal_from_dip

    for order in ((90.0, 270.0), (270.0, 90.0)):
        mean = axial_mean(np.vstack([normal_from_dip(85.0, a) for a in order]))
        dip, direction = dip_and_direction(mean)
        assert (float(dip), float(direction)) == pytest.approx((90.0, 90.0))
        assert mean[2] == 0.0 and not np.signbit(mean).any()


def test_fisher_k_and_cone_as_worked_by_hand():
    """Three poles, one on the axis and two 10 deg either side of it (one of them given as
    its opposite, -n): R = 1 + 2 cos 10 = 2.9696, K = (N - 1) / (N - R) = 65.82, and
    a95 = arccos(1 - (N - R) / R (20^(1/(N-1)) - 1)) = 15.32 deg (Fisher 1953)."""
    from aras.orientation import fisher_statistics

    a = np.radians(10.0)
    poles = np.array([[0.0, 0.0, 1.0], [np.sin(a), 0.0, np.cos(a)],
                      [np.sin(a), 0.0, -np.cos(a)]])  # the third is -(-sin a, 0, cos a)
    mean, kappa, a95 = fisher_statistics(poles)
    assert abs(mean[2]) == pytest.approx(1.0)
    assert kappa == pytest.approx(65.823, abs=1e-3)
    assert a95 == pytest.approx(15.318, abs=1e-3)

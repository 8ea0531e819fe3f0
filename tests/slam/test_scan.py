import numpy as np
import pytest

from maslam.slam.errors import InputError
from maslam.slam.scan import LaserScan


def test_points_of_known_beams():
    s = LaserScan(np.array([1.0, 2.0, 3.0], np.float32), -np.pi / 2, np.pi / 2, 0.1, 10.0)
    assert np.allclose(s.points(), [[0, -1], [2, 0], [0, 3]], atol=1e-6)
    assert s.ranges.dtype == np.float32
    assert s.angle_max == pytest.approx(np.pi / 2)


def test_validity_mask_drops_bad_beams():
    r = np.array([np.nan, np.inf, -1.0, 0.05, 1.0, 30.0, 5.0], np.float32)
    s = LaserScan(r, 0.0, 0.01, range_min=0.1, range_max=20.0)
    assert s.valid_mask().tolist() == [False, False, False, False, True, False, True]
    assert s.points().shape == (2, 2)


def test_from_fov_is_symmetric():
    s = LaserScan.from_fov(np.ones(181), np.pi, range_max=8.0, stamp_ns=5)
    assert s.angle_min == pytest.approx(-np.pi / 2)
    assert s.angle_max == pytest.approx(np.pi / 2)
    assert s.stamp_ns == 5


@pytest.mark.parametrize(
    "kw",
    [
        {"ranges": np.array([], np.float32)},
        {"angle_increment": 0.0},
        {"range_min": 5.0, "range_max": 1.0},
        {"angle_min": float("nan")},
    ],
)
def test_invalid_scans_raise(kw):
    base = {"ranges": np.ones(3, np.float32), "angle_min": 0.0, "angle_increment": 0.1}
    base.update(kw)
    with pytest.raises(InputError):
        LaserScan(**base)

import math

import numpy as np
import pytest
from scipy import stats

from blurnav.runtime_py.features import compute_features, pose_entropy, wrap_angle


def test_entropy_closed_form_diagonal():
    s = np.array([0.05, 0.02, 0.03])
    h = 0.5 * math.log((2 * math.pi * math.e) ** 3 * np.prod(s**2))
    assert pose_entropy(np.diag(s**2)) == pytest.approx(h, rel=1e-12)


def test_entropy_matches_scipy_full_covariance():
    rng = np.random.default_rng(3)
    for _ in range(20):
        A = rng.normal(size=(3, 3)) * 0.1
        P = A @ A.T + 1e-4 * np.eye(3)
        assert pose_entropy(P) == pytest.approx(
            stats.multivariate_normal(cov=P).entropy(), rel=1e-9
        )


def test_entropy_can_be_negative_and_does_not_underflow():
    assert pose_entropy(np.eye(3) * 1e-4) < 0
    assert math.isfinite(pose_entropy(np.eye(3) * 1e-120))


def test_entropy_singular_is_an_error():
    with pytest.raises(ValueError, match="singular"):
        pose_entropy(np.zeros((3, 3)))


def test_distance_and_angle():
    f = compute_features(np.array([1.0, 1.0, math.pi / 2]), np.eye(3) * 0.01, (4.0, 5.0))
    assert f.d == pytest.approx(5.0)
    assert f.phi == pytest.approx(math.atan2(4, 3) - math.pi / 2)
    # wrapping: goal behind-left of a robot facing -x
    f = compute_features(np.array([0.0, 0.0, -3.0]), np.eye(3) * 0.01, (1.0, 0.1))
    assert -math.pi <= f.phi < math.pi
    assert f.phi == pytest.approx(wrap_angle(math.atan2(0.1, 1.0) + 3.0))


def test_wrap_angle():
    for a in np.linspace(-20, 20, 101):
        w = wrap_angle(a)
        assert -math.pi <= w < math.pi
        assert math.cos(w) == pytest.approx(math.cos(a)) and math.sin(w) == pytest.approx(
            math.sin(a)
        )

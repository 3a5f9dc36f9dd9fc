"""Quaternion helpers against scipy's independent Rotation implementation."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from estimation.quaternion import (euler_to_quat, quat_exp, quat_log, quat_multiply, quat_normalize,
                                   quat_to_rot, rot_to_euler, rot_to_quat, wrap_angle)


def _scipy(q):
    return Rotation.from_quat([q[1], q[2], q[3], q[0]])  # scipy is scalar-last


@pytest.mark.parametrize("seed", range(5))
def test_rotation_matrix_and_product_match_scipy(seed):
    rng = np.random.default_rng(seed)
    a, b = quat_normalize(rng.normal(size=4)), quat_normalize(rng.normal(size=4))
    np.testing.assert_allclose(quat_to_rot(a), _scipy(a).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(quat_to_rot(quat_multiply(a, b)), (_scipy(a) * _scipy(b)).as_matrix(), atol=1e-12)
    v = rng.normal(size=3)
    np.testing.assert_allclose(quat_to_rot(quat_exp(v)), Rotation.from_rotvec(v).as_matrix(), atol=1e-12)
    if np.linalg.norm(v) < np.pi:
        np.testing.assert_allclose(quat_log(quat_exp(v)), v, atol=1e-12)
    np.testing.assert_allclose(quat_to_rot(rot_to_quat(quat_to_rot(a))), quat_to_rot(a), atol=1e-12)


def test_euler_follows_thesis_eq_2_15():
    roll, pitch, yaw = 0.1, -0.2, 2.5
    R = quat_to_rot(euler_to_quat(roll, pitch, yaw))
    # eq. (2.15): R = Rz(yaw) Ry(pitch) Rx(roll), i.e. scipy's intrinsic "ZYX"
    np.testing.assert_allclose(R, Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix(), atol=1e-12)
    cp, sp, cy = np.cos(pitch), np.sin(pitch), np.cos(yaw)
    assert R[0, 0] == pytest.approx(cy * cp)  # first entry of eq. (2.15)
    assert R[2, 0] == pytest.approx(-sp)
    np.testing.assert_allclose(rot_to_euler(R), [roll, pitch, yaw], atol=1e-12)


def test_small_rotation_and_wrap():
    q = quat_exp(np.array([1e-14, 0.0, 0.0]))
    assert abs(np.linalg.norm(q) - 1.0) < 1e-15
    assert wrap_angle(np.pi + 0.1) == pytest.approx(-np.pi + 0.1)
    with pytest.raises(ValueError, match="norm"):
        quat_normalize(np.zeros(4))

"""Models: ZOH discretization, B.1 agreement, relative reduction, linearization of the nonlinear models."""
import numpy as np
import pytest

from control.fixedwing.model import (fixedwing_nonlinear, fixedwing_vertical_ltv,
                                     fw_ugv_horizontal_continuous, fw_ugv_horizontal_reduced, ugv_nonlinear)
from control.mpc.linear_model import LinearModel, c2d_zoh, numerical_jacobians, rk4_step
from control.quadboat import b1 as test12
from control.quadboat.model import (quad12_continuous, quad_nonlinear, quad_vertical_continuous,
                                    quadboat_horizontal_continuous, quadboat_horizontal_reduced,
                                    quadboat_reduction, boat_nonlinear)
from control.quadboat.model import QuadParams


def test_zoh_double_integrator_and_first_order_exact():
    dt = 0.3
    m = c2d_zoh(LinearModel(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), ("p", "v"), ("a",)), dt)
    np.testing.assert_allclose(m.A, [[1, dt], [0, 1]], atol=1e-14)
    np.testing.assert_allclose(m.B, [[dt**2 / 2], [dt]], atol=1e-14)
    tau = 0.4
    v = c2d_zoh(quad_vertical_continuous(QuadParams(tau_w=tau)), dt)
    e = np.exp(-dt / tau)
    np.testing.assert_allclose(v.A[1, 1], e, rtol=1e-12)
    np.testing.assert_allclose(v.B[1, 0], 1 - e, rtol=1e-12)
    # h gets the integral of the velocity response
    np.testing.assert_allclose(v.B[0, 0], dt - tau * (1 - e), rtol=1e-12)


def test_quad12_reproduces_appendix_b1_blocks():
    # B.1 was generated at dt = 0.1 with heading 0.2 rad (tan psi0 = 0.1622/0.7996);
    # its roll, vertical and yaw blocks follow from Table C.1 (pitch used other values).
    d = c2d_zoh(quad12_continuous(QuadParams(), psi0=np.arctan2(0.1622, 0.7996)), 0.1)
    A, B = test12.A, test12.B
    for (i, j) in [(0, 3), (1, 4), (2, 5), (3, 3), (5, 5), (6, 6), (6, 9), (9, 6), (9, 9), (8, 11), (11, 11)]:
        assert d.A[i, j] == pytest.approx(A[i, j], rel=0.02, abs=2e-3), (i, j)
    for (i, j) in [(2, 0), (5, 0), (6, 1), (9, 1), (8, 3), (11, 3)]:
        assert d.B[i, j] == pytest.approx(B[i, j], rel=0.02), (i, j)
    # velocity coupling direction (heading) is the same
    assert d.A[3, 6] / d.A[3, 7] == pytest.approx(A[3, 6] / A[3, 7], rel=0.05)


def test_relative_reduction_matches_full_simulation():
    full = c2d_zoh(quadboat_horizontal_continuous(psi0=0.4, v0=2.0), 0.1)
    red = quadboat_reduction(full)
    rm = quadboat_horizontal_reduced(full)
    assert red.N.shape == (10, 12)
    assert rm.states[:2] == ("dx", "dy")
    rng = np.random.default_rng(1)
    x = rng.normal(size=12)
    z = red.reduce(x)
    for _ in range(30):
        u = rng.normal(size=4) * 0.1
        x = full.A @ x + full.B @ u
        z = rm.A @ z + rm.B @ u
    np.testing.assert_allclose(z, red.reduce(x), atol=1e-10)
    assert z[0] == pytest.approx(x[0] - x[8]) and z[1] == pytest.approx(x[1] - x[9])


def test_quad_nonlinear_jacobian_equals_linear_model():
    psi0 = 0.7
    p = QuadParams()
    x0 = np.zeros(12)
    x0[8] = psi0
    u0 = np.zeros(4)
    A, B = numerical_jacobians(lambda x, u: quad_nonlinear(x, u, p=p), x0, u0)
    lin = quad12_continuous(p, psi0)
    # nonlinear inputs are [phi, theta, psidot, vz]; linear are [vz, phi, theta, psidot]
    perm = [3, 0, 1, 2]
    np.testing.assert_allclose(A, lin.A, atol=1e-6)
    np.testing.assert_allclose(B[:, perm], lin.B, atol=1e-6)


def test_boat_and_fixedwing_jacobians_equal_linear_models():
    v0 = 2.0
    full = quadboat_horizontal_continuous(psi0=0.3, v0=v0)
    Ab, Bb = numerical_jacobians(boat_nonlinear, np.array([0, 0, v0, 0.3]), np.array([v0, 0.3]))
    np.testing.assert_allclose(Ab, full.A[8:, 8:], atol=1e-6)
    np.testing.assert_allclose(Bb, full.B[8:, 2:], atol=1e-6)
    v0 = 20.0
    fw = fw_ugv_horizontal_continuous(v0=v0)
    Af, Bf = numerical_jacobians(fixedwing_nonlinear, np.array([0, 0, 10, v0, 0, 0, 0, 0.0]), np.zeros(3))
    h_idx = [0, 1, 3, 4, 6, 7]  # x, y, v, a, chi, x3
    np.testing.assert_allclose(Af[np.ix_(h_idx, h_idx)], fw.A[:6, :6], atol=1e-6)
    np.testing.assert_allclose(Bf[np.ix_(h_idx, [0, 2])], fw.B[:6, :2], atol=1e-6)
    Ag, Bg = numerical_jacobians(ugv_nonlinear, np.array([0, 0, v0, 0, 0.0]), np.zeros(2))
    np.testing.assert_allclose(Ag, fw.A[6:, 6:], atol=1e-6)
    # vertical: h' = v sin(gamma) -> v0 at gamma = 0
    assert Af[2, 5] == pytest.approx(v0)


def test_linearization_error_small_near_trim_and_grows_with_angle():
    p = QuadParams()
    d = c2d_zoh(quad12_continuous(p, 0.0), 0.05)
    perm = [3, 0, 1, 2]  # linear input order from nonlinear [phi, theta, psidot, vz]

    def err(amp):
        x_nl = np.zeros(12)
        x_l = np.zeros(12)
        u = np.array([amp, -amp, 0.0, 0.0])
        for k in range(40):
            x_nl = rk4_step(lambda x, uu, t: quad_nonlinear(x, uu, t, p), x_nl, u, 0.05, substeps=5)
            x_l = d.A @ x_l + d.B @ u[perm]
        return np.abs(x_nl[3:5] - x_l[3:5]).max() / np.abs(x_l[3:5]).max()

    small, large = err(0.02), err(0.3)
    assert small < 1e-3
    assert large > 10 * small


def test_fixedwing_ltv_uses_predicted_speed():
    v = np.array([15.0, 20.0, 25.0])
    A, B = fixedwing_vertical_ltv(v, 0.4)
    for k in range(3):
        # h gain per unit gamma over one step: v * integral of the gamma response
        tau = 0.87
        expect = v[k] * tau * (1 - np.exp(-0.4 / tau))
        assert A[k, 0, 1] == pytest.approx(expect, rel=1e-10)
    # the closed form equals the matrix-exponential ZOH
    from control.mpc.linear_model import LinearModel
    for k in range(3):
        m = LinearModel(np.array([[0.0, v[k]], [0.0, -1 / 0.87]]), np.array([[0.0], [1 / 0.87]]), ("h", "g"), ("u",))
        d = c2d_zoh(m, 0.4)
        np.testing.assert_allclose(A[k], d.A, atol=1e-12)
        np.testing.assert_allclose(B[k], d.B, atol=1e-12)
    red = fw_ugv_horizontal_reduced(c2d_zoh(fw_ugv_horizontal_continuous(), 0.4))
    assert red.states == ("dx", "dy", "v_uav", "a_uav", "chi_uav", "x3_uav", "v_ugv", "a_ugv", "chi_ugv")


def test_model_shape_errors_are_clear():
    with pytest.raises(ValueError, match="square"):
        LinearModel(np.zeros((2, 3)), np.zeros((2, 1)), ("a", "b"), ("u",))
    with pytest.raises(ValueError, match="names"):
        LinearModel(np.zeros((2, 2)), np.zeros((2, 1)), ("a",), ("u",))
    with pytest.raises(ValueError, match="continuous"):
        c2d_zoh(c2d_zoh(quad_vertical_continuous(), 0.1), 0.1)


def test_control_does_not_import_gnss_or_tools():
    import subprocess
    import sys
    code = ("import sys, control, control.quadboat.sim; "
            "bad = [m for m in sys.modules if m.split('.')[0] in ('gnss', 'tools', 'estimation')]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=str(__import__("pathlib").Path(__file__).parents[1]))

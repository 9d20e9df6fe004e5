"""The PD baseline tau = -K_D s: the paper's s (44) and gains, no model feedforward, no estimate."""
import math

import numpy as np
import pytest
from scipy.optimize import fsolve

from auvcosim.models.controllers import ControlLaw, ControllerConfig, controller_step
from auvcosim.models.kinematics import wrap_angle
from auvcosim.models.params import PAPER
from auvcosim.models.plant import nu_dot
from controller_points import random_point

rng = np.random.default_rng(16)


@pytest.mark.parametrize("K_D", [5000.0, (1000.0, 2000.0, 7000.0)], ids=["paper", "per-axis"])
def test_pd_is_minus_kd_times_s(K_D):
    """tau = -K_D s with s = [u~, v~, r~ + lambda psi~] (44), psi~ wrapped; theta^ neither used nor changed."""
    cfg = ControllerConfig(law="pd", K_D=K_D, Lambda=0.1)
    kd = np.broadcast_to(np.asarray(K_D, dtype=float), (3,))
    for _ in range(200):
        desired, measured = random_point(rng)
        psi_d, r_d, _, u_d, _, v_d, _ = desired
        psi, u, v, r = measured
        theta = rng.uniform(-1e4, 1e4, size=8)
        theta_next, tau, s = controller_step(theta, desired, measured, 0.5, cfg)
        s_expected = np.array([u - u_d, v - v_d, (r - r_d) + 0.1 * wrap_angle(psi - psi_d)])
        np.testing.assert_array_equal(s, s_expected)
        np.testing.assert_array_equal(tau, -kd * s_expected)
        np.testing.assert_array_equal(theta_next, theta)


def test_pd_has_no_feedforward_and_ignores_adaptation_settings():
    """The desired accelerations and theta^ do not enter; 'adaptive' and Gamma change nothing."""
    desired, measured = random_point(rng)
    ref = controller_step(PAPER.theta, desired, measured, 0.5, ControllerConfig(law="pd"))
    other_acc = list(desired)
    other_acc[2], other_acc[4], other_acc[6] = 1.0, -2.0, 3.0       # rdot_d, udot_d, vdot_d
    for theta, des, cfg in ((np.zeros(8), desired, ControllerConfig(law="pd", adaptive=False)),
                            (PAPER.theta, other_acc, ControllerConfig(law="pd", Gamma=1e9))):
        got = controller_step(theta, des, measured, 0.5, cfg)
        np.testing.assert_array_equal(got[1], ref[1])
        np.testing.assert_array_equal(got[0], theta)
    assert not ControlLaw.PD.has_estimate and ControlLaw.ASB.has_estimate and ControlLaw.DCAL.has_estimate


def test_pd_steady_heading_error_on_the_reproduction_cruise_condition():
    """Without feedforward the yaw moment comes from K_D lambda psi~ alone. On the reproduction's cruise
    condition (u_d = 1.5, v_d = 0.33 m/s, r_d = 0) the plant needs a yaw moment (Munk moment plus N_v v)
    larger than K_D lambda pi = 1571 N m, so the only equilibrium of plant + PD has |psi~| > 160 deg."""
    nu_c = np.array([1.5, 0.33, 0.0])
    need = PAPER.C(nu_c) @ nu_c + PAPER.D(nu_c) @ nu_c        # tau holding nu_c: nu' = 0
    np.testing.assert_allclose(nu_dot(nu_c, need, PAPER), 0.0, atol=1e-12)
    assert abs(need[2]) > 5000.0 * 0.1 * math.pi

    def residual(z):
        u, v, psi_e = z
        tau = -5000.0 * np.array([u - 1.5, v - 0.33, 0.1 * psi_e])
        return nu_dot(np.array([u, v, 0.0]), tau, PAPER)

    u, v, psi_e = fsolve(residual, (1.5, 0.33, 0.0), xtol=1e-13)
    np.testing.assert_allclose(residual((u, v, psi_e)), 0.0, atol=1e-9)
    assert -math.pi < psi_e < -math.radians(160.0)
    assert 1.4 < u < 1.5 and 0.2 < v < 0.33


def test_pd_in_six_dof_is_g_minus_t_transpose_kd_s():
    """6 DOF: tau = g(eta) - T(eta)^T K_D s with the 6-DOF s (28) of the ASB/DCAL laws; theta^ unchanged."""
    from auvcosim.models import control6 as c6
    from auvcosim.models.npsauv6 import NPSAUV_6DOF
    from auvcosim.models.regressor6 import RegressorStructure
    from auvcosim.models.sixdof import restoring

    S = RegressorStructure.of(NPSAUV_6DOF)
    pd = c6.Controller6Config(law="pd")
    asb = c6.Controller6Config(law="asb")
    for _ in range(50):
        eta = np.concatenate([rng.normal(0, 10, 3), rng.normal(0, 0.3, 3)])
        nu = rng.normal(0, 0.5, 6)
        desired = rng.normal(0, 0.5, 18)
        theta = rng.uniform(-1e3, 1e3, S.size)
        theta_next, tau, s = c6.controller6_step(theta, desired, eta, nu, 0.5, pd, NPSAUV_6DOF, S)
        _, _, s_asb = c6.controller6_step(theta, desired, eta, nu, 0.5, asb, NPSAUV_6DOF, S)
        T = c6.transform(eta, pd.position)
        np.testing.assert_array_equal(s, s_asb)
        np.testing.assert_allclose(tau, restoring(eta, NPSAUV_6DOF) - T.T @ (pd.array("K_D") * s), rtol=1e-13, atol=1e-9)
        np.testing.assert_array_equal(theta_next, theta)

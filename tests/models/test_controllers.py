"""Properties of the ASB and DCAL laws (section 4) and the indices."""
import math

import numpy as np
import pytest

from auvcosim.models.controllers import (ControlLaw, ControllerConfig, Modification, controller_step,
                                         initial_state)
from auvcosim.models.errors import ParameterError
from auvcosim.models.indices import performance_indices
from auvcosim.models.integration import integrate_step
from auvcosim.models.params import HEALEY_LIENARD, PAPER
from auvcosim.models.plant import nu_dot, vehicle_rhs
from auvcosim.models.regressor import regressor
from controller_points import random_point

rng = np.random.default_rng(7)


@pytest.mark.parametrize("p", [PAPER, HEALEY_LIENARD], ids=lambda p: p.name)
def test_asb_perfect_model_gives_closed_loop_error_equation(p):
    """With theta^ = theta: M s' + (C(nu) + D(nu) + K_D) s = 0 (from (27), (46))."""
    cfg = ControllerConfig(law=ControlLaw.ASB, adaptive=False)
    lam = 0.1
    for _ in range(200):
        desired, measured = random_point(rng)
        psi_d, r_d, rdot_d, u_d, udot_d, v_d, vdot_d = desired
        _, tau, s = controller_step(p.theta, desired, measured, 0.5, cfg)
        nu = np.array(measured[1:])
        acc = nu_dot(nu, tau, p)
        vr_dot = np.array([udot_d, vdot_d, rdot_d - lam * (nu[2] - r_d)])
        s_dot = acc - vr_dot
        resid = p.M @ s_dot + (p.C(nu) + p.D(nu) + 5000.0 * np.eye(3)) @ s
        assert np.abs(resid).max() <= 1e-9 * (1 + np.abs(tau).max())


def test_dcal_paper_tuning_equals_eq_47():
    """K_p = Lambda K_D, K_d = K_D, K_f = 0 reduce the general DCAL to tau = Y_d theta^ - K_D s (47)."""
    cfg = ControllerConfig(law="dcal")
    for _ in range(200):
        desired, measured = random_point(rng)
        th = rng.uniform(0, 1e4, size=8)
        _, tau, s = controller_step(th, desired, measured, 0.5, cfg)
        psi_d, r_d, rdot_d, u_d, udot_d, v_d, vdot_d = desired
        Yd = regressor((udot_d, vdot_d, rdot_d), (u_d, v_d, r_d), (u_d, v_d, r_d))
        np.testing.assert_allclose(tau, Yd @ th - 5000.0 * s, rtol=1e-12, atol=1e-9)


def test_dcal_regressor_sees_desired_states_only():
    cfg = ControllerConfig(law="dcal")
    desired, measured = random_point(rng)
    th = PAPER.theta
    _, _, s1 = controller_step(th, desired, measured, 0.5, cfg)
    measured2 = (measured[0], measured[1] + 0.3, measured[2] - 0.2, measured[3])
    t1, tau1, _ = controller_step(th, desired, measured, 0.5, cfg)
    t2, tau2, s2 = controller_step(th, desired, measured2, 0.5, cfg)
    # tau differs only through the feedback term
    np.testing.assert_allclose(tau2 - tau1, -5000.0 * (s2 - s1), rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("law", [law for law in ControlLaw if law.has_estimate])  # PD: tests/models/test_pd.py
def test_update_law_is_minus_gamma_Y_transpose_s(law):
    gam = rng.uniform(1, 100, size=8)
    cfg = ControllerConfig(law=law, Gamma=gam)
    desired, measured = random_point(rng)
    th = rng.uniform(0, 1e4, size=8)
    th_next, tau, s = controller_step(th, desired, measured, 0.5, cfg)
    psi_d, r_d, rdot_d, u_d, udot_d, v_d, vdot_d = desired
    psi_e = math.remainder(measured[0] - psi_d, 2 * math.pi)
    if law is ControlLaw.ASB:
        Y = regressor((udot_d, vdot_d, rdot_d - 0.1 * (measured[3] - r_d)), (u_d, v_d, r_d - 0.1 * psi_e),
                      measured[1:])
    else:
        Y = regressor((udot_d, vdot_d, rdot_d), (u_d, v_d, r_d), (u_d, v_d, r_d))
    np.testing.assert_allclose(th_next, th - 0.5 * gam * (Y.T @ s), rtol=1e-12, atol=1e-9)
    fixed = ControllerConfig(law=law, adaptive=False)
    np.testing.assert_array_equal(controller_step(th, desired, measured, 0.5, fixed)[0], th)


def test_heading_error_is_smallest_signed_angle():
    cfg = ControllerConfig(law="asb", adaptive=False)
    d = (math.pi - 0.01, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
    m = (-math.pi + 0.01, 1.0, 0.0, 0.0)     # 0.02 rad ahead, not 2 pi - 0.02 behind
    _, _, s = controller_step(PAPER.theta, d, m, 0.5, cfg)
    assert s[2] == pytest.approx(0.1 * 0.02, rel=1e-9)


def _constant_command_loop(law, adaptive, theta0, p=PAPER, steps=600, psi_cmd=0.4):
    cfg = ControllerConfig(law=law, adaptive=adaptive)
    th = initial_state(theta0)
    x = np.array([0.0, 0.0, 0.0, 0.2, 0.1, 0.0])
    desired = (psi_cmd, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
    errs = []
    for k in range(steps):
        meas = (x[2], x[3], x[4], x[5])
        th, tau, s = controller_step(th, desired, meas, 0.5, cfg)
        x = integrate_step(vehicle_rhs, 0.5 * k, x, 0.5, tau, p)
        errs.append(np.abs(s).max())
    return np.array(errs), x, th


@pytest.mark.parametrize("law", [law for law in ControlLaw if law.has_estimate])  # PD: tests/models/test_pd.py
def test_perfect_model_drives_tracking_error_to_zero(law):
    errs, x, _ = _constant_command_loop(law, False, PAPER.theta)
    assert errs[0] > 0.05
    assert errs[-1] < 1e-8
    assert abs(x[3] - 1.0) < 1e-8 and abs(x[4]) < 1e-8 and abs(math.remainder(x[2] - 0.4, 2 * math.pi)) < 1e-7


@pytest.mark.parametrize("law", [law for law in ControlLaw if law.has_estimate])  # PD: tests/models/test_pd.py
def test_adaptive_law_from_wrong_estimate_still_converges(law):
    errs, x, th = _constant_command_loop(law, True, 0.5 * PAPER.theta, steps=1200)
    assert errs[-1] < 1e-3 * errs[0]
    assert np.all(np.isfinite(th))


@pytest.mark.parametrize("mod", [Modification.SIGMA, Modification.E1])
def test_modifications_pull_towards_theta_bar(mod):
    tbar = PAPER.theta
    cfg = ControllerConfig(law="asb", modification=mod, mod_gain=0.01, theta_bar=tbar, Gamma=1.0)
    desired = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
    measured = (0.01, 1.01, 0.0, 0.0)   # nonzero s so the e1 term is active
    th = tbar * 1.5
    plain = ControllerConfig(law="asb", Gamma=1.0)
    th_mod = controller_step(th, desired, measured, 0.5, cfg)[0]
    th_plain = controller_step(th, desired, measured, 0.5, plain)[0]
    # the modification adds -Gamma * gain * (theta^ - theta_bar): strictly towards theta_bar
    assert np.all(np.abs(th_mod - tbar) < np.abs(th_plain - tbar))


def test_bad_controller_config_lists_all_problems():
    with pytest.raises(ParameterError) as info:
        ControllerConfig(law="pid", Lambda=-0.1, K_D=math.nan, Gamma=[1.0] * 7, mod_gain=-1)
    msg = str(info.value)
    for name in ("law", "Lambda", "K_D", "Gamma", "mod_gain"):
        assert name in msg
    assert len(info.value.problems) >= 5


def test_indices_units_and_values():
    n = 800
    t = np.arange(n) * 0.5
    u = 1.0 + 0.01 * np.sin(t)
    r = np.full(n, math.radians(0.1))            # 0.1 deg/s error
    psi = np.full(n, math.pi - math.radians(0.5))
    psi_d = np.full(n, -math.pi + math.radians(0.5))  # 1 deg apart across the branch cut
    tau = np.tile([1000.0, 0.0, 0.0], (n, 1))
    J = performance_indices(u, np.zeros(n), r, psi, np.ones(n), np.zeros(n), np.zeros(n), psi_d, tau)
    assert J["J_uv"] == pytest.approx(np.mean((0.01 * np.sin(t)) ** 2), rel=1e-12)
    assert J["J_r"] == pytest.approx(0.01, rel=1e-9)
    assert J["J_psi"] == pytest.approx(1.0, rel=1e-9)
    assert J["J_tau"] == pytest.approx(1.0, rel=1e-12)

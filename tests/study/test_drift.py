"""Drift of the ASB/DCAL update laws under bounded noise: the derivation in orchestrator/study/drift.py
against the closed loop (claims 2-3 of the reproduction issue)."""
import math

import numpy as np
import pytest

from auvcosim.models import controllers as ctl
from auvcosim.models.params import parameter_set
from auvcosim.orchestrator.study import drift as dr

ASB = ctl.ControllerConfig(law="asb")
DCAL = ctl.ControllerConfig(law="dcal")
PSI_R_ONLY = dr.NoiseBounds(u=0.0, v=0.0)    # eq. (50) and the r bound; no velocity noise
FULL = dr.NoiseBounds()                       # (50)-(54)
I3, I6 = 2, 5                                 # theta3 = Iz - N_rdot, theta6 = -N_r


def test_direct_terms_closed_form_equal_the_hessian():
    """1/2 tr(H_eta,eta Sigma) of the actual controller step = the hand-derived noise products."""
    p = parameter_set("paper")
    pred = dr.predicted_drift_rate(p, ASB, FULL, u0=1.0)
    lam = 0.1
    np.testing.assert_allclose(pred.direct[I3], 100.0 * lam * FULL.r ** 2 / 3, rtol=1e-6)
    np.testing.assert_allclose(pred.direct[I6], 100.0 * lam ** 2 * FULL.psi ** 2 / 3, rtol=1e-6)
    np.testing.assert_allclose(pred.direct, dr.noise_product_rate(FULL, ASB, u_d=1.0), rtol=1e-6, atol=1e-9)
    # all other parameters have no noise-product mean except theta4
    others = [i for i in range(8) if i not in (I3, I6, 3)]
    np.testing.assert_allclose(pred.direct[others], 0.0, atol=1e-9)


def test_direct_terms_scale_with_gamma_and_bound_squared():
    p = parameter_set("paper")
    base = dr.predicted_drift_rate(p, ASB, PSI_R_ONLY).direct
    big = dr.predicted_drift_rate(p, ctl.ControllerConfig(law="asb", Gamma=400.0),
                                  dr.NoiseBounds(u=0.0, v=0.0, psi=2 * PSI_R_ONLY.psi, r=2 * PSI_R_ONLY.r)).direct
    np.testing.assert_allclose(big[[I3, I6]], 16.0 * base[[I3, I6]], rtol=1e-6)


def test_dcal_expected_rate_is_zero():
    """Y_d has no measurement: the rate is linear in the noise, no noise product has a mean."""
    for ps in ("paper", "healey_lienard"):
        pred = dr.predicted_drift_rate(parameter_set(ps), DCAL, FULL, u0=1.0)
        np.testing.assert_allclose(pred.rate, 0.0, atol=1e-9)
        assert np.all(dr.noise_product_rate(FULL, DCAL) == 0.0)


@pytest.mark.parametrize("ps", ["paper", "healey_lienard"])
def test_asb_predicted_rate_matches_measured(ps):
    """Straight cruise at 1 m/s, psi and r noise, 8 seeds x 160 s (settle 40 s). The measured mean
    slope of theta^3 and theta^6 must agree with the prediction (direct + closed-loop terms) within
    4 standard errors plus 5 % (the linearisation and the finite settling time)."""
    bounds = dr.NoiseBounds(u=0.0, v=0.0, psi=math.radians(3.0), r=math.radians(0.3))
    pred = dr.predicted_drift_rate(parameter_set(ps), ASB, bounds, u0=1.0)
    meas = dr.measure_drift_rate(dr.cruise_mission(ps, 1.0, bounds, ASB, duration=160.0), seeds=range(8))
    for i in (I3, I6):
        tol = 4.0 * meas.std_error[i] + 0.05 * abs(pred.rate[i])
        assert abs(meas.rate[i] - pred.rate[i]) < tol, (i, meas.rate[i], pred.rate[i], meas.std_error[i])
        assert pred.rate[i] > 0.0 and meas.rate[i] > 5 * meas.std_error[i]   # upward drift, resolved
    # the closed-loop second moments the prediction uses are those of the simulation (within 20 %)
    np.testing.assert_allclose(meas.error_moments["psi2"], pred.P[0, 0], rtol=0.2)
    np.testing.assert_allclose(meas.error_moments["r2"], pred.P[3, 3], rtol=0.2)


def test_asb_full_noise_rate_is_dominated_by_closed_loop_terms():
    """With the u, v noise of (51)-(52) ASB's noisy regressor (Munk term theta2 v_m u_d) shakes the
    yaw loop; E[r~^2] then exceeds b_r^2/3 by ~900x and dominates the theta3 rate."""
    pred = dr.predicted_drift_rate(parameter_set("paper"), ASB, FULL, u0=1.0)
    assert pred.induced[I3] > 100 * pred.direct[I3]
    meas = dr.measure_drift_rate(dr.cruise_mission("paper", 1.0, FULL, ASB, duration=120.0), seeds=range(6))
    assert abs(meas.rate[I3] - pred.rate[I3]) < 4 * meas.std_error[I3] + 0.1 * pred.rate[I3]


def test_dcal_measured_rate_zero_on_cruise_and_small_on_turning_mission():
    """DCAL on the straight cruise: theta^3, theta^6 do not move (their columns r_d, rdot_d of Y_d
    are zero and Y_d has no measurement). On the default 5-leg loop (turns: they do adapt) the
    noise-driven part of the slope (noisy minus noise-free) is below 15 % of ASB's on the same
    mission. It is not exactly zero there: the noise changes the trajectory and, at second order,
    the mean error E[s] that Y_d multiplies (docs/calibration.md, claim 3)."""
    from auvcosim.orchestrator.auv.mission import ControllerCase, MissionConfig

    bounds = dr.NoiseBounds(u=0.0, v=0.0, psi=math.radians(3.0), r=math.radians(0.3))
    asb_pred = dr.predicted_drift_rate(parameter_set("paper"), ASB, bounds, u0=1.0).rate
    cruise = dr.measure_drift_rate(dr.cruise_mission("paper", 1.0, bounds, DCAL, duration=100.0), seeds=range(4))
    for i in (I3, I6):
        assert abs(cruise.rate[i]) < 1e-4 * asb_pred[i]
    base = MissionConfig(duration=120.0, sensors=bounds.sensors(), theta0=tuple(parameter_set("paper").theta))
    d = dr.measure_drift_rate(base.with_case(ControllerCase.DCAL_ADAPTIVE), seeds=range(6), settle=20.0,
                              subtract_noise_free=True)
    a = dr.measure_drift_rate(base.with_case(ControllerCase.ASB_ADAPTIVE), seeds=range(6), settle=20.0,
                              subtract_noise_free=True)
    for i in (I3, I6):
        assert a.rate[i] > 5 * a.std_error[i]
        assert abs(d.rate[i]) < 0.15 * a.rate[i]

"""The PD baseline in the closed loop (in-process; the co-simulation equals it bit for bit: test_master)."""
import math

import numpy as np
from scipy.optimize import fsolve

from auvcosim.models.kinematics import wrap_angle
from auvcosim.models.params import PAPER
from auvcosim.models.plant import nu_dot
from auvcosim.orchestrator.auv.closed_loop import run_closed_loop
from auvcosim.orchestrator.auv.mission import ControllerCase, MissionConfig
from auvcosim.orchestrator.study.reproduce import paper_scenario


def _equilibrium(u_c, v_c):
    """(u, v, psi~) where plant + PD are at rest in yaw (r = 0, nu' = 0), paper gains."""
    def residual(z):
        u, v, psi_e = z
        return nu_dot(np.array([u, v, 0.0]), -5000.0 * np.array([u - u_c, v - v_c, 0.1 * psi_e]), PAPER)
    return fsolve(residual, (u_c, v_c, 0.0), xtol=1e-13)


def test_pd_on_the_reproduction_mission_is_bounded_and_worse_than_the_perfect_model_laws():
    base = paper_scenario()
    pd = run_closed_loop(base.with_case(ControllerCase.PD))
    nu = np.column_stack([pd["u"], pd["v"], pd["r"]])
    assert np.all(np.isfinite(nu)) and np.abs(nu[:, :2]).max() < 2.0 and np.abs(nu[:, 2]).max() < 0.3
    # it settles on the equilibrium of plant + PD: a steady heading error of about -170 deg
    u_eq, v_eq, psi_eq = _equilibrium(1.5, 0.33)
    psi_e = np.array([wrap_angle(a - b) for a, b in zip(pd["psi"], pd["psi_d"])])
    assert abs(psi_e[-40:] - psi_eq).max() < math.radians(1.0)
    assert abs(pd["u"][-40:] - u_eq).max() < 5e-3 and abs(pd["v"][-40:] - v_eq).max() < 5e-3
    for case in (ControllerCase.ASB_PERFECT, ControllerCase.DCAL_PERFECT):
        pf = run_closed_loop(base.with_case(case)).indices
        for row in ("J_uv", "J_r", "J_psi"):
            assert pd.indices[row] > 100.0 * pf[row], (case, row, pd.indices[row], pf[row])


def test_pd_follows_the_way_points_where_no_sway_is_commanded():
    """On the default mission (u_c = 1 m/s, v_c = 0) the PD law tracks: heading error within 10 deg."""
    res = run_closed_loop(MissionConfig().with_case(ControllerCase.PD))
    psi_e = np.array([wrap_angle(a - b) for a, b in zip(res["psi"], res["psi_d"])])
    assert np.abs(psi_e).max() < math.radians(10.0)
    assert res["wp_index"][-1] >= 4
    assert res.indices["J_psi"] < 20.0


def test_pd_in_six_dof_on_the_diving_mission_is_bounded_and_worse_than_the_perfect_model_law():
    """g(eta) compensated, no model: it dives (depth within 1 m of the 20 m way-point depth) but tracks
    every DOF worse than ASB with the perfect model."""
    from auvcosim.orchestrator.auv.closed_loop import run_closed_loop
    from auvcosim.orchestrator.auv.mission import Mission6Config

    pd = run_closed_loop(Mission6Config().with_case(ControllerCase.PD))
    assert all(np.all(np.isfinite(pd[n])) for n in ("z", "phi", "theta", "u", "w", "q", "tau_M"))
    assert np.abs(pd["theta"]).max() < math.radians(45.0) and 19.0 < pd["z"].max() < 21.0
    pf = run_closed_loop(Mission6Config().with_case(ControllerCase.ASB_PERFECT)).indices
    for row in ("J_uv", "J_r", "J_psi", "J_z", "J_phi", "J_theta"):
        assert pd.indices[row] > 100.0 * pf[row], (row, pd.indices[row], pf[row])

"""Properties of the parameter sets, the 3-DOF plant, the regressor (27) and the integrator."""
import math

import numpy as np
import pytest

from auvcosim.models.errors import ParameterError
from auvcosim.models.integration import IntegrationMethod, IntegratorConfig, integrate_step
from auvcosim.models.params import HEALEY_LIENARD, PAPER, NPSAUVParameters, parameter_set
from auvcosim.models.plant import kinetic_energy, nu_dot, vehicle_rhs
from auvcosim.models.regressor import regressor

SETS = [PAPER, HEALEY_LIENARD]
rng = np.random.default_rng(20261214)


def test_paper_dynamic_pressure_and_theta_as_printed():
    # App. B: q = 0.5 rho L^2 = 14045.0 kg/m
    assert PAPER.q == pytest.approx(14045.0, rel=1e-12)
    q, L = 14045.0, 5.3
    expected = [5443.4 + 7.6e-3 * q * L, 5443.4 + 5.5e-2 * q * L, 2038 + 3.4e-3 * q * L ** 3,
                0.0034 * q, 1.0e-1 * q, 1.6e-2 * q * L ** 2, -1.2e-3 * q * L, 7.4e-3 * q * L]
    np.testing.assert_allclose(PAPER.theta, expected, rtol=1e-12)


def test_healey_lienard_differs_in_exactly_three_values():
    diff = [f for f in ("m", "W", "Iz", "L", "rho", "Cd", "Xudot_nd", "Yvdot_nd", "Nrdot_nd",
                        "Yv_nd", "Nr_nd", "Yr_nd", "Nv_nd") if getattr(PAPER, f) != getattr(HEALEY_LIENARD, f)]
    assert diff == ["Iz", "Cd", "Yr_nd"]
    # docs/paper-notes.md "Parameters": total yaw inertia differs by a factor of about 2.3
    assert HEALEY_LIENARD.theta[2] / PAPER.theta[2] == pytest.approx(2.26, abs=0.02)


@pytest.mark.parametrize("p", SETS, ids=lambda p: p.name)
def test_mass_matrix_symmetric_positive_definite(p):
    np.testing.assert_array_equal(p.M, p.M.T)
    assert np.all(np.linalg.eigvalsh(p.M) > 0)


@pytest.mark.parametrize("p", SETS, ids=lambda p: p.name)
def test_coriolis_skew_symmetric_and_damping_dissipative(p):
    for _ in range(200):
        nu = rng.normal(scale=3.0, size=3)
        C = p.C(nu)
        np.testing.assert_array_equal(C, -C.T)
        x = rng.normal(size=3)
        assert abs(x @ C @ x) <= 1e-9 * (1 + np.abs(C).max() * (x @ x))
        assert nu @ p.D(nu) @ nu >= 0.0


@pytest.mark.parametrize("p", SETS, ids=lambda p: p.name)
def test_rhs_matches_matrix_form(p):
    for _ in range(100):
        nu = rng.normal(scale=2.0, size=3)
        tau = rng.normal(scale=1000.0, size=3)
        expected = np.linalg.solve(p.M, tau - p.C(nu) @ nu - p.D(nu) @ nu)
        np.testing.assert_allclose(nu_dot(nu, tau, p), expected, rtol=1e-12, atol=1e-14)


def test_rhs_is_pure():
    x = np.array([1.0, 2.0, 0.3, 1.0, 0.1, 0.01])
    tau = np.array([100.0, 10.0, 5.0])
    x_copy, tau_copy = x.copy(), tau.copy()
    out = vehicle_rhs(0.0, x, tau, PAPER)
    assert out is not x
    np.testing.assert_array_equal(x, x_copy)
    np.testing.assert_array_equal(tau, tau_copy)
    np.testing.assert_array_equal(out, vehicle_rhs(7.0, x, tau, PAPER))  # time invariant


@pytest.mark.parametrize("p", SETS, ids=lambda p: p.name)
def test_regressor_identity_27(p):
    """Y(r', r, nu) theta == M r' + C(nu) r + D(nu) r on random arguments (docs/paper-notes.md "Regressor, Appendix B")."""
    for _ in range(500):
        rdot, r, nu = rng.normal(scale=2.0, size=(3, 3))
        lhs = regressor(rdot, r, nu) @ p.theta
        rhs = p.M @ rdot + p.C(nu) @ r + p.D(nu) @ r
        np.testing.assert_allclose(lhs, rhs, rtol=1e-12, atol=1e-9)


def test_regressor_is_linear_in_theta_for_any_parameter_vector():
    # Identity must hold for any theta, not only the shipped ones: rebuild M, C, D from a random theta.
    for _ in range(100):
        th = rng.uniform(1.0, 100.0, size=8)
        rdot, r, nu = rng.normal(size=(3, 3))
        M = np.diag(th[:3])
        C = np.array([[0, 0, -th[1] * nu[1]], [0, 0, th[0] * nu[0]], [th[1] * nu[1], -th[0] * nu[0], 0]])
        D = np.array([[th[3] * abs(nu[0]), 0, 0], [0, th[4], th[6]], [0, th[7], th[5]]])
        np.testing.assert_allclose(regressor(rdot, r, nu) @ th, M @ rdot + C @ r + D @ r, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("p", SETS, ids=lambda p: p.name)
def test_unforced_kinetic_energy_never_increases(p):
    x = np.array([0.0, 0.0, 0.5, 2.0, -0.5, 0.2])
    cfg = IntegratorConfig(max_step=0.01)
    energy = [kinetic_energy(x[3:], p)]
    for k in range(400):
        x = integrate_step(vehicle_rhs, 0.5 * k, x, 0.5, np.zeros(3), p, cfg)
        energy.append(kinetic_energy(x[3:], p))
    e = np.array(energy)
    assert np.all(np.diff(e) <= 1e-12 * e[0])
    assert e[-1] < 0.5 * e[0]  # and damping really dissipates


def test_energy_conserved_without_damping():
    p = PAPER.with_values(Cd=0.0, Yv_nd=0.0, Nr_nd=0.0, Yr_nd=0.0, Nv_nd=0.0)
    x = np.array([0.0, 0.0, 0.0, 1.5, 0.3, 0.1])
    e0 = kinetic_energy(x[3:], p)
    for k in range(40):
        x = integrate_step(vehicle_rhs, 0.5 * k, x, 0.5, np.zeros(3), p, IntegratorConfig(max_step=0.01))
    assert kinetic_energy(x[3:], p) == pytest.approx(e0, rel=1e-9)


def test_rk4_fourth_order_convergence_and_adaptive_agreement():
    x0 = np.array([0.0, 0.0, 0.2, 1.0, 0.2, 0.05])
    tau = np.array([300.0, 200.0, 500.0])
    ref = integrate_step(vehicle_rhs, 0.0, x0, 0.5, tau, PAPER,
                         IntegratorConfig(method=IntegrationMethod.DOP853, rtol=1e-12, atol=1e-14))
    errs = [np.abs(integrate_step(vehicle_rhs, 0.0, x0, 0.5, tau, PAPER, IntegratorConfig(max_step=dt)) - ref).max()
            for dt in (0.5, 0.25, 0.125)]
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    assert all(12.0 < q < 20.0 for q in ratios), ratios  # 2^4 = 16
    rk45 = integrate_step(vehicle_rhs, 0.0, x0, 0.5, tau, PAPER, IntegratorConfig(method="rk45", rtol=1e-10, atol=1e-12))
    np.testing.assert_allclose(rk45, ref, rtol=1e-8, atol=1e-10)


def test_any_communication_step_size():
    x0 = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0])
    tau = np.array([50.0, 0.0, 0.0])
    one = integrate_step(vehicle_rhs, 0.0, x0, 0.3, tau, PAPER)
    two = integrate_step(vehicle_rhs, 0.15, integrate_step(vehicle_rhs, 0.0, x0, 0.15, tau, PAPER), 0.15, tau, PAPER)
    np.testing.assert_allclose(one, two, rtol=1e-10)
    with pytest.raises(ParameterError, match="h = 0.0"):
        integrate_step(vehicle_rhs, 0.0, x0, 0.0, tau, PAPER)


@pytest.mark.parametrize("field,value", [("m", -1.0), ("Iz", 0.0), ("L", math.nan), ("rho", math.inf), ("Cd", -0.1)])
def test_bad_parameters_name_the_field(field, value):
    with pytest.raises(ParameterError) as info:
        PAPER.with_values(**{field: value})
    assert field in str(info.value) and str(value) in str(info.value)


def test_all_problems_reported_at_once_and_non_pd_mass():
    with pytest.raises(ParameterError) as info:
        NPSAUVParameters(m=-1.0, Iz=float("nan"), L=-2.0)
    assert len(info.value.problems) == 3
    with pytest.raises(ParameterError, match="positive definite"):
        PAPER.with_values(Nrdot_nd=+1.0)  # Iz - N_rdot < 0
    with pytest.raises(ParameterError, match="not one of"):
        parameter_set("nps2")
    with pytest.raises(ParameterError, match="max_step"):
        IntegratorConfig(max_step=-1.0)


def test_parameter_sets_are_frozen():
    with pytest.raises(Exception):
        PAPER.m = 1.0
    with pytest.raises(ValueError):
        PAPER.theta[0] = 1.0

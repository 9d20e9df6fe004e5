"""The 6-DOF NPS AUV II (models/npsauv6.py): the Appendix-A set (item 1) and the Healey & Lienard plant (item 2)."""
import math

import numpy as np
import pytest

from auvcosim.models.errors import ParameterError
from auvcosim.models.integration import rk4_step
from auvcosim.models.npsauv6 import (
    HL_COEFFICIENTS,
    HL_PLANT,
    NPSAUV_6DOF,
    Linearisation,
    coriolis_linearisation,
    cross_flow_forces,
    hl_forces,
    hl_linear_derivatives,
    hl_nu_dot,
    hl_rhs,
    npsauv_appendix_a,
)
from auvcosim.models.sixdof import (
    coriolis_force,
    coriolis_matrix,
    kinetic_energy,
    potential_energy,
    restoring,
    sixdof_nu_dot,
    sixdof_rhs,
)

P = NPSAUV_6DOF
C = HL_COEFFICIENTS
NU0 = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])


def random_nu(rng, scale=1.0):
    return rng.uniform(-1, 1, 6) * scale * np.array([2.0, 1.0, 1.0, 0.5, 0.5, 0.5])


def test_rigid_body_and_added_mass_entries():
    r3, r4, r5 = C.r(3), C.r(4), C.r(5)
    M = P.M
    assert np.array_equal(M, M.T) and np.linalg.eigvalsh(M)[0] > 0.0       # property 1
    assert M[0, 0] == pytest.approx(5454.54 - (-7.6e-3) * r3, rel=1e-15)
    assert M[0, 4] == pytest.approx(5454.54 * 0.061, rel=1e-15)              # m z_G (X, q')
    assert M[1, 3] == pytest.approx(-5454.54 * 0.061 - 1.2e-4 * r4, rel=1e-15)  # -m z_G - Y_pdot
    assert M[3, 4] == pytest.approx(13.58, rel=1e-15)                        # -I_xy
    assert M[4, 4] == pytest.approx(13587.0 + 1.7e-2 * r5, rel=1e-15)
    assert M[2, 4] == pytest.approx(6.8e-3 * r4, rel=1e-15)                  # -Z_qdot
    assert (P.W, P.B, float(P.r_G[2])) == (53400.0, 53400.0, 0.061)
    assert np.array_equal(HL_PLANT.M, P.M)                                   # items 1 and 2 share M


def test_coriolis_skew_and_damping_dissipative():
    rng = np.random.default_rng(1)
    for _ in range(300):
        nu = random_nu(rng, rng.uniform(0.01, 3.0))
        Cm = P.C(nu)
        assert np.array_equal(Cm, -Cm.T)                                     # property 2
        assert float(nu @ P.D(nu) @ nu) >= 0.0                               # property 3
        np.testing.assert_allclose(coriolis_force(P.M, nu), Cm @ nu, rtol=1e-12, atol=1e-9)


def test_energy_balance_along_random_trajectories():
    """d(T + V)/dt = nu^T tau - nu^T D(nu) nu, pointwise and integrated over 10 s of RK4."""
    rng = np.random.default_rng(2)
    for _ in range(3):
        x = np.concatenate(([0, 0, 5.0], rng.uniform(-0.3, 0.3, 3), random_nu(rng, 0.5)))
        tau = rng.uniform(-1, 1, 6) * np.array([500, 500, 500, 200, 500, 200])
        h, n = 0.01, 1000
        energy = lambda s: kinetic_energy(s[6:], P) + potential_energy(s[:6], P)  # noqa: E731
        power = []
        e0 = energy(x)
        for k in range(n + 1):
            nu = x[6:]
            acc = sixdof_nu_dot(x[:6], nu, tau, P)
            p_k = float(nu @ tau - nu @ P.D(nu) @ nu)
            # pointwise: nu^T M nu' + g^T nu
            lhs = float(nu @ P.M @ acc + restoring(x[:6], P) @ nu)
            assert lhs == pytest.approx(p_k, rel=1e-9, abs=1e-9 * abs(float(nu @ tau)) + 1e-9)
            power.append(p_k)
            if k < n:
                x = rk4_step(sixdof_rhs, k * h, x, h, tau, P, 1)
        w = np.ones(n + 1)
        w[1:-1:2], w[2:-1:2] = 4.0, 2.0                                      # Simpson
        work = float(np.dot(w, power) * h / 3.0)
        assert energy(x) - e0 == pytest.approx(work, rel=1e-6)


def test_static_roll_and_pitch_stability_from_z_G():
    zW = 0.061 * 53400.0
    for k in (3, 4):
        eps = 1e-6
        e = np.zeros(6)
        e[k] = eps
        dg = (restoring(e, P)[k] - restoring(-e, P)[k]) / (2 * eps)
        assert dg == pytest.approx(zW, rel=1e-9)                               # restoring stiffness z_G W > 0
    rng = np.random.default_rng(3)
    v0 = potential_energy(np.zeros(6), P)
    for _ in range(100):
        eta = np.array([0, 0, 0, *rng.uniform(-1.2, 1.2, 2), rng.uniform(-3, 3)])
        assert potential_energy(eta, P) > v0                                   # minimum at level attitude


def test_same_linearisation_as_healey_lienard_at_nominal_speed():
    """The rule of item 1: its hydrodynamic + Coriolis force has the Jacobian of item 2's at nu0."""
    def f1(nu):
        return -coriolis_force(P.M, nu) - (P.D_l @ nu + P.D_q @ (np.abs(nu) * nu))

    def f2(nu):
        return hl_forces(nu) - coriolis_force(HL_PLANT.rigid.M_RB, nu)

    eps = 1e-6
    for j in range(6):
        e = np.zeros(6)
        e[j] = eps
        d1 = (f1(NU0 + e) - f1(NU0 - e)) / (2 * eps)
        d2 = (f2(NU0 + e) - f2(NU0 - e)) / (2 * eps)
        np.testing.assert_allclose(d1, d2, rtol=1e-6, atol=1e-6 * 1e4)
    np.testing.assert_allclose(f1(NU0), f2(NU0), rtol=1e-13)                  # straight flight: the drag
    # the paper's rule takes the derivatives as they are: D_l = -A
    pb = npsauv_appendix_a(rule=Linearisation.APPENDIX_B)
    assert np.array_equal(pb.D_l, -hl_linear_derivatives())
    lin = coriolis_linearisation(P.M_A, NU0)
    lin[:, 0] = 0.0
    np.testing.assert_allclose(P.D_l, pb.D_l - lin, rtol=1e-12, atol=1e-6)
    assert np.linalg.eigvalsh(0.5 * (P.D_l + P.D_l.T))[0] >= -1e-9             # still PSD


def test_item1_agrees_with_item2_near_nominal_speed():
    """Tolerance: within +-1 cm/s of U0 = 1 m/s, |v|, |w| <= 1 cm/s, |p|, |q|, |r| <= 0.002 rad/s and
    |phi|, |theta| <= 0.1 rad, the force difference |M (nu1' - nu2')| is at most 2 % of item 1's force
    change from straight flight |M (nu1' - nu1'(nu0))|; the difference is second order (halving the
    perturbation divides it by ~4)."""
    rng = np.random.default_rng(4)
    scale = np.array([1, 1, 1, 0.2, 0.2, 0.2])
    worst = {}
    a0 = sixdof_nu_dot(np.zeros(6), NU0, np.zeros(6), P)
    for eps in (0.01, 0.005):
        ratios, diffs = [], []
        for _ in range(200):
            d = rng.uniform(-1, 1, 6) * eps * scale
            eta = np.array([0, 0, 0, *rng.uniform(-0.1, 0.1, 3)])
            a1 = sixdof_nu_dot(eta, NU0 + d, np.zeros(6), P)
            a2 = hl_nu_dot(eta, NU0 + d, np.zeros(6), HL_PLANT)
            a1l = sixdof_nu_dot(np.zeros(6), NU0 + d, np.zeros(6), P)
            a2l = hl_nu_dot(np.zeros(6), NU0 + d, np.zeros(6), HL_PLANT)
            ratios.append(np.linalg.norm(P.M @ (a1 - a2)) / np.linalg.norm(P.M @ (a1 - a0)))
            diffs.append(np.linalg.norm(P.M @ (a1l - a2l)) / eps ** 2)
        worst[eps] = (max(ratios), float(np.median(diffs)))
    assert worst[0.01][0] <= 0.02
    assert worst[0.005][0] <= 0.01
    assert worst[0.005][1] == pytest.approx(worst[0.01][1], rel=0.3)            # |diff| ~ eps^2


def test_cross_flow_strips_only_dissipate():
    rng = np.random.default_rng(5)
    k = 0.5 * C.rho * C.c_cf * C.dx
    for _ in range(200):
        v, w, q, r = rng.uniform(-1, 1, 4) * np.array([1, 1, 0.3, 0.3])
        Y, Z, M, N = cross_flow_forces(v, w, q, r)
        ucf = [math.hypot(v + x * r, w - x * q) for x in C.stations]
        assert Y * v + Z * w + M * q + N * r == pytest.approx(-k * sum(u ** 3 for u in ucf), rel=1e-12)
    Y, Z, M, N = cross_flow_forces(0.3, 0.0, 0.0, 0.0)
    assert Y == pytest.approx(-P.D_q[1, 1] * 0.09, rel=1e-14) and Z == M == 0.0 and abs(N) < 1e-10
    Y, Z, M, N = cross_flow_forces(0.0, 0.0, 0.2, 0.0)
    assert M == pytest.approx(-P.D_q[4, 4] * 0.04, rel=1e-14)


def test_healey_lienard_pure_surge_is_drag_only_and_rhs_is_pure():
    f = hl_forces([1.5, 0, 0, 0, 0, 0])
    assert f[0] == pytest.approx(-0.00385 * C.r(2) * 2.25, rel=1e-15) and np.all(f[1:] == 0.0)
    x = np.array([1, 2, 3, 0.1, -0.1, 0.5, 1.0, 0.1, -0.05, 0.01, 0.02, -0.03])
    xc, tau = x.copy(), np.ones(6)
    out = hl_rhs(0.0, x, tau)
    assert np.array_equal(x, xc) and out.shape == (12,)
    np.testing.assert_allclose(HL_PLANT.M @ out[6:], tau + hl_forces(x[6:]) - coriolis_matrix(HL_PLANT.rigid.M_RB, x[6:]) @ x[6:]
                               - restoring(x[:6], HL_PLANT.rigid), rtol=1e-10, atol=1e-8)


def test_bad_nominal_speed_is_a_clear_error():
    with pytest.raises(ParameterError, match="U0"):
        npsauv_appendix_a(U0=0.0)


def test_fast_rk4_paths_are_the_generic_rk4_bit_for_bit():
    """integrate_step takes the float RK4 of sixdof_rhs / hl_rhs (``_rk4_fast``): the same bits as the
    generic rk4_step on the public right-hand sides."""
    from auvcosim.models.integration import IntegratorConfig, integrate_step

    rng = np.random.default_rng(6)
    for rhs, p in ((sixdof_rhs, P), (hl_rhs, HL_PLANT)):
        assert getattr(rhs, "_rk4_fast", None) is not None
        for _ in range(30):
            x = np.concatenate((rng.normal(size=3) * 10, rng.uniform(-0.5, 0.5, 3), random_nu(rng, 0.5)))
            tau = rng.normal(size=6) * 500.0
            a = integrate_step(rhs, 0.0, x, 0.5, tau, p, IntegratorConfig(max_step=0.1))
            b = rk4_step(rhs, 0.0, x, 0.5, tau, p, 5)
            assert np.array_equal(a, b)

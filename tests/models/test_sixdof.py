"""Properties of the general 6-DOF model of Appendix A (models/sixdof.py).

Model properties 1-3 of App. A, the corrected entries of (56), Kirchhoff's form of (57), the
standard form of (58), reduction to the 3-DOF plant of App. B, and energy balance.
"""
import math

import numpy as np
import pytest

from auvcosim.models.errors import ParameterError
from auvcosim.models.integration import rk4_step
from auvcosim.models.kinematics import J1, skew
from auvcosim.models.params import HEALEY_LIENARD, PAPER
from auvcosim.models.plant import vehicle_rhs
from auvcosim.models.sixdof import (
    HORIZONTAL_INPUT_INDICES,
    HORIZONTAL_STATE_INDICES,
    NPSVerticalPlaceholders,
    SixDOFParameters,
    added_mass_from_sname,
    coriolis_matrix,
    kinetic_energy,
    potential_energy,
    restoring,
    sixdof_from_nps,
    sixdof_nu_dot,
    sixdof_rhs,
    state_from_3dof,
    tau_from_3dof,
)

NPS_SETS = [PAPER, HEALEY_LIENARD]
H3 = list(HORIZONTAL_STATE_INDICES)
ZERO6 = np.zeros((6, 6))


def random_set(rng, *, damping=False, W=1.0e4, B=1.0e4, r_B=None, scale=1.0):
    """A random, physically consistent, fully coupled 6-DOF set (all M blocks non-zero)."""
    m = rng.uniform(500.0, 5000.0)
    r_G = rng.uniform(-0.2, 0.2, 3)
    A = rng.normal(size=(3, 3))
    I_G = 0.2 * m * (A @ A.T + 0.5 * np.eye(3))      # inertia about CG, SPD
    S = skew(r_G)
    I0 = I_G - m * (S @ S)                            # parallel-axis theorem, about CO
    Bm = rng.normal(size=(6, 6))
    MA = 0.05 * m * (Bm @ Bm.T)                        # SPD added mass, all couplings
    DL, DQ = ZERO6, ZERO6
    if damping:
        C = rng.normal(size=(6, 6))
        K = rng.normal(size=(6, 6))
        DL = scale * 100.0 * (C @ C.T + (K - K.T))     # PSD symmetric part + any skew part
        off = rng.uniform(-1.0, 1.0, (6, 6)) * scale * 20.0
        np.fill_diagonal(off, 0.0)
        A_ = np.abs(off)
        diag = A_.sum(axis=1) / 3.0 + 2.0 * A_.sum(axis=0) / 3.0   # exactly on the Young bound
        DQ = off + np.diag(diag)
    return SixDOFParameters(m=m, Ix=I0[0, 0], Iy=I0[1, 1], Iz=I0[2, 2], Ixy=-I0[0, 1], Iyz=-I0[1, 2],
                            Izx=-I0[0, 2], r_G=r_G, r_B=r_G if r_B is None else r_B, M_A=MA, D_l=DL,
                            D_q=DQ, W=W, B=B)


@pytest.fixture(scope="module")
def coupled_sets():
    rng = np.random.default_rng(560057)
    return [random_set(rng) for _ in range(20)]


# --- property 1: M = M^T > 0, and eq. (56) entry by entry ------------------------------------------

def test_M_is_symmetric_positive_definite(coupled_sets):
    for p in coupled_sets + [sixdof_from_nps(s) for s in NPS_SETS]:
        assert np.array_equal(p.M, p.M.T)                       # bit-symmetric
        assert np.linalg.eigvalsh(p.M)[0] > 0.0
        np.testing.assert_allclose(p.M_inv @ p.M, np.eye(6), atol=1e-12)


def test_M_reproduces_eq56_with_the_two_scan_typos_corrected():
    rng = np.random.default_rng(56)
    names = [f"{F}_{v}dot" for i, F in enumerate("XYZKMN") for v in "uvwpqr"[i:]]   # 21 upper entries
    coeff = {n: float(rng.uniform(-50.0, 50.0)) for n in names}
    c = lambda n: coeff[n]  # noqa: E731
    m, (xG, yG, zG) = 800.0, (0.03, -0.02, 0.07)
    Ix, Iy, Iz, Ixy, Iyz, Izx = 600.0, 2500.0, 2600.0, 3.0, -4.0, 5.0
    p = SixDOFParameters(m=m, Ix=Ix, Iy=Iy, Iz=Iz, Ixy=Ixy, Iyz=Iyz, Izx=Izx, r_G=(xG, yG, zG),
                         M_A=added_mass_from_sname(coeff), D_l=ZERO6, D_q=ZERO6, W=7848.0, B=7848.0)
    # (56) as printed, row by row, with the scan's "z_G - X_qdot" read as "m z_G - X_qdot" and the
    # row-6 "m x_G - Z_rdot" read as "m x_G - Y_rdot" (symmetric partner of M[1, 5]).
    expected = np.array([
        [m - c("X_udot"), -c("X_vdot"), -c("X_wdot"), -c("X_pdot"), m * zG - c("X_qdot"), -m * yG - c("X_rdot")],
        [-c("X_vdot"), m - c("Y_vdot"), -c("Y_wdot"), -m * zG - c("Y_pdot"), -c("Y_qdot"), m * xG - c("Y_rdot")],
        [-c("X_wdot"), -c("Y_wdot"), m - c("Z_wdot"), m * yG - c("Z_pdot"), -m * xG - c("Z_qdot"), -c("Z_rdot")],
        [-c("X_pdot"), -m * zG - c("Y_pdot"), m * yG - c("Z_pdot"), Ix - c("K_pdot"), -Ixy - c("K_qdot"), -Izx - c("K_rdot")],
        [m * zG - c("X_qdot"), -c("Y_qdot"), -m * xG - c("Z_qdot"), -Ixy - c("K_qdot"), Iy - c("M_qdot"), -Iyz - c("M_rdot")],
        [-m * yG - c("X_rdot"), m * xG - c("Y_rdot"), -c("Z_rdot"), -Izx - c("K_rdot"), -Iyz - c("M_rdot"), Iz - c("N_rdot")],
    ])
    np.testing.assert_allclose(p.M, expected, rtol=1e-14, atol=1e-12)


def test_sname_lower_triangle_names_are_symmetric_partners_and_conflicts_are_rejected():
    a = added_mass_from_sname({"X_vdot": -10.0, "N_vdot": 3.0})
    b = added_mass_from_sname({"Y_udot": -10.0, "Y_rdot": 3.0})
    assert np.array_equal(a, b) and np.array_equal(a, a.T)
    assert a[0, 1] == 10.0 and a[5, 1] == -3.0 and np.count_nonzero(a) == 4
    with pytest.raises(ParameterError) as err:
        added_mass_from_sname({"X_vdot": -10.0, "Y_udot": -11.0, "Q_udot": 1.0, "X_udot": math.nan})
    assert len(err.value.problems) == 3
    msg = str(err.value)
    assert "X_vdot" in msg and "Y_udot" in msg and "Q_udot" in msg and "X_udot" in msg


def test_validation_reports_every_problem_at_once():
    p = sixdof_from_nps(PAPER)
    with pytest.raises(ParameterError) as err:
        p.with_values(Iy=-1.0, B=math.inf, r_B=(0.0, 0.0), D_l=-np.eye(6))
    probs = err.value.problems
    assert len(probs) == 4
    assert any(s.startswith("Iy = -1.0") for s in probs)
    assert any(s.startswith("B = inf") for s in probs)
    assert any("r_B has shape (2,)" in s for s in probs)
    assert any("D_l" in s and "-1.0" in s for s in probs)


def test_validation_names_the_smallest_eigenvalue_of_a_non_positive_M():
    p = sixdof_from_nps(PAPER)
    MA = p.M_A.copy()
    MA[0, 0] = -p.m - 100.0                       # surge: m - X_udot = -100 kg
    with pytest.raises(ParameterError) as err:
        p.with_values(M_A=MA)
    lam = float(np.linalg.eigvalsh(p.M_RB + MA)[0])
    assert lam == pytest.approx(-100.0)
    assert f"smallest eigenvalue {lam!r}" in str(err.value)


def test_validation_rejects_asymmetric_added_mass_and_inconsistent_rigid_body():
    p = sixdof_from_nps(PAPER)
    MA = p.M_A.copy()
    MA[1, 5] += 1.0
    with pytest.raises(ParameterError, match=r"M_A is not symmetric: M_A\[1,5\]"):
        p.with_values(M_A=MA)
    # z_G = 1 m with Ix = 10 kg m^2: I_G = I_0 - m z_G^2 < 0 in roll
    with pytest.raises(ParameterError, match="inertia about the CG"):
        p.with_values(r_G=(0.0, 0.0, 1.0), Ix=10.0)


def test_validation_rejects_quadratic_damping_that_can_generate_energy():
    p = sixdof_from_nps(PAPER)
    DQ = p.D_q.copy()
    DQ[0, 1] = 10.0          # surge force from v|v|; D_q[1,1] = 0 < (2/3) * 10 violates the bound
    with pytest.raises(ParameterError, match=r"D_q\[1,1\]") as err:
        p.with_values(D_q=DQ)
    assert len(err.value.problems) == 1      # D_q[0,0] = Cd q = 47.8 >= 10/3 passes
    # and the rejected quadratic damping really can generate energy: u < 0, v large
    nu = np.array([-1.0, 5.0, 0, 0, 0, 0])
    assert nu @ (DQ * np.abs(nu)[None, :]) @ nu < 0.0


# --- property 2: C(nu) = -C(nu)^T, eq. (57) ----------------------------------------------------------

def test_C_is_skew_symmetric_and_x_C_x_vanishes(coupled_sets):
    rng = np.random.default_rng(57)
    for p in coupled_sets + [sixdof_from_nps(s) for s in NPS_SETS]:
        for _ in range(50):
            nu = rng.normal(size=6) * rng.choice([1e-3, 1.0, 10.0])
            C = p.C(nu)
            assert np.array_equal(C, -C.T)                      # exactly skew
            assert np.all(np.diag(C) == 0.0)
            x = rng.normal(size=6)
            assert abs(x @ C @ x) <= 1e-13 * (x @ x) * np.abs(C).max()


def test_C_nu_is_kirchhoffs_equation(coupled_sets):
    """C(nu) nu = [omega x p_l, v x p_l + omega x h], p_l = M11 v + M12 omega, h = M21 v + M22 omega."""
    rng = np.random.default_rng(5757)
    for p in coupled_sets:
        M = p.M
        for _ in range(20):
            nu = rng.normal(size=6)
            v, w = nu[:3], nu[3:]
            pl = M[:3, :3] @ v + M[:3, 3:] @ w
            h = M[3:, :3] @ v + M[3:, 3:] @ w
            expected = np.concatenate((np.cross(w, pl), np.cross(v, pl) + np.cross(w, h)))
            np.testing.assert_allclose(p.C(nu) @ nu, expected, rtol=0, atol=1e-12 * np.abs(M).max() * (nu @ nu))
            # (57) is linear in M, so C(nu) = C_RB(nu) + C_A(nu) (Fossen's rigid-body / added-mass split)
            np.testing.assert_allclose(p.C(nu), coriolis_matrix(p.M_RB, nu) + coriolis_matrix(p.M_A, nu),
                                       rtol=0, atol=1e-12 * np.abs(M).max() * np.abs(nu).max())


# --- property 3: nu^T D(nu) nu >= 0 -------------------------------------------------------------------

@pytest.mark.parametrize("base", NPS_SETS, ids=lambda s: s.name)
def test_nps_damping_is_dissipative(base):
    p = sixdof_from_nps(base)
    rng = np.random.default_rng(3)
    for _ in range(2000):
        nu = rng.normal(size=6) * rng.choice([1e-3, 0.3, 3.0, 30.0])
        assert nu @ p.D(nu) @ nu >= 0.0
    # the sway-yaw block is not symmetric (Y_r != N_v), yet its symmetric part is PSD
    DL = p.D_l
    assert DL[1, 5] != DL[5, 1]
    assert np.linalg.eigvalsh(0.5 * (DL + DL.T))[0] >= 0.0


def test_validated_damping_is_dissipative_even_on_the_young_bound():
    rng = np.random.default_rng(33)
    for _ in range(10):
        p = random_set(rng, damping=True)
        for _ in range(200):
            nu = rng.normal(size=6) * rng.choice([1e-2, 1.0, 100.0])
            # quadratic part alone, the one guarded by the sufficient condition
            assert nu @ (p.D_q * np.abs(nu)[None, :]) @ nu >= -1e-12 * np.abs(p.D_q).max() * np.sum(np.abs(nu) ** 3)
            assert nu @ p.D(nu) @ nu >= -1e-12 * np.abs(p.D(nu)).max() * (nu @ nu)


# --- g(eta), eq. (58) ---------------------------------------------------------------------------------

def test_restoring_vanishes_when_neutral_and_cg_at_cb():
    rng = np.random.default_rng(58)
    base = sixdof_from_nps(PAPER)
    for _ in range(200):
        r = rng.uniform(-0.5, 0.5, 3)
        p = base.with_values(r_G=r, r_B=r, Ix=base.Ix + base.m, Iy=base.Iy + base.m, Iz=base.Iz + base.m)
        eta = rng.uniform(-math.pi, math.pi, 6)
        assert np.array_equal(restoring(eta, p), np.zeros(6))


def test_restoring_is_minus_weight_and_buoyancy_in_body_axes():
    rng = np.random.default_rng(580)
    base = sixdof_from_nps(PAPER)
    for _ in range(200):
        W, B = base.W, base.W * rng.uniform(0.9, 1.1)
        rG, rB = rng.uniform(-0.3, 0.3, 3), rng.uniform(-0.3, 0.3, 3)
        p = base.with_values(W=W, B=B, r_G=rG, r_B=rB, Ix=base.Ix + base.m, Iy=base.Iy + base.m,
                             Iz=base.Iz + base.m)
        eta = rng.uniform(-math.pi, math.pi, 6)
        R = J1(eta[3:6])
        fg = R.T @ np.array([0.0, 0.0, W])             # weight, body axes (NED: down = +z)
        fb = -R.T @ np.array([0.0, 0.0, B])            # buoyancy
        expected = -np.concatenate((fg + fb, np.cross(rG, fg) + np.cross(rB, fb)))
        np.testing.assert_allclose(p.g(eta), expected, rtol=0, atol=1e-12 * W)


# --- reduction to the 3-DOF plant of App. B -------------------------------------------------------

@pytest.mark.parametrize("base", NPS_SETS, ids=lambda s: s.name)
def test_equivalent_set_matches_appendix_b_matrices(base):
    p = sixdof_from_nps(base)
    assert np.array_equal(np.diag(p.M)[[0, 1, 5]], base.theta[:3])      # bit-equal masses
    assert np.count_nonzero(p.M - np.diag(np.diag(p.M))) == 0            # M diagonal
    assert p.W == p.B == base.W and not p.r_G.any() and not p.r_B.any()
    assert np.all(np.diag(p.M) > 0) and np.all(np.diag(p.D_l)[1:] > 0)  # placeholders positive
    assert p == sixdof_from_nps(base) and p != sixdof_from_nps(PAPER if base is HEALEY_LIENARD else HEALEY_LIENARD)
    rng = np.random.default_rng(4)
    for _ in range(100):
        nu3 = rng.normal(size=3)
        nu6 = tau_from_3dof(nu3)                   # same embedding for [u, v, r]
        sel = np.ix_(HORIZONTAL_INPUT_INDICES, HORIZONTAL_INPUT_INDICES)
        assert np.array_equal(p.C(nu6)[sel], base.C(nu3))
        assert np.array_equal(p.D(nu6)[sel], base.D(nu3))


@pytest.mark.parametrize("base", NPS_SETS, ids=lambda s: s.name)
def test_sixdof_rhs_reduces_to_vehicle_rhs_in_the_horizontal_plane(base):
    p = sixdof_from_nps(base)
    rng = np.random.default_rng(12 if base is PAPER else 13)
    for _ in range(1000):
        x3 = np.array([rng.uniform(-500, 500), rng.uniform(-500, 500), rng.uniform(-4 * math.pi, 4 * math.pi),
                       rng.uniform(-3, 3), rng.uniform(-1, 1), rng.uniform(-0.5, 0.5)])
        tau3 = rng.uniform(-1, 1, 3) * np.array([2e4, 2e4, 5e4])
        ref = vehicle_rhs(0.0, x3, tau3, base)
        out = sixdof_rhs(0.0, state_from_3dof(x3), tau_from_3dof(tau3), p)
        np.testing.assert_allclose(out[H3], ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
        # heave, roll, pitch: no velocity and, as (57) predicts for a diagonal M, no acceleration
        assert np.all(out[[2, 3, 4, 8, 9, 10]] == 0.0)


def test_products_of_inertia_give_gyroscopic_roll_pitch_moments_in_a_turn():
    """(57) with an off-diagonal M22: in the plane C(nu) nu [3:5] = (Iyz r^2, -Izx r^2) = omega x I_0 omega."""
    base = sixdof_from_nps(HEALEY_LIENARD)
    p = base.with_values(Izx=150.0, Iyz=-80.0)
    rng = np.random.default_rng(22)
    for _ in range(200):
        u, v, r = rng.uniform(-2, 2), rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5)
        nu = np.array([u, v, 0, 0, 0, r])
        Cnu = p.C(nu) @ nu
        I0 = p.M_RB[3:, 3:]
        omega = nu[3:]
        np.testing.assert_allclose(Cnu[3:5], [p.Iyz * r * r, -p.Izx * r * r], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(Cnu[3:5], np.cross(omega, I0 @ omega)[:2], rtol=1e-12, atol=1e-12)
        # the horizontal rows keep their 3-DOF values, heave gets nothing
        np.testing.assert_allclose(Cnu[[0, 1, 2, 5]], (base.C(nu) @ nu)[[0, 1, 2, 5]], rtol=1e-12, atol=1e-9)
        # and the rhs solves M nu' = tau - C nu - D nu with that C nu: roll/pitch accelerations appear
        tau = rng.uniform(-1e4, 1e4, 6)
        acc = sixdof_nu_dot(np.zeros(6), nu, tau, p)
        np.testing.assert_allclose(p.M @ acc, tau - Cnu - p.D(nu) @ nu, rtol=1e-10, atol=1e-8)
        if abs(r) > 0.05:
            assert np.abs(acc[3:5]).max() > 0.0


def test_centre_of_gravity_below_origin_gives_roll_moment_in_a_turn():
    """(57) with M12 = -m S(r_G), r_G = (0, 0, z_G): C(nu) nu [3:5] = (-m z_G u r, -m z_G v r)."""
    base = sixdof_from_nps(PAPER)
    zG = 0.061
    p = base.with_values(r_G=(0.0, 0.0, zG), r_B=(0.0, 0.0, zG))   # still g = 0 in the plane
    rng = np.random.default_rng(23)
    for _ in range(200):
        u, v, r = rng.uniform(-2, 2), rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5)
        nu = np.array([u, v, 0, 0, 0, r])
        Cnu = p.C(nu) @ nu
        np.testing.assert_allclose(Cnu[3:5], [-p.m * zG * u * r, -p.m * zG * v * r], rtol=1e-12, atol=1e-12)
        assert Cnu[2] == 0.0


def test_rhs_is_pure_and_stops_at_the_euler_singularity():
    p = sixdof_from_nps(PAPER)
    x = np.arange(12, dtype=float) * 0.1
    tau = np.ones(6)
    xc, tc = x.copy(), tau.copy()
    a = sixdof_rhs(0.0, x, tau, p)
    b = sixdof_rhs(7.0, x, tau, p)
    assert np.array_equal(x, xc) and np.array_equal(tau, tc)
    assert np.array_equal(a, b) and a is not x
    # parameters are frozen copies: mutating the caller's array does not change the set
    DL = np.array(p.D_l)
    q = p.with_values(D_l=DL)
    DL[1, 1] = -1e9
    assert q == p and not q.D_l.flags.writeable and not q.M.flags.writeable
    x[4] = math.pi / 2
    with pytest.raises(ValueError, match="singularity"):
        sixdof_rhs(0.0, x, tau, p)


def test_placeholders_are_validated():
    with pytest.raises(ParameterError) as err:
        NPSVerticalPlaceholders(Ix=0.0, Zw_nd=0.0, Mqdot_nd=0.1)
    assert len(err.value.problems) == 3


# --- energy ---------------------------------------------------------------------------------------

def _simulate(p, x0, h, t_end, energy):
    x, out = np.array(x0, dtype=float), []
    for k in range(int(round(t_end / h))):
        x = rk4_step(sixdof_rhs, k * h, x, h, np.zeros(6), p, 1)
        out.append(energy(x))
    return x, np.array(out)


def test_unforced_undamped_motion_conserves_kinetic_energy():
    rng = np.random.default_rng(2024)
    p = random_set(rng)                               # fully coupled M, g = 0 (W = B, r_G = r_B)
    x0 = np.zeros(12)
    x0[6:] = rng.uniform(-1, 1, 6) * np.array([1, 1, 1, 0.5, 0.5, 0.5])
    T = lambda x: kinetic_energy(x[6:], p)  # noqa: E731
    T0 = T(x0)
    drift = {}
    for h in (0.02, 0.01):
        x, e = _simulate(p, x0, h, 10.0, T)
        drift[h] = np.abs(e - T0).max() / T0
        assert not np.allclose(x[6:], x0[6:], atol=1e-2)          # the motion is not trivial
    assert drift[0.01] < 1e-9
    assert 8.0 < drift[0.02] / drift[0.01] < 32.0                # RK4 truncation error, O(h^4)


def test_unforced_undamped_motion_conserves_kinetic_plus_potential_energy():
    rng = np.random.default_rng(7)
    p = random_set(rng, W=1.0e4, B=1.02e4, r_B=np.array([0.0, 0.0, -0.3]))  # buoyant, CB above CG
    x0 = np.zeros(12)
    x0[3:5] = [0.3, -0.2]
    x0[6:] = rng.uniform(-0.3, 0.3, 6)
    E = lambda x: kinetic_energy(x[6:], p) + potential_energy(x[:6], p)  # noqa: E731
    x, e = _simulate(p, x0, 0.01, 10.0, E)
    scale = kinetic_energy(x0[6:], p) + abs(potential_energy(x0[:6], p))
    assert np.abs(e - E(x0)).max() < 1e-9 * scale
    assert abs(potential_energy(x[:6], p) - potential_energy(x0[:6], p)) > 0.1 * scale   # energy exchanged


def test_with_damping_energy_never_increases():
    rng = np.random.default_rng(8)
    p = random_set(rng, damping=True, W=1.0e4, B=1.0e4, r_B=np.array([0.0, 0.0, -0.2]), scale=0.3)
    x0 = np.zeros(12)
    x0[3:5] = [0.4, 0.2]
    x0[6:] = rng.uniform(-1, 1, 6)
    E = lambda x: kinetic_energy(x[6:], p) + potential_energy(x[:6], p)  # noqa: E731
    x, e = _simulate(p, x0, 0.01, 10.0, E)
    e = np.concatenate(([E(x0)], e))
    assert np.all(np.diff(e) <= 1e-12 * np.abs(e).max())
    assert e[0] - e[-1] > 0.5 * kinetic_energy(x0[6:], p)        # and it does dissipate


def test_nps_equivalent_coasts_down_like_the_3dof_plant():
    """A 20 s RK4 run in the plane stays in the plane and matches the 3-DOF trajectory."""
    for base in NPS_SETS:
        p = sixdof_from_nps(base)
        x3 = np.array([0.0, 0.0, 0.2, 2.0, 0.3, 0.1])
        tau3 = np.array([500.0, -300.0, 800.0])
        x6 = state_from_3dof(x3)
        for k in range(400):
            x3 = rk4_step(vehicle_rhs, 0.05 * k, x3, 0.05, tau3, base, 1)
            x6 = rk4_step(sixdof_rhs, 0.05 * k, x6, 0.05, tau_from_3dof(tau3), p, 1)
        np.testing.assert_allclose(x6[H3], x3, rtol=1e-10, atol=1e-10)
        assert np.all(x6[[2, 3, 4, 8, 9, 10]] == 0.0)


def test_compiled_deriv_is_the_loop_formulation_bit_for_bit():
    """The generated right-hand side (constants inlined) equals _sixdof_deriv / _accel exactly, on
    random states of every 6-DOF set (signed zeros included), and keeps the pitch-singularity error."""
    from auvcosim.models import sixdof as sd
    from auvcosim.models.npsauv6 import SIXDOF_PARAMETER_SETS, sixdof_parameter_set

    rng = np.random.default_rng(12)
    for name in SIXDOF_PARAMETER_SETS:
        p = sixdof_parameter_set(name)
        deriv = sd.compiled_deriv(p)
        for k in range(300):
            x = rng.normal(size=12) * rng.choice([1e-3, 1.0, 30.0], 12)
            tau = rng.normal(size=6) * 1e3
            if k % 5 == 0:
                x[8:12] = (0.0, -0.0, 0.0, -0.0)
            ref = sd._sixdof_deriv(x.tolist(), tau.tolist(), p)
            assert np.array(deriv(x.tolist(), tau.tolist())).tobytes() == np.array(ref).tobytes()
            acc = sd._accel(float(x[3]), float(x[4]), x[6:].tolist(), tau.tolist(), p.float_program)
            assert sd.sixdof_nu_dot(x[:6], x[6:], tau, p).tobytes() == np.array(acc).tobytes()
        with pytest.raises(ValueError, match="pitch theta"):
            deriv([0.0] * 4 + [math.pi / 2] + [0.0] * 7, [0.0] * 6)


def test_compiled_rk4_is_rk4_floats_bit_for_bit():
    from auvcosim.models import sixdof as sd
    from auvcosim.models.npsauv6 import NPSAUV_6DOF

    rng = np.random.default_rng(13)
    for p in (NPSAUV_6DOF, sixdof_from_nps(PAPER)):
        for n_sub in (1, 5):
            x0, tau = rng.normal(size=12) * 0.5, rng.normal(size=6) * 1e3
            ref = sd.rk4_floats(sd._sixdof_deriv, x0, 0.5, tau, p, n_sub)
            assert np.array(sd.compiled_rk4(p)(x0, 0.5, tau, n_sub)).tobytes() == ref.tobytes()
            assert sd._sixdof_rk4(0.0, x0, 0.5, tau, p, n_sub).tobytes() == ref.tobytes()

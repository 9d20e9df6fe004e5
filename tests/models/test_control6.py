"""6-DOF regressor (models/regressor6.py) and the 6-DOF ASB/DCAL laws with T(eta) (models/control6.py)."""
import math

import numpy as np
import pytest

from auvcosim.models import controllers as ctl
from auvcosim.models import control6 as c6
from auvcosim.models.errors import ParameterError
from auvcosim.models.integration import rk4_step
from auvcosim.models.kinematics import J, skew
from auvcosim.models.npsauv6 import NPSAUV_6DOF
from auvcosim.models.params import HEALEY_LIENARD, PAPER
from auvcosim.models.regressor import regressor
from auvcosim.models.regressor6 import RegressorStructure, planar_theta_indices, regressor6
from auvcosim.models.sixdof import SixDOFParameters, sixdof_from_nps, sixdof_nu_dot, sixdof_rhs

PLANE = [0, 1, 5]


def dense_set(rng):
    """A fully coupled set: every entry of M and D_l non-zero, D_q with off-diagonal entries."""
    m = 3000.0
    r_G = rng.uniform(-0.1, 0.1, 3)
    A = rng.normal(size=(3, 3))
    S = skew(r_G)
    I0 = 0.2 * m * (A @ A.T + np.eye(3)) - m * (S @ S)
    B = rng.normal(size=(6, 6))
    Cm, K = rng.normal(size=(6, 6)), rng.normal(size=(6, 6))
    off = rng.uniform(-1, 1, (6, 6)) * 20.0
    np.fill_diagonal(off, 0.0)
    DQ = off + np.diag(np.abs(off).sum(1) / 3 + 2 * np.abs(off).sum(0) / 3 + 1.0)
    return SixDOFParameters(m=m, Ix=I0[0, 0], Iy=I0[1, 1], Iz=I0[2, 2], Ixy=-I0[0, 1], Iyz=-I0[1, 2], Izx=-I0[0, 2],
                            r_G=r_G, r_B=r_G, M_A=0.05 * m * (B @ B.T), D_l=100 * (Cm @ Cm.T + K - K.T), D_q=DQ,
                            W=1e4, B=1e4)


@pytest.mark.parametrize("which", ["npsauv", "dense", "embedding"])
def test_regressor_identity_27_on_random_arguments(which):
    rng = np.random.default_rng(hash(which) % 1000)
    p = {"npsauv": NPSAUV_6DOF, "dense": dense_set(rng), "embedding": sixdof_from_nps(PAPER)}[which]
    S = RegressorStructure.of(p)
    theta = S.theta(p)
    if which == "dense":
        assert S.size == 21 + 36 + 36
    for _ in range(200):
        a, r, nu = rng.normal(size=(3, 6)) * rng.uniform(0.01, 3.0)
        lhs = p.M @ a + p.C(nu) @ r + p.D(nu) @ r
        np.testing.assert_allclose(regressor6(S, a, r, nu) @ theta, lhs, rtol=1e-12,
                                   atol=1e-12 * np.abs(lhs).max())
    assert len(S.names) == len(S.units) == S.size


def test_regressor_of_the_embedding_reduces_to_the_3dof_regressor():
    for base in (PAPER, HEALEY_LIENARD):
        p = sixdof_from_nps(base)
        S = RegressorStructure.of(p)
        idx = list(planar_theta_indices(S))
        assert np.array_equal(S.theta(p)[idx], base.theta)                   # bit-equal parameters
        rng = np.random.default_rng(7)
        lift = lambda z: np.array([z[0], z[1], 0, 0, 0, z[2]])  # noqa: E731
        for _ in range(200):
            a, r, nu = rng.normal(size=(3, 3))
            Y6 = regressor6(S, lift(a), lift(r), lift(nu))
            assert np.array_equal(Y6[PLANE][:, idx], regressor(a, r, nu))
            assert not np.any(np.delete(Y6, idx, axis=1)) and not np.any(Y6[[2, 3, 4]])


def test_theta_of_a_set_outside_the_structure_is_refused():
    S = RegressorStructure.of(sixdof_from_nps(PAPER))
    with pytest.raises(ValueError, match="outside"):
        S.theta(NPSAUV_6DOF)


def test_transform_rows_and_derivative():
    rng = np.random.default_rng(8)
    for _ in range(50):
        eta = np.array([*rng.uniform(-5, 5, 3), *rng.uniform(-1, 1, 2), rng.uniform(-3, 3)])
        nu = rng.normal(size=6)
        assert np.array_equal(c6.transform(eta, c6.ALL_POSITIONS), J(eta))          # T = J(eta)
        T = c6.transform(eta, c6.MISSION_COORDINATES)
        assert np.array_equal(T[:2], np.eye(6)[:2]) and np.array_equal(T[2:], J(eta)[2:])
        for pos in (c6.ALL_POSITIONS, c6.MISSION_COORDINATES):
            dt = 1e-6                                                           # T' along eta' = J nu
            e1 = eta + dt * (J(eta) @ nu)
            e0 = eta - dt * (J(eta) @ nu)
            fd = (c6.transform(e1, pos) - c6.transform(e0, pos)) / (2 * dt)
            np.testing.assert_allclose(c6.transform_dot(eta, nu, pos), fd, rtol=1e-6, atol=1e-6)
    level = np.array([3.0, 4.0, 10.0, 0.0, 0.0, 2.0])
    assert np.array_equal(c6.transform(level, c6.MISSION_COORDINATES), np.eye(6))  # case study: T = I


@pytest.mark.parametrize("theta", [math.radians(89.5), -math.pi / 2, math.pi / 2 + 1e-9])
def test_singular_transform_is_a_clear_error_never_a_nan(theta):
    eta = np.array([0, 0, 0, 0.1, theta, 0.3])
    for pos in (c6.ALL_POSITIONS, c6.MISSION_COORDINATES):
        with pytest.raises(c6.SingularTransformError, match=r"theta = .* deg is outside the allowed range \(-89, 89\)"):
            c6.transform(eta, pos)
    p = NPSAUV_6DOF
    S = RegressorStructure.of(p)
    with pytest.raises(ValueError, match="theta"):
        c6.controller6_step(S.theta(p), np.zeros(18), eta, np.zeros(6), 0.5, c6.Controller6Config(), p, S)
    with pytest.raises(c6.SingularTransformError, match="phi"):
        c6.transform(np.array([0, 0, 0, math.pi / 2, 0.0, 0]), c6.MISSION_COORDINATES)


@pytest.mark.parametrize("law", ["asb", "dcal"])
@pytest.mark.parametrize("mod", ["none", "sigma", "e1"])
def test_reduces_to_the_3dof_laws_in_the_plane(law, mod):
    p = sixdof_from_nps(HEALEY_LIENARD)
    S = RegressorStructure.of(p)
    idx = list(planar_theta_indices(S))
    rng = np.random.default_rng(9)
    for _ in range(50):
        th6 = S.theta(p) * rng.uniform(0.5, 1.5, S.size)
        th3 = th6[idx]
        cfg3 = ctl.ControllerConfig(law=law, Gamma=rng.uniform(1, 1e4, 8), K_f=rng.uniform(0, 100, 3),
                                    modification=mod, mod_gain=0.01 if mod != "none" else 0.0,
                                    theta_bar=tuple(th3) if mod != "none" else None)
        cfg6 = c6.config_from_3dof(ctl.ControllerConfig(law=law, Gamma=cfg3.array("Gamma"), K_f=cfg3.array("K_f"),
                                                        modification=mod, mod_gain=cfg3.mod_gain), S)
        if mod != "none":
            tb = np.array(th6)
            tb[idx] = th3
            from dataclasses import replace
            cfg6 = replace(cfg6, theta_bar=tuple(tb))
        des = rng.normal(size=7) * [1, 0.05, 0.01, 1, 0.02, 0.2, 0.02]
        meas = rng.normal(size=4) * [3, 1, 0.2, 0.05]
        t3, tau3, s3 = ctl.controller_step(th3, des, meas, 0.5, cfg3)
        psi_d, r_d, rdot_d, u_d, udot_d, v_d, vdot_d = des
        d6 = np.array([0, 0, 0, 0, 0, psi_d, u_d, v_d, 0, 0, 0, r_d, udot_d, vdot_d, 0, 0, 0, rdot_d])
        eta = np.array([5, 6, 0, 0, 0, meas[0]])
        nu = np.array([meas[1], meas[2], 0, 0, 0, meas[3]])
        t6, tau6, s6 = c6.controller6_step(th6, d6, eta, nu, 0.5, cfg6, p, S)
        np.testing.assert_allclose(tau6[PLANE], tau3, rtol=1e-13, atol=1e-10)
        assert np.all(tau6[[2, 3, 4]] == 0.0) and np.all(s6[[2, 3, 4]] == 0.0)
        np.testing.assert_allclose(s6[PLANE], s3, rtol=1e-15, atol=1e-15)
        np.testing.assert_allclose(t6[idx], t3, rtol=1e-13)
        rest = np.delete(np.arange(S.size), idx)
        assert np.array_equal(t6[rest], th6[rest])                                 # nothing else adapts


def test_asb_perfect_model_converges_with_all_positions_controlled():
    """T = J(eta): the printed laws (28)-(31). From an offset pose and no motion, the perfect-model ASB
    drives every coordinate to a constant set point (continuous-time-like: 0.05 s samples)."""
    p = NPSAUV_6DOF
    S = RegressorStructure.of(p)
    cfg = c6.Controller6Config(position=c6.ALL_POSITIONS, adaptive=False, Lambda=0.5, K_D=2e4)
    x = np.array([2.0, -1.0, 3.0, 0.3, -0.2, 0.5, 0, 0, 0, 0, 0, 0])
    target = np.array([0.0, 0.0, 5.0, 0.0, 0.1, -0.4])
    d = np.concatenate((target, np.zeros(12)))
    th = S.theta(p)
    h = 0.05
    for k in range(1600):
        th, tau, s = c6.controller6_step(th, d, x[:6], x[6:], h, cfg, p, S)
        x = rk4_step(sixdof_rhs, k * h, x, h, tau, p, 1)
    np.testing.assert_allclose(x[:6], target, atol=2e-3)
    assert np.abs(x[6:]).max() < 1e-3


def test_asb_perfect_model_error_dynamics():
    """With the exact model, tau = Y theta + g - T^T K s gives M (nu' - nu_r') + (C + D)(nu - nu_r) = -T^T K s
    at every sample: checked with the plant's own nu' (the identity behind (30))."""
    p = NPSAUV_6DOF
    S = RegressorStructure.of(p)
    rng = np.random.default_rng(10)
    cfg = c6.Controller6Config(adaptive=False, Lambda=rng.uniform(0.1, 1, 6), K_D=rng.uniform(1e3, 1e4, 6))
    for _ in range(50):
        eta = np.array([*rng.uniform(-5, 5, 3), *rng.uniform(-0.5, 0.5, 3)])
        nu = rng.normal(size=6) * 0.3
        d = rng.normal(size=18) * 0.2
        _, tau, s = c6.controller6_step(S.theta(p), d, eta, nu, 0.5, cfg, p, S)
        T = c6.transform(eta, cfg.position)
        e_p, e_v = c6.tracking_errors6(d, eta, nu, T, cfg.position)
        lam = cfg.array("Lambda")
        nu_r = np.linalg.solve(T, d[6:12] - lam * e_p)
        nu_r_dot = np.linalg.solve(T, d[12:18] - lam * e_v - c6.transform_dot(eta, nu, cfg.position) @ nu_r)
        acc = sixdof_nu_dot(eta, nu, tau, p)
        lhs = p.M @ (acc - nu_r_dot) + (p.C(nu) + p.D(nu)) @ (nu - nu_r)
        np.testing.assert_allclose(lhs, -T.T @ (cfg.array("K_D") * s), rtol=1e-8, atol=1e-6)
        np.testing.assert_allclose(T @ (nu - nu_r), s, rtol=1e-10, atol=1e-12)


def test_bad_configuration_lists_every_problem():
    with pytest.raises(ParameterError) as exc:
        c6.Controller6Config(Lambda=-1.0, K_D=(1, 2), Gamma=-3.0, position=(True,) * 5)
    text = str(exc.value)
    for word in ("Lambda[0]", "K_D has shape", "Gamma[0]", "position"):
        assert word in text
    S = RegressorStructure.of(NPSAUV_6DOF)
    with pytest.raises(ParameterError, match="Gamma has shape"):
        c6.Controller6Config(Gamma=np.ones(3)).gamma(S.size)


def test_float_regressor_products_equal_the_matrix_ones():
    """regressor6_times / regressor6_transpose_times = Y theta / Y^T z to 1e-13 of |Y| |x| (dense set too)."""
    from auvcosim.models.regressor6 import regressor6_times, regressor6_transpose_times

    rng = np.random.default_rng(21)
    for p in (NPSAUV_6DOF, sixdof_from_nps(PAPER), dense_set(rng)):
        S = RegressorStructure.of(p)
        th = np.array(S.theta(p)) * rng.uniform(0.5, 1.5, S.size)
        for _ in range(100):
            a, r, nu, z = (rng.normal(size=6) * rng.choice([1e-3, 1.0, 10.0], 6) for _ in range(4))
            Y = regressor6(S, a, r, nu)
            y = np.array(regressor6_times(S, th.tolist(), a.tolist(), r.tolist(), nu.tolist()))
            yt = np.array(regressor6_transpose_times(S, z.tolist(), a.tolist(), r.tolist(), nu.tolist()))
            assert np.all(np.abs(y - Y @ th) <= 1e-13 * (np.abs(Y) @ np.abs(th)))
            assert np.all(np.abs(yt - Y.T @ z) <= 1e-13 * (np.abs(Y.T) @ np.abs(z)))


@pytest.mark.parametrize("law", ["asb", "dcal", "pd"])
def test_float_controller_equals_the_numpy_formulation(law):
    """controller6_step (floats, block T) = controller6_step_reference (numpy) to 1e-12 of each output's
    largest entry, on random states, gains and controlled coordinates, adaptive with each modification."""
    rng = np.random.default_rng({"asb": 22, "dcal": 23, "pd": 24}[law])
    for p in (NPSAUV_6DOF, sixdof_from_nps(PAPER), dense_set(rng)):
        S = RegressorStructure.of(p)
        th0 = np.array(S.theta(p))
        for k, pos in enumerate((c6.MISSION_COORDINATES, c6.ALL_POSITIONS, (False,) * 6,
                                 (True, False, True, False, True, False))):
            mod = list(ctl.Modification)[k % 3]
            cfg = c6.Controller6Config(law=law, adaptive=k != 3, position=pos, Lambda=rng.uniform(0.05, 0.5, 6),
                                       K_D=rng.uniform(1e3, 3e4, 6), K_f=rng.uniform(0.0, 10.0, 6),
                                       Gamma=rng.uniform(1.0, 100.0, S.size), modification=mod,
                                       mod_gain=0.0 if mod is ctl.Modification.NONE else 0.1,
                                       theta_bar=tuple(0.9 * th0))
            for _ in range(25):
                d = rng.normal(size=18) * rng.choice([0.01, 1.0, 10.0], 18)
                d[3:6] = rng.uniform(-1.2, 1.2, 3)          # desired attitude inside the accepted pitch range
                eta = np.concatenate((rng.normal(size=3) * 10.0, rng.uniform(-1.2, 1.2, 3) * (1.0, 1.0, 3.0)))
                nu = rng.normal(size=6) * rng.choice([0.01, 1.0], 6)
                th = th0 * rng.uniform(0.5, 1.5, S.size)
                ref = c6.controller6_step_reference(th, d, eta, nu, 0.5, cfg, p, S)
                out = c6.controller6_step(th, d, eta, nu, 0.5, cfg, p, S)
                for a, b in zip(ref, out):
                    assert b.shape == a.shape
                    assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(a))


# -- the law dispatch: an unknown law is refused, never run as DCAL (issue: the `else:` branches) --------

def _with_law(cfg, law):
    """The configuration with a law no step function has a branch for (as a law added to ControlLaw
    without its step would be): frozen, so set past the dataclass."""
    object.__setattr__(cfg, "law", law)
    return cfg


@pytest.mark.parametrize("law", ["lqr", 3, None])
def test_an_unknown_law_is_refused_by_every_step_never_run_as_dcal(law):
    p = NPSAUV_6DOF
    S = RegressorStructure.of(p)
    des, eta, nu = np.zeros(18), np.zeros(6), np.array([1.0, 0, 0, 0, 0, 0])
    cfg6 = _with_law(c6.Controller6Config(), law)
    with pytest.raises(ParameterError, match=r"law = .* has no control law \(known: \['asb', 'dcal', 'pd'\]\)"):
        c6.controller6_step(S.theta(p), des, eta, nu, 0.5, cfg6, p, S)
    with pytest.raises(ParameterError, match="has no control law"):
        c6.controller6_step_reference(S.theta(p), des, eta, nu, 0.5, cfg6, p, S)
    cfg3 = _with_law(ctl.ControllerConfig(), law)
    with pytest.raises(ParameterError, match="has no control law"):
        ctl.controller_step(np.array(PAPER.theta), (0.0,) * 7, (0.0, 1.0, 0.0, 0.0), 0.5, cfg3)


@pytest.mark.parametrize("bad", [3, -1, True, 1.5, "asb"])
def test_law_and_modification_codes_refuse_an_unknown_code_naming_the_allowed_ones(bad):
    with pytest.raises(ParameterError, match=r"law = .* is not one of \['0 \(asb\)', '1 \(dcal\)', '2 \(pd\)'\]"):
        ctl.law_of_code(bad)
    with pytest.raises(ParameterError, match=r"modification = .* is not one of \['0 \(none\)'"):
        ctl.modification_of_code(bad)


def test_law_codes_are_the_fmus_indices():
    assert [ctl.law_of_code(k) for k in range(3)] == list(ctl.LAW_CODES)
    assert [ctl.modification_of_code(k) for k in range(3)] == list(ctl.MODIFICATION_CODES)


@pytest.mark.parametrize("mod", [ctl.Modification.SIGMA, ctl.Modification.E1])
def test_modification_gain_is_sigma_or_e1_and_none_when_off(mod):
    s = np.array([0.3, -0.4, 1.2])
    cfg = ctl.ControllerConfig(modification=mod, mod_gain=0.05, theta_bar=PAPER.theta)
    want = 0.05 if mod is ctl.Modification.SIGMA else 0.05 * 1.3
    assert ctl.modification_gain(cfg, s) == pytest.approx(want, rel=1e-15)
    assert ctl.modification_gain(cfg, s.tolist()) == pytest.approx(want, rel=1e-15)
    assert ctl.modification_gain(ctl.ControllerConfig(modification=mod, mod_gain=0.0), s) is None
    assert ctl.modification_gain(ctl.ControllerConfig(), s) is None
    with pytest.raises(ParameterError, match="theta_bar must be given"):
        ctl.modification_gain(ctl.ControllerConfig(modification=mod, mod_gain=0.05), s)

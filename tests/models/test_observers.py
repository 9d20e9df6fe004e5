"""Property tests of the velocity observers, section 3 (eqs. (5)-(26))."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp, trapezoid
from scipy.linalg import expm, solve_discrete_are

from auvcosim.models import observers as ob
from auvcosim.models.errors import ParameterError
from auvcosim.models.kinematics import J1, skew
from auvcosim.models.sensors import accelerometer, gravity_g1

H = 0.5  # 2 Hz
G = ob.G_DEFAULT
Z3 = np.zeros(3)

# A non-diagonal SPD pair, underdamped in some directions (so |x~| is not monotone but V is).
_Qr = np.linalg.qr(np.array([[1.0, 0.3, -0.2], [0.1, 1.0, 0.4], [-0.5, 0.2, 1.0]]))[0]
K10_FULL = _Qr @ np.diag([0.8, 0.3, 1.5]) @ _Qr.T
K20_FULL = _Qr.T @ np.diag([0.4, 1.2, 0.7]) @ _Qr
FULL_GAINS = ob.ObserverGains(K10=K10_FULL, K20=K20_FULL)
FAST_GAINS = ob.ObserverGains(K10=0.25, K20=1.0)  # critically damped, double pole at -0.5 1/s


def euler_from_matrix(R: np.ndarray) -> np.ndarray:
    """zyx Euler angles [phi, theta, psi] of a rotation matrix (inverse of J1 for |theta| < pi/2)."""
    return np.array([math.atan2(R[2, 1], R[2, 2]), -math.asin(R[2, 0]), math.atan2(R[1, 0], R[0, 0])])


def exact_21(gains, x0, xd0, t):
    """[x~(t), x~'(t)] of (21) from [x~(0), x~'(0)]."""
    z = expm(ob.error_matrix(gains) * t) @ np.concatenate((x0, xd0))
    return z[:3], z[3:]


def consistent_attitudes(q0, omegas, h):
    """Attitude samples consistent with body rates held over each step: R_{k+1} = R_k expm(S(w_k) h)."""
    R = J1(q0)
    qs = [np.asarray(q0, dtype=float)]
    for w in omegas[:-1]:
        R = R @ expm(skew(w) * h)
        qs.append(euler_from_matrix(R))
    return np.array(qs)


# --------------------------------------------------------------------------------------------
# Acceleration correction (6), (9), (26)
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("psi", [0.0, 1.3, -2.9])
def test_ac_at_rest_level_is_gravity_only(psi):
    r_a = np.array([1.2, -0.4, 0.3])
    ac = ob.acceleration_correction((0.0, 0.0, psi), Z3, Z3, r_a)
    np.testing.assert_array_equal(ac, [0.0, 0.0, -G])
    np.testing.assert_array_equal(ob.acceleration_correction_hat((0.0, 0.0, psi), Z3, r_a), [0.0, 0.0, -G])


def test_a_minus_ac_is_v_dot_plus_omega_cross_v():
    """(5) and (9) give (7): a - a_c = v' + omega x v, for any attitude, rates and sensor offset."""
    rng = np.random.default_rng(5)
    for _ in range(20):
        v, vd, w, wd, r_a = (rng.normal(size=3) for _ in range(5))
        q = rng.uniform(-1.0, 1.0, size=3)
        a = accelerometer(v, w, vd, wd, q, r_a, G)
        u = a - ob.acceleration_correction(q, w, wd, r_a)
        np.testing.assert_allclose(u, vd + np.cross(w, v), rtol=0, atol=1e-13)
        # (26) is (9) with omega' = 0; g1 of (6) enters unchanged
        np.testing.assert_allclose(ob.acceleration_correction_hat(q, w, r_a),
                                   ob.acceleration_correction(q, w, Z3, r_a), rtol=0, atol=0)
        np.testing.assert_allclose(ob.acceleration_correction(q, Z3), gravity_g1(q, G), rtol=0, atol=0)


# --------------------------------------------------------------------------------------------
# Error dynamics (21) and Lyapunov function (22)-(24)
# --------------------------------------------------------------------------------------------


def _rest_run(gains, q, v_hat0, x_hat0, x_true, n):
    """Observer on a stationary truth (x constant, v = 0, omega = 0): the held x_m equals the truth."""
    a = gravity_g1(q, G)  # accelerometer at rest measures only g1 (5)
    ac = ob.acceleration_correction(q, Z3)
    st = ob.observer_initial_state(v_hat0, x_hat0)
    out = [st]
    for _ in range(n):
        st = ob.observer_step(st, x_true, q, Z3, a, ac, H, gains)
        out.append(st)
    return np.array(out)


@pytest.mark.parametrize("gains", [ob.PAPER_GAINS, FULL_GAINS, FAST_GAINS], ids=["paper", "full", "fast"])
@pytest.mark.parametrize("q", [(0.0, 0.0, 0.0), (0.0, 0.0, 2.1), (0.2, -0.3, -1.0)])
def test_error_equals_exact_solution_of_21_for_stationary_truth(gains, q):
    """Stationary truth: the sampled position is exactly the held one, so x~(t_k) solves (21) exactly."""
    x_true = np.array([10.0, -5.0, 2.0])
    v_hat0, x_hat0 = np.array([0.7, -0.4, 0.2]), np.array([12.0, -3.0, 1.0])
    run = _rest_run(gains, q, v_hat0, x_hat0, x_true, 200)
    Rq = J1(q)
    x0 = x_true - x_hat0
    xd0 = Rq @ (Z3 - v_hat0) - gains.K20_m @ x0          # x~' = J1 v~ - K20 x~
    for k in (1, 2, 7, 50, 200):
        xe, xde = exact_21(gains, x0, xd0, k * H)
        xt = x_true - run[k, 3:]
        xdt = Rq @ (-run[k, :3]) - gains.K20_m @ xt
        np.testing.assert_allclose(xt, xe, rtol=0, atol=1e-11)
        np.testing.assert_allclose(xdt, xde, rtol=0, atol=1e-11)


def test_lyapunov_v_never_increases_along_the_error():
    """V of (22) is non-increasing along the sampled error although |x~| itself is not monotone."""
    x_true = np.array([0.0, 0.0, 0.0])
    q = (0.1, 0.05, 0.7)
    run = _rest_run(FULL_GAINS, q, np.array([1.0, -2.0, 0.5]), np.array([3.0, 1.0, -2.0]), x_true, 400)
    Rq = J1(q)
    xt = x_true - run[:, 3:]
    xdt = (Rq @ (-run[:, :3]).T).T - xt @ FULL_GAINS.K20_m.T
    V = np.array([ob.lyapunov_v(a, b, FULL_GAINS) for a, b in zip(xt, xdt)])
    assert np.all(np.diff(V) <= 1e-14 * V[0])
    assert V[-1] < 1e-6 * V[0]
    assert np.any(np.diff(np.linalg.norm(xt, axis=1)) > 1e-3)  # the test is not trivially monotone


def test_v_dot_is_minus_xdot_K20_xdot_not_K10():
    """docs/paper-notes.md "Eqs. (22)-(24)": V' = -x~'^T K20 x~' (the print has K10)."""
    x0, xd0 = np.array([1.0, -0.5, 0.3]), np.array([0.2, 0.4, -1.0])
    eps = 1e-5
    for t in (0.3, 1.7, 4.0):
        vp = ob.lyapunov_v(*exact_21(FULL_GAINS, x0, xd0, t + eps), FULL_GAINS)
        vm = ob.lyapunov_v(*exact_21(FULL_GAINS, x0, xd0, t - eps), FULL_GAINS)
        vdot = (vp - vm) / (2 * eps)
        _, xd = exact_21(FULL_GAINS, x0, xd0, t)
        k20_form = -xd @ K20_FULL @ xd
        k10_form = -xd @ K10_FULL @ xd
        assert abs(vdot - k20_form) < 1e-7 * abs(k20_form)
        assert abs(vdot - k10_form) > 1e-2 * abs(k20_form)


# --------------------------------------------------------------------------------------------
# Superposition, heading independence (20)
# --------------------------------------------------------------------------------------------


def _noisy_inputs(rng, n, omegas):
    x_m = np.cumsum(rng.normal(scale=0.5, size=(n, 3)), axis=0)   # arbitrary (noisy) positions
    a = rng.normal(scale=0.2, size=(n, 3))
    ac = rng.normal(scale=0.05, size=(n, 3))
    return x_m, a, ac


def _run(step, st, x_m, qs, omegas, a, ac, gains):
    out = [st]
    for k in range(len(x_m)):
        st = step(st, x_m[k], qs[k], omegas[k], a[k], ac[k], H, gains)
        out.append(st)
    return np.array(out)


@pytest.mark.parametrize("psi0", [0.0, 1.0, -2.5])
def test_initial_error_part_obeys_21_whatever_the_measurements_and_heading(psi0):
    """Two runs on the same (arbitrary, noisy) measurements differ by an exact solution of (21),
    for any heading/attitude history consistent with the held rates -- the discrete counterpart of
    'with K1 = J1^T K10 the error dynamics are independent of heading'."""
    rng = np.random.default_rng(11)
    n = 120
    t = np.arange(n) * H
    omegas = np.column_stack((0.05 * np.sin(0.2 * t), 0.04 * np.cos(0.1 * t), 0.3 * np.cos(0.05 * t)))
    qs = consistent_attitudes((0.1, -0.2, psi0), omegas, H)
    x_m, a, ac = _noisy_inputs(rng, n, omegas)
    d_v, d_x = np.array([0.8, -0.3, 0.1]), np.array([2.0, -1.0, 0.5])
    s1 = ob.observer_initial_state((0.1, 0.2, 0.0), (0.0, 0.0, 0.0))
    s2 = ob.observer_initial_state(s1[:3] + d_v, s1[3:] + d_x)
    for gains in (FULL_GAINS, ob.PAPER_GAINS):
        r1 = _run(ob.observer_step, s1, x_m, qs, omegas, a, ac, gains)
        r2 = _run(ob.observer_step, s2, x_m, qs, omegas, a, ac, gains)
        x0 = d_x
        xd0 = J1(qs[0]) @ d_v - gains.K20_m @ d_x
        for k in (1, 10, 60, 119):
            xe, xde = exact_21(gains, x0, xd0, k * H)
            dxk = r2[k, 3:] - r1[k, 3:]
            dzk = J1(qs[k]) @ (r2[k, :3] - r1[k, :3])          # earth-frame velocity difference
            np.testing.assert_allclose(dxk, xe, rtol=0, atol=1e-10)
            np.testing.assert_allclose(dzk - gains.K20_m @ dxk, xde, rtol=0, atol=1e-10)


def _turning_truth(n, psi0=0.0, x0=(0.0, 0.0, 0.0)):
    """Smooth horizontal-plane truth with the paper's heading law, integrated accurately."""
    def uv(t):
        return 1.0 + 0.2 * math.sin(0.01 * t), 0.1 * math.sin(0.02 * t)

    def rhs(t, y):
        u, v = uv(t)
        psi = psi0 + 0.5 * math.sin(0.03 * t)
        return [math.cos(psi) * u - math.sin(psi) * v, math.sin(psi) * u + math.cos(psi) * v]

    t = np.arange(n) * H
    sol = solve_ivp(rhs, (0.0, t[-1]), [x0[0], x0[1]], t_eval=t, method="DOP853", rtol=1e-11, atol=1e-11)
    xy = sol.y.T
    u = 1.0 + 0.2 * np.sin(0.01 * t)
    v = 0.1 * np.sin(0.02 * t)
    ud = 0.002 * np.cos(0.01 * t)
    vd = 0.002 * np.cos(0.02 * t)
    r = 0.015 * np.cos(0.03 * t)
    psi = psi0 + 0.5 * np.sin(0.03 * t)
    pos = np.column_stack((xy, np.zeros(n)))
    vel = np.column_stack((u, v, np.zeros(n)))
    qs = np.column_stack((np.zeros(n), np.zeros(n), psi))
    omegas = np.column_stack((np.zeros(n), np.zeros(n), r))
    a = np.column_stack((ud - r * v, vd + r * u, np.full(n, -G)))  # accelerometer (5), level, r_a = 0
    ac = np.tile([0.0, 0.0, -G], (n, 1))                          # (9): g1 only
    return t, pos, vel, qs, omegas, a, ac


def test_rotating_the_scenario_gives_the_same_error_norms():
    n = 300
    base = _turning_truth(n)
    norms = []
    for dpsi in (0.0, 0.7, 2.0):
        c, s = math.cos(dpsi), math.sin(dpsi)
        Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        t, pos, vel, qs, omegas, a, ac = base
        pos_r = pos @ Rz.T
        qs_r = qs + np.array([0.0, 0.0, dpsi])
        st = ob.observer_initial_state(vel[0] + [0.3, -0.2, 0.0], Rz @ (pos[0] + [1.5, -1.0, 0.0]))
        run = _run(ob.observer_step, st, pos_r, qs_r, omegas, a, ac, ob.PAPER_GAINS)[:n]
        norms.append((np.linalg.norm(run[:, 3:] - pos_r, axis=1), np.linalg.norm(run[:, :3] - vel, axis=1)))
    for other in norms[1:]:
        np.testing.assert_allclose(other[0], norms[0][0], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(other[1], norms[0][1], rtol=1e-9, atol=1e-12)
    assert norms[0][0][0] > 1.0  # a real initial error was present


# --------------------------------------------------------------------------------------------
# Convergence of the velocity estimate
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("gains", [FAST_GAINS, ob.PAPER_GAINS], ids=["fast", "paper"])
def test_constant_velocity_truth_converges_to_the_exact_zoh_steady_state(gains):
    """Constant earth velocity p, fixed attitude: e_{k+1} = Phi e_k + d with d = Phi [p; 0] - [p; p h]
    constant, so the error converges to e* = (I - Phi)^-1 d -- the exact effect of holding x_m:
    a position lag of about p h / 2 and a small velocity bias (order K10 h^2 |p|)."""
    q = (0.0, 0.0, 0.9)
    p = np.array([1.0, 0.5, 0.0])
    v_body = J1(q).T @ p
    Phi, _, _ = ob._observer_constants(gains, H)
    e_star = np.linalg.solve(np.eye(6) - Phi, Phi @ np.concatenate((p, Z3)) - np.concatenate((p, p * H)))
    n = 400 if gains is FAST_GAINS else 42000  # paper: slow pole 0.001 1/s, e^-21 of the initial error
    st = ob.observer_initial_state(v_body + [0.5, -0.5, 0.2], [3.0, -2.0, 1.0])
    ac = gravity_g1(q, G)
    for k in range(n):
        st = ob.observer_step(st, p * k * H, q, Z3, ac, ac, H, gains)
    e = np.concatenate((J1(q) @ st[:3] - p, st[3:] - p * n * H))
    np.testing.assert_allclose(e, e_star, rtol=0, atol=1e-9)
    np.testing.assert_allclose(e_star[3:], -p * H / 2, rtol=0.15)          # lag ~ h/2
    k10 = float(gains.K10_m[0, 0])
    assert np.linalg.norm(e_star[:3]) < k10 * H ** 2 * np.linalg.norm(p)   # velocity bias bound
    assert np.linalg.norm(st[:3] - v_body) < k10 * H ** 2 * np.linalg.norm(p) + 1e-9


def test_paper_gains_velocity_error_decays_with_the_slow_pole():
    """With K10 = 0.001, K20 = 1 the error modes are s = -0.001 and -0.999 1/s: an initial velocity
    error decays with a 1000 s time constant (v~ ~ x~ on the slow mode)."""
    lam_slow = (1.0 - math.sqrt(1.0 - 4 * 0.001)) / 2
    run = _rest_run(ob.PAPER_GAINS, (0.0, 0.0, 0.0), np.array([0.5, 0.0, 0.0]), Z3, Z3, 800)
    ratio = np.linalg.norm(run[800, :3]) / np.linalg.norm(run[400, :3])
    assert abs(ratio - math.exp(-lam_slow * 200.0)) < 1e-6
    assert np.linalg.norm(run[800, :3]) > 0.3  # after 400 s, still 2/3 of the initial 0.5 m/s


# --------------------------------------------------------------------------------------------
# Acceleration filter (25)
# --------------------------------------------------------------------------------------------


def _acc_run(gains, x_of_t, n, q=(0.0, 0.0, 0.0), st=None):
    st = ob.acc_observer_initial_state() if st is None else st
    out = [st]
    for k in range(n):
        st = ob.acc_observer_step(st, x_of_t(k * H), q, Z3, H, gains)
        out.append(st)
    return np.array(out)


def test_acc_filter_converges_for_acceleration_consistent_with_T():
    """Earth acceleration alpha0 exp(-t/T) (what the filter (25) models): velocity error -> 0."""
    g = ob.PAPER_GAINS
    T = g.T
    alpha0, p0 = np.array([0.05, -0.03, 0.0]), np.array([0.5, 0.2, 0.0])

    def x_of_t(t):
        return p0 * t + alpha0 * T * (t - T * (1.0 - math.exp(-t / T)))

    n = 1600
    run = _acc_run(g, x_of_t, n, st=ob.acc_observer_initial_state((0.0, 0.0, 0.0), (1.0, 1.0, 0.0)))
    v_true = p0 + alpha0 * T * (1.0 - math.exp(-n * H / T))
    err0 = np.linalg.norm(run[0, :3] - p0)
    errn = np.linalg.norm(run[n, :3] - v_true)
    assert errn < 1e-3 * err0
    # what is left is exactly the hold effect for the final constant velocity p (as in the
    # constant-velocity test): e* = (I - Phi)^-1 (Phi [p; 0; 0] - [p; p h; 0]); here a_hat ~ -2e-4 p
    Phi, _ = ob._acc_observer_constants(g, H)
    p = v_true
    e_star = np.linalg.solve(np.eye(9) - Phi, Phi @ np.concatenate((p, Z3, Z3)) - np.concatenate((p, p * H, Z3)))
    e = np.concatenate((run[n, :3] - p, run[n, 3:6] - x_of_t(n * H), run[n, 6:]))
    np.testing.assert_allclose(e, e_star, rtol=0, atol=1e-9)
    assert np.linalg.norm(e_star[:3]) < 1e-4 * np.linalg.norm(p)


def test_acc_filter_constant_acceleration_converges_to_the_leak_bias():
    """Constant earth acceleration alpha: the leaky filter (25) leaves the velocity bias
    K20 (K10 + K00)^-1 alpha (continuous time) plus about alpha h / 2 from holding x_m."""
    g = ob.PAPER_GAINS
    alpha = np.array([0.01, -0.02, 0.0])
    n = 800
    run = _acc_run(g, lambda t: 0.5 * alpha * t * t, n, q=(0.0, 0.0, 0.4))
    bias = g.K20_m @ np.linalg.solve(g.K10_m + g.K00_m, alpha) + alpha * H / 2
    for k in (600, 700, 800):
        v_err = alpha * k * H - J1((0.0, 0.0, 0.4)) @ run[k, :3]
        np.testing.assert_allclose(v_err, bias, rtol=0.02, atol=1e-12)


def test_acc_observer_is_heading_independent():
    n = 200
    alpha = np.array([0.02, 0.01, 0.0])
    errs = []
    for psi in (0.0, 1.1, -2.0):
        q = (0.0, 0.0, psi)
        st = ob.acc_observer_initial_state(J1(q).T @ [0.3, -0.2, 0.0], (2.0, -1.0, 0.0))
        run = _acc_run(ob.PAPER_GAINS, lambda t: 0.5 * alpha * t * t, n, q=q, st=st)
        errs.append(np.array([J1(q) @ r[:3] for r in run]))
    for e in errs[1:]:
        np.testing.assert_allclose(e, errs[0], rtol=0, atol=1e-12)


# --------------------------------------------------------------------------------------------
# Kalman filter (12)-(17)
# --------------------------------------------------------------------------------------------


def test_kalman_discretisation_matches_definitions():
    cfg = ob.KalmanConfig(Q=(0.01, 0.02, 0.03, 0.001, 0.002, 0.003))
    q, w = (0.1, -0.2, 0.8), (0.05, -0.1, 0.3)
    A, Phi, Gam, Qd = ob.kalman_matrices(q, w, H, cfg)
    np.testing.assert_allclose(Phi, expm(A * H), rtol=0, atol=1e-14)
    s = np.linspace(0.0, H, 2001)  # trapezoid check of the integrals
    Gi = np.array([expm(A * si)[:, :3] for si in s])
    Qi = np.array([expm(A * si) @ cfg.Q_m @ expm(A * si).T for si in s])
    np.testing.assert_allclose(Gam, trapezoid(Gi, s, axis=0), rtol=0, atol=1e-7)
    np.testing.assert_allclose(Qd, trapezoid(Qi, s, axis=0), rtol=0, atol=1e-8)


def test_kalman_covariance_symmetric_psd_and_converges_to_dare():
    cfg = ob.KalmanConfig()
    q = (0.0, 0.0, 0.6)
    st = ob.kalman_initial_state((0.3, 0.0, 0.0), (1.0, -1.0, 0.0), cfg)
    for k in range(600):
        st = ob.kalman_step(st, (0.0, 0.0, 0.0), q, Z3, Z3, Z3, H, cfg)
        P = ob.kalman_covariance(st)
        np.testing.assert_array_equal(P, P.T)
        assert np.min(np.linalg.eigvalsh(P)) >= -1e-14 * np.max(np.abs(P))
    _, Phi, _, Qd = ob.kalman_matrices(q, Z3, H, cfg)
    Hm = np.hstack((np.zeros((3, 3)), np.eye(3)))
    P_dare = solve_discrete_are(Phi.T, Hm.T, Qd, cfg.R_m)  # steady predicted covariance
    np.testing.assert_allclose(ob.kalman_covariance(st), P_dare, rtol=1e-7, atol=1e-12)


def test_kalman_covariance_psd_with_turning():
    cfg = ob.KalmanConfig(Q=(1e-3, 1e-3, 1e-3, 0.0, 0.0, 0.0), P0=0.0)  # PSD, singular Q and P0
    t, pos, vel, qs, omegas, a, ac = _turning_truth(200)
    st = ob.kalman_initial_state(vel[0], pos[0], cfg)
    for k in range(200):
        st = ob.kalman_step(st, pos[k], qs[k], omegas[k], a[k], ac[k], H, cfg)
        P = ob.kalman_covariance(st)
        assert np.min(np.linalg.eigvalsh(P)) >= -1e-14 * np.max(np.abs(P))


def test_kalman_and_nonlinear_observer_both_track_noise_free():
    n = 500
    t, pos, vel, qs, omegas, a, ac = _turning_truth(n)
    s_nl = ob.observer_initial_state(vel[0] + [0.3, -0.3, 0.0], pos[0] + [2.0, 1.0, 0.0])
    s_kf = ob.kalman_initial_state(vel[0] + [0.3, -0.3, 0.0], pos[0] + [2.0, 1.0, 0.0])
    cfg = ob.KalmanConfig(R=0.01)
    ev_nl, ev_kf = [], []
    for k in range(n):
        ev_nl.append(np.linalg.norm(s_nl[:3] - vel[k]))
        ev_kf.append(np.linalg.norm(s_kf[:3] - vel[k]))
        s_nl = ob.observer_step(s_nl, pos[k], qs[k], omegas[k], a[k], ac[k], H, FAST_GAINS)
        s_kf = ob.kalman_step(s_kf, pos[k], qs[k], omegas[k], a[k], ac[k], H, cfg)
    assert max(ev_nl[200:]) < 0.01 and max(ev_kf[200:]) < 0.01
    assert ev_nl[0] > 0.4 and ev_kf[0] > 0.4


# --------------------------------------------------------------------------------------------
# Determinism, purity, validation
# --------------------------------------------------------------------------------------------


def test_bit_identical_and_arguments_not_mutated():
    t, pos, vel, qs, omegas, a, ac = _turning_truth(60)
    copies = [x.copy() for x in (pos, qs, omegas, a, ac)]
    st0 = ob.observer_initial_state(vel[0], pos[0] + 1.0)
    st0_copy = st0.copy()
    r1 = _run(ob.observer_step, st0, pos, qs, omegas, a, ac, ob.PAPER_GAINS)
    ob._observer_forcing.cache_clear()
    ob._observer_constants.cache_clear()
    r2 = _run(ob.observer_step, st0, pos, qs, omegas, a, ac, ob.ObserverGains())
    assert r1.tobytes() == r2.tobytes()
    k1 = ob.kalman_initial_state(vel[0], pos[0])
    ka = ob.kalman_step(k1, pos[0], qs[0], omegas[0], a[0], ac[0], H)
    ob._kalman_discretisation.cache_clear()
    kb = ob.kalman_step(k1, pos[0], qs[0], omegas[0], a[0], ac[0], H)
    assert ka.tobytes() == kb.tobytes() and ka is not k1
    np.testing.assert_array_equal(st0, st0_copy)
    for c, x in zip(copies, (pos, qs, omegas, a, ac)):
        np.testing.assert_array_equal(c, x)


def test_state_layouts():
    assert len(ob.OBSERVER_STATE_NAMES) == ob.observer_initial_state().size == 6
    assert len(ob.ACC_OBSERVER_STATE_NAMES) == ob.acc_observer_initial_state().size == 9
    assert len(ob.KALMAN_STATE_NAMES) == ob.kalman_initial_state().size == 27 == len(ob.KALMAN_STATE_UNITS)
    P0 = np.arange(36.0).reshape(6, 6)
    P0 = P0 @ P0.T
    st = ob.kalman_initial_state(cfg=ob.KalmanConfig(P0=P0))
    np.testing.assert_array_equal(ob.kalman_covariance(st), P0)
    assert ob.KALMAN_STATE_NAMES[6 + 1] == "P12" and ob.KALMAN_STATE_NAMES[-1] == "P66"


@pytest.mark.parametrize("kwargs, field_name", [
    ({"K10": -0.001}, "K10"),
    ({"K20": float("nan")}, "K20"),
    ({"K10": np.diag([1.0, -1.0, 1.0])}, "K10"),
    ({"K20": [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]}, "K20"),   # symmetric, indefinite
    ({"K10": [[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]}, "K10"),   # not symmetric
    ({"K10": [1.0, 2.0]}, "K10"),
    ({"T": 0.0}, "T"),
    ({"T": float("inf")}, "T"),
    ({"K00": 0.0}, "K00"),
    ({"K00": 5.0}, "K00"),                                                   # (25) error unstable
])
def test_bad_gains_raise_naming_the_field(kwargs, field_name):
    with pytest.raises(ParameterError) as exc:
        ob.ObserverGains(**kwargs)
    assert any(p.startswith(field_name + " ") for p in exc.value.problems)


def test_gain_problems_are_collected():
    with pytest.raises(ParameterError) as exc:
        ob.ObserverGains(K10=-1.0, K20=float("nan"), T=-1.0)
    assert len(exc.value.problems) == 3
    with pytest.raises(ParameterError) as exc:
        ob.KalmanConfig(Q=-1.0, R=np.zeros((3, 3)), P0=[1.0] * 5)
    assert [p.split()[0] for p in exc.value.problems] == ["Q", "R", "P0"]


def test_routh_bound_for_K00():
    """Scalar gains: (25) is stable iff K00 < K20 (K10 T + K20 + 1/T)."""
    K10, K20, T = 0.001, 1.0, 10.0
    bound = K20 * (K10 * T + K20 + 1.0 / T)
    ob.ObserverGains(K10=K10, K20=K20, T=T, K00=0.999 * bound)
    with pytest.raises(ParameterError):
        ob.ObserverGains(K10=K10, K20=K20, T=T, K00=1.001 * bound)


def test_bad_step_size_raises():
    with pytest.raises(ParameterError, match="h = "):
        ob.observer_step(ob.observer_initial_state(), Z3, Z3, Z3, Z3, Z3, 0.0)
    with pytest.raises(ParameterError, match="h = "):
        ob.kalman_step(ob.kalman_initial_state(), Z3, Z3, Z3, Z3, Z3, float("nan"))


# --------------------------------------------------------------------------------------------
# Section 3.4, reproduction flavour
# --------------------------------------------------------------------------------------------


def test_section_3_4_observer_beats_differencing_noisy_positions():
    """psi = 0.5 sin(0.03 t), r = 0.015 cos(0.03 t), +-1 m uniform position noise, 2 Hz, 800 samples,
    K10 = 0.001 I, K20 = I, a_c = g1 (gravity-compensated accelerometer). v_hat0 = v(0), x_hat0 = x_m(0).
    Measured (seeds 1, 2, 3): RMS of the body (u, v) error vector over t >= 50 s is 0.0008 /
    0.0012 / 0.0015 m/s for the observer against 2.32 / 2.37 / 2.38 m/s for differencing the noisy
    positions (sqrt(2) * sqrt(2/3) / h = 2.31 m/s expected). Started from v_hat0 = 0 instead, the
    observer's error is 0.81 m/s: the slow pole (1000 s) dominates within 400 s."""
    n = 800
    t, pos, vel, qs, omegas, a, ac = _turning_truth(n)
    rng = np.random.default_rng(1)
    noise = np.column_stack((rng.uniform(-1.0, 1.0, size=(n, 2)), np.zeros(n)))
    x_m = pos + noise
    st = ob.observer_initial_state(vel[0], x_m[0])
    est = []
    for k in range(n):
        est.append(st)
        st = ob.observer_step(st, x_m[k], qs[k], omegas[k], a[k], ac[k], H, ob.PAPER_GAINS)
    est = np.array(est)
    sel = t >= 50.0
    rms_obs = math.sqrt(np.mean(np.sum((est[sel, :2] - vel[sel, :2]) ** 2, axis=1)))
    diff = np.array([J1(qs[k]).T @ (x_m[k] - x_m[k - 1]) / H for k in range(1, n)])
    rms_diff = math.sqrt(np.mean(np.sum((diff[sel[1:], :2] - vel[1:][sel[1:], :2]) ** 2, axis=1)))
    assert rms_obs < 0.005
    assert 2.0 < rms_diff < 2.7
    assert rms_obs < 0.005 * rms_diff


def test_horizontal_plane_path_agrees_with_the_general_solution_and_ignores_the_container_type():
    """observer_step takes a float path when phi = theta = p = q = 0; a tilt of 1e-300 rad (no effect
    on any cos/sin) sends the same problem through the general 3-D path."""
    rng = np.random.default_rng(7)
    for k in range(300):
        st, xm, a = rng.normal(size=6), rng.normal(size=3) * 10.0, rng.normal(size=3)
        psi, r = rng.uniform(-4.0, 4.0), (rng.normal() * 0.2 if k % 4 else 0.0)
        ac = ob.acceleration_correction((0.0, 0.0, psi), (0.0, 0.0, r), (0.0, 0.0, 0.0), (0.3, -0.2, 0.1))
        planar = ob.observer_step(st, xm, (0.0, 0.0, psi), (0.0, 0.0, r), a, ac, 0.5)
        general = ob.observer_step(st, xm, (1e-300, 0.0, psi), (0.0, 0.0, r), a, ac, 0.5)
        np.testing.assert_allclose(planar, general, rtol=1e-14, atol=1e-14 * (1.0 + np.abs(general).max()))
        as_arrays = ob.observer_step(st, xm, np.array([0.0, 0.0, psi]), np.array([0.0, 0.0, r]), a, ac, 0.5)
        assert np.array_equal(planar, as_arrays)


@pytest.mark.parametrize("K10, K20", [(0.001, 1.0), (4.0, 0.5), ((0.001, 0.01, 0.1), (1.0, 2.0, 3.0)), (1e6, 1e3)],
                         ids=["paper", "complex-roots", "per-axis", "stiff"])
def test_closed_form_forcing_equals_the_matrix_exponential(K10, K20):
    gains = ob.ObserverGains(K10=K10, K20=K20, K00=1e-9)
    rng = np.random.default_rng(11)
    for h in (0.01, 0.5, 5.0):
        for r in list(rng.normal(size=12) * 0.3) + [1e-12, -2.5, 40.0]:
            closed = ob._planar_forcing_closed(gains, h, r)
            assert closed is not None
            exact = ob._forcing(gains, h, np.array([0.0, 0.0, r]))
            np.testing.assert_allclose(np.array(closed), exact, rtol=0, atol=1e-12 * np.abs(exact).max())


def test_closed_form_forcing_declines_what_it_cannot_do_accurately():
    full = ob.ObserverGains(K10=((0.002, 0.0005, 0.0), (0.0005, 0.002, 0.0), (0.0, 0.0, 0.001)), K20=1.0)
    repeated = ob.ObserverGains(K10=1.0, K20=2.0)            # K20^2 = 4 K10: a double eigenvalue
    for gains in (full, repeated):
        assert ob._planar_forcing_closed(gains, 0.5, 0.1) is None
        # observer_step still works through the exponential
        out = ob.observer_step(np.zeros(6), np.ones(3), (0.0, 0.0, 0.3), (0.0, 0.0, 0.1), np.ones(3),
                               np.zeros(3), 0.5, gains)
        assert np.all(np.isfinite(out))


def test_closed_form_declines_nearly_equal_eigenvalues_at_large_gains():
    """K20^2 ~ 4 K10 with a large K20 h: k2^2 - 4 k1 cancels (found by review: 4.6e-10 off)."""
    gains = ob.ObserverGains(K10=79126562.91732201, K20=17790.622576775604, K00=1e-3)
    assert ob._planar_forcing_closed(gains, 0.5113394891265689, -0.035058025433329) is None


# -- the observer block: one dispatch on the method code -------------------------------------------------

@pytest.mark.parametrize("bad", [3, -1, True, 1.0, "lms", None])
def test_observer_method_refuses_an_unknown_code_naming_the_allowed_ones(bad):
    with pytest.raises(ParameterError, match=r"observer method = .* is not one of \['0 \(nonlinear\)'"):
        ob.ObserverMethod.parse(bad)
    with pytest.raises(ParameterError):
        ob.ObserverSetup(method=bad)


@pytest.mark.parametrize("code", [0, 1, 2])
def test_observer_method_parses_its_code_and_label(code):
    m = ob.ObserverMethod.parse(code)
    assert ob.ObserverMethod.parse(m.label) is m and int(m) == code
    assert ob.ObserverSetup(method=code).n_state == len(m.state_names) == (6, 27, 9)[code]


@pytest.mark.parametrize("code", [0, 1, 2])
def test_observer_setup_step_is_the_methods_own_step_bit_for_bit(code):
    gains, kalman, r_a, g = ob.ObserverGains(K10=0.01, K20=0.8), ob.KalmanConfig(R=0.5), (0.3, -0.1, 0.2), 9.8
    setup = ob.ObserverSetup(code, gains, kalman, r_a, g)
    v0, x0 = (1.0, 0.1, -0.05), (2.0, -1.0, 3.0)
    st = setup.initial_state(v0, x0)
    x_m, q, omega, a, h = (2.4, -0.8, 3.1), (0.05, -0.02, 0.7), (0.01, 0.02, -0.1), (0.2, -0.1, -9.7), 0.5
    new = setup.step(st, x_m, q, omega, a, h)
    a_c = ob.acceleration_correction(q, omega, (0.0, 0.0, 0.0), r_a, g)
    want = (ob.observer_step(ob.observer_initial_state(v0, x0), x_m, q, omega, a, a_c, h, gains),
            ob.kalman_step(ob.kalman_initial_state(v0, x0, kalman), x_m, q, omega, a, a_c, h, kalman),
            ob.acc_observer_step(ob.acc_observer_initial_state(v0, x0), x_m, q, omega, h, gains))[code]
    assert new.tobytes() == want.tobytes()


def test_cached_setup_is_shared_and_keeps_signed_zeros_apart():
    d3, d6 = np.ones(3).tobytes(), np.ones(6).tobytes()
    g = np.array(9.81).tobytes()
    args = (0, 10.0, d3, d3, d3, d6, d3, d6, np.zeros(3).tobytes(), g)
    assert ob.cached_setup(*args) is ob.cached_setup(*args)
    assert ob.cached_setup(*args).r_a == (0.0, 0.0, 0.0) and ob.cached_setup(*args).g == 9.81
    neg = (0, 10.0, d3, d3, d3, d6, d3, d6, np.array([-0.0, 0.0, 0.0]).tobytes(), g)
    assert ob.cached_setup(*neg) is not ob.cached_setup(*args)

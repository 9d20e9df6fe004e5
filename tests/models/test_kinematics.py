"""Properties of the kinematics of Appendix A, eqs. (59)-(61), and of the helpers skew / wrap_angle."""
import math

import numpy as np
import pytest

from auvcosim.models.integration import rk4_step
from auvcosim.models.kinematics import J, J1, J2, rotation_3dof, skew, wrap_angle

TWO_PI = 2.0 * math.pi


def random_angles(rng, n, pitch_margin=0.05):
    """n triples [phi, theta, psi]; theta kept pitch_margin away from +-pi/2."""
    lim = math.pi / 2 - pitch_margin
    return np.column_stack((rng.uniform(-math.pi, math.pi, n), rng.uniform(-lim, lim, n),
                            rng.uniform(-math.pi, math.pi, n)))


def Rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def Ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def Rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


# --- J1, eq. (60) -----------------------------------------------------------------------------------

def test_J1_is_orthonormal_with_determinant_one():
    rng = np.random.default_rng(5962)
    q_all = np.vstack((random_angles(rng, 500), rng.uniform(-10, 10, (500, 3))))   # any angles, incl. |theta| > pi/2
    for q in q_all:
        R = J1(q)
        np.testing.assert_allclose(R.T @ R, np.eye(3), rtol=0, atol=1e-14)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)


def test_J1_is_the_zyx_composition():
    rng = np.random.default_rng(5963)
    for q in rng.uniform(-10, 10, (500, 3)):
        np.testing.assert_allclose(J1(q), Rz(q[2]) @ Ry(q[1]) @ Rx(q[0]), rtol=0, atol=2e-15)


def test_J1_derivative_is_J1_S_omega_along_a_trajectory():
    """Eq. (18): d/dt J1(q) = J1(q) S(omega) along q' = J2(q) omega, by central differences."""
    def omega(t):
        return np.array([0.4 * math.sin(1.3 * t), 0.3 * math.cos(0.7 * t), 0.5 - 0.2 * math.sin(2.1 * t)])

    def f(t, q, u, p):
        return J2(q) @ omega(t)

    dt = 1e-3
    q = np.array([0.2, -0.3, 1.0])
    traj = [q]
    for k in range(3000):
        q = rk4_step(f, k * dt, q, dt, None, None, 1)
        traj.append(q)
    assert max(abs(qq[1]) for qq in traj) < 1.2          # stayed clear of the singularity
    worst = 0.0
    for k in range(1, len(traj) - 1, 50):
        dJ1 = (J1(traj[k + 1]) - J1(traj[k - 1])) / (2 * dt)   # O(dt^2) ~ 1e-7 error
        worst = max(worst, np.abs(dJ1 - J1(traj[k]) @ skew(omega(k * dt))).max())
    assert worst < 1e-6
    # the check discriminates: with J2^T in place of J2 the same difference quotient is far off
    q, w = traj[1000], omega(1000 * dt)
    qd_bad = J2(q).T @ w
    dJ1_bad = (J1(q + dt * qd_bad) - J1(q - dt * qd_bad)) / (2 * dt)
    assert np.abs(dJ1_bad - J1(q) @ skew(w)).max() > 1e-2


# --- J2, eq. (61) -----------------------------------------------------------------------------------

def J2_inverse(q):
    """omega = J2^-1(q) q' (standard zyx form, written independently of the module)."""
    cphi, sphi, cth, sth = math.cos(q[0]), math.sin(q[0]), math.cos(q[1]), math.sin(q[1])
    return np.array([[1, 0, -sth], [0, cphi, cth * sphi], [0, -sphi, cth * cphi]])


def test_J2_inverse_relation():
    rng = np.random.default_rng(5964)
    for q in random_angles(rng, 500):
        T = J2(q)
        np.testing.assert_allclose(T @ J2_inverse(q), np.eye(3), rtol=0, atol=1e-12 / math.cos(q[1]))
        w = rng.normal(size=3)
        qdot = T @ w
        np.testing.assert_allclose(np.linalg.solve(T, qdot), w, rtol=0, atol=1e-11 / math.cos(q[1]) ** 2)
        np.testing.assert_allclose(J2_inverse(q) @ qdot, w, rtol=0, atol=1e-11 / math.cos(q[1]) ** 2)


def test_J2_raises_at_the_pitch_singularity():
    for th in (math.pi / 2, -math.pi / 2, 3 * math.pi / 2):
        with pytest.raises(ValueError, match="singularity"):
            J2([0.3, th, -1.0])
    with pytest.raises(ValueError):
        J(np.array([0, 0, 0, 0.1, math.pi / 2, 0.2]))
    # close to, but not at, the singularity J2 still exists and is huge
    assert np.isfinite(J2([0.3, math.pi / 2 - 1e-6, 0.0])).all()
    assert abs(J2([0.3, math.pi / 2 - 1e-6, 0.0])[2, 1]) > 1e5


def test_J_is_block_diagonal_of_J1_and_J2():
    rng = np.random.default_rng(5965)
    for q in random_angles(rng, 100):
        eta = np.concatenate((rng.normal(size=3), q))
        T = J(eta)
        assert np.array_equal(T[:3, :3], J1(q)) and np.array_equal(T[3:, 3:], J2(q))
        assert not T[:3, 3:].any() and not T[3:, :3].any()


# --- 3-DOF rotation ---------------------------------------------------------------------------------

def test_rotation_3dof_is_orthonormal_and_the_yaw_block_of_J():
    rng = np.random.default_rng(5966)
    idx = np.ix_([0, 1, 5], [0, 1, 5])
    for psi in rng.uniform(-20, 20, 500):
        R = rotation_3dof(psi)
        np.testing.assert_allclose(R.T @ R, np.eye(3), rtol=0, atol=1e-15)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-15)
        assert np.array_equal(R, J1([0.0, 0.0, psi]))
        assert np.array_equal(R, J(np.array([1.0, 2.0, 3.0, 0.0, 0.0, psi]))[idx])


# --- wrap_angle --------------------------------------------------------------------------------------

def test_wrap_angle_range_and_boundaries():
    rng = np.random.default_rng(5967)
    a = np.concatenate((rng.uniform(-1e3, 1e3, 5000), [math.pi, -math.pi, 3 * math.pi, 0.0, TWO_PI]))
    w = wrap_angle(a)
    assert np.all(w >= -math.pi) and np.all(w < math.pi)
    assert wrap_angle(math.pi) == -math.pi and wrap_angle(-math.pi) == -math.pi
    assert wrap_angle(0.0) == 0.0
    for x, y in zip(a, w):                                       # scalar and array paths agree
        assert wrap_angle(float(x)) == y
    assert np.all(np.abs(np.sin(w) - np.sin(a)) < 1e-12) and np.all(np.abs(np.cos(w) - np.cos(a)) < 1e-12)


def test_wrap_angle_is_idempotent():
    rng = np.random.default_rng(5968)
    a = rng.uniform(-50, 50, 5000)
    w = wrap_angle(a)
    ww = wrap_angle(w)
    interior = np.abs(w) < math.pi - 1e-9              # at +pi - ulp a second wrap may legitimately give -pi
    np.testing.assert_allclose(ww[interior], w[interior], rtol=0, atol=1e-15)
    inside = rng.uniform(-3.0, 3.0, 5000)              # already in range: unchanged up to one rounding of +-pi
    np.testing.assert_allclose(wrap_angle(inside), inside, rtol=0, atol=1e-15)


def test_wrap_angle_is_2pi_periodic():
    rng = np.random.default_rng(5969)
    a = rng.uniform(-math.pi, math.pi, 2000)
    a = a[np.abs(np.abs(a) - math.pi) > 1e-9]          # away from the +-pi cut
    for k in (-100, -7, -1, 1, 3, 100):
        np.testing.assert_allclose(wrap_angle(a + TWO_PI * k), wrap_angle(a), rtol=0, atol=1e-12)
        assert abs(wrap_angle(float(a[0] + TWO_PI * k)) - wrap_angle(float(a[0]))) <= 1e-12


def test_wrap_angle_gives_the_smallest_signed_difference():
    rng = np.random.default_rng(5970)
    a, b = rng.uniform(-20, 20, 2000), rng.uniform(-20, 20, 2000)
    d = wrap_angle(a - b)
    k = np.round((a - b - d) / TWO_PI)
    np.testing.assert_allclose(a - b - d, TWO_PI * k, rtol=0, atol=1e-12)        # same direction mod 2 pi
    for shift in range(-8, 9):                                                   # and no representative is shorter
        assert np.all(np.abs(d) <= np.abs(a - b - TWO_PI * shift) + 1e-12)
    assert wrap_angle(math.radians(350.0) - math.radians(10.0)) == pytest.approx(math.radians(-20.0), abs=1e-15)
    assert wrap_angle(math.radians(10.0) - math.radians(350.0)) == pytest.approx(math.radians(20.0), abs=1e-15)


# --- skew ---------------------------------------------------------------------------------------------

def test_skew_is_the_cross_product_and_skew_symmetric():
    rng = np.random.default_rng(5971)
    for _ in range(500):
        a, b = rng.normal(size=3) * 10, rng.normal(size=3) * 10
        S = skew(a)
        np.testing.assert_allclose(S @ b, np.cross(a, b), rtol=1e-14, atol=1e-13)
        assert np.array_equal(S, -S.T)
        assert np.allclose(S @ a, 0.0, atol=1e-13)


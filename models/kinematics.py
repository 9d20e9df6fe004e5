"""Kinematics of the paper, Appendix A, eqs. (59)-(61), plus the 3-DOF rotation and angle wrapping.

Conventions: ``eta = [x, y, z, phi, theta, psi]`` (m, rad, earth-fixed NED),
``nu = [u, v, w, p, q, r]`` (m/s, rad/s, body-fixed), zyx Euler angles.
"""
from __future__ import annotations

import math

import numpy as np


def skew(a) -> np.ndarray:
    """Skew-symmetric operator S(a) with S(a) b = a x b (Appendix A, after (57)).

    a : array_like, shape (3,)
    returns : ndarray, shape (3, 3), S(a) = -S(a)^T
    """
    a1, a2, a3 = (float(a[0]), float(a[1]), float(a[2]))
    return np.array([[0.0, -a3, a2],
                     [a3, 0.0, -a1],
                     [-a2, a1, 0.0]])


def J1(q) -> np.ndarray:
    """Euler-angle rotation matrix body -> earth, eq. (60).

    q : array_like, shape (3,) -- [phi, theta, psi] (rad)
    returns : ndarray, shape (3, 3), orthonormal with det +1
    """
    cphi, sphi = math.cos(q[0]), math.sin(q[0])
    cth, sth = math.cos(q[1]), math.sin(q[1])
    cpsi, spsi = math.cos(q[2]), math.sin(q[2])
    return np.array([
        [cpsi * cth, -spsi * cphi + cpsi * sth * sphi, spsi * sphi + cpsi * cphi * sth],
        [spsi * cth, cpsi * cphi + sphi * sth * spsi, -cpsi * sphi + sth * spsi * cphi],
        [-sth, cth * sphi, cth * cphi],
    ])


def J2(q) -> np.ndarray:
    """Angular-velocity transformation, eq. (61): [phi', theta', psi'] = J2(q) [p, q, r].

    q : array_like, shape (3,) -- [phi, theta, psi] (rad); singular at theta = +-pi/2
    returns : ndarray, shape (3, 3)
    """
    cphi, sphi = math.cos(q[0]), math.sin(q[0])
    cth, tth = math.cos(q[1]), math.tan(q[1])
    if abs(cth) < 1e-12:
        raise ValueError(f"J2: pitch theta = {q[1]!r} rad is at the Euler-angle singularity +-pi/2")
    return np.array([
        [1.0, sphi * tth, cphi * tth],
        [0.0, cphi, -sphi],
        [0.0, sphi / cth, cphi / cth],
    ])


def J(eta) -> np.ndarray:
    """Block-diagonal 6-DOF kinematic transformation, eq. (59): eta' = J(eta) nu.

    eta : array_like, shape (6,) -- [x, y, z, phi, theta, psi]
    returns : ndarray, shape (6, 6)
    """
    q = eta[3:6]
    out = np.zeros((6, 6))
    out[:3, :3] = J1(q)
    out[3:, 3:] = J2(q)
    return out


def rotation_3dof(psi: float) -> np.ndarray:
    """Horizontal-plane rotation R(psi): [x', y', psi'] = R(psi) [u, v, r].

    psi : float (rad); returns ndarray shape (3, 3), orthonormal.
    """
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def wrap_angle(angle):
    """Smallest signed angle: map ``angle`` (rad, scalar or array) to [-pi, pi).

    wrap_angle(pi) == -pi; wrap_angle(a + 2 pi k) == wrap_angle(a) up to rounding.
    """
    if np.ndim(angle) == 0:
        return (float(angle) + math.pi) % (2.0 * math.pi) - math.pi
    a = np.asarray(angle, dtype=float)
    return np.mod(a + np.pi, 2.0 * np.pi) - np.pi

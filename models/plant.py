"""3-DOF horizontal-plane plant (surge, sway, yaw) of the NPS AUV II, paper eqs. (1)-(2) / App. B.

    M nu' + C(nu) nu + D(nu) nu = tau,      eta' = R(psi) nu

State vector ``x = [x, y, psi, u, v, r]`` (m, m, rad, m/s, m/s, rad/s); input
``tau = [X, Y, N]`` (N, N, N m). The right-hand side is pure: it returns a new array and
never mutates or integrates its arguments (integration lives in :mod:`.integration`).
"""
from __future__ import annotations

import math

import numpy as np

from .params import NPSAUVParameters

STATE_NAMES = ("x", "y", "psi", "u", "v", "r")
STATE_UNITS = ("m", "m", "rad", "m/s", "m/s", "rad/s")


def nu_dot(nu, tau, p: NPSAUVParameters) -> np.ndarray:
    """Body-fixed acceleration nu' = M^-1 (tau - C(nu) nu - D(nu) nu), eq. (1) in 3 DOF.

    nu : shape (3,) -- [u, v, r];  tau : shape (3,) -- [X, Y, N]
    returns : ndarray shape (3,) -- [u', v', r'] (m/s^2, m/s^2, rad/s^2)
    """
    t = p.theta
    u, v, r = float(nu[0]), float(nu[1]), float(nu[2])
    # C(nu) nu + D(nu) nu written out (M is diagonal in App. B):
    f1 = float(tau[0]) + t[1] * v * r - t[3] * abs(u) * u
    f2 = float(tau[1]) - t[0] * u * r - t[4] * v - t[6] * r
    f3 = float(tau[2]) - (t[1] - t[0]) * u * v - t[7] * v - t[5] * r  # Munk moment (X_udot - Y_vdot) u v
    return np.array([f1 / t[0], f2 / t[1], f3 / t[2]])


def vehicle_rhs(t: float, x, tau, p: NPSAUVParameters) -> np.ndarray:
    """Pure right-hand side x' = f(t, x, tau, p) of the 3-DOF plant, eqs. (1)-(2).

    t : float (s, unused: the model is time invariant)
    x : shape (6,) -- [x, y, psi, u, v, r];  tau : shape (3,) -- [X, Y, N] held over the step
    returns : new ndarray shape (6,) -- [x', y', psi', u', v', r']
    """
    psi, u, v, r = float(x[2]), float(x[3]), float(x[4]), float(x[5])
    acc = nu_dot((u, v, r), tau, p)
    c, s = math.cos(psi), math.sin(psi)
    return np.array([c * u - s * v, s * u + c * v, r, acc[0], acc[1], acc[2]])


def kinetic_energy(nu, p: NPSAUVParameters) -> float:
    """Kinetic energy T = 1/2 nu^T M nu [J] (M includes added mass)."""
    nu = np.asarray(nu, dtype=float)
    return 0.5 * float(nu @ p.M @ nu)

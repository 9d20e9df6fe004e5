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


def _vehicle_rk4(t0: float, x0, h: float, tau, p: NPSAUVParameters, n_sub: int) -> np.ndarray:
    """Fast private path of ``rk4_step(vehicle_rhs, t0, x0, h, tau, p, n_sub)``: bit-identical.

    The same floating-point operations in the same order as :func:`vehicle_rhs` / :func:`nu_dot`
    inside :func:`.integration.rk4_step`, on Python floats instead of 6-element ndarrays (numpy's
    elementwise +, *, / are the IEEE operations Python floats use; no operation is fused or
    reordered). The intermediate stage positions x, y are not formed: the right-hand side does not
    depend on them. :func:`.integration.integrate_step` takes this path for ``vehicle_rhs``
    (attribute ``_rk4_fast``); tests/models check it against the generic RK4 bit for bit.
    """
    t1, t2, t3, t4, t5, t6, t7, t8 = (float(c) for c in p.theta)  # theta1..theta8, App. B
    X, Y, N = float(tau[0]), float(tau[1]), float(tau[2])
    munk = t2 - t1  # (t[1] - t[0]) of nu_dot: X_udot - Y_vdot
    cos, sin = math.cos, math.sin
    xn, yn, psi, u, v, r = (float(c) for c in x0)
    dt = h / n_sub
    half = 0.5 * dt
    sixth = dt / 6.0
    for _ in range(n_sub):
        # k1 = f(x)
        c, s = cos(psi), sin(psi)
        a1x, a1y, a1p = c * u - s * v, s * u + c * v, r
        a1u = (X + t2 * v * r - t4 * abs(u) * u) / t1
        a1v = (Y - t1 * u * r - t5 * v - t7 * r) / t2
        a1r = (N - munk * u * v - t8 * v - t6 * r) / t3
        # k2 = f(x + half k1)
        ps, us, vs, rs = psi + half * a1p, u + half * a1u, v + half * a1v, r + half * a1r
        c, s = cos(ps), sin(ps)
        a2x, a2y, a2p = c * us - s * vs, s * us + c * vs, rs
        a2u = (X + t2 * vs * rs - t4 * abs(us) * us) / t1
        a2v = (Y - t1 * us * rs - t5 * vs - t7 * rs) / t2
        a2r = (N - munk * us * vs - t8 * vs - t6 * rs) / t3
        # k3 = f(x + half k2)
        ps, us, vs, rs = psi + half * a2p, u + half * a2u, v + half * a2v, r + half * a2r
        c, s = cos(ps), sin(ps)
        a3x, a3y, a3p = c * us - s * vs, s * us + c * vs, rs
        a3u = (X + t2 * vs * rs - t4 * abs(us) * us) / t1
        a3v = (Y - t1 * us * rs - t5 * vs - t7 * rs) / t2
        a3r = (N - munk * us * vs - t8 * vs - t6 * rs) / t3
        # k4 = f(x + dt k3)
        ps, us, vs, rs = psi + dt * a3p, u + dt * a3u, v + dt * a3v, r + dt * a3r
        c, s = cos(ps), sin(ps)
        a4x, a4y, a4p = c * us - s * vs, s * us + c * vs, rs
        a4u = (X + t2 * vs * rs - t4 * abs(us) * us) / t1
        a4v = (Y - t1 * us * rs - t5 * vs - t7 * rs) / t2
        a4r = (N - munk * us * vs - t8 * vs - t6 * rs) / t3
        # x + dt/6 (k1 + 2 (k2 + k3) + k4)
        xn = xn + sixth * (a1x + 2.0 * (a2x + a3x) + a4x)
        yn = yn + sixth * (a1y + 2.0 * (a2y + a3y) + a4y)
        psi = psi + sixth * (a1p + 2.0 * (a2p + a3p) + a4p)
        u = u + sixth * (a1u + 2.0 * (a2u + a3u) + a4u)
        v = v + sixth * (a1v + 2.0 * (a2v + a3v) + a4v)
        r = r + sixth * (a1r + 2.0 * (a2r + a3r) + a4r)
    return np.array([xn, yn, psi, u, v, r])


vehicle_rhs._rk4_fast = _vehicle_rk4


def kinetic_energy(nu, p: NPSAUVParameters) -> float:
    """Kinetic energy T = 1/2 nu^T M nu [J] (M includes added mass)."""
    nu = np.asarray(nu, dtype=float)
    return 0.5 * float(nu @ p.M @ nu)

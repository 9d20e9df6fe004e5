"""Performance indices of the 6-DOF mission: the paper's four (section 4.3) and three for diving.

    J_uv    = 1/N sum (u - u_d)^2 + (v - v_d)^2                   [(m/s)^2]
    J_r     = 1/N sum (psi' - psi_d')^2                           [(deg/s)^2]
    J_psi   = 1/N sum wrap(psi - psi_d)^2                         [deg^2]
    J_tau   = 1/N sum tau^T tau / 1e6, all six components         [10^6 N^2 / (N m)^2]
    J_z     = 1/N sum (z - z_d)^2                                 [m^2]
    J_phi   = 1/N sum wrap(phi - phi_d)^2                         [deg^2]
    J_theta = 1/N sum wrap(theta - theta_d)^2                     [deg^2]

psi' is the Euler-angle rate (row 3 of J2(q) omega, eq. (61)), the quantity the guidance's r_d = psi_d'
commands; in the horizontal plane it is r itself (bit for bit), so the first four indices are then
:func:`.indices.performance_indices`.
"""
from __future__ import annotations

import math

import numpy as np

from .indices import INDEX_NAMES, INDEX_UNITS, performance_indices
from .kinematics import wrap_angle

INDEX6_NAMES = INDEX_NAMES + ("J_z", "J_phi", "J_theta")
INDEX6_UNITS = INDEX_UNITS + ("m^2", "deg^2", "deg^2")
_DEG = 180.0 / math.pi


def yaw_euler_rate(phi, theta, q, r) -> np.ndarray:
    """psi' = (sin(phi) q + cos(phi) r) / cos(theta), eq. (61), element-wise [rad/s]."""
    phi, theta, q, r = (np.asarray(a, dtype=float) for a in (phi, theta, q, r))
    return (np.sin(phi) * q + np.cos(phi) * r) / np.cos(theta)


def performance_indices6(eta, nu, desired, tau) -> dict:
    """The seven indices over N samples.

    eta, nu : shape (N, 6) true pose and velocity;  desired : shape (N, 18) (:data:`.control6.DESIRED6_NAMES`);
    tau : shape (N, 6).  returns dict with keys INDEX6_NAMES.
    """
    eta, nu, d, tau = (np.asarray(a, dtype=float) for a in (eta, nu, desired, tau))
    n = eta.shape[0]
    for name, a, w in (("eta", eta, 6), ("nu", nu, 6), ("desired", d, 18), ("tau", tau, 6)):
        if a.shape != (n, w):
            raise ValueError(f"performance_indices6: {name} has shape {a.shape}, expected ({n}, {w})")
    psi_rate = yaw_euler_rate(eta[:, 3], eta[:, 4], nu[:, 4], nu[:, 5])
    out = performance_indices(nu[:, 0], nu[:, 1], psi_rate, eta[:, 5], d[:, 6], d[:, 7], d[:, 11], d[:, 5],
                              np.zeros((n, 3)))
    out["J_tau"] = float(np.mean(np.sum(tau * tau, axis=1)) / 1e6)
    out["J_z"] = float(np.mean((eta[:, 2] - d[:, 2]) ** 2))
    out["J_phi"] = float(np.mean((wrap_angle(eta[:, 3] - d[:, 3]) * _DEG) ** 2))
    out["J_theta"] = float(np.mean((wrap_angle(eta[:, 4] - d[:, 4]) * _DEG) ** 2))
    return out

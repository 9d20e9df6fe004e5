"""Performance indices of section 4.3, in the paper's units.

    J_uv  = 1/N sum (u - u_d)^2 + (v - v_d)^2          [(m/s)^2]
    J_r   = 1/N sum (r - r_d)^2                        [(deg/s)^2]
    J_psi = 1/N sum (psi - psi_d)^2                    [deg^2]  (printed phi - phi_d: docs/paper-notes.md "The heading index")
    J_tau = 1/N sum tau^T tau / 1e6                    [10^6 force^2 units]

The heading error is the smallest signed angle. Inputs are arrays over the N samples.
"""
from __future__ import annotations

import math

import numpy as np

from .kinematics import wrap_angle

INDEX_NAMES = ("J_uv", "J_r", "J_psi", "J_tau")
INDEX_UNITS = ("(m/s)^2", "(deg/s)^2", "deg^2", "1e6 N^2")
_DEG = 180.0 / math.pi


def performance_indices(u, v, r, psi, u_d, v_d, r_d, psi_d, tau) -> dict:
    """The four indices over N samples; ``tau`` has shape (N, 3); the rest shape (N,).

    returns : dict with keys INDEX_NAMES (floats)
    """
    u, v, r, psi = (np.asarray(a, dtype=float) for a in (u, v, r, psi))
    u_d, v_d, r_d, psi_d = (np.asarray(a, dtype=float) for a in (u_d, v_d, r_d, psi_d))
    tau = np.asarray(tau, dtype=float).reshape(-1, 3)
    n = u.shape[0]
    if n == 0:
        raise ValueError("performance_indices: need at least one sample (N = 0)")
    for name, arr in (("v", v), ("r", r), ("psi", psi), ("u_d", u_d), ("v_d", v_d), ("r_d", r_d),
                      ("psi_d", psi_d), ("tau", tau)):
        if arr.shape[0] != n:
            raise ValueError(f"performance_indices: {name} has {arr.shape[0]} samples, u has {n}")
    return {
        "J_uv": float(np.mean((u - u_d) ** 2 + (v - v_d) ** 2)),
        "J_r": float(np.mean(((r - r_d) * _DEG) ** 2)),
        "J_psi": float(np.mean((wrap_angle(psi - psi_d) * _DEG) ** 2)),
        "J_tau": float(np.mean(np.sum(tau * tau, axis=1)) / 1e6),
    }

"""Linear-in-parameters regressor Y(r', r, nu) of the 3-DOF model, eq. (27) / App. B.

Derived from the identity (27) itself, ``M r' + C(nu) r + D(nu) r = Y(r', r, nu) theta`` with
theta in the order of :data:`.params.THETA_NAMES`. The printed App. B ``Y_c``/``Y_d`` swap r and
nu (docs/paper-notes.md "Regressor, Appendix B"); they are not used.
"""
from __future__ import annotations

import numpy as np


def regressor(rdot, r, nu) -> np.ndarray:
    """Regressor Y(r', r, nu), shape (3, 8), such that Y theta = M r' + C(nu) r + D(nu) r.

    rdot : shape (3,) -- reference acceleration [r1', r2', r3']
    r    : shape (3,) -- reference velocity [r1, r2, r3]
    nu   : shape (3,) -- velocity at which C and D are evaluated [u, v, r]
    """
    a1, a2, a3 = float(rdot[0]), float(rdot[1]), float(rdot[2])
    r1, r2, r3 = float(r[0]), float(r[1]), float(r[2])
    v1, v2 = float(nu[0]), float(nu[1])
    # columns: m-Xud, m-Yvd, Iz-Nrd, -Xuu, -Yv, -Nr, -Yr, -Nv
    return np.array([
        [a1, -v2 * r3, 0.0, abs(v1) * r1, 0.0, 0.0, 0.0, 0.0],
        [v1 * r3, a2, 0.0, 0.0, r2, 0.0, r3, 0.0],
        [-v1 * r2, v2 * r1, a3, 0.0, 0.0, r3, 0.0, r2],
    ])

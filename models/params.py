"""NPS AUV II parameter sets for the 3-DOF horizontal-plane model, paper Appendix B.

Two named sets are shipped (docs/paper-notes.md "Parameters"):

* ``paper`` -- Appendix B exactly as printed, with rho = 1000 kg/m^3 (implied by q = 14045 kg/m).
  The printed "Y_rdot = 1.2e-3 qL" is used as the sway-yaw damping Y_r, the only place the
  paper's model has room for it (D(nu) and theta7 = -Y_r).
* ``healey_lienard`` -- the three values that differ in Healey & Lienard (1993) as carried in
  Fossen's MSS ``npsauv.m``: Iz = 13587 kg m^2, Y_r = 3.0e-2 qL, Cd = 0.00385.

Hydrodynamic coefficients carry no speed factor (effectively U = 1 m/s), as in the paper.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

import numpy as np

from .errors import ParameterError, check_range

#: Order and meaning of the 8-vector theta, Appendix B.
THETA_NAMES = (
    "m - X_udot",   # theta1 [kg]
    "m - Y_vdot",   # theta2 [kg]
    "Iz - N_rdot",  # theta3 [kg m^2]
    "-X_u|u|",      # theta4 [kg/m]
    "-Y_v",         # theta5 [kg/s]
    "-N_r",         # theta6 [kg m^2/s]
    "-Y_r",         # theta7 [kg m/s]
    "-N_v",         # theta8 [kg m/s]
)
THETA_UNITS = ("kg", "kg", "kg*m2", "kg/m", "kg/s", "kg*m2/s", "kg*m/s", "kg*m/s")


@dataclass(frozen=True)
class NPSAUVParameters:
    """Frozen, validated parameter set of the 3-DOF NPS AUV II model (Appendix B).

    Nondimensional coefficients are scaled by the dynamic pressure q = 0.5 rho L^2 and powers of L
    exactly as printed. Derived quantities (``theta``, ``M``) are computed once at construction.
    """

    name: str = "paper"
    m: float = 5443.4            # mass [kg], App. B
    W: float = 53400.0           # weight [N], App. B (W = m g with g = 9.81 m/s^2)
    Iz: float = 2038.0           # yaw moment of inertia [kg m^2], App. B as printed
    L: float = 5.3               # vehicle length [m], App. B
    rho: float = 1000.0          # water density [kg/m^3], implied by q = 14045 kg/m
    Cd: float = 0.0034           # surge drag coefficient [-], App. B (X_u|u| = -Cd q)
    Xudot_nd: float = -7.6e-3    # X_udot / (q L) [-], App. B
    Yvdot_nd: float = -5.5e-2    # Y_vdot / (q L) [-], App. B
    Nrdot_nd: float = -3.4e-3    # N_rdot / (q L^3) [-], App. B
    Yv_nd: float = -1.0e-1       # Y_v / q [-], App. B
    Nr_nd: float = -1.6e-2       # N_r / (q L^2) [-], App. B
    Yr_nd: float = 1.2e-3        # Y_r / (q L) [-], App. B (printed as "Y_rdot"; see module doc)
    Nv_nd: float = -7.4e-3       # N_v / (q L) [-], App. B
    source: str = "Fossen & Fjellstad, App. B as printed"
    theta: np.ndarray = field(init=False, repr=False, compare=False)
    M: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        problems: list[str] = []
        positive = {"m": "kg", "W": "N", "Iz": "kg m^2", "L": "m", "rho": "kg/m^3"}
        for f in fields(self):
            if not f.init or f.name in ("name", "source"):
                continue
            if f.name in positive:
                check_range(f.name, getattr(self, f.name), problems, lo=0.0, lo_open=True, unit=positive[f.name])
            elif f.name == "Cd":
                check_range("Cd", self.Cd, problems, lo=0.0)
            else:
                check_range(f.name, getattr(self, f.name), problems)
        if problems:
            raise ParameterError(problems, f"NPS AUV parameter set {self.name!r}")
        q, L = self.q, self.L
        theta = np.array([
            self.m - self.Xudot_nd * q * L,        # m - X_udot
            self.m - self.Yvdot_nd * q * L,        # m - Y_vdot
            self.Iz - self.Nrdot_nd * q * L ** 3,  # Iz - N_rdot
            self.Cd * q,                           # -X_u|u|
            -self.Yv_nd * q,                       # -Y_v
            -self.Nr_nd * q * L ** 2,              # -N_r
            -self.Yr_nd * q * L,                   # -Y_r
            -self.Nv_nd * q * L,                   # -N_v
        ])
        theta.setflags(write=False)
        for i in range(3):
            if not theta[i] > 0.0:
                problems.append(f"M[{i},{i}] = theta{i + 1} ({THETA_NAMES[i]}) = {theta[i]!r} must be > 0 "
                                "(M must be positive definite)")
        if problems:
            raise ParameterError(problems, f"NPS AUV parameter set {self.name!r}")
        object.__setattr__(self, "theta", theta)
        M = np.diag(theta[:3])
        M.setflags(write=False)
        object.__setattr__(self, "M", M)

    # --- derived scalars -------------------------------------------------------------------
    @property
    def q(self) -> float:
        """Dynamic pressure factor q = 0.5 rho L^2 [kg/m] (paper: 14045 kg/m)."""
        return 0.5 * self.rho * self.L ** 2

    @property
    def g(self) -> float:
        """Gravity implied by W and m [m/s^2]."""
        return self.W / self.m

    def with_values(self, **changes) -> "NPSAUVParameters":
        """A validated copy with some fields changed."""
        return replace(self, **changes)

    # --- model matrices (Appendix B) ----------------------------------------------------------
    def C(self, nu) -> np.ndarray:
        """Coriolis-centripetal matrix C(nu), App. B; skew-symmetric for every nu.

        nu : array_like, shape (3,) -- [u, v, r] (m/s, m/s, rad/s)
        """
        t = self.theta
        u, v = float(nu[0]), float(nu[1])
        return np.array([[0.0, 0.0, -t[1] * v],
                         [0.0, 0.0, t[0] * u],
                         [t[1] * v, -t[0] * u, 0.0]])

    def D(self, nu) -> np.ndarray:
        """Damping matrix D(nu), App. B; nu^T D(nu) nu >= 0.

        nu : array_like, shape (3,) -- [u, v, r]
        """
        t = self.theta
        return np.array([[t[3] * abs(float(nu[0])), 0.0, 0.0],
                         [0.0, t[4], t[6]],
                         [0.0, t[7], t[5]]])


PAPER = NPSAUVParameters()
HEALEY_LIENARD = NPSAUVParameters(
    name="healey_lienard",
    Iz=13587.0,      # yaw inertia [kg m^2], Healey & Lienard (1993) / MSS npsauv.m
    Yr_nd=3.0e-2,    # Y_r / (q L), Healey & Lienard (1993)
    Cd=0.00385,      # drag coefficient, Healey & Lienard (1993)
    source="Healey & Lienard (1993) via MSS npsauv.m: Iz, Y_r, Cd differ from App. B",
)

PARAMETER_SETS = {"paper": PAPER, "healey_lienard": HEALEY_LIENARD}
#: The shipped names; a name's index is its integer code (the plant FMU's ``parameter_set``).
PARAMETER_SET_NAMES = tuple(PARAMETER_SETS)


def parameter_set(name: str) -> NPSAUVParameters:
    """Look up a shipped parameter set by name ('paper' or 'healey_lienard')."""
    try:
        return PARAMETER_SETS[name]
    except KeyError:
        raise ParameterError(f"parameter_set = {name!r} is not one of {sorted(PARAMETER_SETS)}") from None

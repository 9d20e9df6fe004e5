"""The 6-DOF NPS AUV II: the Appendix-A model (item 1) and the full Healey & Lienard plant (item 2).

Source of every number: Healey & Lienard (1993), "Multivariable sliding mode control for
autonomous diving and steering of unmanned underwater vehicles", IEEE J. Oceanic Eng. 18(3), as
carried by Fossen's Marine Systems Simulator, ``VESSELS/npsauv.m`` (cybergalactic/MSS, revision 2a04df5 of
2019-08-01; why that one and where the model departs from it: docs/paper-notes.md, "Where the 6-DOF model comes
from"): L = 5.3 m,
rho = 1000 kg/m^3, m = 5454.54 kg, W = B = 53 400 N, r_G = (0, 0, 0.061) m, r_B = 0,
Ix = 2038, Iy = Iz = 13 587 kg m^2, Ixy = Iyz = Ixz = -13.58 kg m^2, surge drag Cd0 = 0.00385,
cross-flow drag integrand 0.5 * 0.6 for sway and heave (the file declares C_dy = 0.5, C_dz = 0.6 but that
revision's integrals use 0.6 for both; later ones 0.6 for heave only) over 11 stations 0.53 m apart, and the nondimensional hydrodynamic derivatives below,
scaled by ``rho L^k / 2`` (k = 2 .. 5, the power that makes each term dimensional).

Two plants
----------
**Item 2, the "true vehicle"** (:func:`hl_rhs`): ``M nu' + C_RB(nu) nu + g(eta) = f_HL(nu) + tau``
with M = M_RB + M_A, the rigid-body Coriolis matrix C_RB of (57) built from M_RB, the restoring
forces g(eta) of (58) (:func:`.sixdof.restoring`), and :func:`hl_forces` -- every hydrodynamic term
of npsauv.m with its speed dependence (e.g. ``Y_v u v``, ``M_uq u q``), the quadratic cross-coupling
terms (``X_vr v r``, ``Z_vv v^2``, ...), the surge drag and the cross-flow drag strip sums. The
fins and the propeller of npsauv.m are replaced by the generalised force tau in R^6 (their terms,
including the propeller-induced ``epsilon`` terms, are dropped); the surge drag, which npsauv.m
writes inside its propeller term as ``-Cd0 rho L^2/2 u^2``, is kept as ``-Cd0 rho L^2/2 |u| u``.
Two deliberate departures from the file's cross-flow lines, both to make the strip force physical
(a local force ``-rho/2 c U_cf (v + x r, w - x q)`` per unit length at station x, so the strips
only ever dissipate: power ``-rho/2 c sum U_cf^3 dx <= 0``): the heave sum enters Z with a minus
sign (the file adds it, which would push the hull along w), and the pitch moment is
``-sum x Z_local`` (the file's integrand uses ``w + x q`` where its heave sum uses ``w - x q``).

**Item 1, the Appendix-A model** (:func:`npsauv_appendix_a` -> :class:`.sixdof.SixDOFParameters`):
``M nu' + C(nu) nu + D(nu) nu + g(eta) = tau`` with the same M and g, C(nu) by (57) from the
whole M (rigid body and added mass), and ``D(nu) = D_l + D_q diag(|nu|)``. Rule for the
speed-dependent terms: they are evaluated at the nominal speed U0 (default 1 m/s, as the paper's
Appendix B takes its coefficients) **and** the linear part that (57)'s added-mass Coriolis matrix
C_A already contributes at U0 (the Munk moments, e.g. ``(X_udot - Y_vdot) u v``) is subtracted:

    D_l = -(d f_HL / d nu at nu0) - (C_A(nu0) + C_A(.) nu0),     nu0 = [U0, 0, 0, 0, 0, 0]

(surge column excluded: the surge drag is D_q[0, 0] |u| u). Why: Healey & Lienard's derivatives
were identified on the full vehicle, so they already contain the Munk moments; taking them as D
entries *and* keeping C_A (what Appendix B does in 3 DOF) counts those moments twice. With this rule
item 1 and item 2 have the same linearisation about straight, level flight at U0 (tested), and
D_l's symmetric part is still positive semidefinite (property 3). :data:`Linearisation.APPENDIX_B`
gives the paper's rule (the derivatives taken as they are) for comparison. Quadratic damping: the
surge drag ``D_q[0,0] = Cd0 rho L^2/2`` and the cross-flow strips for pure sway, heave, pitch and yaw
(``D_q[1,1] = D_q[2,2] = rho/2 c sum dx``, ``D_q[4,4] = D_q[5,5] = rho/2 c sum |x|^3 dx``). The
quadratic cross-coupling terms (``X_vv v^2``, ``Y_vw v w``, ...) and the speed dependence away from
U0 have no place in the Appendix-A structure: they are what item 2 adds.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field, fields

import numpy as np

from . import floatmath
from .errors import ParameterError, check_range, parse_enum
from .params import PARAMETER_SET_NAMES, PARAMETER_SETS
from .sixdof import (SixDOFParameters, rows_times, added_mass_from_sname, coriolis_force_floats, coriolis_matrix,
                     kinematics_floats, restoring, restoring_floats, rk4_floats, sixdof_from_nps, sixdof_nu_dot,
                     sixdof_rhs, sparse_rows)

#: Where the numbers come from (recorded with every run).
SOURCE = "Healey & Lienard (1993) via Fossen's MSS VESSELS/npsauv.m"

#: Cross-flow strip stations x_i = -L/2 + i L/10, i = 0..10 (npsauv.m), as fractions of L.
N_STATIONS = 11


@dataclass(frozen=True)
class HealeyLienardCoefficients:
    """Rigid-body data and nondimensional hydrodynamic derivatives of the NPS AUV II.

    Every value from Healey & Lienard (1993) as carried by MSS ``VESSELS/npsauv.m``. A derivative
    named ``Yv`` multiplies ``rho L^2/2 u v`` (the power of L makes it dimensional: forces carry
    L^2 for two velocities, L^3 for a velocity and a rate, L^4 for two rates; moments one power more).
    Added masses (``*dot``) are scaled like the matching acceleration term.
    """

    L: float = 5.3            # length [m]
    rho: float = 1000.0       # water density [kg/m^3]
    m: float = 5454.54        # mass [kg]
    W: float = 53400.0        # weight [N]
    B: float = 53400.0        # buoyancy [N]
    z_G: float = 0.061        # centre of gravity below CO [m] (x_G = y_G = 0, r_B = 0)
    Ix: float = 2038.0        # roll inertia [kg m^2]
    Iy: float = 13587.0       # pitch inertia [kg m^2]
    Iz: float = 13587.0       # yaw inertia [kg m^2]
    Ixy: float = -13.58       # products of inertia [kg m^2]
    Iyz: float = -13.58
    Izx: float = -13.58
    Cd0: float = 0.00385      # surge drag coefficient [-] (X = -Cd0 rho L^2/2 |u| u)
    c_cf: float = 0.3         # cross-flow drag integrand 0.5 * 0.6 [-] (local force -rho/2 c U_cf v_l per m)
    # surge
    Xpp: float = 7.0e-3
    Xqq: float = -1.5e-2
    Xrr: float = 4.0e-3
    Xpr: float = 7.5e-4
    Xudot: float = -7.6e-3
    Xwq: float = -2.0e-1
    Xvp: float = -3.0e-3
    Xvr: float = 2.0e-2
    Xvv: float = 5.3e-2
    Xww: float = 1.7e-1
    # sway
    Ypdot: float = 1.2e-4
    Yrdot: float = 1.2e-3
    Ypq: float = 4.0e-3
    Yqr: float = -6.5e-3
    Yvdot: float = -5.5e-2
    Yp: float = 3.0e-3
    Yr: float = 3.0e-2
    Yvq: float = 2.4e-2
    Ywp: float = 2.3e-1
    Ywr: float = -1.9e-2
    Yv: float = -1.0e-1
    Yvw: float = 6.8e-2
    # heave
    Zqdot: float = -6.8e-3
    Zpp: float = 1.3e-4
    Zpr: float = 6.7e-3
    Zrr: float = -7.4e-3
    Zwdot: float = -2.4e-1
    Zq: float = -1.4e-1
    Zvp: float = -4.8e-2
    Zvr: float = 4.5e-2
    Zw: float = -3.0e-1
    Zvv: float = -6.8e-2
    # roll
    Kpdot: float = -1.0e-3
    Krdot: float = -3.4e-5
    Kpq: float = -6.9e-5
    Kqr: float = 1.7e-2
    Kvdot: float = 1.2e-4
    Kp: float = -1.1e-2
    Kr: float = -8.4e-4
    Kvq: float = -5.1e-3
    Kwp: float = -1.3e-4
    Kwr: float = 1.4e-2
    Kv: float = 3.1e-3
    Kvw: float = -1.9e-1
    # pitch
    Mqdot: float = -1.7e-2
    Mpp: float = 5.3e-5
    Mpr: float = 5.0e-3
    Mrr: float = 2.9e-3
    Mwdot: float = -6.8e-3
    Muq: float = -6.8e-2
    Mvp: float = 1.2e-3
    Mvr: float = 1.7e-2
    Muw: float = 1.0e-1
    Mvv: float = -2.6e-2
    # yaw
    Npdot: float = -3.4e-5
    Nrdot: float = -3.4e-3
    Npq: float = -2.1e-2
    Nqr: float = 2.7e-3
    Nvdot: float = 1.2e-3
    Np: float = -8.4e-4
    Nr: float = -1.6e-2
    Nvq: float = -1.0e-2
    Nwp: float = -1.7e-2
    Nwr: float = 7.4e-3
    Nv: float = -7.4e-3
    Nvw: float = -2.7e-2
    stations: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        problems: list[str] = []
        for f in fields(self):
            if not f.init:
                continue
            if f.name in ("L", "rho", "m", "W", "Ix", "Iy", "Iz"):
                check_range(f.name, getattr(self, f.name), problems, lo=0.0, lo_open=True)
            elif f.name in ("B", "Cd0", "c_cf"):
                check_range(f.name, getattr(self, f.name), problems, lo=0.0)
            else:
                check_range(f.name, getattr(self, f.name), problems)
        if problems:
            raise ParameterError(problems, "Healey & Lienard coefficients")
        st = np.array([-0.5 * self.L + i * self.L / (N_STATIONS - 1) for i in range(N_STATIONS)])
        st.setflags(write=False)
        object.__setattr__(self, "stations", st)

    def r(self, k: int) -> float:
        """Scaling rho L^k / 2 [kg m^(k-3)]."""
        return 0.5 * self.rho * self.L ** k

    @property
    def dx(self) -> float:
        """Strip width of the cross-flow sums [m] (L/10, npsauv.m)."""
        return self.L / (N_STATIONS - 1)

    def added_mass(self) -> np.ndarray:
        """M_A (6, 6) = -[X_udot ...], SNAME, dimensional."""
        r3, r4, r5 = self.r(3), self.r(4), self.r(5)
        return added_mass_from_sname(dict(
            X_udot=self.Xudot * r3, Y_vdot=self.Yvdot * r3, Y_pdot=self.Ypdot * r4, Y_rdot=self.Yrdot * r4,
            Z_wdot=self.Zwdot * r3, Z_qdot=self.Zqdot * r4, K_vdot=self.Kvdot * r4, K_pdot=self.Kpdot * r5,
            K_rdot=self.Krdot * r5, M_wdot=self.Mwdot * r4, M_qdot=self.Mqdot * r5, N_vdot=self.Nvdot * r4,
            N_pdot=self.Npdot * r5, N_rdot=self.Nrdot * r5))


HL_COEFFICIENTS = HealeyLienardCoefficients()


class Linearisation(enum.Enum):
    """How item 1 turns Healey & Lienard's speed-dependent derivatives into D_l entries."""

    HEALEY_LIENARD = "healey_lienard"  # same linearisation at U0 as item 2 (C_A's part subtracted)
    APPENDIX_B = "appendix_b"          # the derivatives at U0 taken as they are (the paper's 3-DOF rule)


def hl_forces(nu, c: HealeyLienardCoefficients = HL_COEFFICIENTS) -> np.ndarray:
    """Hydrodynamic forces f_HL(nu) of Healey & Lienard (npsauv.m), shape (6,) [N, N m].

    Everything on the right-hand side of npsauv.m except the rigid-body Coriolis terms, the
    restoring forces and the fin/propeller forces (module docstring for the two corrected
    cross-flow signs). nu : shape (6,) -- [u, v, w, p, q, r] (m/s, rad/s).
    """
    return np.array(hl_forces_floats([float(x) for x in nu], c))


def hl_forces_floats(nu, c: HealeyLienardCoefficients = HL_COEFFICIENTS) -> list:
    """:func:`hl_forces` on Python floats (nu: 6 floats), a list of 6 floats."""
    u, v, w, p, q, r = nu
    r2, r3, r4, r5 = c.r(2), c.r(3), c.r(4), c.r(5)
    X = (r3 * (c.Xvr * v * r + c.Xwq * w * q + c.Xvp * v * p)
         + r4 * (c.Xqq * q * q + c.Xrr * r * r + c.Xpr * p * r + c.Xpp * p * p)
         + r2 * (c.Xvv * v * v + c.Xww * w * w) - c.Cd0 * r2 * abs(u) * u)
    Y = (r2 * (c.Yv * u * v + c.Yvw * v * w)
         + r3 * (c.Yp * u * p + c.Yr * u * r + c.Yvq * v * q + c.Ywp * w * p + c.Ywr * w * r)
         + r4 * (c.Ypq * p * q + c.Yqr * q * r))
    Z = (r2 * (c.Zw * u * w + c.Zvv * v * v)
         + r3 * (c.Zq * u * q + c.Zvp * v * p + c.Zvr * v * r)
         + r4 * (c.Zpp * p * p + c.Zpr * p * r + c.Zrr * r * r))
    K = (r3 * (c.Kv * u * v + c.Kvw * v * w)
         + r4 * (c.Kp * u * p + c.Kr * u * r + c.Kvq * v * q + c.Kwp * w * p + c.Kwr * w * r)
         + r5 * (c.Kpq * p * q + c.Kqr * q * r))
    Mm = (r3 * (c.Muw * u * w + c.Mvv * v * v)
          + r4 * (c.Muq * u * q + c.Mvp * v * p + c.Mvr * v * r)
          + r5 * (c.Mpp * p * p + c.Mpr * p * r + c.Mrr * r * r))
    N = (r3 * (c.Nv * u * v + c.Nvw * v * w)
         + r4 * (c.Np * u * p + c.Nr * u * r + c.Nvq * v * q + c.Nwp * w * p + c.Nwr * w * r)
         + r5 * (c.Npq * p * q + c.Nqr * q * r))
    cf = cross_flow_forces(v, w, q, r, c)
    return [X, Y + cf[0], Z + cf[1], K, Mm + cf[2], N + cf[3]]


def cross_flow_forces(v: float, w: float, q: float, r: float,
                      c: HealeyLienardCoefficients = HL_COEFFICIENTS) -> tuple[float, float, float, float]:
    """Cross-flow drag (Y, Z, M, N) [N, N, N m, N m] by the strip sums of npsauv.m.

    Local cross-flow velocity at station x: v_l = v + x r, w_l = w - x q, U_cf = |(v_l, w_l)|;
    local force per unit length -rho/2 c U_cf (v_l, w_l); Y, Z its sums, N = sum x Y_l, M = -sum x Z_l.
    """
    k = -0.5 * c.rho * c.c_cf * c.dx
    Y = Z = M = N = 0.0
    for x in c.stations.tolist():
        vl = v + x * r
        wl = w - x * q
        ucf = math.sqrt(vl * vl + wl * wl)
        yl = k * ucf * vl
        zl = k * ucf * wl
        Y += yl
        Z += zl
        N += x * yl
        M -= x * zl
    return Y, Z, M, N


def _rigid_body_matrix(c: HealeyLienardCoefficients) -> SixDOFParameters:
    """The rigid body alone (no added mass, no damping) as a SixDOFParameters (gives M_RB)."""
    return SixDOFParameters(m=c.m, Ix=c.Ix, Iy=c.Iy, Iz=c.Iz, Ixy=c.Ixy, Iyz=c.Iyz, Izx=c.Izx,
                            r_G=(0.0, 0.0, c.z_G), r_B=(0.0, 0.0, 0.0), M_A=np.zeros((6, 6)),
                            D_l=np.zeros((6, 6)), D_q=np.zeros((6, 6)), W=c.W, B=c.B, name="npsauv_rigid_body")


def hl_linear_derivatives(c: HealeyLienardCoefficients = HL_COEFFICIENTS, U0: float = 1.0) -> np.ndarray:
    """A = d f_HL / d nu at nu0 = [U0, 0, ..., 0], shape (6, 6), surge column set to 0 (the surge
    drag is quadratic, D_q[0, 0]). Exact: the terms linear in (v, w, p, q, r) are those times u."""
    r2, r3, r4 = c.r(2), c.r(3), c.r(4)
    A = np.zeros((6, 6))
    A[1, 1], A[1, 3], A[1, 5] = c.Yv * r2 * U0, c.Yp * r3 * U0, c.Yr * r3 * U0
    A[2, 2], A[2, 4] = c.Zw * r2 * U0, c.Zq * r3 * U0
    A[3, 1], A[3, 3], A[3, 5] = c.Kv * r3 * U0, c.Kp * r4 * U0, c.Kr * r4 * U0
    A[4, 2], A[4, 4] = c.Muw * r3 * U0, c.Muq * r4 * U0
    A[5, 1], A[5, 3], A[5, 5] = c.Nv * r3 * U0, c.Np * r4 * U0, c.Nr * r4 * U0
    return A


def coriolis_linearisation(M, nu0) -> np.ndarray:
    """d (C(nu) nu) / d nu at nu0 for C of (57) built from M: column j = C(nu0) e_j + C(e_j) nu0 (exact,
    C(nu) nu is quadratic in nu)."""
    nu0 = np.asarray(nu0, dtype=float)
    C0 = coriolis_matrix(M, nu0)
    out = np.empty((6, 6))
    for j in range(6):
        e = np.zeros(6)
        e[j] = 1.0
        out[:, j] = C0[:, j] + coriolis_matrix(M, e) @ nu0
    return out


def npsauv_appendix_a(c: HealeyLienardCoefficients = HL_COEFFICIENTS, U0: float = 1.0,
                      rule: Linearisation = Linearisation.HEALEY_LIENARD,
                      name: str = "npsauv_6dof") -> SixDOFParameters:
    """Item 1: the 6-DOF NPS AUV II in the Appendix-A form (module docstring for the rule).

    U0 : nominal surge speed [m/s] > 0 at which the speed-dependent derivatives are evaluated.
    returns : :class:`.sixdof.SixDOFParameters` (validated: M = M^T > 0, nu^T D nu >= 0).
    """
    problems: list[str] = []
    check_range("U0", U0, problems, lo=0.0, lo_open=True, unit="m/s")
    if problems:
        raise ParameterError(problems, "Appendix-A NPS AUV II")
    rule = rule if isinstance(rule, Linearisation) else Linearisation(str(rule))
    MA = c.added_mass()
    D_l = -hl_linear_derivatives(c, U0)
    if rule is Linearisation.HEALEY_LIENARD:
        nu0 = np.array([U0, 0.0, 0.0, 0.0, 0.0, 0.0])
        lin = coriolis_linearisation(MA, nu0)
        lin[:, 0] = 0.0          # surge column: quadratic drag only (C_A(nu0) nu0 has no linear u part)
        D_l = D_l - lin
    D_l[np.abs(D_l) < 1e-9 * np.max(np.abs(D_l))] = 0.0   # rounding residue of the subtraction -> exact 0
    k = 0.5 * c.rho * c.c_cf * c.dx
    xs = c.stations
    D_q = np.zeros((6, 6))
    D_q[0, 0] = c.Cd0 * c.r(2)                          # surge drag [kg/m]
    D_q[1, 1] = D_q[2, 2] = k * N_STATIONS              # cross-flow, pure sway / heave [kg/m]
    D_q[4, 4] = D_q[5, 5] = k * float(np.sum(np.abs(xs) ** 3))   # cross-flow, pure pitch / yaw [kg m^2]
    return SixDOFParameters(
        m=c.m, Ix=c.Ix, Iy=c.Iy, Iz=c.Iz, Ixy=c.Ixy, Iyz=c.Iyz, Izx=c.Izx, r_G=(0.0, 0.0, c.z_G),
        r_B=(0.0, 0.0, 0.0), M_A=MA, D_l=D_l, D_q=D_q, W=c.W, B=c.B, name=name,
        source=f"{SOURCE}; Appendix-A form, derivatives at U0 = {U0} m/s, rule {rule.value}")


@dataclass(frozen=True, eq=False)
class HealeyLienardPlant:
    """Item 2: the full Healey & Lienard plant driven by tau in R^6 (module docstring).

    ``M``, ``M_inv`` and ``M_RB`` come from the same construction as item 1's, so the two plants
    share M and g(eta) exactly and differ only in their force models.
    """

    coefficients: HealeyLienardCoefficients = HL_COEFFICIENTS
    name: str = "healey_lienard_6dof"
    rigid: SixDOFParameters = field(init=False, repr=False)
    M: np.ndarray = field(init=False, repr=False)
    M_inv: np.ndarray = field(init=False, repr=False)
    float_program: tuple = field(init=False, repr=False)   # rows of M_RB, M^-1, g coefficients (hl_rhs)

    def __post_init__(self):
        c = self.coefficients
        rigid = _rigid_body_matrix(c)
        M = np.array(rigid.M_RB + c.added_mass())
        M.setflags(write=False)
        Mi = np.array(floatmath.inv(M))              # Python floats: the same bits on every CPU (LAPACK's are not)
        Mi.setflags(write=False)
        object.__setattr__(self, "rigid", rigid)
        object.__setattr__(self, "M", M)
        object.__setattr__(self, "M_inv", Mi)
        object.__setattr__(self, "float_program", (sparse_rows(rigid.M_RB), sparse_rows(Mi),
                                                   rigid.restoring_coefficients))

    @property
    def W(self) -> float:
        return self.coefficients.W

    def g(self, eta) -> np.ndarray:
        """Restoring forces (58), the same function as item 1's."""
        return restoring(eta, self.rigid)


HL_PLANT = HealeyLienardPlant()


def _hl_accel(phi, theta, nu, tau, p: HealeyLienardPlant) -> list:
    """nu' = M^-1 (tau + f_HL(nu) - C_RB(nu) nu - g(eta)) on Python floats."""
    MRB_rows, Mi_rows, gc = p.float_program
    fh = hl_forces_floats(nu, p.coefficients)
    crb = coriolis_force_floats(MRB_rows, nu)
    g = restoring_floats(phi, theta, gc)
    return rows_times(Mi_rows, [tau[i] + fh[i] - crb[i] - g[i] for i in range(6)])


def hl_nu_dot(eta, nu, tau, p: HealeyLienardPlant = HL_PLANT) -> np.ndarray:
    """nu' = M^-1 (tau + f_HL(nu) - C_RB(nu) nu - g(eta)), shape (6,)."""
    return np.array(_hl_accel(float(eta[3]), float(eta[4]), [float(c) for c in nu], [float(c) for c in tau], p))


def _hl_deriv(x, tau, p) -> list:
    return list(kinematics_floats(x)) + _hl_accel(x[3], x[4], x[6:12], tau, p)


def hl_rhs(t: float, x, tau, p: HealeyLienardPlant = HL_PLANT) -> np.ndarray:
    """Pure right-hand side of item 2, layout of :data:`.sixdof.STATE_NAMES` (eta, nu), shape (12,)."""
    return np.array(_hl_deriv([float(c) for c in x], [float(c) for c in tau], p))


def _hl_rk4(t0: float, x0, h: float, tau, p: HealeyLienardPlant, n_sub: int) -> np.ndarray:
    """Fast private path of ``rk4_step(hl_rhs, ...)``, bit-identical (:func:`.sixdof.rk4_floats`)."""
    return rk4_floats(_hl_deriv, x0, h, tau, p, n_sub)


hl_rhs._rk4_fast = _hl_rk4


#: The item-1 set with the defaults (U0 = 1 m/s, Healey & Lienard linearisation).
NPSAUV_6DOF = npsauv_appendix_a()

#: Names of the 6-DOF parameter sets, in the order of the plant/controller FMUs' ``parameter_set``
#: codes: the item-1 set, then the 6-DOF embeddings (:func:`.sixdof.sixdof_from_nps`) of the 3-DOF sets.
SIXDOF_SET = "npsauv_6dof"
SIXDOF_PARAMETER_SETS = (SIXDOF_SET,) + PARAMETER_SET_NAMES


def sixdof_parameter_set(name: str) -> SixDOFParameters:
    """The 6-DOF set named ``name`` (:data:`SIXDOF_PARAMETER_SETS`)."""
    if name == SIXDOF_SET:
        return NPSAUV_6DOF
    if name in PARAMETER_SETS:
        return sixdof_from_nps(PARAMETER_SETS[name])
    raise ParameterError(f"parameter_set = {name!r} is not one of {list(SIXDOF_PARAMETER_SETS)}")


class Plant6(enum.Enum):
    """Which 6-DOF plant is integrated (order = the plant FMU's ``plant`` code)."""

    APPENDIX_A = "appendix_a"          # item 1: the controllers' own model structure
    HEALEY_LIENARD = "healey_lienard"  # item 2: the full Healey & Lienard equations (true vehicle)

    @classmethod
    def parse(cls, value) -> "Plant6":
        return parse_enum(cls, value, "plant")


def plant6_functions(plant: Plant6, parameter_set_name: str):
    """(rhs, nu_dot, p) of a 6-DOF plant: ``rhs(t, x, tau, p)``, ``nu_dot(eta, nu, tau, p)``.
    The Healey & Lienard plant exists for the NPS AUV II set only (ParameterError otherwise)."""
    plant = Plant6.parse(plant)
    if plant is Plant6.HEALEY_LIENARD:
        if parameter_set_name != SIXDOF_SET:
            raise ParameterError(f"plant = 'healey_lienard' needs parameter_set = {SIXDOF_SET!r} (got "
                                 f"{parameter_set_name!r}): the true vehicle is the NPS AUV II")
        return hl_rhs, hl_nu_dot, HL_PLANT
    return sixdof_rhs, sixdof_nu_dot, sixdof_parameter_set(parameter_set_name)

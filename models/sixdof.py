"""General 6-DOF AUV model of Appendix A, eqs. (1)-(2) and (55)-(61).

    M nu' + C(nu) nu + D(nu) nu + g(eta) = tau,      eta' = J(eta) nu

State ``x = [eta, nu] = [x, y, z, phi, theta, psi, u, v, w, p, q, r]`` (m, m, m, rad, rad, rad,
m/s, m/s, m/s, rad/s, rad/s, rad/s; earth-fixed NED position, zyx Euler angles, body-fixed
velocities about the body origin CO); input ``tau = [X, Y, Z, K, M, N]`` (N, N, N, N m, N m, N m).

Discretisation: none here. This module is continuous time only; :func:`sixdof_rhs` is a pure
right-hand side ``f(t, x, tau, p)`` with the signature of :mod:`.integration`, which integrates it
over a communication step with ``tau`` held (zero-order hold) from the start of the step. The
model has no discrete state of its own; everything it remembers is ``x``.

How each printed equation is used (the scan is garbled in places):

* **M, eq. (56).** Built as ``M = M_RB + M_A`` with the standard rigid-body matrix
  ``M_RB = [[m I, -m S(r_G)], [m S(r_G), I_0]]`` (I_0: inertia tensor about CO with the sign
  convention of (56), ``-I_xy`` etc. off the diagonal) and the added-mass matrix
  ``M_A = -[X_udot, X_vdot, ...]`` (SNAME 1950). This reproduces every entry of (56) except two
  scan typos, which it corrects: the printed ``z_G - X_qdot`` is ``m z_G - X_qdot`` and the printed
  ``m x_G - Z_rdot`` (row 6, column 2) is ``m x_G - Y_rdot``; with them M is symmetric.
* **C(nu), eq. (57).** Built from the blocks of M exactly as printed,
  ``C = [[0, -S(M11 nu1 + M12 nu2)], [-S(M11 nu1 + M12 nu2), -S(M21 nu1 + M22 nu2)]]``; it is
  skew-symmetric for every nu (property 2) because S(.) is. Written out, ``C(nu) nu`` is Kirchhoff's
  ``[omega x p_l, v x p_l + omega x h]`` with generalised momenta ``p_l = M11 v + M12 omega``,
  ``h = M21 v + M22 omega``.
* **D(nu).** The paper only says D(nu) nu is dissipative. Here ``D(nu) = D_l + D_q diag(|nu|)``,
  so ``D(nu) nu = D_l nu + D_q (|nu| * nu)`` (column j of D_q multiplies |nu_j| nu_j; e.g.
  ``D_q[0, 0] = -X_u|u|``). Validation enforces property 3, ``nu^T D(nu) nu >= 0`` for every nu,
  by a sufficient condition (see :class:`SixDOFParameters`).
* **g(eta), eq. (58).** The scan repeats the third row and drops the roll row; the standard form
  (Fossen 1994) is used: ``g = -[f_g + f_b; r_G x f_g + r_B x f_b]`` with body-frame weight
  ``f_g = J1^T [0, 0, W]`` and buoyancy ``f_b = -J1^T [0, 0, B]``. It is the gradient of the
  potential energy of :func:`potential_energy` (``d V / dt = g(eta)^T nu``).
* **J(eta), eqs. (59)-(61)** as :mod:`.kinematics`, written out in :func:`kinematics_rhs` (raises at theta = +-pi/2).

:func:`sixdof_from_nps` builds the 6-DOF set equivalent to a 3-DOF :class:`.params.NPSAUVParameters`;
in the horizontal plane (z = phi = theta = w = p = q = 0) its right-hand side equals the 3-DOF
:func:`.plant.vehicle_rhs` and the heave, roll and pitch accelerations are exactly zero. That is a
consequence of its M being diagonal and r_G = r_B = 0: a product of inertia (Izx, Iyz) or an
off-diagonal M22 entry gives the gyroscopic roll/pitch moments ``-(omega x M22 omega)`` = r^2 terms,
and a z_G gives the roll moment ``m z_G u r`` of the centripetal force acting below CO
(see :func:`coriolis_matrix`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Mapping

import numpy as np

from .errors import ParameterError, check_finite, check_range
from . import floatmath
from .floatmath import rows_times, sparse_rows
from .kinematics import J1, skew
from .params import NPSAUVParameters

#: Layout of the 6-DOF state vector x = [eta, nu].
STATE_NAMES = ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")
STATE_UNITS = ("m", "m", "m", "rad", "rad", "rad", "m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s")
#: Layout of the 6-DOF generalised force tau.
INPUT_NAMES = ("X", "Y", "Z", "K", "M", "N")
#: The six degrees of freedom, in the order of the state and input rows (the 6-DOF FMUs' per-DOF suffixes)
DOF_NAMES = ("surge", "sway", "heave", "roll", "pitch", "yaw")
INPUT_UNITS = ("N", "N", "N", "N*m", "N*m", "N*m")
#: Indices of [x, y, psi, u, v, r] (the 3-DOF state of :mod:`.plant`) inside the 6-DOF state.
HORIZONTAL_STATE_INDICES = (0, 1, 5, 6, 7, 11)
#: Indices of [X, Y, N] (the 3-DOF input) inside the 6-DOF input.
HORIZONTAL_INPUT_INDICES = (0, 1, 5)

_FORCE_LETTERS = "XYZKMN"      # SNAME: force/moment component (row of M_A)
_VELOCITY_LETTERS = "uvwpqr"   # SNAME: acceleration component (column of M_A)


def added_mass_from_sname(coefficients: Mapping[str, float]) -> np.ndarray:
    """Added-mass matrix ``M_A`` (6, 6) from SNAME (1950) coefficients, so that ``M = M_RB + M_A``.

    coefficients : mapping like ``{"X_udot": -1.2e3, "Y_rdot": 40.0, ...}``; a name is
        ``<X|Y|Z|K|M|N>_<u|v|w|p|q|r>dot`` in SI units (kg, kg m, kg m^2). Entry (i, j) of M_A is
        ``-coefficient``. A coefficient that is not given takes the value of its symmetric partner
        (``Y_udot`` for ``X_vdot``), or 0 when neither is given; giving both with different values
        is an error, since (56) assumes a symmetric added mass.
    returns : ndarray shape (6, 6), symmetric
    raises : ParameterError listing every unknown name, non-finite value and asymmetric pair
    """
    problems: list[str] = []
    given: dict[tuple[int, int], float] = {}
    for name, value in coefficients.items():
        ok = (isinstance(name, str) and len(name) == 6 and name[1] == "_" and name.endswith("dot")
              and name[0] in _FORCE_LETTERS and name[2] in _VELOCITY_LETTERS)
        if not ok:
            problems.append(f"added-mass coefficient name {name!r} is not of the form "
                            "<X|Y|Z|K|M|N>_<u|v|w|p|q|r>dot")
            continue
        if check_range(name, value, problems):
            given[(_FORCE_LETTERS.index(name[0]), _VELOCITY_LETTERS.index(name[2]))] = float(value)
    MA = np.zeros((6, 6))
    for i in range(6):
        for j in range(i, 6):
            a, b = given.get((i, j)), given.get((j, i))
            if a is not None and b is not None and a != b:
                problems.append(f"{_FORCE_LETTERS[i]}_{_VELOCITY_LETTERS[j]}dot = {a!r} differs from "
                                f"{_FORCE_LETTERS[j]}_{_VELOCITY_LETTERS[i]}dot = {b!r} "
                                "(the added mass of (56) must be symmetric)")
            value = a if a is not None else (b if b is not None else 0.0)
            MA[i, j] = MA[j, i] = -value
    if problems:
        raise ParameterError(problems, "SNAME added-mass coefficients")
    return MA


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class SixDOFParameters:
    """Frozen, validated rigid-body and hydrodynamic coefficients of the 6-DOF model, App. A.

    Vectors and matrices may be given as any array-like; they are stored as read-only float
    ndarrays. Positions are body-fixed, relative to the body origin CO, in m.

    Validation collects all problems, then raises one :class:`.errors.ParameterError`:
    finite values and the right shapes; m, W > 0 and B >= 0; Ix, Iy, Iz > 0; ``M_A`` symmetric to
    1e-9 relative (it is then symmetrised exactly, so M is bit-symmetric); the inertia about the
    CG ``I_G = I_0 + m S(r_G)^2`` positive definite (equivalently M_RB > 0); M = M^T > 0
    (property 1; the message gives the smallest eigenvalue); and property 3,
    ``nu^T D(nu) nu >= 0`` for all nu, through the sufficient conditions: the symmetric part of
    ``D_l`` is positive semidefinite, and for every k
    ``D_q[k,k] >= (1/3) sum_{j!=k} |D_q[k,j]| + (2/3) sum_{i!=k} |D_q[i,k]|``
    (Young's inequality ``a b^2 <= a^3/3 + 2 b^3/3`` bounds each cross term of
    ``sum_ij nu_i D_q[i,j] |nu_j| nu_j``); for a diagonal D_q this is just ``D_q >= 0``.

    Equality compares every field, arrays element-wise.
    """

    m: float                     # mass [kg]
    Ix: float                    # roll moment of inertia about CO [kg m^2]
    Iy: float                    # pitch moment of inertia about CO [kg m^2]
    Iz: float                    # yaw moment of inertia about CO [kg m^2]
    M_A: np.ndarray              # added-mass matrix (6, 6) = -[X_udot ...], SNAME [kg, kg m, kg m^2]
    D_l: np.ndarray              # linear damping matrix (6, 6) [kg/s, kg m/s, kg m^2/s]
    D_q: np.ndarray              # quadratic damping (6, 6): D(nu) = D_l + D_q diag(|nu|) [kg/m, ...]
    W: float                     # weight [N]
    B: float                     # buoyancy [N]
    Ixy: float = 0.0             # product of inertia about CO [kg m^2], enters M as -Ixy
    Iyz: float = 0.0             # product of inertia about CO [kg m^2], enters M as -Iyz
    Izx: float = 0.0             # product of inertia about CO [kg m^2], enters M as -Izx
    r_G: np.ndarray = (0.0, 0.0, 0.0)  # centre of gravity [x_G, y_G, z_G] [m]
    r_B: np.ndarray = (0.0, 0.0, 0.0)  # centre of buoyancy [x_B, y_B, z_B] [m]
    name: str = "sixdof"
    source: str = ""
    M_RB: np.ndarray = field(init=False, repr=False)    # rigid-body inertia (6, 6)
    M: np.ndarray = field(init=False, repr=False)       # M = M_RB + M_A, eq. (56)
    M_inv: np.ndarray = field(init=False, repr=False)   # M^-1 (6, 6)
    restoring_coefficients: tuple = field(init=False, repr=False)  # (W - B, W r_G - B r_B) of (58) [N, N m]
    float_program: tuple = field(init=False, repr=False)  # rows of M, M^-1, D_l, D_q for :func:`sixdof_rhs`

    def __post_init__(self):
        problems: list[str] = []
        owner = f"6-DOF parameter set {self.name!r}"
        inertia_ok = check_range("m", self.m, problems, lo=0.0, lo_open=True, unit="kg")
        for n in ("Ix", "Iy", "Iz"):
            inertia_ok &= check_range(n, getattr(self, n), problems, lo=0.0, lo_open=True, unit="kg m^2")
        for n in ("Ixy", "Iyz", "Izx"):
            inertia_ok &= check_range(n, getattr(self, n), problems, unit="kg m^2")
        check_range("W", self.W, problems, lo=0.0, lo_open=True, unit="N")
        check_range("B", self.B, problems, lo=0.0, unit="N")
        arrays = {}
        for n, shape in (("r_G", (3,)), ("r_B", (3,)), ("M_A", (6, 6)), ("D_l", (6, 6)), ("D_q", (6, 6))):
            try:
                a = np.array(getattr(self, n), dtype=float)
            except (TypeError, ValueError):
                problems.append(f"{n} = {getattr(self, n)!r} is not a real array of shape {shape}")
                continue
            if a.shape != shape:
                problems.append(f"{n} has shape {a.shape}, expected {shape}")
            elif check_finite(n, a, problems):
                arrays[n] = a
        if "M_A" in arrays:
            MA = arrays["M_A"]
            asym = float(np.max(np.abs(MA - MA.T)))
            if asym > 1e-9 * max(1.0, float(np.max(np.abs(MA)))):
                i, j = np.unravel_index(np.argmax(np.abs(MA - MA.T)), MA.shape)
                problems.append(f"M_A is not symmetric: M_A[{i},{j}] = {float(MA[i, j])!r} but "
                                f"M_A[{j},{i}] = {float(MA[j, i])!r} (eq. (56) requires a symmetric added mass)")
                del arrays["M_A"]
            else:
                arrays["M_A"] = 0.5 * (MA + MA.T)
        if "D_l" in arrays:
            DL = arrays["D_l"]
            lam = float(np.linalg.eigvalsh(0.5 * (DL + DL.T))[0])
            if lam < -1e-12 * max(1.0, float(np.max(np.abs(DL)))):
                problems.append(f"symmetric part of D_l has smallest eigenvalue {lam!r} < 0 "
                                "(property 3, nu^T D nu >= 0, needs it positive semidefinite)")
        if "D_q" in arrays:
            DQ = arrays["D_q"]
            A = np.abs(DQ)
            for k in range(6):
                need = float((A[k].sum() - A[k, k]) / 3.0 + 2.0 * (A[:, k].sum() - A[k, k]) / 3.0)
                if DQ[k, k] < need * (1.0 - 1e-12):   # rounding slack on the bound
                    problems.append(f"D_q[{k},{k}] = {float(DQ[k, k])!r} is below {need!r} = (1/3) sum_j |D_q[{k},j]| "
                                    f"+ (2/3) sum_i |D_q[i,{k}]| (off-diagonal); property 3 is then not guaranteed")

        MRB = M = None
        if inertia_ok and "r_G" in arrays and "M_A" in arrays:
            m, rG = float(self.m), arrays["r_G"]
            I0 = np.array([[self.Ix, -self.Ixy, -self.Izx],
                           [-self.Ixy, self.Iy, -self.Iyz],
                           [-self.Izx, -self.Iyz, self.Iz]], dtype=float)
            SG = skew(rG)
            IG = I0 + m * (SG @ SG)          # parallel-axis theorem: inertia about the CG
            lam_G = float(np.linalg.eigvalsh(IG)[0])
            if not lam_G > 0.0:
                problems.append(f"inertia about the CG I_G = I_0 + m S(r_G)^2 has smallest eigenvalue "
                                f"{lam_G!r} <= 0 (m, r_G and Ix..Izx are not a rigid body; M_RB is not "
                                "positive definite)")
            MRB = np.zeros((6, 6))
            MRB[:3, :3] = m * np.eye(3)
            MRB[:3, 3:] = -m * SG
            MRB[3:, :3] = m * SG
            MRB[3:, 3:] = I0
            M = MRB + arrays["M_A"]
            lam = float(np.linalg.eigvalsh(M)[0])
            if not lam > 0.0:
                problems.append(f"M = M_RB + M_A has smallest eigenvalue {lam!r} <= 0 "
                                "(property 1 requires M = M^T > 0)")
        if problems:
            raise ParameterError(problems, owner)
        for n, a in arrays.items():
            object.__setattr__(self, n, _frozen(a))
        object.__setattr__(self, "M_RB", _frozen(MRB))
        object.__setattr__(self, "M", _frozen(M))
        object.__setattr__(self, "M_inv", _frozen(np.array(floatmath.inv(M))))   # the same bits on every CPU
        W, B = float(self.W), float(self.B)
        (xg, yg, zg), (xb, yb, zb) = arrays["r_G"].tolist(), arrays["r_B"].tolist()
        object.__setattr__(self, "restoring_coefficients",
                           (W - B, xg * W - xb * B, yg * W - yb * B, zg * W - zb * B))
        object.__setattr__(self, "float_program", (sparse_rows(self.M), sparse_rows(self.M_inv),
                                                   sparse_rows(self.D_l), sparse_rows(self.D_q),
                                                   self.restoring_coefficients))

    def __eq__(self, other):
        if other.__class__ is not self.__class__:
            return NotImplemented
        return all(np.array_equal(getattr(self, f.name), getattr(other, f.name))
                   if isinstance(getattr(self, f.name), np.ndarray) else getattr(self, f.name) == getattr(other, f.name)
                   for f in fields(self) if f.init)

    __hash__ = None  # arrays inside: not hashable

    def with_values(self, **changes) -> "SixDOFParameters":
        """A validated copy with some fields changed."""
        return replace(self, **changes)

    # --- model matrices (Appendix A) -----------------------------------------------------------
    def C(self, nu) -> np.ndarray:
        """Coriolis-centripetal matrix C(nu), eq. (57); see :func:`coriolis_matrix`."""
        return coriolis_matrix(self.M, nu)

    def D(self, nu) -> np.ndarray:
        """Damping matrix D(nu) = D_l + D_q diag(|nu|), shape (6, 6); nu^T D(nu) nu >= 0.

        nu : array_like, shape (6,) -- [u, v, w, p, q, r]
        """
        return self.D_l + self.D_q * np.abs(np.asarray(nu, dtype=float))[None, :]

    def g(self, eta) -> np.ndarray:
        """Restoring forces and moments g(eta), eq. (58) in the standard form; see :func:`restoring`."""
        return restoring(eta, self)


def coriolis_matrix(M, nu) -> np.ndarray:
    """Coriolis-centripetal matrix of Sagatun & Fossen, eq. (57), from any symmetric 6x6 M.

    C(nu) = [[0, -S(M11 nu1 + M12 nu2)], [-S(M11 nu1 + M12 nu2), -S(M21 nu1 + M22 nu2)]]

    M  : array_like shape (6, 6), symmetric (eq. (57) uses M21 = M12^T)
    nu : array_like shape (6,) -- [u, v, w, p, q, r] (m/s, rad/s)
    returns : ndarray shape (6, 6) with C = -C^T exactly (property 2)

    In the horizontal plane (w = p = q = 0) ``C(nu) nu = [omega x p_l, v x p_l + omega x h]``
    (p_l = M11 v + M12 omega, h = M21 v + M22 omega) has a roll/pitch part
    ``(-M22[1,2] r^2, M22[0,2] r^2)`` from an off-diagonal M22 (e.g. ``(Iyz r^2, -Izx r^2)``, the
    rigid-body ``omega x I omega``) plus, from M12/M21, e.g. ``(-m z_G u r, -m z_G v r)`` for
    r_G = (0, 0, z_G). With a diagonal M both vanish.
    """
    M = np.asarray(M, dtype=float)
    nu = np.asarray(nu, dtype=float)
    v, w = nu[:3], nu[3:]
    a = M[:3, :3] @ v + M[:3, 3:] @ w   # generalised linear momentum p_l
    b = M[3:, :3] @ v + M[3:, 3:] @ w   # generalised angular momentum h
    Sa = skew(a)
    out = np.zeros((6, 6))
    out[:3, 3:] = -Sa
    out[3:, :3] = -Sa
    out[3:, 3:] = -skew(b)
    return out


def restoring(eta, p: SixDOFParameters) -> np.ndarray:
    """Gravitational and buoyant forces and moments g(eta), eq. (58), standard Fossen (1994) form.

    eta : array_like shape (6,) -- [x, y, z, phi, theta, psi]; only phi and theta enter
    returns : ndarray shape (6,) [N, N, N, N m, N m, N m]; zero when W = B and r_G = r_B

    The scan of (58) prints the heave row twice and drops the roll row; the rows below are
    ``-[f_g + f_b; r_G x f_g + r_B x f_b]`` with f_g = J1^T [0,0,W], f_b = -J1^T [0,0,B].
    """
    sphi, cphi = math.sin(eta[3]), math.cos(eta[3])
    sth, cth = math.sin(eta[4]), math.cos(eta[4])
    dWB, cx, cy, cz = p.restoring_coefficients   # W - B [N], W r_G - B r_B [N m]
    return np.array([
        dWB * sth,
        -dWB * cth * sphi,
        -dWB * cth * cphi,
        -cy * cth * cphi + cz * cth * sphi,
        cz * sth + cx * cth * cphi,
        -cx * cth * sphi - cy * sth,
    ])


def coriolis_force_floats(M_rows, nu) -> tuple:
    """C(nu) nu of (57) without forming C, ``[omega x a, v x a + omega x b]`` with [a; b] = M nu (M given
    by :func:`sparse_rows`), on Python floats; nu a sequence of 6 floats."""
    a0, a1, a2, b0, b1, b2 = rows_times(M_rows, nu)
    v0, v1, v2, w0, w1, w2 = nu
    return (w1 * a2 - w2 * a1, w2 * a0 - w0 * a2, w0 * a1 - w1 * a0,
            (v1 * a2 - v2 * a1) + (w1 * b2 - w2 * b1),
            (v2 * a0 - v0 * a2) + (w2 * b0 - w0 * b2),
            (v0 * a1 - v1 * a0) + (w0 * b1 - w1 * b0))


def restoring_floats(phi: float, theta: float, coefficients) -> tuple:
    """g(eta) of (58) (:func:`restoring`) on Python floats from (W - B, W r_G - B r_B)."""
    sphi, cphi = math.sin(phi), math.cos(phi)
    sth, cth = math.sin(theta), math.cos(theta)
    dWB, cx, cy, cz = coefficients
    return (dWB * sth, -dWB * cth * sphi, -dWB * cth * cphi, -cy * cth * cphi + cz * cth * sphi,
            cz * sth + cx * cth * cphi, -cx * cth * sphi - cy * sth)


def _accel(phi, theta, nu, tau, program) -> list:
    """nu' of eq. (1) on Python floats: M^-1 (tau - C(nu) nu - D_l nu - D_q (|nu| nu) - g(eta))."""
    M_rows, Mi_rows, Dl_rows, Dq_rows, gc = program
    cnu = coriolis_force_floats(M_rows, nu)
    dl = rows_times(Dl_rows, nu)
    dq = rows_times(Dq_rows, [abs(c) * c for c in nu])
    g = restoring_floats(phi, theta, gc)
    f = [tau[i] - cnu[i] - (dl[i] + dq[i]) - g[i] for i in range(6)]
    return rows_times(Mi_rows, f)


def sixdof_nu_dot(eta, nu, tau, p: SixDOFParameters) -> np.ndarray:
    """Body-fixed acceleration nu' = M^-1 (tau - C(nu) nu - D(nu) nu - g(eta)), eq. (1).

    eta : shape (6,);  nu : shape (6,);  tau : shape (6,) -- [X, Y, Z, K, M, N]
    returns : new ndarray shape (6,) (m/s^2, rad/s^2)

    Computed on Python floats from the non-zero entries of M, M^-1, D_l, D_q (``p.float_program``):
    C(nu) nu as ``[omega x a, v x a + omega x b]`` with [a; b] = M nu (the product of
    :func:`coriolis_matrix` with nu, written out) and D(nu) nu as ``D_l nu + D_q (|nu| * nu)``.
    """
    x = [0.0, 0.0, 0.0, float(eta[3]), float(eta[4]), 0.0] + [float(c) for c in nu]
    return np.array(compiled_deriv(p, kinematics=False)(x, [float(c) for c in tau]))


def coriolis_force(M, nu) -> np.ndarray:
    """C(nu) nu of (57) without forming C: ``[omega x a, v x a + omega x b]``, [a; b] = M nu, shape (6,).

    M : ndarray (6, 6) symmetric;  nu : ndarray (6,). Equals ``coriolis_matrix(M, nu) @ nu`` to rounding.
    """
    return np.array(coriolis_force_floats(sparse_rows(M), [float(c) for c in nu]))


def kinematics_floats(x) -> tuple:
    """eta' = J(eta) nu, eq. (59), written out (J1 (60), J2 (61)), for x = [eta, nu] as 12 Python floats.

    raises : ValueError at pitch theta = +-pi/2 (as :func:`.kinematics.J2`)
    """
    phi, th, psi = x[3], x[4], x[5]
    u, v, w, pp, q, r = x[6:12]
    cphi, sphi = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(th), math.sin(th)
    cpsi, spsi = math.cos(psi), math.sin(psi)
    if abs(cth) < 1e-12:
        raise ValueError(f"J2: pitch theta = {th!r} rad is at the Euler-angle singularity +-pi/2")
    tth = sth / cth
    return (cpsi * cth * u + (-spsi * cphi + cpsi * sth * sphi) * v + (spsi * sphi + cpsi * cphi * sth) * w,
            spsi * cth * u + (cpsi * cphi + sphi * sth * spsi) * v + (-cpsi * sphi + sth * spsi * cphi) * w,
            -sth * u + cth * sphi * v + cth * cphi * w,
            pp + sphi * tth * q + cphi * tth * r,
            cphi * q - sphi * r,
            sphi / cth * q + cphi / cth * r)


def kinematics_rhs(eta, nu) -> np.ndarray:
    """eta' = J(eta) nu, eq. (59), shape (6,) (:func:`kinematics_floats`)."""
    return np.array(kinematics_floats([float(c) for c in eta] + [float(c) for c in nu]))


def _sixdof_deriv(x, tau, p) -> list:
    return list(kinematics_floats(x)) + _accel(x[3], x[4], x[6:12], tau, p.float_program)


def sixdof_rhs(t: float, x, tau, p: SixDOFParameters) -> np.ndarray:
    """Pure right-hand side x' = f(t, x, tau, p) of the 6-DOF model, eqs. (1)-(2).

    t   : float (s, unused: the model is time invariant)
    x   : shape (12,) -- [eta, nu] in the layout of :data:`STATE_NAMES`
    tau : shape (6,) -- [X, Y, Z, K, M, N], held over the integration step
    returns : new ndarray shape (12,) -- [eta', nu']
    raises : ValueError at pitch theta = +-pi/2
    """
    return np.array(_sixdof_deriv([float(c) for c in x], [float(c) for c in tau], p))


def rk4_floats(deriv, x0, h: float, tau, p, n_sub: int) -> np.ndarray:
    """Classical RK4 of :func:`.integration.rk4_step` on Python floats for a right-hand side
    ``deriv(x: list, tau: list, p) -> list``: the same IEEE operations in the same order, element by
    element, as rk4_step does on arrays (x + half k1, ..., x + dt/6 (k1 + 2 (k2 + k3) + k4)), so it is
    bit-identical to rk4_step on ``f(t, x, u, p) = np.array(deriv(x, u, p))`` (tested)."""
    x = [float(c) for c in x0]
    tau = [float(c) for c in tau]
    dt = h / n_sub
    half = 0.5 * dt
    sixth = dt / 6.0
    n = len(x)
    rng = range(n)
    for _ in range(n_sub):
        k1 = deriv(x, tau, p)
        k2 = deriv([x[i] + half * k1[i] for i in rng], tau, p)
        k3 = deriv([x[i] + half * k2[i] for i in rng], tau, p)
        k4 = deriv([x[i] + dt * k3[i] for i in rng], tau, p)
        x = [x[i] + sixth * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]) for i in rng]
    return np.array(x)


def _dot_source(rows, i: int, var: str) -> str:
    """Row i of :func:`rows_times` as one Python expression over the names ``<var><j>``: the same
    operations in the same order (``0.0 + a_i0 x_0 + ...``, left to right), constants as exact literals."""
    return "".join([f" + ({a!r}) * {var}{j}" for j, a in rows[i]]).join(("(0.0", ")"))


def _deriv_source(program, kinematics: bool = True) -> str:
    """Source of ``deriv(x, tau, p) -> list`` equal to :func:`_sixdof_deriv` operation for operation
    (:func:`kinematics_floats`, then :func:`_accel` with :func:`rows_times` unrolled on ``program``'s
    non-zero entries, :func:`coriolis_force_floats` and :func:`restoring_floats` inlined). Without
    ``kinematics``: ``deriv(x, tau)`` -> nu' alone (the 6 entries of :func:`_accel`, no pitch check)."""
    M_rows, Mi_rows, Dl_rows, Dq_rows, (dWB, cx, cy, cz) = program
    dq_cols = sorted({j for row in Dq_rows for j, _ in row})
    ln = ["def deriv(x, tau, p=None):",
          "    x0, x1, x2, phi, th, psi, n0, n1, n2, n3, n4, n5 = x",
          "    cphi = cos(phi); sphi = sin(phi); cth = cos(th); sth = sin(th)"]
    if kinematics:
        ln += ["    cpsi = cos(psi); spsi = sin(psi)",
               "    if abs(cth) < 1e-12:",
               "        raise ValueError(f'J2: pitch theta = {th!r} rad is at the Euler-angle singularity +-pi/2')",
               "    tth = sth / cth"]
    ln += [f"    q{j} = abs(n{j}) * n{j}" for j in dq_cols]
    ln += ["    a0 = " + _dot_source(M_rows, 0, "n"), "    a1 = " + _dot_source(M_rows, 1, "n"),
           "    a2 = " + _dot_source(M_rows, 2, "n"), "    b0 = " + _dot_source(M_rows, 3, "n"),
           "    b1 = " + _dot_source(M_rows, 4, "n"), "    b2 = " + _dot_source(M_rows, 5, "n")]
    cnu = ("n4 * a2 - n5 * a1", "n5 * a0 - n3 * a2", "n3 * a1 - n4 * a0",
           "(n1 * a2 - n2 * a1) + (n4 * b2 - n5 * b1)", "(n2 * a0 - n0 * a2) + (n5 * b0 - n3 * b2)",
           "(n0 * a1 - n1 * a0) + (n3 * b1 - n4 * b0)")
    g = (f"({dWB!r}) * sth", f"-({dWB!r}) * cth * sphi", f"-({dWB!r}) * cth * cphi",
         f"-({cy!r}) * cth * cphi + ({cz!r}) * cth * sphi", f"({cz!r}) * sth + ({cx!r}) * cth * cphi",
         f"-({cx!r}) * cth * sphi - ({cy!r}) * sth")
    for i in range(6):
        ln.append(f"    f{i} = tau[{i}] - ({cnu[i]}) - ({_dot_source(Dl_rows, i, 'n')} + "
                  f"{_dot_source(Dq_rows, i, 'q')}) - ({g[i]})")
    ln.append("    return [")
    if kinematics:
        ln += ["            cpsi * cth * n0 + (-spsi * cphi + cpsi * sth * sphi) * n1 + (spsi * sphi + cpsi * cphi * sth) * n2,",
               "            spsi * cth * n0 + (cpsi * cphi + sphi * sth * spsi) * n1 + (-cpsi * sphi + sth * spsi * cphi) * n2,",
               "            -sth * n0 + cth * sphi * n1 + cth * cphi * n2,",
               "            n3 + sphi * tth * n4 + cphi * tth * n5,",
               "            cphi * n4 - sphi * n5,",
               "            sphi / cth * n4 + cphi / cth * n5,"]
    ln += [f"            {_dot_source(Mi_rows, i, 'f')}," for i in range(6)]
    ln.append("            ]")
    return "\n".join(ln) + "\n"


def _rk4_source(n: int = 12) -> str:
    """Source of ``rk4(x0, h, tau, n_sub)``: :func:`rk4_floats` on ``deriv`` with its element loops
    unrolled (the same operations in the same order, so bit-identical)."""
    xs = [f"x{i}" for i in range(n)]
    lst = lambda names: "[" + ", ".join(names) + "]"  # noqa: E731
    ln = ["def rk4(x0, h, tau, n_sub):",
          f"    {', '.join(xs)} = [float(c) for c in x0]",
          "    tau = [float(c) for c in tau]",
          "    dt = h / n_sub", "    half = 0.5 * dt", "    sixth = dt / 6.0",
          "    for _ in range(n_sub):",
          f"        {', '.join(f'a{i}' for i in range(n))} = deriv({lst(xs)}, tau)",
          f"        {', '.join(f'b{i}' for i in range(n))} = deriv({lst(f'x{i} + half * a{i}' for i in range(n))}, tau)",
          f"        {', '.join(f'c{i}' for i in range(n))} = deriv({lst(f'x{i} + half * b{i}' for i in range(n))}, tau)",
          f"        {', '.join(f'd{i}' for i in range(n))} = deriv({lst(f'x{i} + dt * c{i}' for i in range(n))}, tau)",
          f"        {', '.join(xs)} = "
          + ", ".join(f"x{i} + sixth * (a{i} + 2.0 * (b{i} + c{i}) + d{i})" for i in range(n)),
          f"    return {lst(xs)}"]
    return "\n".join(ln) + "\n"


_COMPILED_DERIVS: dict = {}
_COMPILED_RK4: dict = {}


def compiled_rk4(p: SixDOFParameters):
    """``rk4(x0, h, tau, n_sub) -> list``: :func:`rk4_floats` on :func:`compiled_deriv` with the
    element loops unrolled (bit-identical, tested); compiled once per ``float_program``."""
    fn = _COMPILED_RK4.get(p.float_program)
    if fn is None:
        namespace = {"deriv": compiled_deriv(p)}
        exec(compile(_rk4_source(), f"<sixdof rk4 {p.name}>", "exec"), namespace)  # noqa: S102
        fn = _COMPILED_RK4.setdefault(p.float_program, namespace["rk4"])
    return fn


def compiled_deriv(p: SixDOFParameters, kinematics: bool = True):
    """:func:`_sixdof_deriv` for set ``p`` (or, without ``kinematics``, nu' of :func:`_accel` alone) as
    one generated Python function (constants inlined, no loops; bit-identical, tested), compiled once
    per ``float_program`` and cached."""
    key = (p.float_program, kinematics)
    fn = _COMPILED_DERIVS.get(key)
    if fn is None:
        namespace = {"cos": math.cos, "sin": math.sin}
        exec(compile(_deriv_source(p.float_program, kinematics), f"<sixdof deriv {p.name}>", "exec"), namespace)  # noqa: S102
        fn = _COMPILED_DERIVS.setdefault(key, namespace["deriv"])
    return fn


def _sixdof_rk4(t0: float, x0, h: float, tau, p: SixDOFParameters, n_sub: int) -> np.ndarray:
    """Fast private path of ``rk4_step(sixdof_rhs, ...)`` (bit-identical to :func:`rk4_floats` on
    :func:`_sixdof_deriv`: :func:`compiled_rk4`)."""
    return np.array(compiled_rk4(p)(x0, h, tau, n_sub))


sixdof_rhs._rk4_fast = _sixdof_rk4


def kinetic_energy(nu, p: SixDOFParameters) -> float:
    """Kinetic energy T = 1/2 nu^T M nu [J], M including added mass."""
    nu = np.asarray(nu, dtype=float)
    return 0.5 * float(nu @ p.M @ nu)


def potential_energy(eta, p: SixDOFParameters) -> float:
    """Potential energy V(eta) [J] of weight and buoyancy, zero at z = 0 with r_G, r_B at CO.

    V = -W z_CG + B z_CB (NED, z down) = -(W - B) z - k . (W r_G - B r_B), k = J1^T [0, 0, 1];
    its rate along eta' = J(eta) nu is g(eta)^T nu, so T + V is conserved when tau = 0, D = 0.
    """
    k = J1(eta[3:6])[2]   # third row of J1 = J1^T e3: earth "down" in body axes
    c = float(p.W) * p.r_G - float(p.B) * p.r_B
    return -(float(p.W) - float(p.B)) * float(eta[2]) - float(k @ c)


def state_from_3dof(x3) -> np.ndarray:
    """6-DOF state of a horizontal-plane 3-DOF state [x, y, psi, u, v, r] (z = phi = theta = w = p = q = 0)."""
    x = np.zeros(12)
    x[list(HORIZONTAL_STATE_INDICES)] = np.asarray(x3, dtype=float)
    return x


def tau_from_3dof(tau3) -> np.ndarray:
    """6-DOF input of a 3-DOF input [X, Y, N] (Z = K = M = 0)."""
    tau = np.zeros(6)
    tau[list(HORIZONTAL_INPUT_INDICES)] = np.asarray(tau3, dtype=float)
    return tau


@dataclass(frozen=True)
class NPSVerticalPlaceholders:
    """Heave, roll and pitch coefficients that the paper (App. B, 3 DOF only) does not give.

    PLACEHOLDERS, not data: they only make the 6-DOF set complete and M, D positive. The defaults
    mirror the axisymmetric hull (heave like sway, pitch like yaw, no heave-pitch coupling); the
    roll inertia is the I_x of MSS ``npsauv.m`` (docs/paper-notes.md "Parameters"). They do not
    affect horizontal-plane motion of the equivalent set (its M and D are block diagonal).
    Nondimensional values are scaled like App. B (q = 0.5 rho L^2).
    """

    Ix: float = 2038.0        # roll inertia [kg m^2] (placeholder; MSS Ix, docs/paper-notes.md "Parameters")
    Iy: float = 13587.0       # pitch inertia [kg m^2] (placeholder; MSS yaw inertia, Iy = Iz for a body of revolution)
    Zwdot_nd: float = -5.5e-2  # Z_wdot / (q L) [-] (placeholder = Y_vdot)
    Kpdot_nd: float = 0.0     # K_pdot / (q L^3) [-] (placeholder; ~0 for a body of revolution)
    Mqdot_nd: float = -3.4e-3  # M_qdot / (q L^3) [-] (placeholder = N_rdot)
    Zw_nd: float = -1.0e-1    # Z_w / q [-] (placeholder = Y_v)
    Kp_nd: float = -1.0e-3    # K_p / (q L^2) [-] (placeholder; roll decay time ~5 s with Ix = 2038)
    Mq_nd: float = -1.6e-2    # M_q / (q L^2) [-] (placeholder = N_r)

    def __post_init__(self):
        problems: list[str] = []
        for n in ("Ix", "Iy"):
            check_range(n, getattr(self, n), problems, lo=0.0, lo_open=True, unit="kg m^2")
        for n in ("Zwdot_nd", "Kpdot_nd", "Mqdot_nd"):
            check_range(n, getattr(self, n), problems, hi=0.0)
        for n in ("Zw_nd", "Kp_nd", "Mq_nd"):
            check_range(n, getattr(self, n), problems, hi=0.0, hi_open=True)
        if problems:
            raise ParameterError(problems, "NPS AUV vertical-plane placeholders")


NPS_PLACEHOLDERS = NPSVerticalPlaceholders()


def sixdof_from_nps(p: NPSAUVParameters, vertical: NPSVerticalPlaceholders = NPS_PLACEHOLDERS) -> SixDOFParameters:
    """6-DOF coefficient set equivalent to the 3-DOF NPS AUV II set ``p`` (App. B).

    Neutrally buoyant (B = W = p.W), r_G = r_B = 0, no products of inertia, diagonal M with the
    surge/sway/yaw entries of ``p.M`` (computed by the same expressions, so bit-equal);
    damping ``D_q[0,0] = -X_u|u|`` (quadratic), ``D_l`` sway-yaw block
    ``[[-Y_v, -Y_r], [-N_v, -N_r]]`` (linear), heave/roll/pitch from ``vertical`` (placeholders).
    In the horizontal plane :func:`sixdof_rhs` then equals :func:`.plant.vehicle_rhs`.
    """
    q, L = p.q, p.L
    t = p.theta
    MA = np.diag([
        -(p.Xudot_nd * q * L),            # -X_udot [kg]
        -(p.Yvdot_nd * q * L),            # -Y_vdot [kg]
        -(vertical.Zwdot_nd * q * L),     # -Z_wdot [kg] (placeholder)
        -(vertical.Kpdot_nd * q * L ** 3),  # -K_pdot [kg m^2] (placeholder)
        -(vertical.Mqdot_nd * q * L ** 3),  # -M_qdot [kg m^2] (placeholder)
        -(p.Nrdot_nd * q * L ** 3),       # -N_rdot [kg m^2]
    ])
    DL = np.zeros((6, 6))
    DL[1, 1], DL[1, 5] = t[4], t[6]       # -Y_v [kg/s], -Y_r [kg m/s]
    DL[5, 1], DL[5, 5] = t[7], t[5]       # -N_v [kg m/s], -N_r [kg m^2/s]
    DL[2, 2] = -vertical.Zw_nd * q        # -Z_w [kg/s] (placeholder)
    DL[3, 3] = -vertical.Kp_nd * q * L ** 2  # -K_p [kg m^2/s] (placeholder)
    DL[4, 4] = -vertical.Mq_nd * q * L ** 2  # -M_q [kg m^2/s] (placeholder)
    DQ = np.zeros((6, 6))
    DQ[0, 0] = t[3]                       # -X_u|u| = Cd q [kg/m]
    return SixDOFParameters(
        m=p.m, Ix=vertical.Ix, Iy=vertical.Iy, Iz=p.Iz, M_A=MA, D_l=DL, D_q=DQ, W=p.W, B=p.W,
        name=f"{p.name}_6dof",
        source=f"sixdof_from_nps({p.name!r}): surge/sway/yaw from {p.source}; heave/roll/pitch placeholders",
    )

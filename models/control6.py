"""ASB (28)-(31) and DCAL (32)-(35) in six degrees of freedom, through a map T(eta).

Controlled coordinates. Each degree of freedom k = 0..5 is either *position controlled* (its
coordinate is eta_k = x, y, z, phi, theta, psi, whose rate is row k of J(eta) nu, eq. (59)) or
*velocity controlled* (its coordinate rate is nu_k itself). Stacking the rows gives

    rho = T(eta) nu,     T = [row k of J(eta) if position controlled, else e_k^T]

With every DOF position controlled T = J(eta) and the laws below are the paper's (28)-(35) as
printed; the planar case study (u, v velocity, psi position, level attitude) is T = I; the 6-DOF
mission controls u, v in velocity and z, phi, theta, psi in position (:data:`MISSION_COORDINATES`).

Errors at sample k, with desired values ``pos_d`` (position rows), ``rate_d`` (eta_d' for position
rows, nu_d for velocity rows) and ``acc_d`` (its derivative):

    e_p = eta - pos_d on position rows (angles wrapped to [-pi, pi)), 0 on velocity rows
    e_v = T(eta) nu - rate_d
    s   = e_v + Lambda e_p                                                     (28)

ASB (Slotine & Di Benedetto), eqs. (29)-(31):

    rho_r  = rate_d - Lambda e_p,          rho_r' = acc_d - Lambda e_v (velocity rows: acc_d)
    nu_r   = T^-1 rho_r,                   nu_r'  = T^-1 (rho_r' - T'(eta, nu) nu_r)
    tau    = Y(nu_r', nu_r, nu) theta^ + g(eta) - T^T K_D s                                   (30)
    theta^' = -Gamma Y^T T^-1 s                                                               (31)

DCAL (Sadegh & Horowitz), eqs. (32)-(35), regressor on desired states only: with eta_d (the
position-controlled components of eta replaced by pos_d), ``nu_d = T(eta_d)^-1 rate_d``,
``nu_d' = T(eta_d)^-1 (acc_d - T'(eta_d, nu_d) nu_d)``, ``Y_d = Y(nu_d', nu_d, nu_d)``:

    tau = Y_d theta^ + g(eta) - T(eta)^T (K_p e_p + K_d e_v + K_f |e_p|^2 s)                  (32)
    theta^' = -Gamma Y_d^T T(eta)^-1 s                                                         (35)

PD baseline (the PD law of the paper's Table 2 caption), the same s, g(eta) compensated, no model
feed-forward and no estimate (theta^ carried unchanged):

    tau = g(eta) - T(eta)^T K_D s

(the feed-forward is formed in body axes from the desired trajectory, the PD terms are
coordinate forces mapped by T(eta)^T; with T = J this is (32) up to the factor
J(eta)^T J(eta_d)^-T on the feed-forward, which is I on the desired trajectory). |e_p|^2 sums
metres^2 and rad^2 as the paper's |eta~|^2 does. g(eta) is known (not adapted), as the paper assumes.
Defaults K_p = Lambda K_D, K_d = K_D, K_f = 0, eqs. (33)-(35). sigma/e1 modifications and the
discretisation (tau_k held over [t_k, t_k+1), forward-Euler theta^) exactly as the 3-DOF
:mod:`.controllers`, whose conventions this module follows; with T = I and the embedding
:func:`.sixdof.sixdof_from_nps` it reduces to :func:`.controllers.controller_step` (tested to
rounding).

T'(eta, nu): rows of J1' = J1 S(omega) and of J2' = dJ2/dphi phi' + dJ2/dtheta theta' with
[phi', theta', psi'] = J2 omega. T(eta) is singular at theta = +-90 deg (and, with z position
controlled and u, v velocity controlled, at phi = +-90 deg): outside |theta| < THETA_LIMIT, or when
|det T| < DET_MIN, :class:`SingularTransformError` is raised -- never a NaN.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .controllers import ControlLaw, LawGains, check_law_gains, modification_gain, unknown_law
from .errors import ModelError, ParameterError, check_range
from .kinematics import J1, skew, wrap_angle
from .regressor6 import RegressorStructure, regressor6, regressor6_times, regressor6_transpose_times
from .sixdof import DOF_NAMES, STATE_UNITS, SixDOFParameters, restoring, restoring_floats

#: Pitch limit [rad] beyond which T(eta) with an Euler-angle row is refused (|theta| < 89 deg).
THETA_LIMIT = math.radians(89.0)
#: Smallest |det T(eta)| accepted.
DET_MIN = 1e-6

#: The 6-DOF mission: u, v velocity controlled; z, phi, theta, psi position controlled.
MISSION_COORDINATES = (False, False, True, True, True, True)
#: Every DOF position controlled: T = J(eta), the paper's general laws.
ALL_POSITIONS = (True,) * 6

#: Desired-input layout (18): pos_d (6), rate_d (6), acc_d (6), DOF order x/u, y/v, z/w, phi/p, theta/q, psi/r.
DESIRED6_NAMES = (tuple(f"pos_d{k}" for k in range(6)) + tuple(f"rate_d{k}" for k in range(6))
                  + tuple(f"acc_d{k}" for k in range(6)))
#: The same 18 values as FMU variables (guidance6's outputs, controller6's inputs) and their units.
DESIRED6_VARIABLES = tuple(f"{v}_{k}" for v in ("pos_d", "rate_d", "acc_d") for k in DOF_NAMES)
DESIRED6_UNITS = STATE_UNITS + ("m/s2", "m/s2", "m/s2", "rad/s2", "rad/s2", "rad/s2")   # pose, rate, acceleration


class SingularTransformError(ModelError, ValueError):
    """T(eta) is singular or too close to it (theta -> +-90 deg); names the angle and the limit."""


def _check_attitude(eta, position) -> None:
    if any(position[3:]) or any(position[:3]):
        th = float(eta[4])
        if not abs(math.cos(th)) >= math.cos(THETA_LIMIT):
            raise SingularTransformError(
                f"pitch theta = {math.degrees(th)!r} deg is outside the allowed range "
                f"(-{math.degrees(THETA_LIMIT):g}, {math.degrees(THETA_LIMIT):g}) deg: T(eta) with Euler-angle "
                "rows is singular at theta = +-90 deg")


def transform(eta, position=MISSION_COORDINATES) -> np.ndarray:
    """T(eta), shape (6, 6): row k = row k of J(eta) (position controlled) or e_k (velocity).

    eta : shape (6,) [m, rad];  position : 6 bools.  raises SingularTransformError (see module doc).
    """
    _check_attitude(eta, position)
    phi, th = float(eta[3]), float(eta[4])
    T = np.eye(6)
    if any(position[:3]):
        R = J1(eta[3:6])
        for k in range(3):
            if position[k]:
                T[k, :] = 0.0
                T[k, :3] = R[k]
    if any(position[3:]):
        cphi, sphi, cth, tth = math.cos(phi), math.sin(phi), math.cos(th), math.tan(th)
        J2 = ((1.0, sphi * tth, cphi * tth), (0.0, cphi, -sphi), (0.0, sphi / cth, cphi / cth))
        for k in range(3, 6):
            if position[k]:
                T[k, :] = 0.0
                T[k, 3:] = J2[k - 3]
    det = float(np.linalg.det(T))
    if not abs(det) >= DET_MIN:
        raise SingularTransformError(
            f"T(eta) is singular at phi = {math.degrees(phi)!r} deg, theta = {math.degrees(th)!r} deg "
            f"(|det T| = {abs(det)!r} < {DET_MIN!r}); allowed: |det T| >= {DET_MIN!r}")
    return T


def transform_dot(eta, nu, position=MISSION_COORDINATES) -> np.ndarray:
    """T'(eta, nu) = d T(eta(t)) / dt along eta' = J(eta) nu, shape (6, 6)."""
    _check_attitude(eta, position)
    Td = np.zeros((6, 6))
    w = np.asarray(nu, dtype=float)[3:]
    if any(position[:3]):
        R = J1(eta[3:6]) @ skew(w)           # J1' = J1 S(omega)
        for k in range(3):
            if position[k]:
                Td[k, :3] = R[k]
    if any(position[3:]):
        phi, th = float(eta[3]), float(eta[4])
        c, s, ct, t = math.cos(phi), math.sin(phi), math.cos(th), math.tan(th)
        p, q, r = (float(x) for x in w)
        phid = p + s * t * q + c * t * r
        thd = c * q - s * r
        sec2 = 1.0 / (ct * ct)
        dphi = ((0.0, c * t, -s * t), (0.0, -s, -c), (0.0, c / ct, -s / ct))
        dth = ((0.0, s * sec2, c * sec2), (0.0, 0.0, 0.0), (0.0, s * t / ct, c * t / ct))
        for k in range(3, 6):
            if position[k]:
                Td[k, 3:] = [dphi[k - 3][j] * phid + dth[k - 3][j] * thd for j in range(3)]
    return Td


@dataclass(frozen=True)
class Controller6Config(LawGains):
    """Gains and options of the 6-DOF ASB/DCAL laws. Diagonal matrices are given by their diagonals
    (a scalar broadcasts); defaults are the paper's tuning, written there for 6 DOF: Lambda = 0.1 I,
    K_D = 5000 I (units per row: N s/m for x/y/z or u/v/w rows, N m s for attitude rows), K_p = Lambda
    K_D, K_d = K_D, K_f = 0, Gamma = 100 I (SI units of theta; a scalar or one entry per parameter).
    ``position`` selects the controlled coordinates (module docstring); the other fields are those of
    :class:`~.controllers.LawGains`."""

    position: tuple = MISSION_COORDINATES

    def __post_init__(self):
        problems: list[str] = []
        a = check_law_gains(self, 6, problems)
        pos = tuple(self.position)
        if len(pos) != 6 or not all(isinstance(b, (bool, np.bool_)) for b in pos):
            problems.append(f"position = {self.position!r} must be 6 bools (True: position controlled)")
            pos = MISSION_COORDINATES
        object.__setattr__(self, "position", tuple(bool(b) for b in pos))
        gam = np.array(self.Gamma, dtype=float) if np.ndim(self.Gamma) else float(self.Gamma)
        for i, g in enumerate(np.atleast_1d(gam)):
            check_range(f"Gamma[{i}]", g, problems, lo=0.0)
        tbar = None if self.theta_bar is None else np.array(self.theta_bar, dtype=float)
        if tbar is not None and not np.all(np.isfinite(tbar)):
            problems.append(f"theta_bar = {self.theta_bar!r} is not finite (allowed: finite real numbers)")
        if problems:
            raise ParameterError(problems, "6-DOF controller configuration")
        # arrays given for Gamma / theta_bar are kept as tuples, so the configuration compares and hashes
        if np.ndim(self.Gamma):
            object.__setattr__(self, "Gamma", tuple(float(g) for g in np.ravel(self.Gamma)))
        if tbar is not None:
            object.__setattr__(self, "theta_bar", tuple(float(t) for t in np.ravel(tbar)))
        mask = np.array(self.position, dtype=float)
        object.__setattr__(self, "_arrays", dict(a, Lambda=a["Lambda"] * mask, K_p=a["K_p"] * mask,
                                                 Gamma=gam, theta_bar=tbar, mask=mask))

    # array(name): the validated gains, Lambda and K_p zero on velocity rows (the mask of ``position``)

    def gamma(self, n: int) -> np.ndarray:
        """Gamma as an (n,) array for a theta of n parameters; ParameterError on a length mismatch."""
        g = self._arrays["Gamma"]
        if np.ndim(g) == 0:
            return np.full(n, g)
        if g.shape != (n,):
            raise ParameterError(f"Gamma has shape {g.shape}, expected a scalar or ({n},) for this parameter set",
                                 "6-DOF controller configuration")
        return g


def tracking_errors6(desired, eta, nu, T, position) -> tuple[np.ndarray, np.ndarray]:
    """(e_p, e_v) at t_k, shapes (6,): e_p on position rows (angles wrapped), e_v = T nu - rate_d."""
    d = np.asarray(desired, dtype=float)
    e_p = np.zeros(6)
    for k in range(6):
        if position[k]:
            diff = float(eta[k]) - float(d[k])
            e_p[k] = wrap_angle(diff) if k >= 3 else diff
    return e_p, T @ np.asarray(nu, dtype=float) - d[6:12]


def desired_pose(desired, eta, position) -> np.ndarray:
    """eta_d: eta with its position-controlled components replaced by pos_d."""
    out = np.array(eta, dtype=float)
    for k in range(6):
        if position[k]:
            out[k] = float(desired[k])
    return out


def controller6_step_reference(theta_hat, desired, eta, nu, h: float, cfg: Controller6Config,
                               p: SixDOFParameters, structure: RegressorStructure):
    """One sample of the 6-DOF ASB, DCAL or PD law, the numpy formulation (matrices T, T', Y formed and
    multiplied as written); :func:`controller6_step` is the same law on Python floats.

    theta_hat : shape (structure.size,) -- theta^_k (state), order of ``structure``
    desired   : shape (18,) -- :data:`DESIRED6_NAMES` at t_k
    eta, nu   : shape (6,) each -- measured (or estimated) pose [m, rad] and velocity [m/s, rad/s]
    h         : sample period [s] (Euler update of theta^)
    p         : the parameter set whose g(eta) is compensated (known); structure: of theta
    returns   : (theta_hat_next, tau shape (6,) [N, N m], s shape (6,))
    raises    : SingularTransformError near theta = +-90 deg
    """
    theta_hat = np.asarray(theta_hat, dtype=float)
    d = np.asarray(desired, dtype=float)
    eta = np.asarray(eta, dtype=float)
    nu = np.asarray(nu, dtype=float)
    a = cfg._arrays
    pos = cfg.position
    T = transform(eta, pos)
    e_p, e_v = tracking_errors6(d, eta, nu, T, pos)
    lam = a["Lambda"]
    s = e_v + lam * e_p                                                 # (28)
    if cfg.law is ControlLaw.PD:                                        # PD baseline: g(eta) compensated, no model
        return np.array(theta_hat, dtype=float), restoring(eta, p) - T.T @ (a["K_D"] * s), s
    if cfg.law is ControlLaw.ASB:
        rho_r = d[6:12] - lam * e_p                                      # (29)
        rho_r_dot = d[12:18] - lam * e_v
        nu_r = np.linalg.solve(T, rho_r)
        nu_r_dot = np.linalg.solve(T, rho_r_dot - transform_dot(eta, nu, pos) @ nu_r)   # T' along eta' = J(eta) nu
        Y = regressor6(structure, nu_r_dot, nu_r, nu)
        tau = Y @ theta_hat + restoring(eta, p) - T.T @ (a["K_D"] * s)    # (30)
    elif cfg.law is ControlLaw.DCAL:
        eta_d = desired_pose(d, eta, pos)
        Td = transform(eta_d, pos)
        nu_d = np.linalg.solve(Td, d[6:12])
        nu_d_dot = np.linalg.solve(Td, d[12:18] - transform_dot(eta_d, nu_d, pos) @ nu_d)
        Y = regressor6(structure, nu_d_dot, nu_d, nu_d)                  # desired states only
        fb = a["K_p"] * e_p + a["K_d"] * e_v + a["K_f"] * float(e_p @ e_p) * s
        tau = Y @ theta_hat + restoring(eta, p) - T.T @ fb              # (32)
    else:
        raise unknown_law(cfg.law)
    if cfg.adaptive:
        rate = -(Y.T @ np.linalg.solve(T, s))                           # (31) / (35), before Gamma
        gain = modification_gain(cfg, s)
        if gain is not None:
            rate = rate - gain * (theta_hat - a["theta_bar"])
        theta_next = theta_hat + h * (cfg.gamma(theta_hat.shape[0]) * rate)
    else:
        theta_next = np.array(theta_hat, dtype=float)
    return theta_next, tau, s


def _float_gains(cfg: Controller6Config) -> tuple:
    """(Lambda, K_D, K_p, K_d, K_f) of ``cfg`` as tuples of Python floats (cached in the configuration)."""
    a = cfg._arrays
    g = a.get("floats")
    if g is None:
        g = a["floats"] = tuple(tuple(float(v) for v in a[n]) for n in ("Lambda", "K_D", "K_p", "K_d", "K_f"))
    return g


def _float_gamma(cfg: Controller6Config, n: int) -> tuple:
    key = ("gamma_floats", n)
    g = cfg._arrays.get(key)
    if g is None:
        g = cfg._arrays[key] = tuple(float(v) for v in cfg.gamma(n))
    return g


def _blocks(eta, position) -> tuple:
    """T(eta) (:func:`transform`) as its two 3x3 diagonal blocks (rows/columns 0-2 and 3-5; T has no
    other entries), tuples of row tuples of Python floats, and det T; SingularTransformError as transform."""
    _check_attitude(eta, position)
    phi, th, psi = eta[3], eta[4], eta[5]
    cphi, sphi = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(th), math.sin(th)
    e = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    A = e
    if position[0] or position[1] or position[2]:
        cpsi, spsi = math.cos(psi), math.sin(psi)
        R = ((cpsi * cth, -spsi * cphi + cpsi * sth * sphi, spsi * sphi + cpsi * cphi * sth),
             (spsi * cth, cpsi * cphi + sphi * sth * spsi, -cpsi * sphi + sth * spsi * cphi),
             (-sth, cth * sphi, cth * cphi))
        A = tuple(R[k] if position[k] else e[k] for k in range(3))
    B = e
    if position[3] or position[4] or position[5]:
        tth = math.tan(th)
        J2 = ((1.0, sphi * tth, cphi * tth), (0.0, cphi, -sphi), (0.0, sphi / cth, cphi / cth))
        B = tuple(J2[k] if position[k + 3] else e[k] for k in range(3))
    det = _det3(A) * _det3(B)
    if not abs(det) >= DET_MIN:
        raise SingularTransformError(
            f"T(eta) is singular at phi = {math.degrees(phi)!r} deg, theta = {math.degrees(th)!r} deg "
            f"(|det T| = {abs(det)!r} < {DET_MIN!r}); allowed: |det T| >= {DET_MIN!r}")
    return A, B, det


def _det3(A) -> float:
    (a, b, c), (d, e, f), (g, h, i) = A
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


def _inv3(A) -> tuple:
    """Inverse of a 3x3 block by its adjugate (blocks of T: well conditioned where T is accepted)."""
    (a, b, c), (d, e, f), (g, h, i) = A
    if A == ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)):
        return A
    k = 1.0 / _det3(A)
    return (((e * i - f * h) * k, (c * h - b * i) * k, (b * f - c * e) * k),
            ((f * g - d * i) * k, (a * i - c * g) * k, (c * d - a * f) * k),
            ((d * h - e * g) * k, (b * g - a * h) * k, (a * e - b * d) * k))


def _mul(A, B, x) -> list:
    """diag(A, B) x for 3x3 blocks A, B and a 6-sequence x."""
    x0, x1, x2, x3, x4, x5 = x
    return [A[0][0] * x0 + A[0][1] * x1 + A[0][2] * x2, A[1][0] * x0 + A[1][1] * x1 + A[1][2] * x2,
            A[2][0] * x0 + A[2][1] * x1 + A[2][2] * x2, B[0][0] * x3 + B[0][1] * x4 + B[0][2] * x5,
            B[1][0] * x3 + B[1][1] * x4 + B[1][2] * x5, B[2][0] * x3 + B[2][1] * x4 + B[2][2] * x5]


def _mul_t(A, B, x) -> list:
    """diag(A, B)^T x."""
    x0, x1, x2, x3, x4, x5 = x
    return [A[0][0] * x0 + A[1][0] * x1 + A[2][0] * x2, A[0][1] * x0 + A[1][1] * x1 + A[2][1] * x2,
            A[0][2] * x0 + A[1][2] * x1 + A[2][2] * x2, B[0][0] * x3 + B[1][0] * x4 + B[2][0] * x5,
            B[0][1] * x3 + B[1][1] * x4 + B[2][1] * x5, B[0][2] * x3 + B[1][2] * x4 + B[2][2] * x5]


def _dot_blocks(eta, nu, A, position) -> tuple:
    """T'(eta, nu) (:func:`transform_dot`) as two 3x3 blocks; A = the first block of T (rows of J1)."""
    z = (0.0, 0.0, 0.0)
    p, q, r = nu[3], nu[4], nu[5]
    Ad = (z, z, z)
    if position[0] or position[1] or position[2]:     # rows of J1' = J1 S(omega)
        Ad = tuple((A[k][1] * r - A[k][2] * q, A[k][2] * p - A[k][0] * r, A[k][0] * q - A[k][1] * p)
                   if position[k] else z for k in range(3))
    Bd = (z, z, z)
    if position[3] or position[4] or position[5]:
        phi, th = eta[3], eta[4]
        c, s, ct, t = math.cos(phi), math.sin(phi), math.cos(th), math.tan(th)
        phid = p + s * t * q + c * t * r
        thd = c * q - s * r
        sec2 = 1.0 / (ct * ct)
        rows = ((0.0, c * t * phid + s * sec2 * thd, -s * t * phid + c * sec2 * thd),
                (0.0, -s * phid, -c * phid),
                (0.0, c / ct * phid + s * t / ct * thd, -s / ct * phid + c * t / ct * thd))
        Bd = tuple(rows[k] if position[k + 3] else z for k in range(3))
    return Ad, Bd


def controller6_step(theta_hat, desired, eta, nu, h: float, cfg: Controller6Config, p: SixDOFParameters,
                     structure: RegressorStructure):
    """One sample of the 6-DOF ASB, DCAL or PD law (module docstring), on Python floats.

    theta_hat : shape (structure.size,) -- theta^_k (state), order of ``structure``
    desired   : shape (18,) -- :data:`DESIRED6_NAMES` at t_k
    eta, nu   : shape (6,) each -- measured (or estimated) pose [m, rad] and velocity [m/s, rad/s]
    h         : sample period [s] (Euler update of theta^)
    p         : the parameter set whose g(eta) is compensated (known); structure: of theta
    returns   : (theta_hat_next, tau shape (6,) [N, N m], s shape (6,)), new ndarrays
    raises    : SingularTransformError near theta = +-90 deg

    The same law as :func:`controller6_step_reference` (equal to ~1e-14 relative, tested), computed
    with the block structure of T = diag(T_1, T_2) (3x3 blocks, inverted by their adjugates) and the
    regressor products of :func:`.regressor6.regressor6_times` instead of forming the 6 x n matrix Y.
    """
    th = np.asarray(theta_hat, dtype=float).tolist()
    d = np.asarray(desired, dtype=float).tolist()
    e = np.asarray(eta, dtype=float).tolist()
    n = np.asarray(nu, dtype=float).tolist()
    lam, K_D, K_p, K_d, K_f = _float_gains(cfg)
    pos = cfg.position
    A, B, _ = _blocks(e, pos)
    Ai, Bi = _inv3(A), _inv3(B)
    two_pi = 2.0 * math.pi
    e_p = [0.0] * 6
    for k in range(6):
        if pos[k]:
            diff = e[k] - d[k]
            e_p[k] = (diff + math.pi) % two_pi - math.pi if k >= 3 else diff
    Tn = _mul(A, B, n)
    e_v = [Tn[k] - d[6 + k] for k in range(6)]
    s = [e_v[k] + lam[k] * e_p[k] for k in range(6)]                         # (28)
    g = restoring_floats(e[3], e[4], p.restoring_coefficients)
    if cfg.law is ControlLaw.PD:                                  # PD baseline: g(eta) compensated, no model
        tfb = _mul_t(A, B, [K_D[k] * s[k] for k in range(6)])
        return np.array(th), np.array([g[k] - tfb[k] for k in range(6)]), np.array(s)
    if cfg.law is ControlLaw.ASB:
        rho_r = [d[6 + k] - lam[k] * e_p[k] for k in range(6)]                  # (29)
        nu_r = _mul(Ai, Bi, rho_r)
        Ad, Bd = _dot_blocks(e, n, A, pos)
        tdn = _mul(Ad, Bd, nu_r)
        nu_r_dot = _mul(Ai, Bi, [d[12 + k] - lam[k] * e_v[k] - tdn[k] for k in range(6)])
        args = (nu_r_dot, nu_r, n)
        fb = [K_D[k] * s[k] for k in range(6)]
    elif cfg.law is ControlLaw.DCAL:
        eta_d = [d[k] if pos[k] else e[k] for k in range(6)]
        Ad_, Bd_, _ = _blocks(eta_d, pos)
        Adi, Bdi = _inv3(Ad_), _inv3(Bd_)
        nu_d = _mul(Adi, Bdi, d[6:12])
        Ad, Bd = _dot_blocks(eta_d, nu_d, Ad_, pos)
        tdn = _mul(Ad, Bd, nu_d)
        nu_d_dot = _mul(Adi, Bdi, [d[12 + k] - tdn[k] for k in range(6)])
        args = (nu_d_dot, nu_d, nu_d)                                            # desired states only
        ep2 = sum(x * x for x in e_p)
        fb = [K_p[k] * e_p[k] + K_d[k] * e_v[k] + K_f[k] * ep2 * s[k] for k in range(6)]
    else:
        raise unknown_law(cfg.law)
    y = regressor6_times(structure, th, *args)
    tfb = _mul_t(A, B, fb)
    tau = [y[k] + g[k] - tfb[k] for k in range(6)]                               # (30) / (32)
    if cfg.adaptive:
        z = _mul(Ai, Bi, s)
        yz = regressor6_transpose_times(structure, z, *args)                    # (31) / (35), before Gamma
        rate = [-v for v in yz]
        gain = modification_gain(cfg, s)
        if gain is not None:
            tb = cfg._arrays["theta_bar"].tolist()
            rate = [rate[k] - gain * (th[k] - tb[k]) for k in range(len(th))]
        gam = _float_gamma(cfg, len(th))
        theta_next = np.array([th[k] + h * (gam[k] * rate[k]) for k in range(len(th))])
    else:
        theta_next = np.array(th)
    return theta_next, np.array(tau), np.array(s)


def config_from_3dof(cfg3, structure: RegressorStructure, **vertical) -> Controller6Config:
    """The 6-DOF configuration that runs a 3-DOF :class:`.controllers.ControllerConfig` in the plane:
    surge/sway/yaw gains taken over (yaw -> DOF 5), heave/roll/pitch gains the paper's defaults
    (or ``vertical`` = dict(Lambda=(z, phi, theta), K_D=(...))), Gamma mapped onto the planar entries
    of ``structure`` (:func:`.regressor6.planar_theta_indices`), 100 elsewhere."""
    from .regressor6 import planar_theta_indices

    def six(name, default):
        v3 = cfg3.array(name)
        vert = vertical.get(name, (default,) * 3)
        return (float(v3[0]), float(v3[1]), float(vert[0]), float(vert[1]), float(vert[2]), float(v3[2]))

    gam = np.full(structure.size, 100.0)
    gam[list(planar_theta_indices(structure))] = cfg3.array("Gamma")
    tbar = cfg3.array("theta_bar")
    if tbar is not None:
        raise ParameterError("config_from_3dof: give theta_bar for the 6-DOF set, not the 3-DOF one",
                             "6-DOF controller configuration")
    lam, kdb = six("Lambda", 0.1), six("K_D", 5000.0)
    if "K_p" not in vertical:   # heave/roll/pitch K_p = Lambda K_D (33) of their own gains
        vertical = dict(vertical, K_p=tuple(lam[k] * kdb[k] for k in (2, 3, 4)))
    if "K_d" not in vertical:
        vertical = dict(vertical, K_d=kdb[2:5])
    return Controller6Config(law=cfg3.law, adaptive=cfg3.adaptive, position=MISSION_COORDINATES, Lambda=lam,
                             K_D=kdb, K_p=six("K_p", 0.0), K_d=six("K_d", 0.0), K_f=six("K_f", 0.0), Gamma=gam,
                             modification=cfg3.modification, mod_gain=cfg3.mod_gain)

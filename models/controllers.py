"""Adaptive controllers of section 4: ASB (Slotine & Di Benedetto) and DCAL (Sadegh & Horowitz), 3 DOF.

Horizontal-plane case study of section 4.3: surge and sway are velocity controlled, yaw is
position (heading) controlled, and J(eta) = I (the paper, after (49)). Errors at sample k:

    u~ = u - u_d,  v~ = v - v_d,  r~ = r - r_d,  psi~ = wrap(psi - psi_d)
    s = [u~, v~, r~ + lambda psi~]                                                   (44)

ASB, eqs. (30)-(31), (45), (46), (48) -- docs/paper-notes.md "Eq. (45)", "Eq. (48)": the first entries of v_r' are u_d', v_d':

    v_r  = [u_d, v_d, r_d - lambda psi~],   v_r' = [u_d', v_d', r_d' - lambda r~]
    tau  = Y(v_r', v_r, nu) theta^ - K_D s                                             (46)
    theta^' = -Gamma Y(v_r', v_r, nu)^T s                                              (48, an update *rate*)

DCAL, eqs. (47), (49) and the general form of section 4.2 -- docs/paper-notes.md "Eqs. (47)-(49)": the regressor sees
desired states only, Y_d = Y(v_d', v_d, v_d):

    e_p = [0, 0, psi~] (position errors of the position-controlled DOF),  e_v = [u~, v~, r~]
    tau = Y_d theta^ - (K_p e_p + K_d e_v + K_f |e_p|^2 s)
    theta^' = -Gamma Y_d^T s                                                           (49)

With K_p = Lambda K_D, K_d = K_D, K_f = 0 (eqs. (33)-(35)) this is tau = Y_d theta^ - K_D s, eq. (47).

PD baseline (the PD law named in the caption of the paper's Table 2): the same s and K_D, no model
feedforward,

    tau = -K_D s = -(K_D [u~, v~, r~] + K_D Lambda [0, 0, psi~])

i.e. a P law on the velocity errors and a PD law on heading. It has no parameter estimate: theta^ is
carried unchanged (``adaptive`` and ``Gamma`` do not act), so all laws share one state layout.

Robustness modifications (Narendra & Annaswamy 1987), added to the update rate:
sigma: -Gamma sigma (theta^ - theta_bar);  e1: -Gamma nu_e1 |s| (theta^ - theta_bar), with theta_bar the
prior estimate (leakage towards zero would bias entries of size 1e1..1e4). ``controller_step`` requires
theta_bar when a modification is active; the mission loop and the controller FMU default it to theta^(0).

Discretisation (digital controller at the sample rate): at t_k the controller samples the desired
and measured states, outputs tau_k computed with theta^_k, holds it over [t_k, t_k+1) (ZOH), and
advances the estimate by forward Euler, theta^_{k+1} = theta^_k + h theta^'(t_k) -- the form a 2 Hz
embedded implementation of (48)/(49) takes. tau_k therefore has direct feedthrough from the inputs
at t_k; the estimate does not.

State: the controller state is theta^ itself, a flat ndarray shape (8,), order of
:data:`.params.THETA_NAMES`.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

from .errors import ParameterError, check_range, parse_enum
from .kinematics import wrap_angle
from .regressor import regressor

#: Inputs sampled from guidance at t_k.
DESIRED_NAMES = ("psi_d", "r_d", "rdot_d", "u_d", "udot_d", "v_d", "vdot_d")
#: Measured (or estimated) states sampled at t_k.
MEASURED_NAMES = ("psi", "u", "v", "r")
#: Controller state layout.
STATE_NAMES = tuple(f"theta_hat{i}" for i in range(1, 9))


class ControlLaw(enum.Enum):
    ASB = "asb"    # Slotine & Di Benedetto (1990), eqs. (46), (48)
    DCAL = "dcal"  # Sadegh & Horowitz (1990), eqs. (47), (49)
    PD = "pd"      # baseline tau = -K_D s, no model feedforward, no adaptation

    @property
    def has_estimate(self) -> bool:
        """True for the laws that use (and may adapt) theta^."""
        return self is not ControlLaw.PD

    @classmethod
    def parse(cls, value) -> "ControlLaw":
        return parse_enum(cls, value, "law")


class Modification(enum.Enum):
    NONE = "none"
    SIGMA = "sigma"  # sigma-modification
    E1 = "e1"        # e1-modification

    @classmethod
    def parse(cls, value) -> "Modification":
        return parse_enum(cls, value, "modification")


#: Integer codes (index) of the laws and modifications: the controller FMU's ``law`` and ``modification``.
LAW_CODES = (ControlLaw.ASB, ControlLaw.DCAL, ControlLaw.PD)
MODIFICATION_CODES = (Modification.NONE, Modification.SIGMA, Modification.E1)


def law_of_code(code) -> ControlLaw:
    """The law of an integer code (the controller FMUs' ``law``: the index in :data:`LAW_CODES`);
    :class:`ParameterError` naming the code and the allowed ones otherwise."""
    return _of_code(LAW_CODES, code, "law")


def modification_of_code(code) -> Modification:
    """The modification of an integer code (the controller FMUs' ``modification``: the index in
    :data:`MODIFICATION_CODES`); :class:`ParameterError` naming the code and the allowed ones otherwise."""
    return _of_code(MODIFICATION_CODES, code, "modification")


def _of_code(codes, code, name):
    if isinstance(code, (int, np.integer)) and not isinstance(code, (bool, np.bool_)) and 0 <= code < len(codes):
        return codes[int(code)]
    raise ParameterError(f"{name} = {code!r} is not one of {[f'{i} ({m.value})' for i, m in enumerate(codes)]}")


def unknown_law(law) -> ParameterError:
    """The error of a law a step function has no branch for (raised, never run as another law)."""
    return ParameterError(f"law = {law!r} has no control law (known: {[m.value for m in ControlLaw]})", "controller")


def diagonal(name, value, n, problems, *, lo=None, lo_open=False):
    """Broadcast a scalar or length-n sequence to a read-only float array, checking each entry; a problem
    is appended to ``problems`` (and zeros returned) for a wrong shape."""
    arr = np.array(np.broadcast_to(np.asarray(value, dtype=float), (n,)) if np.ndim(value) == 0
                   else np.asarray(value, dtype=float), dtype=float)
    if arr.shape != (n,):
        problems.append(f"{name} has shape {arr.shape}, expected a scalar or ({n},)")
        return np.zeros(n)
    for i, x in enumerate(arr):
        check_range(f"{name}[{i}]", x, problems, lo=lo, lo_open=lo_open)
    arr.setflags(write=False)
    return arr


def check_law_gains(cfg, n: int, problems: list[str]) -> dict:
    """The checks both controller configurations (3 and 6 DOF) share, on an ``n``-DOF configuration ``cfg``:
    ``law`` and ``modification`` parsed (set on the frozen ``cfg``), ``adaptive`` a bool, ``mod_gain`` >= 0
    and the diagonals Lambda, K_D > 0, K_p >= 0 (default Lambda K_D, (33)), K_d > 0 (default K_D, (34)),
    K_f >= 0. Every problem is appended to ``problems``; returns the diagonals by name."""
    for name, cls in (("law", ControlLaw), ("modification", Modification)):
        try:
            object.__setattr__(cfg, name, cls.parse(getattr(cfg, name)))
        except ParameterError as exc:
            problems.extend(exc.problems)
    if not isinstance(cfg.adaptive, (bool, np.bool_)):
        problems.append(f"adaptive = {cfg.adaptive!r} must be a bool")
    lam = diagonal("Lambda", cfg.Lambda, n, problems, lo=0.0, lo_open=True)
    kd_big = diagonal("K_D", cfg.K_D, n, problems, lo=0.0, lo_open=True)
    # K_p, K_d default to (33)-(34); only user-given values are checked (derived ones inherit K_D's checks)
    kp = lam * kd_big if cfg.K_p is None else diagonal("K_p", cfg.K_p, n, problems, lo=0.0)
    kd = kd_big if cfg.K_d is None else diagonal("K_d", cfg.K_d, n, problems, lo=0.0, lo_open=True)
    kf = diagonal("K_f", cfg.K_f, n, problems, lo=0.0)
    check_range("mod_gain", cfg.mod_gain, problems, lo=0.0)
    return dict(Lambda=lam, K_D=kd_big, K_p=kp, K_d=kd, K_f=kf)


def modification_gain(cfg, s) -> float | None:
    """The gain of the robust modification's pull ``-gain (theta^ - theta_bar)`` added to the update law
    (48)/(49) (3 DOF) or (31)/(35) (6 DOF) before Gamma: ``mod_gain`` (sigma-modification) or
    ``mod_gain |s|`` (e1-modification); None when no modification acts (none, or ``mod_gain`` = 0).
    ``s`` is the ndarray (|s|^2 = s @ s) or the list of floats (|s|^2 summed in order) of the caller's step.
    Raises :class:`ParameterError` when a modification acts without ``theta_bar``."""
    if cfg.modification is Modification.NONE or not cfg.mod_gain > 0.0:
        return None
    if cfg.array("theta_bar") is None:
        raise ParameterError("theta_bar must be given when a modification is active", "controller")
    if cfg.modification is Modification.SIGMA:
        return cfg.mod_gain
    if cfg.modification is Modification.E1:
        return cfg.mod_gain * math.sqrt(float(s @ s) if isinstance(s, np.ndarray) else sum(x * x for x in s))
    raise ParameterError(f"modification = {cfg.modification!r} has no update (known: "
                         f"{[m.value for m in Modification]})", "controller")


@dataclass(frozen=True)
class LawGains:
    """The fields both controller configurations (3 DOF :class:`ControllerConfig`, 6 DOF
    ``control6.Controller6Config``) share, with the paper's tuning (32)-(35) as defaults; each
    subclass checks them (:func:`check_law_gains`) and keeps the validated arrays for :meth:`array`."""

    law: ControlLaw = ControlLaw.ASB
    adaptive: bool = True
    Lambda: object = 0.1      # [1/s]
    K_D: object = 5000.0      # ASB K_d; DCAL defaults K_p = Lambda K_D, K_d = K_D
    K_p: object = None        # DCAL general form of section 4.2 (None -> the paper's (33))
    K_d: object = None        # (None -> (34))
    K_f: object = 0.0         # (35)
    Gamma: object = 100.0     # adaptation gains, SI units of theta
    modification: Modification = Modification.NONE
    mod_gain: float = 0.0
    theta_bar: object = None  # the modification's prior estimate
    _arrays: dict = field(init=False, repr=False, compare=False)

    def array(self, name: str) -> np.ndarray:
        """The validated gain ``name`` as a read-only ndarray (diagonals by their diagonal)."""
        return self._arrays[name]


@dataclass(frozen=True)
class ControllerConfig(LawGains):
    """Gains and options of the ASB/DCAL/PD controllers (fields: :class:`LawGains`). Matrices are diagonal;
    give their diagonals (a scalar broadcasts). Defaults are the paper's tuning (32)-(35), Gamma = 100 I.
    The PD law uses Lambda and K_D only.

    Lambda  : (3,) [1/s]  -- only the yaw entry (lambda) acts, surge/sway are velocity controlled
    K_D     : (3,) [N s/m, N s/m, N m s]  ASB K_d; DCAL defaults K_p = Lambda K_D, K_d = K_D
    K_p, K_d, K_f : (3,) DCAL general form of section 4.2 (None -> the paper's (33)-(35))
    Gamma   : (8,) adaptation gains, SI units of theta
    theta_bar : (8,) the modification's prior (None: no modification may act)
    """

    def __post_init__(self):
        problems: list[str] = []
        a = check_law_gains(self, 3, problems)
        gam = diagonal("Gamma", self.Gamma, 8, problems, lo=0.0)
        tbar = None if self.theta_bar is None else diagonal("theta_bar", self.theta_bar, 8, problems)
        if problems:
            raise ParameterError(problems, "controller configuration")
        object.__setattr__(self, "_arrays", dict(a, Gamma=gam, theta_bar=tbar))


def initial_state(theta0) -> np.ndarray:
    """Controller state at t = 0: theta^(0), shape (8,). Checks finiteness."""
    problems: list[str] = []
    arr = diagonal("theta0", theta0, 8, problems)
    if problems:
        raise ParameterError(problems, "controller initial state")
    return np.array(arr)


def tracking_errors(desired, measured):
    """(u~, v~, r~, psi~) at t_k; psi~ is the smallest signed angle psi - psi_d (rad)."""
    psi_d, r_d, _, u_d, _, v_d, _ = desired
    psi, u, v, r = measured
    return (float(u) - u_d, float(v) - v_d, float(r) - r_d, wrap_angle(float(psi) - psi_d))


def controller_step(theta_hat, desired, measured, h: float, cfg: ControllerConfig):
    """One sample of the ASB, DCAL or PD law.

    theta_hat : shape (8,) -- estimate theta^_k (state)
    desired   : sequence of 7 -- DESIRED_NAMES at t_k (rad, rad/s, rad/s^2, m/s, m/s^2, m/s, m/s^2)
    measured  : sequence of 4 -- MEASURED_NAMES at t_k (rad, m/s, m/s, rad/s), measured or estimated
    h         : sample period (s) for the Euler update of theta^
    returns   : (theta_hat_next shape (8,), tau shape (3,) [N, N, N m], s shape (3,))
    """
    psi_d, r_d, rdot_d, u_d, udot_d, v_d, vdot_d = (float(x) for x in desired)
    u_e, v_e, r_e, psi_e = tracking_errors(desired, measured)
    a = cfg._arrays
    lam = a["Lambda"][2]
    s = np.array([u_e, v_e, r_e + lam * psi_e])                       # (44)
    if cfg.law is ControlLaw.ASB:
        nu = (float(measured[1]), float(measured[2]), float(measured[3]))
        vr = (u_d, v_d, r_d - lam * psi_e)                            # (30), (45)
        vr_dot = (udot_d, vdot_d, rdot_d - lam * r_e)                 # (31), (45) corrected (docs/paper-notes.md)
        Y = regressor(vr_dot, vr, nu)
        tau = Y @ theta_hat - a["K_D"] * s                            # (46)
    elif cfg.law is ControlLaw.PD:
        return np.array(theta_hat, dtype=float), -(a["K_D"] * s), s    # PD baseline: no feedforward, no estimate
    elif cfg.law is ControlLaw.DCAL:
        vd = (u_d, v_d, r_d)
        Y = regressor((udot_d, vdot_d, rdot_d), vd, vd)               # Y(v_d', v_d, v_d) (docs/paper-notes.md)
        e_p = np.array([0.0, 0.0, psi_e])
        e_v = np.array([u_e, v_e, r_e])
        tau = Y @ theta_hat - (a["K_p"] * e_p + a["K_d"] * e_v + a["K_f"] * (psi_e * psi_e) * s)
    else:
        raise unknown_law(cfg.law)
    if cfg.adaptive:
        rate = -(Y.T @ s)                                            # (48) / (49), before Gamma
        gain = modification_gain(cfg, s)
        if gain is not None:
            rate = rate - gain * (theta_hat - a["theta_bar"])
        theta_next = theta_hat + h * (a["Gamma"] * rate)
    else:
        theta_next = np.array(theta_hat, dtype=float)
    return theta_next, tau, s

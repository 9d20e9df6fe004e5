"""Linear-velocity observers of section 3: eqs. (5)-(26), sampled at the sensor rate.

Three discrete-time blocks, all 3-D (the horizontal-plane case is ``w = z = phi = theta = p = q = 0``):

* :func:`observer_step` -- the nonlinear observer (10)-(11) with the gains (20),
  ``K1 = J1(q)^T K10``, ``K2 = K20``; state layout :data:`OBSERVER_STATE_NAMES`.
* :func:`acc_observer_step` -- the same observer when ``a`` is not measured: the acceleration is
  estimated by the filter (25); state layout :data:`ACC_OBSERVER_STATE_NAMES`.
* :func:`kalman_step` (= :func:`kalman_update` then :func:`kalman_predict`) -- the Kalman-filter
  version (12)-(17) of the same structure, as a sampled (continuous-discrete) Kalman filter;
  state layout :data:`KALMAN_STATE_NAMES`.

Helpers: :func:`acceleration_correction` (9), :func:`acceleration_correction_hat` (26) and
:func:`error_matrix` / :func:`lyapunov_v` for the error dynamics (21)-(24).

Symbols (eq. (3)): ``v = [u, v, w]`` body linear velocity (m/s), ``x = [x, y, z]`` earth (NED)
position (m), ``omega = [p, q, r]`` body angular rate (rad/s), ``q = [phi, theta, psi]`` Euler
angles (rad), ``a`` accelerometer output (m/s^2, body), eq. (5), ``a_c`` correction (9), and
``u = a - a_c = v' + omega x v`` the input of (12)-(14).

How ``a_hat`` of (25) enters (10)
---------------------------------
The filter state ``a_hat`` is an *earth-frame* estimate of the kinematic acceleration
``x'' = J1(q) (a - a_c)`` (m/s^2, NED axes). It replaces ``a - a_c`` in (10) after rotation into
the body::

    v_hat' = -S(omega) v_hat + J1(q)^T a_hat + J1(q)^T K10 x~           (10) with (20), a - a_c -> J1^T a_hat
    x_hat' = J1(q) v_hat + K20 x~                                        (11)
    a_hat' = -(1/T) a_hat + K0 x~,   K0 = K00 / T                        (25)

Earth axes are chosen because (25) drives ``a_hat`` with the earth-frame ``x~`` through a plain
matrix ``K0`` (no ``J1``); in these axes the error dynamics of ``[x~', x~, a~]`` are linear,
time-invariant and independent of attitude, like (21), with characteristic polynomial (per axis,
scalar gains) ``(s + 1/T)(s^2 + K20 s + K10) + K00/T``. The filter leaks (``-a_hat/T``): for a
truth whose earth acceleration decays as ``exp(-t/T)`` the error converges to zero, but for a
*constant* earth acceleration ``alpha`` it converges to the bias ``x~ = (K10 + K00)^-1 alpha``,
``v~_earth = K20 (K10 + K00)^-1 alpha`` (independent of T). :class:`ObserverGains` rejects
``T, K00`` for which this third-order error system is unstable (Routh, scalar case:
``K00 < K20 (K10 T + K20 + 1/T)``).

Discretisation (why and how)
----------------------------
The sensors deliver samples every h (2 Hz in the paper) and hold them. Over each interval
``[t_k, t_k + h]`` the observers take ``x_m``, ``omega``, ``a``, ``a_c`` sampled at ``t_k`` as
constant (zero-order hold), and the observer ODEs are then solved **exactly** (matrix exponentials,
:func:`scipy.linalg.expm`), so the discrete observer is stable for any admissible gains and any h
(forward Euler would be unstable for ``K20 h`` near 2, and inaccurate long before).

Attitude inside the interval (nonlinear observers). The attitude is *not* frozen at ``q_k``: it is
propagated with the held body rate, ``J1(q(t)) = J1(q_k) expm(S(omega_k) (t - t_k))``. This keeps
identity (18) ``J1' = J1 S(omega)`` true inside the interval, which is exactly what turns (10)-(11)
into (19)-(21); with a frozen ``q_k`` and ``omega != 0`` the discrete error dynamics would pick up a
spurious ``-S(J1 omega) x~'`` term. In earth axes, ``z_hat = J1(q) v_hat``, the observer (10)-(11)
is then the LTI system ::

    z_hat' = J1(q(t)) u_k + K10 (x_m,k - x_hat),   x_hat' = z_hat + K20 (x_m,k - x_hat)

whose only time dependence is the held body-frame input rotating with the vehicle,
``J1(q(t)) u_k = expm(S(omega_e) (t - t_k)) J1(q_k) u_k`` with ``omega_e = J1(q_k) omega_k``; one
9x9 exponential gives the exact response (cached: identical inputs give bit-identical results, and
``omega_e = 0`` uses a precomputed matrix). The returned ``v_hat`` is expressed in the body axes
propagated to ``t_k + h``; the next step rotates it with the *measured* ``q_{k+1}`` (if the
attitude samples are consistent with the held rates the earth-frame estimate is continuous).

Kalman filter. The prediction holds ``A(t)`` of (12) at ``A_k = [[-S(omega_k), 0], [J1(q_k), 0]]``
as the brief specifies and uses its exact ZOH discretisation ``Phi = expm(A_k h)``,
``Gamma = int_0^h expm(A_k s) ds B``, ``Q_d`` by Van Loan's method; the update is the standard
discrete update with the sampled position (Joseph form). Its in-interval attitude is therefore
frozen, unlike the nonlinear observers': by the end of a step the two differ by a rotation of
``|omega| h`` (0.0075 rad at r = 0.015 rad/s, h = 0.5 s); for ``omega = 0`` they are identical.

Consequences of the hold, exactly: for a stationary truth (or any truth whose position is
constant over each interval) the sampled position error equals the exact solution of (21) at
``t_k``. For a moving truth, the error is (21) driven by the hold error
``delta(t) = x(t) - x_m,k``: ``x~'' + K20 x~' + K10 x~ = K10 delta + K20 delta'`` (``delta'``
contains the jumps at the samples). Its effect on a constant-velocity truth is a position lag of
about ``v h / 2`` and a velocity bias of order ``K10 h^2 |v|`` (tests compute both exactly). The part
of the error that comes from the initial estimate obeys (21) exactly whatever the measurements
(superposition), and is independent of heading.

Timing (all three blocks)
-------------------------
``step(state_k, <measurements sampled at t_k>, h)`` returns the state at ``t_k + h``. The state
passed in -- the result of the previous call, built from the samples up to ``t_{k-1}`` held over
``[t_{k-1}, t_k]`` -- is the estimate the controller uses at ``t_k``: the estimate at ``t_k`` does
**not** use ``y_k`` (a one-sample predictor; no direct feedthrough, so no algebraic loop in a
co-simulation: an FMU outputs the state after ``doStep(t_{k-1}, h)`` at ``t_k``). For the Kalman
filter :func:`kalman_update` alone gives the filtered estimate at ``t_k`` that does use ``y_k``.

State vectors are flat float arrays; the Kalman covariance is stored as the 21 entries of the
upper triangle of the symmetric 6x6 P, row by row (:data:`KALMAN_STATE_NAMES`); the full matrix is
rebuilt symmetric by :func:`kalman_covariance`. Step functions return new arrays and never mutate
their arguments.
"""
from __future__ import annotations

import enum
import functools
import math
from dataclasses import dataclass, field
from operator import mul as _mul

import numpy as np

from . import floatmath
from .errors import ParameterError
from .kinematics import J1, skew
from .sensors import G_DEFAULT, gravity_g1


_scipy_expm = None


def load_expm():
    """:func:`scipy.linalg.expm`, imported on first use: importing scipy.linalg takes ~0.2-0.3 s, which a
    process that never needs it should not pay. Only the per-step discretisations need it (the Kalman
    filter's, and the 3-D forcing when its closed form does not apply); the constant matrices are
    :func:`.floatmath.expm`'s. An :class:`ObserverSetup` whose steps may need it loads it when it is made
    (initialisation), so no step waits for the import (:meth:`ObserverSetup.needs_scipy`)."""
    global _scipy_expm
    if _scipy_expm is None:
        from scipy.linalg import expm as scipy_expm

        _scipy_expm = scipy_expm
    return _scipy_expm


def expm(a: np.ndarray) -> np.ndarray:
    """:func:`scipy.linalg.expm` (:func:`load_expm`)."""
    return (_scipy_expm or load_expm())(a)

# --------------------------------------------------------------------------------------------
# Layouts
# --------------------------------------------------------------------------------------------

#: Nonlinear observer (10)-(11): [v_hat (body, m/s), x_hat (earth NED, m)].
OBSERVER_STATE_NAMES = ("u_hat", "v_hat", "w_hat", "x_hat", "y_hat", "z_hat")
OBSERVER_STATE_UNITS = ("m/s", "m/s", "m/s", "m", "m", "m")

#: Observer with the acceleration filter (25): + a_hat (earth NED axes, m/s^2).
ACC_OBSERVER_STATE_NAMES = OBSERVER_STATE_NAMES + ("ax_hat_earth", "ay_hat_earth", "az_hat_earth")
ACC_OBSERVER_STATE_UNITS = OBSERVER_STATE_UNITS + ("m/s2", "m/s2", "m/s2")

_TRIU = np.triu_indices(6)
#: Kalman filter: [v_hat, x_hat, P upper triangle row by row: P11, P12, ..., P16, P22, ..., P66].
KALMAN_STATE_NAMES = OBSERVER_STATE_NAMES + tuple(f"P{i + 1}{j + 1}" for i, j in zip(*_TRIU))
KALMAN_STATE_UNITS = OBSERVER_STATE_UNITS + tuple(
    "(m/s)2" if (i < 3 and j < 3) else ("m2" if (i >= 3 and j >= 3) else "m2/s") for i, j in zip(*_TRIU))


_I3 = np.eye(3)
_Z3 = np.zeros((3, 3))


# --------------------------------------------------------------------------------------------
# Acceleration correction, eqs. (6), (9), (26)
# --------------------------------------------------------------------------------------------


_F64 = np.dtype(np.float64)


def _vec3(name: str, value) -> np.ndarray:
    if type(value) is np.ndarray and value.dtype == _F64 and value.shape == (3,):
        return value   # already what the conversion below would return (a view, never mutated)
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (3,):
        raise ValueError(f"{name} has shape {np.shape(value)}, expected (3,)")
    return arr


def _floats3(name: str, value) -> tuple[float, float, float]:
    """Three Python floats of a 3-vector, checked as :func:`_vec3` checks it."""
    if type(value) is tuple and len(value) == 3:
        try:
            return float(value[0]), float(value[1]), float(value[2])
        except (TypeError, ValueError):
            pass   # _vec3 gives the error
    v = _vec3(name, value)
    return float(v[0]), float(v[1]), float(v[2])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for 3-vectors (np.cross is ~10x slower for one pair)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def acceleration_correction(q, omega, omega_dot=(0.0, 0.0, 0.0), r_a=(0.0, 0.0, 0.0),
                            g: float = G_DEFAULT) -> np.ndarray:
    """Acceleration correction a_c, eq. (9): ``omega' x r_a + omega x (omega x r_a) + g1(q)``.

    q : shape (3,) -- [phi, theta, psi] (rad);  omega, omega_dot : shape (3,) (rad/s, rad/s^2)
    r_a : shape (3,) -- accelerometer location (m, body), eq. (4);  g : m/s^2
    returns : ndarray shape (3,) (m/s^2, body). ``a - a_c = v' + omega x v`` by (5), (7).
    g1(q) = [g s(theta), -g c(theta) s(phi), -g c(theta) c(phi)], eq. (6) (level: [0, 0, -g]).
    """
    # on Python floats: the same IEEE operations in the same order as the 3-vector expression
    # cross(omega_dot, r_a) + cross(omega, cross(omega, r_a)) + g1(q), without numpy's per-element cost
    w0, w1, w2 = _floats3("omega", omega)
    r0, r1, r2 = _floats3("r_a", r_a)
    d0, d1, d2 = _floats3("omega_dot", omega_dot)
    q0, q1, _ = _floats3("q", q)
    c0, c1, c2 = w1 * r2 - w2 * r1, w2 * r0 - w0 * r2, w0 * r1 - w1 * r0          # omega x r_a
    sphi, cphi, sth, cth = math.sin(q0), math.cos(q0), math.sin(q1), math.cos(q1)
    return np.array([(d1 * r2 - d2 * r1) + (w1 * c2 - w2 * c1) + g * sth,
                     (d2 * r0 - d0 * r2) + (w2 * c0 - w0 * c2) + -g * cth * sphi,
                     (d0 * r1 - d1 * r0) + (w0 * c1 - w1 * c0) + -g * cth * cphi])


def acceleration_correction_hat(q, omega_hat, r_a=(0.0, 0.0, 0.0), g: float = G_DEFAULT) -> np.ndarray:
    """Approximate correction (26) for slowly varying attitude (omega' ~ 0):
    ``a_c ~ omega_hat x (omega_hat x r_a) + g1(q)``, omega_hat (rad/s) from an angular-rate
    observer. Shapes and units as :func:`acceleration_correction`."""
    return acceleration_correction(q, omega_hat, (0.0, 0.0, 0.0), r_a, g)


# --------------------------------------------------------------------------------------------
# Gains
# --------------------------------------------------------------------------------------------


def _matrix(name: str, value, n: int, problems: list[str], *, definite: str) -> tuple | None:
    """Normalise scalar / (n,) diagonal / (n, n) to a symmetric n x n nested tuple, or record why not.

    definite: "pd" (symmetric positive definite) or "psd" (symmetric positive semidefinite).
    """
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        problems.append(f"{name} = {value!r} is not a real scalar, {n}-vector or {n}x{n} matrix")
        return None
    if arr.ndim == 0:
        arr = arr * np.eye(n)
    elif arr.shape == (n,):
        arr = np.diag(arr)
    elif arr.shape != (n, n):
        problems.append(f"{name} has shape {arr.shape}; allowed: scalar, ({n},) diagonal or ({n}, {n})")
        return None
    shown = value if np.ndim(value) == 0 else arr.tolist()
    if not np.all(np.isfinite(arr)):
        problems.append(f"{name} = {shown!r} is not finite (allowed: finite symmetric matrix)")
        return None
    scale = max(1.0, float(np.max(np.abs(arr))))
    if np.max(np.abs(arr - arr.T)) > 1e-12 * scale:
        problems.append(f"{name} = {shown!r} is not symmetric (allowed: {name} = {name}^T)")
        return None
    arr = 0.5 * (arr + arr.T)
    lam_min = float(np.min(np.linalg.eigvalsh(arr)))
    if definite == "pd" and not lam_min > 0.0:
        problems.append(f"{name} = {shown!r} is not positive definite (smallest eigenvalue {lam_min!r}; "
                        "allowed: symmetric with all eigenvalues > 0)")
        return None
    if definite == "psd" and lam_min < -1e-12 * scale:
        problems.append(f"{name} = {shown!r} is not positive semidefinite (smallest eigenvalue {lam_min!r}; "
                        "allowed: symmetric with all eigenvalues >= 0)")
        return None
    return tuple(tuple(float(x) for x in row) for row in arr)


def _acc_error_matrix(K10, K20, K0, T) -> np.ndarray:
    """Error dynamics of the (25) observer in earth axes, state [v~_e, x~, a~] (9x9)."""
    return np.block([[_Z3, -K10, _I3],
                     [_I3, -K20, _Z3],
                     [_Z3, -K0, -_I3 / T]])


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def _checked_matrices(cfg, shapes: dict, problems: list[str]) -> dict:
    """The matrix fields of ``cfg`` named in ``shapes`` ({name: (n, definite)}) checked by :func:`_matrix`:
    {name: nested n x n tuple, or None with the problem appended}."""
    return {name: _matrix(name, getattr(cfg, name), n, problems, definite=d) for name, (n, d) in shapes.items()}


def _keep_matrices(cfg, matrices: dict) -> None:
    """Each checked matrix set on the frozen ``cfg`` as its nested tuple, and as the read-only array
    ``<name>_m`` (not a field: neither compared nor shown)."""
    for name, val in matrices.items():
        object.__setattr__(cfg, name, val)
        object.__setattr__(cfg, name + "_m", _readonly(val))


@dataclass(frozen=True)
class ObserverGains:
    """Gains of the nonlinear observers, eqs. (20) and (25). Frozen and validated.

    Each matrix field accepts a scalar (times I), a 3-vector (diagonal) or a symmetric 3x3 matrix
    and is stored as a nested 3x3 tuple (so the dataclass is hashable and comparable); the arrays
    are ``K10_m``, ``K20_m``, ``K00_m``, ``K0_m`` (read-only).
    """

    K10: object = 0.001  # K1 = J1(q)^T K10 [1/s^2], SPD, eq. (20); paper's observer study 0.001 I
    K20: object = 1.0    # K2 = K20 [1/s], SPD, eq. (20); paper's observer study 1.0 I
    T: float = 10.0      # low-pass time constant of (25) [s], > 0; not given in the paper (chosen)
    K00: object = 0.1    # K0 = K00 / T, K00 [1/s^2], K0 [1/s^3], SPD, eq. (25); not in the paper (chosen)
    _MATRICES = {"K10": (3, "pd"), "K20": (3, "pd"), "K00": (3, "pd")}

    def __post_init__(self):
        problems: list[str] = []
        mats = _checked_matrices(self, self._MATRICES, problems)
        k10, k20, k00 = mats["K10"], mats["K20"], mats["K00"]
        t_ok = True
        try:
            T = float(self.T)
        except (TypeError, ValueError):
            T, t_ok = math.nan, False
        if not (t_ok and math.isfinite(T) and T > 0.0):
            problems.append(f"T = {self.T!r} s is outside the allowed range (0, inf) s")
            t_ok = False
        if k10 is not None and k20 is not None and k00 is not None and t_ok:
            lam = np.linalg.eigvals(_acc_error_matrix(np.array(k10), np.array(k20), np.array(k00) / T, T))
            if not np.max(lam.real) < 0.0:
                problems.append(
                    f"K00 = {self.K00!r} with T = {T!r} s makes the (25) observer error dynamics unstable "
                    f"(max Re(eigenvalue) = {float(np.max(lam.real))!r} 1/s; scalar gains need "
                    "K00 < K20 (K10 T + K20 + 1/T))")
        if problems:
            raise ParameterError(problems, "observer gains")
        _keep_matrices(self, mats)
        object.__setattr__(self, "T", T)
        object.__setattr__(self, "K0_m", _readonly(np.array(k00) / T))


PAPER_GAINS = ObserverGains()  # K10 = 0.001 I, K20 = 1.0 I (sec. 3.4); T, K00 chosen (not in the paper)


@dataclass(frozen=True)
class KalmanConfig:
    """Noise model of the Kalman-filter observer (12)-(17). Frozen and validated.

    Q  : continuous-time process-noise spectral density of the 6 states [v; x], symmetric PSD:
         scalar, 6-vector (diagonal) or 6x6; units (m/s^2)^2 s on the velocity rows, m^2/s on the
         position rows. Enters as ``xi' = A xi + B u + w``, ``E[w(t) w(s)^T] = Q delta(t - s)``.
    R  : covariance of one sampled position measurement [m^2], symmetric PD (scalar, 3-vector, 3x3).
         (The continuous (15)'s spectral density corresponds to ``R h``.) Default 1/3 m^2, the
         variance of noise uniform on [-1, 1] m (sec. 3.4).
    P0 : initial covariance of [v_hat; x_hat], symmetric PSD (scalar, 6-vector, 6x6).
    None of these are given in the paper; the defaults are choices. Stored as nested tuples; the arrays are
    ``Q_m``, ``R_m``, ``P0_m`` (read-only).
    """

    Q: object = (1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4)
    R: object = 1.0 / 3.0
    P0: object = (1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
    _MATRICES = {"Q": (6, "psd"), "R": (3, "pd"), "P0": (6, "psd")}

    def __post_init__(self):
        problems: list[str] = []
        mats = _checked_matrices(self, self._MATRICES, problems)
        if problems:
            raise ParameterError(problems, "Kalman filter configuration")
        _keep_matrices(self, mats)


# --------------------------------------------------------------------------------------------
# Error dynamics (21)-(24)
# --------------------------------------------------------------------------------------------


def error_matrix(gains: ObserverGains) -> np.ndarray:
    """First-order form of (21): ``d/dt [x~; x~'] = E [x~; x~']`` with E = [[0, I], [-K10, -K20]] (6x6).

    With K10, K20 symmetric positive definite E is Hurwitz; the convergence is asymptotic (LaSalle),
    not in finite time as printed after (24) (docs/paper-notes.md "Eqs. (22)-(24)").
    """
    return np.block([[_Z3, _I3], [-gains.K10_m, -gains.K20_m]])


def lyapunov_v(x_err, x_err_dot, gains: ObserverGains) -> float:
    """Lyapunov function (22), ``V = 1/2 (x~'^T x~' + x~^T K10 x~)``; along (21)
    ``V' = -x~'^T K20 x~' <= 0`` (docs/paper-notes.md "Eqs. (22)-(24)": the print has K10 in V')."""
    xe = np.asarray(x_err, dtype=float)
    xd = np.asarray(x_err_dot, dtype=float)
    return 0.5 * float(xd @ xd + xe @ gains.K10_m @ xe)


# --------------------------------------------------------------------------------------------
# Exact interval propagation (cached)
# --------------------------------------------------------------------------------------------


def _check_h(h) -> float:
    try:
        hf = float(h)
    except (TypeError, ValueError):
        hf = math.nan
    if not (math.isfinite(hf) and hf > 0.0):
        raise ParameterError(f"step size h = {h!r} s is outside the allowed range (0, inf) s")
    return hf


def _rotation_increment(omega_e: np.ndarray, h: float) -> np.ndarray:
    """expm(S(omega_e) h) by Rodrigues' formula (rotation about omega_e by |omega_e| h)."""
    th = math.sqrt(float(omega_e @ omega_e)) * h
    K = skew(omega_e * h)
    if th < 1e-4:  # series, error < th^6 / 5040
        s = 1.0 - th * th / 6.0 + th ** 4 / 120.0
        c = 0.5 - th * th / 24.0 + th ** 4 / 720.0
    else:
        s = math.sin(th) / th
        c = (1.0 - math.cos(th)) / (th * th)
    return _I3 + s * K + c * (K @ K)


@functools.lru_cache(maxsize=64)
def _observer_constants(gains: ObserverGains, h: float):
    """Phi (6x6), Gamma_m (6x3) and Psi_0 (6x3) of the earth-frame observer over one step."""
    A = np.block([[_Z3, -gains.K10_m], [_I3, -gains.K20_m]])  # d/dt [z_hat; x_hat] w/o inputs
    Bm = np.vstack((gains.K10_m, gains.K20_m))                 # input x_m
    Ba = np.vstack((_I3, _Z3))                                 # input earth acceleration
    big = np.zeros((12, 12))
    big[:6, :6] = A
    big[:6, 6:9] = Bm
    big[:6, 9:12] = Ba
    F = _constant_expm(big * h)
    return _readonly(F[:6, :6]), _readonly(F[:6, 6:9]), _readonly(F[:6, 9:12])


def _constant_expm(a: np.ndarray) -> np.ndarray:
    """The exponential of a set-up's constant matrix (once per gains and step) on Python floats
    (:func:`.floatmath.expm`, ~4 ms for 12x12): the same bits on every CPU, and no scipy.linalg import
    for the observers whose steps need no other exponential."""
    return np.array(floatmath.expm(a))


@functools.lru_cache(maxsize=4096)
def _observer_forcing(gains: ObserverGains, h: float, omega_e_bytes: bytes) -> np.ndarray:
    """Psi(omega_e) = int_0^h expm(A (h - s)) [I; 0] expm(S(omega_e) s) ds (6x3), exact: in closed
    form when the gains allow it (:func:`_forcing_closed`), else the 9x9 exponential."""
    w_e = np.frombuffer(omega_e_bytes, dtype=float)
    closed = _forcing_closed(gains, h, w_e)
    return _readonly(closed if closed is not None else _forcing(gains, h, w_e))


def _diagonal_gains(gains: ObserverGains) -> bool:
    """Whether K10 and K20 are diagonal: the axes are decoupled and the forcing has a closed form."""
    k10, k20 = gains.K10_m, gains.K20_m
    return not (np.count_nonzero(k10 - np.diag(np.diag(k10))) or np.count_nonzero(k20 - np.diag(np.diag(k20))))


def _roots(k1: float, k2: float, h: float):
    """Eigenvalues (l1, l2) of [[0, -k1], [1, -k2]], or None when too close for the divided difference
    (the criterion of :func:`_axis_roots`)."""
    disc = k2 * k2 - 4.0 * k1
    if disc > 0.0:                       # real: the larger root first, the small one as k1 / l1
        l1 = complex(-(k2 + math.sqrt(disc)) / 2.0)
        l2 = k1 / l1
    else:
        w = math.sqrt(-disc) / 2.0
        l1, l2 = complex(-k2 / 2.0, w), complex(-k2 / 2.0, -w)
    # close eigenvalues: their divided difference loses digits, and k2^2 - 4 k1 itself cancels
    # (relative separation below 1e-3); the exponential handles those
    if abs(l1 - l2) * h < 1e-3 or abs(l1 - l2) < 1e-3 * max(abs(l1), abs(l2)):
        return None
    return l1, l2


def _forcing_closed(gains: ObserverGains, h: float, omega_e: np.ndarray) -> np.ndarray | None:
    """Psi(omega_e) for diagonal gains and any earth-frame rate, without a matrix exponential.

    With omega = |omega_e|, n = omega_e / omega, Rodrigues gives expm(S(omega_e) s) = n n^T +
    cos(omega s) (I - n n^T) + sin(omega s) S(n); axis i of the (decoupled, diagonal-gain) observer
    then needs G_i = int_0^h expm(A_i (h - s)) e_1 ds (Psi_0's) and the complex F_i = int_0^h
    expm(A_i (h - s)) e_1 exp(i omega s) ds of :func:`_planar_forcing_closed`:
    Psi[(z_i, x_i), j] = G_i n_i n_j + Re F_i (delta_ij - n_i n_j) + Im F_i S(n)_ij. For
    omega_e = [0, 0, r] this is the planar closed form. None when the gains are not diagonal or an
    axis has (nearly) repeated eigenvalues."""
    if not _diagonal_gains(gains):
        return None
    k10, k20 = gains.K10_m, gains.K20_m
    omega = math.sqrt(float(omega_e @ omega_e))
    if omega == 0.0:
        return None
    roots = [_roots(float(k10[i, i]), float(k20[i, i]), h) for i in range(3)]
    if any(r is None for r in roots):
        return None
    n = omega_e / omega
    P0 = _observer_constants(gains, h)[2]
    rot = complex(math.cos(omega * h), math.sin(omega * h))
    Sn = skew(n)
    nn = np.outer(n, n)
    out = np.empty((6, 3))
    for i, (l1, l2) in enumerate(roots):
        f1 = h * rot * _phi1((l1 - 1j * omega) * h)
        f2 = h * rot * _phi1((l2 - 1j * omega) * h)
        dd = (f1 - f2) / (l1 - l2)
        for row, F, G in ((i, f1 - l1 * dd, P0[i, i]), (3 + i, dd, P0[3 + i, i])):
            out[row] = G * nn[i] + F.real * (_I3[i] - nn[i]) + F.imag * Sn[i]
    return out


@functools.lru_cache(maxsize=64)
def _planar_constants(gains: ObserverGains, h: float):
    """Phi, Gamma_m, Psi_0 of :func:`_observer_constants` as nested tuples of floats (planar path)."""
    return tuple(tuple(tuple(row) for row in m.tolist()) for m in _observer_constants(gains, h))


@functools.lru_cache(maxsize=4096)
def _planar_forcing(gains: ObserverGains, h: float, r: float) -> tuple:
    """Psi(omega_e) for omega_e = [0, 0, r] as a nested tuple: in closed form when the gains allow it
    (:func:`_planar_forcing_closed`), else the exact 9x9 exponential."""
    closed = _planar_forcing_closed(gains, h, r)
    if closed is not None:
        return closed
    return tuple(tuple(row) for row in _forcing(gains, h, np.array([0.0, 0.0, r])).tolist())


def _expm1c(z: complex) -> complex:
    """exp(z) - 1 for complex z without cancellation: expm1(x) cos y - 2 sin(y/2)^2 + i e^x sin y."""
    x, y = z.real, z.imag
    s = math.sin(0.5 * y)
    return complex(math.expm1(x) * math.cos(y) - 2.0 * s * s, math.exp(x) * math.sin(y))


def _phi1(z: complex) -> complex:
    """(exp(z) - 1) / z, = 1 at z = 0, accurate for every z."""
    if abs(z) < 1e-8:
        return 1.0 + z / 2.0 + z * z / 6.0
    return _expm1c(z) / z


@functools.lru_cache(maxsize=64)
def _axis_roots(gains: ObserverGains, h: float):
    """Per horizontal axis (x, y): the eigenvalues (l1, l2) of A_i = [[0, -K10_i], [1, -K20_i]], or
    None when the closed form does not apply (non-diagonal gains, or eigenvalues so close that their
    divided difference would lose more than ~3 digits: |l1 - l2| h < 1e-3 or |l1 - l2| < 1e-3 |l1|)."""
    if not _diagonal_gains(gains):
        return None
    k10, k20 = gains.K10_m, gains.K20_m
    roots = tuple(_roots(float(k10[i, i]), float(k20[i, i]), h) for i in (0, 1))
    return None if None in roots else roots


def _planar_forcing_closed(gains: ObserverGains, h: float, r: float) -> tuple | None:
    """Psi(omega_e), omega_e = [0, 0, r], for diagonal gains without a matrix exponential.

    With R(s) = Rz(r s), column j of Psi = int_0^h expm(A (h - s)) [I; 0] R(s) e_j ds needs per
    horizontal axis i only F_i = int_0^h expm(A_i (h - s)) e_1 exp(i r s) ds (real part: the cos
    input, imaginary part: the sin input); the z column does not depend on r (it is Psi_0's). F_i =
    f(A_i) e_1 for f(l) = h exp(i r h) phi1((l - i r) h) (phi1(z) = (e^z - 1)/z), and for a 2x2
    matrix f(A) = f(l1) I + f[l1, l2] (A - l1 I) exactly (divided difference; l1 != l2 by
    :func:`_axis_roots`). Agrees with the exponential to ~1e-15 relative (tests/models)."""
    roots = _axis_roots(gains, h)
    if roots is None:
        return None
    rot = complex(math.cos(r * h), math.sin(r * h))
    cols = []
    for l1, l2 in roots:
        f1 = h * rot * _phi1((l1 - 1j * r) * h)
        f2 = h * rot * _phi1((l2 - 1j * r) * h)
        dd = (f1 - f2) / (l1 - l2)
        cols.append((f1 - l1 * dd, dd))           # (z_i, x_i) rows of F_i = f(A_i) e_1
    (zx, xx), (zy, xy) = cols
    P0 = _planar_constants(gains, h)[2]
    return ((zx.real, -zx.imag, 0.0), (zy.imag, zy.real, 0.0), P0[2],
            (xx.real, -xx.imag, 0.0), (xy.imag, xy.real, 0.0), P0[5])


def _forcing(gains: ObserverGains, h: float, omega_e: np.ndarray) -> np.ndarray:
    A = np.block([[_Z3, -gains.K10_m], [_I3, -gains.K20_m]])
    big = np.zeros((9, 9))
    big[:6, :6] = A
    big[0:3, 6:9] = _I3
    big[6:9, 6:9] = skew(omega_e)
    return expm(big * h)[:6, 6:9]


@functools.lru_cache(maxsize=64)
def _acc_observer_constants(gains: ObserverGains, h: float):
    """Phi (9x9) and Gamma_m (9x3) of the earth-frame (25) observer over one step."""
    A = np.block([[_Z3, -gains.K10_m, _I3],
                  [_I3, -gains.K20_m, _Z3],
                  [_Z3, -gains.K0_m, -_I3 / gains.T]])
    Bm = np.vstack((gains.K10_m, gains.K20_m, gains.K0_m))
    big = np.zeros((12, 12))
    big[:9, :9] = A
    big[:9, 9:12] = Bm
    F = _constant_expm(big * h)
    return _readonly(F[:9, :9]), _readonly(F[:9, 9:12])


def _state(name: str, state, n: int) -> np.ndarray:
    st = np.asarray(state, dtype=float)
    if st.shape != (n,):
        raise ValueError(f"{name} state has shape {st.shape}, expected ({n},)")
    return st


# --------------------------------------------------------------------------------------------
# Nonlinear observer (10)-(11), (20)
# --------------------------------------------------------------------------------------------


def observer_initial_state(v_hat0=(0.0, 0.0, 0.0), x_hat0=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Initial state, shape (6,), layout OBSERVER_STATE_NAMES: [v_hat0 (body, m/s), x_hat0 (earth, m)]."""
    return np.concatenate((_vec3("v_hat0", v_hat0), _vec3("x_hat0", x_hat0)))


def observer_step(state, x_m, q, omega, a, a_c, h: float, gains: ObserverGains = PAPER_GAINS) -> np.ndarray:
    """One sample interval of the nonlinear observer (10)-(11) with gains (20), solved exactly.

    state : shape (6,) -- [v_hat (body, m/s), x_hat (earth, m)] at t_k (not mutated)
    x_m   : shape (3,) -- measured position at t_k (m, earth)
    q     : shape (3,) -- measured attitude [phi, theta, psi] at t_k (rad)
    omega : shape (3,) -- measured body rate [p, q, r] at t_k (rad/s)
    a     : shape (3,) -- accelerometer output (5) at t_k (m/s^2, body)
    a_c   : shape (3,) -- acceleration correction (9) or (26) at t_k (m/s^2, body); u = a - a_c
    h     : step (s), > 0
    returns : new ndarray shape (6,), the estimate at t_k + h (module docstring: x_m, omega, a,
              a_c held; attitude propagated with omega; exact solution).
    """
    st = _state("observer", state, 6)
    hf = _check_h(h)
    if not (type(q) is tuple and type(omega) is tuple and len(q) == 3 and len(omega) == 3):
        q, omega = _vec3("q", q), _vec3("omega", omega)   # tuples of 3 (the usual call) need no copy
    if q[0] == 0.0 and q[1] == 0.0 and omega[0] == 0.0 and omega[1] == 0.0:   # horizontal plane
        return _observer_step_planar(st, _vec3("x_m", x_m), float(q[2]), float(omega[2]),
                                     _vec3("a", a) - _vec3("a_c", a_c), hf, gains)
    R0 = J1(_vec3("q", q))
    w_e = R0 @ _vec3("omega", omega)                      # earth-frame angular rate (rad/s)
    u_e = R0 @ (_vec3("a", a) - _vec3("a_c", a_c))        # earth-frame kinematic acceleration (m/s^2)
    Phi, Gm, Psi0 = _observer_constants(gains, hf)
    if w_e[0] == 0.0 and w_e[1] == 0.0 and w_e[2] == 0.0:
        Psi = Psi0
        R1 = R0
    else:
        Psi = _observer_forcing(gains, hf, w_e.tobytes())
        R1 = _rotation_increment(w_e, hf) @ R0            # J1(q(t_k + h)) propagated with omega
    xi_e = np.concatenate((R0 @ st[:3], st[3:6]))          # [z_hat = J1 v_hat, x_hat]
    xi_e = Phi @ xi_e + Gm @ _vec3("x_m", x_m) + Psi @ u_e
    return np.concatenate((R1.T @ xi_e[:3], xi_e[3:6]))


def _observer_step_planar(st, x_m, psi: float, r: float, d, h: float, gains: ObserverGains) -> np.ndarray:
    """:func:`observer_step` in the horizontal plane (phi = theta = p = q = 0), on Python floats.

    The same exact solution: J1(q) = Rz(psi), omega_e = [0, 0, r], the held input rotates with
    Rz(r (t - t_k)), so J1 at t_k + h is Rz(psi + r h); Phi, Gamma_m and Psi(omega_e) are the same
    exponentials (as nested tuples). The products are written out (numpy's 6x6 products cost more
    than the arithmetic). ``d = a - a_c`` (body).
    """
    c, s = math.cos(psi), math.sin(psi)
    dx, dy, dz = float(d[0]), float(d[1]), float(d[2])
    u_e = (c * dx - s * dy, s * dx + c * dy, dz)                 # J1 (a - a_c), earth axes
    v0, v1, v2 = float(st[0]), float(st[1]), float(st[2])
    xi = (c * v0 - s * v1, s * v0 + c * v1, v2, float(st[3]), float(st[4]), float(st[5]))
    xm = (float(x_m[0]), float(x_m[1]), float(x_m[2]))
    Phi, Gm, Psi0 = _planar_constants(gains, h)
    Psi = Psi0 if r == 0.0 else _planar_forcing(gains, h, r)
    new = [sum(map(_mul, Phi[i], xi)) + sum(map(_mul, Gm[i], xm)) + sum(map(_mul, Psi[i], u_e))
           for i in range(6)]
    psi1 = psi + r * h if r != 0.0 else psi
    c1, s1 = math.cos(psi1), math.sin(psi1)
    z0, z1 = new[0], new[1]
    return np.array([c1 * z0 + s1 * z1, c1 * z1 - s1 * z0, new[2], new[3], new[4], new[5]])


# --------------------------------------------------------------------------------------------
# Observer with the acceleration filter (25)
# --------------------------------------------------------------------------------------------


def acc_observer_initial_state(v_hat0=(0.0, 0.0, 0.0), x_hat0=(0.0, 0.0, 0.0),
                               a_hat0=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Initial state, shape (9,), layout ACC_OBSERVER_STATE_NAMES: [v_hat0, x_hat0, a_hat0 (earth, m/s^2)]."""
    return np.concatenate((_vec3("v_hat0", v_hat0), _vec3("x_hat0", x_hat0), _vec3("a_hat0", a_hat0)))


def acc_observer_step(state, x_m, q, omega, h: float, gains: ObserverGains = PAPER_GAINS) -> np.ndarray:
    """One sample interval of (10)-(11) with ``a - a_c`` replaced by ``J1(q)^T a_hat``, a_hat from (25).

    state : shape (9,) -- [v_hat (body, m/s), x_hat (earth, m), a_hat (earth, m/s^2)] at t_k
    x_m, q, omega : as :func:`observer_step` (no accelerometer input)
    returns : new ndarray shape (9,), the estimate at t_k + h. In earth axes the three equations are
    LTI with constant matrices (module docstring), solved exactly; omega only rotates v_hat's axes.
    """
    st = _state("acceleration observer", state, 9)
    hf = _check_h(h)
    R0 = J1(_vec3("q", q))
    w_e = R0 @ _vec3("omega", omega)
    Phi, Gm = _acc_observer_constants(gains, hf)
    xi_e = np.concatenate((R0 @ st[:3], st[3:9]))
    xi_e = Phi @ xi_e + Gm @ _vec3("x_m", x_m)
    R1 = R0 if not np.any(w_e) else _rotation_increment(w_e, hf) @ R0
    return np.concatenate((R1.T @ xi_e[:3], xi_e[3:9]))


# --------------------------------------------------------------------------------------------
# Kalman filter (12)-(17), sampled
# --------------------------------------------------------------------------------------------

_H = np.hstack((_Z3, _I3))  # y = H xi = x


def kalman_initial_state(v_hat0=(0.0, 0.0, 0.0), x_hat0=(0.0, 0.0, 0.0),
                         cfg: KalmanConfig = KalmanConfig()) -> np.ndarray:
    """Initial state, shape (27,), layout KALMAN_STATE_NAMES: [v_hat0, x_hat0, triu(cfg.P0)]."""
    return np.concatenate((_vec3("v_hat0", v_hat0), _vec3("x_hat0", x_hat0), cfg.P0_m[_TRIU]))


def kalman_covariance(state) -> np.ndarray:
    """The symmetric 6x6 covariance P stored in a Kalman state (new array)."""
    st = _state("Kalman", state, 27)
    P = np.zeros((6, 6))
    P[_TRIU] = st[6:]
    return P + np.triu(P, 1).T


def _pack(xi: np.ndarray, P: np.ndarray) -> np.ndarray:
    Ps = 0.5 * (P + P.T)
    return np.concatenate((xi, Ps[_TRIU]))


@functools.lru_cache(maxsize=4096)
def _kalman_discretisation(a_bytes: bytes, q_bytes: bytes, h: float):
    """Exact ZOH discretisation of A (6x6, given as bytes) with Q: Phi, Gamma (6x3), Q_d (Van Loan)."""
    A = np.frombuffer(a_bytes, dtype=float).reshape(6, 6)
    Q = np.frombuffer(q_bytes, dtype=float).reshape(6, 6)
    van = np.zeros((12, 12))
    van[:6, :6] = -A
    van[:6, 6:] = Q
    van[6:, 6:] = A.T
    F = expm(van * h)
    Phi = F[6:, 6:].T
    Qd = Phi @ F[:6, 6:]
    Qd = 0.5 * (Qd + Qd.T)
    aug = np.zeros((9, 9))
    aug[:6, :6] = A
    aug[0:3, 6:9] = _I3  # B = [I; 0]
    Gam = expm(aug * h)[:6, 6:9]
    return _readonly(Phi), _readonly(Gam), _readonly(Qd)


def kalman_matrices(q, omega, h: float, cfg: KalmanConfig = KalmanConfig()):
    """(A_k, Phi, Gamma, Q_d) for attitude q and body rate omega held over a step h.

    A_k = [[-S(omega), 0], [J1(q), 0]] (12); Phi = expm(A_k h); Gamma = int_0^h expm(A_k s) ds [I; 0];
    Q_d = int_0^h expm(A_k s) Q expm(A_k s)^T ds (Van Loan).
    """
    hf = _check_h(h)
    A = np.zeros((6, 6))
    A[:3, :3] = -skew(_vec3("omega", omega))
    A[3:, :3] = J1(_vec3("q", q))
    Phi, Gam, Qd = _kalman_discretisation(A.tobytes(), cfg.Q_m.tobytes(), hf)
    return A, Phi, Gam, Qd


def kalman_update(state, x_m, cfg: KalmanConfig = KalmanConfig()) -> np.ndarray:
    """Measurement update with the position sample y = x_m (m, earth) at t_k.

    K = P H^T (H P H^T + R)^-1 (discrete form of (15)); xi+ = xi + K (y - H xi);
    P+ = (I - K H) P (I - K H)^T + K R K^T (Joseph form: stays symmetric PSD).
    returns : new state (27,) holding the filtered estimate at t_k (uses y_k).
    """
    st = _state("Kalman", state, 27)
    P = kalman_covariance(st)
    R = cfg.R_m
    S = P[3:, 3:] + R
    K = np.linalg.solve(S, P[3:, :]).T            # = P H^T S^-1 (S symmetric)
    xi = st[:6] + K @ (_vec3("x_m", x_m) - st[3:6])
    IKH = np.eye(6) - K @ _H
    P = IKH @ P @ IKH.T + K @ R @ K.T
    return _pack(xi, P)


def kalman_predict(state, q, omega, u, h: float, cfg: KalmanConfig = KalmanConfig()) -> np.ndarray:
    """Time update over [t_k, t_k + h] with q, omega and u = a - a_c held (exact ZOH of (12)-(14), (17)).

    xi- = Phi xi + Gamma u;  P- = Phi P Phi^T + Q_d.  returns : new state (27,) at t_k + h.
    """
    st = _state("Kalman", state, 27)
    _, Phi, Gam, Qd = kalman_matrices(q, omega, h, cfg)
    P = kalman_covariance(st)
    xi = Phi @ st[:6] + Gam @ _vec3("u", u)
    return _pack(xi, Phi @ P @ Phi.T + Qd)


def kalman_step(state, x_m, q, omega, a, a_c, h: float, cfg: KalmanConfig = KalmanConfig()) -> np.ndarray:
    """Sampled Kalman-filter observer: update with y_k = x_m, then predict to t_k + h.

    Arguments as :func:`observer_step`; state shape (27,), layout KALMAN_STATE_NAMES. Like the
    nonlinear observers, the returned state is the estimate at t_k + h from the samples up to t_k
    (the predicted estimate); the input state is the estimate used at t_k.
    """
    post = kalman_update(state, x_m, cfg)
    return kalman_predict(post, q, omega, _vec3("a", a) - _vec3("a_c", a_c), h, cfg)


# --------------------------------------------------------------------------------------------
# The observer block: one method chosen by its code, the same call in every loop and FMU
# --------------------------------------------------------------------------------------------


class ObserverMethod(enum.IntEnum):
    """The observer block's method; the value is the observer FMUs' integer ``method`` parameter and
    the label the name a configuration file uses."""

    NONLINEAR = 0    # (10)-(11) with gains (20), from positions and accelerations
    KALMAN = 1       # Kalman-filter observer (12)-(17)
    ACC_FILTER = 2   # (10)-(11) with the acceleration filter (25), no accelerometer

    @property
    def label(self) -> str:
        return _METHOD_LABELS[self]

    @property
    def state_names(self) -> tuple[str, ...]:
        """The layout of this method's state vector."""
        return _METHOD_STATES[self]

    @classmethod
    def parse(cls, value) -> "ObserverMethod":
        """The method of an integer code (0, 1, 2), a label ("nonlinear", "kalman", "acc-filter") or a member;
        :class:`ParameterError` naming the value and the allowed ones otherwise (a bool is no code)."""
        if isinstance(value, cls):
            return value
        if isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_)):
            if int(value) in cls._value2member_map_:
                return cls(int(value))
        elif isinstance(value, str):
            for member, label in _METHOD_LABELS.items():
                if value.lower() == label:
                    return member
        allowed = [f"{m.value} ({m.label})" for m in cls]
        raise ParameterError(f"observer method = {value!r} is not one of {allowed}", "observer")


_METHOD_LABELS = {ObserverMethod.NONLINEAR: "nonlinear", ObserverMethod.KALMAN: "kalman",
                  ObserverMethod.ACC_FILTER: "acc-filter"}
_METHOD_STATES = {ObserverMethod.NONLINEAR: OBSERVER_STATE_NAMES, ObserverMethod.KALMAN: KALMAN_STATE_NAMES,
                  ObserverMethod.ACC_FILTER: ACC_OBSERVER_STATE_NAMES}
_ZERO3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class ObserverSetup:
    """One observer block: the method with everything its step needs -- the gains (20)/(25), the Kalman
    noise model, the accelerometer lever arm r_a [m, body] and gravity g [m/s^2] of a_c (9). Frozen and
    validated; both in-process loops and both observer FMUs step through :meth:`initial_state` and
    :meth:`step`, so adding a method touches this class only.

    The planar (3-DOF) block is the 3-D one with ``w = z = phi = theta = p = q = 0``: its caller passes
    ``q = (0, 0, psi)``, ``omega = (0, 0, r)``, ``x_m = (x, y, 0)``.
    """

    method: ObserverMethod = ObserverMethod.NONLINEAR
    gains: ObserverGains = PAPER_GAINS
    kalman: KalmanConfig = field(default_factory=KalmanConfig)
    r_a: tuple = _ZERO3
    g: float = G_DEFAULT

    def __post_init__(self):
        problems: list[str] = []
        try:
            object.__setattr__(self, "method", ObserverMethod.parse(self.method))
        except ParameterError as exc:
            problems.extend(exc.problems)
        if not isinstance(self.gains, ObserverGains):
            problems.append(f"gains = {self.gains!r} is not an ObserverGains")
        if not isinstance(self.kalman, KalmanConfig):
            problems.append(f"kalman = {self.kalman!r} is not a KalmanConfig")
        try:
            object.__setattr__(self, "r_a", _floats3("r_a", self.r_a))
        except ValueError as exc:
            problems.append(str(exc))
        if problems:
            raise ParameterError(problems, "observer")
        if self.needs_scipy():
            load_expm()      # this method's steps discretise with scipy: import it now, not in the first step

    def needs_scipy(self) -> bool:
        """Whether a step may call :func:`scipy.linalg.expm`: the Kalman filter's (per-step A_k), and the
        nonlinear observer's when the forcing's closed form does not apply
        (non-diagonal gains, or an axis with (nearly) repeated eigenvalues, :func:`_roots` at h = 1 s; for
        a shorter step the criterion is stricter, and a step that falls back imports it then). The
        acceleration filter's and the planar observer's matrices are all constant."""
        if self.method is ObserverMethod.KALMAN:
            return True
        if self.method is ObserverMethod.ACC_FILTER:
            return False
        if not _diagonal_gains(self.gains):
            return True
        k10, k20 = self.gains.K10_m, self.gains.K20_m
        return any(_roots(float(k10[i, i]), float(k20[i, i]), 1.0) is None for i in range(3))

    @property
    def n_state(self) -> int:
        """The length of this method's state vector (6, 27 or 9)."""
        return len(self.method.state_names)

    def initial_state(self, v_hat0=_ZERO3, x_hat0=_ZERO3) -> np.ndarray:
        """The state at t = 0 from v_hat0 (body, m/s) and x_hat0 (earth, m), shape (n_state,)."""
        if self.method is ObserverMethod.KALMAN:
            return kalman_initial_state(v_hat0, x_hat0, self.kalman)
        if self.method is ObserverMethod.ACC_FILTER:
            return acc_observer_initial_state(v_hat0, x_hat0)
        return observer_initial_state(v_hat0, x_hat0)

    def step(self, state, x_m, q, omega, a, h: float) -> np.ndarray:
        """The state at t_k + h from the state at t_k and the samples at t_k held over [t_k, t_k + h]:
        x_m (earth, m), q (Euler angles, rad), omega (body rates, rad/s), a (accelerometer, m/s^2; not used
        by the filter (25)). a_c (9) is formed from the measured rates with omega' = 0."""
        if self.method is ObserverMethod.ACC_FILTER:
            return acc_observer_step(state, x_m, q, omega, h, self.gains)
        a_c = acceleration_correction(q, omega, _ZERO3, self.r_a, self.g)
        if self.method is ObserverMethod.KALMAN:
            return kalman_step(state, x_m, q, omega, a, a_c, h, self.kalman)
        return observer_step(state, x_m, q, omega, a, a_c, h, self.gains)


@functools.lru_cache(maxsize=16)
def cached_setup(method: int, T: float, K10: bytes, K20: bytes, K00: bytes, Q: bytes, R: bytes, P0: bytes,
                 r_a: bytes, g: bytes) -> ObserverSetup:
    """The validated :class:`ObserverSetup` of an observer FMU's parameters (its diagonals, the lever arm and g
    as float64 bytes, so values that compare equal but differ, like -0.0 and 0.0, stay apart). Made once per set of values in
    a process: the setup is frozen with read-only arrays, so FMU instances may share it; a set that fails
    validation raises every time (exceptions are not cached)."""
    vec = [tuple(np.frombuffer(b)) for b in (K10, K20, K00, Q, R, P0)]
    return ObserverSetup(method, ObserverGains(K10=vec[0], K20=vec[1], T=T, K00=vec[2]),
                         KalmanConfig(Q=vec[3], R=vec[4], P0=vec[5]), tuple(np.frombuffer(r_a).tolist()),
                         float(np.frombuffer(g)[0]))

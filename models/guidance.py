"""Way-point guidance and reference models, paper section 4.3, eqs. (36)-(43).

Continuous equations
--------------------
Line of sight (LOS), eq. (42), with the quadrant chosen by ``atan2``::

    psi_c = atan2(y_k - y, x_k - x)            # earth-fixed NED: x north, y east, psi from north to east

Circle of acceptance, eq. (43): the active way-point k is accepted when
``(x_k - x)^2 + (y_k - y)^2 <= rho0^2`` (boundary included, as printed) and k + 1 becomes active.

Pre-filters (39)-(41) and reference models (36)-(38), one LTI chain per channel::

    T_f u_f' + u_f = u_c          T u_d' + u_d = u_f                                   (39), (37)
    T_f v_f' + v_f = v_c          T v_d' + v_d = v_f                                   (40), (38)
    T_f psi_f' + psi_f = psi_c    psi_d'' + 2 zeta w_n psi_d' + w_n^2 psi_d = w_n^2 psi_f   (41), (36)

Outputs: ``psi_d``, ``r_d = psi_d'``, ``rdot_d = psi_d''``, ``u_d``, ``udot_d = (u_f - u_d)/T``,
``v_d``, ``vdot_d = (v_f - v_d)/T``.

Angles: no 2 pi jumps
---------------------
``atan2`` jumps by 2 pi when the LOS direction crosses +-pi (due south). The filters therefore never
see the raw LOS angle; they are fed the *continuous* command ::

    psi_c_cont = psi_f + wrap_angle(psi_c - psi_f)        # within pi of the pre-filter state

(computed as psi_c + 2 pi n with the integer n that brings it within pi of psi_f, so it equals
psi_c bit for bit whenever no unwrapping is needed), which differs from ``psi_c`` by a multiple of 2 pi and makes the vehicle turn the short way. As a
consequence ``psi_f`` and ``psi_d`` are continuous, *unwrapped* angles (after a full lap ``psi_d`` has
grown by 2 pi). A controller must form its heading error as ``wrap_angle(psi - psi_d)``.

Way-point bookkeeping and the end of the mission
------------------------------------------------
Way-points are numbered from 0. ``wp_index`` is the index of the active (target) way-point and
equals the number of way-points accepted so far. :func:`initial_guidance_state` already applies
the acceptance test at the initial position, so a first way-point placed at the start position is
accepted at once and the vehicle heads for the second one. At every sample the test is repeated
until the active way-point lies outside the circle (several way-points may be accepted in one
sample if they are closer than rho0 to the vehicle).

When the last way-point (index N - 1) is accepted, ``wp_index`` becomes N, ``finished`` becomes 1
and stays 1, and the commanded heading is **held** at the last commanded value, i.e. the continuous
command used for the previous propagation (``psi_c_hold``; computed while the last way-point was
still outside the circle, so it is not perturbed by the LOS angle turning wildly close to the
way-point). u_c and v_c keep their values: the vehicle goes on straight at the commanded speed and
the filters keep running, so every output stays smooth. The master decides when to stop by reading
``finished``.

Discretisation and timing
-------------------------
The block is sampled at t_k (nominally h = 0.5 s, any h > 0 is accepted). ``guidance_step`` receives
the measured position (x_m, y_m) at t_k and

1. updates the way-point index / finished flag with (43) at (x_m, y_m);
2. computes psi_c(t_k) by (42) (or holds it, see above) and psi_c_cont(t_k);
3. forms the outputs at t_k. The reference outputs (psi_d, r_d, rdot_d, u_d, udot_d, v_d, vdot_d)
   are functions of the filter state at t_k only -- they have **no direct feedthrough** from x_m, y_m;
   only ``wp_index``, ``finished``, ``psi_c`` and ``psi_c_cont`` depend on the measurement at t_k;
4. propagates the filter state to t_{k+1} = t_k + h with [u_c, v_c, psi_c_cont(t_k)] held constant
   over [t_k, t_{k+1}] (zero-order hold). Because the chain is LTI and its input is piecewise
   constant, this is done **exactly** (up to rounding) with z_{k+1} = Phi z_k + Gamma w_k, where
   ``[[Phi, Gamma], [0, I]] = expm([[A, B], [0, 0]] h)`` is computed once per (h, zeta, w_n, T, T_f)
   by ``scipy.linalg.expm`` and cached (``functools.lru_cache``). No integration error is introduced,
   and T = T_f (the paper's choice, a repeated pole) needs no special case.

Hence after ``guidance_step`` the new state holds the reference signals at t_{k+1}; they can be read
with :func:`desired_from_state` before the measurement at t_{k+1} is known.

State layout
------------
A flat float ndarray of length 10, element names in :data:`GUIDANCE_STATE_NAMES`:

=====  ============  =======  ===========================================  ======================
index  name          unit     meaning                                      initial value
=====  ============  =======  ===========================================  ======================
0      u_f           m/s      surge pre-filter state (39)                  u0
1      u_d           m/s      desired surge speed (37)                     u0
2      v_f           m/s      sway pre-filter state (40)                   v0
3      v_d           m/s      desired sway speed (38)                      v0
4      psi_f         rad      heading pre-filter state (41), unwrapped     psi0
5      psi_d         rad      desired heading (36), unwrapped              psi0
6      r_d           rad/s    desired yaw rate psi_d' (36)                 0
7      wp_index      -        active way-point index (integer-valued)      0, or more if accepted
                                                                           at (x0, y0)
8      finished      -        1.0 once the last way-point is accepted      0.0 (1.0 if all
                                                                           accepted at (x0, y0))
9      psi_c_hold    rad      continuous command used for the last         psi0
                              propagation (held after finishing)
=====  ============  =======  ===========================================  ======================

All filter states start at the vehicle's current heading and speed with zero rates, so the
references start without a jump.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from . import floatmath
from .errors import ParameterError, check_finite, check_range
from .kinematics import wrap_angle

#: Names of the elements of the guidance state vector, in order (see module docstring).
GUIDANCE_STATE_NAMES = ("u_f", "u_d", "v_f", "v_d", "psi_f", "psi_d", "r_d",
                        "wp_index", "finished", "psi_c_hold")
GUIDANCE_STATE_UNITS = ("m/s", "m/s", "m/s", "m/s", "rad", "rad", "rad/s", "1", "1", "rad")
N_GUIDANCE_STATES = len(GUIDANCE_STATE_NAMES)
_N_FILTER = 7  # elements 0..6 are the LTI filter chain
_TWO_PI = 2.0 * math.pi

#: Names of the guidance outputs, in order (fields of :class:`GuidanceOutputs`).
GUIDANCE_OUTPUT_NAMES = ("psi_d", "r_d", "rdot_d", "u_d", "udot_d", "v_d", "vdot_d",
                         "wp_index", "finished", "psi_c", "psi_c_cont")
GUIDANCE_OUTPUT_UNITS = ("rad", "rad/s", "rad/s2", "m/s", "m/s2", "m/s", "m/s2", "1", "1", "rad", "rad")


class GuidanceOutputs(NamedTuple):
    """Guidance outputs at the sample instant t_k (field order = :data:`GUIDANCE_OUTPUT_NAMES`).

    ``np.array(outputs, dtype=float)`` gives them as a flat array in that order.
    """

    psi_d: float       # desired heading [rad], continuous (unwrapped), eq. (36)
    r_d: float         # desired yaw rate psi_d' [rad/s]
    rdot_d: float      # desired yaw acceleration psi_d'' [rad/s^2], eq. (36)
    u_d: float         # desired surge speed [m/s], eq. (37)
    udot_d: float      # desired surge acceleration (u_f - u_d)/T [m/s^2]
    v_d: float         # desired sway speed [m/s], eq. (38)
    vdot_d: float      # desired sway acceleration (v_f - v_d)/T [m/s^2]
    wp_index: int      # active way-point index (= number accepted; N when finished)
    finished: bool     # True once the last way-point has been accepted
    psi_c: float       # commanded LOS heading atan2(...) [rad] in [-pi, pi], eq. (42) (held when finished)
    psi_c_cont: float  # continuous command fed to (41): psi_f + wrap_angle(psi_c - psi_f) [rad]


@dataclass(frozen=True)
class GuidanceParameters:
    """Frozen, validated parameters of the way-point guidance, section 4.3.

    The paper gives zeta, w_n, T and T_f; way-points, u_c, v_c and rho0 are not given in the paper
    (docs/paper-notes.md "Choices the paper leaves open") and must be chosen by every scenario.

    ``waypoints`` accepts any (N, 2) array-like, N >= 2, of finite [x_k, y_k] (m, earth-fixed NED);
    it is stored as a tuple of (x, y) float tuples so the dataclass is hashable and comparable.
    """

    waypoints: tuple                # way-points [(x_k, y_k), ...] [m], N >= 2 rows, eq. (42)
    u_c: float                      # commanded surge speed [m/s], eq. (39)
    v_c: float                      # commanded sway speed [m/s], eq. (40)
    rho0: float                     # circle-of-acceptance radius [m], eq. (43)
    zeta: float = 1.0               # reference-model relative damping [-], paper section 4.3
    w_n: float = 0.1                # reference-model natural frequency [rad/s], paper section 4.3
    T: float = 10.0                 # speed reference-model time constant [s], paper: T = 1/w_n
    T_f: float = 10.0               # pre-filter time constant [s], paper: T_f = T
    waypoint_array: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        problems: list[str] = []
        wp = self._convert_waypoints(problems)
        check_range("u_c", self.u_c, problems, unit="m/s")
        check_range("v_c", self.v_c, problems, unit="m/s")
        for name, unit in (("rho0", "m"), ("zeta", ""), ("w_n", "rad/s"), ("T", "s"), ("T_f", "s")):
            check_range(name, getattr(self, name), problems, lo=0.0, lo_open=True, unit=unit)
        if problems:
            raise ParameterError(problems, "guidance parameters")
        for name in ("u_c", "v_c", "rho0", "zeta", "w_n", "T", "T_f"):
            object.__setattr__(self, name, float(getattr(self, name)))
        object.__setattr__(self, "waypoints", tuple((float(x), float(y)) for x, y in wp))
        wp.setflags(write=False)
        object.__setattr__(self, "waypoint_array", wp)

    def _convert_waypoints(self, problems: list[str]) -> np.ndarray:
        try:
            wp = np.array(self.waypoints, dtype=float)
        except (TypeError, ValueError):
            problems.append(f"waypoints = {self.waypoints!r} is not an (N, 2) array of real numbers")
            return np.zeros((0, 2))
        if wp.ndim != 2 or wp.shape[1] != 2:
            problems.append(f"waypoints has shape {wp.shape}, expected (N, 2) with N >= 2 rows [x_k, y_k]")
            return wp
        if wp.shape[0] < 2:
            problems.append(f"waypoints has {wp.shape[0]} row(s), expected N >= 2 rows [x_k, y_k]")
        check_finite("waypoints", self.waypoints, problems)
        return wp

    @property
    def n_waypoints(self) -> int:
        """Number N of way-points."""
        return len(self.waypoints)


# --------------------------------------------------------------------------------------------
# Discretisation (exact for piecewise-constant input)
# --------------------------------------------------------------------------------------------
def continuous_matrices(zeta: float, w_n: float, T: float, T_f: float) -> tuple[np.ndarray, np.ndarray]:
    """Continuous LTI chain z' = A z + B w of (36)-(41).

    z = [u_f, u_d, v_f, v_d, psi_f, psi_d, r_d] (state elements 0..6), w = [u_c, v_c, psi_c_cont].
    returns A shape (7, 7), B shape (7, 3).
    """
    A = np.zeros((_N_FILTER, _N_FILTER))
    B = np.zeros((_N_FILTER, 3))
    for i, (f, d) in enumerate(((0, 1), (2, 3))):   # surge and sway chains (39)/(37), (40)/(38)
        A[f, f] = -1.0 / T_f
        B[f, i] = 1.0 / T_f
        A[d, f] = 1.0 / T
        A[d, d] = -1.0 / T
    A[4, 4] = -1.0 / T_f                             # (41)
    B[4, 2] = 1.0 / T_f
    A[5, 6] = 1.0                                    # psi_d' = r_d
    A[6, 4] = w_n * w_n                              # (36)
    A[6, 5] = -w_n * w_n
    A[6, 6] = -2.0 * zeta * w_n
    return A, B


def _zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    n, m = B.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = A * h
    aug[:n, n:] = B * h
    E = np.array(floatmath.expm(aug))      # Python floats: the same bits on every CPU (scipy's expm is BLAS)
    return E[:n, :n].copy(), E[:n, n:].copy()


@functools.lru_cache(maxsize=64)
def discrete_matrices(h: float, zeta: float, w_n: float, T: float, T_f: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretisation z_{k+1} = Phi z_k + Gamma w_k of the chain (36)-(41) over h [s].

    Computed by ``expm`` of the augmented system, separately for the first-order speed chain (used
    for surge and sway alike) and for the heading chain, assembled block-diagonally. Cached; the
    returned arrays are read-only. Phi shape (7, 7), Gamma shape (7, 3).
    """
    A, B = continuous_matrices(zeta, w_n, T, T_f)
    Phi = np.zeros((_N_FILTER, _N_FILTER))
    Gam = np.zeros((_N_FILTER, 3))
    Ps, Gs = _zoh(A[0:2, 0:2], B[0:2, 0:1], h)       # speed chain (identical for surge and sway)
    Ph, Gh = _zoh(A[4:7, 4:7], B[4:7, 2:3], h)       # heading chain
    Phi[0:2, 0:2] = Ps
    Gam[0:2, 0:1] = Gs
    Phi[2:4, 2:4] = Ps
    Gam[2:4, 1:2] = Gs
    Phi[4:7, 4:7] = Ph
    Gam[4:7, 2:3] = Gh
    Phi.setflags(write=False)
    Gam.setflags(write=False)
    return Phi, Gam


@functools.lru_cache(maxsize=64)
def propagation_rows(h: float, zeta: float, w_n: float, T: float, T_f: float) -> tuple:
    """The non-zero entries of [Phi | Gamma] (:func:`discrete_matrices`) row by row over [z; w]
    (:func:`.floatmath.sparse_rows`): the propagation on Python floats, the same bits on every CPU."""
    Phi, Gam = discrete_matrices(h, zeta, w_n, T, T_f)
    return floatmath.sparse_rows(np.hstack((Phi, Gam)))


@functools.lru_cache(maxsize=64)
def heading_rows(h: float, zeta: float, w_n: float, T: float, T_f: float) -> tuple:
    """The heading chain's rows of :func:`propagation_rows` alone: [Phi_h | Gamma_h] (3 x 4) over
    [psi_f, psi_d, r_d, command] (the 3-D guidance runs depth and pitch through the same chain)."""
    Phi, Gam = discrete_matrices(h, zeta, w_n, T, T_f)
    return floatmath.sparse_rows(np.hstack((Phi[4:7, 4:7], Gam[4:7, 2:3])))


# --------------------------------------------------------------------------------------------
# Public block functions
# --------------------------------------------------------------------------------------------
def los_heading(x_k: float, y_k: float, x: float, y: float) -> float:
    """LOS commanded heading, eq. (42): atan2(y_k - y, x_k - x) [rad] in [-pi, pi] (quadrant-correct)."""
    return math.atan2(y_k - y, x_k - x)


def _unwrap_near(angle: float, ref: float) -> float:
    """``angle + 2 pi n`` with integer n chosen so the result is within pi of ``ref`` [rad].

    Equals ``ref + wrap_angle(angle - ref)`` up to rounding, but returns ``angle`` itself, bit for
    bit, when it is already within pi of ``ref`` (n = 0).
    """
    n = math.floor((ref - angle) / _TWO_PI + 0.5)
    return angle if n == 0 else angle + n * _TWO_PI


def _advance_waypoints(k: int, finished: bool, x: float, y: float, params: GuidanceParameters) -> tuple[int, bool]:
    """Apply the circle of acceptance (43) repeatedly at (x, y); return (active index, finished)."""
    if finished:
        return k, True
    wps = params.waypoints
    n = len(wps)
    r2 = params.rho0 * params.rho0
    while k < n:
        xk, yk = wps[k]
        dx = xk - x
        dy = yk - y
        if dx * dx + dy * dy <= r2:
            k += 1
        else:
            return k, False
    return n, True


def initial_guidance_state(params: GuidanceParameters, psi0: float, u0: float, v0: float,
                           x0: float, y0: float) -> np.ndarray:
    """Initial guidance state (layout :data:`GUIDANCE_STATE_NAMES`) at t_0, filters in equilibrium.

    psi0 [rad] heading, u0, v0 [m/s] body speeds, x0, y0 [m] position at t_0. Filters start at the
    vehicle's heading/speed with zero rates (no initial jump); the acceptance test (43) is applied at
    (x0, y0), so way-points already within rho0 of the start are accepted. returns shape (10,).
    """
    problems: list[str] = []
    for name, val in (("psi0", psi0), ("u0", u0), ("v0", v0), ("x0", x0), ("y0", y0)):
        check_range(name, val, problems)
    if problems:
        raise ParameterError(problems, "initial guidance state")
    k, fin = _advance_waypoints(0, False, float(x0), float(y0), params)
    psi0 = float(psi0)
    return np.array([u0, u0, v0, v0, psi0, psi0, 0.0, float(k), 1.0 if fin else 0.0, psi0], dtype=float)


def desired_from_state(state, params: GuidanceParameters) -> tuple[float, float, float, float, float, float, float]:
    """Reference signals held in a guidance state (no measurement needed).

    returns (psi_d [rad], r_d [rad/s], rdot_d [rad/s^2], u_d [m/s], udot_d [m/s^2], v_d [m/s], vdot_d [m/s^2])
    with rdot_d = w_n^2 (psi_f - psi_d) - 2 zeta w_n r_d (36), udot_d = (u_f - u_d)/T (37),
    vdot_d = (v_f - v_d)/T (38).
    """
    u_f, u_d, v_f, v_d, psi_f, psi_d, r_d = (float(s) for s in state[:_N_FILTER])
    w_n = params.w_n
    rdot_d = w_n * w_n * (psi_f - psi_d) - 2.0 * params.zeta * w_n * r_d
    return psi_d, r_d, rdot_d, u_d, (u_f - u_d) / params.T, v_d, (v_f - v_d) / params.T


def guidance_sample(state, x_m: float, y_m: float, params: GuidanceParameters) -> tuple[np.ndarray, GuidanceOutputs]:
    """Steps 1-3 of :func:`guidance_step`: way-point switching, LOS command and outputs at t_k.

    Returns the *sampled* state (way-point index, finished flag and the continuous command
    ``psi_c_hold = psi_c_cont(t_k)`` updated; filter states still at t_k) and the outputs at t_k.
    :func:`guidance_propagate` then advances the filters; the pair equals :func:`guidance_step`
    bit for bit. A co-simulation block uses the split because the step size of the propagation is
    only known at the next doStep.
    """
    x = float(x_m)
    y = float(y_m)
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ParameterError(f"measured position (x_m, y_m) = ({x_m!r}, {y_m!r}) m is not finite",
                             "guidance input")
    if len(state) != N_GUIDANCE_STATES:
        raise ParameterError(f"guidance state has length {len(state)}, expected {N_GUIDANCE_STATES} "
                             f"{GUIDANCE_STATE_NAMES}", "guidance state")
    k, fin = _advance_waypoints(int(state[7]), state[8] != 0.0, x, y, params)
    psi_f = float(state[4])
    if fin:
        psi_c_cont = _unwrap_near(float(state[9]), psi_f)  # hold the last command
        psi_c = wrap_angle(psi_c_cont)
    else:
        xk, yk = params.waypoints[k]
        psi_c = math.atan2(yk - y, xk - x)                 # (42), quadrant-correct
        psi_c_cont = _unwrap_near(psi_c, psi_f)            # within pi of psi_f: no 2 pi jump
    psi_d, r_d, rdot_d, u_d, udot_d, v_d, vdot_d = desired_from_state(state, params)
    out = GuidanceOutputs(psi_d, r_d, rdot_d, u_d, udot_d, v_d, vdot_d, k, fin, psi_c, psi_c_cont)
    sampled = np.array(state, dtype=float)
    sampled[7] = float(k)
    sampled[8] = 1.0 if fin else 0.0
    sampled[9] = psi_c_cont
    return sampled, out


def guidance_propagate(sampled, h: float, params: GuidanceParameters) -> np.ndarray:
    """Step 4 of :func:`guidance_step`: the filter chain from t_k to t_k + h, exact ZOH, with
    [u_c, v_c, psi_c_hold] held (``sampled`` from :func:`guidance_sample`)."""
    if not (h > 0.0 and math.isfinite(h)):
        raise ParameterError(f"step size h = {h!r} s is outside the allowed range (0, inf) s", "guidance step")
    rows = propagation_rows(float(h), params.zeta, params.w_n, params.T, params.T_f)
    new = np.array(sampled, dtype=float)
    z = [float(c) for c in sampled[:_N_FILTER]] + [params.u_c, params.v_c, float(sampled[9])]
    new[:_N_FILTER] = floatmath.rows_times(rows, z)     # Phi z + Gamma w, the non-zero terms in order
    return new


def guidance_step(state, x_m: float, y_m: float, h: float,
                  params: GuidanceParameters) -> tuple[np.ndarray, GuidanceOutputs]:
    """One guidance sample: outputs at t_k and the state propagated to t_{k+1} = t_k + h.

    state : ndarray shape (10,), layout :data:`GUIDANCE_STATE_NAMES`, at t_k (not modified)
    x_m, y_m : measured position at t_k [m] (earth-fixed NED)
    h : sample period [s], > 0
    returns (new_state shape (10,) at t_{k+1}, :class:`GuidanceOutputs` at t_k).
    See the module docstring for the exact sequence (acceptance, LOS, outputs, exact ZOH propagation).
    Equals ``guidance_propagate(*guidance_sample(...)[0], h)`` (the two halves).
    """
    if not (h > 0.0 and math.isfinite(h)):
        raise ParameterError(f"step size h = {h!r} s is outside the allowed range (0, inf) s", "guidance step")
    sampled, out = guidance_sample(state, x_m, y_m, params)
    return guidance_propagate(sampled, h, params), out

"""Guidance in 3-D: the LOS heading of :mod:`.guidance`, a depth reference from way-points with depth,
a pitch reference, and phi_d = 0. Section 4.3, eqs. (36)-(43), extended to diving.

Horizontal plane: exactly :func:`.guidance.guidance_step` on the (x, y) of the way-points and the
measured (x_m, y_m) -- the same LOS (42), circle of acceptance (43) on the *horizontal* distance,
pre-filters and reference models, the same never-jumping continuous heading command. Its state is
the first 10 entries of this block's state, bit for bit the 3-DOF guidance state.

Depth: the commanded depth z_c is the depth of the active way-point (the last one's after the
mission is finished). It passes a pre-filter and a reference model like (41) and (36)::

    T_f z_f' + z_f = z_c,        z_d'' + 2 zeta w_n z_d' + w_n^2 z_d = w_n^2 z_f

Pitch: a vehicle that dives along its path points its nose along it. The command is the flight-path
angle of the depth reference, ``theta_c = -atan2(z_d', u_d)`` (NED: z down, theta nose up), clipped to
+-theta_max (default 15 deg; 0 keeps the vehicle level), sampled at t_k and passed through the same
pre-filter / reference-model pair::

    T_f theta_f' + theta_f = theta_c,   theta_d'' + 2 zeta w_n theta_d' + w_n^2 theta_d = w_n^2 theta_f

Roll: phi_d = p_d = p_d' = 0 (no roll reference; the paper is silent, a torpedo hull flies level).
The paper's zeta = 1, w_n = 0.1 rad/s, T_f = 10 s are used for both new chains. Discretisation:
exact ZOH of the LTI chains with the commands held over [t_k, t_k+1), using the heading chain's
matrices of :func:`.guidance.discrete_matrices` (the same equations), so no integration error.

State layout (16): the 10 entries of :data:`.guidance.GUIDANCE_STATE_NAMES`, then
:data:`VERTICAL_STATE_NAMES` ``[z_f, z_d, zdot_d, theta_f, theta_d, thetadot_d]``.

Outputs: the 18-vector of :data:`.control6.DESIRED6_NAMES` for the mission's controlled
coordinates (u, v velocity; z, phi, theta, psi position) plus the horizontal block's outputs.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import guidance as gd
from . import floatmath
from .errors import ParameterError, check_finite, check_range

VERTICAL_STATE_NAMES = ("z_f", "z_d", "zdot_d", "theta_f", "theta_d", "thetadot_d")
VERTICAL_STATE_UNITS = ("m", "m", "m/s", "rad", "rad", "rad/s")
GUIDANCE6_STATE_NAMES = gd.GUIDANCE_STATE_NAMES + VERTICAL_STATE_NAMES
N_GUIDANCE6_STATES = len(GUIDANCE6_STATE_NAMES)
_NH = gd.N_GUIDANCE_STATES


@dataclass(frozen=True)
class Guidance6Parameters:
    """Way-points with depth and the reference-model constants of the 3-D guidance.

    waypoints : (N, 3) [x_k, y_k, z_k] in m (NED, z down), or (N, 2) for depth 0; N >= 2.
    theta_max : largest commanded pitch magnitude [rad], in [0, pi/3].
    Other fields as :class:`.guidance.GuidanceParameters` (the paper's zeta, w_n, T, T_f).
    """

    waypoints: tuple
    u_c: float
    v_c: float
    rho0: float
    theta_max: float = math.radians(15.0)
    zeta: float = 1.0
    w_n: float = 0.1
    T: float = 10.0
    T_f: float = 10.0
    horizontal: gd.GuidanceParameters = field(init=False, repr=False, compare=False)
    depths: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        problems: list[str] = []
        try:
            wp = np.array(self.waypoints, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError(f"waypoints = {self.waypoints!r} is not an (N, 3) array of real numbers",
                                 "3-D guidance parameters") from None
        if wp.ndim != 2 or wp.shape[1] not in (2, 3) or wp.shape[0] < 2:
            problems.append(f"waypoints has shape {wp.shape}, expected (N, 3) [x_k, y_k, z_k] or (N, 2), N >= 2")
        else:
            check_finite("waypoints", wp, problems)
        check_range("theta_max", self.theta_max, problems, lo=0.0, hi=math.pi / 3.0, unit="rad")
        hor = None
        if not problems:
            try:
                hor = gd.GuidanceParameters(waypoints=wp[:, :2], u_c=self.u_c, v_c=self.v_c, rho0=self.rho0,
                                            zeta=self.zeta, w_n=self.w_n, T=self.T, T_f=self.T_f)
            except ParameterError as exc:
                problems.extend(exc.problems)
        if problems:
            raise ParameterError(problems, "3-D guidance parameters")
        depths = tuple(float(z) for z in (wp[:, 2] if wp.shape[1] == 3 else np.zeros(wp.shape[0])))
        object.__setattr__(self, "waypoints", tuple(tuple(float(c) for c in row) + ((0.0,) if wp.shape[1] == 2 else ())
                                                    for row in wp))
        object.__setattr__(self, "horizontal", hor)
        object.__setattr__(self, "depths", depths)
        for name in ("u_c", "v_c", "rho0", "theta_max", "zeta", "w_n", "T", "T_f"):
            object.__setattr__(self, name, float(getattr(self, name)))


def initial_guidance6_state(params: Guidance6Parameters, psi0: float, u0: float, v0: float,
                            x0: float, y0: float, z0: float = 0.0, theta0: float = 0.0) -> np.ndarray:
    """Initial state (16,): the horizontal block's (:func:`.guidance.initial_guidance_state`) and the
    depth and pitch chains in equilibrium at the vehicle's depth z0 [m] and pitch theta0 [rad]."""
    problems: list[str] = []
    for name, val in (("z0", z0), ("theta0", theta0)):
        check_range(name, val, problems)
    if problems:
        raise ParameterError(problems, "initial 3-D guidance state")
    hor = gd.initial_guidance_state(params.horizontal, psi0, u0, v0, x0, y0)
    return np.concatenate((hor, [float(z0), float(z0), 0.0, float(theta0), float(theta0), 0.0]))


def _vertical_outputs(state, params: Guidance6Parameters):
    z_f, z_d, zd_d, th_f, th_d, thd_d = (float(s) for s in state[_NH:_NH + 6])
    w2, zw = params.w_n * params.w_n, 2.0 * params.zeta * params.w_n
    return (z_d, zd_d, w2 * (z_f - z_d) - zw * zd_d, th_d, thd_d, w2 * (th_f - th_d) - zw * thd_d)


def desired6(state, hout: gd.GuidanceOutputs, params: Guidance6Parameters) -> np.ndarray:
    """The 18 desired values (:data:`.control6.DESIRED6_NAMES`) at t_k from the state and the
    horizontal outputs: pos_d = [0, 0, z_d, 0, theta_d, psi_d], rate_d = [u_d, v_d, z_d', 0,
    theta_d', r_d], acc_d = [u_d', v_d', z_d'', 0, theta_d'', r_d']."""
    z_d, zd, zdd, th, thd, thdd = _vertical_outputs(state, params)
    return np.array([0.0, 0.0, z_d, 0.0, th, hout.psi_d,
                     hout.u_d, hout.v_d, zd, 0.0, thd, hout.r_d,
                     hout.udot_d, hout.vdot_d, zdd, 0.0, thdd, hout.rdot_d])


def vertical_commands(sampled, params: Guidance6Parameters) -> tuple[float, float]:
    """(z_c [m], theta_c [rad]) held over [t_k, t_k+1): the active way-point's depth (the last one's once
    finished) and the clipped flight-path angle -atan2(z_d', u_d) of the filter state at t_k.
    ``sampled``: the state after the way-point switching at t_k (:func:`guidance6_sample`)."""
    k = min(int(sampled[7]), len(params.depths) - 1)
    if params.theta_max == 0.0:
        return params.depths[k], 0.0
    u_d = float(sampled[1])
    theta_c = -math.atan2(float(sampled[_NH + 2]), u_d)
    return params.depths[k], max(-params.theta_max, min(params.theta_max, theta_c))


def guidance6_sample(state, x_m: float, y_m: float, params: Guidance6Parameters):
    """Way-point switching, LOS at t_k; returns (sampled state, horizontal outputs, desired (18,)).
    The filters are still at t_k; :func:`guidance6_propagate` advances them (the pair equals
    :func:`guidance6_step`, the split a co-simulation block needs: h is known only at the next doStep)."""
    st = np.asarray(state, dtype=float)
    if st.shape != (N_GUIDANCE6_STATES,):
        raise ParameterError(f"3-D guidance state has shape {st.shape}, expected ({N_GUIDANCE6_STATES},) "
                             f"{GUIDANCE6_STATE_NAMES}", "3-D guidance state")
    hs, hout = gd.guidance_sample(st[:_NH], x_m, y_m, params.horizontal)
    sampled = np.concatenate((hs, st[_NH:]))
    return sampled, hout, desired6(st, hout, params)


def guidance6_propagate(sampled, h: float, params: Guidance6Parameters) -> np.ndarray:
    """Filters from t_k to t_k + h (exact ZOH) with the commands of :func:`vertical_commands` held."""
    new = np.array(sampled, dtype=float)
    new[:_NH] = gd.guidance_propagate(sampled[:_NH], h, params.horizontal)
    rows = gd.heading_rows(float(h), params.zeta, params.w_n, params.T, params.T_f)
    z_c, theta_c = vertical_commands(sampled, params)
    for at, cmd in ((_NH, z_c), (_NH + 3, theta_c)):   # the heading chain (41)/(36): the same equations
        new[at:at + 3] = floatmath.rows_times(rows, [float(c) for c in sampled[at:at + 3]] + [float(cmd)])
    return new


def guidance6_step(state, x_m: float, y_m: float, h: float, params: Guidance6Parameters):
    """One 3-D guidance sample: (state at t_k+1, horizontal outputs at t_k, desired (18,) at t_k).

    state : (16,) at t_k (not modified); x_m, y_m : measured horizontal position [m]; h > 0 [s].
    """
    sampled, hout, des = guidance6_sample(state, x_m, y_m, params)
    return guidance6_propagate(sampled, h, params), hout, des

"""The delay margin of the closed loop predicted from its linearisation: the theory the HIL study sets
beside its measurements (``auv-cosim hil-study``, :mod:`.hil`).

The loop is linearised about straight cruise at the mission's commanded speed (u = u_c, v = v_c, r = 0,
psi = psi_d = 0, every desired derivative zero) with the law's gains and its parameter estimate (theta for
the perfect-model cases, theta^(0) for the adaptive ones, held: adaptation at Gamma = 100 is far slower than
the loop), both by central differences of the project's own functions:

* plant (``models/plant.py: vehicle_rhs``) in the states xi = [psi, u, v, r]:  xi' = A xi + B tau;
* controller (``models/controllers.py: controller_step``) in its measured inputs:  tau_k = K xi_k.

The controller samples at h and holds tau over the step (zero-order hold), so the plant is discretised
exactly with the hold: Phi = e^{A h}, Gamma_d = int_0^h e^{A s} ds B. An extra transport delay of d steps
on the controller -> plant link makes the loop xi_{k+1} = Phi xi_k + Gamma_d K xi_{k-d}.

Two predictions, both from that discrete loop:

* **per loop** (yaw: tau_N, surge: tau_X), loop at a time with the other loops closed: the open loop
  L(z) = -K_i (zI - Phi - Gamma_{d,-i} K_{-i})^{-1} Gamma_{d,i}; its gain crossover omega_c (|L| = 1 on
  z = e^{j omega h}), phase margin PM, and delay margin PM / omega_c (s), PM / (omega_c h) steps. An integer
  delay d adds the phase lag d omega h, so that loop alone loses stability once d >= PM / (omega_c h).
* **all channels delayed together** (what the link does): the smallest d whose delayed loop has a pole on
  or outside the unit circle (:func:`failing_delay`).

Not in the linearisation: the guidance's LOS loop through the positions and its reference model (slow,
omega_n = 0.1 rad/s), the adaptation, the turns, the noise, the quadratic drag away from cruise.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from auvcosim.models import controllers as ctl
from auvcosim.models.plant import vehicle_rhs

#: the controlled channels of tau, by loop name
CHANNELS = {"surge": 0, "sway": 1, "yaw": 2}
#: xi = [psi, u, v, r]: where each sits in the plant's state [x, y, psi, u, v, r]
_XI = (2, 3, 4, 5)


@dataclass(frozen=True)
class LinearLoop:
    """The sampled loop: xi_{k+1} = phi xi_k + gamma tau, tau_k = K xi_k, step h [s]."""

    phi: np.ndarray     # (n, n)
    gamma: np.ndarray   # (n, m)
    K: np.ndarray       # (m, n)
    h: float


@dataclass(frozen=True)
class Margin:
    """The margins of one loop: phase margin [rad], crossover [rad/s], delay margin [s] and [steps]
    (inf when the loop gain never reaches 1)."""

    phase_margin: float
    crossover: float
    delay_s: float
    delay_steps: float

    @property
    def failing_delay(self) -> int:
        """The smallest whole number of steps of extra delay at which this loop alone is unstable."""
        return math.ceil(self.delay_steps - 1e-9) if math.isfinite(self.delay_steps) else -1


def zoh(A, B, h: float) -> tuple[np.ndarray, np.ndarray]:
    """(Phi, Gamma_d) of x' = A x + B u with u held over each step h (exact, one matrix exponential)."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    from scipy.linalg import expm   # here: a HIL study's workers import this module but run no analysis

    E = expm(M * h)
    return E[:n, :n], E[:n, n:]


def plant_jacobians(params, u0: float, v0: float, eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the 3-DOF plant about [psi, u, v, r] = [0, u0, v0, 0] (central differences; the plant is
    affine in tau, so B does not depend on tau)."""
    x0, tau0 = np.array([0.0, 0.0, 0.0, u0, v0, 0.0]), np.zeros(3)

    def f(x, tau):
        return vehicle_rhs(0.0, x, tau, params)[list(_XI)]

    A = np.zeros((4, 4))
    for j, i in enumerate(_XI):
        dx = np.zeros(6)
        dx[i] = eps
        A[:, j] = (f(x0 + dx, tau0) - f(x0 - dx, tau0)) / (2 * eps)
    B = np.zeros((4, 3))
    for j in range(3):
        scale = 1.0e3                      # tau in N: a step of 1e-3 N
        dt = np.zeros(3)
        dt[j] = eps * scale
        B[:, j] = (f(x0, tau0 + dt) - f(x0, tau0 - dt)) / (2 * eps * scale)
    return A, B


def controller_gain(cfg: ctl.ControllerConfig, theta_hat, u0: float, v0: float, h: float,
                    eps: float = 1e-6) -> np.ndarray:
    """K = d tau / d [psi, u, v, r] of ``controller_step`` at cruise with the desired state equal to it."""
    desired = (0.0, 0.0, 0.0, u0, 0.0, v0, 0.0)          # psi_d, r_d, rdot_d, u_d, udot_d, v_d, vdot_d
    base = np.array([0.0, u0, v0, 0.0])                   # measured psi, u, v, r (MEASURED_NAMES order)
    K = np.zeros((3, 4))
    for j in range(4):
        d = np.zeros(4)
        d[j] = eps
        tp = ctl.controller_step(theta_hat, desired, base + d, h, cfg)[1]
        tm = ctl.controller_step(theta_hat, desired, base - d, h, cfg)[1]
        K[:, j] = (tp - tm) / (2 * eps)
    # MEASURED_NAMES is (psi, u, v, r): the same order as xi
    return K


def mission_loop(mission) -> LinearLoop:
    """The sampled linear loop of a mission (``orchestrator/auv/closed_loop.MissionConfig``): its vehicle,
    law, gains and theta^(0), at its commanded u_c, v_c and step."""
    A, B = plant_jacobians(mission.vehicle(), mission.u_c, mission.v_c)
    phi, gamma = zoh(A, B, mission.step)
    K = controller_gain(mission.controller, mission.initial_theta(), mission.u_c, mission.v_c, mission.step)
    return LinearLoop(phi, gamma, K, mission.step)


def open_loop(loop: LinearLoop, channel: int):
    """L(z) of one channel with the others closed: a function of z (negative-feedback convention:
    the closed loop is 1 + L = 0)."""
    others = [c for c in range(loop.K.shape[0]) if c != channel]
    closed = loop.phi + loop.gamma[:, others] @ loop.K[others, :]
    b, k = loop.gamma[:, channel], loop.K[channel, :]
    n = closed.shape[0]

    def L(z: complex) -> complex:
        return complex(-k @ np.linalg.solve(z * np.eye(n) - closed, b))
    return L


def loop_margin(loop: LinearLoop, channel: int, points: int = 4000) -> Margin:
    """The most critical crossover of ``channel``'s loop (the smallest delay margin over all gain
    crossovers in 0 < omega h < pi)."""
    from scipy.optimize import brentq

    L = open_loop(loop, channel)
    h = loop.h
    theta = np.geomspace(1e-5, math.pi, points)
    mag = np.array([abs(L(complex(math.cos(t), math.sin(t)))) for t in theta]) - 1.0
    best = Margin(math.inf, math.nan, math.inf, math.inf)
    for i in np.flatnonzero(np.sign(mag[:-1]) != np.sign(mag[1:])):
        tc = brentq(lambda t: abs(L(complex(math.cos(t), math.sin(t)))) - 1.0, theta[i], theta[i + 1], xtol=1e-14)
        phase = np.angle(L(complex(math.cos(tc), math.sin(tc))))
        pm = (math.pi + phase) % (2 * math.pi)          # the lag that brings L to -1
        steps = pm / tc
        if steps < best.delay_steps:
            best = Margin(pm, tc / h, steps * h, steps)
    return best


def delayed_poles(loop: LinearLoop, d: int) -> np.ndarray:
    """The poles of the loop with d extra steps of delay on every channel of tau."""
    n, m = loop.gamma.shape
    if d == 0:
        return np.linalg.eigvals(loop.phi + loop.gamma @ loop.K)
    size = n + d * m                  # state [xi_k, tau_{k-1}, ..., tau_{k-d}]
    F = np.zeros((size, size))
    F[:n, :n] = loop.phi
    F[:n, n + (d - 1) * m:] = loop.gamma
    F[n:n + m, :n] = loop.K
    for j in range(1, d):
        F[n + j * m:n + (j + 1) * m, n + (j - 1) * m:n + j * m] = np.eye(m)
    return np.linalg.eigvals(F)


def failing_delay(loop: LinearLoop, max_delay: int = 100) -> int:
    """The smallest extra delay d (steps, on every channel) at which the linear loop has a pole with
    |z| >= 1; -1 if none up to ``max_delay`` (the loop without extra delay counts: 0 if it is unstable)."""
    for d in range(max_delay + 1):
        if np.max(np.abs(delayed_poles(loop, d))) >= 1.0 - 1e-9:
            return d
    return -1

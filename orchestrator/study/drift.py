"""Parameter drift of the ASB and DCAL update laws under bounded measurement noise (paper sec. 4.3.2).

The question (issue claims 2-3): with the noise (50)-(54), why do ASB's theta^3 = Iz - N_rdot and
theta^6 = -N_r drift while DCAL's estimates stay bounded, and how fast?

Derivation
----------
Noise model (:mod:`auvcosim.models.sensors`): at every 0.5 s sample k each measured channel is
``m = truth + eta``, eta independent across channels and samples, uniform on [-b, b]:
``E[eta] = 0``, ``E[eta^2] = b^2 / 3``. eta_k is independent of the true state at t_k (the true state
depends only on eta_0 .. eta_{k-1}). Write true errors ``r~ = r - r_d``, ``psi~ = psi - psi_d`` and
measured ones ``r~_m = r~ + eta_r``, ``psi~_m = psi~ + eta_psi``.

ASB, eq. (48) discretised by forward Euler at h = 0.5 s (:mod:`auvcosim.models.controllers`)::

    theta^_{k+1} = theta^_k - h Gamma Y_k^T s_k,   s3 = r~_m + lambda psi~_m
    Y row 3 = [-v1 r2, v2 r1, rdot_r3, 0, 0, r_r3, 0, r2]
    r_r3 = r_d - lambda psi~_m,  rdot_r3 = rdot_d - lambda r~_m,  (v1, v2) = measured (u, v)

theta3 appears only in row 3, column 3, and theta6 only in row 3, column 6, so

    theta^3' = -Gamma3 (rdot_d - lambda r~_m)(r~_m + lambda psi~_m)
    theta^6' = -Gamma6 (r_d - lambda psi~_m)(r~_m + lambda psi~_m)

Taking expectations at one sample, every product that contains a single eta or two different etas
has zero mean; only the squares survive:

    E[theta^3'] = -Gamma3 E[rdot_d s3] + Gamma3 lambda (E[r~^2] + lambda E[r~ psi~] + b_r^2 / 3)
    E[theta^6'] = -Gamma6 E[r_d s3]    + Gamma6 lambda (E[psi~ r~] + lambda E[psi~^2] + lambda b_psi^2 / 3)

The direct noise-product terms are ``Gamma3 lambda b_r^2 / 3`` and ``Gamma6 lambda^2 b_psi^2 / 3`` (the
paper's "psi_m^2 is integrated up"); both are positive, so theta^3 and theta^6 drift *upwards*.
The second-moment terms E[r~^2], E[psi~^2], E[r~ psi~] are the *closed-loop* part: the noise moves the
true vehicle (through K_D s and, for ASB, through the noisy regressor Y(., ., nu_m) theta^), which
adds variance of the same sign. With the discrete Euler update the mean increment per step is
``h * Gamma * E[...]``, so the mean rate per second is ``Gamma * E[...]`` -- h cancels.

On straight legs r_d = rdot_d = 0, so columns 3 and 6 of Y vanish apart from the noise: nothing
restores theta^3, theta^6 (a wrong theta^3 or theta^6 produces no torque error there), and the
estimates random-walk with the positive mean rate above -- drift. The other parameters have no
noise-product mean except theta4 (-X_u|u|): ``E[-Gamma4 |u_m| u_d u~_m] = -Gamma4 |u_d| b_u^2 / 3``
(for |u| > b_u), but its column |u| u_d is never zero at cruise, so a wrong theta^4 produces a surge
error that pulls it back: a bias, not a drift.

DCAL, eq. (49): ``theta^' = -Gamma Y_d^T s`` with ``Y_d = Y(v_d', v_d, v_d)`` built from the
*desired* states only. Y_d contains no measurement, so the rate is linear in the noise,
``E[theta^'] = -Gamma Y_d^T E[s]``, and no product of noise terms appears: the expected noise-driven
rate is zero (the mean error E[s], and hence the adaptation, is the same as without noise to first
order).

Prediction
----------
:func:`predicted_drift_rate` evaluates the formula on the straight-line cruise (r_d = rdot_d = 0,
u_d = u0, v_d = 0), where it is exact given the stationary second moments of the true errors. Those
come from the closed loop linearised *numerically* around the cruise equilibrium (the actual
plant integrator and controller step of :mod:`auvcosim.models`, theta^ = theta), with the noise as
input: ``z_{k+1} = A z_k + B eta_k``, ``P = A P A^T + B Sigma B^T`` (discrete Lyapunov),
Sigma = diag(b^2 / 3). The mean rate is then ``g(w0) + 1/2 tr(H W)`` with g = -Gamma Y^T s as a
function of w = (true state, noise), H its Hessian (exact for the quadratic g of theta3, theta6)
and W = blockdiag(P, Sigma). :func:`noise_product_rate` gives the closed-form direct terms alone.

Measurement
-----------
:func:`measure_drift_rate` runs the in-process mission over several noise seeds and returns the mean
slope of theta^ after a settling time, with its standard error across seeds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from auvcosim.models import controllers as ctl
from auvcosim.models import sensors as sn
from auvcosim.models.integration import IntegratorConfig, integrate_step
from auvcosim.models.params import NPSAUVParameters
from auvcosim.models.params import parameter_set as ps
from auvcosim.models.plant import vehicle_rhs
from auvcosim.orchestrator.auv.closed_loop import run_closed_loop
from auvcosim.orchestrator.auv.mission import MissionConfig

#: Order of the linearised true state z and of the noise eta (same channels).
LINEAR_STATE_NAMES = ("psi", "u", "v", "r")


@dataclass(frozen=True)
class NoiseBounds:
    """Bounds b of the uniform noise on the four controller inputs (|eta| <= b), SI units."""

    psi: float = math.radians(1.0)   # [rad], eq. (50)
    u: float = 0.1                   # [m/s], eq. (51)
    v: float = 0.1                   # [m/s], eq. (52)
    r: float = math.radians(0.1)     # [rad/s], sec. 4.3.2

    @classmethod
    def from_sensors(cls, cfg: sn.SensorConfig) -> "NoiseBounds":
        on = cfg.noise_enabled
        return cls(psi=cfg.bound_psi * (on and cfg.enable_psi), u=cfg.bound_u * (on and cfg.enable_u),
                   v=cfg.bound_v * (on and cfg.enable_v), r=cfg.bound_r * (on and cfg.enable_r))

    def sensors(self, seed: int = 0) -> sn.SensorConfig:
        """The matching sensor configuration (no position or accelerometer noise)."""
        return sn.SensorConfig(bound_psi=self.psi, bound_u=self.u, bound_v=self.v, bound_r=self.r, seed=seed)

    @property
    def variance(self) -> np.ndarray:
        """Sigma = diag(b^2 / 3), order (psi, u, v, r)."""
        return np.array([self.psi, self.u, self.v, self.r]) ** 2 / 3.0


def noise_product_rate(bounds: NoiseBounds, cfg: ctl.ControllerConfig, u_d: float = 1.0) -> np.ndarray:
    """Closed-form direct noise-product part of the mean rate of theta^ (shape (8,), SI units/s).

    ASB: theta3 ``+Gamma3 lambda b_r^2/3``, theta6 ``+Gamma6 lambda^2 b_psi^2/3``, theta4
    ``-Gamma4 |u_d| b_u^2/3`` (valid for |u| > b_u); all others 0. DCAL: zero (Y_d has no measurement).
    """
    rate = np.zeros(8)
    if not cfg.adaptive or cfg.law is ctl.ControlLaw.DCAL:
        return rate
    gam = cfg.array("Gamma")
    lam = cfg.array("Lambda")[2]
    var = bounds.variance
    rate[2] = gam[2] * lam * var[3]
    rate[5] = gam[5] * lam * lam * var[0]
    rate[3] = -gam[3] * abs(u_d) * var[1]
    return rate


def _cruise(u0: float):
    desired = (0.0, 0.0, 0.0, float(u0), 0.0, 0.0, 0.0)   # psi_d, r_d, rdot_d, u_d, udot_d, v_d, vdot_d
    z0 = np.array([0.0, float(u0), 0.0, 0.0])           # psi, u, v, r
    return desired, z0


def _closed_loop_map(z, eta, desired, theta, p, cfg, h, integrator):
    """One 2 Hz step of the true state z = (psi, u, v, r) with noise eta on the measurement."""
    meas = z + eta
    _, tau, _ = ctl.controller_step(theta, desired, tuple(meas), h, cfg)
    x = np.array([0.0, 0.0, z[0], z[1], z[2], z[3]])
    x1 = integrate_step(vehicle_rhs, 0.0, x, h, tau, p, integrator)
    return x1[2:6]


def _update_rate(w, desired, theta, cfg, h):
    """g(w) = Gamma * (-Y^T s) with w = (true z, eta): the Euler update divided by h."""
    meas = w[:4] + w[4:]
    theta_next, _, _ = ctl.controller_step(theta, desired, tuple(meas), h, cfg)
    return (theta_next - theta) / h


@dataclass(frozen=True)
class DriftPrediction:
    rate: np.ndarray      # (8,) predicted mean rate of theta^ [SI units / s] = direct + induced
    direct: np.ndarray    # (8,) from the products of noise terms, 1/2 tr(H_eta,eta Sigma)
    induced: np.ndarray   # (8,) from the noise-driven true-error moments, 1/2 tr(H_zz P)
    P: np.ndarray         # (4, 4) stationary covariance of the true (psi, u, v, r) errors
    A: np.ndarray         # (4, 4) linearised closed-loop transition
    B: np.ndarray         # (4, 4) noise input matrix


def predicted_drift_rate(p: NPSAUVParameters, cfg: ctl.ControllerConfig, bounds: NoiseBounds,
                         u0: float = 1.0, h: float = 0.5,
                         integrator: IntegratorConfig = IntegratorConfig()) -> DriftPrediction:
    """Predicted mean noise-driven rate of theta^ on a straight-line cruise at u0 [m/s] (module doc).

    The loop is linearised around the equilibrium theta^ = theta (the slow drift of theta^ is
    neglected while P is computed). Requires the linearised loop to be stable.
    """
    if not cfg.adaptive:
        z = np.zeros(8)
        return DriftPrediction(z, z, z, np.zeros((4, 4)), np.eye(4), np.zeros((4, 4)))
    desired, z0 = _cruise(u0)
    theta = np.array(p.theta)
    pred = predict_noise_drift(lambda z, eta: _closed_loop_map(z, eta, desired, theta, p, cfg, h, integrator),
                               lambda w: _update_rate(w, desired, theta, cfg, h), z0, np.diag(bounds.variance),
                               f"linearised closed loop at u0 = {u0} m/s")
    return DriftPrediction(pred.rate, pred.direct, pred.induced, pred.P, pred.A, pred.B)


@dataclass(frozen=True)
class NoiseDrift:
    """What :func:`predict_noise_drift` finds (shapes for m loop states and n parameters)."""

    rate: np.ndarray      # (n,) g(w0) + direct + induced [SI units / s]
    direct: np.ndarray    # (n,) 1/2 tr(H_eta,eta Sigma)
    induced: np.ndarray   # (n,) 1/2 tr(H_zz P)
    P: np.ndarray         # (m, m) stationary covariance of the true errors
    A: np.ndarray         # (m, m) linearised closed-loop transition
    B: np.ndarray         # (m, m) noise input matrix
    rho: float            # spectral radius of A


def predict_noise_drift(step, rate, z0, Sigma, what: str, skip_silent: bool = False) -> NoiseDrift:
    """The predicted mean noise-driven rate of theta^ of a sampled loop linearised at an equilibrium (the
    module docstring's method, for any DOF set).

    step(z, eta) -> z+ : the true loop errors (m,) one sample later, with the measurement noise eta (m,)
    rate(w) -> (n,)    : the update law's rate of theta^ at w = (z, eta) (2m,)
    z0 : (m,) the equilibrium; Sigma : (m, m) the noise covariance (diagonal);
    what : the loop, named in the error when the linearisation is unstable (ValueError);
    skip_silent : leave out of the Hessian the noise entries of zero variance (they cannot contribute).

    A, B by central differences (1e-6), P = the discrete Lyapunov solution of (A, B Sigma B^T), the Hessian
    of the rate by central second differences (1e-3; the rate is polynomial: exact up to rounding).
    """
    m = len(z0)
    eps = 1e-6
    A = np.zeros((m, m))
    B = np.zeros((m, m))
    zero = np.zeros(m)
    for j in range(m):
        d = np.zeros(m)
        d[j] = eps
        A[:, j] = (step(z0 + d, zero) - step(z0 - d, zero)) / (2 * eps)
        B[:, j] = (step(z0, d) - step(z0, -d)) / (2 * eps)
    rho = max(abs(np.linalg.eigvals(A)))
    if not rho < 1.0:
        raise ValueError(f"{what} is unstable (spectral radius {rho:.4f})")
    from scipy.linalg import solve_discrete_lyapunov   # here: the reproduction's workers need no scipy

    P = solve_discrete_lyapunov(A, B @ Sigma @ B.T)
    w0 = np.concatenate([z0, zero])
    h2 = 1e-3
    active = [i for i in range(2 * m) if not skip_silent or i < m or Sigma[i - m, i - m] > 0.0]
    g0 = rate(w0)
    H = np.zeros((g0.shape[0], 2 * m, 2 * m))
    for a_i, i in enumerate(active):
        for j in active[a_i:]:
            ei = np.zeros(2 * m)
            ej = np.zeros(2 * m)
            ei[i] = h2
            ej[j] = h2
            hij = (rate(w0 + ei + ej) - rate(w0 + ei - ej) - rate(w0 - ei + ej) + rate(w0 - ei - ej)) / (4 * h2 * h2)
            H[:, i, j] = hij
            H[:, j, i] = hij
    direct = 0.5 * np.einsum("kij,ij->k", H[:, m:, m:], Sigma)
    induced = 0.5 * np.einsum("kij,ij->k", H[:, :m, :m], P)
    return NoiseDrift(g0 + direct + induced, direct, induced, P, A, B, float(rho))


def mean_and_error(rates) -> tuple[np.ndarray, np.ndarray]:
    """The mean over seeds of per-seed rates (n_seeds, n) and its standard error (std / sqrt(n_seeds),
    inf for one seed)."""
    rates = np.asarray(rates)
    se = rates.std(axis=0, ddof=1) / math.sqrt(len(rates)) if len(rates) > 1 else np.full(rates.shape[1], np.inf)
    return rates.mean(axis=0), se


@dataclass(frozen=True)
class DriftMeasurement:
    rate: np.ndarray        # (8,) mean over seeds of the slope of theta^ after the settling time [SI/s]
    std_error: np.ndarray   # (8,) standard error of that mean (std across seeds / sqrt(n))
    per_seed: np.ndarray    # (n_seeds, 8)
    error_moments: dict     # mean over seeds of E[psi~^2], E[r~^2], E[psi~ r~] (true, after settling)


def measure_drift_rate(mission: MissionConfig, seeds=range(8), settle: float = 40.0,
                       subtract_noise_free: bool = False) -> DriftMeasurement:
    """Measured mean rate of theta^ [SI units/s] over noise seeds of ``mission.sensors``.

    The slope of each seed is (theta^(T) - theta^(settle)) / (T - settle). With
    ``subtract_noise_free`` the slope of the same mission without noise is subtracted, which leaves
    the noise-driven part on missions whose signals also adapt theta^ (turns).
    """
    k0 = int(round(settle / mission.step))
    base = None
    if subtract_noise_free:
        clean = run_closed_loop(replace(mission, sensors=replace(mission.sensors, noise_enabled=False)))
        base = _slope(clean, k0, mission.step)
    rates, moments = [], []
    for seed in seeds:
        res = run_closed_loop(replace(mission, sensors=replace(mission.sensors, seed=int(seed))))
        slope = _slope(res, k0, mission.step)
        rates.append(slope - base if base is not None else slope)
        pe = np.angle(np.exp(1j * (res["psi"][k0:] - res["psi_d"][k0:])))
        re = res["r"][k0:] - res["r_d"][k0:]
        moments.append((np.mean(pe * pe), np.mean(re * re), np.mean(pe * re)))
    rates = np.array(rates)
    mean, se = mean_and_error(rates)
    m = np.mean(moments, axis=0)
    return DriftMeasurement(mean, se, rates,
                            {"psi2": float(m[0]), "r2": float(m[1]), "psi_r": float(m[2])})


def _slope(res, k0: int, h: float) -> np.ndarray:
    th = np.column_stack([res[name] for name in ctl.STATE_NAMES])
    n = th.shape[0] - 1
    return (th[n] - th[k0]) / ((n - k0) * h)


def cruise_mission(parameter_set: str = "paper", u0: float = 1.0, bounds: NoiseBounds = NoiseBounds(),
                   controller: ctl.ControllerConfig = ctl.ControllerConfig(), duration: float = 200.0,
                   ) -> MissionConfig:
    """Straight-line cruise north at u0 towards a way-point 100 km away, adaptive estimate starting at
    the true theta: the configuration :func:`predicted_drift_rate` describes."""

    return MissionConfig(parameter_set=parameter_set, controller=controller,
                         theta0=tuple(ps(parameter_set).theta), waypoints=((0.0, 0.0), (1.0e5, 0.0)),
                         u_c=u0, v_c=0.0, rho0=10.0, initial_state=(0.0, 0.0, 0.0, u0, 0.0, 0.0),
                         sensors=bounds.sensors(), duration=duration)

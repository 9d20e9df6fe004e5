"""Parameter drift of the 6-DOF ASB and DCAL update laws under bounded measurement noise.

The 3-DOF study (:mod:`.drift`) carried to six degrees of freedom. The update law (31) / (35),
discretised by forward Euler, is ``theta^_{k+1} = theta^_k + h g(w_k)`` with
``g = -Gamma Y^T T^-1 s`` a function of w = (true state, measurement noise). Its mean over the noise
is, to second order around a noise-free equilibrium w0,

    E[g] = g(w0) + 1/2 tr(H_etaeta Sigma) + 1/2 tr(H_zz P)

with Sigma = diag(b^2 / 3) the noise covariance (uniform noise, :mod:`auvcosim.models.sensors6`), P the
stationary covariance of the true errors that the noise drives through the closed loop (discrete
Lyapunov equation of the loop linearised numerically: the actual plant integrator and controller
step), and H the Hessian of g. The first trace is the *direct* part (products of two noise terms of
the same channel -- only ASB has them: its regressor takes the measured nu, and nu_r, nu_r' carry the
measured pose errors; DCAL's regressor sees desired states only, so its direct part is zero); the
second is the *induced* part. A parameter drifts when this mean rate is not zero where the
regressor's column for it vanishes without noise, so nothing pulls the estimate back.

:func:`predicted_drift_rate6` evaluates this on a straight, level cruise at u0 and depth z0 (the
desired state constant, theta^ = theta); :func:`measure_drift_rate6` measures the mean slope of
theta^ over noise seeds on the same cruise, in-process.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from auvcosim.models import control6 as c6
from auvcosim.models import sensors6 as s6
from auvcosim.models.integration import integrate_step
from auvcosim.models.npsauv6 import plant6_functions
from auvcosim.orchestrator.auv.closed_loop import run_closed_loop
from auvcosim.orchestrator.auv.mission import Mission6Config
from auvcosim.orchestrator.study.drift import mean_and_error, predict_noise_drift

#: The true-state components of the linearised loop and the measured channels whose noise drives it:
#: z, phi, theta, psi, u, v, w, p, q, r (x, y do not enter the loop on a cruise with constant desired state).
LOOP_STATE = (2, 3, 4, 5, 6, 7, 8, 9, 10, 11)
LOOP_NAMES = ("z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")


def noise_variance(sensors: s6.Sensor6Config) -> np.ndarray:
    """Variance b^2/3 of the noise on the channels of :data:`LOOP_NAMES` (the enabled bounds)."""
    g3, ga = sensors.planar.noise_gain, sensors.added_gain
    # planar channels: x, y, psi, u, v, r, ax, ay, az; added: z, phi, theta, w, p, q
    b = np.array([ga[0], ga[1], ga[2], g3[2], g3[3], g3[4], ga[3], ga[4], ga[5], g3[5]])
    return b * b / 3.0


def _cruise_desired(u0: float, z0: float) -> np.ndarray:
    d = np.zeros(18)
    d[2] = z0
    d[6] = u0
    return d


@dataclass(frozen=True)
class DriftPrediction6:
    rate: np.ndarray      # (n,) predicted mean rate of theta^ [SI / s] = g(w0) + direct + induced
    direct: np.ndarray    # (n,)
    induced: np.ndarray   # (n,)
    P: np.ndarray         # (10, 10) stationary covariance of the true errors
    spectral_radius: float


def _step_true(zvec, eta, x_full, d, theta, cfg: Mission6Config, rhs, pp):
    x = np.array(x_full)
    x[list(LOOP_STATE)] = zvec
    meas = zvec + eta
    eta_m = np.array([x[0], x[1], meas[0], meas[1], meas[2], meas[3]])
    nu_m = meas[4:10]
    _, tau, _ = c6.controller6_step(theta, d, eta_m, nu_m, cfg.step, cfg.controller, cfg.vehicle_params,
                                    cfg.structure)
    x1 = integrate_step(rhs, 0.0, x, cfg.step, tau, pp, cfg.integrator)
    return x1[list(LOOP_STATE)]


def _rate(w, x_full, d, theta, cfg: Mission6Config):
    zvec, eta = w[:10], w[10:]
    meas = zvec + eta
    eta_m = np.array([x_full[0], x_full[1], meas[0], meas[1], meas[2], meas[3]])
    nxt, _, _ = c6.controller6_step(theta, d, eta_m, meas[4:10], cfg.step, cfg.controller, cfg.vehicle_params,
                                    cfg.structure)
    return (nxt - theta) / cfg.step


def cruise_equilibrium(cfg: Mission6Config, u0: float = 1.0, z0: float = 10.0, settle: float = 300.0) -> np.ndarray:
    """The true state (12,) of the noise-free cruise after ``settle`` s, theta^ = theta (fixed): the
    equilibrium of the linearisation (small residual pitch/heave from the restoring and Munk terms)."""
    m = replace(cruise_mission6(cfg, u0, z0, duration=settle), sensors=s6.Sensor6Config())
    m = replace(m, controller=replace(m.controller, adaptive=False))
    res = run_closed_loop(m)
    return np.array([res[n][-1] for n in s6.TRUTH6_NAMES[:12]])


def predicted_drift_rate6(cfg: Mission6Config, u0: float = 1.0, z0: float = 10.0,
                          settle: float = 300.0) -> DriftPrediction6:
    """Predicted mean noise-driven rate of theta^ on the cruise (module docstring). ``cfg`` gives the
    controller, the parameter set, the plant and the sensors' bounds; ``settle`` [s] the noise-free run
    that finds the equilibrium."""
    rhs, _, pp = plant6_functions(cfg.plant, cfg.parameter_set)
    theta = np.array(cfg.true_theta())
    d = _cruise_desired(u0, z0)
    x0 = cruise_equilibrium(cfg, u0, z0, settle)
    z0v = x0[list(LOOP_STATE)]
    pred = predict_noise_drift(lambda z, eta: _step_true(z, eta, x0, d, theta, cfg, rhs, pp),
                               lambda w: _rate(w, x0, d, theta, cfg), z0v, np.diag(noise_variance(cfg.sensors)),
                               f"linearised 6-DOF loop at u0 = {u0} m/s", skip_silent=True)
    return DriftPrediction6(pred.rate, pred.direct, pred.induced, pred.P, pred.rho)


@dataclass(frozen=True)
class DriftMeasurement6:
    rate: np.ndarray        # (n,) mean over seeds of the slope of theta^ after the settling time [SI / s]
    std_error: np.ndarray   # (n,)
    per_seed: np.ndarray    # (n_seeds, n)


def measure_drift_rate6(mission: Mission6Config, seeds=range(6), settle: float = 40.0,
                        subtract_noise_free: bool = True) -> DriftMeasurement6:
    """Mean slope of theta^ over noise seeds (the noise-free slope subtracted), in-process."""
    k0 = int(round(settle / mission.step))
    names = [f"theta_hat{i + 1}" for i in range(mission.structure.size)]

    def slope(res):
        th = np.column_stack([res[n] for n in names])
        return (th[-1] - th[k0]) / ((th.shape[0] - 1 - k0) * mission.step)

    base = 0.0
    if subtract_noise_free:
        planar = replace(mission.sensors.planar, noise_enabled=False)
        base = slope(run_closed_loop(replace(mission, sensors=replace(mission.sensors, planar=planar))))
    rates = []
    for seed in seeds:
        planar = replace(mission.sensors.planar, seed=int(seed))
        rates.append(slope(run_closed_loop(replace(mission, sensors=replace(mission.sensors, planar=planar)))) - base)
    rates = np.array(rates)
    mean, se = mean_and_error(rates)
    return DriftMeasurement6(mean, se, rates)


def cruise_mission6(base: Mission6Config, u0: float = 1.0, z0: float = 10.0, duration: float = 200.0) -> Mission6Config:
    """Straight, level cruise north at u0 [m/s] and depth z0 [m] towards a way-point 100 km away, starting
    on the path at the cruise state with theta^(0) = theta: the configuration of the prediction."""
    x0 = [0.0] * 12
    x0[2], x0[6] = z0, u0
    return replace(base, theta0=tuple(base.true_theta()), waypoints=((0.0, 0.0, z0), (1.0e5, 0.0, z0)), u_c=u0,
                   v_c=0.0, initial_state=tuple(x0), duration=duration)
